"""Batch evaluation: isolation of bad pairs, resumability, determinism; the scenario generator."""

from __future__ import annotations

import csv
import json

import pytest
import yaml

from tubeplan.cli import main
from tubeplan.evaluate.batch import COLUMNS, expand_scenarios, run_batch
from tubeplan.planning.generate import generate
from tubeplan.records import BatchResult, RowStatus
from tubeplan.scenario import parse_scenario


@pytest.mark.parametrize("kind", ["gap", "forest", "corridor"])
def test_generated_scenarios_are_valid_and_seeded(kind):
    first = generate(kind, 4, seed=3)
    assert [s["generator"]["difficulty"] for s in first] == sorted(s["generator"]["difficulty"] for s in first)
    for data in first:
        parse_scenario(data, data["name"])
    assert generate(kind, 4, seed=3) == first and generate(kind, 4, seed=4) != first


def test_gap_difficulty_is_the_gap_width():
    for data in generate("gap", 3, seed=0, low=1.0, high=2.0):
        lower, upper = data["obstacles"]
        assert upper["min"][1] - lower["max"][1] == pytest.approx(data["generator"]["difficulty"])


def test_generator_errors():
    with pytest.raises(ValueError, match="unknown scenario kind"):
        generate("labyrinth", 2, 0)
    with pytest.raises(ValueError, match="count"):
        generate("gap", 0, 0)


def test_batch_isolates_bad_pairs_resumes_and_is_deterministic(tmp_path, fixture_model):
    folder = tmp_path / "scenarios"
    for data in generate("gap", 3, seed=1, low=0.6, high=2.5):
        data["closed_loop"]["runs"] = 0
        folder.mkdir(exist_ok=True)
        (folder / f"{data['name']}.yaml").write_text(yaml.safe_dump(data))
    (folder / "broken.yaml").write_text("name: [unclosed\n")
    scenarios = expand_scenarios([str(folder)])
    missing_model = tmp_path / "missing.safetensors"
    out = tmp_path / "out"
    result = run_batch(scenarios, [fixture_model, missing_model], out, trust_unverified=True)
    rows = result.rows
    assert len(rows) == 8
    broken = [r for r in rows if r.scenario == "broken"]
    assert all(r.status == RowStatus.INVALID_INPUT and "not valid YAML" in r.reason for r in broken)
    assert all(
        r.status == RowStatus.INVALID_INPUT and "model file not found" in r.reason
        for r in rows
        if r.model == "missing" and r.scenario != "broken"
    )
    good = [r for r in rows if r.model == "fixture" and r.scenario != "broken"]
    assert [r.status for r in good] == [RowStatus.INFEASIBLE, RowStatus.SOLVED, RowStatus.SOLVED]  # gaps 0.6, 1.55, 2.5
    with open(out / "results.csv") as stream:
        table = list(csv.DictReader(stream))
    assert list(table[0]) == COLUMNS and len(table) == 8
    summary_by_model = {s.model: s for s in result.summary}
    assert summary_by_model["fixture"].solved == 2 and summary_by_model["missing"].solved == 0
    assert summary_by_model["fixture"].feasibility_rate == pytest.approx(2 / 4)
    # results.json reads back as the same typed record
    assert BatchResult.from_json((out / "results.json").read_text()) == result
    # a rerun skips every pair and gives the same table
    journal_lines = (out / "rows.jsonl").read_text().count("\n")
    again = run_batch(scenarios, [fixture_model, missing_model], out, trust_unverified=True)
    assert (out / "rows.jsonl").read_text().count("\n") == journal_lines
    assert again == result
    # a fresh run gives the same statuses, costs and final times
    fresh = run_batch(scenarios, [fixture_model, missing_model], tmp_path / "fresh", trust_unverified=True)
    key = lambda r: (r.scenario, r.model, r.status, r.cost, r.final_time)  # noqa: E731
    assert [key(r) for r in fresh.rows] == [key(r) for r in rows]


@pytest.mark.slow
def test_batch_command_with_two_workers(tmp_path, fixture_model, capsys):
    folder = tmp_path / "s"
    assert main(["scenarios", "generate", "--kind", "gap", "--count", "2", "--seed", "2", "--out", str(folder)]) == 0
    out = tmp_path / "out"
    assert (
        main(
            [
                "batch",
                str(folder),
                "--model",
                str(fixture_model),
                "--jobs",
                "2",
                "--closed-loop-runs",
                "0",
                "--out",
                str(out),
                "--trust-unverified",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "2 pairs (2 scenarios x 1 models)" in printed
    assert json.loads((out / "summary.json").read_text())[0]["pairs"] == 2
    assert (out / "feasibility.png").exists() and (out / "planning_time.png").exists()


@pytest.mark.slow
def test_batch_on_a_local_dask_cluster_matches_the_local_pool(tmp_path, fixture_model):
    pytest.importorskip("dask.distributed", reason="the dask engine is optional: pip install 'tubeplan[distributed]'")
    folder = tmp_path / "s"
    folder.mkdir()
    for data in generate("gap", 2, seed=5, low=1.0, high=2.5):
        data["closed_loop"]["runs"] = 0
        (folder / f"{data['name']}.yaml").write_text(yaml.safe_dump(data))
    (folder / "broken.yaml").write_text("workspace: 3\n")
    scenarios = expand_scenarios([str(folder)])
    local = run_batch(scenarios, [fixture_model], tmp_path / "local", jobs=1, trust_unverified=True).rows
    dask_rows = run_batch(
        scenarios, [fixture_model], tmp_path / "dask", jobs=2, engine="dask", trust_unverified=True
    ).rows
    key = lambda r: (r.scenario, r.status, r.cost, r.final_time)  # noqa: E731
    assert [key(r) for r in dask_rows] == [key(r) for r in local]
    assert any(r.status == RowStatus.INVALID_INPUT for r in dask_rows)
    with pytest.raises(ValueError, match="unknown batch engine"):
        run_batch(scenarios, [fixture_model], tmp_path / "x", engine="spark")
