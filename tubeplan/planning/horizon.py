"""How long a trajectory along a seed path must be, and how many knots it gets.

A planar vehicle in steady flight is level (a held attitude accelerates it sideways), so its
body-frame velocity then equals its velocity in the plane, and the tightened body-velocity bounds
cap its speed along each segment of the path: a climb with the learned model's vz tube at
sigma = 1 runs at 0.12 m/s while a level leg runs at 0.65 m/s.  The duration estimate adds the
time to change velocity at the ends and at the corners at an acceleration the tightened attitude
allows.  The knot count then follows the duration (a knot per ``interval`` seconds, within
limits) instead of being fixed: a 120-second climb with 40 knots had 3-second intervals.
"""

from __future__ import annotations

import math

import numpy as np

SPEED_SAFETY = 0.95
"""Fraction of the bound-limited speed the estimate assumes (the optimum rarely sits on a
bound along a whole segment, and the guess should be strictly inside the bounds)."""


def segment_speeds(points: np.ndarray, v_low: np.ndarray, v_high: np.ndarray, cruise: float) -> np.ndarray:
    """Largest level-flight speed along each segment of a polyline (k, 2) -> (k - 1,): the
    largest s <= ``cruise`` with v_low <= s d <= v_high for the segment's unit direction d."""
    steps = np.diff(np.asarray(points, dtype=float), axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    directions = steps / np.maximum(lengths, 1e-12)[:, None]
    speeds = np.full(len(steps), float(cruise))
    for axis in range(2):
        component = directions[:, axis]
        with np.errstate(divide="ignore"):
            upper = np.where(component > 1e-12, v_high[axis] / np.maximum(component, 1e-12), np.inf)
            lower = np.where(component < -1e-12, v_low[axis] / np.minimum(component, -1e-12), np.inf)
        speeds = np.minimum(speeds, np.minimum(upper, lower))
    return np.maximum(SPEED_SAFETY * speeds, 1e-3)


def speed_profile(
    points: np.ndarray, v_low: np.ndarray, v_high: np.ndarray, cruise: float, acceleration: float, samples: int = 2000
) -> tuple[np.ndarray, np.ndarray]:
    """Arc length (samples,) and the time (samples,) at which a vehicle reaches it along the
    polyline (k, 2), from hover to hover: each segment at its level-flight speed, slowing to
    rest at the ends and to a turn speed at each corner (the slower neighbour's speed times
    (1 + cos turn) / 2, at least a fifth of it), at ``acceleration`` (m/s^2)."""
    points = np.asarray(points, dtype=float)
    steps = np.diff(points, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    keep = lengths > 1e-9
    if not np.any(keep):
        return np.zeros(2), np.zeros(2)
    steps, lengths = steps[keep], lengths[keep]
    vertices = np.concatenate([points[:1], points[:1] + np.cumsum(steps, axis=0)])
    speeds = segment_speeds(vertices, v_low, v_high, cruise)
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    arc = np.linspace(0.0, ends[-1], samples)
    middle = 0.5 * (arc[1:] + arc[:-1])  # the speed is evaluated mid-cell: never zero there
    segment = np.clip(np.searchsorted(ends, middle, side="right") - 1, 0, len(lengths) - 1)
    speed = speeds[segment]
    directions = steps / lengths[:, None]
    caps = [(0.0, 0.0), (ends[-1], 0.0)]
    for i in range(1, len(lengths)):
        turn = float(np.clip(directions[i - 1] @ directions[i], -1.0, 1.0))
        caps.append((ends[i], min(speeds[i - 1], speeds[i]) * max(0.2, 0.5 * (1.0 + turn))))
    a = max(acceleration, 1e-6)
    for where, cap in caps:
        speed = np.minimum(speed, np.sqrt(cap**2 + 2 * a * np.abs(middle - where)))
    times = np.concatenate([[0.0], np.cumsum(np.diff(arc) / speed)])
    return arc, times


def estimate_duration(
    points: np.ndarray, v_low: np.ndarray, v_high: np.ndarray, cruise: float, acceleration: float
) -> float:
    """Seconds to fly the polyline (k, 2) from hover to hover (see :func:`speed_profile`)."""
    if len(points) < 2:
        return 0.0
    return float(speed_profile(points, v_low, v_high, cruise, acceleration)[1][-1])


def choose_knots(duration: float, interval: float, low: int, high: int) -> int:
    """A knot per ``interval`` seconds of ``duration``, within [low, high]."""
    return int(min(max(math.ceil(duration / interval), low), high))


def time_cap(duration: float, scenario_cap: float | None) -> float:
    """Upper bound on the final time: the scenario's ``max_time`` when it gives one, else three
    times the estimate (and at least 20 s more than it): room for the optimiser to slow down
    where the estimate was optimistic, without an open-ended horizon."""
    if scenario_cap is not None:
        return float(scenario_cap)
    return float(max(3.0 * duration, duration + 20.0))


__all__ = ["choose_knots", "estimate_duration", "segment_speeds", "speed_profile", "time_cap"]
