"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tubeplan.certify.learning.networks import DualMetric, TrackingController
from tubeplan.certify.models.model_file import LearnedModel, save_model
from tubeplan.certify.models.values import model_record
from tubeplan.systems import get_system

REPOSITORY = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _run_from_the_repository_root(monkeypatch):
    """Shipped files are named as users name them (models/..., scenarios/...), relative to the
    repository: every test runs from its root, whatever folder pytest was started in."""
    monkeypatch.chdir(REPOSITORY)


@pytest.fixture(scope="session")
def fixture_model(tmp_path_factory):
    """A PVTOL model file with small networks and tube values set by hand: it exercises the
    planner's and the batch's mechanics; it is not a certified model."""
    pvtol = get_system("pvtol")
    torch.manual_seed(0)
    model = LearnedModel(
        pvtol,
        DualMetric(pvtol, 0.1, (8,)).double(),
        TrackingController(pvtol, (8,)).double(),
        0.5,
        1.0,
        0.1,
        model_record(
            pvtol,
            {
                "config": {"hidden": [8], "method": "nnrccm"},
                "tubes": {
                    "position": {"alpha": 0.3},
                    "input": {"alpha": 0.3},
                    "phi": {"alpha": 0.2},
                    "vx": {"alpha": 0.5},
                    "vz": {"alpha": 0.4},
                    "phidot": {"alpha": 2.0},
                },
            },
        ),
    )
    path = tmp_path_factory.mktemp("model") / "fixture.safetensors"
    save_model(path, model)
    return path


@pytest.fixture
def disc_scenario():
    """A factory of the one-disc scene the planner tests share: start (0, 0), goal (10, 0), a
    disc of radius 1 at (5, 0.3) (nearer the top edge, so passing below is shorter); keyword
    arguments are planner settings."""
    from tubeplan.scenario import parse_scenario

    def make(**planner):
        data = {
            "name": "disc",
            "workspace": {"x": [-1.0, 11.0], "z": [-4.0, 3.0]},
            "start": {"position": [0.0, 0.0]},
            "goal": {"position": [10.0, 0.0], "tolerance": 0.1},
            "obstacles": [{"type": "circle", "center": [5.0, 0.3], "radius": 1.0}],
            "vehicle_radius": 0.05,
            "planner": {"seed": 0, **planner},
        }
        return parse_scenario(data, "disc.yaml")

    return make


@pytest.fixture(scope="session")
def recipe_checker():
    """``scripts/check_recipes.py`` as a module (a script, not part of the package)."""
    import importlib.util
    import sys

    path = Path(__file__).resolve().parents[1] / "scripts" / "check_recipes.py"
    spec = importlib.util.spec_from_file_location("check_recipes", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module
