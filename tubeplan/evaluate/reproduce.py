"""The paper's evaluation (NN-RCCM, ICML 2024, section 5) regenerated from tubeplan, as typed records.

Every experiment here is a function of already-loaded models, scenarios and records (no file is
read or written, nothing is printed) and returns a dataclass of plain data with ``to_json`` /
``from_json``; :mod:`tubeplan.plots.reproduce_figures` draws them and
:mod:`tubeplan.commands.reproduce` reads the model files, writes the JSON, CSV, figures and
``REPORT.md``.  The file schemas are documented in ``docs/reproduce.md``.

- :func:`table2_row`: the paper's Table 2, total position tracking error over 100 runs of the
  paper's protocol (the protocol of :func:`tubeplan.evaluate.tracking.run_tracking_experiment`,
  with the mean +- one std error curve kept for the tracking-error figure);
- :func:`tube_sweep`: tube radii over lambda in [0.5, 2.0] from the verifier's per-sample
  requirements (Q is affine in lambda, as ``tubeplan refine --lambdas`` computes them) and, for
  NN-CCM, its CCM tube for all states (:func:`tubeplan.certify.certification.verify.ccm_report`);
- :func:`controller_timing`: :func:`tubeplan.evaluate.benchmarks.controller_cost` of an NN model
  and an RCCM-P geodesic model side by side;
- :func:`violation_record`: C1..C4 violation fractions during training (the recorded history)
  and at test (the recorded verification), with each model's budget-0 / falsifier status;
- :func:`planning_row`: the published PVTOL scenario planned with a model's tube
  (:func:`tubeplan.evaluate.plan_run.run_plan`);
- :func:`unreproduced_claims`, :func:`full_run_estimate`, :func:`render_report`.

Tube radii come only from what the verifier computes: the recorded tubes carry their budget
(budget 0 = the certificate; a positive budget is a statistical statement about random samples,
labelled so), and the lambda sweep is statistical (labelled with its budget and sample count).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from tubeplan.records import ModelRecord, TableRecord, json_safe, table_record_from_data

if TYPE_CHECKING:  # feedback imports this module's records
    from tubeplan.evaluate.feedback import FeedbackFrontier

METHOD_LABELS: dict[str, str] = {"nnccm": "NN-CCM", "nnrccm": "NN-RCCM-P", "rccm": "RCCM-P"}
"""The paper's column names, keyed by the ``method`` a model's recorded config carries."""

METHODS: tuple[str, ...] = ("nnccm", "nnrccm", "rccm")

PAPER_SYSTEMS: dict[str, str] = {"pvtol": "PVTOL", "quadrotor": "Quad.", "neural_lander": "NL", "two_link_arm": "TLPRA"}
"""tubeplan's system names and the paper's row labels (Table 2)."""

PAPER_TABLE2: dict[str, dict[str, tuple[float, float] | None]] = {
    "pvtol": {"nnccm": (0.074, 0.047), "nnrccm": (0.064, 0.042), "rccm": (0.10, 0.05)},
    "quadrotor": {"nnccm": (0.051, 0.026), "nnrccm": (0.032, 0.015), "rccm": (0.16, 0.03)},
    "neural_lander": {"nnccm": (0.008, 0.003), "nnrccm": (0.007, 0.002), "rccm": None},
    "two_link_arm": {"nnccm": (0.034, 0.017), "nnrccm": (0.030, 0.013), "rccm": None},
}
"""The paper's Table 2: total position tracking error, mean and std over 100 runs; None = "NA"
in the paper (RCCM-P is not applicable to NL and TLPRA)."""

PAPER_CONTROLLER_RATIO = 50.0
"""The paper's Fig. 5: NN-RCCM's controller about 50 times cheaper than RCCM-P's."""

DEFAULT_LAMBDAS: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)
"""The paper's range for the tube-size figures (error bars over lambda in [0.5, 2.0])."""

SWEEP_BUDGET = 0.01
"""The lambda sweep's budget: a statistical tube (1% of the uniform samples may violate C1/C2)."""

KNOWN_GAPS: dict[tuple[str, str], str] = {
    ("quadrotor", "rccm"): "no RCCM-P model file: the dense gridded SDP for the quadrotor needs about 4 TB; "
    "recipes/quadrotor_rccm_position_input.yaml makes one by cutting planes (issue 14 item 3)",
    ("neural_lander", "rccm"): "NA in the paper too: RCCM-P needs polynomial dynamics (the ground-effect "
    "network is not)",
    ("two_link_arm", "rccm"): "NA in the paper too: RCCM-P needs polynomial dynamics",
}
"""Why a (system, method) cell has no model, where the project knows; else a generic reason."""

KNOWN_REFUSALS: dict[str, str] = {
    "two_link_arm": "the paper's X0 is a single state on the boundary of X and the equilibrium torque lies on "
    "U's boundary, so no reference of the paper's sets stays inside X and U (models/README.md; "
    "corrected sets: issue 14 item 2)",
}
"""What the project knows about a system whose paper protocol refuses (appended to the reason)."""

DOCUMENTED_TRAINING_S: dict[str, tuple[float, str]] = {
    "pvtol_nnccm_position": (600.0, "models/README.md: about 10 minutes"),
    "pvtol_nnrccm_position_input": (
        (8.4 + 7.5 + 4.0 + 4.0 + 4.5) * 60,
        "models/README.md: 8.4, 7.5, 4.0, 4.0, 4.5 min",
    ),
    "pvtol_nnrccm_position": ((6.1 + 5.6 + 4.0 + 4.0) * 60, "models/README.md: 6.1, 5.6, 4.0, 4.0 min"),
    "pvtol_nnrccm_position_input_cegis": (
        ((8.4 + 7.5 + 4.0 + 4.0 + 4.5) + (5.7 + 10.1 + 10 + 11.5)) * 60,
        "README.md: the 5 pvtol_nnrccm_position_input stages, then 5.7, 10.1, 10, 11.5 min",
    ),
    "pvtol_nnrccm_position_input_short": (600.0, "models/README.md: about 10 minutes on both cores"),
    "neural_lander_nnccm_position": (180.0, "models/README.md: under 3 minutes"),
    "neural_lander_nnrccm_position": (360.0, "models/README.md: under 3 minutes per stage, 2 stages"),
    "quadrotor_nnccm_position": (300.0, "models/README.md: about 5 minutes"),
    "quadrotor_nnrccm_position": (240.0, "models/README.md: about 4 minutes"),
    "two_link_arm_nnccm_position": (360.0, "models/README.md: about 6 minutes"),
    "two_link_arm_nnrccm_position": (120.0, "models/README.md: about 2 minutes"),
    "pvtol_nnrccm_states_xcert": (
        (21 + 25 + 29 + 2.7) * 60,
        "recipes/README.md: 21, 25, 29 min (shared machine), then 2.7 min for the certification stage",
    ),
}
"""Documented training wall times (2-core machine) of the recipes whose model records do not carry
one (the learned methods record epochs, not seconds).  Used for the full-run *estimate* only."""

T = TypeVar("T")


