"""OMPL seed path for the position in the plane, with obstacles inflated by the tube.

OMPL objects live only inside :func:`seed_path` and the validity checker closes over plain
shapely data (DESIGN.md section 7: nanobind reports leaks otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon


@dataclass(frozen=True)
class SeedPath:
    """A collision-free polyline (k, 2), or None with a reason."""

    points: np.ndarray | None
    reason: str = ""
    proven_infeasible: bool = False
    """True when no path can exist (not merely none found in the time budget)."""


_PLANNERS = {"RRTConnect", "RRTstar", "PRM", "BITstar", "KPIECE1"}


def seed_path(
    start: tuple[float, float],
    goal: tuple[float, float],
    free_space: Polygon,
    planner: str = "RRTConnect",
    time_limit: float = 0.5,
    seed: int = 0,
) -> SeedPath:
    """Plan in ``free_space`` (the workspace minus the inflated obstacles, already shrunk)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if planner not in _PLANNERS:
        raise ValueError(f"unknown OMPL planner {planner!r}; known: {', '.join(sorted(_PLANNERS))}")
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL treats seed 0 as "unseeded"
    if free_space.is_empty:
        return SeedPath(None, "no free space is left once the obstacles are inflated by the tube",
                        proven_infeasible=True)
    shapely.prepare(free_space)
    for name, point in (("start", start), ("goal", goal)):
        if not shapely.contains_xy(free_space, *point):
            return SeedPath(None, f"the {name}'s tube does not fit: it lies outside the free space once the "
                                  "obstacles and the workspace edges are inflated by the tube", proven_infeasible=True)
    # An exact answer before any search: start and goal in different connected parts of the
    # free space means no path exists at all.
    parts = list(getattr(free_space, "geoms", [free_space]))
    start_part = next(i for i, part in enumerate(parts) if shapely.contains_xy(part, *start))
    if not shapely.contains_xy(parts[start_part], *goal):
        return SeedPath(None, "the inflated obstacles separate the start from the goal: "
                              "no path exists for this tube size", proven_infeasible=True)
    min_x, min_z, max_x, max_z = free_space.bounds
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, min_x)
    bounds.setHigh(0, max_x)
    bounds.setLow(1, min_z)
    bounds.setHigh(1, max_z)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda state: bool(shapely.contains_xy(free_space, state[0], state[1])))
    extent = max(max_x - min_x, max_z - min_z)
    setup.getSpaceInformation().setStateValidityCheckingResolution(min(0.05, 0.05 / max(extent, 1e-9)))
    start_state = space.allocState()
    start_state[0], start_state[1] = start
    goal_state = space.allocState()
    goal_state[0], goal_state[1] = goal
    setup.setStartAndGoalStates(start_state, goal_state)
    setup.setPlanner(getattr(og, planner)(setup.getSpaceInformation()))
    solved = setup.solve(float(time_limit))
    if not solved or not setup.haveExactSolutionPath():
        return SeedPath(None, f"OMPL {planner} found no path to the goal in {time_limit:g} s "
                              "(the inflated obstacles may block it)")
    setup.simplifySolution()
    path = setup.getSolutionPath()
    points = np.array([[path.getState(i)[0], path.getState(i)[1]] for i in range(path.getStateCount())])
    if not free_space.buffer(1e-9).contains(LineString(points)):
        return SeedPath(None, "OMPL's simplified path leaves the free space")
    return SeedPath(points)


def resample(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length along a polyline (k, 2) -> (count, 2)."""
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    targets = np.linspace(0.0, lengths[-1], count)
    return np.stack([np.interp(targets, lengths, points[:, i]) for i in range(2)], axis=1)
