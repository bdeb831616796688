"""Scenario generator with controlled difficulty; returns plain data that validates as a Scenario.

Kinds:
- ``gap``: a wall across the workspace with one opening; difficulty = the gap width.
- ``forest``: random circles between start and goal; difficulty = the number of trees.
- ``corridor``: a corridor of two walls with a bend; difficulty = the corridor width.
- ``slalom``: three walls across the field, hanging from the top and standing on the bottom in
  turn, so the path weaves up and down; difficulty = the height of each wall's opening.
- ``window``: a horizontal slab across the field with one opening (a window) that the vehicle
  climbs through from below; difficulty = the window width.
- ``maze``: a square grid maze (a random spanning tree of the cells, with a share of extra
  openings so that routes have alternatives), its walls merged into long boxes, the start in a
  corner cell and the goal in the cell furthest from it along the maze; difficulty = the corridor
  width.  Size, wall thickness and the share of extra openings are parameters (:class:`MazeShape`).

The knot count is left to the planner (chosen by the estimated duration).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point

from tubeplan.scenario import parse_scenario

KINDS = ("gap", "forest", "corridor", "slalom", "window", "maze")


def _common(name: str, kind: str, difficulty: float, seed: int) -> dict[str, Any]:
    return {
        "name": name,
        "start": {"position": [0.0, 0.0]},
        "vehicle_radius": 0.05,
        "sigma": 1.0,
        "planner": {"seed": seed},
        "closed_loop": {"runs": 3, "seed": seed},
        "expect": "unknown",
        "generator": {"kind": kind, "difficulty": float(difficulty), "seed": seed},
    }


def gap_scenario(index: int, width: float, rng: np.random.Generator) -> dict[str, Any]:
    centre = float(rng.uniform(-1.5, 1.5))
    data = _common(f"gap_{index:04d}", "gap", width, int(rng.integers(1 << 30)))
    data.update(
        {
            "workspace": {"x": [-1.0, 11.0], "z": [-4.0, 4.0]},
            "goal": {"position": [10.0, float(rng.uniform(-1.0, 1.0))], "tolerance": 0.1},
            "obstacles": [
                {"type": "box", "min": [4.6, -4.0], "max": [5.4, round(centre - width / 2, 6)]},
                {"type": "box", "min": [4.6, round(centre + width / 2, 6)], "max": [5.4, 4.0]},
            ],
        }
    )
    return data


def forest_scenario(index: int, trees: int, rng: np.random.Generator) -> dict[str, Any]:
    data = _common(f"forest_{index:04d}", "forest", trees, int(rng.integers(1 << 30)))
    goal = (12.0, float(rng.uniform(2.0, 6.0)))
    obstacles: list[dict[str, Any]] = []
    attempts = 0
    while len(obstacles) < trees and attempts < 100 * max(trees, 1):
        attempts += 1
        centre = (float(rng.uniform(1.5, 10.5)), float(rng.uniform(-2.5, 8.5)))
        radius = float(rng.uniform(0.3, 0.8))
        disc = Point(centre).buffer(radius)
        # keep start and goal clear; trees may touch each other (that is what makes it hard)
        if disc.distance(Point(0, 0)) < 1.5 or disc.distance(Point(goal)) < 1.5:
            continue
        obstacles.append(
            {"type": "circle", "center": [round(centre[0], 4), round(centre[1], 4)], "radius": round(radius, 4)}
        )
    data.update(
        {
            "workspace": {"x": [-1.0, 13.0], "z": [-3.0, 9.0]},
            "goal": {"position": [goal[0], round(goal[1], 4)], "tolerance": 0.1},
            "obstacles": obstacles,
        }
    )
    return data


def corridor_scenario(index: int, width: float, rng: np.random.Generator) -> dict[str, Any]:
    data = _common(f"corridor_{index:04d}", "corridor", width, int(rng.integers(1 << 30)))
    rise = float(rng.uniform(2.0, 4.0))
    # the centre line runs (0,0) -> (5,0) -> (7, rise) -> (12, rise); walls are convex polygons
    centre = shapely.geometry.LineString([(-1, 0), (5, 0), (7, rise), (13, rise)])
    free = centre.buffer(width / 2, join_style="mitre", cap_style="flat")
    bounds = shapely.geometry.box(-1.0, -3.0, 13.0, rise + 3.0)
    walls = bounds.difference(free)
    obstacles = []
    for part in getattr(walls, "geoms", [walls]):
        # split each wall into convex pieces (triangles of a constrained triangulation)
        for triangle in shapely.constrained_delaunay_triangles(part).geoms:
            coords = [[round(x, 6), round(y, 6)] for x, y in list(triangle.exterior.coords)[:-1]]
            if triangle.area > 1e-6:
                obstacles.append({"type": "polygon", "vertices": coords})
    data.update(
        {
            "workspace": {"x": [-1.0, 13.0], "z": [-3.0, round(rise + 3.0, 6)]},
            "goal": {"position": [12.0, round(rise, 6)], "tolerance": 0.1},
            "obstacles": obstacles,
        }
    )
    return data


def slalom_scenario(index: int, opening: float, rng: np.random.Generator) -> dict[str, Any]:
    data = _common(f"slalom_{index:04d}", "slalom", opening, int(rng.integers(1 << 30)))
    low, high = -3.0, 5.0
    obstacles = []
    for number, x in enumerate((4.0, 8.0, 12.0)):
        x = x + float(rng.uniform(-0.4, 0.4))
        if number % 2 == 0:  # standing on the bottom: the opening is at the top
            obstacles.append(
                {"type": "box", "min": [round(x - 0.3, 6), low], "max": [round(x + 0.3, 6), round(high - opening, 6)]}
            )
        else:  # hanging from the top: the opening is at the bottom
            obstacles.append(
                {"type": "box", "min": [round(x - 0.3, 6), round(low + opening, 6)], "max": [round(x + 0.3, 6), high]}
            )
    data.update(
        {
            "workspace": {"x": [-1.0, 17.0], "z": [low, high]},
            "goal": {"position": [16.0, round(float(rng.uniform(-1.0, 1.0)), 4)], "tolerance": 0.1},
            "obstacles": obstacles,
        }
    )
    return data


def window_scenario(index: int, width: float, rng: np.random.Generator) -> dict[str, Any]:
    data = _common(f"window_{index:04d}", "window", width, int(rng.integers(1 << 30)))
    centre = float(rng.uniform(2.0, 8.0))
    slab = (3.6, 4.4)  # the slab's bottom and top heights
    data.update(
        {
            "workspace": {"x": [-3.0, 13.0], "z": [-1.0, 9.0]},
            "goal": {"position": [round(float(rng.uniform(2.0, 8.0)), 4), 8.0], "tolerance": 0.1},
            "obstacles": [
                {"type": "box", "min": [-3.0, slab[0]], "max": [round(centre - width / 2, 6), slab[1]]},
                {"type": "box", "min": [round(centre + width / 2, 6), slab[0]], "max": [13.0, slab[1]]},
            ],
        }
    )
    return data


@dataclass(frozen=True)
class MazeShape:
    """The shape of a generated maze beside its corridor width."""

    size: float = 90.0
    """Side of the square field (m); the cell grid is as large as fits."""
    wall: float = 0.5
    """Wall thickness (m)."""
    loops: float = 0.1
    """Share of the walls a perfect maze keeps inside that are opened as well: 0 gives exactly one
    route between any two cells; more gives alternatives (other homotopy classes)."""


def maze_cells(cells: int, loops: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The walls of a ``cells`` x ``cells`` grid maze: ``east[i, j]`` between cell (i, j) and
    (i + 1, j) (cells - 1, cells), ``north[i, j]`` between (i, j) and (i, j + 1) (cells, cells - 1).
    A random depth-first spanning tree (every cell reachable), then ``loops`` of the remaining
    interior walls opened."""
    east = np.ones((cells - 1, cells), dtype=bool)
    north = np.ones((cells, cells - 1), dtype=bool)
    seen = np.zeros((cells, cells), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        i, j = stack[-1]
        options = [
            (a, b)
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))
            if 0 <= a < cells and 0 <= b < cells and not seen[a, b]
        ]
        if not options:
            stack.pop()
            continue
        a, b = options[int(rng.integers(len(options)))]
        if a != i:
            east[min(a, i), j] = False
        else:
            north[i, min(b, j)] = False
        seen[a, b] = True
        stack.append((a, b))
    standing = [("east", i, j) for i, j in zip(*np.nonzero(east))] + [
        ("north", i, j) for i, j in zip(*np.nonzero(north))
    ]
    for index in rng.permutation(len(standing))[: int(round(loops * len(standing)))]:
        kind, i, j = standing[index]
        (east if kind == "east" else north)[i, j] = False
    return east, north


