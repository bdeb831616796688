"""The worst-case disturbance attack: analytic worst cases of linear loops, the projection,
determinism, and the torch rollout against the production numpy simulator."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from tubeplan.sim.attack import (
    AttackResult,
    AttackTarget,
    CandidateDisturbance,
    attack,
    bang_bang,
    hover_nominal,
    nominal_from_simulator,
    project_to_ball,
    sines_nominal,
    torch_rollout,
)
from tubeplan.sim.closed_loop import LinearFeedback, TabulatedNominal, simulate
from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array

MODELS = Path(__file__).resolve().parents[1] / "models"


class _FirstOrder(ControlAffineSystem):
    """xdot = -a x + u + w per axis (``dim`` axes, one disturbance per axis)."""

    description = "test"
    input_names = ("u",)
    disturbance_dim = 1
    a = 0.5

    def _f(self, x, ops):
        return [-self.a * xi for xi in x]

    def _B(self, x, ops):
        return [[1.0 if i == j else 0.0 for j in range(len(x))] for i in range(len(x))]

    _Bw = _B


class _Scalar(_FirstOrder):
    name = "scalar"
    state_names = ("x",)
    position_states = ("x",)
    X = Box([-10.0], [10.0])
    U = Box([-10.0], [10.0])
    X0 = Xe0 = Box([0.0], [0.0])
    equilibrium_state = as_float_array([0.0])


class _Planar(_FirstOrder):
    name = "planar"
    state_names = ("x", "y")
    input_names = ("ux", "uy")
    disturbance_dim = 2
    position_states = ("x", "y")
    X = U = Box([-10.0] * 2, [10.0] * 2)
    X0 = Xe0 = Box([0.0] * 2, [0.0] * 2)
    equilibrium_state = as_float_array([0.0] * 2)


class _Oscillator(ControlAffineSystem):
    """A double integrator pushed by w; the controller makes it a damped oscillator."""

    name = "oscillator"
    description = "test"
    state_names = ("q", "v")
    input_names = ("u",)
    disturbance_dim = 1
    position_states = ("q",)
    X = Box([-10.0] * 2, [10.0] * 2)
    U = Box([-100.0], [100.0])
    X0 = Xe0 = Box([0.0] * 2, [0.0] * 2)
    equilibrium_state = as_float_array([0.0] * 2)

    def _f(self, x, ops):
        return [x[1], 0.0]

    def _B(self, x, ops):
        return [[0.0], [1.0]]

    _Bw = _B


def _linear_target(
    system: ControlAffineSystem, gain: np.ndarray, sigma: float, alphas=None, differentiable: bool = True
) -> AttackTarget:
    """u = u* - K (x - x*) in numpy and torch."""
    K = np.asarray(gain, dtype=float)
    K_t = torch.as_tensor(K.T)
    return AttackTarget(
        system, sigma, lambda: LinearFeedback(-K), lambda x, xr, ur: ur - (x - xr) @ K_t, differentiable, alphas or {}
    )


def _without_seconds(result: AttackResult) -> dict:
    data = result.to_data()
    data.pop("seconds")
    return data


def test_constant_push_is_the_worst_case_of_a_first_order_loop():
    # xdot = -a x + u + w, u = u* - k (x - x*): |x(T)| <= sigma (1 - exp(-c T)) / c, c = a + k,
    # reached by the constant push; the L-infinity gain 1 / c is the exact tube.
    system, k, sigma, T = _Scalar(), 1.5, 0.7, 2.0
    c = system.a + k
    exact = sigma * (1 - math.exp(-c * T)) / c
    target = _linear_target(system, [[k]], sigma, {"position": 1 / c, "input": 0.5 * k / c})
    result = attack(target, "hover", horizon=T, dt=0.02, segment=0.1, restarts=3, iters=15, seed=1)
    worst = result.worst["position"]
    assert worst.deviation == pytest.approx(exact, rel=1e-8)
    assert worst.deviation <= exact * (1 + 1e-8)  # nothing beyond RK4's error
    assert worst.by_kind["bang-bang"] == pytest.approx(exact, rel=1e-8)  # the ascent finds it too
    assert worst.time == pytest.approx(T)
    assert worst.tube_radius == pytest.approx(sigma / c)
    # the exact worst case of the hover linearisation (here the loop itself) over all time
    assert worst.linear_peak == pytest.approx(sigma / c, rel=1e-6)
    assert result.worst["input"].linear_peak == pytest.approx(sigma * k / c, rel=1e-6)
    # and, for a first-order loop, the invariant-ellipsoid argument at hover is exact too
    assert worst.hover_bound == pytest.approx(sigma / c, rel=1e-4)
    assert result.worst["input"].hover_bound == pytest.approx(sigma * k / c, rel=1e-4)
    assert worst.tightness == pytest.approx(1 / (1 - math.exp(-c * T)), rel=1e-8)
    assert worst.exceeded is False
    # the input tube was set at half the true gain: the attack shows it is exceeded
    inputs = result.worst["input"]
    assert inputs.deviation == pytest.approx(k * exact, rel=1e-8)
    assert inputs.exceeded is True and inputs.tightness == pytest.approx(0.5 / (1 - math.exp(-c * T)), rel=1e-8)
    assert np.all(np.abs(np.abs(worst.values) - sigma) < 1e-12)


def test_gradient_ascent_finds_the_bang_bang_worst_case_of_an_oscillator():
    # e'' + 2 z e' + (pi^2 + z^2) e = w: impulse response h(s) = exp(-z s) sin(pi s) / pi, zero at
    # whole seconds; the largest |e(T)| is sigma * integral_0^T |h|, reached by w = sigma sign h(T - t)
    # (switches at whole seconds, on the segment grid); the constant push gets far less.
    zeta, sigma, T = 0.3, 1.0, 3.0
    one_second = math.pi * (1 + math.exp(-zeta)) / (zeta**2 + math.pi**2)
    exact = sigma / math.pi * one_second * sum(math.exp(-zeta * j) for j in range(int(T)))
    gain = [[math.pi**2 + zeta**2, 2 * zeta]]
    result = attack(
        _linear_target(_Oscillator(), gain, sigma),
        "hover",
        outputs=["position"],
        horizon=T,
        dt=0.05,
        segment=0.1,
        restarts=4,
        iters=40,
        seed=0,
    )
    worst = result.worst["position"]
    assert worst.kind in ("gradient", "bang-bang")
    assert worst.deviation == pytest.approx(exact, rel=2e-3)
    assert worst.deviation <= exact * (1 + 2e-5)  # RK4 at dt = 0.05: +5.4e-6 on this very sequence
    assert worst.by_kind["constant"] < 0.8 * exact
    assert result.torch_numpy_gap < 1e-12
    # over all time the bang-bang sequence sums every half-period: the L1 norm of h
    forever = sigma / math.pi * one_second / (1 - math.exp(-zeta))
    assert worst.linear_peak == pytest.approx(forever, rel=1e-4) and worst.linear_peak > worst.deviation
    # the sequence switches at whole seconds: +, -, + over the three seconds (or the mirror image)
    signs = np.sign(worst.values[:, 0]).reshape(3, 10)
    assert np.all(signs == signs[:, :1]) and np.all(signs[:, 0] * signs[0, 0] == [1, -1, 1])


def test_projection_keeps_disturbances_in_the_ball():
    generator = torch.Generator().manual_seed(0)
    v = 3 * torch.randn(200, 7, 3, dtype=torch.float64, generator=generator)
    projected = project_to_ball(v, 1.0)
    norms = torch.linalg.vector_norm(projected, dim=-1)
    assert torch.all(norms <= 1 + 1e-15)
    inside = torch.linalg.vector_norm(v, dim=-1) <= 1
    assert torch.equal(projected[inside], v[inside])
    assert torch.all(project_to_ball(torch.zeros(2, 3, dtype=torch.float64)) == 0)
    rounded = bang_bang(v.numpy(), 0.4)
    np.testing.assert_allclose(np.linalg.norm(rounded, axis=-1), 0.4, rtol=1e-14)
    signal = CandidateDisturbance(
        rounded[:, :, :2] * 2,
        0.1,
        0.4,
        np.tile([0.6, 0.8], (200, 1)),
        np.where(np.arange(200) % 2 == 0, 0.7, 0.0),
        np.zeros(200),
    )
    for t in np.linspace(0, 1, 23):
        assert np.all(np.linalg.norm(signal(t, None), axis=-1) <= 0.4)


def test_planar_attack_stays_in_the_ball_and_finds_the_constant_push():
    system, k, sigma, T = _Planar(), 1.0, 0.5, 1.5
    c = system.a + k
    result = attack(
        _linear_target(system, k * np.eye(2), sigma),
        "hover",
        outputs=["position"],
        horizon=T,
        dt=0.05,
        segment=0.25,
        restarts=2,
        iters=8,
        seed=3,
    )
    worst = result.worst["position"]
    assert worst.deviation == pytest.approx(sigma * (1 - math.exp(-c * T)) / c, rel=1e-7)
    assert np.all(np.linalg.norm(worst.values, axis=-1) <= sigma * (1 + 1e-12))
    assert worst.tube_radius is None and worst.tightness is None and worst.exceeded is None


def test_attack_is_deterministic_under_a_seed_and_round_trips_through_json():
    target = _linear_target(_Oscillator(), [[4.0, 1.0]], 1.0, {"position": 0.5})
    first = attack(target, "hover", horizon=1.0, dt=0.05, segment=0.1, restarts=3, iters=6, seed=5)
    second = attack(target, "hover", horizon=1.0, dt=0.05, segment=0.1, restarts=3, iters=6, seed=5)
    assert _without_seconds(first) == _without_seconds(second)
    text = first.to_json()
    again = AttackResult.from_json(text)
    assert again.to_data() == first.to_data()
    assert first.counts["torch_iterations"] == 6 and first.counts["simulations"] == 1


def test_search_respects_its_budget_and_finds_the_constant_push():
    system, k, sigma, T = _Scalar(), 1.5, 1.0, 2.0
    c = system.a + k
    target = _linear_target(system, [[k]], sigma, differentiable=False)
    result = attack(
        target, "hover", outputs=["position"], horizon=T, dt=0.05, segment=0.25, budget=12, restarts=2, iters=5, seed=0
    )
    assert result.settings.method == "search"
    assert result.counts["simulated_runs"] <= 12
    # RK4 at c dt = 0.1: 7e-8 below the exact value
    assert result.worst["position"].deviation == pytest.approx(sigma * (1 - math.exp(-c * T)) / c, rel=1e-6)
    assert result.torch_numpy_gap is None  # surrogate rows are not a check of an exact rollout


def test_an_output_without_a_tube_has_no_radius_and_writes_strict_json():
    system, k, sigma, T = _Scalar(), 1.5, 1.0, 1.0
    target = _linear_target(system, [[k]], sigma, {"position": math.inf}, differentiable=False)
    result = attack(
        target, "hover", outputs=["position"], horizon=T, dt=0.05, segment=0.25, budget=4, restarts=2, iters=5, seed=0
    )
    worst = result.worst["position"]
    assert worst.tube_radius is None and worst.tightness is None and worst.exceeded is None
    json.dumps(result.to_data(), allow_nan=False)


def test_a_step_rk4_cannot_take_is_refused_with_the_step_it_needs():
    # xdot = -(a + k) x: the loop decays at 4000.5 1/s, and RK4 at dt 0.05 (z = -200) multiplies
    # the mode by about 7e7 a step; the largest stable step is 2.785 / 4000.5 = 7.0e-4.
    system, k, sigma = _Scalar(), 4000.0, 1.0
    target = _linear_target(system, [[k]], sigma, {"position": 0.01}, differentiable=False)
    with pytest.raises(ValueError, match=r"dt 0.05 is too large.*\|lambda\| = 4e\+03 1/s.*use dt 0.00069 or smaller"):
        attack(target, "hover", outputs=["position"], horizon=2.0, dt=0.05, segment=0.25, budget=6, restarts=2, iters=5)


def test_the_tracking_experiment_refuses_a_step_rk4_cannot_take():
    # a PVTOL controller with 1e4 times the LQR gain puts closed-loop modes far beyond RK4's
    # region at dt 0.01; tubeplan simulate must refuse instead of reporting the integrator's runs
    from types import SimpleNamespace

    from tubeplan.evaluate.tracking import run_tracking_experiment
    from tubeplan.sim.closed_loop import LinearFeedback
    from tubeplan.sim.reference import lqr_gain
    from tubeplan.systems import get_system

    pvtol = get_system("pvtol")
    stiff = SimpleNamespace(
        system=pvtol, sigma=1.0, tubes={}, numpy_controller=lambda: LinearFeedback(1e4 * lqr_gain(pvtol))
    )
    with pytest.raises(ValueError, match="dt 0.01 is too large for this closed loop"):
        run_tracking_experiment("pvtol", model=stiff, runs=1, horizon=1.0, dt=0.01)


def test_rk4_amplification_matches_its_stability_boundary():
    from tubeplan.sim.closed_loop import rk4_amplification

    # on the negative real axis RK4 is stable up to z = -2.785 (the polynomial's real root of |R| = 1)
    assert rk4_amplification(np.array([-2.78]))[0] < 1 < rk4_amplification(np.array([-2.80]))[0]
    assert rk4_amplification(np.array([0.0]))[0] == 1.0
    np.testing.assert_allclose(rk4_amplification(np.array([-0.1])), [np.exp(-0.1)], rtol=1e-6)


def test_a_diverging_closed_loop_is_an_unbounded_worst_case_not_a_crash():
    # u = +4000 x: the loop itself grows at 3999.5 1/s (no step refuses it: its mode does not
    # decay), so every run overflows within the horizon, and the attack says so
    system, k, sigma, T = _Scalar(), -4000.0, 1.0, 2.0
    target = _linear_target(system, [[k]], sigma, {"position": 0.01}, differentiable=False)
    result = attack(
        target, "hover", outputs=["position"], horizon=T, dt=0.05, segment=0.25, budget=6, restarts=2, iters=5, seed=0
    )
    worst = result.worst["position"]
    assert worst.diverged and math.isinf(worst.deviation)
    assert worst.exceeded is True and worst.tightness == 0.0
    assert 0 < worst.time < T  # the longest horizon over which the loop stayed finite
    assert worst.left_domain_at is not None and worst.left_domain_at <= worst.time  # it left X first
    assert result.counts["diverged"] == result.counts["simulated_runs"]
    data = json.loads(json.dumps(result.to_data(), allow_nan=False))  # strict JSON: null for unbounded
    assert data["worst"]["position"]["deviation"] is None
    assert AttackResult.from_data(data).worst["position"].deviation == math.inf


@pytest.fixture(scope="module")
def pvtol_target():
    import tubeplan

    return AttackTarget.from_model(tubeplan.load_model(MODELS / "pvtol_nnrccm_position_input.safetensors"))


@pytest.mark.parametrize("kind", ["hover", "sines"])
def test_torch_rollout_matches_the_numpy_simulator(pvtol_target, kind):
    system = pvtol_target.system
    horizon, dt, segment = 1.0, 0.02, 0.1
    nominal = (
        hover_nominal(system, horizon, dt) if kind == "hover" else sines_nominal(system, horizon, dt, count=2, seed=4)
    )
    rows = np.arange(nominal.count).repeat(2)
    rng = np.random.default_rng(0)
    values = np.clip(rng.standard_normal((rows.size, 10, 1)), -1, 1)
    disturbance = CandidateDisturbance(values, segment, 1.0)
    reference = simulate(system, pvtol_target.numpy_controller(), nominal.rows(rows), disturbance, horizon, dt)
    np.testing.assert_array_equal(nominal.x_grid[rows], reference.x_ref)
    np.testing.assert_array_equal(nominal.u_grid[rows], reference.u_ref)
    stage_times = nominal.t[:-1, None] + np.array([0.0, 0.5, 0.5, 1.0]) * dt
    w_stage = np.stack([np.stack([disturbance(t, None) for t in step], axis=1) for step in stage_times], axis=1)
    as_tensor = lambda a: torch.as_tensor(np.ascontiguousarray(a))  # noqa: E731
    with torch.no_grad():
        x, u = torch_rollout(
            system,
            pvtol_target.torch_controller,
            as_tensor(nominal.x_stage[rows]),
            as_tensor(nominal.u_stage[rows]),
            as_tensor(nominal.x_grid[rows, -1]),
            as_tensor(nominal.u_grid[rows, -1]),
            as_tensor(w_stage),
            dt,
        )
    np.testing.assert_allclose(x.numpy(), reference.x, atol=1e-11, rtol=0)
    np.testing.assert_allclose(u.numpy(), reference.u, atol=1e-11, rtol=0)
    assert np.max(np.abs(reference.x - reference.x_ref)) > 1e-2  # the disturbance did push


def test_tabulated_nominal_reference_matches_the_simulator():
    system = _Oscillator()
    t = np.linspace(0.0, 1.0, 6)
    x = np.stack([np.sin(t), np.cos(t)], axis=1)
    u = -np.sin(t)[:, None]
    table = TabulatedNominal(t=t, x=x, u=u, hold_input=True)
    nominal = nominal_from_simulator(system, table, 1.0, 0.05, "tabulated")
    result = simulate(
        system,
        LinearFeedback(-np.array([[4.0, 1.0]])),
        nominal.rows(np.zeros(3, int)),
        CandidateDisturbance(np.full((3, 1, 1), 0.3), 1.0, 1.0),
        1.0,
        0.05,
    )
    np.testing.assert_array_equal(result.x_ref, nominal.x_grid[[0, 0, 0]])
    np.testing.assert_array_equal(result.u_ref, nominal.u_grid[[0, 0, 0]])


def test_a_plan_nominal_sets_the_grid_as_the_closed_loop_check_does():
    # a plan resting at the equilibrium: the attack on it is the hover attack on the plan's grid
    system, gain = _Oscillator(), [[4.0, 1.0]]
    plan = {"t": np.linspace(0.0, 1.2, 5).tolist(), "x": np.zeros((5, 2)).tolist(), "u": np.zeros((4, 1)).tolist()}
    target = _linear_target(system, gain, 1.0)
    on_plan = attack(target, plan, outputs=["position"], dt=0.04, segment=0.1, restarts=2, iters=4)
    assert on_plan.settings.nominal == "plan"
    # 0.3 s intervals: ceil(0.3 / 0.04) = 8 whole steps each
    assert on_plan.settings.horizon == pytest.approx(1.2) and on_plan.settings.dt == pytest.approx(0.0375)
    hover = attack(target, "hover", outputs=["position"], horizon=1.2, dt=0.0375, segment=0.1, restarts=2, iters=4)
    assert on_plan.worst["position"].deviation == pytest.approx(hover.worst["position"].deviation, rel=1e-12)
