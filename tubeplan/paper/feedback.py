"""Linear feedback on Table 2's protocol: what a tracking figure costs in inputs outside U.

A learned cell of Table 2 that stays above the paper's figure raises one question before any
retraining: can a controller that respects U reach that figure at all on this system, these
references and this disturbance? Full-state LQR gains of growing size (linearised at the
equilibrium) answer it with a measurement. Each gain flies the same references and disturbances
as the learned cells twice: as it is, and with its input clipped to U (a feedback that never leaves
U). The frontier is the tracking error against the share of runs whose inputs stay inside U.

Pure: no printing or files; the reproduce command writes ``feedback.json`` and ``feedback.csv``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tubeplan.records import TableRecord, table_record_from_data
from tubeplan.systems.base import SystemInputError
from tubeplan.systems.linear import linearise, lqr

LQR_WEIGHTS: tuple[tuple[float, float], ...] = (
    (1.0, 1.0),
    (10.0, 1.0),
    (100.0, 1.0),
    (100.0, 0.1),
    (1000.0, 0.1),
    (1000.0, 0.01),
)
"""(position weight, input weight) of the LQR gains tried, smallest gain first: Q = diag(position
weight on the position states, 1 elsewhere), R = input weight I."""


def frontier_sets(system_name: str) -> str:
    """The sets a system's frontier flies: its corrected variant where it has one (the paper's
    lander U cannot hold hover, and no reference of the paper's arm sets stays inside X), else the
    paper's."""
    from tubeplan.systems.sets import set_names

    return "corrected" if "corrected" in set_names(system_name) else "paper"


def full_state_lqr(system, position_weight: float, input_weight: float) -> np.ndarray:
    """K (m, n) of u = u* + K (x - x*): the LQR gain of ``system`` linearised at its equilibrium,
    Q = diag(``position_weight`` on the position states, 1 elsewhere), R = ``input_weight`` I."""
    A, B, _ = linearise(system)
    weights = np.ones(system.n)
    weights[[system.state_index(name) for name in system.position_states]] = position_weight
    return lqr(A, B, np.diag(weights), input_weight * np.eye(system.m))


