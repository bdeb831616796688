"""Scenario -> tubes -> plan -> closed-loop check -> plain-data plan record.

The plan record (JSON) has: ``scenario`` (the validated scenario), ``model`` (path, method,
tubes used), ``status``, ``reason``, ``proof`` (for ``infeasible``: ``empty``, ``start``,
``goal``, ``separated`` or ``narrow``), ``timings`` (seed, solve, check, total planning, closed
loop; seconds), ``horizon`` (estimated_duration, time_cap, knots, knots_chosen_by),
``nominal`` (t, x, u, final_time, cost, substeps), ``smoothness`` (input_rate_rms,
input_rate_max, attitude_reversals), ``bounds`` (the tightened limits), ``domain_notes``,
``min_clearance``, ``attempts`` (one per Ipopt solve: route, stage, inflation, margin, Ipopt's
status, iterations, seconds, the binding constraints of a failed one), ``seed_path``,
``planning_adapter`` (which states are the position, attitude, body velocity and attitude
rate), ``closed_loop`` (per disturbance kind: runs, max position and input deviation against
the tubes, tube exits, collisions with the true obstacles, domain exits (also per dynamics
state), the largest deviation of each dynamics state, and the trajectories of a few runs) and
``provenance``.  A closed loop that diverges (a state not finite, or a thousand times beyond X or
the workspace) gives the status ``closed_loop_diverged`` and no deviation figures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from tubeplan.files import MODELS_DIR, PROJECT_ROOT
from tubeplan.model_names import resolve_model_path as resolve_renamed
from tubeplan.planning.adapter import PlanningAdapterError, planning_adapter
from tubeplan.planning.trajectory import PlanningTubes, PlanResult, dense_states, plan_trajectory
from tubeplan.provenance import provenance
from tubeplan.records import ModelRecord, PlanCertification, PlanRecord
from tubeplan.scenario import Scenario, ScenarioError, check_geometry
from tubeplan.sim.closed_loop import TabulatedNominal, simulate
from tubeplan.sim.disturbances import ConstantDisturbance, PaperProtocolDisturbance, SinusoidalWind

DEFAULT_MODEL = "pvtol_nnrccm_states_xcert.safetensors"
"""The model a scenario without a `model:` plans with: the recommended PVTOL model, budget-0 tubes
(sigma_c 0.524), so a plan at a wind up to sigma_c is certified end to end."""


def resolve_model_path(scenario: Scenario, scenario_path: Path | None, override: str | None) -> Path:
    """The model named by --model, the scenario, or the shipped default (in that order); an
    earlier name of a shipped model (:data:`tubeplan.model_names.ALIASES`) gives its file now."""
    name = override or scenario.model
    if name is None:
        return MODELS_DIR / DEFAULT_MODEL
    candidate = Path(name)
    if candidate.is_absolute():
        return resolve_renamed(candidate)
    for base in ([scenario_path.parent] if scenario_path else []) + [Path.cwd(), PROJECT_ROOT]:
        if resolve_renamed(base / candidate).exists():
            return resolve_renamed(base / candidate)
    return candidate


def tubes_from_model(model, sigma: float, source: str) -> PlanningTubes:
    """Radii alpha * sigma from the model's verified tubes; sigma above the certified one fails."""
    if sigma > model.sigma + 1e-12:
        raise ScenarioError(
            f"{source}: field 'sigma': {sigma:g} exceeds the disturbance bound {model.sigma:g} "
            "the model was certified for"
        )
    tubes = model.tubes
    missing = [name for name in ("position", "input") if name not in tubes]
    if missing:
        raise ScenarioError(
            f"{source}: the model has no verified {' or '.join(missing)} tube; "
            "refine it with `tubeplan refine MODEL --outputs position,input,...`"
        )
    states = {name: tubes[name].alpha * sigma for name in model.system.state_names if name in tubes}
    return PlanningTubes(tubes["position"].alpha * sigma, tubes["input"].alpha * sigma, states)


