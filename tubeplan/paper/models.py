"""The models a reproduction uses: one entry per model file, from its record."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tubeplan.paper.data import KNOWN_GAPS, METHOD_LABELS, PAPER_TABLE2, finite
from tubeplan.records import ModelRecord, TableRecord, table_record_from_data


@dataclass
class ModelEntry(TableRecord):
    """One model file, from its record: ``method`` is the record's config method (nnccm, nnrccm,
    rccm); ``certificate`` says in words what its recorded tubes rest on."""

    name: str
    path: str
    system: str
    method: str
    outputs: list[str]
    lam: float | None
    tube_budget: float | None
    certificate: str
    position_tube: float | None
    input_tube: float | None
    sets: str = "paper"
    """The set variant the model was trained and verified on (:mod:`tubeplan.systems.sets`)."""

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> ModelEntry:
        return table_record_from_data(cls, data)

    @property
    def label(self) -> str:
        return METHOD_LABELS.get(self.method, self.method)


def certificate_of(record: ModelRecord) -> str:
    """What a model record's tubes rest on, in words (:func:`tubeplan.evaluate.plan_run.certificate_kind`
    of the record, so it needs no loaded model)."""
    from tubeplan.evaluate.plan_run import certificate_kind

    return certificate_kind(record)


def model_entry(name: str, path: str, record: ModelRecord) -> ModelEntry | None:
    """The entry of one model record, or None for a file that is not a certified model (the
    Neural Lander's ground-effect network, a record without a method)."""
    config = record.config
    method = config.get("method")
    if method not in METHOD_LABELS or not record.system:
        return None
    sigma = 1.0 if record.sigma is None else float(record.sigma)

    def radius(output: str) -> float | None:
        row = record.tubes.get(output)
        return None if row is None else finite(row.alpha * sigma)

    return ModelEntry(
        name=name,
        path=path,
        system=record.system,
        method=str(method),
        outputs=list(config.get("outputs") or []),
        lam=finite(record.lam),
        tube_budget=finite(record.tube_budget),
        certificate=certificate_of(record),
        position_tube=radius("position"),
        input_tube=radius("input"),
        sets=str(config.get("sets") or "paper"),
    )


PAPER_DESIGNS: dict[str, list[str]] = {"nnrccm": ["position"], "nnccm": ["position"], "rccm": ["position", "input"]}
"""The output z each method's row of Table 2 is designed for in the paper: NN-RCCM-P and NN-CCM
track positions; RCCM-P (Zhao et al. 2022) bounds positions and inputs together."""


def paper_design(method: str, outputs: list[str]) -> bool:
    """Whether a model of ``method`` trained for ``outputs`` is the paper's design of its row."""
    return outputs == PAPER_DESIGNS.get(method, outputs)


def _preference(entry: ModelEntry) -> tuple:
    """Which model is flown first for a Table 2 cell (the provisional cell, before
    :func:`choose_cells` picks among the measured rows), from its record: the paper's design of
    the method (:data:`PAPER_DESIGNS`) first, then a model on the paper's sets, then the shortest
    name (in the scheme of tubeplan.model_names a variant's name is its base's plus a suffix).
    Before the models were renamed, RCCM-P's base was the shortest name by accident; the record's
    outputs say it now."""
    variant = entry.sets != "paper"
    return (not paper_design(entry.method, entry.outputs), variant, len(entry.name), entry.name)


def primary_models(entries: list[ModelEntry]) -> dict[tuple[str, str], ModelEntry]:
    """The model of each (system, method) cell of Table 2 (see :func:`_preference`)."""
    chosen: dict[tuple[str, str], ModelEntry] = {}
    for entry in sorted(entries, key=_preference):
        chosen.setdefault((entry.system, entry.method), entry)
    return chosen


def reported_systems(systems: list[str], entries: list[ModelEntry]) -> list[str]:
    """The systems the report has rows for when none were named: every system of the paper's
    Table 2, and any other only where it has a model (the rope's controllers are trained on the
    learned ``rope``, so ``rope_true`` would be a row of "none")."""
    return [s for s in systems if s in PAPER_TABLE2 or any(e.system == s for e in entries)]


def missing_reason(system: str, method: str, models_dir: str) -> str:
    return KNOWN_GAPS.get((system, method), f"no {METHOD_LABELS.get(method, method)} model of {system} in {models_dir}")
