"""The planning adapter: the transcription reads position, attitude and body velocities from
the system definition, refuses a system without one, and plans another planar system (a point
mass with inertial velocities, no attitude) without any change to the solver."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tubeplan.evaluate.plan_run import run_plan
from tubeplan.planning.adapter import PlanningAdapterError, planning_adapter
from tubeplan.planning.trajectory import PlanningTubes, dense_states, plan_trajectory
from tubeplan.scenario import ScenarioError, parse_scenario
from tubeplan.systems import get_system
from tubeplan.systems.base import Box, ControlAffineSystem, as_float_array


def test_pvtol_adapter_indices_come_from_its_definition():
    adapter = planning_adapter(get_system("pvtol"))
    assert adapter.position == (0, 1) and adapter.attitude == 2 and adapter.body_velocity == (3, 4)
    assert adapter.attitude_rate == 5
    assert adapter.describe() == {
        "system": "pvtol",
        "position": ["px", "pz"],
        "attitude": "phi",
        "body_velocity": ["vx", "vz"],
        "attitude_rate": "phidot",
    }
    # p' = R(phi) v_body: a body velocity along x at phi = 0.3 moves the vehicle up and right
    np.testing.assert_allclose(
        adapter.body_from_inertial(np.array([np.cos(0.3), np.sin(0.3)]), 0.3), [1.0, 0.0], atol=1e-12
    )


def test_a_system_without_an_adapter_is_refused_with_its_name():
    with pytest.raises(PlanningAdapterError, match="system 'quadrotor' has no planning adapter"):
        planning_adapter(get_system("quadrotor"))
    scenario = parse_scenario(
        {
            "name": "q",
            "workspace": {"x": [-1, 9], "z": [-3, 3]},
            "start": {"position": [0, 0]},
            "goal": {"position": [8, 0]},
        },
        "q.yaml",
    )
    model = SimpleNamespace(system=get_system("quadrotor"))
    with pytest.raises(ScenarioError, match="q.yaml: the model's system cannot be planned: system 'quadrotor'"):
        run_plan(scenario, model, None, "q.yaml")


class PointMass(ControlAffineSystem):
    """A planar point mass: positions and inertial velocities, accelerations as inputs."""

    name = "point_mass"
    description = "planar point mass"
    state_names = ("x", "z", "vx", "vz")
    input_names = ("ax", "az")
    disturbance_dim = 1
    position_states = ("x", "z")
    X = Box([-100.0, -100.0, -1.0, -1.0], [100.0, 100.0, 1.0, 1.0])
    U = Box([-1.0, -1.0], [1.0, 1.0])
    X0 = Box([0.0] * 4, [0.0] * 4)
    Xe0 = Box([-0.1] * 4, [0.1] * 4)
    equilibrium_state = as_float_array([0.0] * 4)
    planning = {"position": ("x", "z"), "attitude": None, "body_velocity": ("vx", "vz"), "attitude_rate": None}

    def _f(self, x, ops):
        return [x[2], x[3], 0.0, 0.0]

    def _B(self, x, ops):
        return [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]

    def _Bw(self, x, ops):
        return [[0.0], [0.0], [1.0], [0.0]]


def test_another_planar_system_plans_through_its_adapter():
    system = PointMass()
    scenario = parse_scenario(
        {
            "name": "point",
            "workspace": {"x": [-1.0, 9.0], "z": [-3.0, 3.0]},
            "start": {"position": [0.0, 0.0]},
            "goal": {"position": [8.0, 0.0], "tolerance": 0.1},
            "obstacles": [{"type": "circle", "center": [4.0, 0.2], "radius": 0.8}],
            "planner": {"seed": 0},
        },
        "p.yaml",
    )
    tubes = PlanningTubes(position=0.2, input=0.1, states={"vx": 0.2, "vz": 0.2})
    plan = plan_trajectory(system, scenario, tubes)
    assert plan.solved, plan.reason
    assert np.all(np.abs(plan.x[:, 2:]) <= 0.8 + 1e-6) and np.all(np.abs(plan.u) <= 0.9 + 1e-6)
    dense = dense_states(system, plan.x, plan.u, plan.final_time, 20)
    assert np.min(np.hypot(dense[:, 0] - 4.0, dense[:, 1] - 0.2)) >= 0.8 + 0.2 - 1e-4
    assert "attitude_reversals" not in plan.smoothness  # no attitude to reverse
