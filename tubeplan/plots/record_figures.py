"""Figures of a verification report and of a model's training history; drawing only."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:  # the records are drawn here, never built: the types are for reading only
    from tubeplan.records import ModelRecord, VerificationReport


HISTORY_FRACTIONS = {
    "q_viol": "Q not negative definite",
    "c1_viol": "C1 (contraction with disturbance)",
    "c3_viol": "C3 (controller realises the gain)",
    "ccm_viol": "CCM condition (NN-CCM)",
}
"""The violation fractions the trainer records per epoch (whichever a history has)."""


def verification_figure(report: VerificationReport, ax=None):
    """Tube radius (sigma times alpha) of every output at every budget, grouped by output; an
    output with no tube at a budget gets a marker 'none' instead of a bar. Returns the figure."""
    if ax is None:
        _, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(report.tubes) + 2), 4))
    budgets = report.budgets
    outputs = list(report.tubes)
    sigma = report.sigma or 1.0
    width = 0.8 / max(1, len(budgets))
    positions = np.arange(len(outputs))
    finite = [row.alpha * sigma for rows in report.tubes.values() for row in rows.values() if row.certified]
    floor = min(finite) / 3 if finite else 0.1
    for index, budget in enumerate(budgets):
        label = "budget 0 (certificate)" if budget == 0 else f"{budget:.1%} (statistical)"
        heights, missing = [], []
        for position, name in enumerate(outputs):
            row = report.tube(name, budget)
            if row is not None and row.certified:
                heights.append(row.alpha * sigma)
            else:
                heights.append(math.nan)
                missing.append(position)
        x = positions + (index - (len(budgets) - 1) / 2) * width
        ax.bar(x, heights, width, label=label, color=f"C{index}")
        for position in missing:
            ax.text(x[position], floor, "none", rotation=90, ha="center", va="bottom", fontsize=7)
    ax.set_xticks(positions, outputs)
    ax.set_yscale("log")
    ax.set_ylabel(f"tube radius at sigma {sigma:g}")
    status = "budget 0 holds" if report.certified else "no budget-0 tube"
    falsifier = f", falsifier {report.falsifier.points:,} points" if report.falsifier is not None else ""
    ax.set_title(f"verification: {report.samples:,} samples{falsifier}; {status}", fontsize=9)
    ax.legend(fontsize=7)
    return ax.figure


def history_figure(record: ModelRecord, ax=None):
    """Fractions of training samples that violate each condition per epoch (log scale). Returns the figure."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    epochs = [entry.get("epoch", index + 1) for index, entry in enumerate(record.history)]
    drawn = 0
    for key, label in HISTORY_FRACTIONS.items():
        values = [entry.get(key) for entry in record.history]
        if any(v is not None for v in values):
            ax.plot(epochs, [np.nan if v is None else max(float(v), 1e-6) for v in values], label=label)
            drawn += 1
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("fraction of training samples violated")
    ax.set_title(f"{record.system} {record.method}: training history", fontsize=9)
    if drawn:
        ax.legend(fontsize=7)
    return ax.figure
