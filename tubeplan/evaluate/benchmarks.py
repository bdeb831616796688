"""Benchmarks that print figures (medians of repeated runs, measured side by side)."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch


def controller_cost(model, repeats: int = 2000, seed: int = 0) -> dict[str, Any]:
    """Seconds per call of the numpy controller and of the torch controller, one state each."""
    system = model.system
    rng = np.random.default_rng(seed)
    x_ref = system.X.sample(rng, repeats)
    x = x_ref + rng.uniform(-0.3, 0.3, x_ref.shape)
    u_ref = system.U.sample(rng, repeats)
    fast = model.numpy_controller()
    timings: dict[str, list[float]] = {"numpy": [], "torch": []}
    xt, xrt, urt = (torch.as_tensor(a) for a in (x, x_ref, u_ref))
    for _ in range(3):  # warm-up
        fast(x[0], x_ref[0], u_ref[0])
    # The arguments are split per call beforehand so that only the controller is timed.
    states = [(x[i].copy(), x_ref[i].copy(), u_ref[i].copy()) for i in range(repeats)]
    tensors = [(xt[i].clone(), xrt[i].clone(), urt[i].clone()) for i in range(repeats)]
    for args in states:
        start = time.perf_counter()
        fast(*args)
        timings["numpy"].append(time.perf_counter() - start)
    with torch.no_grad():
        for args in tensors:
            start = time.perf_counter()
            model.controller(*args)
            timings["torch"].append(time.perf_counter() - start)
    return {name: {"median_s": statistics.median(values), "p90_s": float(np.quantile(values, 0.9))}
            for name, values in timings.items()} | {"calls": repeats}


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
