"""Figures of ``tubeplan reproduce`` (:mod:`tubeplan.paper`): drawing only.

Each function takes the records an experiment returned and returns a
:class:`matplotlib.figure.Figure` made without pyplot (Agg canvas), so no global figure state
leaks; the caller saves it (``figure.savefig``).  The paper's figure, where it has a number, is
drawn beside ours.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from tubeplan.paper import (
    METHOD_LABELS,
    METHODS,
    PAPER_SYSTEMS,
    ControllerTiming,
    PlanningFigure,
    Table2,
    TubeFigure,
    ViolationRecord,
    paper_figure,
)
from tubeplan.paper.feedback import FeedbackFrontier

COLOURS = {"nnccm": "tab:orange", "nnrccm": "tab:blue", "rccm": "tab:gray"}
"""The paper's colours: NN-RCCM-P blue, NN-CCM orange, RCCM-P gray."""


def _figure(panels: int, width: float = 4.2, height: float = 3.4, rows: int = 1):
    columns = max(1, int(np.ceil(panels / rows)))
    figure = Figure(figsize=(width * columns, height * rows), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax in axes[panels:]:
        ax.set_visible(False)
    return figure, axes[:panels]


def _system_title(system: str) -> str:
    return f"{system} ({PAPER_SYSTEMS[system]})" if system in PAPER_SYSTEMS else system


def tracking_error_figure(table: Table2) -> Figure:
    """The paper's "tracking error comparisons": ||p - p*|| over time, mean +- one std band over the
    runs, log scale, one panel per system, one line per Table 2 cell with a figure."""
    systems = list(dict.fromkeys(r.system for r in table.rows))
    figure, axes = _figure(len(systems))
    for ax, system in zip(axes, systems):
        drawn = False
        for method in METHODS:
            row = table.cell(system, method)
            if row is None or row.curve is None:
                continue
            t = np.asarray(row.curve.t)
            mean = np.asarray(row.curve.mean)
            std = np.asarray(row.curve.std)
            keep = mean > 0  # x(0) = x*(0): the error starts at 0, off a log axis
            paper = "" if row.paper_mean is None else f"; paper {row.paper_mean:g}"
            ax.plot(
                t[keep],
                mean[keep],
                color=COLOURS[method],
                label=f"{row.label} ({row.mean:.3g}, {row.runs} runs{paper})",
            )
            low = np.maximum(mean - std, mean * 1e-2)
            ax.fill_between(t[keep], low[keep], (mean + std)[keep], color=COLOURS[method], alpha=0.25, lw=0)
            drawn = True
        missing = [
            f"{METHOD_LABELS[m]}: none"
            for m in METHODS
            if (row := table.cell(system, m)) is not None and row.curve is None
        ]
        if drawn:
            ax.set_yscale("log")
            ax.legend(fontsize=7, loc="lower right")
        if missing:
            ax.text(0.02, 0.98, "\n".join(missing), transform=ax.transAxes, va="top", fontsize=7)
        ax.set_title(_system_title(system), fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("||p - p*||")
    figure.suptitle(f"position tracking error, mean +- one std over the runs (sigma {table.sigma:g})", fontsize=10)
    return figure


def tube_figure(tubes: TubeFigure, quantity: str = "position") -> Figure:
    """The tube-size figure (``quantity`` "position": NN-RCCM-P's and RCCM-P's position tubes and
    NN-CCM's tube for all states) or the input-tube figure ("input"): bars of the mean over the
    rates with a tube, error bars one std, per system; the recorded tube as a diamond; the count
    of rates with a tube under each bar."""
    wanted = ("position", "all_states_ccm") if quantity == "position" else ("input",)
    sweeps = [s for s in tubes.sweeps if s.quantity in wanted]
    systems = list(dict.fromkeys(s.system for s in sweeps))
    figure = Figure(figsize=(max(5.0, 2.2 * len(systems) + 2), 4.2), layout="constrained")
    ax = figure.subplots()
    width = 0.8 / len(METHODS)
    labelled: set[str] = set()
    for i, system in enumerate(systems):
        for j, method in enumerate(METHODS):
            sweep = next((s for s in sweeps if s.system == system and s.method == method), None)
            x = i + (j - (len(METHODS) - 1) / 2) * width
            if sweep is None:
                continue
            label = METHOD_LABELS[method] + (" (all states, CCM)" if sweep.quantity == "all_states_ccm" else "")
            if sweep.mean is not None:
                ax.bar(
                    x,
                    sweep.mean,
                    width * 0.9,
                    yerr=sweep.std,
                    color=COLOURS[method],
                    capsize=3,
                    label=None if label in labelled else label,
                )
                labelled.add(label)
            if sweep.recorded_radius is not None:
                ax.plot([x], [sweep.recorded_radius], marker="D", color="black", ms=4, ls="none")
            ax.text(
                x,
                0.01,
                f"{len(sweep.available)}/{len(sweep.lambdas)}",
                ha="center",
                va="bottom",
                fontsize=7,
                transform=ax.get_xaxis_transform(),
                color="white" if sweep.mean is not None else "black",
            )
    ax.plot([], [], marker="D", color="black", ls="none", ms=4, label="recorded tube (its own budget)")
    ax.set_xticks(range(len(systems)))
    ax.set_xticklabels([_system_title(s) for s in systems], fontsize=8)
    if any(s.mean is not None or s.recorded_radius is not None for s in sweeps):
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no tube at any rate", transform=ax.transAxes, ha="center")
    ax.set_ylabel(f"{'position' if quantity == 'position' else 'input'} tube radius (sigma = 1)")
    budget = sweeps[0].budget if sweeps else 0.01
    samples = sweeps[0].samples if sweeps else 0
    ax.set_title(
        f"{quantity} tubes over lambda in [0.5, 2.0]: mean +- std over the rates with a tube\n(rates with "
        f"a tube at the bar's foot; {100 * budget:g}% statistical, {samples} samples per model)",
        fontsize=8,
    )
    ax.legend(fontsize=7)
    return figure


def controller_time_figure(timings: list[ControllerTiming]) -> Figure:
    """Median seconds per call (error bars p10-p90) of each controller, log scale, the ratio in
    the title; the paper's "about 50x" beside it."""
    figure, axes = _figure(max(1, len(timings)), width=5.0)
    for ax, timing in zip(axes, timings):
        rows = [r for r in timing.rows if r.median_s is not None]
        medians = np.array([1e3 * float(r.median_s or 0) for r in rows])
        low = medians - np.array([1e3 * float(r.p10_s or r.median_s or 0) for r in rows])
        high = np.array([1e3 * float(r.p90_s or r.median_s or 0) for r in rows]) - medians
        colours = [COLOURS["rccm"] if r.kind == "geodesic" else COLOURS["nnrccm"] for r in rows]
        ax.bar(range(len(rows)), medians, yerr=[low, high], color=colours, capsize=3)
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels([r.label for r in rows], rotation=20, ha="right", fontsize=7)
        if rows:
            ax.set_yscale("log")
        ax.set_ylabel("ms per call (median, p10-p90)")
        ratio = " / ".join(
            f"{v:.0f}x {k}" for k, v in (("torch", timing.ratio_torch), ("numpy", timing.ratio_numpy)) if v is not None
        )
        ax.set_title(f"{timing.system}: geodesic over NN {ratio}; paper about {timing.paper_ratio:g}x", fontsize=8)
    if not timings:
        axes[0].text(
            0.5, 0.5, "no system with both an NN and an RCCM-P model", ha="center", transform=axes[0].transAxes
        )
    return figure


def violation_figure(violations: list[ViolationRecord]) -> Figure:
    """Per model: C1 (and NN-CCM's CCM condition) and C3 violation fractions per training epoch
    (lines) and at test (markers at the right, from the recorded verification), one panel per
    model; the budget-0 / falsifier status in each title."""
    figure, axes = _figure(
        max(1, len(violations)), width=3.6, height=3.0, rows=max(1, int(np.ceil(len(violations) / 4)))
    )
    for ax, v in zip(axes, violations):
        epochs = np.asarray(v.epochs, dtype=float)
        end = (epochs[-1] if len(epochs) else 0) + 1.5
        for values, name, colour in (
            (v.train_c1, "C1 (train)", "tab:blue"),
            (v.train_ccm, "CCM (train)", "tab:orange"),
            (v.train_c3, "C3 (train)", "tab:green"),
        ):
            if values and any(x is not None for x in values):
                y = np.array([np.nan if x is None else max(x, 1e-6) for x in values])
                ax.plot(epochs, y, color=colour, label=name, lw=1)
        for k, (value, name, colour, marker) in enumerate(
            (
                (v.test_c1, "C1 (test)", "tab:blue", "o"),
                (v.test_c2, "C2 (test)", "tab:purple", "s"),
                (v.test_q_indefinite, "Q indefinite (test)", "tab:red", "x"),
                (v.test_c3, "C3 (test)", "tab:green", "^"),
            )
        ):
            if value is not None:  # side by side at the right of the training epochs
                ax.plot([end + 0.4 * k], [max(value, 1e-6)], marker=marker, color=colour, ls="none", label=name)
        ax.set_yscale("log")  # every value is clipped to 1e-6 and above
        ax.set_ylim(5e-7, 1.5)
        status = (
            "budget 0: yes"
            if v.budget0_certified
            else f"budget 0: no ({v.q_failures_falsifier or 0:,} falsifier pts)"
            if v.budget0_certified is not None
            else "budget 0: -"
        )
        if v.continuum_certified:
            status += ", proof"
        ax.set_title(f"{v.model}\n{status}", fontsize=7)
        ax.set_xlabel("epoch (test at the right)", fontsize=7)
        ax.tick_params(labelsize=6)
        if not v.epochs:
            ax.text(0.5, 0.5, "no training history\n(SDP)", transform=ax.transAxes, ha="center", fontsize=7)
    if violations:
        axes[0].set_ylabel("fraction violated (1e-6 = none)", fontsize=7)
        handles: dict[str, Any] = {}
        for ax in axes:
            for h, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, h)
        figure.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=7, fontsize=7)
    return figure


