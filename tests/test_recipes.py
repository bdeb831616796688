"""Recipes: every stage of one model in one file, run by `tubeplan train --recipe`."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tubeplan.certify.learning.trainer import TrainConfig
from tubeplan.certify.rccm.sdp import RCCMConfig
from tubeplan.cli import main
from tubeplan.recipes import RecipeError, parse_recipe, stage_configs, stage_verification

TINY = {
    "samples": 256,
    "batch_size": 128,
    "epochs": 1,
    "hidden": [16],
    "mining_samples": 0,
    "outputs": ["position", "input"],
}


def recipe_data(**changes):
    data = {
        "system": "pvtol",
        "model": "models/x.safetensors",
        "stages": [{"name": "start", **TINY}, {"name": "tail", **TINY, "objective": "tail"}],
    }
    data.update(changes)
    return data


def test_stages_chain_through_the_previous_output():
    recipe = parse_recipe(recipe_data(), "r.yaml")
    paths = [Path("runs/1-start.safetensors"), Path("models/x.safetensors")]
    first, second = stage_configs(recipe, "r.yaml", paths)
    assert isinstance(first, TrainConfig) and first.init_from is None
    assert second.init_from == str(paths[0]) and second.objective == "tail"
    assert stage_verification(recipe, 0).samples == 20_000 and stage_verification(recipe, 0).falsifier_starts == 0
    last = stage_verification(recipe, 1)
    assert last.samples == 1_000_000 and last.falsifier_starts == 10_000


def test_a_stage_may_name_its_own_start_and_an_rccm_stage_needs_none():
    data = recipe_data(
        stages=[
            {"name": "sdp", "method": "rccm", "degree": 2, "grid": 3},
            {"name": "from-shipped", **TINY, "init_from": "models/pvtol_nnrccm_position_input.safetensors"},
        ]
    )
    recipe = parse_recipe(data, "r.yaml")
    sdp, learned = stage_configs(recipe, "r.yaml", [Path("a"), Path("b")])
    assert isinstance(sdp, RCCMConfig)
    assert learned.init_from == "models/pvtol_nnrccm_position_input.safetensors"


@pytest.mark.parametrize(
    "data, message",
    [
        ([1, 2], "expected a mapping"),
        (recipe_data(stages=[]), "either stages or certificates"),
        (recipe_data(stages=[{"name": "a", **TINY}, {"name": "a", **TINY}]), "repeated: a"),
        (recipe_data(stages=[{"name": "bad name!", **TINY}]), "field 'stages.0.name'"),
        (recipe_data(extra=1), "field 'extra'"),
    ],
)
def test_recipe_errors_name_the_field(data, message):
    with pytest.raises(RecipeError, match=message) as caught:
        parse_recipe(data, "r.yaml")
    assert str(caught.value).startswith("r.yaml: ")


@pytest.mark.parametrize(
    "stages, message",
    [
        ([{"name": "a", **TINY, "epochs": -1}], r"stage 1 \('a'\): field 'epochs'"),
        ([{"name": "a", **TINY, "init_from": "previous"}], "the first stage has no previous stage"),
        ([{"name": "a", **TINY}, {"name": "b", **TINY, "output_weights": {"vz": 2.0}}], r"stage 2 \('b'\).*vz"),
        ([{"name": "a", **TINY, "system": "quadrotor"}], "the recipe is for 'pvtol'"),
    ],
)
def test_stage_errors_name_the_stage_and_field(stages, message):
    recipe = parse_recipe(recipe_data(stages=stages), "r.yaml")
    with pytest.raises(RecipeError, match=message):
        stage_configs(recipe, "r.yaml", [Path(f"s{k}") for k in range(len(stages))])


@pytest.mark.slow
def test_train_recipe_runs_every_stage_and_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    data = recipe_data(model=str(tmp_path / "out" / "model.safetensors"))
    data["stages"][0]["verify"] = {"samples": 1000, "falsifier_starts": 0}
    data["stages"][1]["verify"] = {"samples": 1000, "falsifier_starts": 8, "falsifier_iters": 2}
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(data))
    assert main(["train", "--recipe", "r.yaml"]) == 0
    out = capsys.readouterr().out
    assert "stage 1/2 'start': training into runs/recipes/r/1-start.safetensors" in out
    assert "stage 2/2 'tail': done" in out
    assert (tmp_path / "out" / "model.safetensors").exists()
    from tubeplan.certify.models.model_file import load_model

    final = load_model(tmp_path / "out" / "model.safetensors")
    assert final.record.config["init_from"] == str(Path("runs/recipes/r/1-start.safetensors"))
    assert final.record.verification.falsifier.settings["starts"] == 8
    assert main(["train", "--recipe", "r.yaml", "--resume"]) == 0
    again = capsys.readouterr().out
    assert "stage 1/2 'start': reusing" in again and "stage 2/2 'tail': reusing" in again


def test_train_recipe_bad_input_is_one_line(tmp_path, capsys):
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(recipe_data(stages=[{"name": "a", **TINY, "lam": -1}])))
    assert main(["train", "--recipe", str(tmp_path / "r.yaml")]) != 0
    err = capsys.readouterr().err
    assert "r.yaml: stage 1 ('a'): field 'lam'" in err and "Traceback" not in err
    assert main(["train", "--recipe", str(tmp_path / "missing.yaml")]) != 0
    assert "missing.yaml: recipe file not found" in capsys.readouterr().err
    assert main(["train"]) != 0
    assert "train needs SYSTEM and --out (or --recipe FILE)" in capsys.readouterr().err


def _shipped_recipes():
    from tubeplan.evaluate.model_table import load_recipes
    from tubeplan.files import PROJECT_ROOT

    return load_recipes(PROJECT_ROOT / "recipes", PROJECT_ROOT), PROJECT_ROOT


def test_from_scratch_prepends_the_chain_that_makes_the_starting_model():
    from tubeplan.recipes import from_scratch

    recipes, root = _shipped_recipes()
    name = "recipes/pvtol_nnrccm_states_xcert.yaml"
    own = recipes[name]
    chain = from_scratch(own, name, recipes, root)
    lengths = [
        len(recipes[f"recipes/{r}.yaml"].stages) for r in ("pvtol_nnccm_position", "pvtol_nnrccm_position_input_cegis")
    ]
    lengths.append(len(recipes["recipes/pvtol_nnrccm_states_cegis.yaml"].stages))
    assert len(chain.stages) == sum(lengths) + len(own.stages)
    assert chain.stages[0].name == "pvtol_nnccm_position.nnccm" and "init_from" not in chain.stages[0].settings()
    assert [s.name for s in chain.stages[-len(own.stages) :]] == [s.name for s in own.stages]
    assert chain.model == own.model
    # every stage after the first chains from the one before it: no stage reads a shipped model
    paths = [Path(f"runs/x/{k}.safetensors") for k in range(len(chain.stages))]
    configs = stage_configs(chain, name, paths)
    assert configs[0].init_from is None
    assert all(c.init_from == str(paths[k]) for k, c in enumerate(configs[1:]))
    # a maker's last stage keeps the full verification its own recipe gave it
    states_last = sum(lengths) - 1
    assert stage_verification(chain, states_last).samples == 1_000_000
    # the final stage is the recipe's own, unchanged
    assert chain.stages[-1].settings() == own.stages[-1].settings()


def test_from_scratch_leaves_a_recipe_that_starts_from_nothing_and_refuses_a_loop(tmp_path):
    from tubeplan.recipes import from_scratch

    recipes, root = _shipped_recipes()
    name = "recipes/pvtol_nnccm_position.yaml"
    assert from_scratch(recipes[name], name, recipes, root) is recipes[name]
    a = parse_recipe(
        recipe_data(model="models/a.safetensors", stages=[{"name": "s", **TINY, "init_from": "models/b.safetensors"}]),
        "a.yaml",
    )
    b = parse_recipe(
        recipe_data(model="models/b.safetensors", stages=[{"name": "s", **TINY, "init_from": "models/a.safetensors"}]),
        "b.yaml",
    )
    with pytest.raises(RecipeError, match="start from each other"):
        from_scratch(a, "a.yaml", {"a.yaml": a, "b.yaml": b}, tmp_path)


def test_train_recipe_dry_run_lists_the_chain_without_training(capsys):
    from tubeplan.files import PROJECT_ROOT

    recipe = str(PROJECT_ROOT / "recipes" / "pvtol_nnrccm_position_cegis.yaml")
    assert main(["train", "--recipe", recipe, "--from-scratch", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "7 stages for pvtol" in out and "1. pvtol_nnccm_position.nnccm: from nothing" in out
    assert "7. cegis-strong" in out and "models/pvtol_nnrccm_position_cegis.safetensors" in out


def combining_recipe(tmp_path: Path, **changes) -> Path:
    """A shared certificate (controller and metric, one tiny epoch) and an input metric of its own
    for that controller, each a recipe of its own, and the recipe that combines them."""
    shared = tmp_path / "shared.safetensors"
    checks = {"samples": 1000, "falsifier_starts": 8, "falsifier_iters": 2}
    (tmp_path / "shared.yaml").write_text(
        yaml.safe_dump(recipe_data(model=str(shared), stages=[{"name": "s", **TINY, "verify": checks}]))
    )
    own = {"name": "m", **TINY, "outputs": ["input"], "train_controller": False, "init_from": str(shared)}
    (tmp_path / "own.yaml").write_text(
        yaml.safe_dump(recipe_data(model=str(tmp_path / "own.safetensors"), stages=[own | {"verify": checks}]))
    )
    data = {
        "system": "pvtol",
        "model": str(tmp_path / "combined.safetensors"),
        "certificates": {"shared": "shared.yaml", "input": "own.yaml"},
        "verify": {"samples": 2000, "falsifier_starts": 16, "falsifier_iters": 2},
    } | changes
    (tmp_path / "combined.yaml").write_text(yaml.safe_dump(data, sort_keys=False))  # the order is the recipe's
    return tmp_path / "combined.yaml"


@pytest.mark.slow
def test_a_recipe_of_certificates_trains_each_verifies_each_and_combines(tmp_path, monkeypatch, capsys, recipe_checker):
    from tubeplan.certify.models.model_file import load_model

    monkeypatch.chdir(tmp_path)
    assert main(["train", "--recipe", str(combining_recipe(tmp_path))]) == 0
    out = capsys.readouterr().out
    assert out.index("certificate 'shared'") < out.index("certificate 'input'") < out.index("combined:")
    combined = load_model(tmp_path / "combined.safetensors")
    assert list(combined.certificates) == ["shared", "input"]
    for name, view in combined.certificates.items():
        # each certificate is verified with the combining recipe's settings, not its own recipe's
        assert view.record.verification.samples == 2000, name
        assert view.record.verification.falsifier.settings["starts"] == 16, name
        assert view.record.tube_budget == 0.0
    assert combined.tubes["input"].alpha == min(v.tubes["input"].alpha for v in combined.certificates.values())
    # the certificates' own files are the ones their recipes name, written before the combination
    assert (tmp_path / "shared.safetensors").exists() and (tmp_path / "own.safetensors").exists()
    assert main(["train", "--recipe", str(tmp_path / "combined.yaml"), "--resume"]) == 0
    again = capsys.readouterr().out
    assert "stage 1/1 's': reusing" in again and "stage 1/1 'm': reusing" in again
    # scripts/check_recipes.py: each certificate's record against the recipe that makes it
    from tubeplan.evaluate.model_table import read_record

    recipe = parse_recipe(yaml.safe_load((tmp_path / "combined.yaml").read_text()), "combined.yaml")
    record = read_record(tmp_path / "combined.safetensors")
    comparison = recipe_checker.compare_certificates(recipe, record, "combined.yaml", tmp_path)
    assert comparison.ok and "combined.safetensors (2 certificates): match" in comparison.line()
    own = yaml.safe_load((tmp_path / "own.yaml").read_text())
    own["stages"][0]["epochs"] = 2
    (tmp_path / "own.yaml").write_text(yaml.safe_dump(own))
    changed = recipe_checker.compare_certificates(recipe, record, "combined.yaml", tmp_path)
    assert changed.mismatches["input.epochs"] == (2, 1) and "shared.epochs" not in changed.mismatches
    stricter = recipe.model_copy(update={"verify": recipe.verify.model_copy(update={"samples": 3000})})
    assert recipe_checker.compare_certificates(stricter, record, "combined.yaml", tmp_path).mismatches[
        "shared.verify.samples"
    ] == (3000, 2000)


def test_a_recipe_of_certificates_dry_run_lists_each_and_the_combination(tmp_path, capsys):
    path = combining_recipe(tmp_path)
    assert main(["train", "--recipe", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "certificate 'shared'" in out and "certificate 'input'" in out
    assert "then each of shared, input verified on 2,000 samples, 16 falsifier starts" in out
    assert not (tmp_path / "combined.safetensors").exists()
    # --from-scratch runs the chain the certificates share once, into its own file
    assert main(["train", "--recipe", str(path), "--dry-run", "--from-scratch"]) == 0
    out = capsys.readouterr().out
    assert out.count("shared.yaml: 1 stage for pvtol") == 1 and out.count("own.yaml: 1 stage for pvtol") == 1
    assert out.index("shared.yaml: 1 stage") < out.index("certificate 'input'")


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"certificates": {"shared": "missing.yaml", "input": "own.yaml"}}, "field 'certificates.shared': no recipe"),
        ({"certificates": {"shared": "shared.yaml", "input": "combined.yaml"}}, "combines certificates itself"),
        ({"certificates": {"shared": "shared.yaml"}}, "name at least two"),
        ({"stages": [{"name": "a", **TINY}]}, "either stages or certificates"),
        ({"certificates": {"a b": "shared.yaml", "input": "own.yaml"}}, "certificate name 'a b'"),
    ],
)
def test_a_bad_recipe_of_certificates_is_one_line_naming_the_field(tmp_path, capsys, changes, message):
    path = combining_recipe(tmp_path, **changes)
    assert main(["train", "--recipe", str(path), "--dry-run"]) != 0
    err = capsys.readouterr().err
    assert message in err and str(path) in err and "Traceback" not in err


def test_verify_at_the_top_belongs_to_a_recipe_of_certificates():
    with pytest.raises(RecipeError, match="'verify' at the top belongs to a recipe of certificates"):
        parse_recipe(recipe_data(verify={"samples": 10}), "r.yaml")


def test_the_models_page_says_what_a_recipe_of_certificates_combines(tmp_path):
    from tubeplan.evaluate.model_table import render_recipe

    recipe = parse_recipe(yaml.safe_load(combining_recipe(tmp_path).read_text()), "recipes/combined.yaml")
    lines = render_recipe("combined", {"recipes/combined.yaml": recipe})
    assert lines[0] == "    tubeplan train --recipe recipes/combined.yaml"
    text = " ".join(lines[2:])
    assert "2 certificates of one controller (shared from `shared.yaml`, input from `own.yaml`)" in text
    assert "verified on 2,000 samples and 16 falsifier starts, then combined" in text


def test_makers_lists_the_chain_a_recipe_starts_from_first_one_first(tmp_path):
    from tubeplan.recipes import makers

    def made(name, start=None):
        stage = {"name": "s", **TINY} | ({"init_from": f"m/{start}.safetensors"} if start else {})
        return parse_recipe(recipe_data(model=f"m/{name}.safetensors", stages=[stage]), f"{name}.yaml")

    recipes = {"a.yaml": made("a"), "b.yaml": made("b", "a"), "c.yaml": made("c", "b")}
    assert [name for name, _ in makers(recipes["c.yaml"], "c.yaml", recipes, tmp_path)] == ["a.yaml", "b.yaml"]
    assert makers(recipes["a.yaml"], "a.yaml", recipes, tmp_path) == []
    looped = recipes | {"a.yaml": made("a", "c")}
    with pytest.raises(RecipeError, match="start from each other"):
        makers(looped["c.yaml"], "c.yaml", looped, tmp_path)
