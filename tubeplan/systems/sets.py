"""Named variants of a system's sets (X, U, X0, Xe0), for where the paper's are inconsistent.

The paper's sets stay each system's default (``sets="paper"``): every model file made before the
variants existed loads and verifies on them unchanged. A variant replaces whole boxes; it is named
in a training config (``TrainConfig.sets``), recorded in the model file's config and applied on
load (``tubeplan.files.load_system(..., sets=...)``), before the certified domain, which then
narrows the variant's X on the states it names.

Corrected sets (``sets="corrected"``), and why:

- ``neural_lander``: the paper's U caps a_z at 9, below the 9.80 that hovering needs (gravity less
  the ground effect at the equilibrium, pz = 1), so no reference input lies in U and the training
  draws u* where the vehicle cannot hover. Corrected: a_z in [g - 3, g + 9] (the paper's interval
  read as an acceleration relative to hover), a_x and a_y as printed.
- ``two_link_arm``: the paper's X0 is the single upright state theta1 = pi/2, on the boundary of
  X (theta1 in +-pi/2), and its equilibrium torque (0) is on the boundary of U = [0, 1]^2, so every
  reference leaves X or U at once. The upright state is also the unstable one (gravity stiffness
  about 53 N m / rad against torques of at most 1 N m). Corrected: the stable rest, hanging down
  (theta1 = -pi/2, the other state where gravity needs no torque), as X0 and equilibrium, X centred
  on it with the paper's half-widths (theta1 in [-pi, 0]; theta2 and the rates as printed), and
  U = [-1, 1]^2 (the torque that holds it at the centre).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem

PAPER = "paper"
SET_FIELDS = ("X", "U", "X0", "Xe0", "equilibrium_state")
_G_LANDER = 9.81

SET_VARIANTS: dict[str, dict[str, dict[str, Box | np.ndarray]]] = {
    "neural_lander": {
        "corrected": {"U": Box([-1.0, -1.0, _G_LANDER - 3.0], [1.0, 1.0, _G_LANDER + 9.0])},
    },
    "two_link_arm": {
        "corrected": {
            "X": Box([-np.pi, -np.pi / 2, -np.pi / 3, -np.pi / 3], [0.0, np.pi / 2, np.pi / 3, np.pi / 3]),
            "U": Box([-1.0, -1.0], [1.0, 1.0]),
            "X0": Box([-np.pi / 2, 0.0, 0.0, 0.0], [-np.pi / 2, 0.0, 0.0, 0.0]),
            "equilibrium_state": np.array([-np.pi / 2, 0.0, 0.0, 0.0]),
        },
    },
}
"""system name -> variant name -> the sets it replaces (boxes, and the equilibrium state)."""


def set_names(system_name: str) -> tuple[str, ...]:
    """The set variants a system knows: ``paper`` first."""
    return (PAPER, *SET_VARIANTS.get(system_name, {}))


def variant_boxes(system_name: str, sets: str) -> Mapping[str, Box | np.ndarray]:
    """The sets variant ``sets`` replaces (empty for ``paper``); unknown names raise ValueError."""
    if sets == PAPER:
        return {}
    try:
        return SET_VARIANTS[system_name][sets]
    except KeyError:
        raise ValueError(f"{system_name}: unknown sets {sets!r}; known: {', '.join(set_names(system_name))}") from None


def with_sets(system: ControlAffineSystem, sets: str | None) -> ControlAffineSystem:
    """``system`` with the boxes of variant ``sets`` (``None`` or ``paper``: the system itself).

    Applying a variant twice gives the same sets (the boxes are replaced, not composed); a system
    that already carries a different variant raises."""
    sets = PAPER if sets is None else sets
    current = getattr(system, "sets", PAPER)
    if sets == current:
        return system
    if current != PAPER:
        raise ValueError(f"{system.name} already carries the {current!r} sets; cannot apply {sets!r}")
    boxes = variant_boxes(system.name, sets)
    for field, box in boxes.items():
        size = box.dim if isinstance(box, Box) else np.shape(box)[0]
        expected = getattr(system, field).dim if isinstance(box, Box) else system.n
        if field not in SET_FIELDS or size != expected:
            raise ValueError(f"{system.name}: the {sets!r} {field} has dimension {size}, expected {expected}")
    variant = copy.copy(system)  # the cached CasADi functions and outputs depend on no set
    for field, box in boxes.items():
        setattr(variant, field, box if isinstance(box, Box) else np.array(box, dtype=float))
    variant.sets = sets  # type: ignore[attr-defined]
    return variant
