"""The paper's claims, each measured and given a verdict."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from tubeplan.paper.data import METHOD_LABELS, PAPER_SYSTEMS, budget_label, fmt, paper_claim
from tubeplan.paper.models import ModelEntry
from tubeplan.paper.planning import PlanningFigure, ccm_tube
from tubeplan.paper.table2 import Table2, TrackingRow, cell_models
from tubeplan.paper.timing import ControllerTiming
from tubeplan.paper.tube_sweeps import TubeFigure
from tubeplan.paper.violations import ViolationRecord
from tubeplan.records import ModelRecord, TableRecord, table_record_from_data

if TYPE_CHECKING:
    from tubeplan.paper.feedback import FeedbackFrontier


@dataclass
class Claim(TableRecord):
    """A claim of the paper beside what tubeplan measures; ``verdict``: "reproduced",
    "not reproduced" or "not measured"; ``reason`` says why where it is not reproduced."""

    claim: str
    paper: str
    tubeplan: str
    verdict: str
    reason: str
    source: str

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> Claim:
        return table_record_from_data(cls, data)


def _feedback_reason(feedback: FeedbackFrontier | None, row: TrackingRow, protocol: str, gap: bool = True) -> str:
    """Why a Table 2 cell is behind the paper, from the linear-feedback frontier of the same
    protocol: whether any feedback that stays inside U reaches the paper's figure there."""
    if feedback is None or row.paper_mean is None:
        return protocol + ("; closing it is issue 14 item 2" if gap else "")
    explained = feedback.explain(row.system, row.paper_mean)
    if explained is None:
        return protocol + ("; closing it is issue 14 item 2" if gap else "")
    best = feedback.best_inside_u(row.system)
    inside = (
        f"; this cell's model keeps its inputs inside U in {row.inputs_inside_fraction:.0%} of the runs"
        if row.inputs_inside_fraction is not None
        else ""
    )
    if best is not None and best.mean is not None and best.mean > row.paper_mean:
        return f"; no linear feedback that stays inside U reaches the paper's figure here: {explained}{inside}"
    return f"; a linear feedback inside U does reach it here ({explained}){inside}" + (
        ", so the gap is in the trained model; closing it is issue 14 item 2" if gap else ""
    )