def _finite(value: Any) -> float | None:
    """A float for JSON, or None for a missing, infinite or NaN value ("none")."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


# ----------------------------------------------------------------------------------------------
# Models: what the model files record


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
    def from_json(cls, data: dict[str, Any]) -> ModelEntry:
        return table_record_from_data(cls, data)

    @property
    def label(self) -> str:
        return METHOD_LABELS.get(self.method, self.method)


def budget_label(budget: float | None, record: dict[str, Any] | None = None) -> str:
    """A tube's basis in words: budget 0 is the certificate (proven over the continuum where the
    record's cell certificate says so), a positive budget is statistical."""
    if budget is None:
        return "unverified"
    if float(budget) == 0:
        continuum = ((record or {}).get("verification") or {}).get("continuum")
        if continuum is not None and continuum.get("certified"):
            return "budget 0, proven over the continuum"
        return "budget 0 (every sample and falsifier point; no proof)"
    return f"{100 * float(budget):g}% statistical"


def certificate_of(record: dict[str, Any]) -> str:
    """What a model record's tubes rest on, in words (:func:`tubeplan.evaluate.plan_run.certificate_kind`
    of the record, so it needs no loaded model)."""
    from tubeplan.evaluate.plan_run import certificate_kind

    return certificate_kind(ModelRecord.from_data(record))


def model_entry(name: str, path: str, record: dict[str, Any]) -> ModelEntry | None:
    """The entry of one model record, or None for a file that is not a certified model (the
    Neural Lander's ground-effect network, a record without a method)."""
    config = record.get("config") or {}
    method = config.get("method")
    if method not in METHOD_LABELS or not record.get("system"):
        return None
    tubes = record.get("tubes") or {}
    sigma = float(record.get("sigma") or 1.0)

    def radius(output: str) -> float | None:
        row = tubes.get(output)
        return None if row is None else _finite(float(row["alpha"]) * sigma)

    return ModelEntry(
        name=name,
        path=path,
        system=str(record["system"]),
        method=str(method),
        outputs=list(config.get("outputs") or []),
        lam=_finite(record.get("lam")),
        tube_budget=_finite(record.get("tube_budget")),
        certificate=certificate_of(record),
        position_tube=radius("position"),
        input_tube=radius("input"),
        sets=str(config.get("sets") or "paper"),
    )


def _preference(entry: ModelEntry) -> tuple:
    """Which model is flown first for a Table 2 cell (the provisional cell, before
    :func:`choose_cells` picks among the measured rows): for NN-RCCM-P the paper's design
    (z = positions alone) first; then the shortest file name (the base recipe), then by name."""
    paper_design = entry.outputs == ["position"] if entry.method == "nnrccm" else True
    return (not paper_design, len(entry.name), entry.name)


def primary_models(entries: list[ModelEntry]) -> dict[tuple[str, str], ModelEntry]:
    """The model of each (system, method) cell of Table 2 (see :func:`_preference`)."""
    chosen: dict[tuple[str, str], ModelEntry] = {}
    for entry in sorted(entries, key=_preference):
        chosen.setdefault((entry.system, entry.method), entry)
    return chosen


def _paper_design(row: TrackingRow) -> bool:
    return row.outputs == ["position"] if row.method == "nnrccm" else True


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


def reported_systems(systems: list[str], entries: list[ModelEntry]) -> list[str]:
    """The systems the report has rows for when none were named: every system of the paper's
    Table 2, and any other only where it has a model (the rope's controllers are trained on the
    learned ``rope``, so ``rope_true`` would be a row of "none")."""
    return [s for s in systems if s in PAPER_TABLE2 or any(e.system == s for e in entries)]


def missing_reason(system: str, method: str, models_dir: str) -> str:
    return KNOWN_GAPS.get((system, method), f"no {METHOD_LABELS.get(method, method)} model of {system} in {models_dir}")


# ----------------------------------------------------------------------------------------------
# Table 2 and the tracking-error curves


@dataclass
class Curve(TableRecord):
    """The position error ||p(t) - p*(t)|| over the runs: mean and one std at times ``t`` (s)."""

    t: list[float]
    mean: list[float]
    std: list[float]

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Curve:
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
    def from_json(cls, data: dict[str, Any]) -> TrackingRow:
        row = table_record_from_data(cls, data)
        if isinstance(row.curve, dict):
            row.curve = Curve.from_json(row.curve)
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
    def from_json(cls, data: dict[str, Any]) -> Table2:
        table = table_record_from_data(cls, data)
        table.rows = [TrackingRow.from_json(r) if isinstance(r, dict) else r for r in table.rows]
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


def paper_figure(system: str, method: str) -> tuple[float | None, float | None, str | None]:
    """The paper's Table 2 cell: (mean, std, note); note "NA" or "not in the paper"."""
    if system not in PAPER_TABLE2:
        return None, None, "not in the paper"
    cell = PAPER_TABLE2[system].get(method)
    return (None, None, "NA") if cell is None else (cell[0], cell[1], None)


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
    trajectories of :func:`~tubeplan.evaluate.reproduce.paper_references` for this system, runs,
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
        tube_radii = {
            name: float(model.tubes[name]["alpha"]) * sigma for name in ("position", "input") if name in model.tubes
        }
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


# ----------------------------------------------------------------------------------------------
# Tube sizes over lambda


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
    def from_json(cls, data: dict[str, Any]) -> TubeSweep:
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
    def from_json(cls, data: dict[str, Any]) -> TubeFigure:
        figure = table_record_from_data(cls, data)
        figure.sweeps = [TubeSweep.from_json(s) if isinstance(s, dict) else s for s in figure.sweeps]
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
            radii.append(_finite(report["tubes"][str(budget)]["tube_all_states"]))
        ccm = (record.get("verification") or {}).get("ccm") or {}
        recorded = ((ccm.get("tubes") or {}).get(str(float(entry.tube_budget or 0.01))) or {}).get("tube_all_states")
        return [
            TubeSweep(
                quantity="all_states_ccm",
                radii=radii,
                recorded_radius=_finite(recorded),
                recorded_basis=f"CCM tube for all states, {basis}",
                **common,
            )
        ]
    by_lam, _, _, _ = requirements_in_chunks(model, fresh, lams, ["position", "input"])
    sweeps = []
    for output, recorded in (("position", entry.position_tube), ("input", entry.input_tube)):
        radii = [_finite(certified_tube(by_lam[lam].subset(uniform), output, budget).alpha * sigma) for lam in lams]
        sweeps.append(TubeSweep(quantity=output, radii=radii, recorded_radius=recorded, recorded_basis=basis, **common))
    return sweeps


# ----------------------------------------------------------------------------------------------
# Controller execution time


@dataclass
class TimingRow(TableRecord):
    label: str
    model: str
    kind: str
    median_s: float | None
    p10_s: float | None
    p90_s: float | None
    note: str | None = None

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TimingRow:
        return table_record_from_data(cls, data)


@dataclass
class ControllerTiming(TableRecord):
    """Seconds per controller call, measured side by side in one run
    (:func:`tubeplan.evaluate.benchmarks.controller_cost`), and the geodesic controller's median
    over each NN row's (``ratio_numpy``, ``ratio_torch``) against the paper's 50."""

    system: str
    calls: int
    rows: list[TimingRow]
    ratio_numpy: float | None
    ratio_torch: float | None
    paper_ratio: float = PAPER_CONTROLLER_RATIO
    reason: str | None = None

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ControllerTiming:
        timing = table_record_from_data(cls, data)
        timing.rows = [TimingRow.from_json(r) if isinstance(r, dict) else r for r in timing.rows]
        return timing

    CSV_COLUMNS = ("system", "label", "model", "kind", "median_s", "p10_s", "p90_s", "note")

    def csv_rows(self) -> list[list[Any]]:
        return [[self.system, r.label, r.model, r.kind, r.median_s, r.p10_s, r.p90_s, r.note] for r in self.rows]


