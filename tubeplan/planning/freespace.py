"""The free space of a scenario for a given tube, and what it proves before any search.

The inflated obstacles are shapely polygons whose vertices lie on the true inflated boundary
(circles and rounded corners are inscribed polygons), so the polygonal free space contains the
true one: when the polygonal free space separates start and goal, so does the true one, and
"infeasible" is a proof, not a guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import shapely
from shapely.geometry import Point, Polygon

from tubeplan.scenario import Scenario


@dataclass(frozen=True)
class FreeSpace:
    """The free space at the tube's inflation and at inflation + clearance margin.

    ``proof`` is None when start and goal connect with room for the tube and the margin, else
    the kind of proof: ``empty`` (no free space left), ``start`` or ``goal`` (that end's tube
    does not fit), ``separated`` (the inflated obstacles cut every path), ``narrow`` (every path
    passes closer than inflation + margin to an obstacle: a gap narrower than the inflated
    vehicle plus the clearance margin on both sides).
    """

    free: Polygon
    """Workspace shrunk by ``inflation`` minus the obstacles grown by it."""
    free_margin: Polygon
    """The same with ``inflation + margin``: where the planner's constrained points may lie."""
    inflation: float
    margin: float
    proof: str | None
    reason: str

    @property
    def connected(self) -> bool:
        return self.proof is None


def free_region(scenario: Scenario, inflation: float) -> Polygon:
    """Workspace shrunk by ``inflation`` minus the obstacles grown by ``inflation``."""
    inner = scenario.workspace.geometry().buffer(-inflation, join_style="mitre")
    obstacles = scenario.obstacle_union()
    if obstacles.is_empty or inner.is_empty:
        return inner
    return inner.difference(obstacles.buffer(inflation, quad_segs=32))


def part_of(region, point, reach: float = 0.0) -> int | None:
    """Index of the connected part of ``region`` that contains ``point`` (or, failing that, the
    nearest part within ``reach`` of it); None if there is none."""
    if region.is_empty:
        return None
    parts = list(getattr(region, "geoms", [region]))
    for i, part in enumerate(parts):
        if shapely.contains_xy(part, *point):
            return i
    if reach > 0:
        near = [(part.distance(Point(point)), i) for i, part in enumerate(parts)]
        near = [item for item in near if item[0] <= reach + 1e-9]
        if near:
            return min(near)[1]
    return None


def analyse_free_space(scenario: Scenario, inflation: float, margin: float) -> FreeSpace:
    """Connectivity of start and goal in the free space, at the tube and at tube + margin.

    Start and goal are checked at the bare inflation (the planner puts no margin on its fixed end
    points); the path between them at inflation + margin, because every point the optimiser
    constrains keeps that margin (it absorbs the corner cutting between the points).
    """
    free = free_region(scenario, inflation)
    free_margin = free_region(scenario, inflation + margin) if margin > 0 else free
    start, goal = scenario.start.position, scenario.goal.position

    def result(proof: str | None, reason: str) -> FreeSpace:
        return FreeSpace(free, free_margin, inflation, margin, proof, reason)

    if free.is_empty:
        return result(
            "empty",
            f"no free space is left once the obstacles and the workspace edges are inflated by "
            f"{inflation:.3g} m (tube + vehicle radius)",
        )
    for name, point in (("start", start), ("goal", goal)):
        if not shapely.contains_xy(free, *point):
            return result(
                name,
                f"the {name}'s tube does not fit: it lies outside the free space once the obstacles "
                f"and the workspace edges are inflated by {inflation:.3g} m (tube + vehicle radius)",
            )
    parts = list(getattr(free, "geoms", [free]))
    part = part_of(free, start)
    if part is None or not shapely.contains_xy(parts[part], *goal):
        return result(
            "separated",
            f"the inflated obstacles separate the start from the goal: no path exists for "
            f"this tube size (inflation {inflation:.3g} m)",
        )
    if margin > 0:
        # the end points may sit inside the margin band: they join the part they touch
        start_part = part_of(free_margin, start, reach=margin)
        goal_part = part_of(free_margin, goal, reach=margin)
        if start_part is None or start_part != goal_part:
            return result(
                "narrow",
                f"every path from start to goal passes closer than {inflation + margin:.3g} m "
                f"(tube + vehicle radius {inflation:.3g} + clearance margin {margin:.3g}) to an "
                f"obstacle or the workspace edge: a gap narrower than "
                f"{2 * (inflation + margin):.3g} m leaves no room for the tube and the margin",
            )
    return result(None, "")


__all__ = ["FreeSpace", "analyse_free_space", "free_region"]
