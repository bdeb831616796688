"""Recipes: every stage that makes one shipped model, in order, in one file.

    # recipes/pvtol_example.yaml
    system: pvtol
    model: models/pvtol_example.safetensors     # where the last stage is written
    stages:
      - name: nnccm-start
        method: nnccm
        epochs: 6
        verify: {samples: 20000, falsifier_starts: 0}
      - name: tube
        outputs: [position, input]               # any TrainConfig (or RCCMConfig) field
        objective: tail
        epochs: 10                               # init_from: the previous stage's model

Each stage is a training config of its own (the fields of ``TrainConfig``, or of ``RCCMConfig``
with ``method: rccm``) plus ``name`` and ``verify``; a stage after the first starts from the
previous stage's model unless it names ``init_from`` itself. Intermediate stages are written to
``runs/recipes/<recipe>/<k>-<name>.safetensors`` and verified lightly (their ``verify``; default
20,000 samples, no falsifier); the last stage is verified in full (10^6 samples and the
falsifier, unless its ``verify`` says otherwise) and only then written to ``model``, so a model
file never holds a half-trained model.

A recipe may instead combine several certificates of one controller (see
:mod:`tubeplan.certify.certification.several`): ``certificates`` names, per certificate, the
recipe that makes it (each a recipe with stages, whose models hold the same controller), and
``verify`` how each is verified before their tubes are intersected into ``model``:

    # recipes/pvtol_example_combined.yaml
    system: pvtol
    model: models/pvtol_example_combined.safetensors
    certificates:                                # the first is the primary
      shared: recipes/certificates/shared.yaml   # relative to the repository or to this file
      input: recipes/certificates/own_input.yaml
    verify: {samples: 1000000, falsifier_starts: 40000}

This module parses and validates; the CLI runs stages.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from tubeplan.certify.learning.trainer import TrainConfig
from tubeplan.certify.methods import get_method
from tubeplan.certify.rccm.sdp import RCCMConfig
from tubeplan.files import load_system

if TYPE_CHECKING:
    from tubeplan.experimental.gain_form import GainFormConfig

PREVIOUS = "previous"


class StageVerification(BaseModel):
    """How a stage's model is verified (see ``tubeplan verify``)."""

    model_config = ConfigDict(extra="forbid")

    samples: int = Field(default=1_000_000, ge=1)
    falsifier_starts: int = Field(default=10_000, ge=0)
    falsifier_iters: int = Field(default=50, ge=1)
    budget: float | None = Field(default=None, ge=0, lt=1)
    """Budget of the recorded tubes; None: budget 0 where a budget-0 tube exists, else 1%."""


INTERMEDIATE = StageVerification(samples=20_000, falsifier_starts=0)


class Stage(BaseModel):
    model_config = ConfigDict(extra="allow")

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    verify: StageVerification | None = None
    """Default: 20,000 samples without the falsifier, except for the last stage (full)."""

    def settings(self) -> dict[str, Any]:
        """The stage's training fields (everything but ``name`` and ``verify``)."""
        return dict(self.model_extra or {})


