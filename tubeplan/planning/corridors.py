"""Safe flight corridors: one obstacle-free convex polygon around each segment of a seed path.

On a real map a route passes hundreds of walls; imposing each nearby wall at each point (a
distance constraint with dual multipliers per polygon) makes the NLP grow with walls times
points.  A corridor (Liu et al. 2017, "Planning dynamically feasible trajectories for
quadrotors using safe flight corridors") replaces them: the polygon {p : A p <= b} around a
segment holds no obstacle, so a point assigned to it keeps a clearance r from every obstacle by
the few *linear* rows A p <= b - r.  Two corridors of consecutive segments share the segment's
end point, so a trajectory can pass from one to the next.

Construction, per segment (greedy separating half-planes):

1. the candidate obstacles are those meeting a box around the segment (``reach`` beyond it);
2. the nearest remaining candidate gives a face: the line through its point nearest to the
   segment, normal to the line joining the two nearest points.  For convex sets that line
   separates them (the projection theorem), so the whole obstacle lies beyond the face;
3. candidates lying entirely beyond that face are dropped; repeat until none is left;
4. the box itself closes the polygon.

Every candidate obstacle lies beyond one of the faces and every other obstacle outside the
box, so the polygon is obstacle free by construction, for any convex obstacles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box
from shapely.ops import nearest_points

BOX_FACE = -1
"""The obstacle index of a face of the bounding box (not made by an obstacle)."""


class CorridorError(ValueError):
    """A corridor cannot be built: the segment touches an obstacle."""


@dataclass(frozen=True)
class Corridor:
    """The convex region {p : normals p <= offsets} around one seed segment."""

    normals: np.ndarray
    """(k, 2) unit outward normals of the faces."""
    offsets: np.ndarray
    """(k,) face offsets."""
    obstacles: np.ndarray
    """(k,) the obstacle index each face separates, BOX_FACE for the bounding box's faces."""
    segment: np.ndarray
    """(2, 2) the seed segment it was built around."""

    def slack(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point (p, 2) inside the nearest face (negative outside), (p,)."""
        return np.min(self.offsets[None, :] - np.asarray(points, dtype=float) @ self.normals.T, axis=1)

    def polygon(self, shrink: float = 0.0) -> Polygon:
        """The region with every obstacle face moved ``shrink`` inwards, as a shapely polygon (for
        figures and checks)."""
        offsets = self.offsets - np.where(self.obstacles != BOX_FACE, shrink, 0.0)
        boxed = self.obstacles == BOX_FACE
        # the box faces are axis-aligned: start from that box and cut with the obstacle faces
        xs = [offsets[i] * self.normals[i, 0] for i in np.flatnonzero(boxed) if abs(self.normals[i, 0]) > 0.5]
        zs = [offsets[i] * self.normals[i, 1] for i in np.flatnonzero(boxed) if abs(self.normals[i, 1]) > 0.5]
        region: Polygon = box(min(xs), min(zs), max(xs), max(zs))
        far = 4.0 * max(max(xs) - min(xs), max(zs) - min(zs), 1.0)
        for normal, offset in zip(self.normals[~boxed], offsets[~boxed]):
            tangent = np.array([-normal[1], normal[0]])
            base = normal * offset
            half = Polygon(
                [
                    base + far * tangent,
                    base - far * tangent,
                    base - far * tangent - far * normal,
                    base + far * tangent - far * normal,
                ]
            )
            region = region.intersection(half)
            if region.is_empty:
                return Polygon()
        return region


def safe_corridors(
    path: np.ndarray, obstacles: Sequence[Polygon], bounds: tuple[float, float, float, float], reach: float
) -> list[Corridor]:
    """A corridor around each segment of ``path`` (k, 2) among the convex ``obstacles``, within
    ``bounds`` (xmin, zmin, xmax, zmax) and ``reach`` of the segment; raises CorridorError when
    a segment touches an obstacle."""
    path = np.asarray(path, dtype=float)
    geometries = np.asarray(list(obstacles), dtype=object)
    tree = shapely.STRtree(geometries) if len(geometries) else None
    vertices = [np.asarray(g.exterior.coords)[:-1] for g in geometries]
    corridors = []
    for a, b in zip(path[:-1], path[1:]):
        segment = LineString([a, b])
        low = np.maximum(np.minimum(a, b) - reach, [bounds[0], bounds[1]])
        high = np.minimum(np.maximum(a, b) + reach, [bounds[2], bounds[3]])
        normals = [np.array([-1.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, -1.0]), np.array([0.0, 1.0])]
        offsets = [-low[0], high[0], -low[1], high[1]]
        owners = [BOX_FACE] * 4
        if tree is not None:
            candidates = tree.query(box(low[0], low[1], high[0], high[1]))
            distances = shapely.distance(geometries[candidates], segment)
            alive = {int(i): float(d) for i, d in zip(candidates, distances)}
            while alive:
                index = min(alive, key=lambda i: (alive[i], i))
                distance = alive.pop(index)
                if distance <= 1e-9:
                    raise CorridorError(
                        f"the seed segment from {a.round(3).tolist()} to {b.round(3).tolist()} touches obstacle {index}"
                    )
                on_segment, on_obstacle = nearest_points(segment, geometries[index])
                normal = (np.array(on_obstacle.coords[0]) - np.array(on_segment.coords[0])) / distance
                offset = float(normal @ np.array(on_obstacle.coords[0]))
                normals.append(normal)
                offsets.append(offset)
                owners.append(index)
                for other in [i for i in alive if np.min(vertices[i] @ normal) >= offset - 1e-9]:
                    del alive[other]
        corridors.append(Corridor(np.array(normals), np.array(offsets), np.array(owners, dtype=int), np.array([a, b])))
    return corridors


def corridor_pairs(knot_segment: np.ndarray, substeps: int, last: int) -> np.ndarray:
    """(point, corridor) pairs (P, 2) for the constrained points of a plan (knots 1..N, then the
    inner substeps of each interval) from each knot's seed segment ``knot_segment`` (N,).

    A chord between two points of one convex corridor stays in it, so every interval must have
    a corridor holding both its ends: where the segment changes from a to b between knots k and
    k + 1, knot k keeps inside corridors a and a + 1 (their intersection, around the seed's
    corner) and, when b > a + 1, knot k + 1 inside b - 1 and b.  An interval's inner substeps keep
    inside a corridor both its ends share.  The start (knot 0) sits in corridor 0."""
    segment = np.clip(np.asarray(knot_segment, dtype=int), 0, last)
    knots = len(segment)
    sets: list[set[int]] = [{int(c)} for c in segment]
    before = np.concatenate([[0], segment])  # the segment at knots 0..N
    for k in range(knots):  # interval k joins knot k (index k - 1 here) and knot k + 1
        a, b = int(before[k]), int(before[k + 1])
        if b > a and k > 0:
            sets[k - 1].add(min(a + 1, last))
            if b > a + 1:
                sets[k].add(b - 1)
    pairs = [(point, corridor) for point, members in enumerate(sets) for corridor in sorted(members)]
    start_set = {0}
    for k in range(knots):
        left = start_set if k == 0 else sets[k - 1]
        shared = left & sets[k] or sets[k]
        for j in range(substeps - 1):
            point = knots + k * (substeps - 1) + j
            pairs += [(point, corridor) for corridor in sorted(shared)]
    return np.array(pairs, dtype=int).reshape(-1, 2)


__all__ = ["BOX_FACE", "Corridor", "CorridorError", "corridor_pairs", "safe_corridors"]
