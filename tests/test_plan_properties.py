"""Every valid scenario plans or says why not (property-based, hypothesis).

Valid scenarios are drawn from the shapes users meet: no obstacles, one obstacle, obstacles
touching the workspace edge or each other, start close to the goal, long thin workspaces and
obstacles that come from a map.  For each, ``tubeplan plan`` must exit 0 (solved) or 1 (a plan
status with a reason), write its plan file and figures, and never raise or exit 2 (an input
error: these inputs are valid).  The examples are derandomised so CI sees the same ones.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image
from shapely.geometry import Point, box

from tubeplan.cli import main
from tubeplan.records import PlanRecord

SIGMA = 0.2
CLEAR = 0.6
"""Start and goal keep this far (m) from every obstacle and edge: beyond the default model's
inflation at SIGMA (0.13 m tube + 0.05 m vehicle) with room for the margin, so each drawn
scenario is valid input."""


def _clear(point, obstacles, workspace) -> bool:
    p = Point(point)
    inside = box(workspace[0] + CLEAR, workspace[1] + CLEAR, workspace[2] - CLEAR, workspace[3] - CLEAR)
    return inside.contains(p) and all(o.distance(p) >= CLEAR for o in obstacles)


@st.composite
def scenarios(draw):
    """Plain scenario data (and, for the map shape, a grid to write beside it)."""
    shape = draw(st.sampled_from(["empty", "one", "touching_edge", "touching_each_other", "close_ends", "thin", "map"]))
    width = draw(st.floats(8.0, 20.0)) if shape != "thin" else draw(st.floats(30.0, 60.0))
    height = draw(st.floats(6.0, 14.0)) if shape != "thin" else draw(st.floats(2.0, 3.0))
    workspace = (0.0, 0.0, round(width, 3), round(height, 3))
    obstacles: list[dict] = []
    geometry = []
    grid = None
    if shape == "one":
        centre = (draw(st.floats(2.0, width - 2.0)), draw(st.floats(1.5, height - 1.5)))
        radius = draw(st.floats(0.2, 1.2))
        obstacles.append(
            {"type": "circle", "center": [round(centre[0], 3), round(centre[1], 3)], "radius": round(radius, 3)}
        )
    elif shape == "touching_edge":
        x = draw(st.floats(3.0, width - 3.0))
        reach = draw(st.floats(0.3, 0.7)) * height
        obstacles.append({"type": "box", "min": [round(x, 3), 0.0], "max": [round(x + 0.5, 3), round(reach, 3)]})
    elif shape == "touching_each_other":
        x = draw(st.floats(3.0, width - 4.0))
        z = draw(st.floats(1.5, height - 2.5))
        obstacles.append(
            {"type": "box", "min": [round(x, 3), round(z, 3)], "max": [round(x + 1.0, 3), round(z + 1.0, 3)]}
        )
        obstacles.append({"type": "circle", "center": [round(x + 1.5, 3), round(z + 0.5, 3)], "radius": 0.5})
    elif shape == "thin":
        for k in range(draw(st.integers(1, 4))):
            x = (k + 1) * width / 5.0
            obstacles.append({"type": "circle", "center": [round(x, 3), round(height / 2, 3)], "radius": 0.3})
    elif shape == "map":
        cells = draw(st.lists(st.tuples(st.integers(4, 36), st.integers(2, 22)), min_size=1, max_size=12))
        grid = np.full((25, 40), 254, dtype=np.uint8)  # 0.25 m cells: 10 m x 6.25 m
        for col, row in cells:
            grid[row : row + 3, col : col + 2] = 0
        workspace = (0.0, 0.0, 10.0, 6.25)
        blocked = np.argwhere(grid[::-1] == 0)
        geometry = [box(c * 0.25, r * 0.25, (c + 1) * 0.25, (r + 1) * 0.25) for r, c in blocked]
    for item in obstacles:
        if item["type"] == "circle":
            geometry.append(Point(item["center"]).buffer(item["radius"]))
        else:
            geometry.append(box(*item["min"], *item["max"]))
    candidates = [
        (round(draw(st.floats(workspace[0], workspace[2])), 3), round(draw(st.floats(workspace[1], workspace[3])), 3))
        for _ in range(6)
    ]
    candidates += [(CLEAR + 0.05, CLEAR + 0.05), (workspace[2] - CLEAR - 0.05, workspace[3] - CLEAR - 0.05)]
    free = [p for p in candidates if _clear(p, geometry, workspace)]
    if len(free) < 2:
        free = [(CLEAR + 0.05, workspace[3] / 2), (workspace[2] - CLEAR - 0.05, workspace[3] / 2)]
        if not all(_clear(p, geometry, workspace) for p in free):
            obstacles, geometry, grid = [], [], None  # nothing valid to keep: an empty field
    start, goal = free[0], free[-1]
    if shape == "close_ends":
        goal = (round(start[0] + draw(st.floats(0.05, 0.5)), 3), start[1])
        if not _clear(goal, geometry, workspace):
            goal = start
    data = {
        "name": f"property_{shape}",
        "workspace": {"x": [workspace[0], workspace[2]], "z": [workspace[1], workspace[3]]},
        "start": {"position": list(start)},
        "goal": {"position": list(goal), "tolerance": 0.1},
        "obstacles": obstacles,
        "vehicle_radius": 0.05,
        "sigma": SIGMA,
        "planner": {"seed": 0},
        "closed_loop": {"runs": 1},
    }
    return data, grid


EXAMPLES = int(os.environ.get("TUBEPLAN_PROPERTY_EXAMPLES", "14"))
"""Examples per run (set TUBEPLAN_PROPERTY_EXAMPLES=200 for a thorough search; CI runs 14)."""


@pytest.mark.slow
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(drawn=scenarios())
def test_every_valid_scenario_plans_or_says_why_not(drawn, tmp_path_factory, capsys):
    data, grid = drawn
    folder = tmp_path_factory.mktemp("property")
    if grid is not None:
        Image.fromarray(grid).save(folder / "map.png")
        (folder / "map.yaml").write_text(
            yaml.safe_dump({"image": "map.png", "resolution": 0.25, "origin": [0.0, 0.0, 0.0]})
        )
        data = {key: value for key, value in data.items() if key != "workspace"} | {"map": {"file": "map.yaml"}}
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    out = folder / "out"
    code = main(["plan", str(path), "--out", str(out), "--no-closed-loop"])
    captured = capsys.readouterr()
    assert code in (0, 1), f"exit {code} for a valid scenario: {captured.err.strip()}\n{yaml.safe_dump(data)}"
    assert "Traceback" not in captured.err
    record = PlanRecord.from_json((out / "plan.json").read_text())
    assert (out / "workspace.png").is_file()
    if record.solved:
        assert code == 0 and record.nominal is not None
    else:
        assert code == 1 and record.reason, f"{record.status.value} without a reason"
    json.loads((out / "plan.json").read_text())  # strict JSON: no inf or nan
