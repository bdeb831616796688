"""Motion planning: the published PVTOL scenario at sigma = 1, planned with each model's tube."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tubeplan.paper.data import budget_label, finite
from tubeplan.paper.models import ModelEntry
from tubeplan.records import ModelRecord, TableRecord, table_record_from_data


@dataclass
class PlanningRow(TableRecord):
    """The published scenario with one model's tube: ``status`` "solved" (then ``plan`` is the
    plan record of :func:`tubeplan.evaluate.plan_run.run_plan`), "goal_unsafe" (the goal lies in
    an obstacle inflated by the tube), or the planner's failure status, with its ``reason``."""

    label: str
    model: str
    tube_kind: str
    position_tube: float | None
    status: str
    reason: str | None
    certificate: str
    final_time: float | None = None
    min_clearance: float | None = None
    closed_loop_runs: int = 0
    max_position_deviation: float | None = None
    tube_exits: int | None = None
    collisions: int | None = None
    seconds: float | None = None
    plan: dict[str, Any] | None = None

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> PlanningRow:
        return table_record_from_data(cls, data)


@dataclass
class PlanningFigure(TableRecord):
    scenario_file: str
    scenario: dict[str, Any]
    sigma: float
    rows: list[PlanningRow]

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> PlanningFigure:
        figure = table_record_from_data(cls, data)
        figure.rows = [PlanningRow.from_data(r) if isinstance(r, dict) else r for r in figure.rows]
        return figure


def ccm_tube(entry: ModelEntry, record: ModelRecord) -> float | None:
    """An NN-CCM record's CCM tube for all states at its budget (None where it has none)."""
    ccm = None if record.verification is None else record.verification.ccm
    return None if ccm is None else ccm.tube_all_states(entry.tube_budget)


def planning_ccm_entry(
    entries: list[ModelEntry], records: dict[str, ModelRecord], cell: ModelEntry | None
) -> ModelEntry | None:
    """The PVTOL NN-CCM model of the planning figure: the Table 2 cell's where it has a CCM tube,
    else the PVTOL NN-CCM model with the smallest finite CCM tube (the paper's figure compares
    the planner against NN-CCM's *tube*, which a controller without a certificate does not have)."""
    if cell is not None and ccm_tube(cell, records[cell.name]) is not None:
        return cell
    tubed = [
        (tube, e.name, e)
        for e in entries
        if e.system == "pvtol" and e.method == "nnccm" and (tube := ccm_tube(e, records[e.name])) is not None
    ]
    return min(tubed)[2] if tubed else cell


def ccm_planning_row(scenario, source: str, entry: ModelEntry, record: ModelRecord) -> PlanningRow:
    """NN-CCM with its own tube (the CCM tube for all states, the paper's NN-CCM tube): whether
    the start and goal lie clear of the obstacles inflated by it (:func:`check_geometry`)."""
    from tubeplan.scenario import ScenarioError, check_geometry

    tube = ccm_tube(entry, record)
    row = PlanningRow(
        label=f"{entry.label} (CCM tube for all states)",
        model=entry.name,
        tube_kind=f"CCM tube sqrt(w_bar / w_lb) eps / lambda, {budget_label(entry.tube_budget)}",
        position_tube=None if tube is None else tube * float(scenario.sigma),
        status="solvable",
        reason=None,
        certificate=entry.certificate,
    )
    if tube is None:
        row.status, row.reason = "no_tube", "the record has no CCM tube at its budget"
        return row
    inflation = tube * float(scenario.sigma) + scenario.vehicle_radius
    problems = []
    # the goal alone (as the start of a copy), then the scenario as given (start first)
    for name, candidate in (("goal", scenario.model_copy(update={"start": scenario.goal})), ("start", scenario)):
        try:
            check_geometry(candidate, inflation, source)
        except ScenarioError as error:
            problems.append((name, str(error).replace("'start.position'", f"'{name}.position'")))
    unsafe = list(dict.fromkeys(name for name, _ in problems))
    if not problems:
        row.reason = "start and goal clear of the inflated obstacles (not planned: NN-CCM gives no input tube)"
    else:
        row.status = "goal_unsafe" if "goal" in unsafe else "start_unsafe"
        row.reason = "; ".join(dict.fromkeys(message for _, message in problems))
    return row


def planning_row(scenario, source: str, model, entry: ModelEntry, closed_loop: bool = True) -> PlanningRow:
    """The scenario planned (and flown in closed loop) with ``model``'s recorded position and
    input tubes (:func:`tubeplan.evaluate.plan_run.run_plan`); a rejected scenario or a failed
    plan becomes a row with its reason."""
    from tubeplan.evaluate.plan_run import run_plan
    from tubeplan.scenario import ScenarioError

    began = time.perf_counter()
    tube = None if entry.position_tube is None else entry.position_tube * float(scenario.sigma)
    row = PlanningRow(
        label=f"{entry.label} (position tube, {budget_label(entry.tube_budget)})",
        model=entry.name,
        tube_kind=f"recorded position tube, {budget_label(entry.tube_budget, model.record)}",
        position_tube=tube,
        status="failed",
        reason=None,
        certificate=entry.certificate,
    )
    try:
        result = run_plan(scenario, model, Path(entry.path), source, closed_loop=closed_loop)
    except ScenarioError as error:
        row.status = "goal_unsafe" if "'goal" in str(error) else "rejected"
        row.reason = str(error)
        row.seconds = time.perf_counter() - began
        return row
    except Exception as error:  # noqa: BLE001 - a solver failure is a row, not the end of the run
        row.reason = f"{type(error).__name__}: {error}"
        row.seconds = time.perf_counter() - began
        return row
    plan: dict[str, Any] = result.to_data()
    row.status = str(plan["status"])
    row.reason = plan.get("reason")
    row.plan = plan
    if plan.get("nominal"):
        row.final_time = finite(plan["nominal"]["final_time"])
        row.min_clearance = finite(plan.get("min_clearance"))
    loop = plan.get("closed_loop") or {}
    kinds = loop.get("kinds") or {}
    if kinds:
        row.closed_loop_runs = int(loop.get("runs_per_kind", 0)) * len(kinds)
        row.max_position_deviation = finite(max(k["max_position_deviation"] for k in kinds.values()))
        row.tube_exits = int(sum(k["position_tube_exits"] + k["input_tube_exits"] for k in kinds.values()))
        row.collisions = int(loop.get("collisions", 0))
    row.seconds = time.perf_counter() - began
    return row