def motion_planning_figure(planning: PlanningFigure) -> Figure:
    """One panel per planning row: a solved plan drawn by
    :func:`tubeplan.plots.plan_figures.workspace_figure`; a rejected one as the scenario with its
    obstacles inflated by that tube and the reason."""
    from matplotlib.patches import Circle

    from tubeplan.plots.plan_figures import workspace_figure
    from tubeplan.records import PlanRecord

    figure, axes = _figure(max(1, len(planning.rows)), width=5.0, height=5.0)
    scenario = planning.scenario
    for ax, row in zip(axes, planning.rows):
        if row.plan is not None and row.plan.get("nominal"):
            workspace_figure(PlanRecord.from_data(row.plan), ax)
            ax.set_title(
                f"{row.label}: {row.status}\nposition tube {row.position_tube:.3g}, "
                f"T = {row.final_time:.1f} s, {row.closed_loop_runs} closed-loop runs, "
                f"{row.tube_exits} exits",
                fontsize=8,
            )
            continue
        ws = scenario["workspace"]
        ax.set_xlim(*ws["x"])
        ax.set_ylim(*ws["z"])
        ax.set_aspect("equal")
        tube = row.position_tube or 0.0
        for obstacle in scenario.get("obstacles", []):
            if obstacle.get("type") == "circle":
                cx, cz = obstacle["center"]
                ax.add_patch(Circle((cx, cz), obstacle["radius"] + tube, color="tab:red", alpha=0.12, lw=0))
                ax.add_patch(Circle((cx, cz), obstacle["radius"], color="black", alpha=0.8, lw=0))
        ax.plot(*scenario["start"]["position"], "go", label="start")
        ax.plot(*scenario["goal"]["position"], "r*", ms=12, label="goal")
        tube_text = "none" if row.position_tube is None else f"{row.position_tube:.3g}"
        ax.set_title(f"{row.label}: {row.status}\ntube {tube_text} (obstacles inflated in red)", fontsize=8)
        if row.reason:
            wrapped = "\n".join(row.reason[i : i + 60] for i in range(0, min(len(row.reason), 240), 60))
            ax.text(
                0.02,
                0.02,
                wrapped,
                transform=ax.transAxes,
                fontsize=6,
                va="bottom",
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0},
            )
        ax.legend(fontsize=7, loc="upper left")
    figure.suptitle(f"{planning.scenario_file} at sigma = {planning.sigma:g}", fontsize=10)
    return figure


