"""Safe corridors, the grid seed search and the maze generator: known answers."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, box

from tubeplan.planning.corridors import BOX_FACE, CorridorError, corridor_pairs, safe_corridors
from tubeplan.planning.generate import MazeShape, generate, maze_cells, maze_distances
from tubeplan.planning.grid_seed import grid_seed_path, shortcut
from tubeplan.scenario import parse_scenario


def test_corridor_holds_its_segment_and_no_obstacle():
    rng = np.random.default_rng(0)
    obstacles = [Point(rng.uniform(0, 20, 2)).buffer(rng.uniform(0.2, 1.0), quad_segs=8) for _ in range(40)]
    obstacles = [o for o in obstacles if o.distance(LineString([(1, 10), (19, 10)])) > 0.3]
    path = np.array([[1.0, 10.0], [10.0, 10.0], [19.0, 10.0]])
    corridors = safe_corridors(path, obstacles, (0.0, 0.0, 20.0, 20.0), reach=4.0)
    assert len(corridors) == 2
    union = shapely.union_all(obstacles)
    for corridor in corridors:
        assert np.all(corridor.slack(corridor.segment) >= 0.3 - 1e-9)  # the segment keeps its clearance
        region = corridor.polygon()
        assert region.intersection(union).area < 1e-9  # obstacle free by construction
        # shrunk by r, every point keeps r from every obstacle
        inner = corridor.polygon(shrink=0.25)
        samples = np.array(inner.exterior.coords)
        assert shapely.distance(union, shapely.points(samples)).min() >= 0.25 - 1e-6
        assert np.all(corridor.obstacles[:4] == BOX_FACE)


def test_a_segment_through_an_obstacle_has_no_corridor():
    with pytest.raises(CorridorError, match="touches obstacle 0"):
        safe_corridors(np.array([[0.0, 0.0], [4.0, 0.0]]), [box(1, -1, 2, 1)], (-5, -5, 5, 5), 2.0)


def test_corridor_pairs_share_a_corridor_across_every_interval():
    segment = np.array([0, 0, 1, 1, 3, 3])  # a jump of two segments between knots 4 and 5
    pairs = corridor_pairs(segment, substeps=2, last=3)
    sets = {}
    for point, corridor in pairs:
        sets.setdefault(int(point), set()).add(int(corridor))
    knots = [{0}] + [sets[k] for k in range(6)]  # knot 0 (the start) in corridor 0
    for k in range(6):
        assert knots[k] & knots[k + 1], f"interval {k} has no common corridor"
        assert sets[6 + k] <= knots[k + 1]  # inner substeps inside a shared one
    assert sets[1] == {0, 1} and sets[3] == {1, 2} and sets[4] == {2, 3}


def test_grid_seed_threads_a_wall_with_a_door():
    region = box(0, 0, 10, 6).difference(box(4.8, 0, 5.2, 4.0))  # a wall with a 2 m door at the top
    points, reason = grid_seed_path((1.0, 1.0), (9.0, 1.0), region, 0.1)
    assert points is not None, reason
    assert region.buffer(1e-9).contains(LineString(points))
    assert 3 <= len(points) <= 6  # over the wall and down: a few straight pieces
    assert np.max(points[:, 1]) > 4.0
    again, _ = grid_seed_path((1.0, 1.0), (9.0, 1.0), region, 0.1)
    assert np.array_equal(points, again)  # deterministic


def test_grid_seed_reports_no_route():
    region = box(0, 0, 10, 6).difference(box(4.8, 0, 5.2, 6.0))
    region = shapely.geometry.MultiPolygon(list(region.geoms))
    points, reason = grid_seed_path((1.0, 1.0), (9.0, 1.0), region, 0.2)
    assert points is None and "no route" in reason


def test_shortcut_keeps_a_straight_line_straight():
    line = np.stack([np.linspace(0, 5, 11), np.zeros(11)], axis=1)
    assert len(shortcut(line, box(-1, -1, 6, 1))) == 2


def test_maze_is_a_connected_grid_with_far_ends():
    rng = np.random.default_rng(1)
    east, north = maze_cells(8, 0.0, rng)
    # a perfect maze: a spanning tree of 64 cells has 63 openings
    assert (east.size - east.sum()) + (north.size - north.sum()) == 63
    assert np.all(maze_distances(east, north, (0, 0)) >= 0)
    data = generate("maze", 3, seed=4, sigma=0.2, maze=MazeShape(size=30.0))
    for scenario in data:
        parsed = parse_scenario(scenario, scenario["name"])
        params = scenario["generator"]["parameters"]
        assert params["route_cells"] >= params["cells"]  # the goal is the furthest cell: far
        walls = parsed.obstacle_union()
        for end in (parsed.start.position, parsed.goal.position):
            assert walls.distance(Point(end)) >= scenario["generator"]["difficulty"] / 2 - 1e-6
    assert generate("maze", 2, seed=4) == generate("maze", 2, seed=4)
