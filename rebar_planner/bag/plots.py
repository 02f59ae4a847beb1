"""Figures of a recorded run (matplotlib, PNG): base top view, joint states, base tracking."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from rebar_planner.bag.series import GridGeometry, JointSeries, PoseSeries, ReferenceTrajectory, TrackingError
from rebar_planner.core.geometry import rectangle_corners


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_top_view(path: Path, odom: PoseSeries | None, reference: ReferenceTrajectory | None,
                  torso: np.ndarray | None, grid: GridGeometry | None) -> Path:
    """Bars and obstacles (if recorded), the planned torso path, reference and measured base xy."""
    fig, ax = plt.subplots(figsize=(8, 6))
    if grid is not None:
        for (x0, y0), (x1, y1) in grid.bars:
            ax.plot([x0, x1], [y0, y1], color="saddlebrown", lw=1.0, zorder=1)
        for cx, cy, sx, sy, yaw in grid.obstacles:
            ax.add_patch(Polygon(rectangle_corners((cx, cy), (sx, sy), yaw), closed=True, color="dimgray", alpha=0.7,
                                 zorder=2))
    if torso is not None and len(torso):
        ax.plot(torso[:, 0], torso[:, 1], "m--", lw=1.5, label="torso path", zorder=3)
    if reference is not None and len(reference.xyz):
        ax.plot(reference.xyz[:, 0], reference.xyz[:, 1], "b-", lw=1.5, label="reference base", zorder=4)
    if odom is not None and len(odom.xyz):
        ax.plot(odom.xyz[:, 0], odom.xyz[:, 1], "r-", lw=1.2, label="measured base (odom)", zorder=5)
        ax.plot(odom.xyz[0, 0], odom.xyz[0, 1], "g^", ms=8, zorder=6, label="first sample")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("base trajectory, top view")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_joint_states(path: Path, joints: JointSeries) -> Path:
    """Positions, velocities and efforts of every joint over time (one line per joint)."""
    fields = [("position", "position [rad]"), ("velocity", "velocity [rad/s]"), ("effort", "effort [N m]")]
    shown = [(f, label) for f, label in fields if np.isfinite(getattr(joints, f)).any()]
    fig, axes = plt.subplots(max(len(shown), 1), 1, figsize=(10, 2.6 * max(len(shown), 1)), sharex=True, squeeze=False)
    t = joints.time_s - joints.time_s[0] if joints.time_s.size else joints.time_s
    for ax, (name, label) in zip(axes[:, 0], shown, strict=False):
        values = getattr(joints, name)
        for j, joint in enumerate(joints.names):
            ax.plot(t, values[:, j], lw=0.8, label=joint)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"joint states ({len(joints.names)} joints, {t.size} samples)")
    if joints.names:
        axes[0, 0].legend(loc="upper right", fontsize=6, ncol=4)
    return _save(fig, path)


def plot_tracking(path: Path, error: TrackingError) -> Path:
    """Measured against reference base position per axis, and the position error norm."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    t = error.time_s - error.time_s[0] if error.time_s.size else error.time_s
    for i, axis in enumerate("xyz"):
        axes[i].plot(t, error.reference[:, i], "b-", lw=1.2, label="reference")
        axes[i].plot(t, error.measured[:, i], "r-", lw=0.9, label="measured")
        axes[i].set_ylabel(f"{axis} [m]")
        axes[i].grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"base tracking (RMS position error {error.rms_m * 1000:.1f} mm)")
    axes[3].plot(t, error.error_m * 1000, "k-", lw=1.0)
    axes[3].set_ylabel("|error| [mm]")
    axes[3].set_xlabel("time [s]")
    axes[3].grid(True, alpha=0.3)
    return _save(fig, path)
