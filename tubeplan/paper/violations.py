"""Violation fractions during training and at test, with each model's budget-0 status."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tubeplan.paper.data import finite
from tubeplan.paper.models import ModelEntry
from tubeplan.records import TableRecord, table_record_from_data


@dataclass
class ViolationRecord(TableRecord):
    """One model's condition violations.  Training (the recorded history, per epoch): C1 (``c1``,
    the share of training samples where Q is not negative definite at the training tube), C3,
    and for NN-CCM the CCM condition; C2 and C4 are not recorded per epoch.  Test (the recorded
    verification, fresh float64 samples): C1 and C2 at the recorded tube's budget, the share of
    uniform samples where Q is not negative definite, C3's share and C4's largest |entry| (a
    magnitude: C4 is an equality), and the budget-0 / falsifier status."""

    system: str
    method: str
    label: str
    model: str
    epochs: list[int]
    train_c1: list[float | None]
    train_c3: list[float | None]
    train_ccm: list[float | None]
    test_c1: float | None
    test_c2: float | None
    test_q_indefinite: float | None
    test_q_indefinite_boundary: float | None
    test_c3: float | None
    test_c4_max_abs: float | None
    test_samples: int | None
    tube_budget: float | None
    budget0_certified: bool | None
    q_failures_random: int | None
    q_failures_falsifier: int | None
    falsifier_points: int | None
    continuum_certified: bool | None
    certificate: str

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> ViolationRecord:
        return table_record_from_data(cls, data)

    CSV_COLUMNS = (
        "system",
        "method",
        "model",
        "train_c1_last",
        "train_c3_last",
        "train_ccm_last",
        "test_c1",
        "test_c2",
        "test_q_indefinite",
        "test_c3",
        "test_c4_max_abs",
        "budget0_certified",
        "q_failures_random",
        "q_failures_falsifier",
        "falsifier_points",
        "continuum_certified",
    )

    def csv_row(self) -> list[Any]:
        def last(values: list[float | None]) -> float | None:
            return values[-1] if values else None

        return [
            self.system,
            self.method,
            self.model,
            last(self.train_c1),
            last(self.train_c3),
            last(self.train_ccm),
            self.test_c1,
            self.test_c2,
            self.test_q_indefinite,
            self.test_c3,
            self.test_c4_max_abs,
            self.budget0_certified,
            self.q_failures_random,
            self.q_failures_falsifier,
            self.falsifier_points,
            self.continuum_certified,
        ]


def violation_record(entry: ModelEntry, record: dict[str, Any]) -> ViolationRecord:
    """The violation fractions a model file records (no computing: its history and verification)."""
    history = record.get("history") or []
    verification = record.get("verification") or {}
    budget = entry.tube_budget
    position = (verification.get("tubes") or {}).get("position") or {}
    at_budget = position.get(str(float(budget))) if budget is not None else None
    budget0 = verification.get("budget0") or {}
    continuum = verification.get("continuum")

    def series(*keys: str) -> list[float | None]:
        return [finite(next((e[k] for k in keys if e.get(k) is not None), None)) for e in history]

    falsifier = verification.get("falsifier") or {}
    return ViolationRecord(
        system=entry.system,
        method=entry.method,
        label=entry.label,
        model=entry.name,
        epochs=[int(e.get("epoch", i + 1)) for i, e in enumerate(history)],
        train_c1=series("c1_viol", "q_viol"),
        train_c3=series("c3_viol"),
        train_ccm=series("ccm_viol"),
        test_c1=finite((at_budget or {}).get("c1_violation")),
        test_c2=finite((at_budget or {}).get("c2_violation")),
        test_q_indefinite=finite(verification.get("q_not_negative_fraction")),
        test_q_indefinite_boundary=finite(verification.get("q_not_negative_fraction_boundary")),
        test_c3=finite(verification.get("c3_violation_fraction")),
        test_c4_max_abs=finite(verification.get("c4_max_abs")),
        test_samples=verification.get("samples"),
        tube_budget=budget,
        budget0_certified=budget0.get("certified"),
        q_failures_random=budget0.get("q_failures_random"),
        q_failures_falsifier=budget0.get("q_failures_falsifier"),
        falsifier_points=falsifier.get("points"),
        continuum_certified=None if continuum is None else bool(continuum.get("certified")),
        certificate=entry.certificate,
    )
