"""An animation of a plan record: the vehicle with its attitude flying the nominal inside its
position tube, the closed-loop runs beside it.  GIF through Pillow, MP4 where ffmpeg is found."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.patches import Circle

from tubeplan.plots.plan_figures import draw_scene, is_large

if TYPE_CHECKING:  # the records are drawn here, never built: the types are for reading only
    from tubeplan.records import PlanRecord

FOLLOW_HALF_WIDTH = 8.0
"""On a map (see ``plan_figures.LARGE_SIDE``) the view follows the vehicle, this many metres
either side of it, beside a small overview of the whole map."""
MAX_FRAMES = 600
"""Most frames of one animation (the speed-up grows to fit a long flight)."""


def _vehicle_outline(x: float, z: float, phi: float, arm: float) -> tuple[np.ndarray, np.ndarray]:
    """The body (a bar of half-length ``arm``) and its two rotor posts, turned by the attitude."""
    c, s = np.cos(phi), np.sin(phi)
    across = np.array([c, s]) * arm
    up = np.array([-s, c]) * 0.3 * arm
    centre = np.array([x, z])
    body = np.stack([centre - across, centre + across])
    posts = np.stack([centre - across, centre - across + up, centre + across, centre + across + up])
    return body, posts


def animate_plan(
    record: PlanRecord, out: Path, speed: float = 1.0, fps: int = 15, arm: float | None = None
) -> tuple[Path, int, float]:
    """Write an animation of ``record`` to ``out`` (.gif or .mp4) at ``speed`` times real time;
    returns (path, frames, the speed used: raised to fit MAX_FRAMES)."""
    if record.nominal is None:
        raise ValueError(f"the plan has no nominal trajectory to animate (status {record.status.value})")
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"{out}: the animation is written as .gif or .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError(f"{out}: writing .mp4 needs ffmpeg, which is not on PATH (write a .gif instead)")
    t = np.asarray(record.nominal.t, dtype=float)
    x = np.asarray(record.nominal.x, dtype=float)
    final = float(t[-1])
    speed = max(float(speed), final / (MAX_FRAMES / fps))
    frames = max(2, int(np.ceil(final / speed * fps)) + 1)
    times = np.linspace(0.0, final, frames)
    position = np.stack([np.interp(times, t, x[:, i]) for i in (0, 1)], axis=1)
    attitude = np.interp(times, t, x[:, 2])
    tube = record.tubes.position
    ws = record.scenario.workspace
    size = max(ws.x[1] - ws.x[0], ws.z[1] - ws.z[0])
    arm = arm if arm is not None else max(0.25, 0.012 * size)  # visible on a large map
    large = is_large(record)
    runs: list[np.ndarray] = []
    if record.closed_loop is not None:
        for data in record.closed_loop.kinds.values():
            runs.extend(np.asarray(path) for path in data.trajectories[:1])

    figure = plt.figure(figsize=(9.0, 6.0) if large else (6.0, 6.0))
    ax = figure.add_axes((0.08, 0.08, 0.58, 0.86) if large else (0.1, 0.08, 0.85, 0.86))
    draw_scene(ax, record, thin=False)
    ax.set_aspect("equal")
    ax.set_xlabel("px (m)")
    ax.set_ylabel("pz (m)")
    overview = None
    if large:
        overview = figure.add_axes((0.69, 0.5, 0.3, 0.44))
        draw_scene(overview, record, thin=True)
        overview.set_xlim(*ws.x)
        overview.set_ylim(*ws.z)
        overview.set_aspect("equal")
        overview.set_xticks([])
        overview.set_yticks([])
    else:
        ax.set_xlim(*ws.x)
        ax.set_ylim(*ws.z)
    (body_line,) = ax.plot([], [], color="black", lw=2.5, solid_capstyle="round", zorder=5)
    (posts_line,) = ax.plot([], [], color="black", lw=1.5, zorder=5)
    disc = Circle((0.0, 0.0), tube, facecolor="none", edgecolor="#08519c", lw=1.2, zorder=4)
    ax.add_patch(disc)
    run_dots = [ax.plot([], [], "o", color=f"C{k + 1}", ms=3, zorder=6)[0] for k in range(len(runs))]
    marker = overview.plot([], [], "o", color="red", ms=4)[0] if overview is not None else None
    title = ax.set_title("")

    def draw(frame: int):
        px, pz = position[frame]
        body, posts = _vehicle_outline(px, pz, attitude[frame], arm)
        body_line.set_data(body[:, 0], body[:, 1])
        posts_line.set_data(posts[[0, 1, 1, 0, 2, 3], 0], posts[[0, 1, 1, 0, 2, 3], 1])
        disc.center = (px, pz)
        fraction = times[frame] / max(final, 1e-9)
        for dot, path in zip(run_dots, runs):
            where = min(int(round(fraction * (len(path) - 1))), len(path) - 1)
            dot.set_data([path[where, 0]], [path[where, 1]])
        if large:
            ax.set_xlim(px - FOLLOW_HALF_WIDTH, px + FOLLOW_HALF_WIDTH)
            ax.set_ylim(pz - FOLLOW_HALF_WIDTH, pz + FOLLOW_HALF_WIDTH)
        if marker is not None:
            marker.set_data([px], [pz])
        title.set_text(f"{record.scenario.name}: t = {times[frame]:6.1f} s of {final:.1f} s ({speed:g}x)")
        return [body_line, posts_line, disc, title, *run_dots]

    animation = FuncAnimation(figure, draw, frames=frames, interval=1000.0 / fps, blit=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.stem + ".partial" + out.suffix)
    writer = PillowWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps)
    animation.save(str(partial), writer=writer, dpi=80)
    plt.close(figure)
    partial.replace(out)  # atomic: a half-written animation never carries the final name
    return out, frames, speed


__all__ = ["animate_plan"]
