"""RViz / Foxglove markers for grids and footholds (visualization_msgs/MarkerArray)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Quaternion
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from rebar_planner.core.grid import RebarGrid
from rebar_planner.nodes.conversions import point_msg

BAR_COLOR = ColorRGBA(r=0.55, g=0.35, b=0.2, a=1.0)
LOW_OBSTACLE_COLOR = ColorRGBA(r=0.9, g=0.6, b=0.1, a=0.8)
TALL_OBSTACLE_COLOR = ColorRGBA(r=0.6, g=0.6, b=0.65, a=0.8)


def quaternion_z_to(direction: np.ndarray) -> Quaternion:
    """Rotation taking +z onto ``direction`` (for cylinders, whose axis is z)."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    w = 1.0 + float(np.dot(z, d))
    if w < 1e-9:  # pointing straight down
        return Quaternion(x=1.0, y=0.0, z=0.0, w=0.0)
    q = np.array([*axis, w])
    q /= np.linalg.norm(q)
    return Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])


def grid_markers(grid: RebarGrid, stamp, tall_obstacle_height_m: float) -> MarkerArray:
    """Bars as cylinders of their diameter, obstacles as boxes; DELETEALL first so reloads replace."""
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = grid.frame_id
    markers = [clear]
    for bar in grid.bars:
        m = Marker(ns="bars", id=bar.id, type=Marker.CYLINDER, action=Marker.ADD, color=BAR_COLOR)
        m.header.frame_id, m.header.stamp = grid.frame_id, stamp
        m.pose.position = point_msg(0.5 * (bar.start + bar.end))
        m.pose.orientation = quaternion_z_to(bar.end - bar.start)
        m.scale.x = m.scale.y = bar.diameter_m
        m.scale.z = bar.length_m
        markers.append(m)
    for obstacle in grid.obstacles:
        tall = obstacle.top_z >= tall_obstacle_height_m
        m = Marker(ns="obstacles", id=obstacle.id, type=Marker.CUBE, action=Marker.ADD,
                   color=TALL_OBSTACLE_COLOR if tall else LOW_OBSTACLE_COLOR)
        m.header.frame_id, m.header.stamp = grid.frame_id, stamp
        m.pose.position = point_msg(obstacle.center)
        half_yaw = 0.5 * obstacle.yaw_rad
        m.pose.orientation = Quaternion(z=float(np.sin(half_yaw)), w=float(np.cos(half_yaw)))
        m.scale.x, m.scale.y, m.scale.z = (float(s) for s in obstacle.size)
        markers.append(m)
    return MarkerArray(markers=markers)


def foothold_markers(plan, frame_id: str) -> MarkerArray:
    """One sphere per foothold of a ContactPlan (start footholds and each mode's stance), coloured by leg."""
    colors = {"FL": (0.9, 0.2, 0.2), "FR": (0.2, 0.4, 0.9), "RL": (0.95, 0.6, 0.1), "RR": (0.2, 0.7, 0.3)}
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    markers = [clear]
    footholds = list(plan.start_footholds) + [f for mode in plan.modes for f in mode.stance]
    seen: set[tuple[str, int, float]] = set()
    for foothold in footholds:
        key = (foothold.leg, foothold.bar_id, round(foothold.coparameter, 6))
        if key in seen:
            continue
        seen.add(key)
        r, g, b = colors.get(foothold.leg, (0.5, 0.5, 0.5))
        m = Marker(ns=f"footholds/{foothold.leg}", id=len(markers), type=Marker.SPHERE, action=Marker.ADD,
                   color=ColorRGBA(r=r, g=g, b=b, a=1.0))
        m.header.frame_id = frame_id
        m.pose.position = foothold.position
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.03
        markers.append(m)
    return MarkerArray(markers=markers)
