"""Figures of a plan record (see :mod:`tubeplan.evaluate.plan_run`); drawing only, no computing
beyond geometry for display."""

from __future__ import annotations

from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MplPath
from shapely.geometry import LineString

if TYPE_CHECKING:  # the records are drawn here, never built: the types are for reading only
    from tubeplan.records import PlanRecord


def _fill(ax, geometry, **style):
    """Draw each polygon of ``geometry`` with its holes (a wall ring around a maze is a polygon
    whose inside is free: filling its outline alone would paint the whole map)."""
    geometries = getattr(geometry, "geoms", [geometry])
    handles = []
    for g in geometries:
        if g.is_empty or g.geom_type != "Polygon":
            continue
        rings = [np.asarray(g.exterior.coords)] + [np.asarray(ring.coords) for ring in g.interiors]
        vertices = np.concatenate(rings)
        codes = np.concatenate(
            [[MplPath.MOVETO] + [MplPath.LINETO] * (len(ring) - 2) + [MplPath.CLOSEPOLY] for ring in rings]
        )
        handles.append(ax.add_patch(PathPatch(MplPath(vertices, codes), **style)))
        style = {**style, "label": None}  # one legend entry per kind
    return handles


LARGE_SIDE = 30.0
"""A workspace side (m) above which the figure is drawn for a map: larger, thinner lines, the
legend below the axes and an inset on the tightest passage."""


def tightest_point(record: PlanRecord) -> tuple[np.ndarray, float] | None:
    """The nominal knot nearest to an obstacle and its distance, or None (no nominal or no
    obstacle)."""
    import shapely

    obstacles = record.scenario.obstacle_union()
    if record.nominal is None or obstacles.is_empty:
        return None
    positions = np.asarray(record.nominal.x)[:, :2]
    distances = shapely.distance(obstacles, shapely.points(positions))
    index = int(np.argmin(distances))
    return positions[index], float(distances[index])


def is_large(record: PlanRecord) -> bool:
    ws = record.scenario.workspace
    return max(ws.x[1] - ws.x[0], ws.z[1] - ws.z[0]) > LARGE_SIDE


def workspace_figure(record: PlanRecord, ax=None, inset: bool = True):
    """Obstacles, their inflation, the nominal path with its position tube, closed-loop runs;
    on a map (a side above LARGE_SIDE) an inset zooms on the nominal's tightest passage.
    Returns the axes."""
    scenario = record.scenario
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 6.5))
    ws = scenario.workspace
    ax.set_xlim(*ws.x)
    ax.set_ylim(*ws.z)
    ax.set_aspect("equal")
    draw_scene(ax, record)
    large = is_large(record)
    ax.set_xlabel("px (m)")
    ax.set_ylabel("pz (m)")
    ax.set_title(f"{scenario.name}: {record.status.value}")
    if large:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=4, fontsize=7, frameon=False)
    else:
        ax.legend(loc="upper left", fontsize=7)
    tight = tightest_point(record) if large and inset else None
    if tight is not None:
        centre, distance = tight
        half = max(3.0 * (float(record.bounds.get("inflation", 0.0)) + distance), 2.0)
        zoom = ax.inset_axes((1.04, 0.4, 0.6, 0.6))  # beside the map: nothing of it hidden
        draw_scene(zoom, record, thin=False)
        zoom.set_xlim(centre[0] - half, centre[0] + half)
        zoom.set_ylim(centre[1] - half, centre[1] + half)
        zoom.set_aspect("equal")
        zoom.set_xticks([])
        zoom.set_yticks([])
        zoom.set_title(f"tightest: {distance:.2f} m to a wall", fontsize=7)
        ax.indicate_inset_zoom(zoom, edgecolor="black")
    return ax


