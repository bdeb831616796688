"""Benchmarks that print figures (medians of repeated runs, measured side by side)."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch


def controller_cost(models: dict[str, Any], repeats: int = 2000, seed: int = 0, blocks: int = 10) -> dict[str, Any]:
    """Seconds per call of each model's numpy controller (and, for the learned ones, of the torch
    controller) on the same states, one state per call, in ``blocks`` blocks of consecutive calls
    that the models take in turns, so that they share the machine's state.

    The states follow a tracking run (a reference from the paper's generator and a smooth error
    of up to 0.3 per state), as a control loop calls its controller: the geodesic controller's
    warm start is part of its design.

    The learned models also get an ``(onnx)`` row: their ``tubeplan export`` graph (float32) in
    onnxruntime, one (1, n) state per ``session.run``, the float32 arrays made before the clock
    starts as the torch tensors are; without onnxruntime (or onnx) that row is
    ``{"unavailable": "onnxruntime not installed"}``.  Every learned row has ``numpy_ratio``: its
    median over the same model's numpy controller's.
    """
    from tubeplan.sim.reference import sample_references

    first = next(iter(models.values()))
    system = first.system
    dt = 0.01
    reference = sample_references(system, 1, horizon=repeats * dt, dt=dt, seed=seed)
    from tubeplan.sim.closed_loop import simulate

    hover = simulate(system, lambda x, xr, ur: ur, reference, lambda t, x: np.zeros((1, system.p)), repeats * dt, dt)
    x_ref, u_ref = hover.x_ref[0, :repeats], hover.u_ref[0, :repeats]
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, system.n)
    t = np.arange(repeats)[:, None] * dt
    x = np.clip(x_ref + 0.3 * np.sin(0.7 * t + phase), system.X.low, system.X.high)
    states = [(x[i].copy(), x_ref[i].copy(), u_ref[i].copy()) for i in range(repeats)]
    laws = {name: model.numpy_controller() for name, model in models.items()}
    timings: dict[str, list[float]] = {name: [] for name in laws}
    torch_models = {
        name: m
        for name, m in models.items()
        if isinstance(getattr(m, "controller", None), torch.nn.Module) and m.gain is None
    }
    timings |= {f"{name} (torch)": [] for name in torch_models}
    sessions, unavailable = _onnx_sessions(torch_models)
    timings |= {f"{name} (onnx)": [] for name in sessions}
    feeds = (
        [
            {
                "x": x[None].astype(np.float32),
                "x_ref": xr[None].astype(np.float32),
                "u_ref": ur[None].astype(np.float32),
            }
            for x, xr, ur in states
        ]
        if sessions
        else []
    )
    for law in laws.values():  # warm-up
        law(*states[0])
    for session in sessions.values():
        session.run(["u"], feeds[0])
    # Blocks of consecutive calls, the controllers taking turns block by block: side by side in one
    # run, without one controller's solver evicting the other's caches at every call.
    block = max(1, repeats // blocks)
    with torch.no_grad():
        for first_call in range(0, repeats, block):
            chunk = states[first_call : first_call + block]
            for name, law in laws.items():
                for args in chunk:
                    start = time.perf_counter()
                    law(*args)
                    timings[name].append(time.perf_counter() - start)
            for name, model in torch_models.items():
                for args in chunk:
                    tensors = tuple(torch.as_tensor(a) for a in args)
                    start = time.perf_counter()
                    model.controller(*tensors)
                    timings[f"{name} (torch)"].append(time.perf_counter() - start)
            for name, session in sessions.items():
                for feed in feeds[first_call : first_call + block]:
                    start = time.perf_counter()
                    session.run(["u"], feed)
                    timings[f"{name} (onnx)"].append(time.perf_counter() - start)
    result: dict[str, Any] = {
        name: {
            "median_s": statistics.median(values),
            "p10_s": float(np.quantile(values, 0.1)),
            "p90_s": float(np.quantile(values, 0.9)),
        }
        for name, values in timings.items()
    }
    for name in torch_models:
        for kind in ("torch", "onnx"):
            row = result.get(f"{name} ({kind})")
            if row is not None:
                row["numpy_ratio"] = row["median_s"] / result[name]["median_s"]
    result |= {f"{name} (onnx)": {"unavailable": unavailable} for name in torch_models if name not in sessions}
    return result | {"calls": repeats}


def _onnx_sessions(models: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """onnxruntime sessions on the learned models' exported graphs, or none and the reason."""
    from tubeplan.certify.models.onnx_export import OnnxUnavailable, controller_onnx, inference_session

    try:
        return {name: inference_session(controller_onnx(model)) for name, model in models.items()}, ""
    except OnnxUnavailable as error:
        return {}, str(error).split(" (")[0]  # "onnxruntime not installed"


