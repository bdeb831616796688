"""The paper's Table 2: total position tracking error over 100 runs of the paper's protocol, with
the mean +- std error curves, and which model fills each cell."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tubeplan.paper.data import KNOWN_REFUSALS, METHOD_LABELS, paper_figure
from tubeplan.paper.models import ModelEntry, paper_design, primary_models
from tubeplan.records import TableRecord, table_record_from_data


def _paper_design(row: TrackingRow) -> bool:
    return paper_design(row.method, row.outputs)


def choose_cells(rows: list[TrackingRow]) -> list[TrackingRow]:
    """Mark each (system, method) cell's row: the lowest measured tracking error among the rows
    run on the full protocol (the most runs of that cell), of the paper's design where one such
    row exists (for NN-RCCM-P, z = positions alone), and on the paper's sets where one such row
    exists (a model on corrected sets flies other references); ties by model name. A cell with no measured
    row keeps the provisional one. Every row is kept (the others are listed under the table), and
    the chosen row of a cell with more than one measured model says so in its note."""
    cells: dict[tuple[str, str], list[TrackingRow]] = {}
    for row in rows:
        cells.setdefault((row.system, row.method), []).append(row)
    for group in cells.values():
        measured = [r for r in group if r.mean is not None]
        if not measured:
            continue
        most = max(r.runs for r in measured)
        full = [r for r in measured if r.runs == most]
        pool = [r for r in full if _paper_design(r)] or full
        pool = [r for r in pool if r.sets == "paper"] or pool  # means on other sets fly other references
        best = min(pool, key=lambda r: (r.mean, r.model or ""))
        for row in group:
            row.primary = row is best
        if len(measured) > 1:
            why = f"the lowest of {len(pool)} {best.label} models run {most} times" + (
                " in the paper's design (z = positions)" if any(not _paper_design(r) for r in full) else ""
            )
            if best.sets == "paper" and any(r.sets != "paper" for r in full):
                why += " on the paper's sets (a model on corrected sets is listed below)"
            best.note = f"{best.note}; {why}" if best.note else why
        if best.certificate and best.certificate.startswith("none"):
            # the cell's figure comes from a controller without any tube: say so beside it
            mark = f"its certificate: {best.certificate}"
            best.note = f"{best.note}; {mark}" if best.note else mark
    return rows


def cell_models(entries: list[ModelEntry], table: Table2 | None = None) -> dict[tuple[str, str], ModelEntry]:
    """The model of each (system, method) cell: the one :func:`choose_cells` put in Table 2 where
    the table has it, else the provisional :func:`primary_models` choice; the tube, timing,
    violation and claim sections use these, so every section names the same model per cell."""
    chosen = primary_models(entries)
    if table is not None:
        by_name = {e.name: e for e in entries}
        for row in table.rows:
            if row.primary and row.model in by_name:
                chosen[(row.system, row.method)] = by_name[row.model]
    return chosen


@dataclass
class Curve(TableRecord):
    """The position error ||p(t) - p*(t)|| over the runs: mean and one std at times ``t`` (s)."""

    t: list[float]
    mean: list[float]
    std: list[float]

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> Curve:
        return table_record_from_data(cls, data)


@dataclass
class TrackingRow(TableRecord):
    """One cell of Table 2: ``mean`` / ``std`` of the total position tracking error over ``runs``
    runs (None with a ``reason`` where tubeplan has no figure); the paper's figure beside it
    (``paper_mean`` None: "NA" in the paper, or a system the paper does not have)."""

    system: str
    method: str
    label: str
    model: str | None
    primary: bool
    runs: int
    mean: float | None
    std: float | None
    paper_mean: float | None
    paper_std: float | None
    paper_note: str | None = None
    reason: str | None = None
    note: str | None = None
    certificate: str | None = None
    outputs: list[str] = field(default_factory=list)
    tube_radii: dict[str, float] = field(default_factory=dict)
    tube_exits: dict[str, int] = field(default_factory=dict)
    max_position_deviation: float | None = None
    inside_domain_fraction: float | None = None
    inputs_inside_fraction: float | None = None
    curve: Curve | None = None
    seconds: float | None = None
    sets: str = "paper"
    """The set variant of the model's system (its X, U and references; :mod:`tubeplan.systems.sets`)."""

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> TrackingRow:
        row = table_record_from_data(cls, data)
        if isinstance(row.curve, dict):
            row.curve = Curve.from_data(row.curve)
        return row


@dataclass
class Table2(TableRecord):
    """Table 2 (and the tracking-error figure): the rows and the protocol they were run with."""

    rows: list[TrackingRow]
    seed: int
    horizon: float
    dt: float
    sigma: float
    disturbance: str = "paper"

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> Table2:
        table = table_record_from_data(cls, data)
        table.rows = [TrackingRow.from_data(r) if isinstance(r, dict) else r for r in table.rows]
        return table

    CSV_COLUMNS = (
        "system",
        "method",
        "model",
        "primary",
        "runs",
        "mean",
        "std",
        "paper_mean",
        "paper_std",
        "paper_note",
        "certificate",
        "sets",
        "reason",
        "note",
    )

    def csv_rows(self) -> list[list[Any]]:
        return [[getattr(r, c) for c in self.CSV_COLUMNS] for r in self.rows]

    def cell(self, system: str, method: str) -> TrackingRow | None:
        return next((r for r in self.rows if r.primary and r.system == system and r.method == method), None)