def controller_timing(
    nn_model, nn_entry: ModelEntry, rccm_model, rccm_entry: ModelEntry, repeats: int = 2000
) -> ControllerTiming:
    """NN numpy, NN torch (and ONNX where onnxruntime is installed) and the RCCM-P geodesic
    controller on the same states, taking turns in blocks (one run: the same machine state)."""
    from tubeplan.evaluate.benchmarks import controller_cost

    result = controller_cost({nn_entry.name: nn_model, rccm_entry.name: rccm_model}, repeats=repeats)
    rows = []
    for key, kind, label, name in (
        (nn_entry.name, "numpy", f"{nn_entry.label} (numpy)", nn_entry.name),
        (f"{nn_entry.name} (torch)", "torch", f"{nn_entry.label} (torch)", nn_entry.name),
        (f"{nn_entry.name} (onnx)", "onnx", f"{nn_entry.label} (ONNX)", nn_entry.name),
        (rccm_entry.name, "geodesic", f"{rccm_entry.label} (geodesic)", rccm_entry.name),
    ):
        row = result.get(key)
        if row is None:
            continue
        if "unavailable" in row:
            rows.append(TimingRow(label, name, kind, None, None, None, note=str(row["unavailable"])))
            continue
        rows.append(TimingRow(label, name, kind, float(row["median_s"]), float(row["p10_s"]), float(row["p90_s"])))
    by_kind = {r.kind: r.median_s for r in rows}
    geodesic = by_kind.get("geodesic")

    def ratio(kind: str) -> float | None:
        other = by_kind.get(kind)
        return None if geodesic is None or not other else geodesic / other

    return ControllerTiming(
        system=nn_entry.system,
        calls=int(result["calls"]),
        rows=rows,
        ratio_numpy=ratio("numpy"),
        ratio_torch=ratio("torch"),
    )


# ----------------------------------------------------------------------------------------------
# Violation fractions (training and test) and budget-0 status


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
    def from_json(cls, data: dict[str, Any]) -> ViolationRecord:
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
        return [_finite(next((e[k] for k in keys if e.get(k) is not None), None)) for e in history]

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
        test_c1=_finite((at_budget or {}).get("c1_violation")),
        test_c2=_finite((at_budget or {}).get("c2_violation")),
        test_q_indefinite=_finite(verification.get("q_not_negative_fraction")),
        test_q_indefinite_boundary=_finite(verification.get("q_not_negative_fraction_boundary")),
        test_c3=_finite(verification.get("c3_violation_fraction")),
        test_c4_max_abs=_finite(verification.get("c4_max_abs")),
        test_samples=verification.get("samples"),
        tube_budget=budget,
        budget0_certified=budget0.get("certified"),
        q_failures_random=budget0.get("q_failures_random"),
        q_failures_falsifier=budget0.get("q_failures_falsifier"),
        falsifier_points=falsifier.get("points"),
        continuum_certified=None if continuum is None else bool(continuum.get("certified")),
        certificate=entry.certificate,
    )


# ----------------------------------------------------------------------------------------------
# Motion planning: the published PVTOL scenario at sigma = 1


@dataclass
class PlanningRow(TableRecord):
    """The published scenario with one model's tube: ``status`` "solved" (then ``plan`` is the
    plan record of :func:`tubeplan.evaluate.plan_run.run_plan`), "goal_unsafe" (the goal lies in
    an obstacle inflated by the tube), or the planner's failure status, with its ``reason``."""

    label: str
    model: str
    tube_kind: str
    position_tube: float | None
    status: str
    reason: str | None
    certificate: str
    final_time: float | None = None
    min_clearance: float | None = None
    closed_loop_runs: int = 0
    max_position_deviation: float | None = None
    tube_exits: int | None = None
    collisions: int | None = None
    seconds: float | None = None
    plan: dict[str, Any] | None = None

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PlanningRow:
        return table_record_from_data(cls, data)


@dataclass
class PlanningFigure(TableRecord):
    scenario_file: str
    scenario: dict[str, Any]
    sigma: float
    rows: list[PlanningRow]

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PlanningFigure:
        figure = table_record_from_data(cls, data)
        figure.rows = [PlanningRow.from_json(r) if isinstance(r, dict) else r for r in figure.rows]
        return figure


def ccm_tube(entry: ModelEntry, record: dict[str, Any]) -> float | None:
    """An NN-CCM record's CCM tube for all states at its budget (None where it has none)."""
    ccm = (record.get("verification") or {}).get("ccm") or {}
    key = str(float(entry.tube_budget if entry.tube_budget is not None else 0.01))
    return _finite(((ccm.get("tubes") or {}).get(key) or {}).get("tube_all_states"))


def planning_ccm_entry(
    entries: list[ModelEntry], records: dict[str, dict[str, Any]], cell: ModelEntry | None
) -> ModelEntry | None:
    """The PVTOL NN-CCM model of the planning figure: the Table 2 cell's where it has a CCM tube,
    else the PVTOL NN-CCM model with the smallest finite CCM tube (the paper's figure compares
    the planner against NN-CCM's *tube*, which a controller without a certificate does not have)."""
    if cell is not None and ccm_tube(cell, records[cell.name]) is not None:
        return cell
    tubed = [
        (tube, e.name, e)
        for e in entries
        if e.system == "pvtol" and e.method == "nnccm" and (tube := ccm_tube(e, records[e.name])) is not None
    ]
    return min(tubed)[2] if tubed else cell


def ccm_planning_row(scenario, source: str, entry: ModelEntry, record: dict[str, Any]) -> PlanningRow:
    """NN-CCM with its own tube (the CCM tube for all states, the paper's NN-CCM tube): whether
    the start and goal lie clear of the obstacles inflated by it (:func:`check_geometry`)."""
    from tubeplan.scenario import ScenarioError, check_geometry

    tube = ccm_tube(entry, record)
    row = PlanningRow(
        label=f"{entry.label} (CCM tube for all states)",
        model=entry.name,
        tube_kind=f"CCM tube sqrt(w_bar / w_lb) eps / lambda, {budget_label(entry.tube_budget)}",
        position_tube=None if tube is None else tube * float(scenario.sigma),
        status="solvable",
        reason=None,
        certificate=entry.certificate,
    )
    if tube is None:
        row.status, row.reason = "no_tube", "the record has no CCM tube at its budget"
        return row
    inflation = tube * float(scenario.sigma) + scenario.vehicle_radius
    problems = []
    # the goal alone (as the start of a copy), then the scenario as given (start first)
    for name, candidate in (("goal", scenario.model_copy(update={"start": scenario.goal})), ("start", scenario)):
        try:
            check_geometry(candidate, inflation, source)
        except ScenarioError as error:
            problems.append((name, str(error).replace("'start.position'", f"'{name}.position'")))
    unsafe = list(dict.fromkeys(name for name, _ in problems))
    if not problems:
        row.reason = "start and goal clear of the inflated obstacles (not planned: NN-CCM gives no input tube)"
    else:
        row.status = "goal_unsafe" if "goal" in unsafe else "start_unsafe"
        row.reason = "; ".join(dict.fromkeys(message for _, message in problems))
    return row


