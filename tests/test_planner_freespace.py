"""Fast honest failures and seed routes: proofs of infeasibility from the inflated free space
(separated, a gap narrower than the inflated vehicle plus the clearance margin, an end whose tube
does not fit) without any search, and OMPL seeds of different homotopy, shortest first."""

from __future__ import annotations

import numpy as np
import pytest

from tubeplan.planning.freespace import analyse_free_space
from tubeplan.planning.seed import same_homotopy, seed_paths, winding_numbers
from tubeplan.planning.trajectory import PlanningTubes, plan_trajectory
from tubeplan.scenario import parse_scenario
from tubeplan.systems import get_system

PVTOL = get_system("pvtol")
TUBES = PlanningTubes(position=0.3, input=0.3, states={"phi": 0.2, "vx": 0.5, "vz": 0.4, "phidot": 2.0})


def gap(width: float, margin: float = 0.05, vehicle_radius: float = 0.1):
    """A wall at x = 5 with one opening of ``width`` centred at z = 0."""
    return parse_scenario(
        {
            "name": "gap",
            "workspace": {"x": [-1.0, 11.0], "z": [-4.0, 4.0]},
            "start": {"position": [0.0, 0.0]},
            "goal": {"position": [10.0, 0.0], "tolerance": 0.1},
            "obstacles": [
                {"type": "box", "min": [4.6, -4.0], "max": [5.4, -width / 2]},
                {"type": "box", "min": [4.6, width / 2], "max": [5.4, 4.0]},
            ],
            "vehicle_radius": vehicle_radius,
            "planner": {"seed": 0, "clearance_margin": margin},
        },
        "gap.yaml",
    )


INFLATION = TUBES.position + 0.1  # 0.4 m: the gap must be wider than 0.8 m, and 0.9 m with the margin


@pytest.mark.parametrize("width, proof", [(0.7, "separated"), (0.85, "narrow"), (1.0, None)])
def test_gap_width_against_the_inflated_vehicle_and_the_margin(width, proof):
    space = analyse_free_space(gap(width), INFLATION, 0.05)
    assert space.proof == proof
    assert space.connected == (proof is None)


def test_a_gap_narrower_than_vehicle_and_margin_is_proven_without_search():
    plan = plan_trajectory(PVTOL, gap(0.85), TUBES)
    assert plan.status == "infeasible" and plan.proof == "narrow"
    assert plan.attempts == []  # no OMPL run, no Ipopt solve
    assert "0.45 m (tube + vehicle radius 0.4 + clearance margin 0.05)" in plan.reason
    assert "narrower than 0.9 m" in plan.reason
    # the same gap with a smaller margin leaves room: then it plans
    wider = plan_trajectory(PVTOL, gap(0.85, margin=0.01), TUBES)
    assert wider.solved, wider.reason
    assert wider.min_clearance >= INFLATION - 1e-4


def test_separated_and_ends_that_do_not_fit():
    plan = plan_trajectory(PVTOL, gap(0.7), TUBES)
    assert plan.status == "infeasible" and plan.proof == "separated"
    assert "separate the start from the goal" in plan.reason
    scenario = parse_scenario(
        {
            "name": "edge",
            "workspace": {"x": [-0.2, 10.0], "z": [-2.0, 2.0]},
            "start": {"position": [0.0, 0.0]},
            "goal": {"position": [9.0, 0.0]},
        },
        "e.yaml",
    )
    plan = plan_trajectory(PVTOL, scenario, TUBES)  # 0.2 m from the workspace edge, inflation 0.3
    assert plan.status == "infeasible" and plan.proof == "start" and "start's tube does not fit" in plan.reason


def test_winding_numbers_and_homotopy():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    assert winding_numbers(square, np.array([[1.0, 1.0], [3.0, 1.0]])).tolist() == [1, 0]
    assert winding_numbers(square[::-1], np.array([[1.0, 1.0]])).tolist() == [-1]
    above = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    below = np.array([[0.0, 0.0], [1.0, -1.0], [2.0, 0.0]])
    above_too = np.array([[0.0, 0.0], [0.5, 2.0], [2.0, 0.0]])
    hole = np.array([[1.0, 0.0]])
    assert not same_homotopy(above, below, hole)
    assert same_homotopy(above, above_too, hole)


def test_seed_routes_are_distinct_homotopies_shortest_first(disc_scenario):
    # one disc on the straight line, nearer to the top edge: going below is shorter
    scenario = disc_scenario()
    space = analyse_free_space(scenario, 0.3, 0.05)
    routes = seed_paths((0.0, 0.0), (10.0, 0.0), space.free_margin, ("RRTConnect",), 0.5, seed=0, count=8)
    assert len(routes) == 2
    assert routes[0].length <= routes[1].length
    assert not same_homotopy(routes[0].points, routes[1].points, np.array([[5.0, 0.3]]))
    assert np.min(routes[0].points[:, 1]) < 0.3 - 1.0  # the shorter route passes below the disc
    again = seed_paths((0.0, 0.0), (10.0, 0.0), space.free_margin, ("RRTConnect",), 0.5, seed=0, count=8)
    assert all(np.array_equal(a.points, b.points) for a, b in zip(routes, again))  # seeded
