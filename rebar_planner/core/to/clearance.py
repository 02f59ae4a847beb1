"""Swing-foot clearance to obstacles and bars, with coal's GJK (paper eq. 9, collision).

The TO keeps the swing-foot sphere on the free side of a supporting half-space of each
nearby convex object, taken at the GJK witness points of the current iterate: a
conservative linearisation of ``g(q) >= 0`` (the object lies behind its own tangent plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from rebar_planner.core.geometry import point_segment_distance
from rebar_planner.core.grid import RebarGrid

# A half-space every point satisfies: fills unused constraint slots (n = +z, far below).
INACTIVE_PLANE = np.array([0.0, 0.0, 1.0, -1.0e3])


@dataclass(frozen=True)
class CollisionBody:
    """A convex object the swing foot must not touch: a grid obstacle or a bar."""

    name: str
    shape: coal.CollisionGeometry
    placement: coal.Transform3s
    core_start: np.ndarray  # the body lies within core_radius_m of the segment core_start -> core_end
    core_end: np.ndarray
    core_radius_m: float
    bar_id: int | None = None  # which bar it is; None for an obstacle

    def distance_lower_bound(self, points: np.ndarray, radius_m: float) -> np.ndarray:
        """A cheap lower bound (m) on the distance of spheres at ``points`` (K, 3) to the body."""
        return point_segment_distance(points, self.core_start, self.core_end) - self.core_radius_m - radius_m


def bar_body(grid: RebarGrid, bar_id: int) -> CollisionBody:
    """The bar as a coal cylinder of its diameter around its axis."""
    bar = grid.bar(bar_id)
    z = bar.direction
    x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    tf = coal.Transform3s()
    tf.setRotation(np.column_stack([x, np.cross(z, x), z]))
    tf.setTranslation(0.5 * (bar.start + bar.end))
    return CollisionBody(f"bar {bar_id}", coal.Cylinder(0.5 * bar.diameter_m, bar.length_m), tf,
                         bar.start.copy(), bar.end.copy(), 0.5 * bar.diameter_m, bar_id)


def swing_foot_bodies(grid: RebarGrid, landing_bar_id: int | None) -> list[CollisionBody]:
    """Every obstacle and every bar except the one the swing foot lands on (None: every bar)."""
    bodies = []
    for obstacle in grid.obstacles:
        shape, tf = obstacle.collision_object()
        center = np.asarray(obstacle.center, dtype=float)
        bodies.append(CollisionBody(f"obstacle {obstacle.id}", shape, tf, center, center,
                                    0.5 * float(np.linalg.norm(obstacle.size))))
    bodies.extend(bar_body(grid, bar.id) for bar in grid.bars if bar.id != landing_bar_id)
    return bodies


def distance_lower_bounds(bodies: list[CollisionBody], points: np.ndarray, radius_m: float) -> np.ndarray:
    """``CollisionBody.distance_lower_bound`` of every body at once: (bodies, K), m."""
    starts = np.array([body.core_start for body in bodies])[:, None, :]
    ends = np.array([body.core_end for body in bodies])[:, None, :]
    radii = np.array([body.core_radius_m for body in bodies])[:, None]
    return point_segment_distance(points[None], starts, ends) - radii - radius_m


class SphereProbe:
    """Signed distances of a sphere to bodies with one set of coal objects, reused: a quarter of
    the cost of building them for each query, which the clearance rounds make thousands of."""

    def __init__(self, radius_m: float) -> None:
        self.radius_m = radius_m
        self._sphere = coal.Sphere(radius_m)
        self._placement = coal.Transform3s()
        self._request, self._result = coal.DistanceRequest(), coal.DistanceResult()
        self._request.enable_signed_distance = True

    def distance(self, center: np.ndarray, body: CollisionBody) -> tuple[float, np.ndarray, np.ndarray]:
        """Signed distance (m) from the sphere at ``center`` to the body, witness points on body and sphere."""
        self._placement.setTranslation(np.asarray(center, dtype=float))
        self._result.clear()
        distance = coal.distance(self._sphere, self._placement, body.shape, body.placement, self._request,
                                 self._result)
        return float(distance), np.array(self._result.getNearestPoint2()), np.array(self._result.getNearestPoint1())


def sphere_distance(center: np.ndarray, radius_m: float, body: CollisionBody) -> tuple[float, np.ndarray, np.ndarray]:
    """Signed distance (m) from a sphere to the body, and the witness points on body and sphere."""
    return SphereProbe(radius_m).distance(center, body)


def _supporting_planes(distance: np.ndarray, on_body: np.ndarray, on_sphere: np.ndarray, centers: np.ndarray,
                       radius_m: float) -> np.ndarray:
    """Planes (n, 4) ``[normal, b]`` from GJK results: the normal points from the body to the sphere."""
    normal = np.where((distance > 0.0)[:, None], on_sphere - on_body, on_body - on_sphere)
    for fallback in (centers - on_body, np.broadcast_to([0.0, 0.0, 1.0], normal.shape)):
        degenerate = np.linalg.norm(normal, axis=1) < 1e-12
        normal[degenerate] = fallback[degenerate]
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    return np.column_stack([normal, np.sum(normal * on_body, axis=1) + radius_m])


def supporting_plane(center: np.ndarray, radius_m: float, body: CollisionBody) -> tuple[float, np.ndarray]:
    """Distance and plane ``[n, b]``: ``n . p - b >= 0`` keeps a sphere centred at p off the body."""
    distance, on_body, on_sphere = sphere_distance(center, radius_m, body)
    plane = _supporting_planes(np.array([distance]), on_body[None], on_sphere[None],
                               np.asarray(center, dtype=float)[None], radius_m)
    return distance, plane[0]


def clearance_planes(foot_path: np.ndarray, radius_m: float, bodies: list[CollisionBody], slots: int,
                     activation_m: float) -> np.ndarray:
    """Half-spaces (K, slots, 4) for the swing foot at each knot: the nearest bodies within reach."""
    foot_path = np.asarray(foot_path, dtype=float)
    planes = np.tile(INACTIVE_PLANE, (len(foot_path), slots, 1))
    if not bodies:
        return planes
    bounds = distance_lower_bounds(bodies, foot_path, radius_m).T  # (K, bodies)
    candidates = np.argwhere(bounds < activation_m)  # (knot, body), by knot then body
    if len(candidates) == 0:
        return planes
    probe = SphereProbe(radius_m)
    found = [probe.distance(foot_path[k], bodies[i]) for k, i in candidates]
    distance = np.array([d for d, _, _ in found])
    near = distance < activation_m
    if not np.any(near):
        return planes
    on_body, on_sphere = np.array([b for _, b, _ in found])[near], np.array([s for _, _, s in found])[near]
    knots, distance = candidates[near, 0], distance[near]
    plane = _supporting_planes(distance, on_body, on_sphere, foot_path[knots], radius_m)
    order = np.lexsort((distance, knots))  # by knot, then nearest first (stable: body order breaks ties)
    knots, plane = knots[order], plane[order]
    slot = np.arange(len(knots)) - np.searchsorted(knots, knots)  # rank of each body at its knot
    keep = slot < slots
    planes[knots[keep], slot[keep]] = plane[keep]
    return planes


def path_is_clear(foot_path: np.ndarray, radius_m: float, bodies: list[CollisionBody], tolerance_m: float) -> bool:
    """Whether the swing-foot spheres along the path (K, 3) keep at least ``-tolerance_m`` to every body;
    coal only runs where the cheap lower bound cannot tell."""
    if not bodies:
        return True
    foot_path = np.asarray(foot_path, dtype=float)
    candidates = np.argwhere(distance_lower_bounds(bodies, foot_path, radius_m) < -tolerance_m)
    probe = SphereProbe(radius_m)
    return all(probe.distance(foot_path[k], bodies[i])[0] >= -tolerance_m for i, k in candidates)


def clear_along_segment(start: np.ndarray, end: np.ndarray, radius_m: float, bodies: list[CollisionBody],
                        clearance_m: float, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Coparameters every ``step_m`` (m) along ``start -> end`` (sphere centres) and whether a sphere
    there keeps ``clearance_m`` (m) to every body: where on its bar a foot may land."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    chis = np.linspace(0.0, 1.0, max(2, int(np.ceil(np.linalg.norm(end - start) / step_m)) + 1))
    centers = start + chis[:, None] * (end - start)
    clear = np.ones(len(chis), dtype=bool)
    if not bodies:
        return chis, clear
    probe = SphereProbe(radius_m)
    for i, k in np.argwhere(distance_lower_bounds(bodies, centers, radius_m) < clearance_m):
        if clear[k] and probe.distance(centers[k], bodies[i])[0] < clearance_m:
            clear[k] = False
    return chis, clear


def min_clearance(center: np.ndarray, radius_m: float, bodies: list[CollisionBody]) -> tuple[float, str]:
    """Smallest signed distance (m) from the sphere to the bodies, and which body it is."""
    best, name = np.inf, ""
    probe = SphereProbe(radius_m)
    for body in bodies:
        distance = probe.distance(center, body)[0]
        if distance < best:
            best, name = distance, body.name
    return best, name
