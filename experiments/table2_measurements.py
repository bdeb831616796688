#!/usr/bin/env python
"""Measurements behind models/README.md's Table 2 notes (issue 14), each on the paper's protocol
(100 references, seed 0; piecewise-constant disturbance, seed 1; sigma = 1; 10 s at dt 0.01).

    .venv/bin/python experiments/table2_measurements.py ground-effect [MODEL ...]
        the same controllers on the Neural Lander with its ground-effect network and with the
        network's output zeroed (Fa = 0), beside full-state LQR controllers of growing gain, and
        the network's Jacobian over X: does the network keep the lander from the paper's 0.007?
    .venv/bin/python experiments/table2_measurements.py arm [MODEL ...]
        learned arm controllers and full-state LQR flown on references of the corrected sets
        (the paper's sets have none inside X and U)
    .venv/bin/python experiments/table2_measurements.py quadrotor-inputs MODEL
        the inputs a quadrotor controller uses under the protocol, against the paper's U (+-1)
    .venv/bin/python experiments/table2_measurements.py quadrotor-lqr [MODEL ...]
        full-state LQR controllers of growing gain on the quadrotor (and the named learned models):
        tracking error beside the inputs they use against the paper's U (+-1), so that the gain
        the paper's 0.032 needs, and whether it fits inside U, is a measured figure
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tubeplan.certify.models.model_file import load_model  # noqa: E402
from tubeplan.files import load_system  # noqa: E402
from tubeplan.paper.feedback import clipped_to, full_state_lqr  # noqa: E402
from tubeplan.sim.closed_loop import LinearFeedback, simulate  # noqa: E402
from tubeplan.sim.disturbances import make_disturbance  # noqa: E402
from tubeplan.sim.reference import sample_references  # noqa: E402
from tubeplan.systems.neural_lander import NeuralLander  # noqa: E402

RUNS, HORIZON, DT = 100, 10.0, 0.01


def fly(system, law):
    nominal = sample_references(system, RUNS, horizon=HORIZON, dt=DT, seed=0)
    noise = make_disturbance("paper", RUNS, system.p, 1.0, HORIZON, seed=1)
    return simulate(system, law, nominal, noise, HORIZON, DT)


def tracking(system, law) -> str:
    error = fly(system, law).tracking_error(system.output("position"))
    return f"{error.mean():.4f} +- {error.std():.4f}"


def ground_effect(models: list[str]) -> None:
    lander = load_system("neural_lander")
    layers = [(w.copy(), b.copy()) for w, b in lander.ground_effect]
    layers[-1] = (np.zeros_like(layers[-1][0]), np.zeros_like(layers[-1][1]))
    without = NeuralLander(layers)
    x = lander.X.sample(np.random.default_rng(0), 20_000)
    columns = []
    for i in (2, 3, 4, 5):  # pz, vx, vy, vz
        step = np.zeros(lander.n)
        step[i] = 1e-5
        columns.append((lander.f(x + step) - lander.f(x - step))[:, 3:] / 2e-5)
    norms = np.linalg.norm(np.stack(columns, -1), ord=2, axis=(1, 2))
    low = x[:, 2] < 0.3
    print(
        f"||d(Fa/m)/d(pz, v)||_2 over X: median {np.median(norms):.2f}, 99th percentile "
        f"{np.percentile(norms, 99):.2f}, max {norms.max():.2f}; below pz 0.3: median {np.median(norms[low]):.2f}"
    )
    laws = [(path, load_model(path).numpy_controller()) for path in models]
    laws += [
        (f"LQR, position weight {q:g}, R {r:g} I", LinearFeedback(full_state_lqr(lander, q, r)))
        for q, r in ((100, 1.0), (100, 0.1), (1000, 0.1), (1000, 0.01))
    ]
    for name, law in laws:
        print(f"{name}: with the ground-effect network {tracking(lander, law)}; Fa = 0 {tracking(without, law)}")


def arm(models: list[str]) -> None:
    system = load_system("two_link_arm", sets="corrected")
    for path in models:
        result = fly(system, load_model(path).numpy_controller())
        error = result.tracking_error(system.output("position"))
        inside = result.inside_box(system.X, system.dynamics_states).mean()
        print(
            f"{path} on the corrected sets: {error.mean():.4f} +- {error.std():.4f} "
            f"({inside:.0%} of the runs inside the corrected X)"
        )
    for q, r in ((1, 1.0), (100, 0.1), (100, 0.01), (1000, 0.01)):
        gain = full_state_lqr(system, q, r)
        for clip in (False, True):
            law = LinearFeedback(gain)
            result = fly(system, clipped_to(system.U, law) if clip else law)
            error = result.tracking_error(system.output("position"))
            print(
                f"LQR{' clipped to U' if clip else ''}, position weight {q:g}, R {r:g} I "
                f"(|K| {np.abs(gain).max():.0f}): {error.mean():.4f} +- {error.std():.4f}; "
                f"{input_usage(system, result)}",
                flush=True,
            )


def quadrotor_inputs(path: str) -> None:
    model = load_model(path)
    result = fly(model.system, model.numpy_controller())
    size = np.abs(result.u)
    print(
        f"{path}: |u| max {size.max(axis=(0, 1)).round(2)}, 99th percentile "
        f"{np.percentile(size, 99, axis=(0, 1)).round(2)}; share of steps with |u_j| > 1 "
        f"{(size > 1).mean(axis=(0, 1)).round(3)}; reference inputs within "
        f"[{result.u_ref.min():.2f}, {result.u_ref.max():.2f}]"
    )


def input_usage(system, result) -> str:
    """The feedback's share of steps with an input outside U, and the largest input per channel."""
    size = result.u
    outside = ((size < system.U.low) | (size > system.U.high)).any(axis=-1).mean()
    return f"inputs outside U at {outside:.1%} of the steps, max |u| {np.abs(size).max(axis=(0, 1)).round(2)}"


def quadrotor_lqr(models: list[str]) -> None:
    system = load_system("quadrotor")
    laws = [(path, load_model(path).numpy_controller()) for path in models]
    for q, r in ((1, 1.0), (10, 1.0), (100, 1.0), (100, 0.1), (1000, 0.1), (1000, 0.01)):
        gain = full_state_lqr(system, q, r)
        label = f"position weight {q:g}, R {r:g} I (|K| {np.abs(gain).max():.1f})"
        laws.append((f"LQR, {label}", LinearFeedback(gain)))
        laws.append((f"LQR clipped to U, {label}", clipped_to(system.U, LinearFeedback(gain))))
    for name, law in laws:
        result = fly(system, law)
        error = result.tracking_error(system.output("position"))
        print(f"{name}: {error.mean():.4f} +- {error.std():.4f}; {input_usage(system, result)}", flush=True)


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("ground-effect", "arm", "quadrotor-inputs", "quadrotor-lqr"):
        print(__doc__)
        return 2
    command, models = argv[0], argv[1:]
    if command == "ground-effect":
        ground_effect(models)
    elif command == "arm":
        arm(models)
    elif command == "quadrotor-lqr":
        quadrotor_lqr(models)
    else:
        quadrotor_inputs(models[0])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
