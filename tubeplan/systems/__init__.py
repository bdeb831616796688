"""The paper's systems, each defined once: ``get_system(name)``."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from tubeplan.systems.base import Box, ControlAffineSystem, OutputMap, SystemInputError
from tubeplan.systems.pvtol import PVTOL
from tubeplan.systems.quadrotor import Quadrotor
from tubeplan.systems.rope import Rope
from tubeplan.systems.sets import with_sets
from tubeplan.systems.two_link_arm import TwoLinkArm

GROUND_EFFECT_FILE = "neural_lander_ground_effect.safetensors"

Parameters = Mapping[str, np.ndarray]
"""Named arrays a system is built from (a learned network's weights), as read from a safetensors file."""


class UnknownSystemError(KeyError):
    """Raised by :func:`get_system` for a name it does not know."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class MissingParametersError(ValueError):
    """Raised by :func:`get_system` for a system built from learned parameters when none are given."""


def _neural_lander(parameters: Parameters | None) -> ControlAffineSystem:
    from tubeplan.systems.ground_effect import layers_from_tensors
    from tubeplan.systems.neural_lander import NeuralLander

    assert parameters is not None
    return NeuralLander(layers_from_tensors(dict(parameters)))


def _learned_rope(parameters: Parameters | None) -> ControlAffineSystem:
    from tubeplan.systems.learned_dynamics import LearnedRope, layers_from_tensors

    assert parameters is not None
    layers, linear, scale = layers_from_tensors(dict(parameters))
    return LearnedRope(layers, scale, linear)


_FACTORIES: dict[str, Callable[[Parameters | None], ControlAffineSystem]] = {
    "pvtol": lambda parameters: PVTOL(),
    "quadrotor": lambda parameters: Quadrotor(),
    "neural_lander": _neural_lander,
    "two_link_arm": lambda parameters: TwoLinkArm(),
    "rope_true": lambda parameters: Rope(),
    "rope": _learned_rope,
}
SYSTEM_NAMES = tuple(_FACTORIES)

ROPE_DYNAMICS_FILE = "rope_dynamics.safetensors"

PARAMETER_FILES: dict[str, str] = {"neural_lander": GROUND_EFFECT_FILE, "rope": ROPE_DYNAMICS_FILE}
"""Systems built from learned parameters, and the file in ``models/`` that holds them.  The core
never reads it: ``tubeplan.files.load_system`` does, and passes the arrays to :func:`get_system`."""


def get_system(
    name: str,
    certified_domain: dict[str, list[float]] | None = None,
    *,
    parameters: Parameters | None = None,
    sets: str | None = None,
) -> ControlAffineSystem:
    """A new instance of the named system (see ``SYSTEM_NAMES``).

    ``certified_domain`` replaces X on the named states (see ``ControlAffineSystem.with_domain``);
    ``parameters``: the learned arrays of a system in ``PARAMETER_FILES`` (required there, ignored
    elsewhere); ``sets``: a named variant of the sets (``tubeplan.systems.sets``; default the
    paper's), applied before the certified domain."""
    try:
        factory = _FACTORIES[name]
    except (KeyError, TypeError):
        raise UnknownSystemError(f"unknown system {name!r}; known systems: {', '.join(SYSTEM_NAMES)}") from None
    if name in PARAMETER_FILES and parameters is None:
        raise MissingParametersError(
            f"{name} is built from learned parameters ({PARAMETER_FILES[name]}); pass them as parameters=, "
            "or use tubeplan.files.load_system, which reads the shipped file"
        )
    return with_sets(factory(parameters), sets).with_domain(certified_domain)


__all__ = [
    "Box",
    "MissingParametersError",
    "PARAMETER_FILES",
    "Parameters",
    "ControlAffineSystem",
    "OutputMap",
    "SYSTEM_NAMES",
    "SystemInputError",
    "UnknownSystemError",
    "get_system",
]
