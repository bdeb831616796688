"""Maps as scenario input: ROS map_server grids and GeoJSON polygons, their conversion and errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml
from PIL import Image
from shapely.geometry import Polygon, box

from tubeplan.cli import main
from tubeplan.files import load_scenario, read_map
from tubeplan.planning.occupancy import GridFrame, convex_pieces, grid_obstacles, is_convex, occupied_runs
from tubeplan.scenario import ScenarioError

REPO = Path(__file__).resolve().parent.parent


def _cover(rectangles, shape) -> np.ndarray:
    covered = np.zeros(shape, dtype=int)
    for r0, r1, c0, c1 in rectangles:
        covered[r0:r1, c0:c1] += 1
    return covered


def test_occupied_runs_cover_exactly_once():
    rng = np.random.default_rng(3)
    grid = rng.random((40, 57)) < 0.3
    rectangles = occupied_runs(grid)
    assert np.array_equal(_cover(rectangles, grid.shape), grid.astype(int))  # exact and disjoint


def test_a_wall_is_one_box_and_a_junction_a_few():
    grid = np.zeros((20, 30), dtype=bool)
    grid[5:7, 2:28] = True  # a horizontal wall
    assert len(occupied_runs(grid)) == 1
    grid[7:18, 10:12] = True  # a T junction
    assert len(occupied_runs(grid)) == 2


def test_grid_obstacles_in_the_map_frame():
    grid = np.zeros((4, 5), dtype=bool)
    grid[0, 0] = True  # the origin's cell (row 0 at the bottom)
    grid[3, 4] = True
    boxes = grid_obstacles(grid, GridFrame(0.5, (-1.0, 2.0, 0.0)))
    assert {tuple(b["min"]) + tuple(b["max"]) for b in boxes} == {(-1.0, 2.0, -0.5, 2.5), (1.0, 3.5, 1.5, 4.0)}
    turned = grid_obstacles(grid, GridFrame(0.5, (0.0, 0.0, math.pi / 2)))
    first = np.array(turned[0]["vertices"])
    assert np.allclose(sorted(map(tuple, first.round(9))), sorted([(0, 0), (0, 0.5), (-0.5, 0.5), (-0.5, 0)]))


def _ros_map(folder: Path, pixels: np.ndarray, **fields) -> Path:
    Image.fromarray(pixels.astype(np.uint8)).save(folder / "map.pgm")
    data = {"image": "map.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0]} | fields
    path = folder / "map.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_ros_thresholds_negate_and_unknown(tmp_path):
    pixels = np.full((10, 10), 254)
    pixels[0, 0] = 0  # occupied (top-left pixel: the top row of the map)
    pixels[9, 9] = 205  # unknown
    path = _ros_map(tmp_path, pixels)
    converted = read_map(path)
    assert converted.cells == 2 and len(converted.obstacles) == 2
    assert converted.extent == (0.0, 0.0, 1.0, 1.0)
    top_left = next(o for o in converted.obstacles if o["min"][0] == 0.0)
    assert top_left == {"type": "box", "min": [0.0, 0.9], "max": [0.1, 1.0]}
    assert read_map(path, unknown="free").cells == 1
    negated = read_map(_ros_map(tmp_path, 255 - pixels, negate=1))
    assert negated.cells == 2


@pytest.mark.parametrize(
    "fields, field, reason",
    [
        ({"resolution": -0.1}, "resolution", "not in"),
        ({"resolution": "fine"}, "resolution", "finite number"),
        ({"origin": [0.0, 0.0]}, "origin", "three finite numbers"),
        ({"image": "missing.png"}, "image", "does not exist"),
        ({"negate": 2}, "negate", "0 or 1"),
        ({"free_thresh": 0.9}, "occupied_thresh", "free_thresh"),
        ({"mode": "fancy"}, "mode", "trinary"),
    ],
)
def test_bad_ros_maps_name_the_field(tmp_path, fields, field, reason):
    path = _ros_map(tmp_path, np.full((4, 4), 254), **fields)
    with pytest.raises(ScenarioError, match=rf"{path}: field '{field}': .*{reason}"):
        read_map(path)


def test_an_image_that_is_not_one(tmp_path):
    path = _ros_map(tmp_path, np.full((4, 4), 254))
    (tmp_path / "map.pgm").write_text("not an image")
    with pytest.raises(ScenarioError, match="field 'image': .* is not a readable image"):
        read_map(path)


def _scenario(tmp_path: Path, **fields) -> Path:
    data = {
        "name": "m",
        "map": {"file": "map.yaml"},
        "start": {"position": [0.25, 0.25]},
        "goal": {"position": [0.75, 0.75]},
    }
    data |= fields
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_scenario_takes_the_map_extent_and_its_obstacles(tmp_path):
    pixels = np.full((10, 10), 254)
    pixels[4:6, :] = 0
    _ros_map(tmp_path, pixels)
    scenario = load_scenario(_scenario(tmp_path, obstacles=[{"type": "circle", "center": [0.5, 0.1], "radius": 0.05}]))
    assert scenario.workspace.x == (0.0, 1.0) and len(scenario.obstacles) == 2
    assert scenario.obstacles[0].type == "circle"  # inline first, then the map's
    assert scenario.map is not None and scenario.map.converted["pieces"] == 1


def test_an_origin_that_puts_the_start_outside(tmp_path):
    _ros_map(tmp_path, np.full((10, 10), 254), origin=[5.0, 5.0, 0.0])
    with pytest.raises(ScenarioError, match=r"field 'start.position': .* lies outside the map .*check its origin"):
        load_scenario(_scenario(tmp_path))


def test_missing_map_file_and_bad_map_fields(tmp_path):
    with pytest.raises(ScenarioError, match=r"field 'map.file': .*does not exist"):
        load_scenario(_scenario(tmp_path))
    with pytest.raises(ScenarioError, match=r"field 'map.unknown'"):
        load_scenario(_scenario(tmp_path, map={"file": "map.yaml", "unknown": "maybe"}))


def test_cli_reports_a_bad_map_in_one_line(tmp_path, capsys):
    _ros_map(tmp_path, np.full((10, 10), 254), resolution=0)
    assert main(["plan", str(_scenario(tmp_path)), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "field 'resolution'" in error and "Traceback" not in error
    assert not (tmp_path / "out").exists()


def test_convex_pieces_cover_a_polygon_with_a_hole():
    courtyard = Polygon([(0, 0), (10, 0), (10, 8), (0, 8)], [[(3, 3), (7, 3), (7, 5), (3, 5)]])
    pieces = convex_pieces(courtyard)
    assert all(is_convex(p) for p in pieces)
    assert math.isclose(sum(p.area for p in pieces), courtyard.area, rel_tol=1e-9)  # no overlap
    assert shapely.union_all(pieces).symmetric_difference(courtyard).area < 1e-9  # exact cover
    assert len(pieces) <= 8  # merged, not the triangulation's 16 triangles
    assert len(convex_pieces(box(0, 0, 1, 1))) == 1


def test_geojson_feature_collection_and_errors(tmp_path):
    l_shape = [[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4], [0, 0]]
    data = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [l_shape]}},
            {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [1, 1]}},
        ],
    }
    path = tmp_path / "map.geojson"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match=r"field '\(top level\).features\[1\].geometry.type': 'Point'"):
        read_map(path)
    data["features"].pop()
    path.write_text(json.dumps(data))
    converted = read_map(path)
    assert len(converted.obstacles) == 2 and converted.extent == (0.0, 0.0, 4.0, 4.0)
    bow_tie = {"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]}
    path.write_text(json.dumps(bow_tie))
    with pytest.raises(ScenarioError, match="is not valid"):
        read_map(path)


def test_geojson_in_longitude_and_latitude_is_projected(tmp_path):
    # a 0.001 degree square at the equator: 111.2 m a side
    square = {"type": "Polygon", "coordinates": [[[10, 0], [10.001, 0], [10.001, 0.001], [10, 0.001], [10, 0]]]}
    path = tmp_path / "map.geojson"
    path.write_text(json.dumps(square))
    extent = read_map(path, coordinates="lonlat").extent
    assert math.isclose(extent[2] - extent[0], 111.195, rel_tol=1e-3)
    assert math.isclose(extent[3] - extent[1], 111.195, rel_tol=1e-3)


@pytest.mark.parametrize("scenario", ["office_ros.yaml", "campus_geojson.yaml"])
def test_shipped_example_maps_load(scenario):
    loaded = load_scenario(REPO / "scenarios" / scenario)
    assert loaded.map is not None and loaded.map.converted["pieces"] == len(loaded.obstacles) > 5


def test_scenarios_import_writes_a_scenario_that_plans(tmp_path, capsys):
    out = tmp_path / "campus.yaml"
    campus = REPO / "scenarios" / "maps" / "campus.geojson"
    assert main(["scenarios", "import", str(campus), "--start", "2", "2", "--goal", "50", "38", "--out", str(out)]) == 0
    assert "11 obstacles" in capsys.readouterr().out
    scenario = load_scenario(out)
    assert len(scenario.obstacles) == 11 and scenario.workspace.x == (0.0, 54.0)  # polygons, ends and 2 m
    # an end inside a building is refused, and nothing is written
    bad = tmp_path / "bad.yaml"
    assert (
        main(["scenarios", "import", str(campus), "--start", "10", "10", "--goal", "50", "38", "--out", str(bad)]) == 2
    )
    assert "field 'start.position'" in capsys.readouterr().err and not bad.exists()
