"""The slalom and window generators and `tubeplan benchmark plan --family`."""

from __future__ import annotations

import json

import pytest

from tubeplan.cli import main
from tubeplan.evaluate.benchmarks import PLAN_FAMILY_COLUMNS, summarise_plan_family
from tubeplan.planning.generate import generate
from tubeplan.scenario import parse_scenario


@pytest.mark.parametrize("kind", ["slalom", "window"])
def test_new_families_are_valid_seeded_and_leave_knots_to_the_planner(kind):
    first = generate(kind, 4, seed=3)
    for data in first:
        parse_scenario(data, data["name"])
        assert "knots" not in data["planner"]
    assert generate(kind, 4, seed=3) == first and generate(kind, 4, seed=4) != first


def test_slalom_opening_and_window_width_are_the_difficulty():
    for data in generate("slalom", 3, seed=0, low=1.5, high=3.0):
        low, high = data["workspace"]["z"]
        opening = data["generator"]["difficulty"]
        first, second, third = data["obstacles"]
        assert high - first["max"][1] == pytest.approx(opening)  # standing: open at the top
        assert second["min"][1] - low == pytest.approx(opening)  # hanging: open at the bottom
        assert high - third["max"][1] == pytest.approx(opening)
    for data in generate("window", 3, seed=0, low=1.0, high=2.0):
        left, right = data["obstacles"]
        assert right["min"][0] - left["max"][0] == pytest.approx(data["generator"]["difficulty"])
        assert data["goal"]["position"][1] > left["max"][1] > left["min"][1] > data["start"]["position"][1]


def test_summary_counts_connected_solved_and_failures_by_status():
    def row(name, connected, status, seconds, reason=""):
        return {column: None for column in PLAN_FAMILY_COLUMNS} | {
            "scenario": name,
            "connected": connected,
            "status": status,
            "planning_s": seconds,
            "reason": reason,
        }

    summary = summarise_plan_family(
        [
            row("a", True, "solved", 0.2),
            row("b", True, "solved", 0.4),
            row("c", True, "solver_failed", 2.0, "Ipopt: x"),
            row("d", False, "infeasible", 0.01, "separated"),
        ]
    )
    assert summary["connected"] == 3 and summary["solved"] == 2
    assert summary["solved_fraction"] == pytest.approx(2 / 3)
    assert summary["planning_median_s"] == pytest.approx(0.3)
    assert summary["failures"] == 2 and summary["failure_max_s"] == pytest.approx(2.0)
    assert summary["failures_by_status"]["solver_failed"] == {"count": 1, "connected": 1, "reasons": ["c: Ipopt: x"]}
    assert summary["failures_by_status"]["infeasible"]["connected"] == 0


def test_benchmark_plan_family_command(tmp_path, fixture_model, capsys):
    out = tmp_path / "gap.json"
    assert (
        main(
            [
                "benchmark",
                "plan",
                "--family",
                "gap",
                "--count",
                "2",
                "--sigma",
                "1",
                "--low",
                "0.5",
                "--high",
                "2.5",
                "--model",
                str(fixture_model),
                "--trust-unverified",
                "--closed-loop-runs",
                "0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "gap x 2 at sigma 1" in printed and "connected" in printed and "not flown" in printed
    result = json.loads(out.read_text())
    assert [row["difficulty"] for row in result["rows"]] == [0.5, 2.5]
    narrow, wide = result["rows"]
    assert narrow["connected"] is False and narrow["status"] == "infeasible"  # 0.5 m < 2 x (0.3 + 0.05)
    assert wide["connected"] is True and wide["status"] == "solved" and wide["planning_s"] > 0
    assert result["summary"]["solved_fraction"] == 1.0


def test_benchmark_plan_family_errors_are_one_line(capsys):
    assert main(["benchmark", "plan", "scenarios/wall.yaml", "--family", "gap", "--count", "2"]) == 2
    assert "give no scenario files" in capsys.readouterr().err
    assert main(["benchmark", "plan", "--family", "gap"]) == 2
    assert "needs --count" in capsys.readouterr().err
