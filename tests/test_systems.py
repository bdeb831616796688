"""Known-answer tests for :mod:`tubeplan.systems`.

Every system is written once on state components and evaluated through numpy, torch and
CasADi.  These tests check (a) the dynamics against independently written reference
models and hand-computed values, (b) that the three backends, batching and ``vmap`` agree,
(c) that torch autograd, CasADi symbolic and finite-difference Jacobians agree, and
(d) input validation, named outputs, structure queries and the ground-effect model.

Run from the repository root:  ``python -m pytest tests/test_systems.py -q``.
"""

from __future__ import annotations

import functools
import math
import re

import casadi as ca
import numpy as np
import pytest
import torch

from tubeplan.files import PROJECT_ROOT, load_ground_effect, load_system, read_tensors, save_ground_effect
from tubeplan.systems import SYSTEM_NAMES, MissingParametersError, SystemInputError, UnknownSystemError, get_system
from tubeplan.systems import ground_effect as ge

ALL_SYSTEMS = ("pvtol", "quadrotor", "neural_lander", "two_link_arm")
SHIPPED_NETWORK = PROJECT_ROOT / "models" / "neural_lander_ground_effect.safetensors"
# torch's own import of torch._dynamo (inside torch.optim.Adam) emits this; it is not ours to fix.
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.script` is deprecated:DeprecationWarning")
SEEDS = {name: 100 + index for index, name in enumerate(ALL_SYSTEMS)}


@functools.cache
def system_named(name: str):
    """One instance per name for the whole module (systems are stateless after init)."""
    return load_system(name)


@pytest.fixture(params=ALL_SYSTEMS)
def system(request):
    return system_named(request.param)


def random_point(system, seed: int, count: int):
    """States in X, inputs in U and disturbances with ||w|| <= sigma, all float64."""
    rng = np.random.default_rng(seed)
    x = system.X.sample(rng, count)
    u = system.U.sample(rng, count)
    w = rng.normal(size=(count, system.p))
    w *= system.sigma * rng.random((count, 1)) / np.linalg.norm(w, axis=1, keepdims=True)
    return x, u, w


def to_torch(a: np.ndarray) -> torch.Tensor:
    return torch.tensor(np.array(a, dtype=np.float64))  # a copy: some arrays (equilibria) are read-only


def test_system_names_are_the_four_of_the_paper():
    # the paper's four first; then the rope of tests/test_rope_system.py (true and learned)
    assert tuple(SYSTEM_NAMES)[: len(ALL_SYSTEMS)] == ALL_SYSTEMS
    assert set(SYSTEM_NAMES[len(ALL_SYSTEMS) :]) <= {"rope", "rope_true"}
    for name in ALL_SYSTEMS:
        assert system_named(name).name == name


# ---------------------------------------------------------------------------------------
# Independent reference models (written from the physics, not from tubeplan's code)
# ---------------------------------------------------------------------------------------


def _rot2(phi: float) -> np.ndarray:
    return np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])


def reference_pvtol(x, u, w):
    """Planar VTOL: body-frame velocities, so v_body' = R^T a_inertial - omega x v_body."""
    mass, inertia, arm, g = 0.486, 0.00383, 0.25, 9.81
    _, _, phi, vx, vz, phidot = x
    rot = _rot2(phi)
    v_body = np.array([vx, vz])
    accel = np.array([0.0, -g]) + rot @ np.array([0.0, (u[0] + u[1]) / mass]) + np.array([w[0], 0.0])
    omega_cross_v = phidot * np.array([[0.0, -1.0], [1.0, 0.0]]) @ v_body
    v_dot = rot.T @ accel - omega_cross_v
    return np.concatenate([rot @ v_body, [phidot], v_dot, [arm * (u[0] - u[1]) / inertia]])


def reference_quadrotor(x, u, w):
    """NED quadrotor, thrust f along -body z with attitude R = Rx(phi) Ry(theta) (the
    convention of Singh et al.'s model: yaw does not enter the translational dynamics)."""
    g = 9.81
    v, thrust, phi, theta = x[3:6], x[6], x[7], x[8]
    rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    ry = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]])
    v_dot = np.array([0.0, 0.0, g]) - thrust * (rx @ ry @ np.array([0.0, 0.0, 1.0])) + w
    return np.concatenate([v, v_dot, u])


def reference_neural_lander(x, u, w):
    mass, g = 1.47, 9.81
    layers, _ = load_ground_effect(SHIPPED_NETWORK)
    force = ge.evaluate_layers(layers, np.array([x[2], x[3], x[4], x[5]]))
    return np.concatenate([x[3:6], force / mass - np.array([0.0, 0.0, g]) + u + w])


def reference_two_link_arm(x, u, w):
    """Euler-Lagrange equations of two point masses at the link tips, by autograd."""
    m1, m2, l1, l2, g = 0.8, 2.3, 1.0, 1.0, 9.8

    def positions(q):
        p1 = l1 * torch.stack([torch.cos(q[0]), torch.sin(q[0])])
        p2 = p1 + l2 * torch.stack([torch.cos(q[0] + q[1]), torch.sin(q[0] + q[1])])
        return p1, p2

    def lagrangian(q, qd):
        (p1, p2), (v1, v2) = torch.func.jvp(positions, (q,), (qd,))
        kinetic = 0.5 * m1 * v1.dot(v1) + 0.5 * m2 * v2.dot(v2)
        potential = g * (m1 * p1[1] + m2 * p2[1])
        return kinetic - potential

    q, qd = to_torch(x[:2]), to_torch(x[2:])
    mass_matrix = torch.func.hessian(lagrangian, argnums=1)(q, qd)
    dl_dq = torch.func.grad(lagrangian, argnums=0)(q, qd)
    mixed = torch.func.jacrev(torch.func.grad(lagrangian, argnums=1), argnums=0)(q, qd)
    qdd = torch.linalg.solve(mass_matrix, to_torch(u) + dl_dq - mixed @ qd) + to_torch(w)
    return np.concatenate([x[2:], qdd.numpy()])


REFERENCE = {
    "pvtol": reference_pvtol,
    "quadrotor": reference_quadrotor,
    "neural_lander": reference_neural_lander,
    "two_link_arm": reference_two_link_arm,
}


def test_dynamics_match_independent_reference_model(system):
    x, u, w = random_point(system, SEEDS[system.name], 8)
    got = system.xdot(x, u, w)
    expected = np.stack([REFERENCE[system.name](*sample) for sample in zip(x, u, w)])
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)
    # and without a disturbance argument: w = 0
    expected_no_w = np.stack([REFERENCE[system.name](xi, ui, np.zeros(system.p)) for xi, ui in zip(x, u)])
    np.testing.assert_allclose(system.xdot(x, u), expected_no_w, rtol=1e-10, atol=1e-10)


def test_pvtol_drift_by_hand():
    """phi = pi/6, vx = 1, vz = 0.5, phidot = 0.2: every entry computed by hand."""
    pvtol = system_named("pvtol")
    s, c = 0.5, math.sqrt(3) / 2
    f = pvtol.f(np.array([-3.0, 1.0, math.pi / 6, 1.0, 0.5, 0.2]))
    expected = [c - 0.5 * s, s + 0.5 * c, 0.2, 0.5 * 0.2 - 9.81 * s, -1.0 * 0.2 - 9.81 * c, 0.0]
    np.testing.assert_allclose(f, expected, rtol=1e-14, atol=1e-14)
    B = pvtol.B(np.zeros(6))
    np.testing.assert_allclose(B[4], [1 / 0.486, 1 / 0.486], rtol=1e-14)
    np.testing.assert_allclose(B[5], [0.25 / 0.00383, -0.25 / 0.00383], rtol=1e-14)
    np.testing.assert_array_equal(B[:4], 0.0)
    tilted = np.array([0, 0, math.pi / 6, 0, 0, 0.0])
    np.testing.assert_allclose(pvtol.Bw(tilted)[:, 0], [0, 0, 0, c, -s, 0], atol=1e-15)


# ---------------------------------------------------------------------------------------
# 1. Equilibria
# ---------------------------------------------------------------------------------------


def test_equilibrium_input_gives_zero_xdot(system):
    x = system.equilibrium_state
    u = system.equilibrium_input()
    assert u.shape == (system.m,) and u.dtype == np.float64
    zero_w = np.zeros(system.p)
    np.testing.assert_allclose(system.xdot(x, u, zero_w), 0.0, atol=1e-12)
    np.testing.assert_allclose(system.xdot(to_torch(x), to_torch(u), to_torch(zero_w)).numpy(), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.array(system.casadi_functions["xdot"](x, u, zero_w)).ravel(), 0.0, atol=1e-12)
    # passing the state explicitly gives the same input
    np.testing.assert_array_equal(system.equilibrium_input(np.array(x)), u)


def test_pvtol_hover_input_is_half_the_weight_per_rotor():
    pvtol = system_named("pvtol")
    np.testing.assert_array_equal(pvtol.equilibrium_state[3:], 0.0)  # zero velocities
    np.testing.assert_allclose(pvtol.equilibrium_input(), [0.486 * 9.81 / 2] * 2, rtol=1e-14)
    np.testing.assert_allclose(pvtol.equilibrium_input(), [2.38383, 2.38383], rtol=1e-12)
    # hover holds anywhere in the plane
    np.testing.assert_allclose(pvtol.equilibrium_input(np.array([-20.0, 1.5, 0, 0, 0, 0])), [2.38383] * 2, rtol=1e-12)


def test_quadrotor_hover_needs_no_input_at_thrust_g():
    quad = system_named("quadrotor")
    np.testing.assert_array_equal(quad.equilibrium_state, [0, 0, 0, 0, 0, 0, 9.81, 0, 0, 0])
    np.testing.assert_array_equal(quad.equilibrium_input(), np.zeros(4))
    # yaw is free: still an equilibrium with u = 0
    np.testing.assert_allclose(quad.equilibrium_input(np.array([1, 2, 3, 0, 0, 0, 9.81, 0, 0, 0.7])), 0.0, atol=1e-15)


def test_two_link_arm_upright_needs_no_torque():
    arm = system_named("two_link_arm")
    np.testing.assert_allclose(arm.equilibrium_state, [math.pi / 2, 0, 0, 0], rtol=0, atol=0)
    np.testing.assert_allclose(arm.equilibrium_input(), [0.0, 0.0], atol=1e-12)


def test_two_link_arm_horizontal_needs_the_gravity_torques():
    """Arm stretched horizontally at rest: tau1 = (m1 + m2) g l1 + m2 g l2, tau2 = m2 g l2."""
    arm = system_named("two_link_arm")
    g, m1, m2 = 9.8, 0.8, 2.3
    np.testing.assert_allclose(arm.equilibrium_input(np.zeros(4)), [(m1 + m2) * g + m2 * g, m2 * g], rtol=1e-12)
    # folded: theta2 = pi/2 (second link vertical): tau1 = (m1 + m2) g l1, tau2 = 0
    np.testing.assert_allclose(
        arm.equilibrium_input(np.array([0.0, math.pi / 2, 0, 0])), [(m1 + m2) * g, 0.0], rtol=1e-12, atol=1e-12
    )


def test_neural_lander_hover_input_cancels_gravity_and_ground_effect():
    lander = system_named("neural_lander")
    layers, _ = load_ground_effect(SHIPPED_NETWORK)
    force = ge.evaluate_layers(layers, np.array([1.0, 0.0, 0.0, 0.0]))  # z = 1 m, at rest
    expected = np.array([0.0, 0.0, 9.81]) - force / 1.47
    np.testing.assert_allclose(lander.equilibrium_input(), expected, rtol=1e-12, atol=1e-14)
    # analytic model at z = 1: (1 / (1 - (0.114 / 4.4)^2) - 1) m g = 0.00969 N, so u_z is just below g
    assert 9.80 < lander.equilibrium_input()[2] < 9.81


@pytest.mark.parametrize(
    "name, state",
    [
        ("pvtol", [0, 0, 0.5, 0, 0, 0]),  # tilted: gravity has an unactuated body-x part
        ("pvtol", [0, 0, 0, 1.0, 0, 0]),  # moving: px changes
        ("pvtol", [0, 0, 0, 0, 0, 0.3]),  # rotating: phi changes
        ("quadrotor", [0, 0, 0, 0, 0, 0, 12.0, 0, 0, 0]),  # thrust != g: vz accelerates
        ("quadrotor", [0, 0, 0, 0, 0, 0, 9.81, 0.2, 0, 0]),  # rolled: lateral acceleration
        ("quadrotor", [0, 0, 0, 0.5, 0, 0, 9.81, 0, 0, 0]),
        ("neural_lander", [0, 0, 1.0, 0.3, 0, 0]),
        ("two_link_arm", [0, 0, 0.2, 0]),
    ],
)
def test_non_equilibrium_state_raises(name, state):
    with pytest.raises(ValueError, match="no input holds the state"):
        system_named(name).equilibrium_input(np.array(state, dtype=float))


def test_equilibrium_input_takes_one_state():
    with pytest.raises(SystemInputError, match=r"one state of shape \(6,\)"):
        system_named("pvtol").equilibrium_input(np.zeros((2, 6)))


# ---------------------------------------------------------------------------------------
# 2. Jacobians: torch autograd vs CasADi symbolic vs central finite differences
# ---------------------------------------------------------------------------------------


@functools.cache
def casadi_jacobians(name: str) -> ca.Function:
    """(x) -> (df/dx, dB[:, 0]/dx, ..., dBw[:, 0]/dx, ...) built with ca.jacobian on SX."""
    system = system_named(name)
    x = ca.SX.sym("x", system.n)
    B, Bw = system.B(x), system.Bw(x)
    outputs = [ca.jacobian(system.f(x), x)]
    outputs += [ca.jacobian(B[:, j], x) for j in range(system.m)]
    outputs += [ca.jacobian(Bw[:, k], x) for k in range(system.p)]
    return ca.Function(f"{name}_jacobians", [x], outputs)


def central_difference(fun, x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """d fun / dx at x for a batched numpy ``fun``: (*out_shape, n)."""
    offsets = step * np.eye(x.shape[0])
    difference = (fun(x + offsets) - fun(x - offsets)) / (2 * step)  # (n, *out_shape)
    return np.moveaxis(difference, 0, -1)


def test_jacobians_agree_between_autograd_casadi_and_finite_differences(system):
    states = system.X.sample(np.random.default_rng(SEEDS[system.name] + 1), 5)
    symbolic = casadi_jacobians(system.name)
    for x in states:
        x_t = to_torch(x)
        autograd = {
            "f": torch.func.jacrev(system.f)(x_t).numpy(),  # (n, n)
            "B": torch.func.jacrev(system.B)(x_t).numpy(),  # (n, m, n)
            "Bw": torch.func.jacrev(system.Bw)(x_t).numpy(),  # (n, p, n)
        }
        finite = {
            "f": central_difference(system.f, x),
            "B": central_difference(system.B, x),
            "Bw": central_difference(system.Bw, x),
        }
        cas = [np.array(out) for out in symbolic(x)]
        cas_f, cas_B, cas_Bw = cas[0], cas[1 : 1 + system.m], cas[1 + system.m :]
        checks = [("f", autograd["f"], cas_f, finite["f"])]
        checks += [(f"B[:, {j}]", autograd["B"][:, j], cas_B[j], finite["B"][:, j]) for j in range(system.m)]
        checks += [(f"Bw[:, {k}]", autograd["Bw"][:, k], cas_Bw[k], finite["Bw"][:, k]) for k in range(system.p)]
        for label, torch_jac, casadi_jac, fd_jac in checks:
            assert torch_jac.shape == casadi_jac.shape == fd_jac.shape == (system.n, system.n), label
            np.testing.assert_allclose(torch_jac, casadi_jac, rtol=1e-12, atol=1e-12, err_msg=f"{label} at {x}")
            scale = max(1.0, np.abs(casadi_jac).max())
            np.testing.assert_allclose(fd_jac, casadi_jac, rtol=1e-6, atol=1e-6 * scale, err_msg=f"{label} at {x}")


def test_batched_forward_jacobian_matches_casadi(system):
    """vmap(jacfwd(f)) over a batch, as tubeplan.certify.certification.conditions differentiates the dynamics."""
    x, _, _ = random_point(system, SEEDS[system.name] + 4, 4)
    batched = torch.func.vmap(torch.func.jacfwd(system.f))(to_torch(x)).numpy()
    symbolic = casadi_jacobians(system.name)
    for xi, jac in zip(x, batched):
        np.testing.assert_allclose(jac, np.array(symbolic(xi)[0]), rtol=1e-12, atol=1e-12)


def test_batched_forward_jacobian_in_float32(system):
    """The trainer differentiates in float32: vmap(jacfwd(f)) must run there and agree with float64
    (rope_true's mass-matrix solve once failed in float32 with a float64 tangent)."""
    x, _, _ = random_point(system, SEEDS[system.name] + 5, 3)
    jacobian = torch.func.vmap(torch.func.jacfwd(system.f))
    single = jacobian(to_torch(x).float())
    double = jacobian(to_torch(x))
    scale = max(1.0, double.abs().max().item())
    np.testing.assert_allclose(single.double().numpy(), double.numpy(), rtol=1e-4, atol=1e-5 * scale)


def test_casadi_A_is_the_jacobian_of_xdot(system):
    x, u, w = random_point(system, SEEDS[system.name] + 2, 4)
    for xi, ui, wi in zip(x, u, w):
        A = np.array(system.casadi_functions["A"](xi, ui, wi))
        autograd = torch.func.jacrev(system.xdot, argnums=0)(to_torch(xi), to_torch(ui), to_torch(wi)).numpy()
        np.testing.assert_allclose(A, autograd, rtol=1e-12, atol=1e-12)
        fd = central_difference(lambda X, ui=ui, wi=wi: system.xdot(X, ui, wi), xi)
        np.testing.assert_allclose(fd, A, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(A).max()))


def test_pvtol_jacobian_by_hand():
    pvtol = system_named("pvtol")
    phi, vx, vz, phidot = 0.4, 0.7, -0.3, 0.5
    s, c = math.sin(phi), math.cos(phi)
    A = np.array(pvtol.casadi_functions["A"](np.array([0, 0, phi, vx, vz, phidot]), np.zeros(2), np.zeros(1)))
    expected = np.zeros((6, 6))
    expected[0, 2:5] = [-vx * s - vz * c, c, -s]
    expected[1, 2:5] = [vx * c - vz * s, s, c]
    expected[2, 5] = 1
    expected[3, 2:6] = [-9.81 * c, 0, phidot, vz]
    expected[4, 2:6] = [9.81 * s, -phidot, 0, -vx]
    np.testing.assert_allclose(A, expected, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------------------------------
# 3-4. numpy / torch / CasADi agreement, batching, vmap
# ---------------------------------------------------------------------------------------


def casadi_per_sample(system, key: str, *arrays):
    function = system.casadi_functions[key]
    return np.stack([np.array(function(*sample)) for sample in zip(*arrays)])


def test_backends_agree(system):
    x, u, w = random_point(system, SEEDS[system.name] + 3, 16)
    xt, ut, wt = to_torch(x), to_torch(u), to_torch(w)
    tight = dict(rtol=1e-12, atol=1e-12)

    f_np, B_np, Bw_np, xdot_np = system.f(x), system.B(x), system.Bw(x), system.xdot(x, u, w)
    assert f_np.shape == (16, system.n) and xdot_np.shape == (16, system.n)
    assert B_np.shape == (16, system.n, system.m) and Bw_np.shape == (16, system.n, system.p)
    assert all(a.dtype == np.float64 for a in (f_np, B_np, Bw_np, xdot_np))

    results_t = [system.f(xt), system.B(xt), system.Bw(xt), system.xdot(xt, ut, wt)]
    assert all(r.dtype == torch.float64 for r in results_t)
    for r_np, r_t in zip((f_np, B_np, Bw_np, xdot_np), results_t):
        np.testing.assert_allclose(r_t.numpy(), r_np, **tight)

    np.testing.assert_allclose(casadi_per_sample(system, "f", x)[..., 0], f_np, **tight)
    np.testing.assert_allclose(casadi_per_sample(system, "B", x), B_np, **tight)
    np.testing.assert_allclose(casadi_per_sample(system, "Bw", x), Bw_np, **tight)
    np.testing.assert_allclose(casadi_per_sample(system, "xdot", x, u, w)[..., 0], xdot_np, **tight)

    # xdot really is f + B u + Bw w
    expected = f_np + np.einsum("bij,bj->bi", B_np, u) + np.einsum("bij,bj->bi", Bw_np, w)
    np.testing.assert_allclose(xdot_np, expected, **tight)


def test_numpy_batch_equals_stacked_single_calls(system):
    x, u, w = random_point(system, SEEDS[system.name] + 4, 7)
    tight = dict(rtol=1e-13, atol=1e-13)
    for method in ("f", "B", "Bw"):
        single = np.stack([getattr(system, method)(xi) for xi in x])
        np.testing.assert_allclose(getattr(system, method)(x), single, **tight, err_msg=method)
    single = np.stack([system.xdot(xi, ui, wi) for xi, ui, wi in zip(x, u, w)])
    np.testing.assert_allclose(system.xdot(x, u, w), single, **tight)
    assert system.f(x[0]).shape == (system.n,) and system.B(x[0]).shape == (system.n, system.m)
    # lists are accepted as numpy input
    np.testing.assert_array_equal(system.f(list(x[0])), system.f(x[0]))


def test_torch_extra_batch_dimensions_and_vmap(system):
    x, u, w = random_point(system, SEEDS[system.name] + 5, 6)
    xt, ut, wt = to_torch(x), to_torch(u), to_torch(w)
    tight = dict(rtol=1e-13, atol=1e-13)
    for method in ("f", "B", "Bw"):
        batched = getattr(system, method)(xt)
        mapped = torch.func.vmap(getattr(system, method))(xt)
        np.testing.assert_allclose(mapped.numpy(), batched.numpy(), **tight, err_msg=method)
        grid = getattr(system, method)(xt.reshape(2, 3, system.n))  # (..., n) with two batch dims
        np.testing.assert_allclose(grid.reshape(batched.shape).numpy(), batched.numpy(), **tight, err_msg=method)
    mapped = torch.func.vmap(system.xdot)(xt, ut, wt)
    np.testing.assert_allclose(mapped.numpy(), system.xdot(xt, ut, wt).numpy(), **tight)
    # vmap over the batch of a Jacobian (what a trainer does) matches per-sample jacrev
    jac_vmapped = torch.func.vmap(torch.func.jacrev(system.f))(xt)
    jac_loop = torch.stack([torch.func.jacrev(system.f)(xi) for xi in xt])
    np.testing.assert_allclose(jac_vmapped.numpy(), jac_loop.numpy(), **tight)


def test_torch_keeps_dtype_and_gradients():
    pvtol = system_named("pvtol")
    x32 = torch.zeros(3, 6, dtype=torch.float32)
    assert pvtol.f(x32).dtype == torch.float32 and pvtol.B(x32).dtype == torch.float32
    x = torch.tensor([0.0, 0.0, 0.3, 1.0, 0.0, 0.0], dtype=torch.float64, requires_grad=True)
    pvtol.f(x)[0].backward()  # d(vx cos(phi) - vz sin(phi))/dx
    np.testing.assert_allclose(x.grad.numpy(), [0, 0, -math.sin(0.3), math.cos(0.3), -math.sin(0.3), 0], atol=1e-15)


# ---------------------------------------------------------------------------------------
# 5. Errors
# ---------------------------------------------------------------------------------------


def test_unknown_system_lists_known_names():
    with pytest.raises(UnknownSystemError) as info:
        get_system("nope")
    message = str(info.value)
    assert "'nope'" in message
    for name in ALL_SYSTEMS:
        assert name in message
    assert isinstance(info.value, KeyError)


@pytest.mark.parametrize("shape", [(5,), (7,), (), (2, 5), (3, 4, 6), (1, 1, 6)])
@pytest.mark.parametrize("method", ["f", "B", "Bw"])
def test_numpy_state_of_wrong_shape_raises(method, shape):
    pvtol = system_named("pvtol")
    expected = re.escape("state must have shape (6,) or (batch, 6), got " + str(shape))
    with pytest.raises(SystemInputError, match=expected):
        getattr(pvtol, method)(np.zeros(shape))


@pytest.mark.parametrize("shape", [(5,), (), (2, 3, 7)])
def test_torch_state_of_wrong_shape_raises(shape):
    with pytest.raises(SystemInputError, match=re.escape("state must have shape (..., 6)")):
        system_named("pvtol").f(torch.zeros(shape, dtype=torch.float64))


@pytest.mark.parametrize("shape", [(5, 1), (1, 6), (6, 2)])
def test_casadi_state_of_wrong_shape_raises(shape):
    with pytest.raises(SystemInputError, match=re.escape("CasADi state must be (6, 1)")):
        system_named("pvtol").f(ca.SX.sym("x", *shape))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state_raises(bad):
    pvtol = system_named("pvtol")
    x = np.zeros((3, 6))
    x[1, 2] = bad
    for method in (pvtol.f, pvtol.B, pvtol.Bw):
        with pytest.raises(SystemInputError, match="NaN"):
            method(x)
    with pytest.raises(SystemInputError, match="state contains NaN"):
        pvtol.xdot(x, np.zeros(2))
    with pytest.raises(SystemInputError, match="NaN"):
        pvtol.equilibrium_input(x[1])


def test_non_finite_input_or_disturbance_raises():
    pvtol = system_named("pvtol")
    with pytest.raises(SystemInputError, match="input contains NaN"):
        pvtol.xdot(np.zeros(6), np.array([1.0, np.nan]))
    with pytest.raises(SystemInputError, match="disturbance contains NaN"):
        pvtol.xdot(np.zeros(6), np.zeros(2), np.array([np.inf]))


@pytest.mark.parametrize(
    "u, w, what",
    [
        (np.zeros(3), None, r"input must have shape \(2,\) or \(batch, 2\), got \(3,\)"),
        (np.zeros((4, 1)), None, r"input must have shape \(2,\)"),
        (np.zeros((1, 1, 2)), None, r"input must have shape \(2,\)"),
        (np.zeros(2), np.zeros(2), r"disturbance must have shape \(1,\) or \(batch, 1\), got \(2,\)"),
    ],
)
def test_numpy_xdot_with_wrong_input_shape_raises(u, w, what):
    with pytest.raises(SystemInputError, match=what):
        system_named("pvtol").xdot(np.zeros(6), u, w)


def test_torch_xdot_with_wrong_input_raises():
    pvtol = system_named("pvtol")
    x = torch.zeros(6, dtype=torch.float64)
    with pytest.raises(SystemInputError, match=re.escape("input must have shape (..., 2), got (3,)")):
        pvtol.xdot(x, torch.zeros(3, dtype=torch.float64))
    with pytest.raises(SystemInputError, match=re.escape("disturbance must have shape (..., 1), got (2,)")):
        pvtol.xdot(x, torch.zeros(2, dtype=torch.float64), torch.zeros(2, dtype=torch.float64))
    with pytest.raises(SystemInputError, match="input must be a torch tensor"):
        pvtol.xdot(x, np.zeros(2))


@pytest.mark.parametrize("shape", [(3, 1), (1, 2)])
def test_casadi_xdot_with_mismatched_input_raises(shape):
    pvtol = system_named("pvtol")
    with pytest.raises((SystemInputError, RuntimeError)):
        pvtol.xdot(ca.SX.sym("x", 6), ca.SX.sym("u", *shape))


def test_casadi_xdot_rejects_scalar_input():
    pvtol = system_named("pvtol")
    with pytest.raises(SystemInputError):
        result = pvtol.xdot(ca.SX.sym("x", 6), ca.SX.sym("u"))
        pytest.fail(f"accepted a 1x1 input for m = 2 and returned shape {result.shape}")


# ---------------------------------------------------------------------------------------
# 6. Named outputs
# ---------------------------------------------------------------------------------------


def test_pvtol_named_outputs():
    pvtol = system_named("pvtol")
    eye6 = np.eye(6)

    position = pvtol.output("position")
    np.testing.assert_array_equal(position.C, [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0]])
    np.testing.assert_array_equal(position.D, np.zeros((2, 2)))

    inputs = pvtol.output("input")
    np.testing.assert_array_equal(inputs.C, np.zeros((2, 6)))
    np.testing.assert_array_equal(inputs.D, np.eye(2))

    everything = pvtol.output("all")
    np.testing.assert_array_equal(everything.C, eye6)
    np.testing.assert_array_equal(everything.D, np.zeros((6, 2)))

    for index, state in enumerate(("px", "pz", "phi", "vx", "vz", "phidot")):
        single = pvtol.output(state)
        np.testing.assert_array_equal(single.C, eye6[[index]])
        np.testing.assert_array_equal(single.D, np.zeros((1, 2)))
        assert single.dim == 1 and pvtol.state_index(state) == index

    stacked = pvtol.output("position, input")
    assert stacked.dim == 4
    np.testing.assert_array_equal(stacked.C, np.vstack([eye6[:2], np.zeros((2, 6))]))
    np.testing.assert_array_equal(stacked.D, [[0, 0], [0, 0], [1, 0], [0, 1]])
    as_list = pvtol.output(["position", "input"])
    np.testing.assert_array_equal(as_list.C, stacked.C)
    np.testing.assert_array_equal(as_list.D, stacked.D)

    x, u = np.array([-3.0, 1.5, 0.1, 0.2, 0.3, 0.4]), np.array([2.0, 2.5])
    np.testing.assert_array_equal(stacked.evaluate(x, u), [-3.0, 1.5, 2.0, 2.5])
    batch_x, batch_u = np.tile(x, (5, 1)), np.tile(u, (5, 1))
    np.testing.assert_array_equal(stacked.evaluate(batch_x, batch_u), np.tile([-3.0, 1.5, 2.0, 2.5], (5, 1)))


def test_unknown_output_lists_known_outputs():
    pvtol = system_named("pvtol")
    with pytest.raises(ValueError, match="unknown output 'speed'") as info:
        pvtol.output("position,speed")
    for known in ("position", "input", "all", "px", "pz", "phi", "vx", "vz", "phidot"):
        assert known in str(info.value).split("known:")[1]
    with pytest.raises(ValueError, match="no output named"):
        pvtol.output(" , ")
    with pytest.raises(ValueError, match="unknown state 'speed'; known: px, pz"):
        pvtol.state_index("speed")


def test_position_output_selects_position_states(system):
    x, u, _ = random_point(system, SEEDS[system.name] + 6, 3)
    indices = [system.state_names.index(name) for name in system.position_states]
    np.testing.assert_array_equal(system.output("position").evaluate(x, u), x[:, indices])
    np.testing.assert_array_equal(system.output("input").evaluate(x, u), u)


# ---------------------------------------------------------------------------------------
# 7. Structure
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, dynamics_states, actuated_states, constant_B",
    [
        ("pvtol", (2, 3, 4, 5), (4, 5), True),
        ("quadrotor", (3, 4, 5, 6, 7, 8), (6, 7, 8, 9), True),
        ("neural_lander", (2, 3, 4, 5), (3, 4, 5), True),
        ("two_link_arm", (0, 1, 2, 3), (2, 3), False),
    ],
)
def test_structure(name, dynamics_states, actuated_states, constant_B):
    system = system_named(name)
    assert system.dynamics_states == dynamics_states
    assert system.actuated_states == actuated_states
    assert system.input_matrix_is_constant is constant_B


def test_dimensions_and_sets(system):
    expected = {"pvtol": (6, 2, 1), "quadrotor": (10, 4, 3), "neural_lander": (6, 3, 3), "two_link_arm": (4, 2, 2)}
    assert (system.n, system.m, system.p) == expected[system.name]
    assert system.X.dim == system.n and system.U.dim == system.m
    assert system.X0.dim == system.n and system.Xe0.dim == system.n
    assert bool(system.X.contains(system.equilibrium_state))
    samples = system.X.sample(np.random.default_rng(0), 200)
    assert samples.shape == (200, system.n) and system.X.contains(samples).all()


# ---------------------------------------------------------------------------------------
# 8. Ground effect
# ---------------------------------------------------------------------------------------


def test_cheeseman_bennett_hover_ratio_by_hand():
    model = ge.CheesemanBennett()
    rotor_radius, rotor_height, mass, g = 0.114, 0.1, 1.47, 9.81
    z = np.array([0.0, 0.1, 0.25, 0.5, 1.0, 2.0])
    force = model.force(z, np.zeros((z.size, 3)))
    z_rotor = z + rotor_height
    expected = (1.0 / (1.0 - (rotor_radius / (4 * z_rotor)) ** 2) - 1.0) * mass * g
    np.testing.assert_allclose(force[:, 2], expected, rtol=1e-13)
    np.testing.assert_array_equal(force[:, :2], 0.0)
    # z = 0: (0.114 / 0.4)^2 = 0.081225, 1 / 0.918775 - 1 = 0.0884057..., times 14.4207 N
    np.testing.assert_allclose(force[0, 2], 0.081225 / 0.918775 * 14.4207, rtol=1e-12)
    np.testing.assert_allclose(force[0, 2], 1.27487, rtol=1e-5)


def test_cheeseman_bennett_forward_flight_correction_by_hand():
    model = ge.CheesemanBennett()
    induced = math.sqrt(1.47 * 9.81 / 4 / (2 * 1.225 * math.pi * 0.114**2))  # about 6.0 m/s
    np.testing.assert_allclose(model.induced_velocity, induced, rtol=1e-14)
    assert 5.9 < induced < 6.1
    speed_sq = 0.6**2 + 0.8**2  # |v_horizontal| = 1
    closeness = (0.114 / (4 * 0.3)) ** 2  # z = 0.2
    expected = (1.0 / (1.0 - closeness / (1.0 + speed_sq / induced**2)) - 1.0) * 1.47 * 9.81
    force = model.force(np.array(0.2), np.array([0.6, 0.8, -0.5]))
    assert force.shape == (3,)
    np.testing.assert_allclose(force, [0.0, 0.0, expected], rtol=1e-13)


def test_ground_effect_decreases_with_height_and_horizontal_speed():
    model = ge.CheesemanBennett()
    z = np.linspace(0.0, 2.0, 201)
    for velocity in ([0, 0, 0], [1, 0, 0], [0.5, -0.5, 0.8]):
        fz = model.force(z, np.tile(velocity, (z.size, 1)))[:, 2]
        assert np.all(fz > 0) and np.all(np.diff(fz) < 0)
    speeds = np.linspace(0.0, 1.0, 101)
    for direction in ([1, 0, 0], [0, 1, 0], [0.6, -0.8, 0]):
        for height in (0.0, 0.3, 1.5):
            fz = model.force(np.full(speeds.size, height), speeds[:, None] * np.array(direction))[:, 2]
            assert np.all(np.diff(fz) < 0)
    # vertical speed does not enter the model
    base = model.force(np.array(0.3), np.array([0.2, 0.1, 0.0]))
    np.testing.assert_array_equal(model.force(np.array(0.3), np.array([0.2, 0.1, 0.9])), base)


def shipped_network_errors(count: int, seed: int) -> np.ndarray:
    layers, _ = load_ground_effect(SHIPPED_NETWORK)
    rng = np.random.default_rng(seed)
    inputs = np.column_stack([rng.uniform(0.0, 2.0, count), rng.uniform(-1.0, 1.0, (count, 3))])
    return ge.evaluate_layers(layers, inputs) - ge.CheesemanBennett().force(inputs[:, 0], inputs[:, 1:])


def test_shipped_network_fits_the_analytic_model_in_rms():
    errors = shipped_network_errors(20_000, seed=2024)
    assert np.sqrt(np.mean(errors**2)) < 0.005
    # and it is not trivially small: the force it fits reaches 1.27 N at z = 0
    layers, metadata = load_ground_effect(SHIPPED_NETWORK)
    near_ground = ge.evaluate_layers(layers, np.array([0.0, 0.0, 0.0, 0.0]))[2]
    assert abs(near_ground - 1.27487) < 0.05
    assert metadata["inputs"] == "pz,vx,vy,vz" and metadata["seed"] == "0"


def test_shipped_network_error_is_small_away_from_the_ground():
    errors = shipped_network_errors(100_000, seed=7)
    layers, _ = load_ground_effect(SHIPPED_NETWORK)
    assert np.abs(errors).max() < 0.1
    rng = np.random.default_rng(8)
    inputs = np.column_stack([rng.uniform(0.02, 2.0, 100_000), rng.uniform(-1.0, 1.0, (100_000, 3))])
    away = ge.evaluate_layers(layers, inputs) - ge.CheesemanBennett().force(inputs[:, 0], inputs[:, 1:])
    assert np.abs(away).max() < 0.05


def test_shipped_network_max_error_below_5cN():
    errors = shipped_network_errors(100_000, seed=7)
    assert np.abs(errors).max() < 0.05


def test_neural_lander_uses_the_shipped_network():
    lander = system_named("neural_lander")
    layers, _ = load_ground_effect(SHIPPED_NETWORK)
    assert len(lander.ground_effect) == len(layers) == 4
    for (w_sys, b_sys), (w_file, b_file) in zip(lander.ground_effect, layers):
        np.testing.assert_array_equal(w_sys, w_file)
        np.testing.assert_array_equal(b_sys, b_file)
    assert [w.shape for w, _ in layers] == [(25, 4), (30, 25), (15, 30), (3, 15)]


@pytest.mark.parametrize("corruption", ["truncated", "garbage", "empty"])
def test_load_layers_rejects_corrupt_file(tmp_path, corruption):
    data = SHIPPED_NETWORK.read_bytes()
    content = {"truncated": data[: len(data) // 2], "garbage": b"\x00not a safetensors file" * 40, "empty": b""}
    path = tmp_path / f"{corruption}.safetensors"
    path.write_bytes(content[corruption])
    with pytest.raises(ValueError, match=re.escape(str(path))):
        load_ground_effect(path)


def test_load_layers_rejects_wrong_network_shape_and_missing_file(tmp_path):
    rng = np.random.default_rng(0)
    wrong = [(rng.normal(size=(8, 5)), np.zeros(8)), (rng.normal(size=(3, 8)), np.zeros(3))]  # 5 inputs
    path = tmp_path / "wrong.safetensors"
    save_ground_effect(path, wrong, {"note": "five inputs"})
    with pytest.raises(ValueError, match=re.escape(str(path)) + ".*4 inputs and 3 outputs"):
        load_ground_effect(path)
    with pytest.raises(FileNotFoundError):
        load_ground_effect(tmp_path / "missing.safetensors")


def test_save_and_load_layers_round_trip(tmp_path):
    layers, metadata = load_ground_effect(SHIPPED_NETWORK)
    path = tmp_path / "copy.safetensors"
    save_ground_effect(path, layers, metadata)
    again, metadata_again = load_ground_effect(path)
    assert metadata_again == metadata
    for (w1, b1), (w2, b2) in zip(layers, again):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)


@pytest.fixture(scope="module")
def small_fit():
    return ge.fit_ground_effect(seed=1, samples=2000, steps=200)


def test_fit_ground_effect_is_deterministic(small_fit):
    again = ge.fit_ground_effect(seed=1, samples=2000, steps=200)
    assert len(again.layers) == len(small_fit.layers) == 4
    for (w1, b1), (w2, b2) in zip(small_fit.layers, again.layers):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)
    assert (again.train_rmse, again.test_rmse, again.test_max_error) == (
        small_fit.train_rmse,
        small_fit.test_rmse,
        small_fit.test_max_error,
    )
    assert small_fit.metadata()["seed"] == "1" and small_fit.metadata()["steps"] == "200"


def test_fit_ground_effect_depends_on_seed_and_learns(small_fit):
    other = ge.fit_ground_effect(seed=2, samples=2000, steps=200)
    assert not np.array_equal(other.layers[0][0], small_fit.layers[0][0])
    # 200 steps already beat predicting zero on fresh uniform samples
    rng = np.random.default_rng(1)
    low, high = np.array([0.0, -1.0, -1.0, -1.0]), np.array([2.0, 1.0, 1.0, 1.0])
    inputs = low + (high - low) * rng.random((2000, 4))
    target = ge.CheesemanBennett().force(inputs[:, 0], inputs[:, 1:])
    rmse = np.sqrt(np.mean((ge.evaluate_layers(small_fit.layers, inputs) - target) ** 2))
    assert rmse < 0.5 * np.sqrt(np.mean(target**2))


def test_core_registry_never_reads_a_file_for_a_learned_system(tmp_path):
    """get_system takes the lander's network as data; only tubeplan.files.load_system reads it."""
    with pytest.raises(MissingParametersError, match="neural_lander.*load_system"):
        get_system("neural_lander")
    tensors, _ = read_tensors(SHIPPED_NETWORK, "network")
    from_data = get_system("neural_lander", parameters=tensors)
    from_file = load_system("neural_lander")
    x = np.array([0.2, -0.1, 0.4, 0.3, -0.2, 0.1])
    np.testing.assert_array_equal(from_data.f(x), from_file.f(x))
    with pytest.raises(FileNotFoundError, match="learned parameters of neural_lander are missing"):
        load_system("neural_lander", models_dir=tmp_path)
