"""Scenario generator with controlled difficulty; returns plain data that validates as a Scenario.

Kinds:
- ``gap``: a wall across the workspace with one opening; difficulty = the gap width.
- ``forest``: random circles between start and goal; difficulty = the number of trees.
- ``corridor``: a corridor of two walls with a bend; difficulty = the corridor width.
- ``slalom``: three walls across the field, hanging from the top and standing on the bottom in
  turn, so the path weaves up and down; difficulty = the height of each wall's opening.
- ``window``: a horizontal slab across the field with one opening (a window) that the vehicle
  climbs through from below; difficulty = the window width.

The knot count is left to the planner (chosen by the estimated duration).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point

from tubeplan.planning.scenario import parse_scenario

KINDS = ("gap", "forest", "corridor", "slalom", "window")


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


def generate(
    kind: str, count: int, seed: int, low: float | None = None, high: float | None = None, sigma: float = 1.0
) -> list[dict]:
    """``count`` scenarios of ``kind`` with the difficulty spread evenly over [low, high]
    (defaults: gap width 0.6..3.0 m, 4..30 trees, corridor width 0.8..3.0 m, slalom opening
    1.5..4.0 m, window width 1.0..3.0 m) and the disturbance bound ``sigma``."""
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
    }[kind]
    low = defaults[0] if low is None else low
    high = defaults[1] if high is None else high
    if not low <= high:
        raise ValueError(f"difficulty range [{low}, {high}] is empty")
    rng = np.random.default_rng(seed)
    levels = np.linspace(low, high, count)
    # forest takes an integer tree count; the others a float width/opening
    builders: dict[str, Callable[[int, float, np.random.Generator], dict[str, Any]]] = {
        "gap": gap_scenario,
        "corridor": corridor_scenario,
        "slalom": slalom_scenario,
        "window": window_scenario,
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