def maze_distances(east: np.ndarray, north: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Steps from ``start`` to every cell through the open walls (breadth first), (cells, cells)."""
    cells = north.shape[0]
    distance = np.full((cells, cells), -1, dtype=int)
    distance[start] = 0
    queue = deque([start])
    while queue:
        i, j = queue.popleft()
        moves = []
        if i + 1 < cells and not east[i, j]:
            moves.append((i + 1, j))
        if i > 0 and not east[i - 1, j]:
            moves.append((i - 1, j))
        if j + 1 < cells and not north[i, j]:
            moves.append((i, j + 1))
        if j > 0 and not north[i, j - 1]:
            moves.append((i, j - 1))
        for cell in moves:
            if distance[cell] < 0:
                distance[cell] = distance[i, j] + 1
                queue.append(cell)
    return distance


def _runs(present: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) of each run of consecutive True entries."""
    runs, first = [], None
    for index, value in enumerate(present):
        if value and first is None:
            first = index
        if not value and first is not None:
            runs.append((first, index - 1))
            first = None
    if first is not None:
        runs.append((first, len(present) - 1))
    return runs


def maze_scenario(
    index: int, corridor: float, rng: np.random.Generator, shape: MazeShape = MazeShape()
) -> dict[str, Any]:
    """A grid maze of corridors ``corridor`` wide (module doc); its walls, outer ones included,
    are merged into one box per straight run."""
    data = _common(f"maze_{index:04d}", "maze", corridor, int(rng.integers(1 << 30)))
    pitch = corridor + shape.wall
    cells = int((shape.size - shape.wall) // pitch)
    if cells < 2:
        raise ValueError(
            f"a maze of {shape.size:g} m with {corridor:g} m corridors and {shape.wall:g} m walls "
            "has fewer than 2 cells a side"
        )
    east, north = maze_cells(cells, shape.loops, rng)
    side = cells * pitch + shape.wall

    def r(value: float) -> float:
        return round(float(value), 6)

    obstacles = []
    for line in range(cells + 1):  # vertical walls at x = line * pitch
        present = np.ones(cells, dtype=bool) if line in (0, cells) else east[line - 1]
        for first, last in _runs(present):
            obstacles.append(
                {
                    "type": "box",
                    "min": [r(line * pitch), r(first * pitch)],
                    "max": [r(line * pitch + shape.wall), r((last + 1) * pitch + shape.wall)],
                }
            )
    for line in range(cells + 1):  # horizontal walls at z = line * pitch
        present = np.ones(cells, dtype=bool) if line in (0, cells) else north[:, line - 1]
        for first, last in _runs(present):
            obstacles.append(
                {
                    "type": "box",
                    "min": [r(first * pitch), r(line * pitch)],
                    "max": [r((last + 1) * pitch + shape.wall), r(line * pitch + shape.wall)],
                }
            )
    corners = [(0, 0), (cells - 1, 0), (0, cells - 1), (cells - 1, cells - 1)]
    start = corners[int(rng.integers(4))]
    distance = maze_distances(east, north, start)
    goal = np.unravel_index(int(np.argmax(distance)), distance.shape)

    def centre(cell) -> list[float]:
        return [r(cell[0] * pitch + shape.wall + corridor / 2), r(cell[1] * pitch + shape.wall + corridor / 2)]

    data.update(
        {
            "workspace": {"x": [0.0, r(side)], "z": [0.0, r(side)]},
            "start": {"position": centre(start)},
            "goal": {"position": centre(goal), "tolerance": 0.1},
            "obstacles": obstacles,
        }
    )
    data["generator"]["parameters"] = {
        "size": shape.size,
        "wall": shape.wall,
        "loops": shape.loops,
        "cells": cells,
        "route_cells": int(distance[goal]),
    }
    return data


def generate(
    kind: str,
    count: int,
    seed: int,
    low: float | None = None,
    high: float | None = None,
    sigma: float = 1.0,
    maze: MazeShape | Sequence[MazeShape] | None = None,
) -> list[dict]:
    """``count`` scenarios of ``kind`` with the difficulty spread evenly over [low, high]
    (defaults: gap width 0.6..3.0 m, 4..30 trees, corridor width 0.8..3.0 m, slalom opening
    1.5..4.0 m, window width 1.0..3.0 m, maze corridor 3.0..5.0 m) and the disturbance bound
    ``sigma``; ``maze`` shapes the mazes (default :class:`MazeShape`; several shapes are used in
    turn, scenario by scenario)."""
    if kind not in KINDS:
        raise ValueError(f"unknown scenario kind {kind!r}; known: {', '.join(KINDS)}")
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    defaults = {
        "gap": (0.6, 3.0),
        "forest": (4, 30),
        "corridor": (0.8, 3.0),
        "slalom": (1.5, 4.0),
        "window": (1.0, 3.0),
        "maze": (3.0, 5.0),
    }[kind]
    low = defaults[0] if low is None else low
    high = defaults[1] if high is None else high
    if not low <= high:
        raise ValueError(f"difficulty range [{low}, {high}] is empty")
    shapes = [MazeShape()] if maze is None else [maze] if isinstance(maze, MazeShape) else list(maze)
    if not shapes:
        raise ValueError("no maze shape given")
    rng = np.random.default_rng(seed)
    levels = np.linspace(low, high, count)
    # forest takes an integer tree count; the others a float width/opening
    builders: dict[str, Callable[[int, float, np.random.Generator], dict[str, Any]]] = {
        "gap": gap_scenario,
        "corridor": corridor_scenario,
        "slalom": slalom_scenario,
        "window": window_scenario,
        "maze": lambda index, width, rng: maze_scenario(index, width, rng, shapes[index % len(shapes)]),
    }
    scenarios = []
    for index, level in enumerate(levels):
        if kind == "forest":
            data = forest_scenario(index, int(round(level)), rng)
        else:
            data = builders[kind](index, round(float(level), 4), rng)
        data["sigma"] = float(sigma)
        parse_scenario(data, data["name"])  # every generated file is valid
        scenarios.append(data)
    return scenarios