class Recipe(BaseModel):
    model_config = ConfigDict(extra="forbid")

    system: str
    model: str
    """Where the last stage's model is written (relative to the repository or absolute)."""
    description: str = ""
    recommended: bool = False
    """The model to use for its system (``tubeplan models`` marks it): one recipe per system."""
    stages: list[Stage] = Field(default_factory=list)
    certificates: dict[str, str] = Field(default_factory=dict)
    """Several certificates of one controller, combined: certificate name -> the recipe that
    makes it (relative to the repository, or to this recipe's folder). The first is the primary."""
    verify: StageVerification | None = None
    """With ``certificates``: how each certificate is verified before they combine (default: in full)."""

    @model_validator(mode="after")
    def _stages_or_certificates(self) -> Recipe:
        if bool(self.stages) == bool(self.certificates):
            raise ValueError("a recipe has either stages or certificates to combine (one of the two, not both)")
        if self.verify is not None and not self.certificates:
            raise ValueError("'verify' at the top belongs to a recipe of certificates; a stage names its own")
        if len(self.certificates) == 1:
            raise ValueError("'certificates' combines several certificates: name at least two")
        for name in self.certificates:
            if not name or not name.replace("_", "").replace("-", "").isalnum():
                raise ValueError(f"certificate name {name!r}: use letters, digits, '_' and '-'")
        return self

    @property
    def combines(self) -> bool:
        """Whether this recipe combines certificates rather than training stages."""
        return bool(self.certificates)

    @property
    def parts(self) -> int:
        """How many stages it trains, or for a combining recipe how many certificates it combines."""
        return len(self.certificates) if self.combines else len(self.stages)

    def parts_label(self) -> str:
        """``"3 stages"``, ``"1 stage"`` or ``"4 certificates"``."""
        if self.combines:
            return f"{self.parts} certificates"
        return f"{self.parts} stage{'s' if self.parts != 1 else ''}"

    def combined_verification(self) -> StageVerification:
        """How each certificate of a combining recipe is verified (in full unless ``verify`` says)."""
        return self.verify if self.verify is not None else StageVerification()

    @field_validator("stages")
    @classmethod
    def _unique_names(cls, stages: list[Stage]) -> list[Stage]:
        names = [s.name for s in stages]
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise ValueError(f"stage names must be unique; repeated: {', '.join(duplicated)}")
        return stages


class RecipeError(ValueError):
    """A recipe that cannot run: names the file, the stage and the field."""


def stage_configs(
    recipe: Recipe, source: str, stage_paths: list[Path]
) -> list[TrainConfig | RCCMConfig | GainFormConfig]:
    """Each stage's validated config, with ``init_from`` set to the previous stage's output
    (``stage_paths[k - 1]``) where the stage does not name one. Raises RecipeError naming the
    stage and field of the first problem."""
    configs: list[TrainConfig | RCCMConfig | GainFormConfig] = []
    for index, stage in enumerate(recipe.stages):
        values = stage.settings() | {"system": recipe.system}
        where = f"{source}: stage {index + 1} ({stage.name!r})"
        if "system" in stage.settings() and stage.settings()["system"] != recipe.system:
            raise RecipeError(f"{where}: field 'system': the recipe is for {recipe.system!r}")
        try:
            method = get_method(values.get("method"))
        except ValueError as error:
            raise RecipeError(f"{where}: field 'method': {error}") from None
        if method.learned and values.get("init_from", PREVIOUS if index else None) == PREVIOUS:
            if index == 0:
                raise RecipeError(f"{where}: field 'init_from': the first stage has no previous stage")
            values["init_from"] = str(stage_paths[index - 1])
        try:
            config = method.config_class()(**values)
            if method.learned:
                config.build_system(load_system(config.system))
        except ValidationError as error:
            first = error.errors()[0]
            field = ".".join(str(p) for p in first["loc"])
            raise RecipeError(f"{where}: field {field!r}: {first['msg']}") from None
        except ValueError as error:
            raise RecipeError(f"{where}: {error}") from None
        configs.append(config)
    return configs


def recipe_making(model: str, recipes: dict[str, Recipe], root: Path) -> tuple[str, Recipe] | None:
    """The recipe (source name, recipe) among ``recipes`` whose ``model`` is the file ``model``
    (paths relative to ``root``), or None."""
    wanted = (root / model).resolve() if not Path(model).is_absolute() else Path(model).resolve()
    for name, other in recipes.items():
        path = Path(other.model)
        if (path if path.is_absolute() else root / path).resolve() == wanted:
            return name, other
    return None


def makers(recipe: Recipe, source: str, recipes: dict[str, Recipe], root: Path) -> list[tuple[str, Recipe]]:
    """The recipes that make ``recipe``'s starting model, recursively, first one first: the chain
    a certificate of a combining recipe starts from, run once into its own model files (so the
    certificates of one controller share it) rather than inlined per certificate as
    :func:`from_scratch` does. A chain that loops raises RecipeError naming the recipes."""
    chain: list[tuple[str, Recipe]] = []
    seen = [source]
    current = recipe
    while current.stages:
        start = current.stages[0].settings().get("init_from")
        maker = recipe_making(start, recipes, root) if isinstance(start, str) and start != PREVIOUS else None
        if maker is None:
            break
        if maker[0] in seen:
            raise RecipeError(f"{source}: the recipes start from each other: {' -> '.join((*seen, maker[0]))}")
        seen.append(maker[0])
        chain.insert(0, maker)
        current = maker[1]
    return chain