def certificate_kind(model_or_record: Any) -> str:
    """What a model's tubes rest on, in words: a budget-0 certificate, a proof over the
    continuum, or a statistical tube (a share of the domain's volume violates the conditions).
    Takes a loaded model or its :class:`ModelRecord`."""
    record = model_or_record if isinstance(model_or_record, ModelRecord) else model_or_record.metadata
    budget = record.tube_budget
    verification = record.verification
    budget0 = None if verification is None else verification.budget0
    if budget is None:
        return "unverified: the record's tubes were never checked by the verifier"
    if budget == 0:
        continuum = None if verification is None else verification.continuum
        if continuum is not None:
            if continuum.certified:
                return "budget 0, proven over the continuum by the cell certificate"
            return "none: the cell certificate does not prove the conditions over the continuum"
        if budget0 is not None and not budget0.certified:
            return "none: the verifier found points where the conditions fail"
        several = f" for each of its {len(record.certificates)} certificates" if record.certificates else ""
        return f"budget 0: the conditions hold at every verification sample and falsifier point{several} (no proof)"
    alphas = [row.alpha for row in record.tubes.values()]
    if alphas and not any(alpha is not None and math.isfinite(alpha) for alpha in alphas):
        return f"none: the conditions fail at more than {budget:.1%} of the samples, so there is no tube at any budget"
    head = f"statistical: C1 and C2 may fail on {budget:.1%} of the domain's volume"
    if budget0 is not None and not budget0.certified:
        return head + "; the verifier finds no budget-0 tube for this model"
    return head


def plan_certification(model, sigma: float, domain_notes: list[str]) -> PlanCertification:
    """Whether a plan at disturbance bound ``sigma`` is certified end to end: the tubes are
    budget-0 tubes, ``sigma`` is at most the model's consistent sigma sigma_c (every state's tube
    inside the error set the conditions were checked on, the nominal left room inside X_cert and
    U), and no state bound fell back to a margin that is not a certificate. Returns
    ``certified``, ``sigma``, ``sigma_c``, ``binding`` and ``reason`` (a phrase for the status line)."""
    verification = model.verification
    consistency = None if verification is None else verification.consistent_sigma
    kind = certificate_kind(model)
    sigma_c = None if consistency is None else consistency.sigma_c
    binding = None if consistency is None else consistency.binding
    certified = False
    if not kind.startswith("budget 0"):
        reason = f"not certified: the tubes are not a budget-0 certificate ({kind})"
    elif consistency is None or sigma_c is None or consistency.budget != 0:
        reason = (
            "not certified: the model's record has no consistent sigma of its budget-0 tubes "
            "(re-verify with `tubeplan verify MODEL --record`)"
        )
    elif sigma > sigma_c + 1e-12:
        reason = (
            f"not certified: sigma above the model's consistent sigma ({sigma:g} > sigma_c "
            f"{sigma_c:.5g}, bound by {binding})"
        )
    elif domain_notes:
        reason = "not certified: a state's tube leaves the nominal no room inside X_cert (see the notes)"
    else:
        certified = True
        reason = (
            f"certified end to end: budget-0 tubes, sigma {sigma:g} <= sigma_c {sigma_c:.3g}, "
            "nominal inside the tightened X_cert"
        )
    return PlanCertification(certified=certified, sigma=float(sigma), sigma_c=sigma_c, binding=binding, reason=reason)


DIVERGENCE_FACTOR = 1e3
"""A closed-loop run whose dynamics state leaves X, or whose position leaves the workspace, by more
than this many times their size has diverged: its deviations are not figures, only a failure."""


def _diverged_runs(system, scenario: Scenario, x: np.ndarray, position_rows: list[int]) -> np.ndarray:
    """Indices of the runs (x: (runs, steps, n)) that stopped being finite or went absurdly far."""
    flat = x.reshape(x.shape[0], -1, x.shape[-1])
    bad = ~np.all(np.isfinite(flat), axis=(1, 2))
    with np.errstate(invalid="ignore", over="ignore"):
        dynamics = list(system.dynamics_states)
        size = np.maximum(system.X.high[dynamics] - system.X.low[dynamics], 1e-9)
        centre = 0.5 * (system.X.high[dynamics] + system.X.low[dynamics])
        bad |= np.any(np.abs(flat[..., dynamics] - centre) > DIVERGENCE_FACTOR * size, axis=(1, 2))
        ws = scenario.workspace
        extent = np.array([ws.x[1] - ws.x[0], ws.z[1] - ws.z[0]])
        middle = np.array([0.5 * (ws.x[0] + ws.x[1]), 0.5 * (ws.z[0] + ws.z[1])])
        bad |= np.any(np.abs(flat[..., position_rows] - middle) > DIVERGENCE_FACTOR * extent, axis=(1, 2))
    return np.flatnonzero(bad)


TRACE_POINTS = 2000
"""Most points of a flight's deviation trace (a 600 s flight: one per 0.3 s, each its window's peak)."""


def _window_max(deviation: np.ndarray, window: int) -> np.ndarray:
    """The largest deviation over the runs and over each window of ``window`` steps, (windows,)."""
    peak = deviation.max(axis=0)
    padded = np.concatenate([peak, np.full((-len(peak)) % window, -np.inf)])
    return padded.reshape(-1, window).max(axis=1)


