"""Known answers for the true 10-link rope (tubeplan.systems.rope)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from tubeplan.sim.closed_loop import rk4_step
from tubeplan.systems import get_system
from tubeplan.systems import rope as R


@pytest.fixture(scope="module")
def rope():
    return get_system("rope_true")


def _states(rope, count, seed=0):
    return rope.X.sample(np.random.default_rng(seed), count)


def test_dimensions_and_structure(rope):
    assert (rope.n, rope.m, rope.p) == (22, 2, 2)
    assert rope.input_matrix_is_constant
    assert rope.actuated_states == (2, 3)
    assert rope.dynamics_states == tuple(range(2, 22))  # translation invariant in the gripper position


def test_hanging_straight_down_is_an_equilibrium(rope):
    x = rope.equilibrium_state
    assert np.allclose(rope.f(x), 0.0)
    assert np.allclose(rope.equilibrium_input(), 0.0)
    nodes = R.node_positions(x)
    assert np.allclose(nodes[:, 0], 0.0)
    assert np.allclose(nodes[-1], [0.0, -R.LINKS * R.LENGTH])


def test_backends_agree(rope):
    rng = np.random.default_rng(1)
    x, u, w = _states(rope, 6), rope.U.sample(rng, 6), rng.standard_normal((6, 2))
    reference = rope.xdot(x, u, w)
    torch_value = rope.xdot(torch.tensor(x), torch.tensor(u), torch.tensor(w)).numpy()
    casadi_value = np.stack([np.array(rope.casadi_functions["xdot"](x[i], u[i], w[i])).ravel() for i in range(6)])
    assert np.allclose(torch_value, reference, atol=1e-10)
    assert np.allclose(casadi_value, reference, atol=1e-9)


def test_jacobian_against_finite_differences(rope):
    rng = np.random.default_rng(2)
    x, u, w = _states(rope, 1, seed=3)[0], rope.U.sample(rng, 1)[0], rng.standard_normal(2)
    A = np.array(rope.casadi_functions["A"](x, u, w))
    step = 1e-6
    fd = np.stack(
        [(rope.xdot(x + step * e, u, w) - rope.xdot(x - step * e, u, w)) / (2 * step) for e in np.eye(22)], axis=1
    )
    assert np.allclose(A, fd, atol=1e-5 * max(1.0, np.abs(A).max()))
    jac = torch.autograd.functional.jacobian(lambda y: rope.xdot(y, torch.tensor(u), torch.tensor(w)), torch.tensor(x))
    assert np.allclose(jac.numpy(), A, atol=1e-8)


def test_batched_forward_jacobian_matches_casadi(rope):
    """vmap(jacfwd(f)), the form the certificate conditions use: torch 2.13's forward-mode
    derivative of linalg.solve under vmap is wrong, so the backend's solve must not rely on it."""
    x = _states(rope, 4, seed=5)
    batched = torch.func.vmap(torch.func.jacfwd(rope.f))(torch.tensor(x)).numpy()
    symbolic = np.stack([np.array(rope.casadi_functions["A"](xi, np.zeros(2), np.zeros(2))) for xi in x])
    np.testing.assert_allclose(batched, symbolic, rtol=1e-9, atol=1e-9 * np.abs(symbolic).max())


def test_batched_forward_jacobian_in_float32(rope):
    """The trainer differentiates in float32; there inv's forward-mode derivative under vmap once
    made a float64 tangent and failed ("expected scalar type Double but found Float")."""
    x = torch.tensor(_states(rope, 3, seed=6))
    jacobian = torch.func.vmap(torch.func.jacfwd(rope.f))
    single, double = jacobian(x.float()), jacobian(x)
    assert rope.f(x.float()).dtype == torch.float32
    scale = double.abs().max().item()
    np.testing.assert_allclose(single.double().numpy(), double.numpy(), rtol=1e-4, atol=1e-5 * scale)


