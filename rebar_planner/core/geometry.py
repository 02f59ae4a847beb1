"""Plane and segment geometry the planner, the TO and the controller share: angles, stance yaw, segments.

One place for each formula: angle wrapping, the yaw of a four-foot stance (front-rear line, or the rigid
fit of the nominal foot offsets) and the closest point of a segment (a bar axis, a polyline piece, a
triangle edge) to points. Every function broadcasts over leading axes; units are metres and radians.
"""

from __future__ import annotations

import numpy as np

FRONT_LEGS = slice(0, 2)  # leg order FL FR RL RR (core/modes.py LEGS): the front pair first
REAR_LEGS = slice(2, 4)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped into [-pi, pi), rad."""
    return (np.asarray(angle, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def stance_yaw(feet: np.ndarray) -> float:
    """Yaw (rad) of the line from the rear feet's midpoint to the front feet's, feet (4, >=2) in leg order."""
    feet = np.asarray(feet, dtype=float)
    if feet.ndim != 2 or feet.shape[0] != 4 or feet.shape[1] < 2:
        raise ValueError(f"stance_yaw needs four feet (4, 2 or 3), got shape {feet.shape}")
    front, rear = feet[FRONT_LEGS, :2].mean(axis=0), feet[REAR_LEGS, :2].mean(axis=0)
    return float(np.arctan2(front[1] - rear[1], front[0] - rear[0]))


def fit_planar_placement(footholds_xy: np.ndarray, offsets_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares planar rigid placement mapping ``offsets_xy`` (k, 2) onto footholds (..., k, 2).

    Returns the base position (..., 2) and yaw (...,) rad (2-D Kabsch, closed form).
    """
    p_mean = footholds_xy.mean(axis=-2)
    o_mean = offsets_xy.mean(axis=0)
    p = footholds_xy - p_mean[..., None, :]
    o = offsets_xy - o_mean
    cross = np.sum(o[:, 0] * p[..., 1] - o[:, 1] * p[..., 0], axis=-1)
    dot = np.sum(o[:, 0] * p[..., 0] + o[:, 1] * p[..., 1], axis=-1)
    yaw = np.arctan2(cross, dot)
    c, s = np.cos(yaw), np.sin(yaw)
    base = p_mean - np.stack([c * o_mean[0] - s * o_mean[1], s * o_mean[0] + c * o_mean[1]], axis=-1)
    return base, yaw


def segment_coparameter(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Coparameter in [0, 1] of the point of segment ``start -> end`` closest to each point.

    ``points``, ``start`` and ``end`` (..., d) broadcast against each other (points (P, 1, d) against
    segments (S, d) gives (P, S)); a zero-length segment's closest point is its start (0).
    """
    points, start, end = (np.asarray(x, dtype=float) for x in (points, start, end))
    axis = end - start
    length2 = np.sum(axis * axis, axis=-1)
    along = np.sum((points - start) * axis, axis=-1)
    return np.clip(along / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)


def closest_on_segment(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coparameter (...) and closest point (..., d) of segment ``start -> end`` to each point (broadcast)."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    chi = segment_coparameter(points, start, end)
    return chi, start + chi[..., None] * (end - start)


def point_segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance (m) of each point to segment ``start -> end``, broadcast as segment_coparameter."""
    _, closest = closest_on_segment(points, start, end)
    return np.linalg.norm(np.asarray(points, dtype=float) - closest, axis=-1)


def line_distance_xy(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance (m), in the xy plane, of each point from the unbounded line through ``start`` and ``end``.

    A foot's offset across a bar, wherever along it the foot is. Points (..., >=2), start and end (>=2,).
    """
    points, start, end = (np.asarray(x, dtype=float)[..., :2] for x in (points, start, end))
    direction = (end - start) / np.linalg.norm(end - start)
    rel = points - start
    return np.abs(rel[..., 0] * direction[1] - rel[..., 1] * direction[0])


def rectangle_corners(center_xy: np.ndarray, size_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
    """The four corners (4, 2) m of a rectangle of full size ``size_xy`` turned by ``yaw_rad``, counter-clockwise."""
    hx, hy = 0.5 * float(size_xy[0]), 0.5 * float(size_xy[1])
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return local @ np.array([[c, -s], [s, c]]).T + np.asarray(center_xy, dtype=float)[:2]