__all__ = [
    "controller_time_figure",
    "motion_planning_figure",
    "tracking_error_figure",
    "tube_figure",
    "violation_figure",
]


def feedback_figure(feedback: FeedbackFrontier, table: Table2 | None = None) -> Figure:
    """Tracking error against LQR gain, unclipped (filled, labelled with the share of steps
    outside U) and clipped to U (open), one panel per system, with the paper's Table 2 figures
    and tubeplan's cells as horizontal lines."""
    systems = list(dict.fromkeys(r.system for r in feedback.rows))
    figure, axes = _figure(max(1, len(systems)))
    for ax, system in zip(axes, systems):
        rows = feedback.of(system)
        for clipped, marker, label in ((False, "o-", "LQR"), (True, "s--", "LQR clipped to U")):
            chosen = [r for r in rows if r.clipped == clipped and r.mean is not None]
            if not chosen:
                continue
            ax.plot(
                [r.gain for r in chosen],
                [r.mean for r in chosen],
                marker,
                color="black",
                mfc="none" if clipped else "black",
                label=label,
            )
            if not clipped:
                for r in chosen:
                    ax.annotate(
                        "-" if r.steps_outside is None else f"{r.steps_outside:.0%}",
                        (r.gain, r.mean),
                        textcoords="offset points",
                        xytext=(4, 4),
                        fontsize=7,
                    )
        for method in METHODS:
            paper_mean, _, _ = paper_figure(system, method)
            if paper_mean is not None:
                ax.axhline(paper_mean, color=COLOURS[method], ls=":", label=f"paper {METHOD_LABELS[method]}")
            cell = table.cell(system, method) if table is not None else None
            if cell is not None and cell.mean is not None:
                ax.axhline(cell.mean, color=COLOURS[method], ls="-", lw=0.8, label=f"tubeplan {METHOD_LABELS[method]}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("max |K| of the LQR gain")
        ax.set_ylabel("total position tracking error")
        sets = rows[0].sets if rows else "paper"
        ax.set_title(f"{_system_title(system)}, {sets} sets", fontsize=9)
        ax.legend(fontsize=6)
    figure.suptitle("linear feedback on Table 2's protocol (labels: steps with inputs outside U)", fontsize=10)
    return figure
