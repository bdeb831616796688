"""Known answers for the simulator: RK4 order, exact linear solutions, exact tracking,
disturbance bounds and the paper's protocol."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tubeplan.files import load_system
from tubeplan.sim.closed_loop import (
    LinearFeedback,
    NominalInput,
    TabulatedNominal,
    feedforward_controller,
    piecewise_constant_signal,
    rk4_step,
    simulate,
    time_grid,
)
from tubeplan.sim.disturbances import (
    ConstantDisturbance,
    PaperProtocolDisturbance,
    SinusoidalWind,
    ZeroDisturbance,
    make_disturbance,
)
from tubeplan.sim.reference import lqr_gain, sample_references
from tubeplan.systems import get_system
from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array

PVTOL = get_system("pvtol")


def _smooth_input(t: float) -> np.ndarray:
    u_eq = PVTOL.equilibrium_input()
    return u_eq + np.array([0.05 * np.sin(1.3 * t), -0.04 * np.cos(0.7 * t)])


def _open_loop_final_state(dt: float, horizon: float = 1.0) -> np.ndarray:
    nominal = NominalInput(x0=np.array([0.0, 0.0, 0.05, 0.6, 0.1, 0.0]), input_signal=_smooth_input)
    result = simulate(PVTOL, feedforward_controller, nominal, ZeroDisturbance(1, 1), horizon, dt)
    return result.x[0, -1]


def test_rk4_has_order_four_on_pvtol():
    reference = _open_loop_final_state(1 / 640)
    errors = [np.linalg.norm(_open_loop_final_state(dt) - reference) for dt in (1 / 20, 1 / 40, 1 / 80)]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    # Halving dt divides the error by 2^4 = 16 for a fourth-order method.
    assert all(13.0 < r < 19.0 for r in ratios), ratios


class _LinearSystem(ControlAffineSystem):
    """xdot = A x + B u + Bw w with constant matrices (for exact solutions)."""

    name = "linear"
    description = "test"
    state_names = ("a", "b", "c")
    input_names = ("u",)
    disturbance_dim = 1
    position_states = ("a",)
    X = Box([-10.0] * 3, [10.0] * 3)
    U = Box([-10.0], [10.0])
    X0 = Box([0.0] * 3, [0.0] * 3)
    Xe0 = Box([0.0] * 3, [0.0] * 3)
    equilibrium_state = as_float_array([0.0] * 3)
    A = np.array([[-0.5, 1.0, 0.0], [-1.0, -0.5, 0.0], [0.0, 0.3, -2.0]])

    def _f(self, x, ops):
        return [sum(self.A[i, j] * x[j] for j in range(3)) for i in range(3)]

    def _B(self, x, ops):
        return [[0.0], [1.0], [0.0]]

    def _Bw(self, x, ops):
        return [[1.0], [0.0], [0.0]]


def test_rk4_reproduces_linear_exact_solution():
    system = _LinearSystem()
    x0 = np.array([1.0, -0.5, 2.0])
    result = simulate(
        system,
        feedforward_controller,
        NominalInput(x0, lambda t: np.zeros(1)),
        ZeroDisturbance(1, 1),
        horizon=2.0,
        dt=0.01,
    )
    for k in (50, 100, 200):
        exact = torch.linalg.matrix_exp(torch.tensor(system.A * result.t[k])).numpy() @ x0
        np.testing.assert_allclose(result.x[0, k], exact, atol=1e-9)


def test_rk4_step_is_exact_for_cubic_in_time():
    # y' = 3 t^2 is integrated exactly by a fourth-order method.
    y = rk4_step(lambda t, y: np.array([3 * t**2]), 0.5, np.array([0.125]), 0.25)
    assert y[0] == pytest.approx(0.75**3, abs=1e-15)


@pytest.mark.parametrize("name", ["pvtol", "quadrotor", "neural_lander"])
def test_feedback_controller_tracks_exactly_without_disturbance(name):
    system = load_system(name)
    rng = np.random.default_rng(3)
    gain = rng.standard_normal((system.m, system.n))  # any gain: u = u* at x = x*
    nominal = sample_references(system, 4, horizon=2.0, dt=0.02, seed=1)
    result = simulate(system, LinearFeedback(gain), nominal, ZeroDisturbance(4, system.p), 2.0, 0.02)
    np.testing.assert_array_equal(result.x, result.x_ref)
    np.testing.assert_array_equal(result.u, result.u_ref)
    assert np.all(result.max_deviation(system.output("all")) == 0.0)


def test_tabulated_nominal_is_interpolated_through_knots():
    t_knots = np.linspace(0, 1, 11)
    ref = simulate(
        PVTOL,
        feedforward_controller,
        NominalInput(np.array([0, 0, 0.05, 0.6, 0.1, 0.0]), _smooth_input),
        ZeroDisturbance(1, 1),
        1.0,
        0.1,
    )
    table = TabulatedNominal(t=t_knots, x=ref.x[0], u=ref.u[0])
    result = simulate(PVTOL, LinearFeedback(lqr_gain(PVTOL)), table, ZeroDisturbance(1, 1), 1.0, 0.1)
    np.testing.assert_allclose(result.x_ref[0], ref.x[0], atol=1e-12)
    np.testing.assert_allclose(result.u_ref[0], ref.u[0], atol=1e-12)


def test_piecewise_constant_signal_holds_values():
    signal = piecewise_constant_signal(np.array([0.0, 1.0, 2.0]), np.array([[1.0], [2.0]]))
    assert signal(0.0)[0] == 1.0 and signal(0.999)[0] == 1.0 and signal(1.0)[0] == 2.0 and signal(5.0)[0] == 2.0


def test_lqr_stabilises_pvtol_from_an_offset():
    nominal = NominalInput(PVTOL.equilibrium_state, lambda t: PVTOL.equilibrium_input())
    x0 = np.array([0.3, -0.2, 0.2, 0.3, -0.2, 0.1])
    result = simulate(PVTOL, LinearFeedback(lqr_gain(PVTOL)), nominal, ZeroDisturbance(1, 1), 20.0, 0.02, x0=x0)
    attitude_and_velocity = list(PVTOL.dynamics_states)
    assert np.linalg.norm(result.x[0, -1, attitude_and_velocity]) < 1e-3 * np.linalg.norm(x0)
    # positions are left free: the vehicle comes to rest somewhere
    assert np.linalg.norm(result.x[0, -1, :2] - result.x[0, -51, :2]) < 1e-3


# ---- disturbances -------------------------------------------------------------------------
@pytest.mark.parametrize("dim", [1, 3])
@pytest.mark.parametrize("kind", ["paper", "constant", "wind", "none"])
def test_every_disturbance_respects_its_bound(kind, dim):
    sigma = 0.7
    w = make_disturbance(kind, 50, dim, sigma, horizon=10.0, seed=4)
    norms = np.array([np.linalg.norm(w(t, None), axis=1) for t in np.linspace(0, 10, 1001)])
    assert norms.shape == (1001, 50)
    assert np.all(norms <= sigma)
    if kind == "constant":
        np.testing.assert_allclose(norms, sigma)
    if kind == "wind":
        assert norms.max() > 0.95 * sigma


def test_paper_protocol_pieces_follow_their_ranges():
    sigma, horizon = 1.0, 30.0
    w = PaperProtocolDisturbance(runs=200, dim=2, sigma=sigma, horizon=horizon, seed=7)
    finite = np.isfinite(w.starts)
    durations = w.durations[finite]
    assert np.all((durations >= 0) & (durations <= 1.0))
    assert abs(durations.mean() - 0.5) < 0.02  # U[0, 1]
    assert np.all(w.starts[:, 0] == 0.0)
    assert np.all(w.starts[:, -1] + w.durations[:, -1] > horizon)  # pieces cover the horizon
    norms = np.linalg.norm(w.values, axis=-1)
    assert norms.min() >= 0.1 - 1e-12 and norms.max() <= sigma
    assert abs(norms.mean() - 0.55) < 0.02  # U[0.1, 1]
    # directions are uniform: the mean direction is near zero in every coordinate
    assert np.all(np.abs((w.values / norms[..., None]).reshape(-1, 2).mean(axis=0)) < 0.05)
    # piecewise constant in time: the value at a piece's start equals its mid-piece value
    run = 3
    for start, duration, value in zip(w.starts[run, :5], w.durations[run, :5], w.values[run, :5]):
        np.testing.assert_array_equal(w(start + duration / 2, None)[run], value)


def test_paper_protocol_one_dimensional_directions_are_signs():
    w = PaperProtocolDisturbance(runs=100, dim=1, sigma=1.0, horizon=5.0, seed=0)
    signs = np.sign(w.values[..., 0])
    assert set(np.unique(signs)) == {-1.0, 1.0}


def test_disturbances_are_reproducible_from_the_seed():
    a = make_disturbance("paper", 5, 2, 1.0, 10.0, seed=11)
    b = make_disturbance("paper", 5, 2, 1.0, 10.0, seed=11)
    c = make_disturbance("paper", 5, 2, 1.0, 10.0, seed=12)
    assert np.array_equal(a(3.3, None), b(3.3, None)) and not np.array_equal(a(3.3, None), c(3.3, None))


def test_constant_direction_and_bad_arguments():
    w = ConstantDisturbance(runs=3, dim=2, sigma=2.0, direction=np.array([3.0, 4.0]))
    np.testing.assert_allclose(w(0.0, None), [[1.2, 1.6]] * 3)
    with pytest.raises(ValueError, match="direction"):
        ConstantDisturbance(runs=1, dim=2, sigma=1.0, direction=np.zeros(2))
    with pytest.raises(ValueError, match="sigma"):
        SinusoidalWind(runs=1, dim=1, sigma=-1.0)
    with pytest.raises(ValueError, match="unknown disturbance"):
        make_disturbance("gale", 1, 1, 1.0, 1.0)


# ---- results -------------------------------------------------------------------------------
def test_tracking_error_and_tube_checks_on_a_known_offset():
    # A constant position offset of (0.3, 0.4) without dynamics effects: translation invariance
    # makes the offset persist exactly under open loop, so every statistic has a known value.
    nominal = NominalInput(PVTOL.equilibrium_state, lambda t: PVTOL.equilibrium_input())
    x0 = np.array([0.3, 0.4, 0, 0, 0, 0])
    result = simulate(PVTOL, feedforward_controller, nominal, ZeroDisturbance(1, 1), 1.0, 0.1, x0=x0)
    position = PVTOL.output("position")
    np.testing.assert_allclose(result.tracking_error(position), [0.5], atol=1e-12)
    np.testing.assert_allclose(result.max_deviation(position), [0.5], atol=1e-12)
    assert result.inside_tubes(PVTOL, {"position": 0.51, "input": 0.0}) == {
        "position": np.array([True]),
        "input": np.array([True]),
    }
    assert not result.inside_tubes(PVTOL, {"position": 0.49})["position"][0]
    assert result.inside_box(PVTOL.X, PVTOL.dynamics_states)[0]
    assert not result.inside_box(PVTOL.X)[0]  # px = 0.3 lies outside px <= 0


def test_simulate_rejects_bad_shapes():
    nominal = NominalInput(PVTOL.equilibrium_state, lambda t: PVTOL.equilibrium_input())
    with pytest.raises(ValueError, match="x0"):
        simulate(PVTOL, feedforward_controller, nominal, ZeroDisturbance(1, 1), 1.0, 0.1, x0=np.zeros(5))
    with pytest.raises(ValueError, match="whole number"):
        time_grid(1.0, 0.3)
    with pytest.raises(ValueError, match="NaN"):
        simulate(PVTOL, feedforward_controller, nominal, ZeroDisturbance(1, 1), 1.0, 0.1, x0=np.full(6, np.nan))


def test_reference_generator_stays_in_domain_and_is_seeded():
    nominal = sample_references(PVTOL, 10, horizon=5.0, dt=0.02, seed=5)
    assert np.all(PVTOL.X0.contains(nominal.x0))
    result = simulate(PVTOL, feedforward_controller, nominal, ZeroDisturbance(10, 1), 5.0, 0.02)
    assert np.all(result.inside_box(PVTOL.X, PVTOL.dynamics_states))
    assert np.all(result.inputs_inside(PVTOL.U))
    # the reference moves: it is not just hover
    assert np.all(np.ptp(result.x_ref[:, :, 0], axis=1) > 0.1)
    again = sample_references(PVTOL, 10, horizon=5.0, dt=0.02, seed=5)
    np.testing.assert_array_equal(nominal.x0, again.x0)
    np.testing.assert_array_equal(nominal.input_signal(1.0), again.input_signal(1.0))