def from_scratch(recipe: Recipe, source: str, recipes: dict[str, Recipe], root: Path) -> Recipe:
    """``recipe`` with the stages of the recipes that make its starting model prepended, recursively,
    so that one run trains the whole chain from nothing.

    ``recipes``: every recipe by its source name (``recipes/NAME.yaml``, as
    ``tubeplan.evaluate.model_table.load_recipes`` returns them); ``root``: the folder the model
    paths are relative to.  Where the first stage names ``init_from: models/X.safetensors`` and a
    recipe makes X, that recipe's expanded stages come first, named ``<its stem>.<stage>``, its
    last stage keeps its own (full) verification, and the first stage starts from it instead of
    the file.  A chain that loops raises RecipeError naming the recipes."""

    def made_by(model: str) -> tuple[str, Recipe] | None:
        return recipe_making(model, recipes, root)

    def expand(current: Recipe, name: str, seen: tuple[str, ...]) -> list[tuple[str, Stage]]:
        """(the recipe stem a stage comes from, the stage) for ``current``'s whole chain."""
        if name in seen:
            raise RecipeError(f"{source}: the recipes start from each other: {' -> '.join((*seen, name))}")
        stem = Path(name).stem
        own = [(stem, stage) for stage in current.stages]
        start = current.stages[0].settings().get("init_from")
        maker = made_by(start) if isinstance(start, str) and start != PREVIOUS else None
        if maker is None:
            return own
        maker_name, maker_recipe = maker
        if maker_recipe.combines:  # a combined model starts the chain as a file: its certificates train apart
            return own
        prefix = expand(maker_recipe, maker_name, (*seen, name))
        # The prefix's last stage made the maker's shipped model: keep the verification it had there.
        last_stem, last = prefix[-1]
        final_check = stage_verification(maker_recipe, len(maker_recipe.stages) - 1)
        prefix[-1] = (last_stem, last.model_copy(update={"verify": final_check}))
        head = current.stages[0]
        chained = Stage(
            **{k: v for k, v in head.settings().items() if k != "init_from"}, name=head.name, verify=head.verify
        )
        return [*prefix, (stem, chained), *own[1:]]

    if recipe.combines:  # each certificate's recipe is expanded when it runs
        return recipe
    chain = expand(recipe, source, ())
    if len(chain) == len(recipe.stages):
        return recipe
    own_stem = Path(source).stem
    stages = [
        stage if stem == own_stem else stage.model_copy(update={"name": f"{stem}.{stage.name}"})
        for stem, stage in chain
    ]
    return Recipe(system=recipe.system, model=recipe.model, description=recipe.description, stages=stages)


def certificate_recipe_path(recipe_file: Path, named: str, root: Path) -> Path:
    """The recipe file a combining recipe names for one certificate: relative to the repository
    (``root``) where it exists there, else to the combining recipe's folder."""
    path = Path(named)
    if path.is_absolute():
        return path
    for base in (root, recipe_file.parent):
        if (base / path).exists():
            return base / path
    return root / path


def stage_verification(recipe: Recipe, index: int) -> StageVerification:
    """A stage's verification settings: its own, else light for intermediate stages and full
    for the last."""
    stage = recipe.stages[index]
    if stage.verify is not None:
        return stage.verify
    return StageVerification() if index == len(recipe.stages) - 1 else INTERMEDIATE


def parse_recipe(data: Any, source: str) -> Recipe:
    """A validated recipe from parsed YAML; errors name the file and the field."""
    if not isinstance(data, dict):
        raise RecipeError(f"{source}: expected a mapping with system, model and stages")
    try:
        return Recipe(**data)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        message = first["msg"].removeprefix("Value error, ")
        raise RecipeError(f"{source}: field {field!r}: {message}" if field else f"{source}: {message}") from None
