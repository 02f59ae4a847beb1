"""Tracking report: reference against measured base pose and feet (paper Fig. 8c), as numbers and a figure.

Works on plain arrays recorded in a live run (the in-process loop, or topics read back from a
bag): base position RMS and maximum error, orientation error, foot position errors, and each
landing's lateral distance from its bar's axis at the measured touchdown.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from rebar_planner.core.geometry import line_distance_xy
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import LEGS


@dataclass(frozen=True)
class Landing:
    """One planned touchdown and where the foot really came down."""

    leg: str
    planned_time_s: float
    touchdown_time_s: float
    bar_id: int
    lateral_error_m: float  # horizontal distance of the foot centre from the bar axis, across the bar
    position_error_m: float  # distance from the planned foot position


@dataclass(frozen=True)
class TrackingReport:
    """Summary numbers of one tracked run."""

    duration_s: float
    base_position_rms_m: float
    base_position_max_m: float
    base_orientation_rms_rad: float
    foot_position_rms_m: tuple[float, ...]  # per leg, over the whole run
    foot_position_max_m: tuple[float, ...]
    landings: tuple[Landing, ...]

    @property
    def max_landing_lateral_error_m(self) -> float:
        return max((landing.lateral_error_m for landing in self.landings), default=0.0)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["max_landing_lateral_error_m"] = self.max_landing_lateral_error_m
        return out


def find_landings(time_s: np.ndarray, foot_positions: np.ndarray, reference_foot_positions: np.ndarray,
                  planned_contact: np.ndarray, measured_contact: np.ndarray, grid: RebarGrid,
                  window_s: float = 0.1, legs: tuple[str, ...] = LEGS, foot_radius_m: float = 0.0) -> list[Landing]:
    """Each planned touchdown matched to the measured one nearest to it (within ``window_s``).

    The planned bar is the one nearest to the planned foot point lowered by ``foot_radius_m`` plus the bar
    radius (the bar axis under a foot-sphere centre).
    """
    landings = []
    dt = float(np.median(np.diff(time_s))) if len(time_s) > 1 else 1.0
    w = max(round(window_s / dt), 1)
    for leg in range(planned_contact.shape[1]):
        rising = np.flatnonzero(planned_contact[1:, leg] & ~planned_contact[:-1, leg]) + 1
        for k in rising:
            lo, hi = max(k - w, 0), min(k + w, len(time_s) - 1)
            window = np.arange(lo, hi + 1)
            airborne = window[~measured_contact[window, leg]]
            kt = min(int(airborne[-1]) + 1, len(time_s) - 1) if len(airborne) else int(k)
            planned = reference_foot_positions[k, leg]
            below = planned - np.array([0.0, 0.0, foot_radius_m + 0.5 * grid.bar_diameter_m]) if foot_radius_m \
                else planned
            bar = grid.nearest_bar_point(below)
            axis = grid.bar(bar.bar_id)
            landings.append(Landing(
                leg=legs[leg], planned_time_s=float(time_s[k]), touchdown_time_s=float(time_s[kt]), bar_id=bar.bar_id,
                lateral_error_m=float(line_distance_xy(foot_positions[kt, leg], axis.start, axis.end)),
                position_error_m=float(np.linalg.norm(foot_positions[kt, leg] - planned))))
    return sorted(landings, key=lambda landing: landing.planned_time_s)


def tracking_report(time_s: np.ndarray, base_position: np.ndarray, base_quat: np.ndarray,
                    reference_base_position: np.ndarray, reference_base_quat: np.ndarray,
                    foot_positions: np.ndarray, reference_foot_positions: np.ndarray, planned_contact: np.ndarray,
                    measured_contact: np.ndarray, grid: RebarGrid, foot_radius_m: float = 0.0) -> TrackingReport:
    """The report over the samples where a reference exists (rows with NaN references are skipped)."""
    time_s = np.asarray(time_s, dtype=float)
    valid = np.all(np.isfinite(reference_base_position), axis=1)
    if not np.any(valid):
        raise ValueError("tracking report: no sample has a reference")
    t = time_s[valid]
    base_err = np.linalg.norm(base_position[valid] - reference_base_position[valid], axis=1)
    angles = []
    for q, qr in zip(base_quat[valid], reference_base_quat[valid], strict=True):
        r1 = pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().matrix()
        r2 = pin.Quaternion(qr[3], qr[0], qr[1], qr[2]).normalized().matrix()
        angles.append(np.linalg.norm(pin.log3(r1.T @ r2)))
    foot_err = np.linalg.norm(foot_positions[valid] - reference_foot_positions[valid], axis=2)
    landings = find_landings(t, foot_positions[valid], reference_foot_positions[valid],
                             np.asarray(planned_contact, dtype=bool)[valid],
                             np.asarray(measured_contact, dtype=bool)[valid], grid, foot_radius_m=foot_radius_m)
    return TrackingReport(
        duration_s=float(t[-1] - t[0]),
        base_position_rms_m=float(np.sqrt(np.mean(base_err ** 2))), base_position_max_m=float(base_err.max()),
        base_orientation_rms_rad=float(np.sqrt(np.mean(np.square(angles)))),
        foot_position_rms_m=tuple(float(x) for x in np.sqrt(np.mean(foot_err ** 2, axis=0))),
        foot_position_max_m=tuple(float(x) for x in foot_err.max(axis=0)), landings=tuple(landings))


def plot_tracking(path: str | Path, time_s: np.ndarray, base_position: np.ndarray,
                  reference_base_position: np.ndarray, foot_positions: np.ndarray,
                  reference_foot_positions: np.ndarray, report: TrackingReport | None = None) -> Path:
    """PNG: base x, y, z and the feet's x and z, reference dashed against measured (paper Fig. 8c)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for i, name in enumerate("xyz"):
        line, = axes[0].plot(time_s, base_position[:, i], label=f"base {name}")
        axes[0].plot(time_s, reference_base_position[:, i], "--", color=line.get_color())
    axes[0].set_ylabel("base position (m)")
    axes[0].legend(loc="best", fontsize=8)
    for leg, name in enumerate(LEGS):
        line, = axes[1].plot(time_s, foot_positions[:, leg, 0], label=name)
        axes[1].plot(time_s, reference_foot_positions[:, leg, 0], "--", color=line.get_color())
        line, = axes[2].plot(time_s, foot_positions[:, leg, 2], label=name)
        axes[2].plot(time_s, reference_foot_positions[:, leg, 2], "--", color=line.get_color())
    axes[1].set_ylabel("foot x (m)")
    axes[2].set_ylabel("foot z (m)")
    axes[2].set_xlabel("time (s)")
    axes[1].legend(loc="best", fontsize=8)
    if report is not None:
        axes[0].set_title(f"base RMS {1000 * report.base_position_rms_m:.1f} mm, max landing lateral error "
                          f"{1000 * report.max_landing_lateral_error_m:.1f} mm (dashed: reference)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
