"""The paper's systems, each defined once: ``get_system(name)``."""

from __future__ import annotations

from collections.abc import Callable

from tubeplan.systems.base import Box, ControlAffineSystem, OutputMap, SystemInputError
from tubeplan.systems.pvtol import PVTOL
from tubeplan.systems.quadrotor import Quadrotor
from tubeplan.systems.two_link_arm import TwoLinkArm

GROUND_EFFECT_FILE = "neural_lander_ground_effect.safetensors"


class UnknownSystemError(KeyError):
    """Raised by :func:`get_system` for a name it does not know."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


def _neural_lander() -> ControlAffineSystem:
    from tubeplan.files import MODELS_DIR
    from tubeplan.systems.ground_effect import load_layers
    from tubeplan.systems.neural_lander import NeuralLander

    path = MODELS_DIR / GROUND_EFFECT_FILE
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: the Neural Lander's ground-effect network is missing; "
            "regenerate it with `tubeplan systems fit-ground-effect`"
        )
    layers, _ = load_layers(path)
    return NeuralLander(layers)


_FACTORIES: dict[str, Callable[[], ControlAffineSystem]] = {
    "pvtol": PVTOL,
    "quadrotor": Quadrotor,
    "neural_lander": _neural_lander,
    "two_link_arm": TwoLinkArm,
}
SYSTEM_NAMES = tuple(_FACTORIES)


def get_system(name: str, certified_domain: dict[str, list[float]] | None = None) -> ControlAffineSystem:
    """A new instance of the named system; names: pvtol, quadrotor, neural_lander, two_link_arm.
    ``certified_domain`` replaces X on the named states (see ``ControlAffineSystem.with_domain``)."""
    try:
        factory = _FACTORIES[name]
    except (KeyError, TypeError):
        raise UnknownSystemError(f"unknown system {name!r}; known systems: {', '.join(SYSTEM_NAMES)}") from None
    return factory().with_domain(certified_domain)


__all__ = [
    "Box",
    "ControlAffineSystem",
    "OutputMap",
    "SYSTEM_NAMES",
    "SystemInputError",
    "UnknownSystemError",
    "get_system",
]