def unreproduced_claims(
    table: Table2 | None,
    tubes: TubeFigure | None,
    timing: list[ControllerTiming],
    violations: list[ViolationRecord],
    entries: list[ModelEntry],
    tolerance: float = 0.10,
    planning: PlanningFigure | None = None,
    records: dict[str, ModelRecord] | None = None,
    feedback: FeedbackFrontier | None = None,
) -> list[Claim]:
    """The paper's claims beside tubeplan's measurements (from the records made in this run and
    the model files' recorded verification); the ones tubeplan does not reproduce stay, as
    measured, with the reason."""
    claims: list[Claim] = []
    primary = cell_models(entries, table)
    pvtol_nn = primary.get(("pvtol", "nnrccm"))
    if pvtol_nn is not None:
        claims.append(
            Claim(
                **paper_claim("public_checkpoint_tube"),
                tubeplan=f"{fmt(pvtol_nn.position_tube)} ({pvtol_nn.name}: {budget_label(pvtol_nn.tube_budget)}; "
                f"certificate: {pvtol_nn.certificate})",
                verdict="not reproduced",
                reason="the checkpoint's own conditions fail at about 96% of samples (measured by the project with "
                "an independent checker, docs/design.md section 9): 0.788 is not backed by the matrix "
                "inequalities it claims; tubeplan's figure is its verifier's, with its budget",
                source="docs/design.md section 9; models/README.md",
            )
        )
    learned = [e for e in entries if e.method in ("nnccm", "nnrccm")]
    budget0 = [e.name for e in learned if e.tube_budget == 0 and "none" not in e.certificate]
    claims.append(
        Claim(
            **paper_claim("tubes_for_all_states"),
            tubeplan=f"{len(budget0)} of {len(learned)} learned models have a budget-0 tube "
            f"({', '.join(budget0) or 'none'}); the others are statistical (1%)",
            verdict="not reproduced" if len(budget0) < len(learned) else "reproduced",
            reason="the gradient falsifier finds points where Q is not negative definite (docs/design.md section "
            "11); a budget-0 tube is the largest requirement over 10^6 samples and the falsifier's "
            "points, not a proof over the continuum",
            source="each model file's recorded verification (budget0, falsifier)",
        )
    )
    if table is not None:
        anchor = table.cell("pvtol", "nnrccm")
        protocol = ""
        if (
            anchor is not None
            and anchor.mean is not None
            and anchor.paper_mean is not None
            and abs(anchor.mean - anchor.paper_mean) <= tolerance * anchor.paper_mean
        ):
            protocol = (
                f"; the same protocol gives the paper's PVTOL NN-RCCM-P figure ({anchor.mean:.3g} against "
                f"{anchor.paper_mean:g}), so the gap is in the trained model, not the protocol"
            )
        for row in table.rows:
            if not row.primary or row.paper_mean is None:
                continue

            def cell_claim(verdict: str, reason: str, row: TrackingRow = row) -> Claim:
                measured = (
                    "none" if row.mean is None else f"{row.mean:.3g} +- {row.std:.2g} ({row.runs} runs, {row.model})"
                )
                return Claim(
                    **paper_claim(
                        "table2_cell",
                        system=PAPER_SYSTEMS.get(row.system, row.system),
                        label=row.label,
                        paper_mean=row.paper_mean,
                        paper_std=row.paper_std,
                    ),
                    tubeplan=measured,
                    verdict=verdict,
                    reason=reason,
                    source="table2.json",
                )

            if row.mean is None:
                reason = (row.reason or "no figure") + _feedback_reason(feedback, row, "", gap=False)
                claims.append(cell_claim("not reproduced", reason))
            elif row.mean <= row.paper_mean * (1 + tolerance) and (row.certificate or "").startswith("none"):
                reason = f"matched only by a controller without a certificate ({row.model}: {row.certificate})"
                claims.append(cell_claim("reproduced", reason))
            elif row.mean > row.paper_mean * (1 + tolerance):
                reason = (
                    "tubeplan's model tracks worse than the paper's (more than 10% above it)"
                    + _feedback_reason(feedback, row, protocol)
                    + (f"; {row.note}" if row.note else "")
                )
                claims.append(cell_claim("not reproduced", reason))
        for system, method in (("neural_lander", "nnrccm"), ("neural_lander", "nnccm")):
            cell = table.cell(system, method)
            if cell is not None and cell.mean is not None and cell.inputs_inside_fraction is not None:
                claims.append(
                    Claim(
                        **paper_claim("lander_inside_sets", method=METHOD_LABELS[method]),
                        tubeplan=f"inputs inside U in {cell.inputs_inside_fraction:.0%} of the runs",
                        verdict="not reproduced" if cell.inputs_inside_fraction < 1 else "reproduced",
                        reason="hovering needs a_z = 9.8 and the paper's U caps a_z at 9: the paper's sets are "
                        "inconsistent (issue 14 item 2)",
                        source="table2.json (inputs_inside_fraction)",
                    )
                )
    if tubes is not None:
        for sweep in tubes.sweeps:
            if sweep.quantity != "position" or sweep.method != "nnrccm":
                continue
            missing = [lam for lam, r in zip(sweep.lambdas, sweep.radii) if r is None]
            if missing:
                claims.append(
                    Claim(
                        **paper_claim("tubes_over_lambda", system=sweep.system),
                        tubeplan=f"{sweep.model}: a tube at {len(sweep.available)} of {len(sweep.lambdas)} rates "
                        f"(none at {', '.join(f'{lam:g}' for lam in missing)}; {100 * sweep.budget:g}% "
                        f"statistical, {sweep.samples} samples)",
                        verdict="not reproduced",
                        reason="the shipped model was trained at one rate; at the rates above it C1/C2 fail at more "
                        "than the budget (the paper trains a model per rate; the full run does not either)",
                        source="tubes.json",
                    )
                )
    for t in timing:
        if t.ratio_torch is None and t.ratio_numpy is None:
            continue
        within = t.ratio_torch is not None and 0.5 * t.paper_ratio <= t.ratio_torch <= 2 * t.paper_ratio
        claims.append(
            Claim(
                **paper_claim("controller_cost", system=t.system),
                tubeplan=f"{fmt(t.ratio_torch)}x against the torch NN controller, {fmt(t.ratio_numpy)}x against "
                f"numpy ({t.calls} calls)",
                verdict="reproduced" if within else "not reproduced",
                reason="measured on a shared 2-core machine (noisy); the numpy controller is tubeplan's fast path, "
                "the torch one is closest to the paper's implementation"
                + (
                    "; this RCCM-P model's geodesic needs no NLP (a constant metric: the straight line, in closed "
                    "form), so it is as cheap as the network"
                    if (t.ratio_numpy or 0) < 2
                    else ""
                ),
                source="controller_time.json",
            )
        )
    records = records or {}
    for system in sorted({e.system for e in entries}):
        nn, ccm = primary.get((system, "nnrccm")), primary.get((system, "nnccm"))
        if nn is None or ccm is None:
            continue
        ccm_record = records.get(ccm.name)
        all_states = None if ccm_record is None else ccm_tube(ccm, ccm_record)
        if nn.position_tube is not None and all_states is not None:
            claims.append(
                Claim(
                    **paper_claim("tube_smaller_than_ccm", system=system),
                    tubeplan=f"{fmt(nn.position_tube)} ({nn.name}, {budget_label(nn.tube_budget)}) against "
                    f"NN-CCM's CCM tube for all states {fmt(all_states)} ({ccm.name}, {budget_label(ccm.tube_budget)})",
                    verdict="reproduced" if nn.position_tube < all_states else "not reproduced",
                    reason="both from the recorded verification; neither is a budget-0 certificate unless it says so",
                    source="the model files' recorded verification",
                )
            )
        if ccm.input_tube is not None:
            claims.append(
                Claim(
                    **paper_claim("ccm_no_input_tube", system=system),
                    tubeplan=f"tubeplan's RCCM verifier on NN-CCM's networks: input tube {fmt(ccm.input_tube)}, "
                    f"position {fmt(ccm.position_tube)} ({budget_label(ccm.tube_budget)})",
                    verdict="not reproduced",
                    reason="the verifier computes tubes for any metric and controller pair (the L-infinity gain of the "
                    "closed loop), whichever method trained them; NN-CCM's are large, not absent",
                    source="the model file's recorded verification",
                )
            )
        by_model = {v.model: v for v in violations}
        v_nn, v_ccm = by_model.get(nn.name), by_model.get(ccm.name)
        if (
            v_nn is not None
            and v_ccm is not None
            and v_nn.test_q_indefinite is not None
            and v_ccm.test_q_indefinite is not None
        ):
            low, high = sorted([v_nn.test_q_indefinite, v_ccm.test_q_indefinite])
            same = high <= 3 * low or high < 1e-4
            claims.append(
                Claim(
                    **paper_claim("breach_frequency", system=system),
                    tubeplan=f"Q not negative definite at {100 * v_nn.test_q_indefinite:.3g}% ({nn.name}) and "
                    f"{100 * v_ccm.test_q_indefinite:.3g}% ({ccm.name}) of the fresh uniform samples",
                    verdict="reproduced" if same else "not reproduced",
                    reason="the same verifier on both; 'about the same' read as within a factor 3, or both below 0.01%",
                    source="violations.json",
                )
            )
    if table is not None:
        inside = [r for r in table.rows if r.mean is not None and r.tube_radii]
        exits = sum(sum(r.tube_exits.values()) for r in inside)
        if inside:
            claims.append(
                Claim(
                    **paper_claim("inside_tubes"),
                    tubeplan=f"{exits} tube exits over {sum(r.runs for r in inside)} runs of {len(inside)} models",
                    verdict="reproduced" if exits == 0 else "not reproduced",
                    reason="the recorded position and input tubes (with their budgets) against every run's largest "
                    "deviation",
                    source="table2.json (tube_exits)",
                )
            )
    if planning is not None:
        ccm_rows = [r for r in planning.rows if r.label.startswith("NN-CCM (CCM tube")]
        nn_rows = [r for r in planning.rows if r.label.startswith("NN-RCCM-P")]
        if ccm_rows and nn_rows:
            ok = ccm_rows[0].status == "goal_unsafe" and nn_rows[0].status == "solved" and not nn_rows[0].tube_exits
            claims.append(
                Claim(
                    **paper_claim("planning_fig7"),
                    tubeplan=f"NN-CCM ({fmt(ccm_rows[0].position_tube)}): {ccm_rows[0].status}; NN-RCCM-P "
                    f"({fmt(nn_rows[0].position_tube)}, {nn_rows[0].model}): {nn_rows[0].status}, "
                    f"{nn_rows[0].closed_loop_runs} closed-loop runs, {nn_rows[0].tube_exits} tube exits",
                    verdict="reproduced" if ok else "not reproduced",
                    reason="NN-RCCM-P's tubes here are statistical (1%), not a budget-0 certificate; the plan says "
                    "'not certified'",
                    source="motion_planning.json",
                )
            )
    rccm = primary.get(("pvtol", "rccm"))
    if rccm is not None:
        claims.append(
            Claim(
                **paper_claim("zhao_tubes"),
                tubeplan=f"{fmt(rccm.position_tube)} / {fmt(rccm.input_tube)} ({rccm.name}: {rccm.certificate})",
                verdict="reproduced"
                if rccm.position_tube is not None and abs(rccm.position_tube - 0.571) < 0.03
                else "not reproduced",
                reason="tubeplan's gridded SDP with a cell certificate for the true sin and cos",
                source="the model file's recorded verification",
            )
        )
    return claims
