"""Tube sizes over lambda (the paper's tube-size figures), from the verifier's per-sample
requirements."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tubeplan.paper.data import DEFAULT_LAMBDAS, SWEEP_BUDGET, budget_label, finite
from tubeplan.paper.models import ModelEntry
from tubeplan.records import TableRecord, table_record_from_data


@dataclass
class TubeSweep(TableRecord):
    """Tube radii (sigma = the model's) of one output of one model at each rate of ``lambdas``;
    ``radii[i]`` None where no tube exists at that rate (C1/C2 fail at more than the budget).
    ``quantity``: "position" or "input" (the RCCM verifier), or "all_states_ccm" (NN-CCM's
    sqrt(w_bar / w_lb) eps / lambda).  Statistical at ``budget`` over ``samples`` fresh samples
    (seed ``seed``); ``recorded_radius`` is the model file's own tube at its rate, with its basis."""

    system: str
    method: str
    label: str
    model: str
    quantity: str
    lambdas: list[float]
    radii: list[float | None]
    budget: float
    samples: int
    seed: int
    recorded_lam: float | None
    recorded_radius: float | None
    recorded_basis: str
    note: str | None = None

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> TubeSweep:
        return table_record_from_data(cls, data)

    @property
    def available(self) -> list[float]:
        return [r for r in self.radii if r is not None]

    @property
    def mean(self) -> float | None:
        return float(np.mean(self.available)) if self.available else None

    @property
    def std(self) -> float | None:
        return float(np.std(self.available)) if self.available else None


@dataclass
class TubeFigure(TableRecord):
    """The tube-size and input-tube figures: every sweep, with the failures (model, reason)."""

    sweeps: list[TubeSweep]
    failures: list[dict[str, str]] = field(default_factory=list)

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> TubeFigure:
        figure = table_record_from_data(cls, data)
        figure.sweeps = [TubeSweep.from_data(s) if isinstance(s, dict) else s for s in figure.sweeps]
        return figure

    CSV_COLUMNS = ("system", "method", "model", "quantity", "lambda", "radius", "budget", "samples")

    def csv_rows(self) -> list[list[Any]]:
        return [
            [s.system, s.method, s.model, s.quantity, lam, r, s.budget, s.samples]
            for s in self.sweeps
            for lam, r in zip(s.lambdas, s.radii)
        ]


def tube_sweep(
    model,
    entry: ModelEntry,
    lambdas: tuple[float, ...] = DEFAULT_LAMBDAS,
    samples: int = 20_000,
    seed: int = 2024,
    budget: float = SWEEP_BUDGET,
) -> list[TubeSweep]:
    """The tubes of ``model`` at each rate of ``lambdas`` from the verifier's functions: fresh
    samples (:func:`~tubeplan.certify.certification.verify.draw_verification_samples`), per-sample requirements
    at each rate (:func:`~tubeplan.certify.certification.verify.requirements_in_chunks`, Q being affine in
    lambda, as ``tubeplan refine --lambdas``) and the smallest tube at ``budget`` of the uniform
    ones (:func:`~tubeplan.certify.certification.tubes.certified_tube`); for NN-CCM, its CCM tube for all states
    (:func:`~tubeplan.certify.certification.verify.ccm_report`, the CCM condition checked at each rate)."""
    import torch

    from tubeplan.certify.certification.tubes import certified_tube
    from tubeplan.certify.certification.verify import ccm_report, draw_verification_samples, requirements_in_chunks

    sigma = float(model.sigma)
    lams = tuple(float(lam) for lam in lambdas)
    record = model.record
    basis = budget_label(entry.tube_budget, record)
    common: dict[str, Any] = dict(
        system=entry.system,
        method=entry.method,
        label=entry.label,
        model=entry.name,
        lambdas=list(lams),
        budget=budget,
        samples=samples,
        seed=seed,
        recorded_lam=entry.lam,
    )
    fresh, uniform = draw_verification_samples(model, samples, seed)
    if entry.method == "nnccm":
        index = torch.as_tensor(np.flatnonzero(uniform))
        subset = fresh.subset(index)
        radii: list[float | None] = []
        for lam in lams:
            at_rate = copy.copy(model)
            at_rate.lam = lam
            report = ccm_report(at_rate, subset, (budget,))
            radii.append(finite(report["tubes"][str(budget)]["tube_all_states"]))
        ccm = None if record.verification is None else record.verification.ccm
        recorded = None if ccm is None else ccm.tube_all_states(entry.tube_budget or 0.01)
        return [
            TubeSweep(
                quantity="all_states_ccm",
                radii=radii,
                recorded_radius=finite(recorded),
                recorded_basis=f"CCM tube for all states, {basis}",
                **common,
            )
        ]
    by_lam, _, _, _ = requirements_in_chunks(model, fresh, lams, ["position", "input"])
    sweeps = []
    for output, recorded in (("position", entry.position_tube), ("input", entry.input_tube)):
        radii = [finite(certified_tube(by_lam[lam].subset(uniform), output, budget).alpha * sigma) for lam in lams]
        sweeps.append(TubeSweep(quantity=output, radii=radii, recorded_radius=recorded, recorded_basis=basis, **common))
    return sweeps