def planning_time(scenario_paths: list[Path], model, model_path: Path, repeats: int = 5) -> list[dict[str, Any]]:
    """Median and spread of scenario-file-to-solved-trajectory time (OMPL + Ipopt + dense check,
    no plotting, no closed loop) per scenario, with each stage's median."""
    from tubeplan.evaluate.plan_run import run_plan
    from tubeplan.files import load_scenario
    from tubeplan.scenario import ScenarioError

    rows: list[dict[str, Any]] = []
    for path in scenario_paths:
        totals: list[float] = []
        stages: dict[str, list[float]] = {"seed": [], "solve": [], "check": []}
        statuses: set[str] = set()
        reason = ""
        for _ in range(repeats):
            start = time.perf_counter()
            try:
                scenario = load_scenario(path)
                record = run_plan(scenario, model, model_path, str(path), closed_loop=False)
            except ScenarioError as error:  # e.g. the goal inside an obstacle inflated by this model's tube
                statuses.add("invalid_input")
                reason = str(error)
                break
            totals.append(time.perf_counter() - start)
            statuses.add(record.status.value)
            for key in stages:
                stages[key].append(record.timings[key])
        if not totals:
            rows.append({"scenario": path.stem, "status": "/".join(sorted(statuses)), "reason": reason})
            continue
        rows.append(
            {
                "scenario": path.stem,
                "status": "/".join(sorted(statuses)),
                "reason": reason,
                "median_s": statistics.median(totals),
                "min_s": min(totals),
                "max_s": max(totals),
                **{f"{k}_median_s": statistics.median(v) for k, v in stages.items()},
            }
        )
    return rows


PLAN_FAMILY_COLUMNS = [
    "scenario",
    "difficulty",
    "connected",
    "proof",
    "status",
    "reason",
    "planning_s",
    "planning_cpu_s",
    "final_time",
    "estimated_duration",
    "route_length",
    "obstacles",
    "knots",
    "obstacles_as",
    "solves",
    "iterations",
    "max_position_deviation",
    "position_tube",
    "max_input_deviation",
    "input_tube",
    "tube_exits",
    "collisions",
    "domain_exits",
    "closed_loop_runs",
    "closed_loop_s",
]
"""One row per generated scenario of ``tubeplan benchmark plan --family`` (see :func:`plan_family`)."""

DURATION_BINS = ((0.0, 30.0), (30.0, 60.0), (60.0, 120.0), (120.0, 240.0), (240.0, 480.0), (480.0, float("inf")))
"""Final-time bins (s) of the planning-time-against-duration table."""


