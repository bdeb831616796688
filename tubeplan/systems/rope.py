"""The paper's fifth system: a planar rope of 10 rigid links whose first end a gripper moves.

The true rope (``rope_true``), after the 22-D deformable-object task of Chou, Ozay and Berenson
(2021). The paper's demonstrations are not public; tubeplan simulates this rope, records
demonstrations of an expert on it (:mod:`tubeplan.rope`) and learns a control-affine model of
it (:mod:`tubeplan.systems.learned_dynamics`, the system ``rope``) on which the certificate is
trained. The true rope is what the closed-loop runs fly on.

Model (docs/rope.md has the derivation):

- 10 links of length ``LENGTH``, massless rods with a point mass ``MASS`` at the far end of each
  (a bead chain). Link 1 is clamped in the gripper and hangs straight down from it, so its mass
  moves with the gripper; links 2..10 swing in the vertical plane, link k at the absolute angle
  ``th_k`` from the downward vertical.
- Every joint between link k-1 and link k (k = 2..10, link 1 at angle 0) has a bending spring
  ``STIFFNESS (th_k - th_(k-1))`` and a damper ``DAMPING (thdot_k - thdot_(k-1))``.
- The gripper's planar acceleration is the input (u = [ax, ay], m/s^2): a robot arm moves the
  gripper, its force is whatever that motion takes.
- Disturbance: a force ``F = FORCE_BOUND * w`` on the free end (node 10), ``||w|| <= 1``.
- States (22): the gripper position ``px, py`` (m, y up) and velocity ``vx, vy`` (m/s), the nine
  free link angles ``th2..th10`` (rad), and their conjugate momenta, scaled:
  ``L_k = p_k / MOMENTUM_UNITS[k]`` with ``p_k = dLagrangian / d thdot_k`` and
  ``MOMENTUM_UNITS[k] = 5 MASS LENGTH^2 N(k)`` (so that ``L_k`` lies within about +-0.8 in the demonstrations).

In these coordinates (the gripper's kinematics and Hamilton's equations for the angles) the input
enters only the rows of ``vx, vy``: B is constant, as the certificate's structure wants, and the
Lagrangian's input-free form gives the momentum rows without any input term. The angle rates
need one 9 x 9 linear solve with the mass matrix ``M_ij = m l^2 N(max(i, j)) cos(th_i - th_j)``
(``N(k)``: the number of masses from node k to the free end).
"""

from __future__ import annotations

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array

LINKS = 10
FREE_LINKS = LINKS - 1
LENGTH = 0.1  # m, each link
MASS = 0.02  # kg, the point mass at the far end of each link
GRAVITY = 9.81  # m/s^2
STIFFNESS = 5e-3  # N m / rad, each joint's bending spring
DAMPING = 1e-3  # N m s / rad, each joint's damper
FORCE_BOUND = 0.02  # N, the largest force on the free end (||w|| <= 1)
ANGLES = tuple(f"th{k}" for k in range(2, LINKS + 1))
MOMENTA = tuple(f"L{k}" for k in range(2, LINKS + 1))
STATE_NAMES = ("px", "py", "vx", "vy", *ANGLES, *MOMENTA)
NODES_BELOW = tuple(LINKS - k + 1 for k in range(2, LINKS + 1))
"""N(k) for the free links k = 2..10: masses from node k to the free end (9, 8, ..., 1)."""
MOMENTUM_SCALE = 5.0
MOMENTUM_UNITS = MOMENTUM_SCALE * MASS * LENGTH**2 * np.array(NODES_BELOW, dtype=float)
"""kg m^2 / s per unit of L_k: 5 m l^2 N(k), five times the momentum of link k's masses turning at
1 rad/s (the gripper's velocity dominates the momenta: at 0.5 m/s it alone gives L_k = 1)."""

# Dimensionless coefficients of the scaled equations (all divided by m l^2).
_G = GRAVITY / LENGTH
_K = STIFFNESS / (MASS * LENGTH**2)
_F = FORCE_BOUND / (MASS * LENGTH)
_S = tuple(MOMENTUM_SCALE * n for n in NODES_BELOW)  # MOMENTUM_UNITS / (m l^2)


def _elastic(values, ops_zero):
    """d/dv_i of 0.5 sum_k (v_k - v_(k-1))^2 with v_1 = 0 (the clamped link): the joint springs
    (on angles) and dampers (on rates)."""
    relative = [values[0]] + [values[i] - values[i - 1] for i in range(1, len(values))]
    return [relative[i] - (relative[i + 1] if i + 1 < len(values) else ops_zero) for i in range(len(values))]


def mass_rows(theta, ops):
    """The scaled mass matrix M / (m l^2) of the free angles: N(max(i, j)) cos(th_i - th_j)."""
    count = len(theta)
    return [
        [
            NODES_BELOW[max(i, j)] * (ops.cos(theta[i] - theta[j]) if i != j else 1.0 + 0.0 * theta[i])
            for j in range(count)
        ]
        for i in range(count)
    ]


def angle_rates(x, ops):
    """thdot (nine components) from the state: M^-1 (p - M_(theta, gripper) v)."""
    vx, vy = x[2], x[3]
    theta, momenta = x[4 : 4 + FREE_LINKS], x[4 + FREE_LINKS :]
    rhs = [
        _S[i] * momenta[i] - NODES_BELOW[i] * (ops.cos(theta[i]) * vx + ops.sin(theta[i]) * vy) / LENGTH
        for i in range(FREE_LINKS)
    ]
    return ops.solve(mass_rows(theta, ops), rhs, x[0])


