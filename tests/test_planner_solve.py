"""Robust solving: continuation on the tube after a failed solve, the next seed route after a
failed route, the time budget as a reason, warm starts that keep the solution; smooth nominals
(the published scenario no longer climbs by rolling left and right)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tubeplan.planning.transcription as transcription
from tubeplan.files import load_scenario
from tubeplan.planning.trajectory import CONTINUATION, PlanningTubes, dense_states, plan_trajectory
from tubeplan.systems import get_system

ROOT = Path(__file__).resolve().parent.parent
PVTOL = get_system("pvtol")
TUBES = PlanningTubes(position=0.3, input=0.3, states={"phi": 0.2, "vx": 0.5, "vz": 0.4, "phidot": 2.0})


def failing_first(monkeypatch, calls: int) -> list:
    """Make the first ``calls`` Ipopt solves stop after 2 iterations (a failure), as a hard problem
    would; returns the list of (inflation, warm) of every solve."""
    original = transcription.PlanNLP.solve
    seen = []

    def solve(self, w0, inflation, margin, cpu_time, max_iter=1000, lam_g0=None, lam_x0=None, wall_time=None):
        seen.append((inflation, lam_g0 is not None))
        limit = 2 if len(seen) <= calls else max_iter
        return original(self, w0, inflation, margin, cpu_time, limit, lam_g0, lam_x0, wall_time)

    monkeypatch.setattr(transcription.PlanNLP, "solve", solve)
    return seen


def test_continuation_grows_the_tube_back_to_the_certified_one(monkeypatch, disc_scenario):
    seen = failing_first(monkeypatch, 1)
    plan = plan_trajectory(PVTOL, disc_scenario(), TUBES)
    assert plan.solved, plan.reason
    stages = [a["stage"] for a in plan.attempts]
    assert stages == ["certified tube"] + [f"continuation {f:g} x tube" for f in CONTINUATION]
    inflation = TUBES.position + 0.05
    np.testing.assert_allclose(
        [a["inflation"] for a in plan.attempts], [inflation] + [f * inflation for f in CONTINUATION]
    )
    assert [warm for _, warm in seen] == [False, False, True, True]  # each step warm-started from the last
    assert plan.attempts[0]["binding"]  # the failed solve says what bound it
    assert plan.min_clearance >= inflation - 1e-4


def test_a_failed_route_hands_over_to_the_corridors_along_it(monkeypatch, disc_scenario):
    failing_first(monkeypatch, 2)  # the certified solve and the first continuation step of route 0
    plan = plan_trajectory(PVTOL, disc_scenario(), TUBES)
    assert plan.solved, plan.reason
    assert {a["route"] for a in plan.attempts} == {0}  # ``auto``: the same route, as corridors
    assert plan.horizon["obstacles_as"] == "corridors"
    assert plan.attempts[1]["reason"] and "binding" in plan.attempts[1]["reason"]


def test_a_failed_route_hands_over_to_the_next_homotopy(monkeypatch, disc_scenario):
    failing_first(monkeypatch, 2)  # the certified solve and the first continuation step of route 0
    plan = plan_trajectory(PVTOL, disc_scenario(obstacle_constraints="near"), TUBES)
    assert plan.solved, plan.reason
    assert {a["route"] for a in plan.attempts} == {0, 1}
    assert plan.attempts[-1]["route"] == 1 and plan.attempts[-1]["status"] == "solved"
    assert plan.attempts[1]["reason"] and "binding" in plan.attempts[1]["reason"]


def test_the_time_budget_ends_planning_with_the_reason(disc_scenario):
    plan = plan_trajectory(PVTOL, disc_scenario(time_limit=0.01), TUBES)
    assert plan.status == "solver_failed"
    assert "planning time limit 0.01 s (CPU) reached" in plan.reason


def test_warm_started_margin_re_solve_keeps_a_valid_plan(disc_scenario):
    plan = plan_trajectory(PVTOL, disc_scenario(clearance_margin=0.0), TUBES)
    assert plan.solved, plan.reason
    dense = dense_states(PVTOL, plan.x, plan.u, plan.final_time, 40)
    assert np.min(np.hypot(dense[:, 0] - 5.0, dense[:, 1] - 0.3)) >= 1.0 + TUBES.position + 0.05 - 1e-4


@pytest.fixture(scope="module")
def published():
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.evaluate.plan_run import resolve_model_path, tubes_from_model

    path = ROOT / "scenarios" / "zhao2022_nnrccm.yaml"
    scenario = load_scenario(path)
    model = load_model(resolve_model_path(scenario, path, None))
    return scenario, model, tubes_from_model(model, scenario.sigma, str(path))


def test_published_scenario_climbs_without_rolling_left_and_right(published):
    scenario, model, tubes = published
    smooth = plan_trajectory(model.system, scenario, tubes)
    assert smooth.solved, smooth.reason
    assert smooth.smoothness["attitude_reversals"] <= 2
    assert smooth.final_time < 90.0  # the 40-knot zig-zag took 96 s
    # the nominal of before: no rate terms, 40 knots (3 s intervals)
    rough = scenario.model_copy(
        update={
            "planner": scenario.planner.model_copy(
                update={"rate_weight": 0.0, "attitude_rate_weight": 0.0, "knots": 40, "substeps": 2, "time_limit": 20.0}
            )
        }
    )
    zigzag = plan_trajectory(model.system, rough, tubes)
    assert zigzag.solved, zigzag.reason
    assert zigzag.smoothness["attitude_reversals"] >= 10 * max(smooth.smoothness["attitude_reversals"], 1)
