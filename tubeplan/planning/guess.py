"""A dynamically consistent initial guess: the seed path, timed, flown by an LQR tracker.

Ipopt starts from knot states that follow from each other under the dynamics (zero
multiple-shooting defects) and stay close to the seed path, instead of positions along the path
with level attitude and hover thrust, whose defects it must first remove (and which put the
vehicle at the speed bounds from the first iterate).  The tracker is a discrete LQR of the
system linearised at hover, for the knot interval, with the inputs held over each interval and
clipped to the tightened input bounds: the same sampled structure the transcription has.
"""

from __future__ import annotations

import numpy as np

from tubeplan.planning.adapter import PlanningAdapter
from tubeplan.planning.transcription import rk4_step_function
from tubeplan.systems.base import ControlAffineSystem
from tubeplan.systems.linear import discrete_lqr, linearise, zero_order_hold


def timed_reference(
    arc: np.ndarray, times: np.ndarray, points: np.ndarray, knot_times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (K, 2) and velocities (K, 2) along the polyline ``points`` at ``knot_times``,
    with the arc length reached at each time given by (``times``, ``arc``)."""
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    scale = times[-1] / max(knot_times[-1], 1e-9)
    where = np.interp(knot_times * scale, times, arc)
    positions = np.stack([np.interp(where, lengths, points[:, i]) for i in range(2)], axis=1)
    velocities = np.gradient(positions, knot_times, axis=0) if len(knot_times) > 1 else np.zeros_like(positions)
    velocities[0] = velocities[-1] = 0.0
    return positions, velocities


def hover_tracking_gain(system: ControlAffineSystem, h: float) -> np.ndarray:
    """Gain K (m, n), u - u* = K (x - x*), of the discrete LQR (Q = I, R = I) for the
    linearisation at hover, sampled with a zero-order hold of ``h`` seconds."""
    A, B, _ = linearise(system)
    Ad, Bd = zero_order_hold(A, B, h)
    return discrete_lqr(Ad, Bd, np.eye(system.n), np.eye(system.m))


LOST_TRACK = 1.0
"""Distance (m) from the reference at which the tracker's rollout is abandoned for the reference."""


def tracking_rollout(
    system: ControlAffineSystem,
    adapter: PlanningAdapter,
    start: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    h: float,
    substeps: int,
    u_low: np.ndarray,
    u_high: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Knot states (K, n) and held inputs (K - 1, m) of an LQR tracker flying the reference
    (level attitude, the reference velocity in the body frame), integrated with the
    transcription's own RK4 interval map."""
    gain = hover_tracking_gain(system, h)
    step = rk4_step_function(system, substeps, adapter.position)
    u_hover = system.equilibrium_input()
    count = len(positions)
    reference = np.tile(system.equilibrium_state, (count, 1)).astype(float)
    reference[:, list(adapter.position)] = positions
    reference[:, list(adapter.body_velocity)] = adapter.body_from_inertial(velocities, 0.0)
    X = np.zeros((count, system.n))
    U = np.zeros((count - 1, system.m))
    X[0] = start
    rows = list(adapter.position)
    for k in range(count - 1):
        U[k] = np.clip(u_hover + gain @ (X[k] - reference[k]), u_low, u_high)
        X[k + 1] = np.asarray(step(X[k], U[k], h)[0]).ravel()
        off = X[k + 1, rows] - reference[k + 1, rows]
        if not np.all(np.isfinite(X[k + 1])) or float(np.hypot(*off)) > LOST_TRACK:
            # the tracker lost the reference (its inputs saturate in a narrow U): the reference
            # itself, hovering thrust along a kinematically consistent path, is the better guess
            # (its dynamics defects are the path's small accelerations)
            reference[0] = start
            return reference, np.tile(u_hover, (count - 1, 1))
    return X, U


__all__ = ["hover_tracking_gain", "timed_reference", "tracking_rollout"]