def clipped_to(box, law: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]):
    """``law`` with its input clipped to ``box`` (U): what the same feedback can do inside U."""

    def clipped(x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        return np.clip(law(x, x_ref, u_ref), box.low, box.high)

    return clipped


@dataclass
class FeedbackRow(TableRecord):
    """One LQR gain on one system, flown on Table 2's protocol.

    gain: the largest |K_ij|; clipped: the input clipped to U; mean, std: total position tracking
    error over ``runs`` runs (None where the closed loop diverged); inputs_inside: the share of runs
    whose input stayed inside U at every step; steps_outside: the share of steps with an input
    outside U; inside_domain: the share of runs that stayed inside X (dynamics states). The three
    shares are None where the simulation stopped on a non-finite state (nothing was measured)."""

    system: str
    sets: str
    position_weight: float
    input_weight: float
    gain: float
    clipped: bool
    runs: int
    mean: float | None
    std: float | None
    inputs_inside: float | None
    steps_outside: float | None
    inside_domain: float | None
    reason: str | None = None
    """Why there is no figure (the closed loop diverged), or None."""

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> FeedbackRow:
        return table_record_from_data(cls, data)


@dataclass
class FeedbackFrontier(TableRecord):
    """Every system's LQR rows; ``failures``: systems with no rows, each with its reason."""

    rows: list[FeedbackRow]
    seed: int
    failures: list[dict[str, str]] = field(default_factory=list)

    CSV_COLUMNS = (
        "system",
        "sets",
        "position_weight",
        "input_weight",
        "gain",
        "clipped",
        "runs",
        "mean",
        "std",
        "inputs_inside",
        "steps_outside",
        "inside_domain",
        "reason",
    )

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> FeedbackFrontier:
        return cls(
            rows=[FeedbackRow.from_data(r) for r in data.get("rows", [])],
            seed=int(data.get("seed", 0)),
            failures=list(data.get("failures", [])),
        )

    def csv_rows(self) -> list[list[Any]]:
        return [[getattr(r, c) for c in self.CSV_COLUMNS] for r in self.rows]

    def of(self, system: str) -> list[FeedbackRow]:
        return [r for r in self.rows if r.system == system]

    def best_inside_u(self, system: str) -> FeedbackRow | None:
        """The clipped gain with the lowest tracking error (its inputs never leave U)."""
        rows = [r for r in self.of(system) if r.clipped and r.mean is not None]
        return min(rows, key=lambda r: r.mean) if rows else None  # type: ignore[arg-type, return-value]

    def smallest_gain_reaching(self, system: str, target: float) -> FeedbackRow | None:
        """The unclipped gain of smallest size whose tracking error is at most ``target``."""
        rows = [
            r
            for r in self.of(system)
            if not r.clipped and r.mean is not None and r.steps_outside is not None and r.mean <= target
        ]
        return min(rows, key=lambda r: r.gain) if rows else None

    def explain(self, system: str, target: float) -> str | None:
        """A sentence on whether a feedback inside U reaches ``target`` on ``system`` (None without rows)."""
        best = self.best_inside_u(system)
        reach = self.smallest_gain_reaching(system, target)
        if best is None and reach is None:
            return None
        parts = []
        if reach is not None:
            parts.append(
                f"an LQR reaches {target:g} at |K| {reach.gain:.3g} ({reach.mean:.3g}), with inputs outside U "
                f"at {reach.steps_outside:.0%} of the steps and inside U in {reach.inputs_inside:.0%} of the runs"
            )
        else:
            parts.append(f"no LQR gain tried reaches {target:g}")
        if best is not None:
            verdict = "above" if best.mean is not None and best.mean > target else "at or below"
            parts.append(
                f"clipped to U the best LQR tracks at {best.mean:.3g} (|K| {best.gain:.3g}), "
                f"{verdict} the paper's figure"
            )
        sets = best.sets if best is not None else reach.sets  # type: ignore[union-attr]
        return "; ".join(parts) + f" ({sets} sets; feedback.json)"


def feedback_rows(
    system,
    references,
    seed: int = 0,
    weights: Sequence[tuple[float, float]] = LQR_WEIGHTS,
    horizon: float = 10.0,
    dt: float = 0.01,
    sigma: float = 1.0,
) -> list[FeedbackRow]:
    """Each LQR gain of ``weights``, unclipped and clipped to U, on ``references`` (the
    :class:`~tubeplan.sim.closed_loop.NominalInput` of Table 2's cells, a batch of runs) under
    Table 2's disturbance (seed ``seed + 1``)."""
    from tubeplan.sim.closed_loop import LinearFeedback, simulate
    from tubeplan.sim.disturbances import make_disturbance

    runs = int(np.atleast_2d(references.x0).shape[0])
    noise = make_disturbance("paper", runs, system.p, sigma, horizon, seed=seed + 1)
    position = system.output("position")
    rows = []
    for position_weight, input_weight in weights:
        gain = full_state_lqr(system, position_weight, input_weight)
        for clipped in (False, True):
            law = LinearFeedback(gain)
            row = FeedbackRow(
                system=system.name,
                sets=getattr(system, "sets", "paper"),
                position_weight=float(position_weight),
                input_weight=float(input_weight),
                gain=float(np.abs(gain).max()),
                clipped=clipped,
                runs=runs,
                mean=None,
                std=None,
                inputs_inside=None,
                steps_outside=None,
                inside_domain=None,
            )
            try:
                with np.errstate(all="ignore"):
                    result = simulate(
                        system, clipped_to(system.U, law) if clipped else law, references, noise, horizon, dt
                    )
                    error = result.tracking_error(position)
            except SystemInputError as failure:  # the closed loop diverged: a row without a figure
                row.reason = f"diverged ({failure})"
                rows.append(row)
                continue
            if not np.all(np.isfinite(error)):
                row.reason = "diverged (a tracking error is not finite)"
            else:
                row.mean, row.std = float(np.mean(error)), float(np.std(error))
            row.inputs_inside = float(np.mean(result.inputs_inside(system.U)))
            row.steps_outside = float(np.mean(~system.U.contains(result.u)))
            row.inside_domain = float(np.mean(result.inside_box(system.X, system.dynamics_states)))
            rows.append(row)
    return rows
