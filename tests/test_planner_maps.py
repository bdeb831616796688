"""Planning at map scale: a maze route planned through corridors satisfies its constraints
densely, its record keeps the whole flight, and the figures and the animation draw it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml
from PIL import Image

from tubeplan.cli import main
from tubeplan.planning.generate import MazeShape, generate
from tubeplan.planning.trajectory import PlanningTubes, dense_states, plan_trajectory
from tubeplan.records import PlanRecord
from tubeplan.scenario import parse_scenario
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
SHIPPED = Path(__file__).resolve().parent.parent / "models" / "pvtol_nnrccm_position_input.safetensors"
TUBES = PlanningTubes(position=0.2, input=0.2, states={"phi": 0.2, "vx": 0.3, "vz": 0.3, "phidot": 0.8})


@pytest.fixture(scope="module")
def maze_plan():
    data = generate("maze", 1, seed=7, low=3.0, high=3.0, sigma=0.2, maze=MazeShape(size=30.0))[0]
    scenario = parse_scenario(data, "maze")
    return scenario, plan_trajectory(PVTOL, scenario, TUBES)


def test_maze_is_planned_through_corridors_with_every_constraint_held(maze_plan):
    scenario, plan = maze_plan
    assert plan.solved, plan.reason
    assert plan.horizon["obstacles_as"] == "corridors" and plan.horizon["corridors"] >= 3
    # knots follow the duration: about one per knot_interval, no cap of 100
    assert plan.horizon["knots"] == pytest.approx(plan.horizon["estimated_duration"] / 0.5, abs=1)
    dense = dense_states(PVTOL, plan.x, plan.u, plan.final_time, 20)
    walls = scenario.obstacle_union()
    clearance = shapely.distance(walls, shapely.points(dense[:, :2])).min()
    inflation = TUBES.position + scenario.vehicle_radius
    assert clearance >= inflation - 1e-4  # the tube clear of every wall, also between knots
    assert np.all(plan.u >= PVTOL.U.low + TUBES.input - 1e-6) and np.all(plan.u <= PVTOL.U.high - TUBES.input + 1e-6)
    assert np.allclose(plan.x[0], scenario.start.full_state())
    assert np.hypot(*(plan.x[-1, :2] - scenario.goal.position)) <= scenario.goal.tolerance + 1e-6


def test_the_same_maze_plans_the_same_way(maze_plan):
    scenario, plan = maze_plan
    again = plan_trajectory(PVTOL, scenario, TUBES)
    assert np.array_equal(plan.x, again.x) and plan.final_time == again.final_time


@pytest.mark.slow
def test_maze_command_flies_records_the_trace_and_animates(tmp_path, capsys):
    data = generate("maze", 1, seed=7, low=3.0, high=3.0, sigma=0.2, maze=MazeShape(size=22.0))[0]
    data["closed_loop"] = {"runs": 1, "dt": 0.02}
    path = tmp_path / "maze.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["plan", str(path), "--model", str(SHIPPED), "--out", str(out), "--trust-unverified"]) == 0
    record = PlanRecord.from_json((out / "plan.json").read_text())
    paper = record.closed_loop.kinds["paper"]
    assert paper.trace is not None and paper.trace.t[-1] == pytest.approx(record.nominal.final_time)
    assert max(paper.trace.position) == pytest.approx(paper.max_position_deviation)  # no peak thinned away
    capsys.readouterr()
    assert main(["render", str(out / "plan.json"), "--animate", str(tmp_path / "flight.gif"), "--speed", "40"]) == 0
    assert "frames" in capsys.readouterr().out
    with Image.open(tmp_path / "flight.gif") as gif:
        assert gif.n_frames >= 10
    assert not list(tmp_path.glob("*.partial*"))  # written atomically
    assert main(["render", str(out / "plan.json"), "--animate", str(tmp_path / "flight.avi")]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err


def test_empty_field_plans_with_no_clearance_to_report(tmp_path, capsys):
    data = {
        "name": "open",
        "workspace": {"x": [-1.0, 9.0], "z": [-2.0, 2.0]},
        "start": {"position": [0.0, 0.0]},
        "goal": {"position": [8.0, 0.0]},
        "obstacles": [],
        "closed_loop": {"runs": 1},
    }
    path = tmp_path / "open.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["plan", str(path), "--model", str(SHIPPED), "--out", str(out), "--trust-unverified"]) == 0
    record = json.loads((out / "plan.json").read_text())  # strict JSON (no inf)
    assert record["status"] == "solved" and record["min_clearance"] is None
    assert "clearance none (no obstacles)" in capsys.readouterr().out


def test_maze_generator_cli_writes_valid_files(tmp_path, capsys):
    assert (
        main(["scenarios", "generate", "--kind", "maze", "--count", "2", "--size", "20", "--out", str(tmp_path)]) == 0
    )
    files = sorted(Path(tmp_path).glob("maze_*.yaml"))
    assert len(files) == 2
    for file in files:
        parse_scenario(yaml.safe_load(file.read_text()), str(file))
    assert (
        main(["scenarios", "generate", "--kind", "maze", "--count", "1", "--size", "500", "--out", str(tmp_path)]) == 2
    )
    assert "--size 500" in capsys.readouterr().err


def test_corridors_get_the_whole_budget_and_near_obstacles_only_a_share(monkeypatch, disc_scenario):
    import tubeplan.planning.transcription as transcription
    from tubeplan.planning.trajectory import BASE_TIME_LIMIT, NEAR_SHARE

    original = transcription.PlanNLP.solve
    budgets: list[tuple[bool, float]] = []

    def solve(self, w0, inflation, margin, cpu_time, *args, **kwargs):
        budgets.append((self.corridors is not None, cpu_time))
        return original(self, w0, inflation, margin, cpu_time, *args, **kwargs)

    monkeypatch.setattr(transcription.PlanNLP, "solve", solve)
    data = generate("maze", 1, seed=7, low=3.0, high=3.0, sigma=0.2, maze=MazeShape(size=30.0))[0]
    plan_trajectory(PVTOL, parse_scenario(data, "maze"), TUBES)
    in_corridors, cpu_time = budgets[0]
    assert in_corridors and cpu_time > NEAR_SHARE * BASE_TIME_LIMIT  # not cut to the near form's share
    budgets.clear()
    plan_trajectory(PVTOL, disc_scenario(), TUBES)  # a small scene: near obstacles first
    in_corridors, cpu_time = budgets[0]
    assert not in_corridors and cpu_time <= NEAR_SHARE * BASE_TIME_LIMIT + 1e-6
