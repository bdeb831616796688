"""The full run: how long retraining every recipe would take."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubeplan.paper.data import DOCUMENTED_TRAINING_S, finite
from tubeplan.records import ModelRecord, TableRecord, table_record_from_data


@dataclass
class RecipeEstimate(TableRecord):
    recipe: str
    model: str
    stages: int
    sample_epochs: int
    training_s: float | None
    verification_s: float | None
    basis: str
    measured_s: float | None = None
    """The wall time this run's retraining took (training and final verification), where it ran."""

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> RecipeEstimate:
        return table_record_from_data(cls, data)


@dataclass
class FullRunEstimate(TableRecord):
    """An *estimate* of the full run (retraining every recipe, then the evaluation): per recipe,
    training seconds (recorded SDP solve seconds for RCCM-P; documented wall times for the
    learned recipes, whose records carry epochs, not seconds) and the recorded seconds of the
    final verification; plus the evaluation (100 runs of every geodesic row at the measured
    seconds per run)."""

    recipes: list[RecipeEstimate]
    evaluation_s: float | None
    total_s: float | None
    unknown: list[str]

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> FullRunEstimate:
        estimate = table_record_from_data(cls, data)
        estimate.recipes = [RecipeEstimate.from_data(r) if isinstance(r, dict) else r for r in estimate.recipes]
        return estimate


def recipes_by_name(recipes: dict[str, Any]) -> dict[str, Any]:
    """Recipes keyed by name (the file's stem), whether keyed by name or by path."""
    return {Path(key).stem: recipe for key, recipe in recipes.items()}


def recipe_order(recipes: dict[str, Any]) -> list[str]:
    """Recipe names in an order where every recipe comes after the recipes whose models it starts
    from (a stage's ``init_from`` or ``teacher`` naming another recipe's model)."""
    recipes = recipes_by_name(recipes)
    produced = {Path(r.model).name: name for name, r in recipes.items()}

    def needs(name: str) -> set[str]:
        found = set()
        for stage in recipes[name].stages:
            for key in ("init_from", "teacher"):
                value = stage.settings().get(key)
                if value and Path(str(value)).name in produced and produced[Path(str(value)).name] != name:
                    found.add(produced[Path(str(value)).name])
        return found

    order: list[str] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in order or name in visiting:
            return
        visiting.add(name)
        for other in sorted(needs(name)):
            visit(other)
        visiting.discard(name)
        order.append(name)

    for name in sorted(recipes):
        visit(name)
    return order


def _sample_epochs(recipe: Any) -> int:
    """Training samples times epochs over a recipe's learned stages (TrainConfig's defaults where a
    stage names neither)."""
    from tubeplan.certify.learning.trainer import TrainConfig

    fields = TrainConfig.model_fields
    default_samples, default_epochs = int(fields["samples"].default), int(fields["epochs"].default)
    total = 0
    for stage in recipe.stages:
        settings = stage.settings()
        if settings.get("method") == "rccm":
            continue
        total += int(settings.get("epochs", default_epochs)) * int(settings.get("samples", default_samples))
    return total


def full_run_estimate(
    recipes: dict[str, Any],
    records: dict[str, ModelRecord],
    geodesic_rows: int = 0,
    geodesic_seconds_per_run: float | None = None,
    runs: int = 100,
    measured: dict[str, float] | None = None,
) -> FullRunEstimate:
    """See :class:`FullRunEstimate`; ``records`` by model file stem, ``recipes`` by recipe name."""
    recipes = recipes_by_name(recipes)
    rows, unknown = [], []
    total = 0.0
    # seconds per training sample-epoch of the documented learned recipes, per system and overall:
    # the fallback for a recipe with no recorded or documented time (labelled so)
    rates: dict[str, list[float]] = {}
    for name, (seconds, _) in DOCUMENTED_TRAINING_S.items():
        if name in recipes and _sample_epochs(recipes[name]) > 0:
            rates.setdefault(recipes[name].system, []).append(seconds / _sample_epochs(recipes[name]))
    every_rate = [r for values in rates.values() for r in values]
    for name in recipe_order(recipes):
        recipe = recipes[name]
        model_name = Path(recipe.model).stem
        record = records.get(model_name)
        sample_epochs = _sample_epochs(recipe)
        training: float | None = None
        basis = ""
        sdp = (None if record is None else record.sdp) or {}
        if sdp.get("solves"):
            training = float(sum(float(s.get("seconds", 0.0)) for s in sdp["solves"]))
            basis = "recorded SDP solve seconds"
        elif name in DOCUMENTED_TRAINING_S:
            training, basis = DOCUMENTED_TRAINING_S[name]
        verification = None if record is None else record.verification
        verify_s = None if verification is None else finite(verification.seconds.get("total"))
        continuum = None if verification is None else verification.continuum
        if continuum is not None and isinstance(continuum.seconds, float | int) and verify_s is not None:
            verify_s += float(continuum.seconds)
        if training is None and sample_epochs > 0 and (rates.get(recipe.system) or every_rate):
            rate = float(np.median(rates.get(recipe.system) or every_rate))
            training = rate * sample_epochs
            basis = (
                f"no recorded or documented time: {sample_epochs:,} sample-epochs at the median rate of the "
                f"documented {recipe.system if recipe.system in rates else 'learned'} recipes"
            )
            total += training
        elif training is None:
            unknown.append(name)
            basis = (
                f"combines {len(recipe.certificates)} certificates: their own recipes' training is not estimated"
                if recipe.combines
                else "no recorded or documented training time"
            )
        else:
            total += training
        if verify_s is not None:
            total += verify_s
            basis += "; recorded verification seconds"
        rows.append(
            RecipeEstimate(
                recipe=name,
                model=recipe.model,
                stages=recipe.parts,
                sample_epochs=sample_epochs,
                training_s=training,
                verification_s=verify_s,
                basis=basis.strip("; "),
                measured_s=(measured or {}).get(name),
            )
        )
    evaluation = None if geodesic_seconds_per_run is None else geodesic_rows * runs * geodesic_seconds_per_run
    if evaluation is not None:
        total += evaluation
    return FullRunEstimate(recipes=rows, evaluation_s=evaluation, total_s=total, unknown=unknown)
