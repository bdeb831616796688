"""The shipped recipes: each reproduces the config its model file records (no training here), every
shipped model has one, and models/README.md is what `tubeplan models-readme` generates."""

from __future__ import annotations

from pathlib import Path

import pytest

from tubeplan.cli import main
from tubeplan.evaluate.model_table import load_recipes, load_records, models_readme, read_record

ROOT = Path(__file__).resolve().parents[1]


RECIPES = load_recipes(ROOT / "recipes", ROOT)


@pytest.mark.parametrize("source", sorted(RECIPES))
def test_each_recipe_reproduces_its_models_recorded_config(source, recipe_checker):
    recipe = RECIPES[source]
    record = read_record(ROOT / recipe.model)
    assert record is not None, f"{recipe.model}: no tubeplan record"
    if recipe.combines:
        comparison = recipe_checker.compare_certificates(recipe, record, source, ROOT)
    else:
        comparison = recipe_checker.compare(recipe, record, source)
    assert comparison.ok, comparison.line()


def test_every_shipped_model_has_a_recipe_except_the_ground_effect_network(recipe_checker):
    made = {Path(recipe.model).name for recipe in RECIPES.values()}
    shipped = {path.name for path in (ROOT / "models").glob("*.safetensors")}
    components = {name for name in shipped if read_record(ROOT / "models" / name) is None}
    # system components: the lander's ground-effect network and the learned rope's dynamics
    assert components == {"neural_lander_ground_effect.safetensors", "rope_dynamics.safetensors"}
    assert shipped - components - made == set()
    assert made <= shipped
    comparisons, orphans = recipe_checker.check(ROOT)
    assert orphans == [] and all(c.ok for c in comparisons), "\n".join(c.line() for c in comparisons)


def test_a_recipe_that_departs_from_the_record_is_a_mismatch(recipe_checker):
    source = "recipes/pvtol_nnrccm_position_input.yaml"
    recipe = RECIPES[source].model_copy(deep=True)
    setattr(recipe.stages[-1], "epochs", 11)
    record = read_record(ROOT / recipe.model)
    comparison = recipe_checker.compare(recipe, record, source)
    assert not comparison.ok and comparison.mismatches["epochs"] == (11, 10)
    assert "MISMATCH epochs: recipe 11, recorded 10" in comparison.line()
    # a field the record predates: assumed at its default, a mismatch when the recipe sets it
    older = {**record, "config": {k: v for k, v in record["config"].items() if k != "q_weight"}}
    assert "q_weight" in recipe_checker.compare(RECIPES[source], older, source).defaults_assumed
    setattr(recipe.stages[-1], "epochs", 10)
    setattr(recipe.stages[-1], "q_weight", 2.0)
    assert recipe_checker.compare(recipe, older, source).mismatches["q_weight"] == (2.0, "<not recorded>")


def test_models_readme_is_generated_from_the_records():
    records = load_records(ROOT / "models")
    template = (ROOT / "models" / "README.template.md").read_text()
    generated = models_readme(records, RECIPES, template)
    assert (ROOT / "models" / "README.md").read_text() == generated, (
        "models/README.md is stale: run `tubeplan models-readme`"
    )
    assert main(["models-readme", "--check"]) == 0


def test_models_readme_tables_come_from_the_record():
    records = load_records(ROOT / "models")
    record = records["pvtol_nnrccm_position_input_cegis"].to_data()
    tubes = record["verification"]["tubes"]
    edited = {
        **records,
        "pvtol_nnrccm_position_input_cegis": {
            **record,
            "verification": {
                **record["verification"],
                "tubes": {
                    **tubes,
                    "position": {**tubes["position"], "0.0": {**tubes["position"]["0.0"], "alpha": 9.87}},
                },
            },
        },
    }
    template = "<!-- generated: budget-0 table -->\n\n<!-- generated: tubes pvtol_nnrccm_position_input_cegis -->\n"
    text = models_readme(
        {"pvtol_nnrccm_position_input_cegis": edited["pvtol_nnrccm_position_input_cegis"]}, RECIPES, template
    )
    assert "| budget 0 (10^6 samples and the falsifier) | 9.87 | 1.19 |" in text
    assert (
        "| pvtol_nnrccm_position_input_cegis | **9.87 / 1.19** (samples and falsifier points; no proof) | 0 |" in text
    )
    assert "sigma_c (from the budget-0 tubes): **0.131**" in text
    with pytest.raises(ValueError, match="no model record for missing_model"):
        models_readme(records, RECIPES, "<!-- generated: tubes missing_model -->\n")
