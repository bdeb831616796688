"""Planning: scenario validation errors, solved plans that satisfy their constraints, proven
infeasibility, and the plan/render commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml

from tubeplan.cli import main
from tubeplan.files import load_scenario
from tubeplan.planning.trajectory import PlanningTubes, dense_states, plan_trajectory
from tubeplan.scenario import ScenarioError, check_geometry, parse_scenario
from tubeplan.systems import get_system

ROOT = Path(__file__).resolve().parent.parent
PVTOL = get_system("pvtol")
TUBES = PlanningTubes(position=0.3, input=0.3, states={"phi": 0.2, "vx": 0.5, "vz": 0.4, "phidot": 2.0})


def base_scenario(**changes):
    data = {
        "name": "test",
        "workspace": {"x": [-1.0, 9.0], "z": [-3.0, 3.0]},
        "start": {"position": [0.0, 0.0]},
        "goal": {"position": [8.0, 0.0], "tolerance": 0.1},
        "obstacles": [
            {"type": "circle", "center": [4.0, 0.2], "radius": 0.8},
            {"type": "polygon", "vertices": [[6.0, -3.0], [7.0, -3.0], [7.0, -1.0]]},
        ],
        "vehicle_radius": 0.05,
        "planner": {"knots": 30, "seed": 0},
    }
    data.update(changes)
    return data


# ---- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change, field, reason",
    [
        ({"colour": "red"}, "colour", "unknown key"),
        ({"vehicle_radius": "wide"}, "vehicle_radius", "valid number"),
        ({"sigma": float("nan")}, "sigma", "finite"),
        ({"obstacles": [{"type": "circle", "center": [1, 1], "radius": -1}]}, "obstacles[0].radius", "greater than 0"),
        ({"obstacles": [{"type": "polygon", "vertices": [[0, 0], [1, 1], [2, 2]]}]}, "obstacles[0]", "degenerate"),
        (
            {"obstacles": [{"type": "polygon", "vertices": [[0, 0], [4, 0], [1, 1], [0, 4]]}]},
            "obstacles[0]",
            "not convex",
        ),
        ({"obstacles": [{"type": "box", "min": [2, 2], "max": [1, 3]}]}, "obstacles[0]", "below max"),
        ({"obstacles": [{"type": "hexagon"}]}, "obstacles[0]", "tag"),
        ({"workspace": {"x": [1, 0], "z": [0, 1]}}, "workspace", "empty"),
        ({"start": {"position": [0, 0], "state": [0, 0, 0]}}, "start.state", "6 entries"),
        ({"planner": {"knots": 2}}, "planner.knots", "greater than or equal to 4"),
    ],
)
def test_bad_fields_name_the_source_field_and_reason(change, field, reason):
    with pytest.raises(ScenarioError) as error:
        parse_scenario(base_scenario(**change), "s.yaml")
    message = str(error.value)
    assert message.startswith("s.yaml: field ") and f"'{field}'" in message and reason in message


def test_geometry_errors():
    scenario = parse_scenario(base_scenario(start={"position": [-5.0, 0.0]}), "s.yaml")
    with pytest.raises(ScenarioError, match="'start.position'.*outside the workspace"):
        check_geometry(scenario, 0.3, "s.yaml")
    scenario = parse_scenario(base_scenario(goal={"position": [4.0, 1.2]}), "s.yaml")
    check_geometry(scenario, 0.1, "s.yaml")  # clear of the bare obstacle
    with pytest.raises(ScenarioError, match="'goal.position'.*inside an obstacle inflated"):
        check_geometry(scenario, 0.5, "s.yaml")


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match=f"{bad}: not valid YAML"):
        load_scenario(bad)
    bad.write_text("- just a list\n")
    with pytest.raises(ScenarioError, match="mapping at the top level"):
        load_scenario(bad)


def test_shipped_scenarios_are_valid():
    names = sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))
    assert {"zhao2022", "narrow_gap", "corridor", "cluttered", "wall"} <= set(names)
    for name in names:
        load_scenario(ROOT / "scenarios" / f"{name}.yaml")


# ---- solved plans satisfy their constraints -----------------------------------------------
@pytest.fixture(scope="module")
def solved():
    scenario = parse_scenario(base_scenario(), "s.yaml")
    return scenario, plan_trajectory(PVTOL, scenario, TUBES)


def test_plan_is_solved_and_deterministic(solved):
    scenario, plan = solved
    assert plan.status == "solved", plan.reason
    again = plan_trajectory(PVTOL, scenario, TUBES)
    np.testing.assert_array_equal(plan.x, again.x)
    np.testing.assert_array_equal(plan.u, again.u)


def test_plan_satisfies_dynamics_limits_and_endpoints(solved):
    scenario, plan = solved
    u_hover = PVTOL.equilibrium_input()
    # inputs inside U shrunk by the input tube
    assert np.all(plan.u >= PVTOL.U.low + TUBES.input - 1e-6) and np.all(plan.u <= PVTOL.U.high - TUBES.input + 1e-6)
    # states inside X shrunk by the per-state tubes (phidot's tube is too large: kept in X)
    for name, radius in (("phi", 0.2), ("vx", 0.5), ("vz", 0.4)):
        i = PVTOL.state_index(name)
        assert np.all(np.abs(plan.x[:, i]) <= PVTOL.X.high[i] - radius + 1e-6)
    assert np.all(np.abs(plan.x[:, 5]) <= 0.9 * PVTOL.X.high[5] + 1e-6)  # fallback: 10% inside X
    assert any("phidot" in note for note in plan.domain_notes)
    np.testing.assert_allclose(plan.x[0], [0, 0, 0, 0, 0, 0], atol=1e-8)
    assert np.linalg.norm(plan.x[-1, :2] - [8.0, 0.0]) <= 0.1 + 1e-6
    np.testing.assert_allclose(plan.x[-1, 2:], 0.0, atol=1e-6)
    # multiple-shooting defects: each knot follows from the previous one under the dynamics
    fine = dense_states(PVTOL, plan.x, plan.u, plan.final_time, plan.substeps)
    h = plan.final_time / plan.u.shape[0]
    for k in range(plan.u.shape[0]):
        state = plan.x[k]
        for _ in range(plan.substeps):
            from tubeplan.sim.closed_loop import rk4_step

            state = rk4_step(lambda t, y, k=k: PVTOL.xdot(y, plan.u[k]), 0.0, state, h / plan.substeps)
        np.testing.assert_allclose(state, plan.x[k + 1], atol=1e-6)
    assert fine.shape[0] == plan.u.shape[0] * plan.substeps + 1
    assert plan.cost > 0 and plan.final_time > 0 and not np.allclose(plan.u, u_hover)


def test_plan_keeps_the_tube_clear_of_obstacles_between_knots(solved):
    scenario, plan = solved
    inflation = TUBES.position + scenario.vehicle_radius
    dense = dense_states(PVTOL, plan.x, plan.u, plan.final_time, 50)
    distance = shapely.distance(scenario.obstacle_union(), shapely.points(dense[:, :2]))
    assert distance.min() >= inflation - 1e-4
    assert plan.min_clearance >= inflation - 1e-4


def test_wall_is_reported_infeasible_with_its_reason():
    scenario = load_scenario(ROOT / "scenarios" / "wall.yaml")
    plan = plan_trajectory(PVTOL, scenario, TUBES)
    assert plan.status == "infeasible" and not plan.solved
    assert "separate the start from the goal" in plan.reason


def test_gap_feasibility_depends_on_the_tube():
    scenario = load_scenario(ROOT / "scenarios" / "narrow_gap.yaml")
    assert plan_trajectory(PVTOL, scenario, TUBES).solved
    wide = PlanningTubes(position=1.2, input=0.3, states=TUBES.states)
    assert plan_trajectory(PVTOL, scenario, wide).status == "infeasible"


def test_input_tube_larger_than_the_input_set():
    scenario = parse_scenario(base_scenario(), "s.yaml")
    plan = plan_trajectory(PVTOL, scenario, PlanningTubes(0.3, 1.5, TUBES.states))
    assert plan.status == "tube_too_large" and "input tube" in plan.reason


# ---- commands ------------------------------------------------------------------------------
def test_plan_and_render_commands(tmp_path, fixture_model, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(base_scenario()))
    out = tmp_path / "out"
    assert (
        main(
            [
                "plan",
                str(scenario),
                "--model",
                str(fixture_model),
                "--out",
                str(out),
                "--no-closed-loop",
                "--trust-unverified",
            ]
        )
        == 0
    )  # the fixture's tubes are set by hand
    record = json.loads((out / "plan.json").read_text())
    assert record["status"] == "solved" and record["tubes"]["position"] == pytest.approx(0.3)
    assert set(record["timings"]) >= {"seed", "solve", "check", "planning_total"}
    assert record["provenance"]["versions"]["casadi"]
    assert (out / "workspace.png").stat().st_size > 10_000 and (out / "inputs.png").exists()
    (out / "workspace.png").unlink()
    assert main(["render", str(out / "plan.json")]) == 0
    assert (out / "workspace.png").exists()
    capsys.readouterr()


def test_plan_command_errors_are_one_line(tmp_path, fixture_model, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(base_scenario(sigma=2.0)))
    trust = "--trust-unverified"  # the fixture's tubes are set by hand: the errors under test come first
    assert main(["plan", str(scenario), "--model", str(fixture_model), "--out", str(tmp_path / "o"), trust]) == 2
    assert "field 'sigma': 2 exceeds the disturbance bound 1" in capsys.readouterr().err
    scenario.write_text(yaml.safe_dump(base_scenario(obstacles=[{"type": "circle", "center": [0, 0], "radius": -2}])))
    assert main(["plan", str(scenario), "--model", str(fixture_model), trust]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "obstacles[0].radius" in err and "Traceback" not in err
    scenario.write_text(yaml.safe_dump(base_scenario(model="missing.safetensors")))
    assert main(["plan", str(scenario)]) == 2
    assert "missing.safetensors: model file not found" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "nothing.json")]) == 2
    assert "plan file not found" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    assert main(["render", str(broken)]) == 2
    assert f"{broken}: not valid JSON" in capsys.readouterr().err


@pytest.mark.slow
def test_shipped_model_plans_the_light_wind_scenario_and_stays_in_its_tubes(tmp_path):
    """The README's main job: solved, certified, and every closed-loop run stays inside the
    verified position and input tubes without collision."""
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate.plan_run import DEFAULT_MODEL, run_plan

    model_path = ROOT / "models" / DEFAULT_MODEL
    model = load_model(model_path)
    scenario = load_scenario(ROOT / "scenarios" / "zhao2022_light_wind.yaml")
    scenario = scenario.model_copy(update={"closed_loop": scenario.closed_loop.model_copy(update={"runs": 3})})
    record = run_plan(scenario, model, model_path, "zhao2022_light_wind.yaml")
    assert record.solved, record.reason
    loop = record.closed_loop
    assert loop is not None and loop.all_inside_tubes and loop.collisions == 0
    for kind in loop.kinds.values():
        assert kind.max_position_deviation <= record.tubes.position
        assert kind.max_input_deviation <= record.tubes.input
    # the default model's tubes are budget 0 and this sigma is below its sigma_c: certified end to end
    assert record.certification is not None and record.certification.certified, record.certification
    # the statistical model's verified input tube fits inside U at the paper's sigma = 1: the
    # tightened input bounds keep room for the nominal (the position tube is what the obstacles decide)
    from tubeplan.evaluate.plan_run import tubes_from_model
    from tubeplan.planning.trajectory import tightened_bounds

    statistical = ROOT / "models" / "pvtol_nnrccm_position_input.safetensors"
    u_low, u_high, *_ = tightened_bounds(PVTOL, tubes_from_model(load_model(statistical), 1.0, str(statistical)))
    assert np.all(u_high - u_low > 0.5)


@pytest.mark.slow
def test_published_scenario_at_sigma_one_plans_and_flies_with_the_learned_model():
    """scenarios/zhao2022_nnrccm.yaml: the learned model's verified tubes at sigma = 1 leave a plan,
    and one closed-loop run per disturbance kind stays inside both tubes without collision."""
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate.plan_run import resolve_model_path, run_plan

    path = ROOT / "scenarios" / "zhao2022_nnrccm.yaml"
    scenario = load_scenario(path)
    scenario = scenario.model_copy(update={"closed_loop": scenario.closed_loop.model_copy(update={"runs": 1})})
    model_path = resolve_model_path(scenario, path, None)
    model = load_model(model_path)
    assert scenario.sigma == 1.0 and model.record.config["objective"] == "tail"
    record = run_plan(scenario, model, model_path, str(path))
    assert record.solved and record.nominal is not None, record.reason
    u = np.array(record.nominal.u)
    assert np.all(u >= np.array(record.bounds["u_low"]) - 1e-6)
    assert np.all(u <= np.array(record.bounds["u_high"]) + 1e-6)
    assert record.min_clearance is not None and record.min_clearance >= record.tubes.position
    loop = record.closed_loop
    assert loop is not None and loop.all_inside_tubes and loop.collisions == 0
