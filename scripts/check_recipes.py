#!/usr/bin/env python
"""Check every recipe in recipes/ against the model file it makes.

For each recipe the last stage's config (tubeplan.recipes.stage_configs, with placeholder stage
paths) is compared field by field with the config recorded in the model file
(record["config"]), and the last stage's verification settings with the verification the file
records. ``init_from`` is not compared (the record holds the path the stage was trained from,
which depends on where it ran). A config field that the record does not hold (older records
predate newer fields) is reported as "default assumed" when the recipe leaves it at its default,
and as a mismatch when the recipe sets it; a recorded field that is not a config field is
reported as "recorded only". A recipe of several certificates is checked per certificate: each
certificate's recorded config against the last stage of the recipe that makes it, and its
recorded verification against the combining recipe's ``verify``. Every shipped model with a
tubeplan record must have a recipe; safetensors files without one (the ground-effect network,
made by `tubeplan fit-ground-effect`) are system components and are skipped.

    .venv/bin/python scripts/check_recipes.py          # one line per recipe; exit 1 on a mismatch

Reads the safetensors headers only: no network is built, nothing is trained.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan.evaluate.model_table import read_record  # noqa: E402
from tubeplan.recipes import (  # noqa: E402
    Recipe,
    StageVerification,
    certificate_recipe_path,
    parse_recipe,
    stage_configs,
    stage_verification,
)

IGNORED = {"init_from", "teacher"}  # paths that depend on where a stage ran


@dataclass
class Comparison:
    """A recipe's last stage against its model's record."""

    recipe: str
    model: str
    stages: int
    """Stages of the recipe, or its certificates where ``certificates``."""
    mismatches: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    """field -> (the recipe's value, the recorded value; '<not recorded>' where absent)."""
    defaults_assumed: list[str] = field(default_factory=list)
    recorded_only: list[str] = field(default_factory=list)
    problem: str | None = None
    """Why the comparison could not be made (no model file, no record, a bad recipe)."""
    certificates: bool = False
    """Whether the recipe combines certificates."""

    @property
    def ok(self) -> bool:
        return self.problem is None and not self.mismatches

    def line(self) -> str:
        head = f"{self.recipe} -> {self.model} ({self.stages} stage{'s' if self.stages != 1 else ''})"
        if self.certificates:
            head = f"{self.recipe} -> {self.model} ({self.stages} certificates)"
        if self.problem:
            return f"{head}: ERROR {self.problem}"
        notes = []
        if self.defaults_assumed:
            notes.append(f"default assumed: {', '.join(self.defaults_assumed)}")
        if self.recorded_only:
            notes.append(f"recorded only: {', '.join(self.recorded_only)}")
        tail = f" ({'; '.join(notes)})" if notes else ""
        if self.ok:
            return f"{head}: match{tail}"
        differing = "; ".join(
            f"{name}: recipe {mine!r}, recorded {theirs!r}" for name, (mine, theirs) in self.mismatches.items()
        )
        return f"{head}: MISMATCH {differing}{tail}"


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b and type(a) is type(b)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b or (math.isfinite(a) and math.isfinite(b) and math.isclose(a, b, rel_tol=1e-12, abs_tol=0))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


def compare(
    recipe: Recipe, record: dict[str, Any], source: str = "recipe", verify: StageVerification | None = None
) -> Comparison:
    """The last stage of ``recipe`` against ``record`` (a model file's record), field by field;
    ``verify``: the verification the record must hold (default the last stage's)."""
    result = Comparison(source, recipe.model, len(recipe.stages))
    stem = Path(source).stem
    paths = [Path("runs/recipes") / stem / f"{k + 1}-{s.name}.safetensors" for k, s in enumerate(recipe.stages[:-1])]
    configs = stage_configs(recipe, source, paths + [Path(recipe.model)])
    last = configs[-1]
    mine = last.model_dump(mode="json")
    defaults = type(last)(system=recipe.system).model_dump(mode="json")
    recorded = record.get("config", {})
    for name, value in mine.items():
        if name in IGNORED:
            continue
        if name not in recorded:
            if _same(value, defaults.get(name)):
                result.defaults_assumed.append(name)
            else:
                result.mismatches[name] = (value, "<not recorded>")
        elif not _same(value, recorded[name]):
            result.mismatches[name] = (value, recorded[name])
    result.recorded_only = [name for name in recorded if name not in mine and name not in IGNORED]
    # the last stage's verification against the one the file records
    verify = stage_verification(recipe, len(recipe.stages) - 1) if verify is None else verify
    verification = record.get("verification", {})
    if "samples" in verification and verify.samples != verification["samples"]:
        result.mismatches["verify.samples"] = (verify.samples, verification["samples"])
    settings = (verification.get("falsifier") or {}).get("settings")
    starts = settings["starts"] if settings else 0
    if verify.falsifier_starts != starts:
        result.mismatches["verify.falsifier_starts"] = (verify.falsifier_starts, starts)
    if settings and verify.falsifier_starts and verify.falsifier_iters != settings.get("iters"):
        result.mismatches["verify.falsifier_iters"] = (verify.falsifier_iters, settings.get("iters"))
    if verify.budget is not None and not _same(verify.budget, record.get("tube_budget")):
        result.mismatches["verify.budget"] = (verify.budget, record.get("tube_budget"))
    return result


def compare_certificates(recipe: Recipe, record: dict[str, Any], source: str, root: Path) -> Comparison:
    """A recipe of several certificates against a combined model's record: each certificate's
    recorded config against the last stage of the recipe that makes it, and its recorded
    verification against the combining recipe's ``verify``; mismatches are named
    ``<certificate>.<field>``."""
    import yaml

    result = Comparison(source, recipe.model, recipe.parts, certificates=True)
    recorded = record.get("certificates", {})
    if list(recorded) != list(recipe.certificates):
        result.mismatches["certificates"] = (list(recipe.certificates), list(recorded))
        return result
    for name, named in recipe.certificates.items():
        path = certificate_recipe_path(root / source, named, root)
        own = parse_recipe(yaml.safe_load(path.read_text()), named)
        part = compare(own, recorded[name], named, verify=recipe.combined_verification())
        if part.problem:
            result.problem = f"certificate {name!r}: {part.problem}"
            return result
        result.mismatches |= {f"{name}.{field}": values for field, values in part.mismatches.items()}
        result.defaults_assumed += [f"{name}.{field}" for field in part.defaults_assumed]
        result.recorded_only += [f"{name}.{field}" for field in part.recorded_only]
    return result


def _failed(source: str, recipe: Recipe, problem: str) -> Comparison:
    return Comparison(source, recipe.model, recipe.parts, problem=problem, certificates=recipe.combines)


def check(root: Path = ROOT) -> tuple[list[Comparison], list[str]]:
    """Every recipe in ``root``/recipes against its model file, and the shipped models (with a
    tubeplan record) that no recipe makes."""
    import yaml

    comparisons = []
    made = set()
    for path in sorted((root / "recipes").glob("*.yaml")):
        source = path.relative_to(root).as_posix()
        try:
            recipe = parse_recipe(yaml.safe_load(path.read_text()), source)
        except ValueError as error:
            comparisons.append(Comparison(source, "?", 0, problem=str(error)))
            continue
        model = Path(recipe.model) if Path(recipe.model).is_absolute() else root / recipe.model
        made.add(model.resolve())
        if not model.exists():
            comparisons.append(_failed(source, recipe, "no such model file"))
            continue
        record = read_record(model)
        if record is None:
            comparisons.append(_failed(source, recipe, "the model file has no tubeplan record"))
            continue
        try:
            if recipe.combines:
                comparisons.append(compare_certificates(recipe, record, source, root))
            else:
                comparisons.append(compare(recipe, record, source))
        except ValueError as error:
            comparisons.append(_failed(source, recipe, str(error)))
    orphans = [
        path.relative_to(root).as_posix()
        for path in sorted((root / "models").glob("*.safetensors"))
        if path.resolve() not in made and read_record(path) is not None
    ]
    return comparisons, orphans


def main(argv: list[str] | None = None) -> int:
    comparisons, orphans = check()
    for comparison in comparisons:
        print(comparison.line())
    for orphan in orphans:
        print(f"{orphan}: ERROR no recipe makes this model")
    components = [path.name for path in sorted((ROOT / "models").glob("*.safetensors")) if read_record(path) is None]
    if components:
        print(f"system components, no recipe (no tubeplan record): {', '.join(components)}")
    failed = [c for c in comparisons if not c.ok]
    print(
        f"{len(comparisons) - len(failed)} of {len(comparisons)} recipes match their model's record"
        + (f"; {len(orphans)} model(s) without a recipe" if orphans else "")
    )
    return 1 if failed or orphans else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
