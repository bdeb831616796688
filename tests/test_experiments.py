"""The research probes under experiments/ run (a smoke test); their figures are not pinned here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBES = sorted((ROOT / "experiments").glob("*.py"))


def _run(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *arguments], capture_output=True, text=True, timeout=300, cwd=ROOT)


@pytest.mark.parametrize("probe", PROBES, ids=[p.name for p in PROBES])
def test_each_probe_prints_its_usage(probe):
    done = _run(str(probe))
    assert done.returncode in (0, 2), done.stderr
    assert "experiments/" in done.stdout + done.stderr  # its usage names how to run it


@pytest.mark.slow
def test_a_rope_probe_runs_to_the_end():
    done = _run("experiments/rope_certificate_probes.py", "modes")
    assert done.returncode == 0, done.stderr
    assert "slowest closed-loop decay" in done.stdout


EXPERIMENT_RECIPES = sorted((ROOT / "experiments").glob("**/*.yaml"))


@pytest.mark.parametrize("path", EXPERIMENT_RECIPES, ids=[p.name for p in EXPERIMENT_RECIPES])
def test_each_experiment_recipe_is_a_valid_recipe(path):
    """The probes' recipes parse and build every stage's config (nothing is trained)."""
    import yaml

    from tubeplan.recipes import certificate_recipe_path, parse_recipe, stage_configs

    recipe = parse_recipe(yaml.safe_load(path.read_text()), str(path))
    if recipe.combines:  # each certificate's recipe is one of these files, checked on its own
        for named in recipe.certificates.values():
            own = certificate_recipe_path(path, named, ROOT)
            assert own.exists() and own.is_relative_to(ROOT / "experiments"), named
            assert not parse_recipe(yaml.safe_load(own.read_text()), named).combines
    else:
        configs = stage_configs(recipe, str(path), [Path(f"stage{i}.safetensors") for i in range(len(recipe.stages))])
        assert len(configs) == len(recipe.stages) >= 1
    assert str(recipe.model).startswith("runs/"), "a probe writes under runs/, never into models/"
