"""The report: REPORT.md and the text tables, from the sections' records."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from tubeplan.paper.claims import Claim
from tubeplan.paper.data import METHOD_LABELS, METHODS, PAPER_SYSTEMS, fmt, minutes_text, paper_figure, plus_minus
from tubeplan.paper.estimate import FullRunEstimate
from tubeplan.paper.models import ModelEntry
from tubeplan.paper.planning import PlanningFigure
from tubeplan.paper.table2 import Table2
from tubeplan.paper.timing import ControllerTiming
from tubeplan.paper.tube_sweeps import TubeFigure
from tubeplan.paper.violations import ViolationRecord
from tubeplan.records import TableRecord, json_safe, table_record_from_data

if TYPE_CHECKING:
    from tubeplan.paper.feedback import FeedbackFrontier


@dataclass
class FigureFile(TableRecord):
    """A table or figure of the report: its files, the command that made it, the paper's figure."""

    title: str
    files: list[str]
    command: str
    paper: str

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> FigureFile:
        return table_record_from_data(cls, data)


def table2_markdown(table: Table2) -> list[str]:
    """Table 2 as the paper lays it out (primary rows), ours beside the paper's."""
    systems = list(dict.fromkeys(r.system for r in table.rows))
    lines = [
        "| system | " + " | ".join(f"{METHOD_LABELS[m]}: paper | {METHOD_LABELS[m]}: tubeplan" for m in METHODS) + " |",
        "|---|" + "---:|---:|" * len(METHODS),
    ]
    notes = []
    for system in systems:
        cells = []
        for method in METHODS:
            row = table.cell(system, method)
            if row is None:
                cells += ["-", "-"]
                continue
            paper = row.paper_note if row.paper_mean is None else f"{row.paper_mean:g} +- {row.paper_std:g}"
            if row.mean is None:
                ours = "none"
                notes.append(f"{PAPER_SYSTEMS.get(system, system)} {row.label}: none ({row.reason})")
            else:
                sets = f", {row.sets} sets" if row.sets != "paper" else ""
                ours = f"{plus_minus(row.mean, row.std)} ({row.runs} runs{sets})"
                if row.note:
                    notes.append(f"{PAPER_SYSTEMS.get(system, system)} {row.label}: {row.note}")
            cells += [str(paper), ours]
        lines.append(f"| {PAPER_SYSTEMS.get(system, system)} | " + " | ".join(cells) + " |")
    lines.append("")
    lines += [f"- {note}" for note in notes]
    return lines


def table2_text(table: Table2) -> str:
    """Table 2 for a terminal (ours vs paper, one line per cell)."""
    out = [
        f"Table 2: total position tracking error, mean +- std (paper's protocol, sigma {table.sigma:g}, "
        f"seed {table.seed})",
        f"  {'system':<14} {'method':<10} {'paper':>16} {'tubeplan':>18}  model / reason",
    ]
    for row in table.rows:
        if not row.primary:
            continue
        paper = row.paper_note if row.paper_mean is None else f"{row.paper_mean:g} +- {row.paper_std:g}"
        ours = "none" if row.mean is None else f"{row.mean:.4f} +- {row.std:.4f}"
        tail = (
            f"{row.model} ({row.runs} runs{'; ' + row.note if row.note else ''})"
            if row.mean is not None
            else f"{row.reason}"
        )
        out.append(f"  {row.system:<14} {row.label:<10} {paper!s:>16} {ours:>18}  {tail}")
    return "\n".join(out)


@dataclass
class ReproduceReport(TableRecord):
    """Everything one ``tubeplan reproduce`` run made (report.json), for REPORT.md."""

    mode: str
    systems: list[str]
    seed: int
    models_dir: str
    entries: list[ModelEntry]
    table2: Table2 | None
    tubes: TubeFigure | None
    timing: list[ControllerTiming]
    violations: list[ViolationRecord]
    planning: PlanningFigure | None
    claims: list[Claim]
    estimate: FullRunEstimate | None
    figures: list[FigureFile]
    seconds: dict[str, float]
    notes: list[str] = field(default_factory=list)
    provenance: dict[str, Any] = field(default_factory=dict)
    feedback: FeedbackFrontier | None = None
    """The linear-feedback frontier of Table 2's protocol (:mod:`tubeplan.paper.feedback`)."""

    def to_data(self) -> dict[str, Any]:
        data = json_safe(dataclasses.asdict(self))
        if self.planning is not None:  # the plan records live in their own files
            for row in data["planning"]["rows"]:
                row["plan"] = None
        return data

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> ReproduceReport:
        report = table_record_from_data(cls, data)
        report.entries = [ModelEntry.from_data(e) for e in data.get("entries", [])]
        report.table2 = Table2.from_data(data["table2"]) if data.get("table2") else None
        report.tubes = TubeFigure.from_data(data["tubes"]) if data.get("tubes") else None
        report.timing = [ControllerTiming.from_data(t) for t in data.get("timing", [])]
        report.violations = [ViolationRecord.from_data(v) for v in data.get("violations", [])]
        report.planning = PlanningFigure.from_data(data["planning"]) if data.get("planning") else None
        report.claims = [Claim.from_data(c) for c in data.get("claims", [])]
        report.estimate = FullRunEstimate.from_data(data["estimate"]) if data.get("estimate") else None
        report.figures = [FigureFile.from_data(f) for f in data.get("figures", [])]
        if data.get("feedback"):
            from tubeplan.paper.feedback import FeedbackFrontier

            report.feedback = FeedbackFrontier.from_data(data["feedback"])
        return report


