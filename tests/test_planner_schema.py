"""Schema bounds on the steps and sizes a divergent or endless run would follow from, and no
garbage result with status 0: a closed loop that stops being finite is a failure status."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from tubeplan.cli import main
from tubeplan.scenario import MAX_DT, MAX_WORKSPACE_SIDE, ScenarioError, parse_scenario


def base(**changes):
    data = {
        "name": "schema",
        "workspace": {"x": [-1.0, 9.0], "z": [-3.0, 3.0]},
        "start": {"position": [0.0, 0.0]},
        "goal": {"position": [8.0, 0.0], "tolerance": 0.1},
        "obstacles": [{"type": "circle", "center": [4.0, 0.2], "radius": 0.8}],
        "vehicle_radius": 0.05,
        "planner": {"seed": 0},
    }
    data.update(changes)
    return data


@pytest.mark.parametrize(
    "change, field, reason",
    [
        ({"closed_loop": {"dt": 1e7}}, "closed_loop.dt", f"exceeds the limit {MAX_DT:g} s"),
        ({"closed_loop": {"dt": 1e-6}}, "closed_loop.dt", "below the limit 0.001 s"),
        ({"closed_loop": {"runs": 100_000}}, "closed_loop.runs", "less than or equal to 1000"),
        (
            {"workspace": {"x": [-5e8, 5e8], "z": [-3.0, 3.0]}},
            "workspace",
            f"side 1e+09 m exceeds the limit {MAX_WORKSPACE_SIDE:g} m",
        ),
        (
            {"obstacles": [{"type": "circle", "center": [1e9, 0.0], "radius": 1.0}]},
            "obstacles[0].center[0]",
            "less than or equal to 10000",
        ),
        (
            {"obstacles": [{"type": "circle", "center": [1.0, 0.0], "radius": 1e9}]},
            "obstacles[0].radius",
            "less than or equal to 10000",
        ),
        ({"planner": {"knots": 5000}}, "planner.knots", "less than or equal to 400"),
        ({"planner": {"ompl_time": 1e6}}, "planner.ompl_time", "less than or equal to 60"),
        ({"planner": {"time_limit": 1e6}}, "planner.time_limit", "less than or equal to 600"),
        ({"planner": {"ipopt_max_iter": 10**9}}, "planner.ipopt_max_iter", "less than or equal to 100000"),
        ({"planner": {"max_time": 1e9}}, "planner.max_time", "less than or equal to 3600"),
        ({"planner": {"knot_interval": 0.0}}, "planner.knot_interval", "greater than or equal to 0.05"),
    ],
)
def test_bounds_name_the_field_and_the_limit(change, field, reason):
    with pytest.raises(ScenarioError) as error:
        parse_scenario(base(**change), "s.yaml")
    message = str(error.value)
    assert message.startswith(f"s.yaml: field '{field}': ") and reason in message, message


def test_limits_themselves_are_accepted():
    parse_scenario(
        base(closed_loop={"dt": MAX_DT}, workspace={"x": [0.0, MAX_WORKSPACE_SIDE], "z": [-3.0, 3.0]}), "s.yaml"
    )


def test_plan_command_refuses_a_huge_step_with_one_line(tmp_path, fixture_model, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(base(closed_loop={"dt": 1e7})))
    assert (
        main(["plan", str(scenario), "--model", str(fixture_model), "--trust-unverified", "--out", str(tmp_path / "o")])
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "closed_loop.dt" in err and "0.05 s" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "plan.json").exists()


def test_a_closed_loop_that_stops_being_finite_is_a_failure_not_status_0(tmp_path, fixture_model, capsys, monkeypatch):
    """A controller gone wrong (here one that commands 1e300) must not give deviations of 1e146
    with exit status 0: the record says closed_loop_diverged and the command exits 1."""
    from tubeplan.certify.models import model_file

    original = model_file.LearnedModel.numpy_controller

    def exploding(self):
        law = original(self)
        return lambda x, x_ref, u_ref: np.full_like(np.asarray(law(x, x_ref, u_ref)), 1e300)

    monkeypatch.setattr(model_file.LearnedModel, "numpy_controller", exploding)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(yaml.safe_dump(base(closed_loop={"runs": 1, "dt": 0.05})))
    out = tmp_path / "o"
    with np.errstate(all="ignore"):
        code = main(["plan", str(scenario), "--model", str(fixture_model), "--trust-unverified", "--out", str(out)])
    assert code == 1
    record = json.loads((out / "plan.json").read_text())
    assert record["status"] == "closed_loop_diverged" and "closed-loop runs diverged" in record["reason"]
    assert record["closed_loop"]["diverged"] and record["nominal"] is not None
    assert "closed_loop_diverged" in capsys.readouterr().out
