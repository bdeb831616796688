"""The paper's tracking protocol for the rope: references planned on the learned model, flown on
the TRUE rope with the learned controller, and the tubes (certified on the learned model, with the
model error in the disturbance) checked on the true trajectories, the free end's included."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from tubeplan.records import TubeRow
from tubeplan.sim.closed_loop import SimulationResult, simulate
from tubeplan.sim.disturbances import make_disturbance
from tubeplan.sim.reference import sample_references
from tubeplan.systems.rope import ANGLES, FORCE_BOUND, LENGTH, Rope, free_end


def free_end_radius(tubes: Mapping[str, TubeRow], sigma: float) -> float:
    """||free end - free end*|| <= ||p - p*|| + LENGTH sum_k |th_k - th_k*|, so the gripper's position
    tube plus LENGTH times the nine angle tubes bound the free end's deviation (inf if one is missing)."""
    try:
        alphas = [tubes["position"].alpha] + [LENGTH * tubes[name].alpha for name in ANGLES]
    except KeyError:
        return float("inf")
    return float(sum(alphas) * sigma)


def lumped_disturbance(model_system, plant, result: SimulationResult) -> np.ndarray:
    """(runs, T + 1): ||w_hat|| of the disturbance the learned model needs to reproduce the true rope
    along the runs, ``Bw_hat w_hat = f(x) + Bw(x) w - f_hat(x)`` on the learned rows (B u is the same
    in both); the certificate assumes it is at most 1."""
    from tubeplan.systems.learned_dynamics import LEARNED_ROWS

    rows = list(LEARNED_ROWS)
    x = result.x.reshape(-1, result.x.shape[-1])
    w = result.w.reshape(-1, result.w.shape[-1])
    zero_u = np.zeros((len(x), plant.m))
    residual = (plant.xdot(x, zero_u, w) - model_system.xdot(x, zero_u))[:, rows]
    return np.linalg.norm(residual / np.asarray(model_system.disturbance_scale), axis=-1).reshape(result.x.shape[:2])


def run_rope_experiment(
    model, runs: int = 100, horizon: float = 10.0, dt: float = 0.01, seed: int = 0, disturbance: str = "paper"
) -> tuple[dict[str, Any], SimulationResult]:
    """The report (plain data; the caller adds its provenance) and the simulation. ``model``: a
    learned model of the system ``rope``."""
    system = model.system
    plant = Rope()
    nominal = sample_references(system, runs, horizon=horizon, dt=dt, seed=seed)
    noise = make_disturbance(disturbance, runs, plant.p, 1.0, horizon, seed=seed + 1)
    result = simulate(system, model.numpy_controller(), nominal, noise, horizon, dt, plant=plant)
    sigma = float(model.sigma)
    position, inputs = system.output("position"), system.output("input")
    tracking = result.tracking_error(position)
    end_deviation = np.linalg.norm(free_end(result.x) - free_end(result.x_ref), axis=-1)
    end_tracking = np.trapezoid(end_deviation, result.t, axis=1) / (result.t[-1] - result.t[0])
    largest = {
        "position": result.max_deviation(position),
        "input": result.max_deviation(inputs),
        "free_end": end_deviation.max(axis=1),
    }
    radii = {name: model.tubes[name].alpha * sigma for name in ("position", "input") if name in model.tubes}
    radii["free_end"] = free_end_radius(model.tubes, sigma)
    tubes = {}
    for name, radius in radii.items():
        inside = largest[name] <= radius
        exits = ~inside
        finite = bool(np.isfinite(radius))
        tubes[name] = {
            "radius": radius if finite else None,
            "exits": int(exits.sum()) if finite else None,
            "largest": float(largest[name].max()),
            "largest_excess": float(np.max(largest[name] - radius)) if finite and exits.any() else 0.0,
        }
    inside_domain = result.inside_box(system.X, system.dynamics_states)
    lumped = lumped_disturbance(system, plant, result)
    config = dict(
        system=system.name,
        plant=plant.name,
        runs=runs,
        horizon=horizon,
        dt=dt,
        disturbance=disturbance,
        sigma=sigma,
        seed=seed,
        tube_budget=model.record.tube_budget,
    )
    report = {
        "config": config,
        "summary": {
            "force_bound_N": FORCE_BOUND,
            "tracking_error_mean": float(np.mean(tracking)),
            "tracking_error_std": float(np.std(tracking)),
            "free_end_error_mean": float(np.mean(end_tracking)),
            "free_end_error_std": float(np.std(end_tracking)),
            "inside_domain_fraction": float(np.mean(inside_domain)),
            "inputs_inside_fraction": float(np.mean(result.inputs_inside(system.U))),
            "tubes": tubes,
            "lumped_disturbance_max": float(lumped.max()),
            "lumped_disturbance_over_bound_fraction": float(np.mean(lumped > 1.0)),
            "runs_with_lumped_disturbance_over_bound": int(np.sum(np.any(lumped > 1.0, axis=1))),
        },
        "runs": [
            {
                "tracking_error": float(tracking[i]),
                "free_end_error": float(end_tracking[i]),
                "max_free_end_deviation": float(largest["free_end"][i]),
                "max_position_deviation": float(largest["position"][i]),
                "inside_domain": bool(inside_domain[i]),
            }
            for i in range(runs)
        ],
    }
    return report, result
