"""Obstacles from maps: occupancy grids to boxes, general polygons to convex pieces.

The planner's obstacles are convex (circles, boxes, convex polygons).  A map gives either an
occupancy grid (a ROS ``map_server`` image) or polygons that may be non-convex and have holes
(GeoJSON).  Both become a small exact cover of convex pieces here; reading the files is the
edge's job (:mod:`tubeplan.maps`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon


@dataclass(frozen=True)
class GridFrame:
    """Where an occupancy grid lies in the plane (the ROS ``map_server`` convention)."""

    resolution: float
    """Cell side (m)."""
    origin: tuple[float, float, float]
    """(x, y, yaw) of the lower-left corner of the lower-left cell; the grid turns by yaw about it."""


def occupied_runs(occupied: np.ndarray) -> list[tuple[int, int, int, int]]:
    """An exact cover of the True cells of ``occupied`` (rows, cols; row 0 at the bottom) by
    disjoint rectangles of cells, (row_low, row_high, col_low, col_high), ends exclusive.

    Each row's runs of occupied cells are found at once (numpy), and a run continues the
    rectangle above it while the next row has a run with the same ends: a wall of a grid map is
    one rectangle, a junction of walls a few."""
    occupied = np.asarray(occupied, dtype=bool)
    rows, cols = occupied.shape
    padded = np.zeros((rows, cols + 2), dtype=np.int8)
    padded[:, 1:-1] = occupied
    steps = np.diff(padded, axis=1)
    rectangles: list[tuple[int, int, int, int]] = []
    growing: dict[tuple[int, int], int] = {}  # (col_low, col_high) -> the row it started at
    for row in range(rows + 1):
        if row < rows:
            starts = np.flatnonzero(steps[row] == 1)
            ends = np.flatnonzero(steps[row] == -1)
            runs = set(zip(starts.tolist(), ends.tolist()))
        else:
            runs = set()
        for key in [key for key in growing if key not in runs]:
            rectangles.append((growing.pop(key), row, key[0], key[1]))
        for key in runs:
            growing.setdefault(key, row)
    return sorted(rectangles)


def grid_obstacles(occupied: np.ndarray, frame: GridFrame) -> list[dict]:
    """The occupied cells (rows, cols; row 0 at the bottom) as scenario obstacles: boxes when
    the grid is not turned (yaw 0), else convex quadrilaterals."""
    x0, y0, yaw = frame.origin
    r = frame.resolution
    c, s = np.cos(yaw), np.sin(yaw)
    out = []
    for row_low, row_high, col_low, col_high in occupied_runs(occupied):
        corners = np.array(
            [[col_low, row_low], [col_high, row_low], [col_high, row_high], [col_low, row_high]], dtype=float
        )
        corners *= r
        if yaw == 0.0:
            out.append(
                {
                    "type": "box",
                    "min": [_round(x0 + corners[0, 0]), _round(y0 + corners[0, 1])],
                    "max": [_round(x0 + corners[2, 0]), _round(y0 + corners[2, 1])],
                }
            )
        else:
            turned = corners @ np.array([[c, s], [-s, c]]) + np.array([x0, y0])
            out.append({"type": "polygon", "vertices": [[_round(x), _round(y)] for x, y in turned]})
    return out


def _round(value: float) -> float:
    return round(float(value), 6)


def is_convex(polygon: Polygon, tolerance: float = 1e-9) -> bool:
    """A valid polygon without holes whose area equals its convex hull's."""
    return (
        polygon.is_valid
        and not polygon.interiors
        and abs(polygon.convex_hull.area - polygon.area) <= tolerance * max(1.0, polygon.area)
    )


def convex_pieces(geometry: Polygon | MultiPolygon) -> list[Polygon]:
    """An exact cover of a polygon (holes and non-convex outlines allowed) by convex pieces:
    a constrained Delaunay triangulation (shapely), then neighbouring pieces merged while their
    union stays convex (a greedy Hertel-Mehlhorn pass), so a box with a notch is a few pieces,
    not dozens of triangles."""
    parts = list(getattr(geometry, "geoms", [geometry]))
    out: list[Polygon] = []
    for part in parts:
        part = shapely.make_valid(shapely.normalize(part)) if not part.is_valid else part
        for piece in getattr(part, "geoms", [part]):
            if not isinstance(piece, Polygon) or piece.area <= 1e-12:
                continue
            if is_convex(piece):
                out.append(shapely.geometry.polygon.orient(piece, 1.0))
                continue
            triangles = [t for t in shapely.constrained_delaunay_triangles(piece).geoms if t.area > 1e-12]
            out.extend(_merge_convex(triangles))
    return out


def _merge_convex(pieces: list[Polygon]) -> list[Polygon]:
    """Merge pieces that share an edge while the union is convex, largest unions first."""
    pieces = list(pieces)
    merged = True
    while merged and len(pieces) > 1:
        merged = False
        tree = shapely.STRtree(pieces)
        for i, piece in enumerate(pieces):
            for j in tree.query(piece, predicate="touches"):
                j = int(j)
                if j == i:
                    continue
                shared = piece.intersection(pieces[j])
                if shared.length <= 1e-9:  # a corner only
                    continue
                union = shapely.union(piece, pieces[j])
                if isinstance(union, Polygon) and is_convex(shapely.simplify(union, 0)):
                    keep = [p for k, p in enumerate(pieces) if k not in (i, j)]
                    pieces = keep + [shapely.simplify(union, 0)]
                    merged = True
                    break
            if merged:
                break
    return [shapely.geometry.polygon.orient(p, 1.0) for p in pieces]


def polygon_obstacles(geometries: Iterable[Polygon | MultiPolygon]) -> list[dict]:
    """Scenario obstacles (convex polygons, boxes where a piece is an axis-aligned rectangle)
    covering ``geometries`` exactly."""
    out: list[dict] = []
    for geometry in geometries:
        for piece in convex_pieces(geometry):
            coords = np.asarray(piece.exterior.coords)[:-1]
            minx, miny, maxx, maxy = piece.bounds
            if len(coords) == 4 and abs(piece.area - (maxx - minx) * (maxy - miny)) <= 1e-9 * max(1.0, piece.area):
                out.append({"type": "box", "min": [_round(minx), _round(miny)], "max": [_round(maxx), _round(maxy)]})
            else:
                out.append({"type": "polygon", "vertices": [[_round(x), _round(y)] for x, y in coords]})
    return out


__all__ = ["GridFrame", "convex_pieces", "grid_obstacles", "is_convex", "occupied_runs", "polygon_obstacles"]
