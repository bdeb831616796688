"""The rope's data pipeline: demonstrations, the learned model, its error bound, the plant split."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tubeplan.rope.demonstrations import DemonstrationSettings, generate_demonstrations, split_trajectories
from tubeplan.rope.dynamics_fit import FitSettings, fit_dynamics, model_error_bound, prediction_errors
from tubeplan.systems import get_system
from tubeplan.systems.learned_dynamics import LearnedRope, layers_from_tensors, layers_to_tensors

SMALL = DemonstrationSettings(trajectories=6, horizon=0.4)


@pytest.fixture(scope="module")
def rope():
    return get_system("rope_true")


@pytest.fixture(scope="module")
def data(rope):
    return generate_demonstrations(rope, SMALL)


def test_demonstrations_are_seeded_and_shaped(rope, data):
    again = generate_demonstrations(rope, SMALL)
    steps = int(round(SMALL.horizon / SMALL.record_dt))
    assert data["x"].shape == (6, steps + 1, 22) and data["u"].shape == (6, steps, 2)
    assert data["xdot"].shape == (6, steps, 22)
    assert np.array_equal(data["x"], again["x"])
    assert np.all(rope.U.contains(data["u"]))
    # the recorded rates are the true rope's at the recorded states and inputs
    assert np.allclose(data["xdot"][:, 3], rope.xdot(data["x"][:, 3], data["u"][:, 3]))
    other = generate_demonstrations(rope, DemonstrationSettings(trajectories=6, horizon=0.4, seed=1))
    assert not np.allclose(other["x"], data["x"])


def test_split_is_by_whole_trajectories():
    train, held = split_trajectories(10, 0.2, 0)
    assert len(held) == 2 and len(train) == 8 and not set(train) & set(held)


@pytest.fixture(scope="module")
def fitted(rope, data):
    train, held = split_trajectories(6, 0.34, 0)
    layers, linear, summary = fit_dynamics(rope, data, train, FitSettings(hidden=(8,), steps=30, batch_size=64))
    return layers, linear, held


def test_learned_model_is_exact_at_rest_and_agrees_across_backends(rope, fitted):
    layers, linear, _ = fitted
    model = LearnedRope(layers, np.full(18, 0.5), linear)
    assert np.allclose(model.f(model.equilibrium_state), 0.0, atol=1e-12)
    assert np.allclose(model.equilibrium_input(), 0.0)
    assert model.input_matrix_is_constant and model.actuated_states == (2, 3)
    assert model.p == 18
    rng = np.random.default_rng(0)
    x, u, w = model.X.sample(rng, 4), model.U.sample(rng, 4), rng.standard_normal((4, 18))
    value = model.xdot(x, u, w)
    assert np.allclose(model.xdot(torch.tensor(x), torch.tensor(u), torch.tensor(w)).numpy(), value)
    casadi_value = np.stack([np.array(model.casadi_functions["xdot"](x[i], u[i], w[i])).ravel() for i in range(4)])
    assert np.allclose(casadi_value, value)
    # the gripper's kinematics are exact; the disturbance enters the learned rows only
    assert np.allclose(value[:, :2], x[:, 2:4]) and np.allclose(value[:, 2:4], u)
    assert np.allclose(model.Bw(x[0])[4:], np.diag(np.full(18, 0.5)))


def test_parameters_round_trip_through_tensors(fitted):
    layers, linear, _ = fitted
    scale = np.linspace(0.1, 1.0, 18)
    again, linear_again, scale_again = layers_from_tensors(layers_to_tensors(layers, linear, scale))
    assert np.allclose(scale_again, scale) and np.allclose(linear_again[0], linear[0])
    system = get_system("rope", parameters=layers_to_tensors(layers, linear, scale))
    assert system.name == "rope" and system.plant_system == "rope_true"
    with pytest.raises(ValueError):
        layers_from_tensors({k: v for k, v in layers_to_tensors(layers, linear, scale).items() if k != "linear_bias"})


def test_error_bound_covers_every_evaluation_point(rope, data, fitted):
    layers, linear, held = fitted
    model = LearnedRope(layers, np.ones(18), linear)
    points = data["x"][held, :-1].reshape(-1, 22)
    bound = model_error_bound(rope, model, {"held_out": points})
    scaled = LearnedRope(layers, np.asarray(bound["disturbance_scale"]), linear)
    # at each point and a worst-ish force, the residual is Bw_hat w with ||w|| <= 1
    rng = np.random.default_rng(1)
    force = rng.standard_normal((len(points), 2))
    force /= np.linalg.norm(force, axis=1, keepdims=True)
    u = rope.U.sample(rng, len(points))
    residual = rope.xdot(points, u, force) - scaled.xdot(points, u)
    assert np.allclose(residual[:, :4], 0.0)
    w = residual[:, 4:] / np.asarray(bound["disturbance_scale"])
    assert np.all(np.linalg.norm(w, axis=1) <= 1.0 + 1e-9)
    errors = prediction_errors(model, data, held, horizons=(0.2,))
    assert errors["held_out_points"] == len(points) and np.isfinite(errors["rate_rms"])


def test_simulate_flies_the_plant_and_integrates_the_nominal_on_the_model(rope, fitted):
    from tubeplan.sim.closed_loop import (
        NominalInput,
        feedforward_controller,
        piecewise_constant_signal,
        rk4_step,
        simulate,
        time_grid,
    )
    from tubeplan.sim.disturbances import ZeroDisturbance

    layers, linear, _ = fitted
    model = LearnedRope(layers, np.full(18, 0.5), linear)
    grid = time_grid(0.05, 0.01)
    inputs = np.full((2, grid.size, 2), 0.3)
    x0 = np.zeros((2, 22))
    x0[:, 4] = 0.1
    nominal = NominalInput(x0=x0, input_signal=piecewise_constant_signal(grid, inputs), hold=True)
    result = simulate(model, feedforward_controller, nominal, ZeroDisturbance(2, rope.p), 0.05, 0.01, plant=rope)
    x_model, x_plant = x0.copy(), x0.copy()
    for _ in range(grid.size - 1):
        x_model = rk4_step(lambda t, y: model.xdot(y, inputs[:, 0]), 0.0, x_model, 0.01)
        x_plant = rk4_step(lambda t, y: rope.xdot(y, inputs[:, 0], np.zeros((2, 2))), 0.0, x_plant, 0.01)
    assert np.allclose(result.x_ref[:, -1], x_model) and np.allclose(result.x[:, -1], x_plant)
    assert not np.allclose(x_model, x_plant)


def test_rope_commands_write_the_dataset_and_the_model(tmp_path, capsys):
    from tubeplan.cli import main
    from tubeplan.commands.rope import read_demonstrations
    from tubeplan.files import read_tensors

    data = tmp_path / "demos.npz"
    assert main(["rope", "demonstrations", "--trajectories", "5", "--horizon", "0.2", "--out", str(data)]) == 0
    assert "5 demonstrations x 10 steps of 0.02 s = 50 (x, u, xdot) samples" in capsys.readouterr().out
    loaded = read_demonstrations(data)
    assert loaded["x"].shape == (5, 11, 22) and loaded["provenance"]["seed"] == 0
    out = tmp_path / "dynamics.safetensors"
    assert (
        main(
            [
                "rope",
                "fit",
                "--data",
                str(data),
                "--out",
                str(out),
                "--steps",
                "5",
                "--hidden",
                "4",
                "--uniform-points",
                "50",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "rho = " in printed and "held_out points" in printed
    tensors, metadata = read_tensors(out, "rope dynamics")
    assert tensors["disturbance_scale"].shape == (18,) and "model_error_bound" in metadata["report"]
    assert get_system("rope", parameters=tensors).p == 18


def test_the_shipped_learned_rope_loads_and_stands_for_the_true_rope():
    from tubeplan.files import load_system

    system = load_system("rope")
    assert system.plant_system == "rope_true" and system.n == 22 and system.p == 18
    assert np.allclose(system.equilibrium_input(), 0.0)
