"""Planning adapter: which states of a system the planar planner reads as what.

The transcription never indexes states by number: it asks the adapter for the position in the
plane, the attitude, the velocity in the body frame and the attitude rate.  A system declares
these by name in a class attribute ``planning`` (``tubeplan/systems/pvtol.py``); a system without
one is not plannable, and :func:`planning_adapter` says so, so that the check "the model's
system is the system the planner plans" is explicit instead of a wrong index deep in a solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubeplan.systems.base import ControlAffineSystem


class PlanningAdapterError(ValueError):
    """A system the planar planner cannot plan (no or inconsistent ``planning`` data)."""


@dataclass(frozen=True)
class PlanningAdapter:
    """State indices of a planar vehicle, from the system's ``planning`` data.

    ``attitude`` may be None (a vehicle whose velocity states are already in the plane's frame);
    then ``body_velocity`` holds the inertial velocity and no rotation is applied.
    """

    system_name: str
    n: int
    position: tuple[int, int]
    attitude: int | None
    body_velocity: tuple[int, int]
    attitude_rate: int | None
    state_names: tuple[str, ...]

    def hover_state(self, position, equilibrium: np.ndarray) -> np.ndarray:
        """The equilibrium state moved to ``position`` (n,)."""
        state = np.array(equilibrium, dtype=float)
        state[list(self.position)] = position
        return state

    def body_from_inertial(self, velocity: np.ndarray, attitude: np.ndarray | float = 0.0) -> np.ndarray:
        """Body-frame velocity (..., 2) of an inertial velocity (..., 2) at the given attitude
        (the inverse of ``p' = R(attitude) v_body``)."""
        velocity = np.asarray(velocity, dtype=float)
        if self.attitude is None:
            return velocity
        c, s = np.cos(attitude), np.sin(attitude)
        return np.stack(
            [c * velocity[..., 0] + s * velocity[..., 1], -s * velocity[..., 0] + c * velocity[..., 1]], axis=-1
        )

    def describe(self) -> dict[str, object]:
        """Plain data: the role of each named state."""
        name = self.state_names.__getitem__
        return {
            "system": self.system_name,
            "position": [name(i) for i in self.position],
            "attitude": None if self.attitude is None else name(self.attitude),
            "body_velocity": [name(i) for i in self.body_velocity],
            "attitude_rate": None if self.attitude_rate is None else name(self.attitude_rate),
        }


def planning_adapter(system: ControlAffineSystem) -> PlanningAdapter:
    """The adapter of ``system``; raises :class:`PlanningAdapterError` when the system does not
    declare one or names states it does not have."""
    data = getattr(system, "planning", None)
    if not isinstance(data, dict):
        raise PlanningAdapterError(
            f"system {system.name!r} has no planning adapter (a `planning` mapping of position, attitude, "
            "body_velocity and attitude_rate state names): the planner plans planar vehicles that declare one"
        )

    def index(role: str, name: str) -> int:
        if name not in system.state_names:
            raise PlanningAdapterError(
                f"system {system.name!r}: planning {role} names {name!r}, which is not one of "
                f"its states ({', '.join(system.state_names)})"
            )
        return system.state_names.index(name)

    try:
        position = tuple(index("position", name) for name in data["position"])
        velocity = tuple(index("body_velocity", name) for name in data["body_velocity"])
    except KeyError as missing:
        raise PlanningAdapterError(f"system {system.name!r}: its planning adapter lacks {missing}") from None
    if len(position) != 2 or len(velocity) != 2:
        raise PlanningAdapterError(
            f"system {system.name!r}: the planar planner needs two position and two velocity states"
        )
    attitude = data.get("attitude")
    rate = data.get("attitude_rate")
    return PlanningAdapter(
        system_name=system.name,
        n=system.n,
        position=position,
        attitude=None if attitude is None else index("attitude", attitude),
        body_velocity=velocity,
        attitude_rate=None if rate is None else index("attitude_rate", rate),
        state_names=tuple(system.state_names),
    )


__all__ = ["PlanningAdapter", "PlanningAdapterError", "planning_adapter"]
