"""The paper's tracking experiment (section 4, "Evaluation of Performance"): many reference trajectories, a disturbance
protocol, total tracking error and tube statistics, as plain data."""

from __future__ import annotations

from typing import Any

import numpy as np

from tubeplan.files import load_system
from tubeplan.provenance import provenance
from tubeplan.sim.closed_loop import LinearFeedback, check_rk4_step, feedforward_controller, simulate
from tubeplan.sim.disturbances import make_disturbance
from tubeplan.sim.reference import lqr_gain, sample_references


def run_tracking_experiment(
    system_name: str,
    controller: str = "lqr",
    runs: int = 100,
    horizon: float = 10.0,
    dt: float = 0.01,
    disturbance: str = "paper",
    sigma: float = 1.0,
    seed: int = 0,
    model=None,
    plant=None,
) -> dict[str, Any]:
    """Run the experiment and return a JSON-ready report (schema: ``config``, ``summary``,
    ``runs`` with one entry per run, ``provenance``).  With ``model`` (a learned model) its
    controller is used and the runs are checked against its position and input tubes.

    ``plant``: the system the runs fly on (the references are planned on the model's system);
    default the system itself, or, for a learned model of a system (one with a ``plant_system``
    name, such as the learned rope), that true system."""
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    system = model.system if model is not None else load_system(system_name)
    if plant is None:
        plant = load_system(system.plant_system) if getattr(system, "plant_system", None) else system
    nominal = sample_references(system, runs, horizon=horizon, dt=dt, seed=seed)
    tube_radii: dict[str, float] = {}
    if model is not None:
        if sigma > model.sigma + 1e-12:
            raise ValueError(
                f"sigma {sigma:g} exceeds the disturbance bound {model.sigma:g} the model was certified for"
            )
        law = model.numpy_controller()
        controller = "model"
        # an output without a verified tube (alpha inf) has no radius to check against
        tube_radii = {
            name: model.tubes[name].alpha * sigma
            for name in ("position", "input")
            if name in model.tubes and np.isfinite(model.tubes[name].alpha)
        }
    elif controller == "lqr":
        law = LinearFeedback(lqr_gain(system))
    elif controller == "open-loop":
        law = feedforward_controller
    else:
        raise ValueError(f"unknown controller {controller!r}; known: lqr, open-loop")
    if not getattr(law, "sample_and_hold", False):
        # as in tubeplan attack: at a step RK4 cannot take, the runs would be the integrator's
        start, start_input = np.atleast_2d(nominal.x0)[0], np.atleast_2d(nominal.input_signal(0.0))[0]
        check_rk4_step(plant, law, start, start_input, dt)
    noise = make_disturbance(disturbance, runs, plant.p, sigma, horizon, seed=seed + 1)
    result = simulate(system, law, nominal, noise, horizon, dt, plant=plant)
    position = system.output("position")
    tracking = result.tracking_error(position)
    max_position = result.max_deviation(position)
    max_input = result.max_deviation(system.output("input"))
    inside_domain = result.inside_box(system.X, system.dynamics_states)
    inputs_inside = result.inputs_inside(system.U)
    inside_tubes = result.inside_tubes(system, tube_radii)
    config = dict(
        system=system.name,
        plant=plant.name,
        controller=controller,
        runs=runs,
        horizon=horizon,
        dt=dt,
        disturbance=disturbance,
        sigma=sigma,
        seed=seed,
    )
    return {
        "config": config,
        "summary": {
            "tracking_error_mean": float(np.mean(tracking)),
            "tracking_error_std": float(np.std(tracking)),
            "max_position_deviation_median": float(np.median(max_position)),
            "max_position_deviation_max": float(np.max(max_position)),
            "max_input_deviation_max": float(np.max(max_input)),
            "inside_domain_fraction": float(np.mean(inside_domain)),
            "inputs_inside_fraction": float(np.mean(inputs_inside)),
            "tube_radii": tube_radii,
            "tube_exits": {name: int(np.sum(~inside)) for name, inside in inside_tubes.items()},
        },
        "runs": [
            {
                "tracking_error": float(tracking[i]),
                "max_position_deviation": float(max_position[i]),
                "max_input_deviation": float(max_input[i]),
                "inside_domain": bool(inside_domain[i]),
                "inputs_inside": bool(inputs_inside[i]),
            }
            for i in range(runs)
        ],
        "provenance": provenance(config, seed),
    }
