"""The method table (tubeplan.certify.methods): every row resolves to its parts, the parts agree
with the row, and an unknown method is an error that names the field."""

from __future__ import annotations

import json

import pytest

from tubeplan.certify.methods import METHODS, get_method, make_config, method_of_record


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_row_resolves_and_its_config_carries_its_name(name):
    method = METHODS[name]
    config = make_config({"system": "pvtol", "method": name})
    assert type(config) is method.config_class() and config.method == name
    for part in ("fit", "load", "tensors"):
        assert callable(method.part(part))
    assert method_of_record({"config": {"method": name}}) is method


def test_the_default_and_the_kinds():
    assert get_method(None).name == "nnrccm" and method_of_record({}).name == "nnrccm"
    assert not get_method("rccm").learned and get_method("nnccm").checkpoints
    assert get_method("nnrccm_gain").experimental and not get_method("nnrccm_gain").checkpoints
    with pytest.raises(ValueError, match="unknown method 'sos'; known: nnrccm, nnccm, rccm, nnrccm_gain"):
        get_method("sos")


def test_an_unknown_method_is_named_in_a_recipe_and_a_model_file(tmp_path):
    from safetensors.torch import save

    from tubeplan.certify.models.model_file import ModelFileError, load_model
    from tubeplan.recipes import RecipeError, parse_recipe, stage_configs

    recipe = parse_recipe(
        {"system": "pvtol", "model": "m.safetensors", "stages": [{"name": "a", "method": "sos"}]}, "r.yaml"
    )
    with pytest.raises(RecipeError, match=r"r.yaml: stage 1 \('a'\): field 'method': unknown method 'sos'"):
        stage_configs(recipe, "r.yaml", [tmp_path / "a.safetensors"])
    import torch

    path = tmp_path / "foreign.safetensors"
    record = {"format": "tubeplan-model/1", "system": "pvtol", "config": {"method": "sos"}}
    path.write_bytes(save({"x": torch.zeros(1)}, metadata={"tubeplan": json.dumps(record)}))
    with pytest.raises(ModelFileError, match="field 'config.method': unknown method 'sos'"):
        load_model(path)
