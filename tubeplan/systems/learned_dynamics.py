"""The learned rope (system ``rope``): a control-affine model fitted to demonstrations of the
true rope (:mod:`tubeplan.systems.rope`), with the model error as part of the disturbance.

    xdot = f_hat(x) + B u + Bw_hat w,    ||w|| <= 1,

- ``f_hat``: the gripper's kinematics rows exactly (``pdot = v``, ``vdot = 0`` without input), and,
  for the 18 rows of the angles and momenta, a linear map of the 20 dynamics states (gripper
  velocity, angles, momenta) plus a tanh network of them, fitted by
  :func:`tubeplan.rope.dynamics_fit.fit_dynamics`;
- ``B``: the input is the gripper's acceleration and enters the velocity rows only, as in the true
  rope's coordinates (so B is known and constant, nothing of it is learned);
- ``Bw_hat = [0; diag(disturbance_scale)]`` (22 x 18): the residual of the true rope against the
  model, ``f + B u + Bw w_force - f_hat - B u``, the model error plus the true free-end force,
  lumped into one disturbance on the 18 learned rows, with per-row scales chosen on held-out data
  so that the lumped residual is ``Bw_hat w`` with ``||w|| <= 1``
  (:func:`tubeplan.rope.dynamics_fit.model_error_bound`, docs/rope.md).

Its parameters (the network's layers and ``disturbance_scale``) live in
``models/rope_dynamics.safetensors`` (``tubeplan rope fit`` writes it).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.rope import FREE_LINKS, Rope

LEARNED_ROWS = tuple(range(4, 4 + 2 * FREE_LINKS))
"""The rows of the angles and momenta: what the network predicts and where the lumped error enters."""
NETWORK_INPUTS = tuple(range(2, 4 + 2 * FREE_LINKS))
"""The network reads the gripper velocity, the angles and the momenta (not the gripper position)."""

Layers = list[tuple[np.ndarray, np.ndarray]]


Linear = tuple[np.ndarray, np.ndarray]


def layers_to_tensors(layers: Layers, linear: Linear, disturbance_scale: np.ndarray) -> dict[str, np.ndarray]:
    tensors = {
        "disturbance_scale": np.asarray(disturbance_scale, dtype=np.float64),
        "linear_weight": np.asarray(linear[0], dtype=np.float64),
        "linear_bias": np.asarray(linear[1], dtype=np.float64),
    }
    for index, (weight, bias) in enumerate(layers):
        tensors[f"layer{index}.weight"] = np.asarray(weight, dtype=np.float64)
        tensors[f"layer{index}.bias"] = np.asarray(bias, dtype=np.float64)
    return tensors


def layers_from_tensors(tensors: Mapping[str, np.ndarray]) -> tuple[Layers, Linear, np.ndarray]:
    """(layers, linear part, disturbance_scale) from the named arrays; a bad layout raises ``ValueError``."""
    count = sum(1 for key in tensors if key.endswith(".weight"))
    try:
        layers = [
            (np.asarray(tensors[f"layer{i}.weight"], dtype=float), np.asarray(tensors[f"layer{i}.bias"], dtype=float))
            for i in range(count)
        ]
        scale = np.asarray(tensors["disturbance_scale"], dtype=float)
        linear = (np.asarray(tensors["linear_weight"], dtype=float), np.asarray(tensors["linear_bias"], dtype=float))
    except KeyError as missing:
        raise ValueError(f"rope dynamics parameters lack {missing}") from None
    if not layers or layers[0][0].shape[1] != len(NETWORK_INPUTS) or layers[-1][0].shape[0] != len(LEARNED_ROWS):
        raise ValueError(f"rope dynamics network must map {len(NETWORK_INPUTS)} inputs to {len(LEARNED_ROWS)} rows")
    if scale.shape != (len(LEARNED_ROWS),) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise ValueError(f"disturbance_scale must be {len(LEARNED_ROWS)} positive numbers")
    if linear[0].shape != (len(LEARNED_ROWS), len(NETWORK_INPUTS)) or linear[1].shape != (len(LEARNED_ROWS),):
        raise ValueError("the linear part must be 18 x 20 with 18 biases")
    return layers, linear, scale


class LearnedRope(ControlAffineSystem):
    """The learned control-affine model of the rope (see the module docstring)."""

    name = "rope"
    description = (
        "learned control-affine model of the 10-link rope (tanh network fitted to expert demonstrations "
        "of rope_true), the model error lumped into an 18-D disturbance; flown on rope_true"
    )
    state_names = Rope.state_names
    input_names = Rope.input_names
    disturbance_dim = len(LEARNED_ROWS)
    position_states = Rope.position_states
    X = Rope.X
    U = Rope.U
    X0 = Rope.X0
    Xe0 = Rope.Xe0
    equilibrium_state = Rope.equilibrium_state
    plant_system = "rope_true"
    """The true system this model stands for: the closed-loop runs fly on it (tubeplan.evaluate.tracking)."""

    def __init__(self, layers: Layers, disturbance_scale: np.ndarray, linear: Linear | None = None) -> None:
        self.layers = [(np.array(w, dtype=float), np.array(b, dtype=float)) for w, b in layers]
        self.disturbance_scale = np.array(disturbance_scale, dtype=float)
        rows, inputs = len(LEARNED_ROWS), len(NETWORK_INPUTS)
        self.linear = (
            (np.zeros((rows, inputs)), np.zeros(rows))
            if linear is None
            else (np.array(linear[0], dtype=float), np.array(linear[1], dtype=float))
        )

    def _f(self, x, ops):
        z = [x[i] for i in NETWORK_INPUTS]
        learned = ops.tanh_mlp(z, self.layers)
        weight, bias = self.linear
        rows = []
        for r in range(len(LEARNED_ROWS)):
            row = learned[r] + float(bias[r])
            for j in range(len(z)):
                if weight[r, j] != 0.0:
                    row = row + float(weight[r, j]) * z[j]
            rows.append(row)
        return [x[2], x[3], 0.0, 0.0, *rows]

    def _B(self, x, ops):
        return [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]] + [[0.0, 0.0]] * (2 * FREE_LINKS)

    def _Bw(self, x, ops):
        rows: list[list[float]] = [[0.0] * self.disturbance_dim for _ in range(4)]
        for k, scale in enumerate(self.disturbance_scale):
            row = [0.0] * self.disturbance_dim
            row[k] = float(scale)
            rows.append(row)
        return rows
