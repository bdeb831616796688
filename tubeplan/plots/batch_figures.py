"""Figures of batch results (rows as written by :mod:`tubeplan.evaluate.batch`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def feasibility_figure(rows: list[dict[str, Any]], ax=None):
    """Solved (1) or not (0) against difficulty, per model and scenario kind, with the rate per level."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    models = sorted({r["model"] for r in rows})
    for index, model in enumerate(models):
        mine = [r for r in rows if r["model"] == model and r["difficulty"] is not None]
        if not mine:
            continue
        levels = sorted({r["difficulty"] for r in mine})
        rate = [np.mean([r["status"] == "solved" for r in mine if r["difficulty"] == level]) for level in levels]
        ax.plot(levels, rate, "o-", color=f"C{index}", label=model, alpha=0.85, drawstyle="steps-mid")
    kinds = sorted({r["kind"] for r in rows if r["kind"]})
    ax.set_xlabel("difficulty (" + ", ".join({"gap": "gap width, m", "corridor": "corridor width, m",
                                               "forest": "trees"}.get(k, k) for k in kinds) + ")")
    ax.set_ylabel("solved fraction")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    ax.set_title("planning feasibility against difficulty")
    return ax


def timing_figure(rows: list[dict[str, Any]], ax=None):
    """Distribution of planning time (solved pairs) per model."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    models = sorted({r["model"] for r in rows})
    data = [[r["planning_s"] for r in rows if r["model"] == m and r["status"] == "solved" and r["planning_s"]]
            for m in models]
    for index, (model, values) in enumerate(zip(models, data)):
        if values:
            ax.hist(values, bins=20, alpha=0.6, color=f"C{index}", label=f"{model} (median {np.median(values):.2f} s)")
    ax.set_xlabel("scenario file to solved trajectory (s)")
    ax.set_ylabel("pairs")
    ax.legend(fontsize=8)
    ax.set_title("planning time")
    return ax


def gallery_figure(records: list[dict[str, Any]], columns: int = 2):
    """Up to four plan records side by side (workspace, tube, closed-loop runs)."""
    from tubeplan.plots.plan_figures import workspace_figure

    records = records[:4]
    rows_count = max(1, (len(records) + columns - 1) // columns)
    figure, axes = plt.subplots(rows_count, columns, figsize=(5.5 * columns, 5.5 * rows_count), squeeze=False)
    for ax, record in zip(axes.ravel(), records):
        workspace_figure(record, ax)
        ax.set_title(f"{record['scenario']['name']} / {Path(record['model']['path']).stem}: {record['status']}",
                     fontsize=9)
        ax.get_legend().remove()
    for ax in axes.ravel()[len(records):]:
        ax.axis("off")
    figure.tight_layout()
    return figure


def save_batch_figures(rows: list[dict[str, Any]], directory) -> list[str]:
    import json

    directory = Path(directory)
    paths = []
    solved = [r for r in rows if r["status"] == "solved"]
    # a spread of solved plans: every k-th one, so the gallery spans the difficulty range
    chosen = solved[:: max(1, len(solved) // 4)][:4]
    records = []
    for row in chosen:
        path = directory / "plans" / f"{row['scenario']}__{row['model']}.json"
        if path.exists():
            records.append(json.loads(path.read_text()))
    if records:
        figure = gallery_figure(records)
        paths.append(str(directory / "gallery.png"))
        figure.savefig(paths[-1], dpi=100)
        plt.close(figure)
    for name, draw in (("feasibility.png", feasibility_figure), ("planning_time.png", timing_figure)):
        figure, ax = plt.subplots(figsize=(7, 4))
        draw(rows, ax)
        figure.tight_layout()
        paths.append(str(directory / name))
        figure.savefig(paths[-1], dpi=120)
        plt.close(figure)
    return paths
