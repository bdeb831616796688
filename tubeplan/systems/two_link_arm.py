"""Two-link planar robotic arm (paper appendix): B(x) is the inverse inertia matrix."""

from __future__ import annotations

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array

GRAVITY = 9.8
MASS_1, MASS_2 = 0.8, 2.3
LENGTH_1, LENGTH_2 = 1.0, 1.0
ALPHA = (MASS_1 + MASS_2) * LENGTH_1**2
BETA = MASS_2 * LENGTH_2**2
ETA = MASS_2 * LENGTH_1 * LENGTH_2
E1 = GRAVITY / LENGTH_1


class TwoLinkArm(ControlAffineSystem):
    """State [theta1, theta2, dtheta1, dtheta2]; input: joint torques; disturbance: joint
    accelerations."""

    name = "two_link_arm"
    description = "two-link planar arm, joint torques, disturbance on joint accelerations"
    state_names = ("theta1", "theta2", "dtheta1", "dtheta2")
    input_names = ("tau1", "tau2")
    disturbance_dim = 2
    position_states = ("theta1", "theta2")
    X = Box([-np.pi / 2, -np.pi / 2, -np.pi / 3, -np.pi / 3], [np.pi / 2, np.pi / 2, np.pi / 3, np.pi / 3])
    U = Box([0.0, 0.0], [1.0, 1.0])
    X0 = Box([np.pi / 2, 0.0, 0.0, 0.0], [np.pi / 2, 0.0, 0.0, 0.0])
    Xe0 = Box([-0.3, -0.3, 0.0, 0.0], [0.3, 0.3, 0.0, 0.0])
    equilibrium_state = as_float_array([np.pi / 2, 0.0, 0.0, 0.0])  # upright: no gravity torque

    @staticmethod
    def _inverse_inertia(theta2, ops):
        c2 = ops.cos(theta2)
        m11, m12, m22 = ALPHA + BETA + 2 * ETA * c2, BETA + ETA * c2, BETA
        det = m11 * m22 - m12 * m12  # = ALPHA BETA - ETA^2 cos^2 > 0
        return [[m22 / det, -m12 / det], [-m12 / det, m11 / det]]

    def _f(self, x, ops):
        theta1, theta2, dtheta1, dtheta2 = x
        s2 = ops.sin(theta2)
        gravity_2 = ETA * E1 * ops.cos(theta1 + theta2)
        h1 = ETA * (2 * dtheta1 * dtheta2 + dtheta2**2) * s2 - ALPHA * E1 * ops.cos(theta1) - gravity_2
        h2 = -ETA * dtheta1**2 * s2 - gravity_2
        inv = self._inverse_inertia(theta2, ops)
        return [dtheta1, dtheta2, inv[0][0] * h1 + inv[0][1] * h2, inv[1][0] * h1 + inv[1][1] * h2]

    def _B(self, x, ops):
        return [[0.0, 0.0], [0.0, 0.0]] + self._inverse_inertia(x[1], ops)

    def _Bw(self, x, ops):
        return [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
