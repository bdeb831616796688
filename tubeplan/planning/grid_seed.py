"""A deterministic seed path for large maps: the shortest path on a raster of the free space.

OMPL's sampling planners thread a small scene in milliseconds, but a 90 m maze with 4 m
corridors needs many samples in long narrow passages (and a Python validity callback per
check).  On a map the free space is better searched exhaustively: a raster of it at
``resolution``, Dijkstra over its 8-connected cells (scipy), preferring cells with room (the
distance transform, scipy.ndimage) so that the route keeps off the walls, then shortcut to a
polyline whose every segment lies inside the free space.  The same map and settings give the
same path on every machine.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Polygon

CUSHIONS = (1.0, 0.5, 0.25, 0.1, 0.0)
"""Room (m) the route keeps from the free space's edge, the largest that still joins the ends."""


def _cell_of(point, origin: np.ndarray, resolution: float, shape: tuple[int, int]) -> tuple[int, int]:
    index = np.floor((np.asarray(point, dtype=float) - origin) / resolution).astype(int)
    return int(np.clip(index[0], 0, shape[0] - 1)), int(np.clip(index[1], 0, shape[1] - 1))


def _graph(allowed: np.ndarray, room: np.ndarray, resolution: float):
    """Sparse 8-connected graph of the allowed cells; a step costs its length times a penalty
    that falls with the room at its cells (1 + 1 / (1 + room / resolution))."""
    nx, nz = allowed.shape
    ids = np.arange(nx * nz).reshape(nx, nz)
    penalty = 1.0 + 1.0 / (1.0 + room / resolution)
    rows, cols, weights = [], [], []
    for dx, dz in ((1, 0), (0, 1), (1, 1), (1, -1)):
        j0, j1 = max(0, -dz), nz - max(0, dz)

        def here(
            array: np.ndarray, shift_x: int = 0, shift_z: int = 0, dx: int = dx, j0: int = j0, j1: int = j1
        ) -> np.ndarray:
            return array[shift_x : nx - dx + shift_x, j0 + shift_z : j1 + shift_z]

        ok = here(allowed) & here(allowed, dx, dz)
        if dx and dz:  # a diagonal step needs both cells beside it free (no corner cutting)
            ok &= here(allowed, dx, 0) & here(allowed, 0, dz)
        length = resolution * (np.sqrt(2.0) if dx and dz else 1.0)
        rows.append(here(ids)[ok])
        cols.append(here(ids, dx, dz)[ok])
        weights.append(length * 0.5 * (here(penalty)[ok] + here(penalty, dx, dz)[ok]))
    row, col, weight = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    size = nx * nz
    return coo_matrix((weight, (row, col)), shape=(size, size)).tocsr()


def shortcut(points: np.ndarray, region: Polygon) -> np.ndarray:
    """Drop the vertices of a polyline (k, 2) whose neighbours see each other inside ``region``:
    from each kept vertex, jump to the furthest vertex in a row of visible ones."""
    shapely.prepare(region)
    kept = [0]
    i = 0
    while i < len(points) - 1:
        j = i + 1
        while j + 1 < len(points) and region.contains(LineString([points[i], points[j + 1]])):
            j += 1
        kept.append(j)
        i = j
    return points[kept]


def grid_seed_path(start, goal, region: Polygon, resolution: float) -> tuple[np.ndarray | None, str]:
    """A polyline from ``start`` to ``goal`` inside ``region`` (both ends inside it), or None and
    why; searched on a raster of ``region`` at ``resolution`` (m), keeping the largest room of
    CUSHIONS from the walls that still joins the ends."""
    min_x, min_z, max_x, max_z = region.bounds
    shape = (max(1, int(np.ceil((max_x - min_x) / resolution))), max(1, int(np.ceil((max_z - min_z) / resolution))))
    xs = min_x + (np.arange(shape[0]) + 0.5) * resolution
    zs = min_z + (np.arange(shape[1]) + 0.5) * resolution
    grid_x, grid_z = np.meshgrid(xs, zs, indexing="ij")
    shapely.prepare(region)
    free = shapely.contains_xy(region, grid_x, grid_z)
    room = ndimage.distance_transform_edt(free) * resolution - 0.5 * resolution
    ends = np.array([start, goal], dtype=float)
    for cushion in CUSHIONS:
        allowed = free & (room >= cushion)
        if not np.any(allowed):
            continue
        # each end joins the nearest allowed cell it sees in a straight line
        cells = np.argwhere(allowed)
        centres = np.stack([xs[cells[:, 0]], zs[cells[:, 1]]], axis=1)
        chosen = []
        for end in ends:
            order = np.argsort(np.sum((centres - end) ** 2, axis=1))[:16]
            visible = [
                int(k) for k in order if region.contains(LineString([end, centres[k]])) or np.allclose(end, centres[k])
            ]
            if not visible:
                break
            chosen.append(tuple(cells[visible[0]]))
        if len(chosen) < 2:
            continue
        labels, _ = ndimage.label(allowed, structure=np.ones((3, 3)))
        if labels[chosen[0]] != labels[chosen[1]]:
            continue
        allowed &= labels == labels[chosen[0]]
        graph = _graph(allowed, np.where(allowed, room, 0.0), resolution)
        source = chosen[0][0] * shape[1] + chosen[0][1]
        target = chosen[1][0] * shape[1] + chosen[1][1]
        distance, predecessors = dijkstra(graph, directed=False, indices=source, return_predecessors=True)
        if not np.isfinite(distance[target]):
            continue
        walk = [target]
        while walk[-1] != source:
            walk.append(int(predecessors[walk[-1]]))
        index = np.array(walk[::-1])
        points = np.concatenate([ends[:1], np.stack([xs[index // shape[1]], zs[index % shape[1]]], axis=1), ends[1:]])
        if not region.buffer(1e-9).contains(LineString(points)):
            continue
        # the raster measures room from cell centres: the polygon keeps a cell and a half less
        slack = cushion - 1.5 * resolution
        within = region.buffer(-slack) if slack > 0 else region
        ends_room = region.intersection(
            shapely.union_all(shapely.buffer(shapely.points(ends), cushion + 2 * resolution))
        )
        return shortcut(points, shapely.union_all([within, ends_room]).buffer(1e-9)), ""
    return None, f"no route on a {resolution:g} m raster of the free space joins the start and the goal"


__all__ = ["grid_seed_path", "shortcut"]
