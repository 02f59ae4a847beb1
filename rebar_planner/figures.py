"""Top-view figures of a grid, with optional torso path and footholds (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from rebar_planner.core.grid import RebarGrid

LEG_COLORS = {"FL": "tab:red", "FR": "tab:blue", "RL": "tab:orange", "RR": "tab:green"}


def draw_grid(ax, grid: RebarGrid, tall_obstacle_height_m: float = 0.15) -> None:
    """Bars as lines, obstacles as filled footprints (tall ones darker), start and goal."""
    for bar in grid.bars:
        ax.plot([bar.start[0], bar.end[0]], [bar.start[1], bar.end[1]], color="saddlebrown", lw=1.2, zorder=1)
    for obstacle in grid.obstacles:
        tall = obstacle.top_z >= tall_obstacle_height_m
        ax.add_patch(Polygon(obstacle.footprint(), closed=True, zorder=2, alpha=0.8,
                             color="dimgray" if tall else "orange",
                             label="tall obstacle" if tall else "low obstacle"))
    ax.plot(grid.start.x, grid.start.y, "g^", ms=10, zorder=5, label="start")
    ax.plot(grid.goal.x, grid.goal.y, "r*", ms=12, zorder=5, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), loc="upper left", fontsize=7)


def save_top_view(grid: RebarGrid, path: Path, torso_path: np.ndarray | None = None,
                  footholds: list[tuple[str, np.ndarray]] | None = None, title: str | None = None) -> Path:
    """Write the top view as PNG and return its path."""
    fig, ax = plt.subplots(figsize=(8, 6))
    draw_grid(ax, grid)
    if torso_path is not None and len(torso_path):
        ax.plot(torso_path[:, 0], torso_path[:, 1], "m-", lw=2, zorder=3, label="torso path")
    for leg, point in footholds or []:
        ax.plot(point[0], point[1], "o", color=LEG_COLORS.get(leg, "k"), ms=4, zorder=4)
    ax.set_title(title or grid.name)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
