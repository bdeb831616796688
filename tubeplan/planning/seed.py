"""OMPL seed paths for the position in the plane, with obstacles inflated by the tube.

OMPL objects live only inside :func:`_ompl_path` and the validity checker closes over plain
shapely data (docs/design.md section 7: nanobind reports leaks otherwise).

:func:`seed_paths` returns several seeds of different homotopy (they pass the obstacles on
different sides), shortest first: when the optimiser fails along one route, the next attempt
tries another route instead of the same one again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import nearest_points

from tubeplan.planning.freespace import part_of
from tubeplan.planning.grid_seed import grid_seed_path


@dataclass(frozen=True)
class SeedPath:
    """A collision-free polyline (k, 2), or None with a reason."""

    points: np.ndarray | None
    reason: str = ""
    proven_infeasible: bool = False
    """True when no path can exist (not merely none found in the time budget)."""
    planner: str = ""
    seed: int = 0

    @property
    def length(self) -> float:
        if self.points is None:
            return float("inf")
        return float(np.sum(np.linalg.norm(np.diff(self.points, axis=0), axis=1)))


PLANNERS = ("RRTConnect", "RRTstar", "PRM", "BITstar", "KPIECE1")
_PLANNERS = set(PLANNERS)

CHECK_RESOLUTION = 0.05
"""OMPL's motion validity checks are this far apart (m)."""


