"""Conversions between core/ data types and the project's ROS messages (rebar_msgs_py)."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Point, Pose2D, Vector3
from rebar_msgs_py.msg import Bar as BarMsg
from rebar_msgs_py.msg import ContactMode, ContactPlan
from rebar_msgs_py.msg import Foothold as FootholdMsg
from rebar_msgs_py.msg import Obstacle as ObstacleMsg
from rebar_msgs_py.msg import RebarGrid as RebarGridMsg
from rebar_msgs_py.msg import WholeBodyTrajectory as WholeBodyTrajectoryMsg

from rebar_planner.core import grid as core_grid
from rebar_planner.core.modes import Foothold, Lead, Mode, ModeFamily
from rebar_planner.core.trajectory import WholeBodyTrajectory


class MessageError(ValueError):
    """A message does not describe a valid core object; the text says which field."""


def stamp_msg(time_s: float):
    """builtin_interfaces/Time of ``time_s`` seconds."""
    from builtin_interfaces.msg import Time

    nanoseconds = round(time_s * 1e9)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def point_msg(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def point_array(p: Point) -> np.ndarray:
    return np.array([p.x, p.y, p.z])


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise MessageError(f"{what} contains a non-finite number: {values.tolist()}")
    return values


# ---------------------------------------------------------------- grid

def grid_to_msg(grid: core_grid.RebarGrid, stamp=None) -> RebarGridMsg:
    msg = RebarGridMsg()
    msg.header.frame_id = grid.frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.name = grid.name
    msg.fingerprint = grid.fingerprint()
    msg.bar_diameter = grid.bar_diameter_m
    msg.bars = [BarMsg(id=b.id, start=point_msg(b.start), end=point_msg(b.end), diameter=b.diameter_m)
                for b in grid.bars]
    msg.obstacles = [
        ObstacleMsg(id=o.id, center=point_msg(o.center), size=Vector3(x=float(o.size[0]), y=float(o.size[1]),
                                                                       z=float(o.size[2])), yaw=o.yaw_rad)
        for o in grid.obstacles
    ]
    msg.start = Pose2D(x=grid.start.x, y=grid.start.y, theta=grid.start.yaw)
    msg.goal = Pose2D(x=grid.goal.x, y=grid.goal.y, theta=grid.goal.yaw)
    return msg


def grid_from_msg(msg: RebarGridMsg) -> core_grid.RebarGrid:
    """Rebuild the grid through the same validation as a grid file."""
    data = {
        "version": core_grid.GRID_FILE_VERSION,
        "name": msg.name or "unnamed",
        "frame_id": msg.header.frame_id or "map",
        "bar_diameter": msg.bar_diameter if msg.bar_diameter > 0 else 0.0127,
        "bars": [{"id": b.id, "start": point_array(b.start).tolist(), "end": point_array(b.end).tolist(),
                  "diameter": b.diameter} for b in msg.bars],
        "obstacles": [{"id": o.id, "center": point_array(o.center).tolist(), "size": [o.size.x, o.size.y, o.size.z],
                       "yaw": o.yaw} for o in msg.obstacles],
        "start": {"x": msg.start.x, "y": msg.start.y, "yaw": msg.start.theta},
        "goal": {"x": msg.goal.x, "y": msg.goal.y, "yaw": msg.goal.theta},
    }
    return core_grid.parse_grid(data, source=f"RebarGrid message '{msg.name}'")


# ---------------------------------------------------------------- modes and leads

def foothold_to_msg(foothold: Foothold, grid: core_grid.RebarGrid) -> FootholdMsg:
    return FootholdMsg(leg=foothold.leg, bar_id=foothold.bar_id, coparameter=float(foothold.coparameter),
                       position=point_msg(grid.point_on_bar(foothold.bar_id, foothold.coparameter)))


def foothold_from_msg(msg: FootholdMsg, grid: core_grid.RebarGrid | None = None) -> Foothold:
    if not math.isfinite(msg.coparameter) or not 0.0 <= msg.coparameter <= 1.0:
        raise MessageError(f"foothold {msg.leg}: coparameter {msg.coparameter} is not in [0, 1]")
    if grid is not None and not grid.has_bar(msg.bar_id):
        raise MessageError(f"foothold {msg.leg}: unknown bar id {msg.bar_id}")
    return Foothold(msg.leg, msg.bar_id, msg.coparameter)


def mode_to_msg(mode: Mode, grid: core_grid.RebarGrid, nominal_com: np.ndarray | None = None) -> ContactMode:
    msg = ContactMode(swing_leg=mode.family.swing_leg)
    msg.stance = [foothold_to_msg(Foothold(leg, bar_id, chi), grid)
                  for (leg, bar_id), chi in zip(mode.family.stance, mode.coparameters, strict=True)]
    if nominal_com is not None:
        msg.nominal_com = point_msg(nominal_com)
    return msg


def mode_from_msg(msg: ContactMode, grid: core_grid.RebarGrid | None = None) -> Mode:
    """Validate and convert; raises MessageError naming the bad field."""
    footholds = [foothold_from_msg(f, grid) for f in msg.stance]
    try:
        family = ModeFamily(tuple((f.leg, f.bar_id) for f in footholds), msg.swing_leg)
        return Mode(family, tuple(f.coparameter for f in footholds))
    except ValueError as exc:
        raise MessageError(str(exc)) from None


def lead_to_msg(lead: Lead, grid: core_grid.RebarGrid, nominal_coms: list[np.ndarray] | None = None) -> ContactPlan:
    msg = ContactPlan(grid_fingerprint=grid.fingerprint(), cost=float(lead.cost))
    msg.header.frame_id = grid.frame_id
    msg.start_footholds = [foothold_to_msg(f, grid) for f in lead.start_footholds]
    coms = nominal_coms or [None] * len(lead.modes)
    msg.modes = [mode_to_msg(m, grid, c) for m, c in zip(lead.modes, coms, strict=True)]
    return msg


def lead_from_msg(msg: ContactPlan, grid: core_grid.RebarGrid | None = None) -> Lead:
    return Lead(tuple(foothold_from_msg(f, grid) for f in msg.start_footholds),
                tuple(mode_from_msg(m, grid) for m in msg.modes), msg.cost)


# ---------------------------------------------------------------- trajectories

def trajectory_to_msg(traj: WholeBodyTrajectory, frame_id: str = "map") -> WholeBodyTrajectoryMsg:
    msg = WholeBodyTrajectoryMsg()
    msg.header.frame_id = frame_id
    msg.joint_names = list(traj.joint_names)
    msg.time_from_start = traj.time_s.astype(float).tolist()
    msg.base_pose = traj.base_pose.astype(float).ravel().tolist()
    msg.joint_positions = traj.joint_positions.astype(float).ravel().tolist()
    msg.momentum = traj.momentum.astype(float).ravel().tolist()
    msg.joint_velocities = traj.joint_velocities.astype(float).ravel().tolist()
    msg.contact_forces = traj.contact_forces.astype(float).ravel().tolist()
    msg.foot_positions = traj.foot_positions.astype(float).ravel().tolist()
    msg.contact = [bool(c) for c in traj.contact.ravel()]
    msg.segment_starts = [int(s) for s in traj.segment_starts]
    return msg


def trajectory_from_msg(msg: WholeBodyTrajectoryMsg) -> WholeBodyTrajectory:
    k = len(msg.time_from_start)
    nj = len(msg.joint_positions) // k if k else 0

    def shaped(values, *shape: int) -> np.ndarray:
        array = np.asarray(values, dtype=float)
        if array.size != int(np.prod(shape)):
            raise MessageError(f"trajectory field has {array.size} values, expected {int(np.prod(shape))}")
        return array.reshape(shape)

    contact = np.asarray(msg.contact, dtype=bool)
    if contact.size != 4 * k:
        raise MessageError(f"trajectory contact has {contact.size} flags, expected {4 * k}")
    return WholeBodyTrajectory(
        time_s=_finite(shaped(msg.time_from_start, k), "time_from_start"),
        base_pose=_finite(shaped(msg.base_pose, k, 7), "base_pose"),
        joint_positions=_finite(shaped(msg.joint_positions, k, nj), "joint_positions"),
        momentum=_finite(shaped(msg.momentum, k, 6), "momentum"),
        joint_velocities=_finite(shaped(msg.joint_velocities, k, nj), "joint_velocities"),
        contact_forces=_finite(shaped(msg.contact_forces, k, 4, 3), "contact_forces"),
        foot_positions=_finite(shaped(msg.foot_positions, k, 4, 3), "foot_positions"),
        contact=contact.reshape(k, 4),
        joint_names=list(msg.joint_names),
        segment_starts=list(msg.segment_starts),
    )
