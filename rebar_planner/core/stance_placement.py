"""Where a quadruped can stand on a grid's bars: a torso pose whose nominal stance, snapped onto the bars
the way the mode graph snaps it (each foot to the nearest bar in xy), puts every foot near its nominal spot
and its sphere clear of every other bar. The grid generator places start and goal poses with it (issue #15).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StanceRules:
    """The robot's nominal stance and how far a snapped stance may be from it (default: the Go1,
    config/robot/go1.yaml; the mode graph asks for 5 mm of bar clearance)."""

    foot_offsets_xy_m: tuple[tuple[float, float], ...] = ((0.1881, 0.12675), (0.1881, -0.12675),
                                                          (-0.1881, 0.12675), (-0.1881, -0.12675))
    foot_radius_m: float = 0.02
    bar_clearance_m: float = 0.01  # a foot sphere resting on its bar from every other bar
    max_snap_m: float = 0.05  # a snapped foot from its nominal spot (xy)
    max_height_spread_m: float = 0.02  # between the four feet: no stance across a step
    search_step_m: float = 0.01  # the pose shifts tried


@dataclass(frozen=True)
class BarArrays:
    """Bars as arrays: axis start and end points (n, 3) and diameters (n,), m."""

    starts: np.ndarray
    ends: np.ndarray
    diameters_m: np.ndarray


def stance_feet_xy(pose: np.ndarray, offsets_xy: np.ndarray) -> np.ndarray:
    """Nominal foot positions (..., k, 2) of torso poses (..., 3) = x, y, yaw."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    x = pose[..., 0:1] + c * offsets_xy[:, 0] - s * offsets_xy[:, 1]
    y = pose[..., 1:2] + s * offsets_xy[:, 0] + c * offsets_xy[:, 1]
    return np.stack([x, y], axis=-1)


def snap_to_bars(feet_xy: np.ndarray, bars: BarArrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per foot (..., k, 2): index of the nearest bar in xy, its axis point (..., k, 3), the xy distance."""
    d = (bars.ends - bars.starts)[:, :2]
    rel = feet_xy[..., None, :] - bars.starts[:, :2]
    chi = np.clip(np.einsum("...bk,bk->...b", rel, d) / np.einsum("bk,bk->b", d, d), 0.0, 1.0)
    distance = np.linalg.norm(rel - chi[..., None] * d, axis=-1)
    nearest = np.argmin(distance, axis=-1)
    chi_n = np.take_along_axis(chi, nearest[..., None], axis=-1)[..., 0]
    points = bars.starts[nearest] + chi_n[..., None] * (bars.ends - bars.starts)[nearest]
    return nearest, points, np.take_along_axis(distance, nearest[..., None], axis=-1)[..., 0]


def foot_bar_clearance(points: np.ndarray, on_bar: np.ndarray, bars: BarArrays, lift_m: float,
                       foot_radius_m: float) -> np.ndarray:
    """Gap (k,) between each foot sphere, centred ``lift_m`` above its bar-axis point (k, 3), and the nearest
    bar other than its own (indices ``on_bar``), m."""
    centres = points + np.array([0.0, 0.0, lift_m])
    d = bars.ends - bars.starts
    rel = centres[:, None, :] - bars.starts[None]
    chi = np.clip(np.einsum("fbk,bk->fb", rel, d) / np.einsum("bk,bk->b", d, d), 0.0, 1.0)
    gap = np.linalg.norm(rel - chi[..., None] * d, axis=-1) - 0.5 * bars.diameters_m - foot_radius_m
    gap[np.arange(len(points)), on_bar] = np.inf
    return gap.min(axis=1)


def place_stance(pose: np.ndarray, bars: BarArrays, rules: StanceRules, reach_m: float,
                 lift_m: float) -> np.ndarray | None:
    """``pose`` (x, y, yaw) shifted by at most ``reach_m`` along and across its heading so its snapped stance
    follows ``rules`` (the least largest snap first, then the least shift); None when no shift does. ``lift_m``:
    the foot sphere's centre above the bar axis as the mode graph takes it (default bar radius + foot radius)."""
    offsets = np.array(rules.foot_offsets_xy_m)
    steps = np.arange(-reach_m, reach_m + 1e-9, rules.search_step_m)
    du, dv = (a.ravel() for a in np.meshgrid(steps, steps, indexing="ij"))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    candidates = np.column_stack([pose[0] + c * du - s * dv, pose[1] + s * du + c * dv, np.full(len(du), pose[2])])
    _, _, snap = snap_to_bars(stance_feet_xy(candidates, offsets), bars)
    for k in np.lexsort((np.hypot(du, dv), np.round(snap.max(axis=1), 3))):
        if snap[k].max() > rules.max_snap_m:
            return None
        on_bar, points, _ = snap_to_bars(stance_feet_xy(candidates[k], offsets), bars)
        clear = foot_bar_clearance(points, on_bar, bars, lift_m, rules.foot_radius_m) >= rules.bar_clearance_m
        if np.all(clear) and np.ptp(points[:, 2]) < rules.max_height_spread_m:
            return candidates[k]
    return None