def closed_loop_check(
    model, scenario: Scenario, plan: PlanResult, tubes: PlanningTubes, keep_runs: int = 3
) -> dict[str, Any]:
    """Fly the plan with the model's controller under each disturbance kind."""
    if plan.x is None or plan.u is None or plan.final_time is None:
        raise ValueError("closed_loop_check needs a solved plan (its states, inputs and final time)")
    system = model.system
    options = scenario.closed_loop
    runs, sigma = options.runs, scenario.sigma
    # Whole simulation steps per plan interval, so the held input switches exactly at the knots.
    intervals = plan.u.shape[0]
    per_interval = max(1, int(np.ceil(plan.final_time / intervals / options.dt)))
    steps = intervals * per_interval
    dt = plan.final_time / steps
    # The nominal between knots restarts from each planned knot (the vehicle is open-loop
    # unstable: re-integrating from x_0 alone would drift away from the plan).
    x_dense = dense_states(system, plan.x, plan.u, plan.final_time, per_interval)
    u_dense = np.repeat(plan.u, per_interval, axis=0)
    u_dense = np.concatenate([u_dense, u_dense[-1:]])
    nominal = TabulatedNominal(t=np.linspace(0.0, plan.final_time, steps + 1), x=x_dense, u=u_dense, hold_input=True)
    controller = model.numpy_controller()
    obstacles = scenario.obstacle_union()
    kinds: dict[str, Callable[[float, np.ndarray], np.ndarray]] = {
        "paper": PaperProtocolDisturbance(runs, system.p, sigma, plan.final_time, seed=options.seed),
        "constant+x": ConstantDisturbance(runs, system.p, sigma, direction=np.ones(system.p)),
        "constant-x": ConstantDisturbance(runs, system.p, sigma, direction=-np.ones(system.p)),
        "wind": SinusoidalWind(runs, system.p, sigma, seed=options.seed + 1),
    }
    report: dict[str, Any] = {"runs_per_kind": runs, "dt": dt, "kinds": {}}
    # All kinds in one batched simulation: the per-step Python work is shared.
    names = list(kinds)

    def stacked(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([kinds[name](t, x[i * runs : (i + 1) * runs]) for i, name in enumerate(names)])

    everything = simulate(system, controller, nominal, stacked, plan.final_time, dt, runs=runs * len(names))
    position_rows = list(planning_adapter(system).position)
    diverged = _diverged_runs(system, scenario, everything.x, position_rows)
    if len(diverged):
        # a diverged run: no figure of the deviations means anything, so say it instead
        bad = diverged
        return {
            "runs_per_kind": runs,
            "dt": dt,
            "diverged": True,
            "kinds": {},
            "reason": f"{len(bad)} of {runs * len(names)} closed-loop runs diverged (a state not finite, or "
            f"{DIVERGENCE_FACTOR:g} times beyond X or the workspace) "
            f"(first: {names[int(bad[0]) // max(runs, 1)]} run {int(bad[0]) % max(runs, 1)}) at "
            f"dt {dt:.3g} s",
            "all_inside_tubes": False,
            "collisions": 0,
            "domain_exits": 0,
        }
    position_deviation = everything.deviation(system.output("position"))  # (runs, steps + 1)
    input_deviation = everything.deviation(system.output("input"))
    all_position, all_inputs = position_deviation.max(axis=1), input_deviation.max(axis=1)
    window = max(1, int(np.ceil((steps + 1) / TRACE_POINTS)))
    points = shapely.points(everything.x[..., position_rows].reshape(-1, 2))
    all_distance = (
        shapely.distance(obstacles, points).reshape(runs * len(names), -1).min(axis=1)
        if not obstacles.is_empty
        else np.full(runs * len(names), np.inf)
    )
    all_inside = everything.inside_box(system.X, system.dynamics_states)
    # per dynamics state: the largest deviation from the nominal and whether the run left X there
    state_deviation = {
        system.state_names[i]: np.abs(everything.x[..., i] - everything.x_ref[..., i]).max(axis=1)
        for i in system.dynamics_states
    }
    state_inside = {system.state_names[i]: everything.inside_box(system.X, (i,)) for i in system.dynamics_states}
    all_inputs_inside = everything.inputs_inside(system.U)
    for index, kind in enumerate(names):
        part = slice(index * runs, (index + 1) * runs)
        position, inputs, distance = all_position[part], all_inputs[part], all_distance[part]
        collided = distance <= scenario.vehicle_radius
        inside_domain = all_inside[part]
        x_part = everything.x[part]
        report["kinds"][kind] = {
            "max_position_deviation": float(position.max()),
            "position_tube": tubes.position,
            "position_tube_exits": int(np.sum(position > tubes.position)),
            "max_input_deviation": float(inputs.max()),
            "input_tube": tubes.input,
            "input_tube_exits": int(np.sum(inputs > tubes.input)),
            "collisions": int(np.sum(collided)),
            "min_clearance": float(distance.min()) if np.isfinite(distance.min()) else None,
            "domain_exits": int(np.sum(~inside_domain)),
            "domain_exits_by_state": {name: int(np.sum(~inside[part])) for name, inside in state_inside.items()},
            "max_state_deviation": {name: float(d[part].max()) for name, d in state_deviation.items()},
            "input_limit_exits": int(np.sum(~all_inputs_inside[part])),
            "trajectories": x_part[:keep_runs, np.unique(np.r_[0 : steps : max(1, steps // 400), steps])][
                ..., position_rows
            ].tolist(),
            "trace": {
                "t": everything.t[np.minimum(np.arange(window - 1, steps + window, window), steps)].tolist(),
                "position": _window_max(position_deviation[part], window).tolist(),
                "input": _window_max(input_deviation[part], window).tolist(),
            },
        }
    kinds_report = report["kinds"].values()
    report["diverged"] = False
    report["all_inside_tubes"] = all(k["position_tube_exits"] == 0 and k["input_tube_exits"] == 0 for k in kinds_report)
    report["collisions"] = sum(k["collisions"] for k in kinds_report)
    report["domain_exits"] = sum(k["domain_exits"] for k in kinds_report)
    return report


def run_plan(scenario: Scenario, model, model_path: Path, source: str, closed_loop: bool = True) -> PlanRecord:
    """Plan one scenario with one model and return the plan record.  The model's
    system must be one the planner can plan (a planning adapter): an input error otherwise."""
    try:
        adapter = planning_adapter(model.system)
    except PlanningAdapterError as error:
        raise ScenarioError(f"{source}: the model's system cannot be planned: {error}") from None
    for field, endpoint in (("start", scenario.start), ("goal", scenario.goal)):
        if endpoint.state is not None and len(endpoint.state) != model.system.n:
            raise ScenarioError(
                f"{source}: field '{field}.state': {len(endpoint.state)} entries, but the model's "
                f"system {model.system.name} has {model.system.n} states"
            )
    tubes = tubes_from_model(model, scenario.sigma, source)
    check_geometry(scenario, tubes.position + scenario.vehicle_radius, source)
    started = time.perf_counter()
    plan = plan_trajectory(model.system, scenario, tubes)
    planning_time = time.perf_counter() - started
    record: dict[str, Any] = {
        "scenario": scenario.model_dump(mode="json"),
        "scenario_file": source,
        "model": {
            "path": str(model_path),
            "method": model.metadata.method,
            "tube_budget": model.metadata.tube_budget,
            "certificate": certificate_kind(model),
        },
        "tubes": {"position": tubes.position, "input": tubes.input, "states": tubes.states},
        "certification": plan_certification(model, scenario.sigma, plan.domain_notes).to_data(),
        "status": plan.status,
        "reason": plan.reason,
        "proof": plan.proof,
        "timings": {**plan.timings, "planning_total": planning_time},
        "horizon": plan.horizon,
        "smoothness": plan.smoothness,
        "planning_adapter": adapter.describe(),
        "attempts": plan.attempts,
        "bounds": plan.bounds,
        "domain_notes": plan.domain_notes,
        "min_clearance": plan.min_clearance,
        "seed_path": None if plan.seed_points is None else plan.seed_points.tolist(),
        "nominal": None,
        "closed_loop": None,
    }
    if plan.solved:
        if plan.t is None or plan.x is None or plan.u is None:
            raise ValueError("a solved plan must carry its times, states and inputs")
        record["nominal"] = {
            "t": plan.t.tolist(),
            "x": plan.x.tolist(),
            "u": plan.u.tolist(),
            "final_time": plan.final_time,
            "cost": plan.cost,
            "substeps": plan.substeps,
        }
        if closed_loop and scenario.closed_loop.runs > 0:
            started = time.perf_counter()
            record["closed_loop"] = closed_loop_check(model, scenario, plan, tubes)
            record["timings"]["closed_loop"] = time.perf_counter() - started
            if record["closed_loop"].get("diverged"):
                record["status"] = "closed_loop_diverged"
                record["reason"] = record["closed_loop"]["reason"]
    record["provenance"] = provenance({"scenario": source, "model": str(model_path)}, scenario.planner.seed)
    return PlanRecord.from_data(record)
