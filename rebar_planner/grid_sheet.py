"""A sheet of grids seen from above: bars coloured by height, obstacles, start and goal poses (matplotlib, PNG).

Used by ``rebar grid show`` with several grids (e.g. a generated set, issue #15), to see at a glance what a
benchmark's grids look like.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.patches import Polygon

from rebar_planner.core.grid import Pose2D, RebarGrid


@dataclass(frozen=True)
class SheetStyle:
    """Layout and look of a sheet."""

    columns: int = 4
    panel_size_in: float = 3.6
    dpi: int = 110
    colormap: str = "viridis"
    bar_width_pt: float = 1.0
    tall_obstacle_height_m: float = 0.15  # as the grid_map node's default: taller blocks the torso
    pose_arrow_m: float = 0.2
    title_width_chars: int = 45


def _draw_pose(ax, pose: Pose2D, color: str, label: str, style: SheetStyle) -> None:
    dx, dy = style.pose_arrow_m * math.cos(pose.yaw), style.pose_arrow_m * math.sin(pose.yaw)
    ax.annotate("", xy=(pose.x + dx, pose.y + dy), xytext=(pose.x, pose.y), zorder=6,
                arrowprops={"arrowstyle": "->", "color": color, "lw": 1.8})
    ax.plot(pose.x, pose.y, "o", color=color, ms=5, zorder=6, label=label)


def draw_grid_panel(ax, grid: RebarGrid, norm: Normalize, style: SheetStyle) -> None:
    """One grid: bars coloured by axis height, obstacles (tall dark, low orange), start (green), goal (red)."""
    segments = np.array([[b.start[:2], b.end[:2]] for b in grid.bars])
    heights = np.array([0.5 * (b.start[2] + b.end[2]) for b in grid.bars])
    lines = LineCollection(segments, cmap=style.colormap, norm=norm, linewidths=style.bar_width_pt, zorder=1)
    lines.set_array(heights)
    ax.add_collection(lines)
    for obstacle in grid.obstacles:
        tall = obstacle.top_z >= style.tall_obstacle_height_m
        ax.add_patch(Polygon(obstacle.footprint(), closed=True, zorder=2, alpha=0.85,
                             color="dimgray" if tall else "darkorange"))
    _draw_pose(ax, grid.start, "green", "start", style)
    _draw_pose(ax, grid.goal, "red", "goal", style)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_title(textwrap.fill(grid.name.replace("+", "+ "), style.title_width_chars), fontsize=7)
    ax.tick_params(labelsize=6)


def save_grid_sheet(grids: list[RebarGrid], path: Path, style: SheetStyle | None = None,
                    title: str | None = None) -> Path:
    """Write a sheet of top views (one shared height colour scale) as PNG and return its path."""
    if not grids:
        raise ValueError("a grid sheet needs at least one grid")
    style = style or SheetStyle()
    columns = min(style.columns, len(grids))
    rows = math.ceil(len(grids) / columns)
    z = np.array([p[2] for g in grids for b in g.bars for p in (b.start, b.end)])
    norm = Normalize(vmin=float(z.min()), vmax=float(max(z.max(), z.min() + 1e-3)))
    fig, axes = plt.subplots(rows, columns, figsize=(style.panel_size_in * columns, style.panel_size_in * rows),
                             squeeze=False)
    for ax, grid in zip(axes.ravel(), grids, strict=False):
        draw_grid_panel(ax, grid, norm, style)
    for ax in axes.ravel()[len(grids):]:
        ax.set_axis_off()
    mappable = plt.cm.ScalarMappable(norm=norm, cmap=style.colormap)
    fig.colorbar(mappable, ax=axes.ravel().tolist(), shrink=0.6, label="bar axis height [m]")
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=style.dpi)
    plt.close(fig)
    return path
