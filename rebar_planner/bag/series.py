"""Decoded messages and numeric time series from a bag, for figures and reports (no rclpy needed).

Messages are decoded from the bag's own ``ros2msg`` schemas (mcap_ros2's dynamic decoder), so
any recorded type works, whether or not its Python package is installed here.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from rebar_planner.bag.errors import BagError
from rebar_planner.bag.reader import BagReader


def decoded(reader: BagReader, topic: str) -> Iterator[tuple[int, Any]]:
    """(log time ns, message object with attribute access) for every message on a topic."""
    type_name = reader.topics[topic].type
    encoding, text = reader.definitions.get(type_name, ("", ""))
    decoder = DecoderFactory().decoder_for("cdr", Schema(id=1, name=type_name, encoding=encoding, data=text.encode()))
    if decoder is None:
        raise BagError(f"{topic}: no ros2msg schema for {type_name} in the bag, cannot decode")
    for message in reader.messages([topic]):
        yield message.log_time_ns, decoder(message.data)


def stamp_ns(msg: Any) -> int:
    """A message's ``header.stamp`` in ns (0 when it has none)."""
    header = getattr(msg, "header", None)
    return 0 if header is None else int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _times_s(log_ns: list[int], stamps_ns: list[int]) -> np.ndarray:
    """Header stamps when every message has one (sim time stays sim time), else log times; in s."""
    chosen = stamps_ns if stamps_ns and all(stamps_ns) else log_ns
    return np.asarray(chosen, dtype=np.int64) / 1e9


@dataclass
class PoseSeries:
    """Base poses over time: ``time_s`` (K,), ``xyz`` (K, 3) m, ``quat_xyzw`` (K, 4) (identity if not given)."""

    time_s: np.ndarray
    xyz: np.ndarray
    quat_xyzw: np.ndarray | None = None


def odometry(reader: BagReader, topic: str = "/odom") -> PoseSeries:
    """nav_msgs/Odometry (or any message with ``pose.pose``) as a pose series."""
    log, stamps, points, quats = [], [], [], []
    for t, msg in decoded(reader, topic):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        log.append(t)
        stamps.append(stamp_ns(msg))
        points.append((p.x, p.y, p.z))
        quats.append((q.x, q.y, q.z, q.w))
    return PoseSeries(_times_s(log, stamps), np.asarray(points, dtype=float).reshape(-1, 3),
                      np.asarray(quats, dtype=float).reshape(-1, 4))


@dataclass
class JointSeries:
    """Joint states over time: per joint name, positions (rad), velocities (rad/s), efforts (N m)."""

    time_s: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def joint_states(reader: BagReader, topic: str = "/joint_states") -> JointSeries:
    """sensor_msgs/JointState as (K, nj) arrays in the order of the first message's names (NaN where absent)."""
    log, stamps, rows = [], [], []
    names: list[str] = []
    for t, msg in decoded(reader, topic):
        if not names:
            names = list(msg.name)
        log.append(t)
        stamps.append(stamp_ns(msg))
        rows.append({field_: dict(zip(msg.name, getattr(msg, field_), strict=False))
                     for field_ in ("position", "velocity", "effort")})
    arrays = {
        field_: np.array([[row[field_].get(n, np.nan) for n in names] for row in rows], dtype=float).reshape(
            len(rows), len(names))
        for field_ in ("position", "velocity", "effort")
    }
    return JointSeries(_times_s(log, stamps), names, arrays["position"], arrays["velocity"], arrays["effort"])


@dataclass
class ReferenceTrajectory:
    """A planned base trajectory (rebar_msgs_py/WholeBodyTrajectory): ``time_s`` absolute when stamped."""

    time_s: np.ndarray
    xyz: np.ndarray
    stamped: bool
    log_time_s: float


def reference_trajectory(reader: BagReader, topic: str = "/whole_body_trajectory") -> ReferenceTrajectory:
    """The last trajectory on the topic; ``base_pose`` is K x 7 (xyz, quaternion), flattened row-major."""
    last = None
    for t, msg in decoded(reader, topic):
        last = (t, msg)
    if last is None:
        raise BagError(f"{topic}: no message in the bag")
    log_ns, msg = last
    times = np.asarray(msg.time_from_start, dtype=float)
    pose = np.asarray(msg.base_pose, dtype=float)
    if pose.size != 7 * times.size:
        raise BagError(f"{topic}: base_pose has {pose.size} values for {times.size} knots (expected 7 per knot)")
    start = stamp_ns(msg)
    return ReferenceTrajectory(times + start / 1e9, pose.reshape(-1, 7)[:, :3], bool(start), log_ns / 1e9)


@dataclass
class TrackingError:
    """Measured base position against the reference at the measurement times (m)."""

    time_s: np.ndarray
    measured: np.ndarray
    reference: np.ndarray
    error_m: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.error_m = np.linalg.norm(self.measured - self.reference, axis=1)

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.error_m**2))) if self.error_m.size else float("nan")


def tracking(measured: PoseSeries, reference: ReferenceTrajectory) -> TrackingError:
    """Reference interpolated at the measured times over the overlap. An unstamped reference starts
    at the first measurement after it was received."""
    ref_t = reference.time_s
    if not reference.stamped:
        after = measured.time_s[measured.time_s >= reference.log_time_s] if measured.time_s.size else measured.time_s
        origin = after[0] if after.size else (measured.time_s[0] if measured.time_s.size else 0.0)
        ref_t = ref_t - ref_t[0] + origin
    inside = (measured.time_s >= ref_t[0]) & (measured.time_s <= ref_t[-1])
    t = measured.time_s[inside]
    ref = np.column_stack([np.interp(t, ref_t, reference.xyz[:, i]) for i in range(3)])
    return TrackingError(t, measured.xyz[inside], ref)


def path_xy(reader: BagReader, topic: str = "/torso_path") -> np.ndarray:
    """The last nav_msgs/Path on a topic as (N, 2) x, y in m."""
    last = None
    for _, msg in decoded(reader, topic):
        last = msg
    if last is None:
        return np.zeros((0, 2))
    return np.array([(p.pose.position.x, p.pose.position.y) for p in last.poses], dtype=float).reshape(-1, 2)


@dataclass
class GridGeometry:
    """The last rebar grid's bars (M, 2, 2) m and obstacle footprints (box centre, size, yaw)."""

    bars: np.ndarray
    obstacles: list[tuple[float, float, float, float, float]]


def grid_geometry(reader: BagReader, topic: str = "/rebar_grid") -> GridGeometry:
    """Bars and obstacles of the last rebar_msgs_py/RebarGrid on a topic, for a top view."""
    last = None
    for _, msg in decoded(reader, topic):
        last = msg
    if last is None:
        return GridGeometry(np.zeros((0, 2, 2)), [])
    bars = np.array([((b.start.x, b.start.y), (b.end.x, b.end.y)) for b in last.bars], dtype=float).reshape(-1, 2, 2)
    boxes = [(o.center.x, o.center.y, o.size.x, o.size.y, o.yaw) for o in last.obstacles]
    return GridGeometry(bars, boxes)
