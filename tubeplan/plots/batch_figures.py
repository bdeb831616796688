"""Figures of batch results (a :class:`tubeplan.records.BatchResult`); drawing only."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:  # the records are drawn here, never built: the types are for reading only
    from tubeplan.records import BatchResult, PlanRecord


KIND_UNITS = {
    "gap": "gap width, m",
    "corridor": "corridor width, m",
    "forest": "trees",
    "slalom": "opening, m",
    "window": "window width, m",
}


def feasibility_figure(result: BatchResult, ax=None):
    """Solved (1) or not (0) against difficulty, per model, with the rate per level; returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    rows = result.rows
    models = sorted({r.model for r in rows})
    for index, model in enumerate(models):
        mine = [r for r in rows if r.model == model and r.difficulty is not None]
        if not mine:
            continue
        levels = sorted({r.difficulty for r in mine if r.difficulty is not None})
        rate = [np.mean([r.status == "solved" for r in mine if r.difficulty == level]) for level in levels]
        ax.plot(levels, rate, "o-", color=f"C{index}", label=model, alpha=0.85, drawstyle="steps-mid")
    kinds = sorted({r.kind for r in rows if r.kind})
    ax.set_xlabel("difficulty (" + ", ".join(KIND_UNITS.get(k, k) for k in kinds) + ")")
    ax.set_ylabel("solved fraction")
    ax.set_ylim(-0.05, 1.05)
    if models:
        ax.legend(fontsize=8)
    ax.set_title("planning feasibility against difficulty")
    return ax


def timing_figure(result: BatchResult, ax=None):
    """Distribution of planning time (solved pairs) per model; returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    rows = result.rows
    models = sorted({r.model for r in rows})
    for index, model in enumerate(models):
        values = [r.planning_s for r in rows if r.model == model and r.status == "solved" and r.planning_s]
        if values:
            ax.hist(values, bins=20, alpha=0.6, color=f"C{index}", label=f"{model} (median {np.median(values):.2f} s)")
    ax.set_xlabel("scenario file to solved trajectory (s)")
    ax.set_ylabel("pairs")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title("planning time")
    return ax


def gallery_figure(records: list[PlanRecord], columns: int = 2):
    """Up to four plan records side by side (workspace, tube, closed-loop runs); returns the figure."""
    from tubeplan.plots.plan_figures import workspace_figure

    records = records[:4]
    rows_count = max(1, (len(records) + columns - 1) // columns)
    figure, axes = plt.subplots(rows_count, columns, figsize=(5.5 * columns, 5.5 * rows_count), squeeze=False)
    for ax, record in zip(axes.ravel(), records):
        workspace_figure(record, ax)
        ax.set_title(f"{record.scenario.name} / {Path(record.model.path).stem}: {record.status.value}", fontsize=9)
        ax.get_legend().remove()
    for ax in axes.ravel()[len(records) :]:
        ax.axis("off")
    figure.tight_layout()
    return figure


def gallery_rows(result: BatchResult) -> list[tuple[str, str]]:
    """(scenario, model) of up to four solved pairs spread over the batch, for the gallery."""
    solved = [r for r in result.rows if r.status == "solved"]
    return [(r.scenario, r.model) for r in solved[:: max(1, len(solved) // 4)][:4]]


def save_batch_figures(result: BatchResult, directory, plans: Sequence[PlanRecord] = ()) -> list[str]:
    """Write gallery.png (of ``plans``), feasibility.png and planning_time.png; returns the paths."""
    directory = Path(directory)
    paths = []
    if plans:
        figure = gallery_figure(list(plans))
        paths.append(str(directory / "gallery.png"))
        figure.savefig(paths[-1], dpi=100)
        plt.close(figure)
    for name, draw in (("feasibility.png", feasibility_figure), ("planning_time.png", timing_figure)):
        figure, ax = plt.subplots(figsize=(7, 4))
        draw(result, ax)
        figure.tight_layout()
        paths.append(str(directory / name))
        figure.savefig(paths[-1], dpi=120)
        plt.close(figure)
    return paths
