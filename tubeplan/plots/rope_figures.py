"""Figures of the rope's closed-loop runs: the free end's deviation against its tube, and a frame
strip of the rope (true trajectory over the nominal). Draw only; the numbers come from
:func:`tubeplan.rope.closed_loop.run_rope_experiment`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from tubeplan.systems.rope import free_end, node_positions


def free_end_tube(result, report: dict[str, Any], ax=None):
    """||free end - free end*|| over time for every run, with the free end's tube radius."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 3.0))
    deviation = np.linalg.norm(free_end(result.x) - free_end(result.x_ref), axis=-1)
    for run in deviation:
        ax.plot(result.t, run, color="tab:blue", alpha=0.15, linewidth=0.8)
    radius = report["summary"]["tubes"]["free_end"]["radius"]
    if radius is not None:
        ax.axhline(radius, color="tab:red", linewidth=1.5, label=f"free-end tube {radius:.3g} m")
    ax.plot(
        [],
        [],
        color="tab:blue",
        label=f"{deviation.shape[0]} runs on the true rope" + ("" if radius is not None else " (no verified tube)"),
    )
    ax.set_xlabel("t (s)")
    ax.set_ylabel("free-end deviation (m)")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper right", fontsize=8)
    return ax


def frame_strip(result, run: int = 0, frames: int = 8, ax=None):
    """The rope at ``frames`` times of one run: true (solid) over the nominal (dashed), side by side."""
    if ax is None:
        _, ax = plt.subplots(figsize=(8.0, 2.4))
    indices = np.linspace(0, result.t.size - 1, frames).round().astype(int)
    spacing = 0.45
    for slot, k in enumerate(indices):
        actual, nominal = node_positions(result.x[run, k]), node_positions(result.x_ref[run, k])
        shift = np.array([slot * spacing - result.x_ref[run, k, 0], -result.x_ref[run, k, 1]])
        ax.plot(*(nominal + shift).T, "--", color="gray", linewidth=1)
        ax.plot(*(actual + shift).T, "-o", color="tab:blue", markersize=2, linewidth=1.2)
        ax.plot(*(actual[0] + shift), "s", color="black", markersize=4)
        ax.text(slot * spacing, 0.06, f"{result.t[k]:.1f} s", ha="center", fontsize=7)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return ax


def save_rope_figures(result, report: dict[str, Any], folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    figure, ax = plt.subplots(figsize=(6.0, 3.0))
    free_end_tube(result, report, ax)
    figure.tight_layout()
    paths.append(folder / "rope_free_end_tube.png")
    figure.savefig(paths[-1], dpi=110)
    plt.close(figure)
    figure, ax = plt.subplots(figsize=(8.0, 2.4))
    frame_strip(result, ax=ax)
    figure.tight_layout()
    paths.append(folder / "rope_frames.png")
    figure.savefig(paths[-1], dpi=110)
    plt.close(figure)
    return paths
