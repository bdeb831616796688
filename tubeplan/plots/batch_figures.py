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


def save_batch_figures(rows: list[dict[str, Any]], directory) -> list[str]:
    directory = Path(directory)
    paths = []
    for name, draw in (("feasibility.png", feasibility_figure), ("planning_time.png", timing_figure)):
        figure, ax = plt.subplots(figsize=(7, 4))
        draw(rows, ax)
        figure.tight_layout()
        paths.append(str(directory / name))
        figure.savefig(paths[-1], dpi=120)
        plt.close(figure)
    return paths
