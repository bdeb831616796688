"""Horizon-aware transcription: the duration estimated from the seed path and the tightened
speed bounds, knots chosen by it, the final-time cap, and the lower bound that proves a cap
too small."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tubeplan.planning.horizon import (
    SPEED_SAFETY,
    choose_knots,
    estimate_duration,
    segment_speeds,
    speed_profile,
    time_cap,
)
from tubeplan.planning.trajectory import KNOTS_BY_DURATION, PlanningTubes, plan_trajectory
from tubeplan.scenario import parse_scenario
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
TUBES = PlanningTubes(position=0.3, input=0.3, states={"phi": 0.2, "vx": 0.5, "vz": 0.4, "phidot": 2.0})
# the tightened body-velocity bounds of TUBES: vx in X = [-2, 2] less 0.5, vz in [-1, 1] less 0.4
V_LOW, V_HIGH = np.array([-1.5, -0.6]), np.array([1.5, 0.6])


def test_level_flight_is_capped_by_vx_and_a_climb_by_vz():
    level = segment_speeds(np.array([[0.0, 0.0], [10.0, 0.0]]), V_LOW, V_HIGH, cruise=5.0)
    climb = segment_speeds(np.array([[0.0, 0.0], [0.0, 10.0]]), V_LOW, V_HIGH, cruise=5.0)
    diagonal = segment_speeds(np.array([[0.0, 0.0], [3.0, 4.0]]), V_LOW, V_HIGH, cruise=5.0)
    assert level[0] == pytest.approx(SPEED_SAFETY * 1.5)
    assert climb[0] == pytest.approx(SPEED_SAFETY * 0.6)
    assert diagonal[0] == pytest.approx(SPEED_SAFETY * min(1.5 / 0.6, 0.6 / 0.8))  # vz binds: 0.75 m/s
    # the cruise speed caps it too
    assert segment_speeds(np.array([[0.0, 0.0], [10.0, 0.0]]), V_LOW, V_HIGH, cruise=1.0)[0] == pytest.approx(
        SPEED_SAFETY * 1.0
    )


def test_duration_of_a_straight_leg_is_its_cruise_time_plus_the_ramps():
    speed, acceleration, length = SPEED_SAFETY * 1.5, 1.0, 30.0
    duration = estimate_duration(np.array([[0.0, 0.0], [length, 0.0]]), V_LOW, V_HIGH, 5.0, acceleration)
    # accelerate from hover, cruise, brake to hover: L / v + v / a
    assert duration == pytest.approx(length / speed + speed / acceleration, rel=1e-2)
    arc, times = speed_profile(np.array([[0.0, 0.0], [length, 0.0]]), V_LOW, V_HIGH, 5.0, acceleration)
    assert arc[-1] == pytest.approx(length) and np.all(np.diff(times) > 0)


def test_a_corner_costs_time():
    straight = estimate_duration(np.array([[0.0, 0.0], [10.0, 0.0]]), V_LOW, V_HIGH, 1.0, 1.0)
    bent = estimate_duration(
        np.array([[0.0, 0.0], [5.0, 0.0], [5.0 + 5.0 * np.cos(1.5), 5.0 * np.sin(1.5)]]), V_LOW, V_HIGH, 1.0, 1.0
    )
    assert bent > straight


def test_knots_follow_the_duration_within_limits():
    assert choose_knots(30.0, 0.5, 20, 100) == 60
    assert choose_knots(2.0, 0.5, 20, 100) == 20
    assert choose_knots(120.0, 0.5, 20, 100) == 100  # 1.2 s intervals, not 40 knots of 3 s
    assert time_cap(30.0, None) == pytest.approx(90.0)
    assert time_cap(5.0, None) == pytest.approx(25.0)
    assert time_cap(30.0, 45.0) == 45.0  # the scenario's value stays a cap


def scenario(**planner):
    return parse_scenario(
        {
            "name": "horizon",
            "workspace": {"x": [-1.0, 11.0], "z": [-2.0, 2.0]},
            "start": {"position": [0.0, 0.0]},
            "goal": {"position": [10.0, 0.0], "tolerance": 0.1},
            "planner": {"seed": 0, **planner},
        },
        "s.yaml",
    )


def test_plan_chooses_its_knots_by_the_estimated_duration():
    plan = plan_trajectory(PVTOL, scenario(), TUBES)
    assert plan.solved, plan.reason
    horizon = plan.horizon
    expected = min(max(math.ceil(horizon["estimated_duration"] / 0.5), KNOTS_BY_DURATION[0]), KNOTS_BY_DURATION[1])
    assert horizon["knots"] == expected == plan.u.shape[0]
    assert horizon["knots_chosen_by"].startswith("duration")
    assert horizon["time_cap"] == pytest.approx(time_cap(horizon["estimated_duration"], None))
    # the estimate is close to the optimum (here the level flight at the vx bound)
    assert 0.7 * horizon["estimated_duration"] < plan.final_time < 1.3 * horizon["estimated_duration"]
    fixed = plan_trajectory(PVTOL, scenario(knots=12, max_time=30.0), TUBES)
    assert fixed.solved and fixed.u.shape[0] == 12 and fixed.horizon["knots_chosen_by"] == "scenario"
    assert fixed.horizon["time_cap"] == 30.0 and fixed.final_time <= 30.0 + 1e-6


def test_a_time_cap_below_the_fastest_flight_is_proven_infeasible():
    # 9.9 m at most sqrt(1.5^2 + 0.6^2) = 1.62 m/s: at least 6.1 s
    plan = plan_trajectory(PVTOL, scenario(max_time=5.0), TUBES)
    assert plan.status == "infeasible" and plan.proof == "time" and not plan.attempts
    assert "more than max_time 5 s" in plan.reason and "1.62 m/s" in plan.reason


def test_a_cap_the_optimiser_cannot_meet_is_reported_as_binding():
    plan = plan_trajectory(PVTOL, scenario(max_time=6.5), TUBES)  # above the bound, below what hover-to-hover allows
    assert plan.status == "solver_failed"
    assert "final time <= 6.5 s (max_time) (at the cap)" in plan.reason
    assert any(item["constraint"].startswith("final time") for a in plan.attempts for item in a["binding"])


def test_a_knot_far_from_the_fine_flight_gets_another_substep(monkeypatch):
    import tubeplan.planning.trajectory as trajectory

    monkeypatch.setattr(trajectory, "KNOT_MISMATCH", 1e-7)  # stricter than one RK4 step meets here
    plan = plan_trajectory(PVTOL, scenario(knots=20), TUBES)
    stages = [a["stage"] for a in plan.attempts]
    assert stages[0] == "certified tube" and "2 substeps" in stages
    if plan.solved:
        assert plan.substeps >= 2 and plan.horizon["knot_mismatch_m"] <= 1e-7
    else:
        assert "even with 4 substeps" in plan.reason