def _plan_family_row(
    data: dict[str, Any], model_file: str, closed_loop_runs: int, trust_unverified: bool
) -> dict[str, Any]:
    """Plan one generated scenario (plain data) and summarise it as a row; never raises.

    ``planning_s`` runs from the scenario data to the checked trajectory: validation, tubes, the
    geometry check, OMPL, Ipopt and the dense check (no closed loop, no file I/O), in wall-clock
    seconds; ``planning_cpu_s`` is the worker's CPU time over the same span (the planner's budget
    is CPU time: on a machine shared with other jobs the wall clock runs faster than it).
    ``connected`` is decided apart from the planner: start and goal fit their tubes and the free
    space, inflated by the tube, the vehicle radius and the clearance margin, connects them."""
    import torch

    from tubeplan.evaluate.batch import cached_model
    from tubeplan.evaluate.plan_run import closed_loop_check, tubes_from_model
    from tubeplan.planning.freespace import analyse_free_space
    from tubeplan.planning.trajectory import plan_trajectory
    from tubeplan.scenario import ScenarioError, check_geometry, parse_scenario

    torch.set_num_threads(1)
    row: dict[str, Any] = {column: None for column in PLAN_FAMILY_COLUMNS}
    row.update(scenario=data.get("name"), difficulty=(data.get("generator") or {}).get("difficulty"))
    try:
        model = cached_model(model_file, trust_unverified)
        started, started_cpu = time.perf_counter(), time.process_time()
        scenario = parse_scenario(data, str(data.get("name")))
        tubes = tubes_from_model(model, scenario.sigma, scenario.name)
        inflation = tubes.position + scenario.vehicle_radius
        try:
            check_geometry(scenario, inflation, scenario.name)
        except ScenarioError as error:  # an end's tube does not fit: not connected, an input error
            row.update(
                connected=False,
                proof="end",
                status="invalid_input",
                reason=str(error),
                planning_s=time.perf_counter() - started,
                planning_cpu_s=time.process_time() - started_cpu,
            )
            return row
        plan = plan_trajectory(model.system, scenario, tubes)
        row["planning_s"] = time.perf_counter() - started
        row["planning_cpu_s"] = time.process_time() - started_cpu
        space = analyse_free_space(scenario, inflation, scenario.planner.clearance_margin)
        row.update(
            connected=space.connected,
            proof=space.proof,
            status=plan.status,
            reason=plan.reason,
            final_time=plan.final_time,
            knots=plan.horizon.get("knots"),
            estimated_duration=plan.horizon.get("estimated_duration"),
            route_length=None
            if plan.seed_points is None
            else float(np.sum(np.linalg.norm(np.diff(plan.seed_points, axis=0), axis=1))),
            obstacles=len(scenario.obstacles),
            obstacles_as=plan.horizon.get("obstacles_as"),
            solves=len(plan.attempts),
            iterations=sum(a.get("iterations", 0) for a in plan.attempts),
            position_tube=tubes.position,
            input_tube=tubes.input,
        )
        if plan.solved and closed_loop_runs > 0:
            flown = scenario.model_copy(
                update={"closed_loop": scenario.closed_loop.model_copy(update={"runs": closed_loop_runs})}
            )
            flying = time.perf_counter()
            loop = closed_loop_check(model, flown, plan, tubes, keep_runs=0)
            row["closed_loop_s"] = time.perf_counter() - flying
            if loop.get("diverged"):
                row.update(status="closed_loop_diverged", reason=loop["reason"])
                return row
            kinds = loop["kinds"].values()
            row.update(
                max_position_deviation=max(k["max_position_deviation"] for k in kinds),
                max_input_deviation=max(k["max_input_deviation"] for k in kinds),
                tube_exits=sum(max(k["position_tube_exits"], k["input_tube_exits"]) for k in kinds),
                collisions=loop["collisions"],
                domain_exits=loop["domain_exits"],
                closed_loop_runs=closed_loop_runs * len(loop["kinds"]),
            )
    except Exception as error:  # noqa: BLE001 - a crash in one scenario is a row, not the end of the run
        row.update(status="crashed", reason=f"{type(error).__name__}: {error}")
    return row


def _quantile(values: list[float], q: float) -> float | None:
    return float(np.quantile(values, q)) if values else None


