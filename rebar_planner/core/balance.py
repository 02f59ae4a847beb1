"""Where the CoM should stand during a crawl step: over the overlap of two support triangles.

During a transition the three stance feet carry the robot, and right after it the next
three do (the next swing foot lifts off at once). A CoM over the overlap of both
triangles is statically balanced through the whole step and at the next lift-off; the
TO's reference x_des puts it at the overlap's centroid, or on the shared edge when the
triangles only touch there.
"""

from __future__ import annotations

import numpy as np


def _counter_clockwise(polygon: np.ndarray) -> np.ndarray:
    x, y = polygon[:, 0], polygon[:, 1]
    signed_area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return polygon if signed_area >= 0.0 else polygon[::-1]


def clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection (k, 2) of two convex polygons (n, 2), by Sutherland-Hodgman clipping."""
    output = _counter_clockwise(np.asarray(subject, dtype=float))
    clip = _counter_clockwise(np.asarray(clip, dtype=float))
    for a, b in zip(clip, np.roll(clip, -1, axis=0), strict=True):
        edge = b - a
        if len(output) == 0:
            break
        side = edge[0] * (output[:, 1] - a[1]) - edge[1] * (output[:, 0] - a[0])  # >= 0: inside
        kept = []
        for i in range(len(output)):
            j = (i + 1) % len(output)
            if side[i] >= 0.0:
                kept.append(output[i])
            if (side[i] >= 0.0) != (side[j] >= 0.0):
                t = side[i] / (side[i] - side[j])
                kept.append(output[i] + t * (output[j] - output[i]))
        output = np.array(kept).reshape(-1, 2)
    return output


def polygon_centroid(polygon: np.ndarray) -> tuple[np.ndarray, float]:
    """Area centroid (2,) and area (m^2) of a simple polygon; the vertex mean if degenerate."""
    p = _counter_clockwise(np.asarray(polygon, dtype=float))
    x, y = p[:, 0], p[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = 0.5 * float(cross.sum())
    if area <= 1e-12:
        return p.mean(axis=0), 0.0
    centroid = np.array([((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]) / (6.0 * area)
    return centroid, area


def balance_point(support_now: np.ndarray, shared_feet: np.ndarray, landing: np.ndarray,
                  diagonal_margin_m: float = 0.0) -> np.ndarray:
    """CoM ground point (2,), m, balanced on the stance ``support_now`` (3, 2 or 3) and on the next
    stance: the two ``shared_feet`` (2, 2 or 3) of both plus the ``landing`` foot.

    The overlap's centroid when the triangles overlap; when they only share their common
    edge (the landing foot and the next swing foot lie on opposite sides of it, a diagonal
    switch in a crawl) no point balances on both: the CoM waits ``diagonal_margin_m`` inside
    ``support_now`` from the edge's midpoint (0: on it), and the next transition's support
    phase, with all four feet down, carries it across.
    """
    now = np.asarray(support_now, float)[:, :2]
    shared = np.asarray(shared_feet, float)[:, :2]
    following = np.vstack([shared, np.asarray(landing, float)[:2]])
    overlap = clip_convex(now, following)
    if len(overlap) >= 3:
        centroid, area = polygon_centroid(overlap)
        if area > 1e-6:
            return centroid
    midpoint = shared.mean(axis=0)
    edge = shared[1] - shared[0]
    normal = np.array([-edge[1], edge[0]]) / max(float(np.linalg.norm(edge)), 1e-12)
    offsets = (now - midpoint) @ normal
    third = int(np.argmax(np.abs(offsets)))  # the stance foot off the shared edge
    if abs(offsets[third]) <= 1e-9 or diagonal_margin_m <= 0.0:
        return midpoint
    fraction = min(0.5, diagonal_margin_m / abs(offsets[third]))
    return midpoint + fraction * (now[third] - midpoint)
