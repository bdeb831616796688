"""Violation fractions during training and at test, with each model's budget-0 status."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tubeplan.paper.data import finite
from tubeplan.paper.models import ModelEntry
from tubeplan.records import ModelRecord, TableRecord, VerificationReport, table_record_from_data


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


def violation_record(entry: ModelEntry, record: ModelRecord) -> ViolationRecord:
    """The violation fractions a model file records (no computing: its history and verification)."""
    history = record.history
    verification = record.verification or VerificationReport(samples=0, tubes={})
    budget = entry.tube_budget
    at_budget = verification.tube("position", budget) if budget is not None else None
    budget0 = verification.budget0

    def series(*keys: str) -> list[float | None]:
        return [finite(next((e[k] for k in keys if e.get(k) is not None), None)) for e in history]

    return ViolationRecord(
        system=entry.system,
        method=entry.method,
        label=entry.label,
        model=entry.name,
        epochs=[int(e.get("epoch", i + 1)) for i, e in enumerate(history)],
        train_c1=series("c1_viol", "q_viol"),
        train_c3=series("c3_viol"),
        train_ccm=series("ccm_viol"),
        test_c1=None if at_budget is None else finite(at_budget.c1_violation),
        test_c2=None if at_budget is None else finite(at_budget.c2_violation),
        test_q_indefinite=finite(verification.q_not_negative_fraction),
        test_q_indefinite_boundary=finite(verification.q_not_negative_fraction_boundary),
        test_c3=finite(verification.c3_violation_fraction),
        test_c4_max_abs=finite(verification.c4_max_abs),
        test_samples=verification.samples if record.verification is not None else None,
        tube_budget=budget,
        budget0_certified=None if budget0 is None else budget0.certified,
        q_failures_random=None if budget0 is None else budget0.q_failures_random,
        q_failures_falsifier=None if budget0 is None else budget0.q_failures_falsifier,
        falsifier_points=None if verification.falsifier is None else verification.falsifier.points,
        continuum_certified=None if verification.continuum is None else verification.continuum.certified,
        certificate=entry.certificate,
    )
