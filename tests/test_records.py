"""Typed records: files written by earlier releases load, round trips lose nothing, budgets are
floats, statuses enums, and the records people look at plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from matplotlib.figure import Figure
from pydantic import ValidationError

from tubeplan.records import (
    BatchResult,
    ModelRecord,
    PlanRecord,
    PlanStatus,
    RowStatus,
    VerificationReport,
    json_safe,
)

DATA = Path(__file__).parent / "data"
OLD_PLAN = DATA / "plan_73f9b2d.json"
"""A plan.json written by commit 73f9b2d (2026-12-12, the first shipped model), its closed-loop
trajectories thinned to keep the file small; every other entry as written."""
OLD_MODEL_RECORD = DATA / "model_record_73f9b2d.json"
"""The metadata of models/pvtol_nnrccm_position_input.safetensors at commit 73f9b2d (history shortened)."""


def test_a_plan_file_from_the_first_release_loads_and_round_trips():
    text = OLD_PLAN.read_text()
    record = PlanRecord.from_json(text)
    assert record.status is PlanStatus.SOLVED and record.solved
    assert record.tubes.position == pytest.approx(0.32604201038065056)
    assert record.nominal is not None and record.nominal.final_time == pytest.approx(24.5842963768464)
    assert len(record.nominal.u) == len(record.nominal.t) - 1
    assert record.closed_loop is not None and record.closed_loop.all_inside_tubes
    assert set(record.closed_loop.kinds) == {"paper", "constant+x", "constant-x", "wind"}
    assert record.certification is None  # that release did not record one
    assert record.scenario.name == "zhao2022_light_wind"
    written, old = record.to_data(), json.loads(text)
    assert {k: v for k, v in written.items() if k != "scenario"} == {k: v for k, v in old.items() if k != "scenario"}
    # the scenario is read with today's schema: what the old file said is kept, new fields get defaults
    assert _contains(written["scenario"], old["scenario"])


def _contains(new, old) -> bool:
    if isinstance(old, dict):
        return isinstance(new, dict) and all(k in new and _contains(new[k], v) for k, v in old.items())
    return new == old


def test_a_model_record_from_the_first_release_loads_and_round_trips():
    data = json.loads(OLD_MODEL_RECORD.read_text())
    record = ModelRecord.from_data(data)
    assert record.system == "pvtol" and record.method == "nnrccm" and record.tube_budget == 0.01
    verification = record.verification
    assert verification is not None and verification.samples > 0
    assert all(isinstance(b, float) for b in verification.budgets)
    row = verification.tube("position", 0.01)
    assert row is not None and row.alpha == pytest.approx(data["verification"]["tubes"]["position"]["0.01"]["alpha"])
    assert record.tubes["position"].alpha == pytest.approx(1.6302100519032527)
    # keys the record does not type are kept; the one change is the rule for a figure that does not
    # exist: this file wrote JSON's Infinity, today's files write null (and both read back as inf)
    assert record.to_data() == json_safe(data)
    assert "Infinity" in OLD_MODEL_RECORD.read_text() and "Infinity" not in record.to_json()
    assert ModelRecord.from_json(record.to_json()).tubes.keys() == record.tubes.keys()
    uncertified = [row for rows in verification.tubes.values() for row in rows.values() if not row.certified]
    again = ModelRecord.from_json(record.to_json()).verification
    assert uncertified and all(
        not again.tube(row.output or name, budget).certified
        for name, rows in verification.tubes.items()
        for budget, row in rows.items()
        if not row.certified
    )


def test_budgets_are_floats_and_uncertified_tubes_say_so():
    report = VerificationReport.from_data(
        {
            "samples": 10,
            "sigma": 1.0,
            "tubes": {"position": {"0.0": {"alpha": float("inf")}, "0.01": {"alpha": 0.5, "c1_violation": 0.01}}},
            "budget0": {"certified": False, "q_failures_random": 3},
        }
    )
    assert report.budgets == [0.0, 0.01]
    assert report.tube("position", 0) is not None and not report.tube("position", 0).certified
    assert report.tube("position", 0.01).certified and not report.certified
    assert report.tube("input", 0.01) is None
    assert json.loads(report.to_json())["tubes"]["position"].keys() == {"0.0", "0.01"}
    assert isinstance(report.plot(), Figure)


def test_statuses_are_enums_and_an_unknown_status_is_refused():
    data = json.loads(OLD_PLAN.read_text())
    assert PlanRecord.from_data(data | {"status": "tube_too_large"}).status is PlanStatus.TUBE_TOO_LARGE
    with pytest.raises(ValidationError, match="status"):
        PlanRecord.from_data(data | {"status": "maybe"})
    with pytest.raises(ValidationError, match="tubes"):
        PlanRecord.from_data({k: v for k, v in data.items() if k != "tubes"})
    assert RowStatus("claim_not_backed") is RowStatus.CLAIM_NOT_BACKED
    # every plan status is a row status, so a batch row can carry any planner outcome
    assert {s.value for s in PlanStatus} <= {s.value for s in RowStatus}


def test_plan_model_and_batch_records_plot():
    plan = PlanRecord.from_json(OLD_PLAN.read_text())
    figure = plan.plot()
    assert isinstance(figure, Figure) and "solved" in figure.axes[0].get_title()
    model = ModelRecord.from_data(json.loads(OLD_MODEL_RECORD.read_text()))
    assert isinstance(model.plot(), Figure)
    batch = BatchResult.from_data(
        {
            "rows": [
                {
                    "scenario": "a",
                    "scenario_file": "a.yaml",
                    "model": "m",
                    "model_file": "m.st",
                    "status": "solved",
                    "difficulty": 1.0,
                    "kind": "gap",
                    "planning_s": 0.2,
                },
                {
                    "scenario": "b",
                    "scenario_file": "b.yaml",
                    "model": "m",
                    "model_file": "m.st",
                    "status": "timeout",
                    "difficulty": 2.0,
                    "kind": "gap",
                },
            ]
        }
    )
    axes = batch.plot().axes[0]
    solved_fraction = axes.get_lines()[0].get_ydata()
    assert list(solved_fraction) == [1.0, 0.0]