class Rope(ControlAffineSystem):
    """The true 10-link rope (see the module docstring for the model and the units)."""

    name = "rope_true"
    description = (
        "true 10-link planar rope (gripper-held, damped, bending stiffness), gripper acceleration "
        "inputs, a force on the free end; the simulator the learned rope model stands for"
    )
    state_names = STATE_NAMES
    input_names = ("ax", "ay")
    disturbance_dim = 2
    position_states = ("px", "py")
    X = Box(
        [-1.0, -1.0, -0.25, -0.25, *[-0.3] * 7, -0.4, -0.55, *[-0.8] * 7, -1.0, -1.3],
        [1.0, 1.0, 0.25, 0.25, *[0.3] * 7, 0.4, 0.55, *[0.8] * 7, 1.0, 1.3],
    )
    U = Box([-1.0, -1.0], [1.0, 1.0])
    X0 = Box([-0.2, -0.2, *[0.0] * 20], [0.2, 0.2, *[0.0] * 20])
    Xe0 = Box([-0.05, -0.05, *[0.0] * 20], [0.05, 0.05, *[0.0] * 20])
    equilibrium_state = as_float_array([0.0] * 22)  # hanging straight down, gripper at rest

    def __init__(self, damping: float = DAMPING) -> None:
        """``damping``: each joint's damper (N m s / rad); the shipped rope, its demonstrations and
        its learned model use ``DAMPING``, other values are for studies (docs/rope.md)."""
        if not (np.isfinite(damping) and damping >= 0):
            raise ValueError(f"rope damping must be finite and >= 0, got {damping}")
        self.damping = float(damping)
        self._damping_rate = self.damping / (MASS * LENGTH**2)

    def _f(self, x, ops):
        vx, vy = x[2], x[3]
        theta = x[4 : 4 + FREE_LINKS]
        rates = angle_rates(x, ops)
        zero = 0.0 * x[0]
        spring = _elastic(theta, zero)
        damper = _elastic(rates, zero)
        momentum_rates = []
        for i in range(FREE_LINKS):
            coriolis = sum(
                NODES_BELOW[max(i, j)] * ops.sin(theta[i] - theta[j]) * rates[j] for j in range(FREE_LINKS) if j != i
            )
            gripper = NODES_BELOW[i] * (ops.cos(theta[i]) * vy - ops.sin(theta[i]) * vx) / LENGTH
            rate = (
                rates[i] * (gripper - coriolis)
                - _G * NODES_BELOW[i] * ops.sin(theta[i])
                - _K * spring[i]
                - self._damping_rate * damper[i]
            )
            momentum_rates.append(rate / _S[i])
        return [vx, vy, 0.0, 0.0, *rates, *momentum_rates]

    def _B(self, x, ops):
        return [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]] + [[0.0, 0.0]] * (2 * FREE_LINKS)

    def _Bw(self, x, ops):
        theta = x[4 : 4 + FREE_LINKS]
        return [[0.0, 0.0]] * (4 + FREE_LINKS) + [
            [_F * ops.cos(th) / _S[i], _F * ops.sin(th) / _S[i]] for i, th in enumerate(theta)
        ]


# ---- geometry and energy (numpy), for plots, tests and the free end's tube ---------------------
def node_positions(x: np.ndarray) -> np.ndarray:
    """(..., 22) -> (..., 11, 2): the gripper and the ten nodes (node 1 below it, node 10 the free end)."""
    x = np.asarray(x, dtype=float)
    gripper = x[..., 0:2]
    theta = x[..., 4 : 4 + FREE_LINKS]
    steps = LENGTH * np.stack([np.sin(theta), -np.cos(theta)], axis=-1)
    first = gripper + np.array([0.0, -LENGTH])
    chain = first[..., None, :] + np.cumsum(steps, axis=-2)
    return np.concatenate([gripper[..., None, :], first[..., None, :], chain], axis=-2)


def free_end(x: np.ndarray) -> np.ndarray:
    """(..., 22) -> (..., 2): the position of the rope's free end (node 10)."""
    return node_positions(x)[..., -1, :]


FREE_END_LIPSCHITZ_ANGLES = LENGTH * np.sqrt(FREE_LINKS)
"""||free_end(x) - free_end(x*)|| <= ||p - p*|| + LENGTH sum_k |th_k - th_k*|
<= ||p - p*|| + LENGTH sqrt(9) ||th - th*||: the free end's deviation from the tubes of the
gripper position and of the nine angles."""


def joint_rates(x: np.ndarray) -> np.ndarray:
    """(..., 22) -> (..., 9): the angle rates thdot_k."""
    from tubeplan.systems.backends import NUMPY

    x = np.asarray(x, dtype=float)
    return np.stack(angle_rates([x[..., i] for i in range(x.shape[-1])], NUMPY), axis=-1)


def energy(x: np.ndarray) -> np.ndarray:
    """(..., 22) -> (...): kinetic + gravitational + spring energy of the rope (J), in the inertial
    frame; with the gripper at rest and no input or disturbance it can only decrease (damping)."""
    x = np.asarray(x, dtype=float)
    theta = x[..., 4 : 4 + FREE_LINKS]
    rates = joint_rates(x)
    e = LENGTH * np.stack([np.cos(theta), np.sin(theta)], axis=-1) * rates[..., None]
    velocities = x[..., None, 2:4] + np.cumsum(e, axis=-2)  # nodes 2..10
    kinetic = 0.5 * MASS * (np.sum(velocities**2, axis=(-2, -1)) + np.sum(x[..., 2:4] ** 2, axis=-1))
    heights = node_positions(x)[..., 1:, 1]
    potential = MASS * GRAVITY * np.sum(heights, axis=-1)
    relative = np.diff(np.concatenate([np.zeros_like(theta[..., :1]), theta], axis=-1), axis=-1)
    return kinetic + potential + 0.5 * STIFFNESS * np.sum(relative**2, axis=-1)