def _ompl_path(
    start, goal, region: Polygon, planner: str, time_limit: float, seed: int
) -> tuple[np.ndarray | None, str]:
    """One OMPL search in ``region`` (start and goal inside it); the simplified path, or the
    unsimplified one when the simplification cuts a corner of the region, or None and why."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL treats seed 0 as "unseeded"
    shapely.prepare(region)
    min_x, min_z, max_x, max_z = region.bounds
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, min_x)
    bounds.setHigh(0, max_x)
    bounds.setLow(1, min_z)
    bounds.setHigh(1, max_z)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda state: bool(shapely.contains_xy(region, state[0], state[1])))
    extent = max(max_x - min_x, max_z - min_z)
    # the resolution is a fraction of the space's extent: CHECK_RESOLUTION metres
    setup.getSpaceInformation().setStateValidityCheckingResolution(min(0.05, CHECK_RESOLUTION / max(extent, 1e-9)))
    start_state = space.allocState()
    start_state[0], start_state[1] = start
    goal_state = space.allocState()
    goal_state[0], goal_state[1] = goal
    setup.setStartAndGoalStates(start_state, goal_state)
    setup.setPlanner(getattr(og, planner)(setup.getSpaceInformation()))
    solved = setup.solve(float(time_limit))
    if not solved or not setup.haveExactSolutionPath():
        return None, (
            f"OMPL {planner} found no path to the goal in {time_limit:g} s (the inflated obstacles may block it)"
        )

    def points_of(path) -> np.ndarray:
        return np.array([[path.getState(i)[0], path.getState(i)[1]] for i in range(path.getStateCount())])

    raw = points_of(setup.getSolutionPath())
    setup.simplifySolution()
    simplified = points_of(setup.getSolutionPath())
    tolerant = region.buffer(1e-9)
    for candidate in (simplified, raw):
        if tolerant.contains(LineString(candidate)):
            return candidate, ""
    return None, "OMPL's path leaves the free space between its validity checks"


def seed_path(
    start: tuple[float, float],
    goal: tuple[float, float],
    free_space: Polygon,
    planner: str = "RRTConnect",
    time_limit: float = 0.5,
    seed: int = 0,
) -> SeedPath:
    """Plan in ``free_space`` (the workspace minus the inflated obstacles, already shrunk);
    start and goal in different connected parts (or outside it) is a proof that none exists."""
    if planner not in _PLANNERS:
        raise ValueError(f"unknown OMPL planner {planner!r}; known: {', '.join(sorted(_PLANNERS))}")
    if free_space.is_empty:
        return SeedPath(
            None, "no free space is left once the obstacles are inflated by the tube", proven_infeasible=True
        )
    for name, point in (("start", start), ("goal", goal)):
        if not shapely.contains_xy(free_space, *point):
            return SeedPath(
                None,
                f"the {name}'s tube does not fit: it lies outside the free space once the "
                "obstacles and the workspace edges are inflated by the tube",
                proven_infeasible=True,
            )
    # An exact answer before any search: start and goal in different connected parts of the
    # free space means no path exists at all.
    parts = list(getattr(free_space, "geoms", [free_space]))
    start_part = next(i for i, part in enumerate(parts) if shapely.contains_xy(part, *start))
    if not shapely.contains_xy(parts[start_part], *goal):
        return SeedPath(
            None,
            "the inflated obstacles separate the start from the goal: no path exists for this tube size",
            proven_infeasible=True,
        )
    points, reason = _ompl_path(start, goal, parts[start_part], planner, time_limit, seed)
    return SeedPath(points, reason, planner=planner, seed=seed)


def _entry(region: Polygon, point) -> tuple[float, float] | None:
    """``point`` if it lies in ``region``, else the nearest point a little inside the part of
    ``region`` it touches (the fixed end points may sit in the clearance-margin band)."""
    if shapely.contains_xy(region, *point):
        return tuple(point)
    inner = region.buffer(-1e-3)
    if inner.is_empty:
        return None
    near = nearest_points(inner, Point(point))[0]
    return (near.x, near.y)


def winding_numbers(loop: np.ndarray, points: np.ndarray) -> np.ndarray:
    """How often the closed polyline ``loop`` (k, 2) winds around each of ``points`` (p, 2)."""
    closed = np.concatenate([loop, loop[:1]])
    relative = closed[None, :, :] - points[:, None, :]
    angles = np.arctan2(relative[..., 1], relative[..., 0])
    turns = np.diff(angles, axis=1)
    turns = (turns + np.pi) % (2 * np.pi) - np.pi
    return np.rint(turns.sum(axis=1) / (2 * np.pi)).astype(int)


def same_homotopy(first: np.ndarray, second: np.ndarray, holes: np.ndarray) -> bool:
    """Whether two paths with the same ends pass every obstacle on the same side: the loop of
    one and the other reversed winds around no obstacle (``holes``: a point inside each)."""
    if len(holes) == 0:
        return True
    loop = np.concatenate([first, second[::-1]])
    return bool(np.all(winding_numbers(loop, holes) == 0))


def obstacle_points(free_space: Polygon) -> np.ndarray:
    """A point inside each hole of the free space (an obstacle, or a cluster of touching ones,
    away from the workspace edge), (p, 2)."""
    points = []
    for part in getattr(free_space, "geoms", [free_space]):
        for ring in part.interiors:
            hole = Polygon(ring)
            if hole.area > 1e-12:
                point = hole.representative_point()
                points.append((point.x, point.y))
    return np.array(points, dtype=float).reshape(-1, 2)


def seed_paths(
    start: tuple[float, float],
    goal: tuple[float, float],
    region: Polygon,
    planners: tuple[str, ...] = ("RRTConnect",),
    time_limit: float = 0.5,
    seed: int = 0,
    count: int = 3,
) -> list[SeedPath]:
    """Up to ``count`` seed paths in ``region`` (start and goal connected in it), one per
    homotopy class, shortest first.  OMPL runs ``count`` times (seeds ``seed``, ``seed + 1``, ...,
    cycling through ``planners``); a route found twice keeps its shorter path.  Start or goal in
    the region's margin band are joined to it by a straight piece.  An empty list means OMPL found
    nothing in its time; each run's failure reason is in the returned path's ``reason`` then."""
    for planner in planners:
        if planner not in _PLANNERS:
            raise ValueError(f"unknown OMPL planner {planner!r}; known: {', '.join(sorted(_PLANNERS))}")
    entry, exit_ = _entry(region, start), _entry(region, goal)
    if entry is None or exit_ is None:
        return [SeedPath(None, "the start or the goal has no free space within reach", proven_infeasible=False)]
    parts = list(getattr(region, "geoms", [region]))
    index = part_of(region, entry)
    part = parts[index] if index is not None else region
    holes = obstacle_points(part)
    found: list[SeedPath] = []
    failures: list[SeedPath] = []
    for run in range(count):
        planner = planners[run % len(planners)]
        points, reason = _ompl_path(entry, exit_, part, planner, time_limit, seed + run)
        if points is None:
            failures.append(SeedPath(None, reason, planner=planner, seed=seed + run))
            continue
        if tuple(points[0]) != tuple(start):
            points = np.concatenate([[start], points])
        if tuple(points[-1]) != tuple(goal):
            points = np.concatenate([points, [goal]])
        path = SeedPath(points, planner=planner, seed=seed + run)
        # every path in ``found`` has points (failures go to ``failures``)
        twin = next(
            (
                i
                for i, other in enumerate(found)
                if other.points is not None and same_homotopy(points, other.points, holes)
            ),
            None,
        )
        if twin is None:
            found.append(path)
        elif path.length < found[twin].length:
            found[twin] = path
    return sorted(found, key=lambda p: p.length) if found else failures[:1]


def grid_route(start, goal, region: Polygon, resolution: float) -> SeedPath:
    """The grid search's route (:mod:`tubeplan.planning.grid_seed`) in the part of ``region``
    that holds the ends; ends in the margin band join it by a straight piece, as OMPL's do."""
    entry, exit_ = _entry(region, start), _entry(region, goal)
    if entry is None or exit_ is None:
        return SeedPath(None, "the start or the goal has no free space within reach", planner="grid")
    parts = list(getattr(region, "geoms", [region]))
    index = part_of(region, entry)
    points, reason = grid_seed_path(entry, exit_, parts[index] if index is not None else region, resolution)
    if points is None:
        return SeedPath(None, reason, planner="grid")
    if tuple(points[0]) != tuple(start):
        points = np.concatenate([[start], points])
    if tuple(points[-1]) != tuple(goal):
        points = np.concatenate([points, [goal]])
    return SeedPath(points, planner="grid")


def resample(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length along a polyline (k, 2) -> (count, 2)."""
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    targets = np.linspace(0.0, lengths[-1], count)
    return np.stack([np.interp(targets, lengths, points[:, i]) for i in range(2)], axis=1)


__all__ = [
    "PLANNERS",
    "SeedPath",
    "grid_route",
    "obstacle_points",
    "resample",
    "same_homotopy",
    "seed_path",
    "seed_paths",
    "winding_numbers",
]
