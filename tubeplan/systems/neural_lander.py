"""Neural Lander (Shi et al. 2019): a point-mass lander whose ground effect is a ReLU network.

The network weights are fitted inside tubeplan to an analytic ground-effect model
(:mod:`tubeplan.systems.ground_effect`) and shipped in ``models/``.
"""

from __future__ import annotations

from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array
from tubeplan.systems.ground_effect import Layers

MASS = 1.47
GRAVITY = 9.81


class NeuralLander(ControlAffineSystem):
    """State [px, py, pz, vx, vy, vz] (z up, height above ground), input: accelerations,
    disturbance: accelerations.  ``Fa = network(pz, vx, vy, vz)``."""

    name = "neural_lander"
    description = "lander with a learned (ReLU network) ground-effect force, acceleration inputs"
    state_names = ("px", "py", "pz", "vx", "vy", "vz")
    input_names = ("ax", "ay", "az")
    disturbance_dim = 3
    position_states = ("px", "py", "pz")
    X = Box([-5.0, -5.0, 0.0, -1.0, -1.0, -1.0], [5.0, 5.0, 2.0, 1.0, 1.0, 1.0])
    U = Box([-1.0, -1.0, -3.0], [1.0, 1.0, 9.0])
    X0 = Box([-3.0, -3.0, 0.5, 1.0, 0.0, 0.0], [3.0, 3.0, 1.0, 1.0, 0.0, 0.0])
    Xe0 = Box([-1.0, -1.0, -0.4, -1.0, -1.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0, 0.0])
    equilibrium_state = as_float_array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

    def __init__(self, ground_effect: Layers) -> None:
        self.ground_effect = [(w.copy(), b.copy()) for w, b in ground_effect]

    def _f(self, x, ops):
        _, _, pz, vx, vy, vz = x
        fa = ops.relu_mlp([pz, vx, vy, vz], self.ground_effect)
        return [vx, vy, vz, fa[0] / MASS, fa[1] / MASS, fa[2] / MASS - GRAVITY]

    def _B(self, x, ops):
        return [[0.0] * 3] * 3 + [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]

    def _Bw(self, x, ops):
        return self._B(x, ops)