def summarise_plan_family(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The benchmark's figures: the solved fraction among the connected scenarios, the planning
    time median and p90 of the solved plans (wall clock and CPU) and of the failures, the failures
    by status (with up to three reasons each), and the closed-loop checks of the solved plans."""
    connected = [row for row in rows if row["connected"]]
    solved = [row for row in connected if row["status"] == "solved"]
    failed = [row for row in rows if row["status"] != "solved"]
    times = [row["planning_s"] for row in solved if row["planning_s"] is not None]
    cpu_times = [row["planning_cpu_s"] for row in solved if row.get("planning_cpu_s") is not None]
    failure_times = [row["planning_s"] for row in failed if row["planning_s"] is not None]
    failure_cpu = [row["planning_cpu_s"] for row in failed if row.get("planning_cpu_s") is not None]
    by_status: dict[str, dict[str, Any]] = {}
    for row in failed:
        entry = by_status.setdefault(row["status"], {"count": 0, "connected": 0, "reasons": []})
        entry["count"] += 1
        entry["connected"] += int(bool(row["connected"]))
        if len(entry["reasons"]) < 3:
            entry["reasons"].append(f"{row['scenario']}: {row['reason']}")
    flown = [row for row in solved if row["closed_loop_runs"]]
    by_duration = []
    for low, high in DURATION_BINS:
        inside = [row for row in solved if row["final_time"] is not None and low <= row["final_time"] < high]
        if inside:
            planning = [row["planning_s"] for row in inside]
            per_second = [row["planning_s"] / row["final_time"] for row in inside]
            by_duration.append(
                {
                    "final_time_from": low,
                    "final_time_to": high if np.isfinite(high) else None,
                    "plans": len(inside),
                    "planning_median_s": statistics.median(planning),
                    "planning_max_s": max(planning),
                    "planning_per_route_second_median": statistics.median(per_second),
                    "knots_median": statistics.median([row["knots"] or 0 for row in inside]),
                }
            )
    return {
        "scenarios": len(rows),
        "connected": len(connected),
        "solved": len(solved),
        "solved_fraction": len(solved) / len(connected) if connected else None,
        "planning_median_s": statistics.median(times) if times else None,
        "planning_p90_s": _quantile(times, 0.9),
        "planning_cpu_median_s": statistics.median(cpu_times) if cpu_times else None,
        "planning_cpu_p90_s": _quantile(cpu_times, 0.9),
        "failures": len(failed),
        "failure_median_s": statistics.median(failure_times) if failure_times else None,
        "failure_max_s": max(failure_times) if failure_times else None,
        "failure_cpu_max_s": max(failure_cpu) if failure_cpu else None,
        "failures_by_status": by_status,
        "by_duration": by_duration,
        "closed_loop": {
            "plans": len(flown),
            "runs": sum(row["closed_loop_runs"] for row in flown),
            "tube_exits": sum(row["tube_exits"] or 0 for row in flown),
            "collisions": sum(row["collisions"] or 0 for row in flown),
            "domain_exits": sum(row["domain_exits"] or 0 for row in flown),
        },
    }


def plan_family(
    family: str,
    count: int,
    sigma: float,
    model_file: Path,
    jobs: int = 1,
    seed: int = 0,
    closed_loop_runs: int = 1,
    trust_unverified: bool = False,
    low: float | None = None,
    high: float | None = None,
    progress=None,
    maze=None,
    planner: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Generate ``count`` scenarios of ``family`` at ``sigma`` (``tubeplan.planning.generate``),
    plan each with the model in ``jobs`` worker processes, fly each solved plan in closed loop
    (``closed_loop_runs`` runs per disturbance kind; 0 skips it), and return the rows and their
    summary (:func:`summarise_plan_family`).  ``progress(row)`` is called as rows arrive."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from tubeplan.evaluate.batch import warm_claim_cache
    from tubeplan.planning.generate import generate

    scenarios = generate(family, count, seed, low, high, sigma=sigma, maze=maze)
    for data in scenarios:  # planner settings for every scenario (``--planner KEY=VALUE``)
        data["planner"] = {**data.get("planner", {}), **(planner or {})}
    model_name = str(Path(model_file).resolve())
    if not trust_unverified:
        warm_claim_cache([model_name])  # once here, so the workers read the checked claim from the cache
    arguments = (model_name, closed_loop_runs, trust_unverified)
    rows: list[dict[str, Any]] = []
    if jobs <= 1:
        for data in scenarios:
            rows.append(_plan_family_row(data, *arguments))
            if progress:
                progress(rows[-1])
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_plan_family_row, data, *arguments) for data in scenarios]
            for data, future in zip(scenarios, futures):
                try:
                    row = future.result()
                except Exception as error:  # the worker process itself died
                    row = {column: None for column in PLAN_FAMILY_COLUMNS}
                    row.update(scenario=data["name"], status="crashed", reason=f"worker failed: {error}")
                rows.append(row)
                if progress:
                    progress(row)
    return {
        "family": family,
        "count": count,
        "sigma": sigma,
        "model": model_name,
        "jobs": jobs,
        "seed": seed,
        "closed_loop_runs_per_kind": closed_loop_runs,
        "planner": planner or {},
        "columns": PLAN_FAMILY_COLUMNS,
        "rows": rows,
        "summary": summarise_plan_family(rows),
    }
