"""Planar vertical take-off and landing vehicle (paper appendix, Singh et al. 2019)."""

from __future__ import annotations

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array

MASS = 0.486  # kg
INERTIA = 0.00383  # kg m^2
ARM = 0.25  # m, rotor distance from the centre
GRAVITY = 9.81
HOVER_THRUST = MASS * GRAVITY / 2  # per rotor


class PVTOL(ControlAffineSystem):
    """State [px, pz, phi, vx, vz, phidot] (velocities in the body frame), input: two rotor
    thrusts, disturbance: one force-per-mass along the inertial x axis."""

    name = "pvtol"
    description = "planar VTOL vehicle, two rotor thrusts, wind along inertial x"
    state_names = ("px", "pz", "phi", "vx", "vz", "phidot")
    input_names = ("u1", "u2")
    disturbance_dim = 1
    position_states = ("px", "pz")
    X = Box([-35.0, -2.0, -np.pi / 3, -2.0, -1.0, -np.pi / 3], [0.0, 2.0, np.pi / 3, 2.0, 1.0, np.pi / 3])
    U = Box([HOVER_THRUST - 1.0] * 2, [HOVER_THRUST + 1.0] * 2)
    X0 = Box([0.0, 0.0, -0.1, 0.5, 0.0, 0.0], [0.0, 0.0, 0.1, 1.0, 0.0, 0.0])
    Xe0 = Box([-0.5] * 6, [0.5] * 6)
    equilibrium_state = as_float_array([0.0] * 6)
    planning = {
        "position": ("px", "pz"),
        "attitude": "phi",
        "body_velocity": ("vx", "vz"),
        "attitude_rate": "phidot",
    }
    """Planning adapter data (:mod:`tubeplan.planning.adapter`): the states the planar planner
    reads as the position in the plane, the attitude, the velocity in the body frame (rotated by
    the attitude into the plane's frame) and the attitude rate."""

    def _f(self, x, ops):
        _, _, phi, vx, vz, phidot = x
        s, c = ops.sin(phi), ops.cos(phi)
        return [
            vx * c - vz * s,
            vx * s + vz * c,
            phidot,
            vz * phidot - GRAVITY * s,
            -vx * phidot - GRAVITY * c,
            0.0,
        ]

    def _B(self, x, ops):
        return [[0.0, 0.0]] * 4 + [[1 / MASS, 1 / MASS], [ARM / INERTIA, -ARM / INERTIA]]

    def _Bw(self, x, ops):
        phi = x[2]
        return [[0.0], [0.0], [0.0], [ops.cos(phi)], [-ops.sin(phi)], [0.0]]
