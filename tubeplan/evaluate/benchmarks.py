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
    torch_models = {name: m for name, m in models.items() if isinstance(getattr(m, "controller", None), torch.nn.Module)
                    and not hasattr(m, "gain")}
    timings |= {f"{name} (torch)": [] for name in torch_models}
    sessions, unavailable = _onnx_sessions(torch_models)
    timings |= {f"{name} (onnx)": [] for name in sessions}
    feeds = [{"x": x[None].astype(np.float32), "x_ref": xr[None].astype(np.float32),
              "u_ref": ur[None].astype(np.float32)} for x, xr, ur in states] if sessions else []
    for law in laws.values():  # warm-up
        law(*states[0])
    for session in sessions.values():
        session.run(["u"], feeds[0])
    # Blocks of consecutive calls, the controllers taking turns block by block: side by side in one
    # run, without one controller's solver evicting the other's caches at every call.
    block = max(1, repeats // blocks)
    with torch.no_grad():
        for first_call in range(0, repeats, block):
            chunk = states[first_call:first_call + block]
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
                for feed in feeds[first_call:first_call + block]:
                    start = time.perf_counter()
                    session.run(["u"], feed)
                    timings[f"{name} (onnx)"].append(time.perf_counter() - start)
    result: dict[str, Any] = {name: {"median_s": statistics.median(values), "p10_s": float(np.quantile(values, 0.1)),
                                     "p90_s": float(np.quantile(values, 0.9))} for name, values in timings.items()}
    for name in torch_models:
        for kind in ("torch", "onnx"):
            row = result.get(f"{name} ({kind})")
            if row is not None:
                row["numpy_ratio"] = row["median_s"] / result[name]["median_s"]
    result |= {f"{name} (onnx)": {"unavailable": unavailable} for name in torch_models if name not in sessions}
    return result | {"calls": repeats}


def _onnx_sessions(models: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """onnxruntime sessions on the learned models' exported graphs, or none and the reason."""
    from tubeplan.certify.onnx_export import OnnxUnavailable, controller_onnx, inference_session

    try:
        return {name: inference_session(controller_onnx(model)) for name, model in models.items()}, ""
    except OnnxUnavailable as error:
        return {}, str(error).split(" (")[0]  # "onnxruntime not installed"


def planning_time(scenario_paths: list[Path], model, model_path: Path, repeats: int = 5) -> list[dict[str, Any]]:
    """Median and spread of scenario-file-to-solved-trajectory time (OMPL + Ipopt + dense check,
    no plotting, no closed loop) per scenario, with each stage's median."""
    from tubeplan.evaluate.plan_run import run_plan
    from tubeplan.io import load_scenario
    from tubeplan.planning.scenario import ScenarioError

    rows = []
    for path in scenario_paths:
        totals, stages, statuses = [], {"seed": [], "solve": [], "check": []}, set()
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
            statuses.add(record["status"])
            for key in stages:
                stages[key].append(record["timings"][key])
        if not totals:
            rows.append({"scenario": path.stem, "status": "/".join(sorted(statuses)), "reason": reason})
            continue
        rows.append({"scenario": path.stem, "status": "/".join(sorted(statuses)), "reason": reason,
                     "median_s": statistics.median(totals), "min_s": min(totals), "max_s": max(totals),
                     **{f"{k}_median_s": statistics.median(v) for k, v in stages.items()}})
    return rows
