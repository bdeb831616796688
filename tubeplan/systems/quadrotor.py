"""3D quadrotor in NED coordinates with thrust-rate inputs (Singh et al. 2019).

The paper's appendix prints the velocity rows with typos; these are the rows of the
original model: vdot = [-f sin(theta), f cos(theta) sin(phi), g - f cos(theta) cos(phi)] + w.
"""

from __future__ import annotations

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array

GRAVITY = 9.81


class Quadrotor(ControlAffineSystem):
    """State [px, py, pz, vx, vy, vz, f, phi, theta, psi] with f the mass-normalised thrust;
    input [fdot, phidot, thetadot, psidot]; disturbance: acceleration on the velocity rows."""

    name = "quadrotor"
    description = "3D quadrotor (NED), inputs: thrust rate and Euler-angle rates"
    state_names = ("px", "py", "pz", "vx", "vy", "vz", "f", "phi", "theta", "psi")
    input_names = ("fdot", "phidot", "thetadot", "psidot")
    disturbance_dim = 3
    position_states = ("px", "py", "pz")
    X = Box(
        [-30.0, -30.0, -30.0, -1.5, -1.5, -1.5, 0.5 * GRAVITY, -np.pi / 3, -np.pi / 3, -np.pi / 3],
        [30.0, 30.0, 30.0, 1.5, 1.5, 1.5, 2.0 * GRAVITY, np.pi / 3, np.pi / 3, np.pi / 3],
    )
    U = Box([-1.0] * 4, [1.0] * 4)
    X0 = Box(
        [-5.0, -5.0, -5.0, -1.0, -1.0, -1.0, GRAVITY, 0.0, 0.0, 0.0],
        [5.0, 5.0, 5.0, 1.0, 1.0, 1.0, GRAVITY, 0.0, 0.0, 0.0],
    )
    Xe0 = Box([-0.5] * 10, [0.5] * 10)
    equilibrium_state = as_float_array([0.0] * 6 + [GRAVITY, 0.0, 0.0, 0.0])

    def _f(self, x, ops):
        _, _, _, vx, vy, vz, thrust, phi, theta, _ = x
        cos_theta = ops.cos(theta)
        return [
            vx,
            vy,
            vz,
            -thrust * ops.sin(theta),
            thrust * cos_theta * ops.sin(phi),
            GRAVITY - thrust * cos_theta * ops.cos(phi),
            0.0,
            0.0,
            0.0,
            0.0,
        ]

    def _B(self, x, ops):
        return [[0.0] * 4] * 6 + [[1.0 if j == i else 0.0 for j in range(4)] for i in range(4)]

    def _Bw(self, x, ops):
        return [[0.0] * 3] * 3 + [[1.0 if j == i else 0.0 for j in range(3)] for i in range(3)] + [[0.0] * 3] * 4