def controller_seconds_per_call(model, calls: int = 30) -> float:
    """Median seconds of one call of ``model``'s numpy controller, one state per call, on the states
    of a tracking run (:func:`tubeplan.evaluate.benchmarks.controller_cost`, as ``tubeplan benchmark
    controller``): what decides whether 100 runs of it fit in ``--quick``."""
    from tubeplan.evaluate.benchmarks import controller_cost

    result = controller_cost({"model": model}, repeats=calls, blocks=1)
    return float(result["model"]["median_s"])


def paper_references(system, runs: int, horizon: float = 10.0, dt: float = 0.01, seed: int = 0) -> Any:
    """The paper's reference trajectories for ``system`` (its generator, seed ``seed``), or the
    exception drawing them raised (e.g. no reference of the arm stays inside the paper's X)."""
    from tubeplan.sim.reference import sample_references

    try:
        return sample_references(system, runs, horizon=horizon, dt=dt, seed=seed)
    except Exception as error:  # noqa: BLE001 - returned, so that each row can carry it
        return error


def references_key(system, runs: int, seed: int) -> tuple:
    """What the references depend on: the system (over its certified domain), runs and seed."""
    return (system.name, tuple(np.round(system.X.low, 12)), tuple(np.round(system.X.high, 12)), runs, seed)


def table2_row(
    system: str,
    method: str,
    model=None,
    entry: ModelEntry | None = None,
    runs: int = 100,
    seed: int = 0,
    horizon: float = 10.0,
    dt: float = 0.01,
    sigma: float = 1.0,
    primary: bool = True,
    reason: str | None = None,
    note: str | None = None,
    curve_points: int = 101,
    references: Any = None,
) -> TrackingRow:
    """One Table 2 cell: the paper's protocol (:func:`tubeplan.evaluate.tracking.run_tracking_experiment`:
    ``runs`` references from the paper's generator with x(0) = x*(0), the piecewise-constant
    disturbance, sigma) with ``model``'s controller; without a model, or where the simulation
    refuses or fails, a row with no figure and its ``reason``.  ``references``: the nominal
    trajectories of :func:`~tubeplan.paper.paper_references` for this system, runs,
    horizon, dt and seed (or the exception drawing them raised), to share them between models."""
    from tubeplan.sim.closed_loop import simulate
    from tubeplan.sim.disturbances import make_disturbance

    paper_mean, paper_std, paper_note = paper_figure(system, method)
    base = TrackingRow(
        system=system,
        method=method,
        label=METHOD_LABELS.get(method, method),
        model=entry.name if entry else None,
        primary=primary,
        runs=runs if model is not None else 0,
        mean=None,
        std=None,
        paper_mean=paper_mean,
        paper_std=paper_std,
        paper_note=paper_note,
        reason=reason,
        note=note,
        certificate=entry.certificate if entry else None,
        outputs=list(entry.outputs) if entry else [],
        sets=entry.sets if entry else "paper",
    )
    if model is None:
        if base.reason is None:
            base.reason = "no model"
        return base
    began = time.perf_counter()
    try:
        if runs < 1:
            raise ValueError(f"runs must be at least 1, got {runs}")
        if sigma > model.sigma + 1e-12:
            raise ValueError(
                f"sigma {sigma:g} exceeds the disturbance bound {model.sigma:g} the model was certified for"
            )
        system_model = model.system
        if references is None:
            references = paper_references(system_model, runs, horizon, dt, seed)
        if isinstance(references, Exception):
            raise references
        nominal = references
        law = model.numpy_controller()
        tube_radii = {name: model.tubes[name].alpha * sigma for name in ("position", "input") if name in model.tubes}
        plant_name = getattr(system_model, "plant_system", None)  # a learned model of a true system (the rope)
        if plant_name:
            from tubeplan.files import load_system

            plant = load_system(plant_name)
            noise = make_disturbance("paper", runs, plant.p, sigma, horizon, seed=seed + 1)
            result = simulate(system_model, law, nominal, noise, horizon, dt, plant=plant)
        else:
            noise = make_disturbance("paper", runs, system_model.p, sigma, horizon, seed=seed + 1)
            result = simulate(system_model, law, nominal, noise, horizon, dt)
        position = system_model.output("position")
        tracking = result.tracking_error(position)
        deviation = result.deviation(position)
        if not np.all(np.isfinite(tracking)):
            raise ValueError("the closed loop diverged (a tracking error is not finite)")
    except Exception as error:  # noqa: BLE001 - one failed row becomes a row with its reason
        base.runs = 0
        base.reason = f"{type(error).__name__}: {str(error).strip()}"
        if "NaN or infinite" in str(error):
            base.reason = f"the closed loop diverged ({str(error).strip()})"
        if system in KNOWN_REFUSALS and "reference" in str(error):
            base.reason += f" ({KNOWN_REFUSALS[system]})"
        base.seconds = time.perf_counter() - began
        return base
    step = max(1, (len(result.t) - 1) // max(1, curve_points - 1))
    base.mean = float(np.mean(tracking))
    base.std = float(np.std(tracking))
    tube_radii = {name: radius for name, radius in tube_radii.items() if math.isfinite(radius)}  # no tube: none
    base.tube_radii = tube_radii
    base.tube_exits = {
        name: int(np.sum(~inside)) for name, inside in result.inside_tubes(system_model, tube_radii).items()
    }
    base.max_position_deviation = float(np.max(result.max_deviation(position)))
    base.inside_domain_fraction = float(np.mean(result.inside_box(system_model.X, system_model.dynamics_states)))
    base.inputs_inside_fraction = float(np.mean(result.inputs_inside(system_model.U)))
    base.curve = Curve(
        t=[float(v) for v in result.t[::step]],
        mean=[float(v) for v in deviation.mean(axis=0)[::step]],
        std=[float(v) for v in deviation.std(axis=0)[::step]],
    )
    base.seconds = time.perf_counter() - began
    return base
