"""The model naming scheme (tubeplan.model_names): every shipped model is named for what its record
says it is, and every earlier name still opens its file."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tubeplan.evaluate.model_table import read_record
from tubeplan.model_names import ALIASES, current_name, resolve_model_path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
SYSTEM_COMPONENTS = {"neural_lander_ground_effect", "rope_dynamics"}
SCHEME = re.compile(
    r"^(?P<system>pvtol|quadrotor|neural_lander|two_link_arm|rope)_(?P<method>nnccm|nnrccm|rccm)_"
    r"(?P<outputs>position_input|position|states)(_(?P<variant>rate\d+|short|cegis|xcert|tail|corrected))?$"
)
SHIPPED = sorted(p for p in MODELS.glob("*.safetensors") if p.stem not in SYSTEM_COMPONENTS)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_a_shipped_name_says_what_the_record_says(path):
    match = SCHEME.match(path.stem)
    assert match, f"{path.stem} does not follow system_method_outputs[_variant]"
    record = read_record(path)
    config = record["config"]
    assert match["system"] == record["system"]
    assert match["method"] == config.get("method", "nnrccm")
    outputs = config.get("outputs", ["position"])
    expected = {"position": ["position"], "position_input": ["position", "input"]}.get(match["outputs"])
    if expected is None:  # states: position, input and state rows beyond them
        assert outputs[:2] == ["position", "input"] and len(outputs) > 2
    else:
        assert outputs == expected
    if match["variant"] and match["variant"].startswith("rate"):
        assert float(config["lam"]) == pytest.approx(float(match["variant"][4:]))
    recipe = ROOT / "recipes" / f"{path.stem}.yaml"
    assert recipe.is_file(), f"{path.stem}: no recipe of the same name"


def test_every_earlier_name_opens_the_file_of_its_name_now():
    assert len(set(ALIASES.values())) == len(ALIASES)  # no two old names share a file
    for old, new in ALIASES.items():
        assert (MODELS / f"{new}.safetensors").is_file(), new
        assert resolve_model_path(MODELS / f"{old}.safetensors") == MODELS / f"{new}.safetensors"
        assert resolve_model_path(ROOT / "recipes" / f"{old}.yaml") == ROOT / "recipes" / f"{new}.yaml"
        assert current_name(old) == new
    assert current_name("my_model") == "my_model"
    assert resolve_model_path("nowhere/pvtol_nnrccm_p.safetensors") == Path("nowhere/pvtol_nnrccm_p.safetensors")


def test_an_old_name_loads_and_plans(tmp_path):
    from tubeplan.certify.models.model_file import load_model
    from tubeplan.cli import main

    model = load_model(MODELS / "pvtol_nnrccm_p_xcert.safetensors")
    assert model.system.name == "pvtol" and "position" in model.tubes
    scenario = tmp_path / "old.yaml"
    scenario.write_text(
        "name: old-name\nworkspace: {x: [0, 4], z: [0, 3]}\nstart: {position: [0.5, 1.5]}\n"
        "goal: {position: [3.5, 1.5], tolerance: 0.1}\nsigma: 0.1\n"
        f"model: {MODELS / 'pvtol_nnrccm_p_xcert.safetensors'}\nclosed_loop: {{runs: 2}}\n"
    )
    assert main(["plan", str(scenario), "--out", str(tmp_path / "out")]) == 0
    assert "pvtol_nnrccm_states_xcert" in (tmp_path / "out" / "plan.json").read_text()