def test_matches_the_euler_lagrange_equations(rope):
    """An independent derivation: the Lagrangian of the bead chain in (p, theta) with CasADi's
    derivatives, against the system's Hamiltonian-form rows."""
    q = ca.SX.sym("q", 9)
    qd = ca.SX.sym("qd", 9)
    v = ca.SX.sym("v", 2)
    kinetic, potential = 0, 0
    position, velocity = ca.vertcat(0, -R.LENGTH), v
    for k in range(9):
        position = position + R.LENGTH * ca.vertcat(ca.sin(q[k]), -ca.cos(q[k]))
        velocity = velocity + R.LENGTH * qd[k] * ca.vertcat(ca.cos(q[k]), ca.sin(q[k]))
        kinetic += 0.5 * R.MASS * ca.dot(velocity, velocity)
        potential += R.MASS * R.GRAVITY * position[1]
    relative = ca.vertcat(q[0], q[1:] - q[:-1])
    potential += 0.5 * R.STIFFNESS * ca.dot(relative, relative)
    lagrangian = kinetic - potential
    momentum = ca.gradient(lagrangian, qd)
    rel_rate = ca.vertcat(qd[0], qd[1:] - qd[:-1])
    dissipation = ca.gradient(0.5 * R.DAMPING * ca.dot(rel_rate, rel_rate), qd)
    momentum_rate = ca.gradient(lagrangian, q) - dissipation
    evaluate = ca.Function("el", [q, qd, v], [momentum, momentum_rate])
    rng = np.random.default_rng(4)
    for _ in range(3):
        theta, rates, gripper_v = rng.uniform(-0.5, 0.5, 9), rng.uniform(-1, 1, 9), rng.uniform(-0.4, 0.4, 2)
        p, pdot = (np.array(value).ravel() for value in evaluate(theta, rates, gripper_v))
        x = np.concatenate([[0.1, -0.2], gripper_v, theta, p / R.MOMENTUM_UNITS])
        xdot = rope.f(x)
        assert np.allclose(R.joint_rates(x), rates, atol=1e-10)
        assert np.allclose(xdot[4:13], rates, atol=1e-10)
        assert np.allclose(xdot[13:] * R.MOMENTUM_UNITS, pdot, atol=1e-10)


def _energy_along(rope, steps=150, dt=0.01):
    x = np.zeros(22)
    rng = np.random.default_rng(5)
    x[4:13], x[13:] = rng.uniform(-0.5, 0.5, 9), rng.uniform(-1, 1, 9)
    energies = [R.energy(x)]
    for _ in range(steps):
        x = rk4_step(lambda t, y: rope.xdot(y, np.zeros(2)), 0.0, x, dt)
        energies.append(R.energy(x))
    return np.array(energies)


def test_energy_decreases_without_input_when_damped(rope):
    energies = _energy_along(rope)
    assert np.all(np.diff(energies) <= 1e-9)
    assert energies[-1] < energies[0] - 1e-3


def test_energy_is_conserved_without_damping():
    energies = _energy_along(R.Rope(damping=0.0), steps=200, dt=0.001)
    # RK4's drift only (it falls as dt^4: 2.4e-5 J over 0.4 s at dt 0.002, 1.2e-6 J at 0.001), against the
    # more than 1e-3 J the damped rope loses in the test above
    assert np.ptp(energies) < 5e-6


def test_free_end_force_enters_the_momenta(rope):
    Bw = rope.Bw(rope.equilibrium_state)
    assert np.allclose(Bw[:13], 0.0)
    # hanging straight down, a horizontal force F gives every angle's momentum l F (per MOMENTUM_UNITS)
    assert np.allclose(Bw[13:, 0], R.LENGTH * R.FORCE_BOUND / R.MOMENTUM_UNITS)
    assert np.allclose(Bw[13:, 1], 0.0)


def test_a_larger_joint_damping_damps_the_bending_more():
    # The damper acts on relative rates only: more of it lets the rope lose energy faster. (Ten
    # times the damping is too stiff for RK4 at dt 0.01, the step of the demonstrations: 1 ms here.)
    stiff_loss = _energy_along(R.Rope(damping=10 * R.DAMPING), steps=300, dt=0.001)
    shipped_loss = _energy_along(R.Rope(), steps=300, dt=0.001)
    assert stiff_loss[-1] < shipped_loss[-1] < shipped_loss[0]
    with pytest.raises(ValueError, match="damping must be finite"):
        R.Rope(damping=-1.0)
