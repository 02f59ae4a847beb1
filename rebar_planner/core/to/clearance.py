"""Swing-foot clearance to obstacles and bars, with coal's GJK (paper eq. 9, collision).

The TO keeps the swing-foot sphere on the free side of a supporting half-space of each
nearby convex object, taken at the GJK witness points of the current iterate: a
conservative linearisation of ``g(q) >= 0`` (the object lies behind its own tangent plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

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

    def distance_lower_bound(self, points: np.ndarray, radius_m: float) -> np.ndarray:
        """A cheap lower bound (m) on the distance of spheres at ``points`` (K, 3) to the body."""
        d = self.core_end - self.core_start
        denom = float(d @ d)
        t = np.zeros(len(points)) if denom == 0.0 else np.clip((points - self.core_start) @ d / denom, 0.0, 1.0)
        nearest = self.core_start + t[:, None] * d
        return np.linalg.norm(points - nearest, axis=1) - self.core_radius_m - radius_m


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
                         bar.start.copy(), bar.end.copy(), 0.5 * bar.diameter_m)


def swing_foot_bodies(grid: RebarGrid, landing_bar_id: int) -> list[CollisionBody]:
    """Every obstacle and every bar except the one the swing foot lands on."""
    bodies = []
    for obstacle in grid.obstacles:
        shape, tf = obstacle.collision_object()
        center = np.asarray(obstacle.center, dtype=float)
        bodies.append(CollisionBody(f"obstacle {obstacle.id}", shape, tf, center, center,
                                    0.5 * float(np.linalg.norm(obstacle.size))))
    bodies.extend(bar_body(grid, bar.id) for bar in grid.bars if bar.id != landing_bar_id)
    return bodies


def sphere_distance(center: np.ndarray, radius_m: float, body: CollisionBody) -> tuple[float, np.ndarray, np.ndarray]:
    """Signed distance (m) from a sphere to the body, and the witness points on body and sphere."""
    tf = coal.Transform3s()
    tf.setTranslation(np.asarray(center, dtype=float))
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.enable_signed_distance = True
    distance = coal.distance(coal.Sphere(radius_m), tf, body.shape, body.placement, request, result)
    return float(distance), np.array(result.getNearestPoint2()), np.array(result.getNearestPoint1())


def supporting_plane(center: np.ndarray, radius_m: float, body: CollisionBody) -> tuple[float, np.ndarray]:
    """Distance and plane ``[n, b]``: ``n . p - b >= 0`` keeps a sphere centred at p off the body."""
    distance, on_body, on_sphere = sphere_distance(center, radius_m, body)
    normal = on_sphere - on_body if distance > 0.0 else on_body - on_sphere
    if np.linalg.norm(normal) < 1e-12:
        normal = np.asarray(center, dtype=float) - on_body
    if np.linalg.norm(normal) < 1e-12:
        normal = np.array([0.0, 0.0, 1.0])
    normal = normal / np.linalg.norm(normal)
    return distance, np.concatenate([normal, [normal @ on_body + radius_m]])


def clearance_planes(foot_path: np.ndarray, radius_m: float, bodies: list[CollisionBody], slots: int,
                     activation_m: float) -> np.ndarray:
    """Half-spaces (K, slots, 4) for the swing foot at each knot: the nearest bodies within reach."""
    foot_path = np.asarray(foot_path, dtype=float)
    planes = np.tile(INACTIVE_PLANE, (len(foot_path), slots, 1))
    if not bodies:
        return planes
    bounds = np.array([body.distance_lower_bound(foot_path, radius_m) for body in bodies])  # (bodies, K)
    for k, center in enumerate(foot_path):
        near = []
        for i in np.flatnonzero(bounds[:, k] < activation_m):
            distance, plane = supporting_plane(center, radius_m, bodies[i])
            if distance < activation_m:
                near.append((distance, plane))
        near.sort(key=lambda item: item[0])
        for slot, (_, plane) in enumerate(near[:slots]):
            planes[k, slot] = plane
    return planes


def min_clearance(center: np.ndarray, radius_m: float, bodies: list[CollisionBody]) -> tuple[float, str]:
    """Smallest signed distance (m) from the sphere to the bodies, and which body it is."""
    best, name = np.inf, ""
    for body in bodies:
        distance = sphere_distance(center, radius_m, body)[0]
        if distance < best:
            best, name = distance, body.name
    return best, name
