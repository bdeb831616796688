"""The README's front door stays short and its model table stays true to the records."""

from __future__ import annotations

import re
from pathlib import Path

from tubeplan.evaluate.model_table import load_recipes, load_records, model_rows

ROOT = Path(__file__).resolve().parent.parent


def test_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    assert "bash scripts/setup.sh" in text and ".venv/bin/python -m pytest -q" in text
    for link in re.findall(r"\]\(([^)#]+)\)", text):
        assert (ROOT / link).exists(), f"README links to a missing file: {link}"


def test_readme_model_table_matches_the_records():
    text = (ROOT / "README.md").read_text()
    table = text.split("<!-- models:begin -->")[1].split("<!-- models:end -->")[0]
    rows = {row.name: row for row in model_rows(load_records(ROOT / "models"), load_recipes(ROOT / "recipes"))}
    listed = 0
    for line in table.strip().splitlines()[2:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        name = cells[0].strip("`* ").rstrip("`")
        row = rows[name]
        sigma_c = "-" if row.sigma_c is None else f"{row.sigma_c:.3g}"
        assert cells[0].endswith("*") == row.recommended, name
        assert cells[1:] == [row.system, row.certificate, sigma_c, row.tubes], name
        listed += 1
    assert listed >= 4
    assert {row.system for row in rows.values() if row.recommended} >= {"pvtol", "quadrotor"}


def test_models_command_lists_from_the_records(capsys, tmp_path):
    import json

    from tubeplan.cli import main

    assert main(["models", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_name = {row["name"]: row for row in rows}
    assert (
        by_name["pvtol_nnrccm_states_xcert"]["recommended"]
        and by_name["pvtol_nnrccm_states_xcert"]["certificate"] == "budget 0"
    )
    assert (
        by_name["pvtol_rccm_position_input"]["certificate"] == "proven"
        and not by_name["pvtol_rccm_position_input"]["recommended"]
    )
    assert by_name["pvtol_nnrccm_position_input"]["certificate"] == "statistical 1%"
    # read from the record, never from the file name: a copy under another name says the same
    import shutil

    shutil.copy(ROOT / "models" / "pvtol_rccm_position_input.safetensors", tmp_path / "mystery.safetensors")
    assert main(["models", "--json", "--models", str(tmp_path), "--recipes", str(tmp_path)]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert (row["name"], row["method"], row["certificate"]) == ("mystery", "rccm", "proven")
    assert main(["models", "--models", str(tmp_path / "none")]) == 2
    assert "no model files" in capsys.readouterr().err


def test_the_results_status_table_is_the_records():
    from tubeplan.commands.models import RESULTS_BEGIN, RESULTS_END, render_model_rows

    text = (ROOT / "docs" / "results.md").read_text()
    block = text.split(RESULTS_BEGIN)[1].split(RESULTS_END)[0].strip()
    rows = model_rows(load_records(ROOT / "models"), load_recipes(ROOT / "recipes"))
    assert block == render_model_rows(rows).strip(), "docs/results.md is stale: run `tubeplan models-readme`"