def planning_row(scenario, source: str, model, entry: ModelEntry, closed_loop: bool = True) -> PlanningRow:
    """The scenario planned (and flown in closed loop) with ``model``'s recorded position and
    input tubes (:func:`tubeplan.evaluate.plan_run.run_plan`); a rejected scenario or a failed
    plan becomes a row with its reason."""
    from tubeplan.evaluate.plan_run import run_plan
    from tubeplan.scenario import ScenarioError

    began = time.perf_counter()
    tube = None if entry.position_tube is None else entry.position_tube * float(scenario.sigma)
    row = PlanningRow(
        label=f"{entry.label} (position tube, {budget_label(entry.tube_budget)})",
        model=entry.name,
        tube_kind=f"recorded position tube, {budget_label(entry.tube_budget, model.record)}",
        position_tube=tube,
        status="failed",
        reason=None,
        certificate=entry.certificate,
    )
    try:
        result = run_plan(scenario, model, Path(entry.path), source, closed_loop=closed_loop)
    except ScenarioError as error:
        row.status = "goal_unsafe" if "'goal" in str(error) else "rejected"
        row.reason = str(error)
        row.seconds = time.perf_counter() - began
        return row
    except Exception as error:  # noqa: BLE001 - a solver failure is a row, not the end of the run
        row.reason = f"{type(error).__name__}: {error}"
        row.seconds = time.perf_counter() - began
        return row
    plan: dict[str, Any] = result.to_data()
    row.status = str(plan["status"])
    row.reason = plan.get("reason")
    row.plan = plan
    if plan.get("nominal"):
        row.final_time = _finite(plan["nominal"]["final_time"])
        row.min_clearance = _finite(plan.get("min_clearance"))
    loop = plan.get("closed_loop") or {}
    kinds = loop.get("kinds") or {}
    if kinds:
        row.closed_loop_runs = int(loop.get("runs_per_kind", 0)) * len(kinds)
        row.max_position_deviation = _finite(max(k["max_position_deviation"] for k in kinds.values()))
        row.tube_exits = int(sum(k["position_tube_exits"] + k["input_tube_exits"] for k in kinds.values()))
        row.collisions = int(loop.get("collisions", 0))
    row.seconds = time.perf_counter() - began
    return row


# ----------------------------------------------------------------------------------------------
# Claims of the paper, measured


@dataclass
class Claim(TableRecord):
    """A claim of the paper beside what tubeplan measures; ``verdict``: "reproduced",
    "not reproduced" or "not measured"; ``reason`` says why where it is not reproduced."""

    claim: str
    paper: str
    tubeplan: str
    verdict: str
    reason: str
    source: str

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Claim:
        return table_record_from_data(cls, data)