def draw_scene(ax, record: PlanRecord, thin: bool | None = None) -> None:
    """Everything of the workspace figure but its frame (used for the map and its inset)."""
    scenario = record.scenario
    thin = is_large(record) if thin is None else thin
    width = 0.5 if thin else 1.0
    obstacles = scenario.obstacle_union()
    inflation = float(record.bounds.get("inflation", 0.0))
    if not obstacles.is_empty:
        _fill(
            ax,
            obstacles.buffer(inflation),
            facecolor="#f4c7c3",
            edgecolor="#d9534f",
            lw=0.8 * width,
            ls="--",
            label=f"inflated by {inflation:.2f} m",
        )
        _fill(ax, obstacles, facecolor="#555555", edgecolor="black", lw=0.8 * width, label="obstacles")
    if record.seed_path:
        seed = np.asarray(record.seed_path)
        ax.plot(seed[:, 0], seed[:, 1], color="#777777", lw=width, ls=":", label="seed route")
    nominal = record.nominal
    if nominal is not None:
        x = np.asarray(nominal.x)
        tube = record.tubes.position
        band = LineString(x[:, :2]).buffer(tube)
        _fill(ax, band, facecolor="#9ecae1", edgecolor="none", alpha=0.6, label=f"position tube {tube:.2f} m")
        ax.plot(x[:, 0], x[:, 1], color="#08519c", lw=1.5 * width, ls="--", label="nominal")
    loop = record.closed_loop
    if loop is not None:
        for index, (kind, data) in enumerate(loop.kinds.items()):
            for run, trajectory in enumerate(data.trajectories):
                path = np.asarray(trajectory)
                ax.plot(
                    path[:, 0],
                    path[:, 1],
                    lw=0.8 * width,
                    color=f"C{index + 1}",
                    alpha=0.8,
                    label=f"closed loop ({kind})" if run == 0 else None,
                )
    ax.plot(*scenario.start.position, "o", color="green", label="start")
    ax.plot(*scenario.goal.position, "*", color="gold", markersize=14, markeredgecolor="black", label="goal")


def input_figure(record: PlanRecord, axes=None):
    """Nominal inputs over time with the tightened bounds and the input tube; returns the axes."""
    nominal = record.nominal
    if axes is None:
        _, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    if nominal is None:
        axes[0].set_title(f"no trajectory ({record.status.value})")
        return axes
    t = np.asarray(nominal.t)
    u = np.asarray(nominal.u)
    tube = record.tubes.input
    bounds = record.bounds
    for j, ax in enumerate(axes):
        ax.stairs(u[:, j], t, color="#08519c", lw=1.5, label="nominal u*")
        ax.fill_between(
            t[:-1],
            u[:, j] - tube,
            u[:, j] + tube,
            step="post",
            color="#9ecae1",
            alpha=0.6,
            label=f"input tube {tube:.2f}",
        )
        ax.axhline(bounds["u_low"][j], color="#d9534f", ls="--", lw=1, label="U shrunk by the tube")
        ax.axhline(bounds["u_high"][j], color="#d9534f", ls="--", lw=1)
        ax.axhline(bounds["u_low"][j] - tube, color="black", lw=0.8, label="U")
        ax.axhline(bounds["u_high"][j] + tube, color="black", lw=0.8)
        ax.set_ylabel(f"u{j + 1} (N)")
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    return axes


def save_plan_figures(record: PlanRecord, directory) -> list[str]:
    """Write workspace.png and inputs.png into ``directory``; returns the paths."""
    from pathlib import Path

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    figure, ax = plt.subplots(figsize=(15.0, 10.0) if is_large(record) else (6.5, 6.5))
    workspace_figure(record, ax)
    if is_large(record):
        figure.subplots_adjust(left=0.05, right=0.62, bottom=0.12, top=0.95)
    else:
        figure.tight_layout()
    paths.append(str(directory / "workspace.png"))
    figure.savefig(paths[-1], dpi=150 if is_large(record) else 120)
    plt.close(figure)
    figure, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    input_figure(record, axes)
    figure.tight_layout()
    paths.append(str(directory / "inputs.png"))
    figure.savefig(paths[-1], dpi=120)
    plt.close(figure)
    return paths


__all__ = ["input_figure", "save_plan_figures", "tightest_point", "workspace_figure"]
