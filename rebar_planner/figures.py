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


def save_trial_figures(records: list[dict], out_dir: Path, title: str = "") -> list[Path]:
    """The paper's Figs. 5-7 from trial records (trials.jsonl): progress, search time, TO times, outcomes."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not records:
        return []
    index = np.array([r["index"] for r in records])
    sub = [r["subproblems"] for r in records]
    succeeded = np.array([s["succeeded"] for s in sub])
    failed = np.array([s["failed"] for s in sub])
    skipped = np.array([s["not_attempted"] for s in sub])
    total = np.maximum(succeeded + failed + skipped, 1)
    reached = np.array([r["reached_goal"] for r in records])

    def times(key: str) -> np.ndarray:
        return np.array([np.nan if r["to_time_s"][key] is None else r["to_time_s"][key] for r in records])

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    ax = axes[0, 0]
    ax.plot(index, succeeded / total, "o-", ms=3, label="progress through the lead")
    ax.plot(index[reached], np.ones(reached.sum()), "g*", ms=8, label="reached the goal")
    ax.set_ylabel("fraction of transitions solved")
    ax.set_ylim(-0.05, 1.1)
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    ax.plot(index, [r["search_time_s"] * 1e3 for r in records], "o-", ms=3)
    ax.set_ylabel("graph search time [ms]")
    ax = axes[1, 0]
    ax.fill_between(index, times("min"), times("max"), alpha=0.3, label="min-max")
    ax.plot(index, times("mean"), "o-", ms=3, label="mean")
    ax.set_ylabel("TO solve time [s]")
    ax.set_xlabel("trial")
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    ax.bar(index, succeeded, color="tab:green", label="success")
    ax.bar(index, failed, bottom=succeeded, color="tab:red", label="failure")
    ax.bar(index, skipped, bottom=succeeded + failed, color="lightgray", label="not attempted")
    ax.set_ylabel("subproblems")
    ax.set_xlabel("trial")
    ax.legend(fontsize=7)
    fig.suptitle(title or "experience accumulation")
    fig.tight_layout()
    path = out_dir / "trials.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