def fmt(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "none"
    return f"{value:.{digits}g}"


def _feedback_reason(feedback: FeedbackFrontier | None, row: TrackingRow, protocol: str, gap: bool = True) -> str:
    """Why a Table 2 cell is behind the paper, from the linear-feedback frontier of the same
    protocol: whether any feedback that stays inside U reaches the paper's figure there."""
    if feedback is None or row.paper_mean is None:
        return protocol + ("; closing it is issue 14 item 2" if gap else "")
    explained = feedback.explain(row.system, row.paper_mean)
    if explained is None:
        return protocol + ("; closing it is issue 14 item 2" if gap else "")
    best = feedback.best_inside_u(row.system)
    inside = (
        f"; this cell's model keeps its inputs inside U in {row.inputs_inside_fraction:.0%} of the runs"
        if row.inputs_inside_fraction is not None
        else ""
    )
    if best is not None and best.mean is not None and best.mean > row.paper_mean:
        return f"; no linear feedback that stays inside U reaches the paper's figure here: {explained}{inside}"
    return f"; a linear feedback inside U does reach it here ({explained}){inside}" + (
        ", so the gap is in the trained model; closing it is issue 14 item 2" if gap else ""
    )


def unreproduced_claims(
    table: Table2 | None,
    tubes: TubeFigure | None,
    timing: list[ControllerTiming],
    violations: list[ViolationRecord],
    entries: list[ModelEntry],
    tolerance: float = 0.10,
    planning: PlanningFigure | None = None,
    records: dict[str, dict[str, Any]] | None = None,
    feedback: FeedbackFrontier | None = None,
) -> list[Claim]:
    """The paper's claims beside tubeplan's measurements (from the records made in this run and
    the model files' recorded verification); the ones tubeplan does not reproduce stay, as
    measured, with the reason."""
    claims: list[Claim] = []
    primary = cell_models(entries, table)
    pvtol_nn = primary.get(("pvtol", "nnrccm"))
    if pvtol_nn is not None:
        claims.append(
            Claim(
                claim="PVTOL NN-RCCM-P position tube 0.788 (the paper's public code checkpoint)",
                paper="0.788",
                tubeplan=f"{fmt(pvtol_nn.position_tube)} ({pvtol_nn.name}: {budget_label(pvtol_nn.tube_budget)}; "
                f"certificate: {pvtol_nn.certificate})",
                verdict="not reproduced",
                reason="the checkpoint's own conditions fail at about 96% of samples (measured by the project with "
                "an independent checker, docs/design.md section 9): 0.788 is not backed by the matrix "
                "inequalities it claims; tubeplan's figure is its verifier's, with its budget",
                source="docs/design.md section 9; models/README.md",
            )
        )
    learned = [e for e in entries if e.method in ("nnccm", "nnrccm")]
    budget0 = [e.name for e in learned if e.tube_budget == 0 and "none" not in e.certificate]
    claims.append(
        Claim(
            claim="learned tubes hold for all states (the paper's certificate from pointwise training)",
            paper="a tube for every learned model",
            tubeplan=f"{len(budget0)} of {len(learned)} learned models have a budget-0 tube "
            f"({', '.join(budget0) or 'none'}); the others are statistical (1%)",
            verdict="not reproduced" if len(budget0) < len(learned) else "reproduced",
            reason="the gradient falsifier finds points where Q is not negative definite (docs/design.md section "
            "11); a budget-0 tube is the largest requirement over 10^6 samples and the falsifier's "
            "points, not a proof over the continuum",
            source="each model file's recorded verification (budget0, falsifier)",
        )
    )
    if table is not None:
        anchor = table.cell("pvtol", "nnrccm")
        protocol = ""
        if (
            anchor is not None
            and anchor.mean is not None
            and anchor.paper_mean is not None
            and abs(anchor.mean - anchor.paper_mean) <= tolerance * anchor.paper_mean
        ):
            protocol = (
                f"; the same protocol gives the paper's PVTOL NN-RCCM-P figure ({anchor.mean:.3g} against "
                f"{anchor.paper_mean:g}), so the gap is in the trained model, not the protocol"
            )
        for row in table.rows:
            if not row.primary or row.paper_mean is None:
                continue

            def cell_claim(verdict: str, reason: str, row: TrackingRow = row) -> Claim:
                measured = (
                    "none" if row.mean is None else f"{row.mean:.3g} +- {row.std:.2g} ({row.runs} runs, {row.model})"
                )
                return Claim(
                    claim=f"Table 2, {PAPER_SYSTEMS.get(row.system, row.system)} {row.label}",
                    paper=f"{row.paper_mean:g} +- {row.paper_std:g}",
                    tubeplan=measured,
                    verdict=verdict,
                    reason=reason,
                    source="table2.json",
                )

            if row.mean is None:
                reason = (row.reason or "no figure") + _feedback_reason(feedback, row, "", gap=False)
                claims.append(cell_claim("not reproduced", reason))
            elif row.mean <= row.paper_mean * (1 + tolerance) and (row.certificate or "").startswith("none"):
                reason = f"matched only by a controller without a certificate ({row.model}: {row.certificate})"
                claims.append(cell_claim("reproduced", reason))
            elif row.mean > row.paper_mean * (1 + tolerance):
                reason = (
                    "tubeplan's model tracks worse than the paper's (more than 10% above it)"
                    + _feedback_reason(feedback, row, protocol)
                    + (f"; {row.note}" if row.note else "")
                )
                claims.append(cell_claim("not reproduced", reason))
        for system, method in (("neural_lander", "nnrccm"), ("neural_lander", "nnccm")):
            cell = table.cell(system, method)
            if cell is not None and cell.mean is not None and cell.inputs_inside_fraction is not None:
                claims.append(
                    Claim(
                        claim=f"Neural Lander {METHOD_LABELS[method]} tracking inside the paper's sets",
                        paper="X and U of the paper's appendix",
                        tubeplan=f"inputs inside U in {cell.inputs_inside_fraction:.0%} of the runs",
                        verdict="not reproduced" if cell.inputs_inside_fraction < 1 else "reproduced",
                        reason="hovering needs a_z = 9.8 and the paper's U caps a_z at 9: the paper's sets are "
                        "inconsistent (issue 14 item 2)",
                        source="table2.json (inputs_inside_fraction)",
                    )
                )
    if tubes is not None:
        for sweep in tubes.sweeps:
            if sweep.quantity != "position" or sweep.method != "nnrccm":
                continue
            missing = [lam for lam, r in zip(sweep.lambdas, sweep.radii) if r is None]
            if missing:
                claims.append(
                    Claim(
                        claim=f"{sweep.system} NN-RCCM-P position tubes over lambda in [0.5, 2.0]",
                        paper="a tube at every lambda (error bars over the range)",
                        tubeplan=f"{sweep.model}: a tube at {len(sweep.available)} of {len(sweep.lambdas)} rates "
                        f"(none at {', '.join(f'{lam:g}' for lam in missing)}; {100 * sweep.budget:g}% "
                        f"statistical, {sweep.samples} samples)",
                        verdict="not reproduced",
                        reason="the shipped model was trained at one rate; at the rates above it C1/C2 fail at more "
                        "than the budget (the paper trains a model per rate; the full run does not either)",
                        source="tubes.json",
                    )
                )
    for t in timing:
        if t.ratio_torch is None and t.ratio_numpy is None:
            continue
        within = t.ratio_torch is not None and 0.5 * t.paper_ratio <= t.ratio_torch <= 2 * t.paper_ratio
        claims.append(
            Claim(
                claim=f"{t.system}: NN-RCCM controller about 50 times cheaper than RCCM-P's geodesic controller",
                paper="about 50x (i7-1065G7)",
                tubeplan=f"{fmt(t.ratio_torch)}x against the torch NN controller, {fmt(t.ratio_numpy)}x against "
                f"numpy ({t.calls} calls)",
                verdict="reproduced" if within else "not reproduced",
                reason="measured on a shared 2-core machine (noisy); the numpy controller is tubeplan's fast path, "
                "the torch one is closest to the paper's implementation"
                + (
                    "; this RCCM-P model's geodesic needs no NLP (a constant metric: the straight line, in closed "
                    "form), so it is as cheap as the network"
                    if (t.ratio_numpy or 0) < 2
                    else ""
                ),
                source="controller_time.json",
            )
        )
    records = records or {}
    for system in sorted({e.system for e in entries}):
        nn, ccm = primary.get((system, "nnrccm")), primary.get((system, "nnccm"))
        if nn is None or ccm is None:
            continue
        ccm_tube = _finite(
            ((((records.get(ccm.name) or {}).get("verification") or {}).get("ccm") or {}).get("tubes") or {})
            .get(str(float(ccm.tube_budget or 0.01)), {})
            .get("tube_all_states")
        )
        if nn.position_tube is not None and ccm_tube is not None:
            claims.append(
                Claim(
                    claim=f"{system}: NN-RCCM-P's position tube much smaller than NN-CCM's tube",
                    paper="much smaller (its Fig. 3)",
                    tubeplan=f"{fmt(nn.position_tube)} ({nn.name}, {budget_label(nn.tube_budget)}) against "
                    f"NN-CCM's CCM tube for all states {fmt(ccm_tube)} ({ccm.name}, {budget_label(ccm.tube_budget)})",
                    verdict="reproduced" if nn.position_tube < ccm_tube else "not reproduced",
                    reason="both from the recorded verification; neither is a budget-0 certificate unless it says so",
                    source="the model files' recorded verification",
                )
            )
        if ccm.input_tube is not None:
            claims.append(
                Claim(
                    claim=f"{system}: NN-CCM cannot provide control (input) tubes",
                    paper="no input tube for NN-CCM",
                    tubeplan=f"tubeplan's RCCM verifier on NN-CCM's networks: input tube {fmt(ccm.input_tube)}, "
                    f"position {fmt(ccm.position_tube)} ({budget_label(ccm.tube_budget)})",
                    verdict="not reproduced",
                    reason="the verifier computes tubes for any metric and controller pair (the L-infinity gain of the "
                    "closed loop), whichever method trained them; NN-CCM's are large, not absent",
                    source="the model file's recorded verification",
                )
            )
        by_model = {v.model: v for v in violations}
        v_nn, v_ccm = by_model.get(nn.name), by_model.get(ccm.name)
        if (
            v_nn is not None
            and v_ccm is not None
            and v_nn.test_q_indefinite is not None
            and v_ccm.test_q_indefinite is not None
        ):
            low, high = sorted([v_nn.test_q_indefinite, v_ccm.test_q_indefinite])
            same = high <= 3 * low or high < 1e-4
            claims.append(
                Claim(
                    claim=f"{system}: NN-RCCM-P breaches its inequalities about as often as NN-CCM",
                    paper="almost the same frequency of certificate breaches (its Fig. 6)",
                    tubeplan=f"Q not negative definite at {100 * v_nn.test_q_indefinite:.3g}% ({nn.name}) and "
                    f"{100 * v_ccm.test_q_indefinite:.3g}% ({ccm.name}) of the fresh uniform samples",
                    verdict="reproduced" if same else "not reproduced",
                    reason="the same verifier on both; 'about the same' read as within a factor 3, or both below 0.01%",
                    source="violations.json",
                )
            )
    if table is not None:
        inside = [r for r in table.rows if r.mean is not None and r.tube_radii]
        exits = sum(sum(r.tube_exits.values()) for r in inside)
        if inside:
            claims.append(
                Claim(
                    claim="the tracking error stays inside the tubes",
                    paper="within the pre-computed bounds",
                    tubeplan=f"{exits} tube exits over {sum(r.runs for r in inside)} runs of {len(inside)} models",
                    verdict="reproduced" if exits == 0 else "not reproduced",
                    reason="the recorded position and input tubes (with their budgets) against every run's largest "
                    "deviation",
                    source="table2.json (tube_exits)",
                )
            )
    if planning is not None:
        ccm_rows = [r for r in planning.rows if r.label.startswith("NN-CCM (CCM tube")]
        nn_rows = [r for r in planning.rows if r.label.startswith("NN-RCCM-P")]
        if ccm_rows and nn_rows:
            ok = ccm_rows[0].status == "goal_unsafe" and nn_rows[0].status == "solved" and not nn_rows[0].tube_exits
            claims.append(
                Claim(
                    claim="PVTOL planning: NN-CCM's tube makes the goal unsafe, NN-RCCM-P plans and flies",
                    paper="its Fig. 7",
                    tubeplan=f"NN-CCM ({fmt(ccm_rows[0].position_tube)}): {ccm_rows[0].status}; NN-RCCM-P "
                    f"({fmt(nn_rows[0].position_tube)}, {nn_rows[0].model}): {nn_rows[0].status}, "
                    f"{nn_rows[0].closed_loop_runs} closed-loop runs, {nn_rows[0].tube_exits} tube exits",
                    verdict="reproduced" if ok else "not reproduced",
                    reason="NN-RCCM-P's tubes here are statistical (1%), not a budget-0 certificate; the plan says "
                    "'not certified'",
                    source="motion_planning.json",
                )
            )
    rccm = primary.get(("pvtol", "rccm"))
    if rccm is not None:
        claims.append(
            Claim(
                claim="PVTOL RCCM-P tubes (Zhao et al. 2022, SOS on polynomial-approximated dynamics)",
                paper="0.571 / 0.569 (position / input)",
                tubeplan=f"{fmt(rccm.position_tube)} / {fmt(rccm.input_tube)} ({rccm.name}: {rccm.certificate})",
                verdict="reproduced"
                if rccm.position_tube is not None and abs(rccm.position_tube - 0.571) < 0.03
                else "not reproduced",
                reason="tubeplan's gridded SDP with a cell certificate for the true sin and cos",
                source="the model file's recorded verification",
            )
        )
    return claims


# ----------------------------------------------------------------------------------------------
# The full run: how long retraining every recipe takes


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
    def from_json(cls, data: dict[str, Any]) -> RecipeEstimate:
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
    def from_json(cls, data: dict[str, Any]) -> FullRunEstimate:
        estimate = table_record_from_data(cls, data)
        estimate.recipes = [RecipeEstimate.from_json(r) if isinstance(r, dict) else r for r in estimate.recipes]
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
    records: dict[str, dict[str, Any]],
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
        record = records.get(model_name) or {}
        sample_epochs = _sample_epochs(recipe)
        training: float | None = None
        basis = ""
        sdp = record.get("sdp") or {}
        if sdp.get("solves"):
            training = float(sum(float(s.get("seconds", 0.0)) for s in sdp["solves"]))
            basis = "recorded SDP solve seconds"
        elif name in DOCUMENTED_TRAINING_S:
            training, basis = DOCUMENTED_TRAINING_S[name]
        verification = record.get("verification") or {}
        verify_s = _finite((verification.get("seconds") or {}).get("total"))
        continuum = verification.get("continuum") or {}
        if continuum.get("seconds") is not None and verify_s is not None:
            verify_s += float(continuum["seconds"])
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
            basis = "no recorded or documented training time"
        else:
            total += training
        if verify_s is not None:
            total += verify_s
            basis += "; recorded verification seconds"
        rows.append(
            RecipeEstimate(
                recipe=name,
                model=recipe.model,
                stages=len(recipe.stages),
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


# ----------------------------------------------------------------------------------------------
# The report


@dataclass
class FigureFile(TableRecord):
    """A table or figure of the report: its files, the command that made it, the paper's figure."""

    title: str
    files: list[str]
    command: str
    paper: str

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> FigureFile:
        return table_record_from_data(cls, data)


def plus_minus(mean: float | None, std: float | None) -> str:
    if mean is None:
        return "none"
    return f"{mean:.3g} +- {std:.2g}" if std is not None else f"{mean:.3g}"


def table2_markdown(table: Table2) -> list[str]:
    """Table 2 as the paper lays it out (primary rows), ours beside the paper's."""
    systems = list(dict.fromkeys(r.system for r in table.rows))
    lines = [
        "| system | " + " | ".join(f"{METHOD_LABELS[m]}: paper | {METHOD_LABELS[m]}: tubeplan" for m in METHODS) + " |",
        "|---|" + "---:|---:|" * len(METHODS),
    ]
    notes = []
    for system in systems:
        cells = []
        for method in METHODS:
            row = table.cell(system, method)
            if row is None:
                cells += ["-", "-"]
                continue
            paper = row.paper_note if row.paper_mean is None else f"{row.paper_mean:g} +- {row.paper_std:g}"
            if row.mean is None:
                ours = "none"
                notes.append(f"{PAPER_SYSTEMS.get(system, system)} {row.label}: none ({row.reason})")
            else:
                sets = f", {row.sets} sets" if row.sets != "paper" else ""
                ours = f"{plus_minus(row.mean, row.std)} ({row.runs} runs{sets})"
                if row.note:
                    notes.append(f"{PAPER_SYSTEMS.get(system, system)} {row.label}: {row.note}")
            cells += [str(paper), ours]
        lines.append(f"| {PAPER_SYSTEMS.get(system, system)} | " + " | ".join(cells) + " |")
    lines.append("")
    lines += [f"- {note}" for note in notes]
    return lines


def table2_text(table: Table2) -> str:
    """Table 2 for a terminal (ours vs paper, one line per cell)."""
    out = [
        f"Table 2: total position tracking error, mean +- std (paper's protocol, sigma {table.sigma:g}, "
        f"seed {table.seed})",
        f"  {'system':<14} {'method':<10} {'paper':>16} {'tubeplan':>18}  model / reason",
    ]
    for row in table.rows:
        if not row.primary:
            continue
        paper = row.paper_note if row.paper_mean is None else f"{row.paper_mean:g} +- {row.paper_std:g}"
        ours = "none" if row.mean is None else f"{row.mean:.4f} +- {row.std:.4f}"
        tail = (
            f"{row.model} ({row.runs} runs{'; ' + row.note if row.note else ''})"
            if row.mean is not None
            else f"{row.reason}"
        )
        out.append(f"  {row.system:<14} {row.label:<10} {paper!s:>16} {ours:>18}  {tail}")
    return "\n".join(out)


@dataclass
class ReproduceReport(TableRecord):
    """Everything one ``tubeplan reproduce`` run made (report.json), for REPORT.md."""

    mode: str
    systems: list[str]
    seed: int
    models_dir: str
    entries: list[ModelEntry]
    table2: Table2 | None
    tubes: TubeFigure | None
    timing: list[ControllerTiming]
    violations: list[ViolationRecord]
    planning: PlanningFigure | None
    claims: list[Claim]
    estimate: FullRunEstimate | None
    figures: list[FigureFile]
    seconds: dict[str, float]
    notes: list[str] = field(default_factory=list)
    provenance: dict[str, Any] = field(default_factory=dict)
    feedback: FeedbackFrontier | None = None
    """The linear-feedback frontier of Table 2's protocol (:mod:`tubeplan.evaluate.feedback`)."""

    def to_json(self) -> dict[str, Any]:
        data = json_safe(dataclasses.asdict(self))
        if self.planning is not None:  # the plan records live in their own files
            for row in data["planning"]["rows"]:
                row["plan"] = None
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ReproduceReport:
        report = table_record_from_data(cls, data)
        report.entries = [ModelEntry.from_json(e) for e in data.get("entries", [])]
        report.table2 = Table2.from_json(data["table2"]) if data.get("table2") else None
        report.tubes = TubeFigure.from_json(data["tubes"]) if data.get("tubes") else None
        report.timing = [ControllerTiming.from_json(t) for t in data.get("timing", [])]
        report.violations = [ViolationRecord.from_json(v) for v in data.get("violations", [])]
        report.planning = PlanningFigure.from_json(data["planning"]) if data.get("planning") else None
        report.claims = [Claim.from_json(c) for c in data.get("claims", [])]
        report.estimate = FullRunEstimate.from_json(data["estimate"]) if data.get("estimate") else None
        report.figures = [FigureFile.from_json(f) for f in data.get("figures", [])]
        if data.get("feedback"):
            from tubeplan.evaluate.feedback import FeedbackFrontier

            report.feedback = FeedbackFrontier.from_json(data["feedback"])
        return report


def minutes_text(seconds: float | None) -> str:
    return "unknown" if seconds is None else f"{seconds / 60:.1f} min"


def _share(value: float | None, digits: int = 0) -> str:
    """A share as a percentage, '-' where nothing was measured."""
    return "-" if value is None else f"{value:.{digits}%}"


def feedback_markdown(feedback: FeedbackFrontier, table: Table2 | None, tolerance: float = 0.10) -> list[str]:
    """REPORT.md's section on the linear-feedback frontier: per system, each LQR gain unclipped and
    clipped to U beside the paper's Table 2 figures and the learned cells' use of U."""
    lines = [
        "",
        "## Linear feedback on the same protocol: what the paper's figures cost in inputs outside U",
        "",
        "Full-state LQR gains of the equilibrium (Q = diag(position weight on the positions, 1 elsewhere), "
        "R = input weight I), flown on Table 2's references and disturbances, once as they are and once "
        "clipped to U (a feedback that never leaves U). 'inside U' is the share of runs whose input stayed "
        "inside U at every step; 'steps outside U' the share of steps with an input outside it. Systems with "
        "corrected sets fly them (the paper's lander U cannot hold hover; no reference of the paper's arm "
        "sets stays inside X).",
        "",
        "| system | sets | Q positions / R | max abs K | tracking error | inside U (runs) | steps outside U | "
        "clipped to U: tracking error | inside X (runs), unclipped / clipped |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for system in dict.fromkeys(r.system for r in feedback.rows):
        rows = feedback.of(system)
        for free in (r for r in rows if not r.clipped):
            clip = next(
                (
                    r
                    for r in rows
                    if r.clipped and r.position_weight == free.position_weight and r.input_weight == free.input_weight
                ),
                None,
            )
            shown = plus_minus(free.mean, free.std) if free.mean is not None else f"none ({free.reason})"
            clipped = (plus_minus(clip.mean, clip.std) if clip.mean is not None else "none") if clip else "-"
            domain = (
                f"{_share(free.inside_domain)} / {_share(clip.inside_domain)}" if clip else _share(free.inside_domain)
            )
            lines.append(
                f"| {system} | {free.sets} | {free.position_weight:g} / {free.input_weight:g} | {free.gain:.3g} | "
                f"{shown} | {_share(free.inputs_inside)} | {_share(free.steps_outside, 1)} | {clipped} | {domain} |"
            )
    lines += ["", "What it says about each Table 2 cell behind the paper:", ""]
    for system in dict.fromkeys(r.system for r in feedback.rows):
        for method in METHODS:
            paper_mean, _, _ = paper_figure(system, method)
            if paper_mean is None:
                continue
            cell = table.cell(system, method) if table is not None else None
            if cell is not None and cell.mean is not None and cell.mean <= paper_mean * (1 + tolerance):
                continue  # the cell is not behind the paper
            explained = feedback.explain(system, paper_mean)
            if explained is None:
                continue
            ours = (
                f"tubeplan {plus_minus(cell.mean, cell.std)}"
                + (
                    f", inputs inside U in {cell.inputs_inside_fraction:.0%} of its runs"
                    if cell.inputs_inside_fraction is not None
                    else ""
                )
                if cell is not None and cell.mean is not None
                else "tubeplan none"
            )
            lines.append(
                f"- {PAPER_SYSTEMS.get(system, system)} {METHOD_LABELS[method]} (paper {paper_mean:g}; {ours}): "
                f"{explained}"
            )
    for failure in feedback.failures:
        lines.append(f"- {failure['system']}: no rows ({failure['reason']})")
    return lines


def render_report(report: ReproduceReport) -> str:
    """REPORT.md: every table and figure with the command that made it and the paper's figure."""
    lines = [f"# tubeplan reproduces NN-RCCM (ICML 2024): {report.mode} run", ""]
    git = report.provenance.get("git") or {}
    lines += [
        f"Made by `{' '.join(report.provenance.get('command', ['tubeplan', 'reproduce']))}` "
        f"(seed {report.seed}, models from `{report.models_dir}`, systems {', '.join(report.systems)}; "
        f"commit {git.get('commit') or 'unknown'}{' with uncommitted changes' if git.get('dirty') else ''}) "
        f"in {report.seconds.get('total', 0.0):.0f} s of wall time on this machine "
        "(shared CPUs: timings are noisy). File schemas: `docs/reproduce.md`.",
        "",
    ]
    lines += [f"- {note}" for note in report.notes]
    lines += ["", "## Tables and figures", "", "| table / figure | files | command | paper |", "|---|---|---|---|"]
    for fig in report.figures:
        lines.append(f"| {fig.title} | {', '.join(f'`{f}`' for f in fig.files)} | `{fig.command}` | {fig.paper} |")
    if report.table2 is not None:
        table = report.table2
        lines += [
            "",
            "## Table 2: total position tracking error",
            "",
            f"Mean +- std over the runs of the paper's protocol (sigma {table.sigma:g}, {table.horizon:g} s "
            f"at dt {table.dt:g}, piecewise-constant disturbance, x(0) = x*(0), seed {table.seed}); one model "
            "per cell: the lowest tracking error among the cell's models run on the full protocol (for "
            "NN-RCCM-P among the paper's design, z = positions, where tubeplan has one), on the paper's "
            "sets where a model has them; a cell on corrected sets (tubeplan/systems/sets.py) says so.",
            "",
        ]
        lines += table2_markdown(table)
        others = [r for r in table.rows if not r.primary]
        if others:
            lines += [
                "",
                "Every other model tubeplan has (same protocol):",
                "",
                "| system | method | model | z | sets | runs | tracking error | paper | tubes (exits) | certificate |",
                "|---|---|---|---|---|---:|---:|---:|---|---|",
            ]
            for r in others:
                paper = r.paper_note if r.paper_mean is None else f"{r.paper_mean:g}"
                tubes = ", ".join(f"{k} {v:.3g} ({r.tube_exits.get(k, 0)})" for k, v in r.tube_radii.items())
                ours = plus_minus(r.mean, r.std) if r.mean is not None else f"none ({r.reason})"
                if r.note:
                    ours += f"; {r.note}"
                lines.append(
                    f"| {r.system} | {r.label} | {r.model} | {', '.join(r.outputs)} | {r.sets} | {r.runs} | {ours} | "
                    f"{paper} | {tubes} | {r.certificate} |"
                )
    if report.feedback is not None:
        lines += feedback_markdown(report.feedback, report.table2)
    if report.tubes is not None:
        lines += [
            "",
            "## Tube sizes over lambda in [0.5, 2.0]",
            "",
            "The recorded tube is the model file's own, with its basis; the sweep is statistical (the "
            "budget's share of fresh uniform samples may violate C1/C2) and says at how many rates a tube "
            "exists at all. The paper's bars (its Figs. 3 and 4) have no published numbers.",
            "",
            "| system | method | model | quantity | recorded tube (basis, lambda) | sweep mean +- std | "
            "rates with a tube | sweep basis |",
            "|---|---|---|---|---|---:|---:|---|",
        ]
        for s in report.tubes.sweeps:
            lines.append(
                f"| {s.system} | {s.label} | {s.model} | {s.quantity} | {fmt(s.recorded_radius)} "
                f"({s.recorded_basis}, {fmt(s.recorded_lam)}) | {plus_minus(s.mean, s.std)} | "
                f"{len(s.available)} of {len(s.lambdas)} | {100 * s.budget:g}% statistical, {s.samples} "
                "samples |"
            )
        for failure in report.tubes.failures:
            lines.append(
                f"| {failure.get('system', '')} | {failure.get('method', '')} | {failure.get('model', '')} | "
                f"- | none ({failure.get('reason', '')}) | | | |"
            )
    if report.timing:
        lines += ["", "## Controller execution time", ""]
        for t in report.timing:
            lines += [
                f"{t.system}, {t.calls} calls on the same states, side by side in one run (median, p10-p90); the "
                f"geodesic controller over the NN one: {fmt(t.ratio_torch)}x (torch), {fmt(t.ratio_numpy)}x "
                f"(numpy); paper: about {t.paper_ratio:g}x.",
                "",
                "| controller | model | median (ms) | p10 (ms) | p90 (ms) |",
                "|---|---|---:|---:|---:|",
            ]
            for tr in t.rows:
                if tr.median_s is None:
                    lines.append(f"| {tr.label} | {tr.model} | {tr.note or 'none'} | | |")
                    continue
                lines.append(
                    f"| {tr.label} | {tr.model} | {1e3 * tr.median_s:.4g} | {1e3 * (tr.p10_s or 0):.4g} | "
                    f"{1e3 * (tr.p90_s or 0):.4g} |"
                )
            lines.append("")
    if report.violations:
        lines += [
            "",
            "## Violations of C1..C4 and the budget-0 status",
            "",
            "Training: the last epoch of the recorded history (C1: share of training samples where Q is not "
            "negative definite; C2 and C4 are not recorded per epoch). Test: the recorded verification on "
            "fresh float64 samples (C1, C2 at the recorded tube's budget; C4 is an equality: its largest "
            "|entry|). Budget 0: Q negative definite at every fresh sample and every falsifier point.",
            "",
            "| system | method | model | train C1 | train C3 | test C1 | test C2 | Q indefinite (uniform / "
            "faces) | test C3 | test C4 max | budget 0 | falsifier points with Q indefinite | certificate |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---|",
        ]

        def pct(v: float | None) -> str:
            return "-" if v is None else f"{100 * v:.3g}%"

        for v in report.violations:
            c1 = v.train_c1[-1] if v.train_c1 else (v.train_ccm[-1] if v.train_ccm else None)
            budget0 = "-" if v.budget0_certified is None else ("**yes**" if v.budget0_certified else "no")
            if v.continuum_certified:
                budget0 += " (continuum proof)"
            falsified = (
                "-" if v.q_failures_falsifier is None else f"{v.q_failures_falsifier:,} of {v.falsifier_points or 0:,}"
            )
            c3 = v.train_c3[-1] if v.train_c3 else None
            lines.append(
                f"| {v.system} | {v.label} | {v.model} | {pct(c1)} | {pct(c3)} "
                f"| {pct(v.test_c1)} | {pct(v.test_c2)} | {pct(v.test_q_indefinite)} / "
                f"{pct(v.test_q_indefinite_boundary)} | {pct(v.test_c3)} | {fmt(v.test_c4_max_abs)} | "
                f"{budget0} | {falsified} | {v.certificate} |"
            )
    if report.planning is not None:
        p = report.planning
        lines += [
            "",
            f"## Motion planning: the published PVTOL scenario at sigma = {p.sigma:g}",
            "",
            f"`{p.scenario_file}`. Paper (its Fig. 7): NN-CCM's tube makes the goal unsafe; NN-RCCM-P plans and flies.",
            "",
            "| tube | model | position tube | status | final time | clearance | closed-loop "
            "runs | max deviation | exits | collisions | reason |",
            "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---|",
        ]
        for pr in p.rows:
            exits = "-" if pr.tube_exits is None else pr.tube_exits
            collisions = "-" if pr.collisions is None else pr.collisions
            lines.append(
                f"| {pr.label} | {pr.model} | {fmt(pr.position_tube)} | {pr.status} | "
                f"{fmt(pr.final_time)} | {fmt(pr.min_clearance)} | {pr.closed_loop_runs} | "
                f"{fmt(pr.max_position_deviation)} | {exits} | {collisions} | {pr.reason or ''} |"
            )
    if report.claims:
        lines += [
            "",
            "## Claims of the paper that tubeplan does not reproduce (and the ones it does)",
            "",
            "| claim | paper | tubeplan (measured) | verdict | reason | source |",
            "|---|---|---|---|---|---|",
        ]
        order = {"not reproduced": 0, "not measured": 1, "reproduced": 2}
        for c in sorted(report.claims, key=lambda c: order.get(c.verdict, 3)):
            lines.append(f"| {c.claim} | {c.paper} | {c.tubeplan} | **{c.verdict}** | {c.reason} | {c.source} |")
    if report.estimate is not None:
        e = report.estimate
        lines += [
            "",
            "## The full run (retraining every recipe): an estimate",
            "",
            f"About **{minutes_text(e.total_s)}** on this 2-core machine, an *estimate*: training from the recorded "
            "SDP solve seconds (RCCM-P) or the documented wall times (the learned recipes' records carry epochs, "
            "not seconds), the final verification from each model's recorded seconds"
            + (
                f", and {minutes_text(e.evaluation_s)} for 100 runs of each geodesic-controller row"
                if e.evaluation_s
                else ""
            )
            + "."
            + (f" No time known for: {', '.join(e.unknown)}." if e.unknown else ""),
            "",
            "| recipe | stages | training | final verification | measured in this run | basis |",
            "|---|---:|---:|---:|---:|---|",
        ]
        for re_ in e.recipes:
            measured = "-" if re_.measured_s is None else minutes_text(re_.measured_s)
            lines.append(
                f"| {re_.recipe} | {re_.stages} | {minutes_text(re_.training_s)} | "
                f"{minutes_text(re_.verification_s)} | {measured} | {re_.basis} |"
            )
    lines += ["", "## Wall time of this run", "", "| part | seconds |", "|---|---:|"]
    lines += [f"| {k} | {v:.1f} |" for k, v in report.seconds.items()]
    return "\n".join(lines) + "\n"
