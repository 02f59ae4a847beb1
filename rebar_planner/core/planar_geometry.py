"""Small planar (xy) geometry for the grid generator: clipping lines, distances to boxes, polygons, polylines."""

from __future__ import annotations

import math

import numpy as np

Rect = tuple[float, float, float, float]  # x0, y0, x1, y1, m


def clip_line_to_rect(origin: np.ndarray, direction: np.ndarray, rect: Rect) -> tuple[float, float] | None:
    """Parameter interval of the line ``origin + t direction`` inside ``rect`` (Liang-Barsky), or None."""
    t0, t1 = -math.inf, math.inf
    for k, (lo, hi) in enumerate(((rect[0], rect[2]), (rect[1], rect[3]))):
        if abs(direction[k]) < 1e-12:
            if not lo <= origin[k] <= hi:
                return None
            continue
        a, b = (lo - origin[k]) / direction[k], (hi - origin[k]) / direction[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return (t0, t1) if t1 > t0 else None


def rect_distance(rect: Rect, points_xy: np.ndarray) -> np.ndarray:
    """Distance (n,) from points (n, 2) to an axis-aligned rectangle; 0 inside."""
    p = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    dx = np.maximum.reduce([rect[0] - p[:, 0], np.zeros(len(p)), p[:, 0] - rect[2]])
    dy = np.maximum.reduce([rect[1] - p[:, 1], np.zeros(len(p)), p[:, 1] - rect[3]])
    return np.hypot(dx, dy)


def polygon_distance(polygon: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """Distance (n,) from points (n, 2) to a convex polygon (k, 2) of either orientation; 0 inside."""
    polygon = np.asarray(polygon, dtype=float)
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    x, y = polygon[:, 0], polygon[:, 1]
    if float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) < 0.0:
        polygon = polygon[::-1]  # counter-clockwise
    best = np.full(len(points), np.inf)
    inside = np.ones(len(points), dtype=bool)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        ab = b - a
        rel = points - a
        inside &= (ab[0] * rel[:, 1] - ab[1] * rel[:, 0]) >= 0.0
        t = np.clip(rel @ ab / (ab @ ab), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(rel - t[:, None] * ab, axis=1))
    return np.where(inside, 0.0, best)


def box_footprint(center_xy: np.ndarray, size_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
    """The four corners (4, 2) of a yawed box seen from above, counter-clockwise."""
    hx, hy = 0.5 * size_xy[0], 0.5 * size_xy[1]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(center_xy, dtype=float)[:2]


def polyline_distance(points_xy: np.ndarray, path_xy: np.ndarray) -> np.ndarray:
    """Distance (n,) from points (n, 2) to a polyline (m, 2), m >= 2."""
    points = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    a, b = path_xy[:-1], path_xy[1:]
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("nij,ij->ni", points[:, None, :] - a, ab) / length2, 0.0, 1.0)
    return np.linalg.norm(points[:, None, :] - (a + t[..., None] * ab), axis=-1).min(axis=1)


def polyline_point(path_xy: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit tangent of a polyline (m, 2) at ``fraction`` of its length (zero-length pieces skipped)."""
    path_xy = np.asarray(path_xy, dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path_xy, axis=0), axis=1) > 1e-12])
    pts = path_xy[keep]
    if len(pts) < 2:
        return pts[0].copy(), np.array([1.0, 0.0])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    target = min(max(fraction, 0.0), 1.0) * along[-1]
    i = min(int(np.searchsorted(along, target, side="right")) - 1, len(seg) - 1)
    tangent = (pts[i + 1] - pts[i]) / seg[i]
    return pts[i] + (target - along[i]) * tangent, tangent