def _share(value: float | None, digits: int = 0) -> str:
    """A share as a percentage, '-' where nothing was measured."""
    return "-" if value is None else f"{value:.{digits}%}"


def feedback_markdown(feedback: FeedbackFrontier, table: Table2 | None, tolerance: float = 0.10) -> list[str]:
    """REPORT.md's section on the linear-feedback frontier: per system, each LQR gain unclipped and
    clipped to U beside the paper's Table 2 figures and the learned cells' use of U."""
    lines = [
        "",
        "## Linear feedback on the same protocol: what the paper's figures cost in inputs outside U",
        "",
        "Full-state LQR gains of the equilibrium (Q = diag(position weight on the positions, 1 elsewhere), "
        "R = input weight I), flown on Table 2's references and disturbances, once as they are and once "
        "clipped to U (a feedback that never leaves U). 'inside U' is the share of runs whose input stayed "
        "inside U at every step; 'steps outside U' the share of steps with an input outside it. Systems with "
        "corrected sets fly them (the paper's lander U cannot hold hover; no reference of the paper's arm "
        "sets stays inside X).",
        "",
        "| system | sets | Q positions / R | max abs K | tracking error | inside U (runs) | steps outside U | "
        "clipped to U: tracking error | inside X (runs), unclipped / clipped |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for system in dict.fromkeys(r.system for r in feedback.rows):
        rows = feedback.of(system)
        for free in (r for r in rows if not r.clipped):
            clip = next(
                (
                    r
                    for r in rows
                    if r.clipped and r.position_weight == free.position_weight and r.input_weight == free.input_weight
                ),
                None,
            )
            shown = plus_minus(free.mean, free.std) if free.mean is not None else f"none ({free.reason})"
            clipped = (plus_minus(clip.mean, clip.std) if clip.mean is not None else "none") if clip else "-"
            domain = (
                f"{_share(free.inside_domain)} / {_share(clip.inside_domain)}" if clip else _share(free.inside_domain)
            )
            lines.append(
                f"| {system} | {free.sets} | {free.position_weight:g} / {free.input_weight:g} | {free.gain:.3g} | "
                f"{shown} | {_share(free.inputs_inside)} | {_share(free.steps_outside, 1)} | {clipped} | {domain} |"
            )
    lines += ["", "What it says about each Table 2 cell behind the paper:", ""]
    for system in dict.fromkeys(r.system for r in feedback.rows):
        for method in METHODS:
            paper_mean, _, _ = paper_figure(system, method)
            if paper_mean is None:
                continue
            cell = table.cell(system, method) if table is not None else None
            if cell is not None and cell.mean is not None and cell.mean <= paper_mean * (1 + tolerance):
                continue  # the cell is not behind the paper
            explained = feedback.explain(system, paper_mean)
            if explained is None:
                continue
            ours = (
                f"tubeplan {plus_minus(cell.mean, cell.std)}"
                + (
                    f", inputs inside U in {cell.inputs_inside_fraction:.0%} of its runs"
                    if cell.inputs_inside_fraction is not None
                    else ""
                )
                if cell is not None and cell.mean is not None
                else "tubeplan none"
            )
            lines.append(
                f"- {PAPER_SYSTEMS.get(system, system)} {METHOD_LABELS[method]} (paper {paper_mean:g}; {ours}): "
                f"{explained}"
            )
    for failure in feedback.failures:
        lines.append(f"- {failure['system']}: no rows ({failure['reason']})")
    return lines


def render_report(report: ReproduceReport) -> str:
    """REPORT.md: every table and figure with the command that made it and the paper's figure."""
    lines = [f"# tubeplan reproduces NN-RCCM (ICML 2024): {report.mode} run", ""]
    git = report.provenance.get("git") or {}
    lines += [
        f"Made by `{' '.join(report.provenance.get('command', ['tubeplan', 'reproduce']))}` "
        f"(seed {report.seed}, models from `{report.models_dir}`, systems {', '.join(report.systems)}; "
        f"commit {git.get('commit') or 'unknown'}{' with uncommitted changes' if git.get('dirty') else ''}) "
        f"in {report.seconds.get('total', 0.0):.0f} s of wall time on this machine "
        "(shared CPUs: timings are noisy). File schemas: `docs/reproduce.md`.",
        "",
    ]
    lines += [f"- {note}" for note in report.notes]
    lines += ["", "## Tables and figures", "", "| table / figure | files | command | paper |", "|---|---|---|---|"]
    for fig in report.figures:
        lines.append(f"| {fig.title} | {', '.join(f'`{f}`' for f in fig.files)} | `{fig.command}` | {fig.paper} |")
    if report.table2 is not None:
        table = report.table2
        lines += [
            "",
            "## Table 2: total position tracking error",
            "",
            f"Mean +- std over the runs of the paper's protocol (sigma {table.sigma:g}, {table.horizon:g} s "
            f"at dt {table.dt:g}, piecewise-constant disturbance, x(0) = x*(0), seed {table.seed}); one model "
            "per cell: the lowest tracking error among the cell's models run on the full protocol (for "
            "NN-RCCM-P among the paper's design, z = positions, where tubeplan has one), on the paper's "
            "sets where a model has them; a cell on corrected sets (tubeplan/systems/sets.py) says so.",
            "",
        ]
        lines += table2_markdown(table)
        others = [r for r in table.rows if not r.primary]
        if others:
            lines += [
                "",
                "Every other model tubeplan has (same protocol):",
                "",
                "| system | method | model | z | sets | runs | tracking error | paper | tubes (exits) | certificate |",
                "|---|---|---|---|---|---:|---:|---:|---|---|",
            ]
            for r in others:
                paper = r.paper_note if r.paper_mean is None else f"{r.paper_mean:g}"
                tubes = ", ".join(f"{k} {v:.3g} ({r.tube_exits.get(k, 0)})" for k, v in r.tube_radii.items())
                ours = plus_minus(r.mean, r.std) if r.mean is not None else f"none ({r.reason})"
                if r.note:
                    ours += f"; {r.note}"
                lines.append(
                    f"| {r.system} | {r.label} | {r.model} | {', '.join(r.outputs)} | {r.sets} | {r.runs} | {ours} | "
                    f"{paper} | {tubes} | {r.certificate} |"
                )
    if report.feedback is not None:
        lines += feedback_markdown(report.feedback, report.table2)
    if report.tubes is not None:
        lines += [
            "",
            "## Tube sizes over lambda in [0.5, 2.0]",
            "",
            "The recorded tube is the model file's own, with its basis; the sweep is statistical (the "
            "budget's share of fresh uniform samples may violate C1/C2) and says at how many rates a tube "
            "exists at all. The paper's bars (its Figs. 3 and 4) have no published numbers.",
            "",
            "| system | method | model | quantity | recorded tube (basis, lambda) | sweep mean +- std | "
            "rates with a tube | sweep basis |",
            "|---|---|---|---|---|---:|---:|---|",
        ]
        for s in report.tubes.sweeps:
            lines.append(
                f"| {s.system} | {s.label} | {s.model} | {s.quantity} | {fmt(s.recorded_radius)} "
                f"({s.recorded_basis}, {fmt(s.recorded_lam)}) | {plus_minus(s.mean, s.std)} | "
                f"{len(s.available)} of {len(s.lambdas)} | {100 * s.budget:g}% statistical, {s.samples} "
                "samples |"
            )
        for failure in report.tubes.failures:
            lines.append(
                f"| {failure.get('system', '')} | {failure.get('method', '')} | {failure.get('model', '')} | "
                f"- | none ({failure.get('reason', '')}) | | | |"
            )
    if report.timing:
        lines += ["", "## Controller execution time", ""]
        for t in report.timing:
            lines += [
                f"{t.system}, {t.calls} calls on the same states, side by side in one run (median, p10-p90); the "
                f"geodesic controller over the NN one: {fmt(t.ratio_torch)}x (torch), {fmt(t.ratio_numpy)}x "
                f"(numpy); paper: about {t.paper_ratio:g}x.",
                "",
                "| controller | model | median (ms) | p10 (ms) | p90 (ms) |",
                "|---|---|---:|---:|---:|",
            ]
            for tr in t.rows:
                if tr.median_s is None:
                    lines.append(f"| {tr.label} | {tr.model} | {tr.note or 'none'} | | |")
                    continue
                lines.append(
                    f"| {tr.label} | {tr.model} | {1e3 * tr.median_s:.4g} | {1e3 * (tr.p10_s or 0):.4g} | "
                    f"{1e3 * (tr.p90_s or 0):.4g} |"
                )
            lines.append("")
    if report.violations:
        lines += [
            "",
            "## Violations of C1..C4 and the budget-0 status",
            "",
            "Training: the last epoch of the recorded history (C1: share of training samples where Q is not "
            "negative definite; C2 and C4 are not recorded per epoch). Test: the recorded verification on "
            "fresh float64 samples (C1, C2 at the recorded tube's budget; C4 is an equality: its largest "
            "|entry|). Budget 0: Q negative definite at every fresh sample and every falsifier point.",
            "",
            "| system | method | model | train C1 | train C3 | test C1 | test C2 | Q indefinite (uniform / "
            "faces) | test C3 | test C4 max | budget 0 | falsifier points with Q indefinite | certificate |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---|",
        ]

        def pct(v: float | None) -> str:
            return "-" if v is None else f"{100 * v:.3g}%"

        for v in report.violations:
            c1 = v.train_c1[-1] if v.train_c1 else (v.train_ccm[-1] if v.train_ccm else None)
            budget0 = "-" if v.budget0_certified is None else ("**yes**" if v.budget0_certified else "no")
            if v.continuum_certified:
                budget0 += " (continuum proof)"
            falsified = (
                "-" if v.q_failures_falsifier is None else f"{v.q_failures_falsifier:,} of {v.falsifier_points or 0:,}"
            )
            c3 = v.train_c3[-1] if v.train_c3 else None
            lines.append(
                f"| {v.system} | {v.label} | {v.model} | {pct(c1)} | {pct(c3)} "
                f"| {pct(v.test_c1)} | {pct(v.test_c2)} | {pct(v.test_q_indefinite)} / "
                f"{pct(v.test_q_indefinite_boundary)} | {pct(v.test_c3)} | {fmt(v.test_c4_max_abs)} | "
                f"{budget0} | {falsified} | {v.certificate} |"
            )
    if report.planning is not None:
        p = report.planning
        lines += [
            "",
            f"## Motion planning: the published PVTOL scenario at sigma = {p.sigma:g}",
            "",
            f"`{p.scenario_file}`. Paper (its Fig. 7): NN-CCM's tube makes the goal unsafe; NN-RCCM-P plans and flies.",
            "",
            "| tube | model | position tube | status | final time | clearance | closed-loop "
            "runs | max deviation | exits | collisions | reason |",
            "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---|",
        ]
        for pr in p.rows:
            exits = "-" if pr.tube_exits is None else pr.tube_exits
            collisions = "-" if pr.collisions is None else pr.collisions
            lines.append(
                f"| {pr.label} | {pr.model} | {fmt(pr.position_tube)} | {pr.status} | "
                f"{fmt(pr.final_time)} | {fmt(pr.min_clearance)} | {pr.closed_loop_runs} | "
                f"{fmt(pr.max_position_deviation)} | {exits} | {collisions} | {pr.reason or ''} |"
            )
    if report.claims:
        lines += [
            "",
            "## Claims of the paper that tubeplan does not reproduce (and the ones it does)",
            "",
            "| claim | paper | tubeplan (measured) | verdict | reason | source |",
            "|---|---|---|---|---|---|",
        ]
        order = {"not reproduced": 0, "not measured": 1, "reproduced": 2}
        for c in sorted(report.claims, key=lambda c: order.get(c.verdict, 3)):
            lines.append(f"| {c.claim} | {c.paper} | {c.tubeplan} | **{c.verdict}** | {c.reason} | {c.source} |")
    if report.estimate is not None:
        e = report.estimate
        lines += [
            "",
            "## The full run (retraining every recipe): an estimate",
            "",
            f"About **{minutes_text(e.total_s)}** on this 2-core machine, an *estimate*: training from the recorded "
            "SDP solve seconds (RCCM-P) or the documented wall times (the learned recipes' records carry epochs, "
            "not seconds), the final verification from each model's recorded seconds"
            + (
                f", and {minutes_text(e.evaluation_s)} for 100 runs of each geodesic-controller row"
                if e.evaluation_s
                else ""
            )
            + "."
            + (f" No time known for: {', '.join(e.unknown)}." if e.unknown else ""),
            "",
            "| recipe | stages | training | final verification | measured in this run | basis |",
            "|---|---:|---:|---:|---:|---|",
        ]
        for re_ in e.recipes:
            measured = "-" if re_.measured_s is None else minutes_text(re_.measured_s)
            lines.append(
                f"| {re_.recipe} | {re_.stages} | {minutes_text(re_.training_s)} | "
                f"{minutes_text(re_.verification_s)} | {measured} | {re_.basis} |"
            )
    lines += ["", "## Wall time of this run", "", "| part | seconds |", "|---|---:|"]
    lines += [f"| {k} | {v:.1f} |" for k, v in report.seconds.items()]
    return "\n".join(lines) + "\n"
