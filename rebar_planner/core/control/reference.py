"""The reference the controller tracks: a WholeBodyTrajectory sampled at any time.

Until the whole-body TO exists this module also builds two references to develop against:
a stand-up (rise from a crouch with the feet on their bars) and a crawl (one foot at a time
between bar points, the CoM shifted into the support triangle before each swing, paper
section V's fixed contact sequence with cubic-like swing-foot arcs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rebar_planner.core.geometry import closest_on_segment, segment_coparameter
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import LEGS, Foothold
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.trajectory import WholeBodyTrajectory

GRAVITY_M_S2 = 9.81


@dataclass
class ReferenceSample:
    """The reference at one instant; world frame, leg order FL FR RL RR."""

    time_s: float
    base_position: np.ndarray  # m
    base_rotation: np.ndarray  # (3, 3) world from base
    base_linear_velocity: np.ndarray  # m/s
    base_angular_velocity: np.ndarray  # rad/s
    base_linear_acceleration: np.ndarray  # m/s^2
    base_angular_acceleration: np.ndarray  # rad/s^2
    joint_positions: np.ndarray  # rad
    joint_velocities: np.ndarray  # rad/s
    com: np.ndarray  # m
    com_velocity: np.ndarray  # m/s
    foot_positions: np.ndarray  # (4, 3) m
    foot_velocities: np.ndarray  # (4, 3) m/s
    foot_accelerations: np.ndarray  # (4, 3) m/s^2
    contact: np.ndarray  # (4,) bool
    contact_forces: np.ndarray  # (4, 3) N


class Reference:
    """A WholeBodyTrajectory interpolated in time; derivatives by finite differences of the knots."""

    def __init__(self, trajectory: WholeBodyTrajectory, robot: RobotModel) -> None:
        if trajectory.knots < 2:
            raise ValueError(f"a reference needs at least 2 knots, got {trajectory.knots}")
        t = np.asarray(trajectory.time_s, dtype=float)
        if not np.all(np.diff(t) > 0.0):
            raise ValueError("reference knot times must increase strictly")
        self.trajectory = trajectory
        self.t = t - t[0]
        self.mass_kg = robot.mass_kg
        pose = np.asarray(trajectory.base_pose, dtype=float)
        self.base_position = pose[:, 0:3]
        self.base_quat = pose[:, 3:7] / np.linalg.norm(pose[:, 3:7], axis=1, keepdims=True)
        self.rotations = np.array([pin.Quaternion(qw, qx, qy, qz).matrix() for qx, qy, qz, qw in self.base_quat])
        self.joints = np.asarray(trajectory.joint_positions, dtype=float)
        self.feet = np.asarray(trajectory.foot_positions, dtype=float)
        self.forces = np.asarray(trajectory.contact_forces, dtype=float)
        self.contact = np.asarray(trajectory.contact, dtype=bool)
        self.base_velocity = np.gradient(self.base_position, self.t, axis=0)
        self.base_acceleration = np.gradient(self.base_velocity, self.t, axis=0)
        self.angular_velocity = _angular_velocities(self.rotations, self.t)
        self.angular_acceleration = np.gradient(self.angular_velocity, self.t, axis=0)
        self.joint_velocities = np.gradient(self.joints, self.t, axis=0)
        self.foot_velocity = np.gradient(self.feet, self.t, axis=0)
        self.foot_acceleration = np.gradient(self.foot_velocity, self.t, axis=0)
        for leg in range(self.feet.shape[1]):  # stance feet stand still, whatever the knots' rounding
            self.foot_velocity[self.contact[:, leg], leg] = 0.0
            self.foot_acceleration[self.contact[:, leg], leg] = 0.0
        coms = []
        for k in range(trajectory.knots):
            q = np.concatenate([self.base_position[k], self.base_quat[k], self.joints[k]])
            coms.append(robot.com(q))
        self.com = np.array(coms)
        self.com_velocity = np.gradient(self.com, self.t, axis=0)
        # Every linearly interpolated field in one (K, D) table: one interpolation per sample.
        self.rpy = np.unwrap(np.array([pin.rpy.matrixToRpy(r) for r in self.rotations]), axis=0)
        fields = {"base_position": self.base_position, "base_linear_velocity": self.base_velocity,
                  "base_angular_velocity": self.angular_velocity, "base_linear_acceleration": self.base_acceleration,
                  "base_angular_acceleration": self.angular_acceleration, "joint_positions": self.joints,
                  "joint_velocities": self.joint_velocities, "com": self.com, "com_velocity": self.com_velocity,
                  "foot_positions": self.feet, "foot_velocities": self.foot_velocity,
                  "foot_accelerations": self.foot_acceleration, "contact_forces": self.forces}
        self._extra = {"rpy": self.rpy}
        k = trajectory.knots
        self._table = np.hstack([np.asarray(v, dtype=float).reshape(k, -1)
                                 for v in (*fields.values(), *self._extra.values())])
        self._slices: dict[str, tuple[slice, tuple[int, ...]]] = {}
        start = 0
        for name, value in {**fields, **self._extra}.items():
            shape = np.asarray(value).shape[1:]
            size = int(np.prod(shape))
            self._slices[name] = (slice(start, start + size), shape)
            start += size
        self._relative_rotation = np.array([pin.log3(self.rotations[i].T @ self.rotations[i + 1])
                                            for i in range(k - 1)])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def sample(self, time_s: float) -> ReferenceSample:
        """The reference at ``time_s`` (s from its start), held constant outside [0, duration]."""
        t = min(max(float(time_s), 0.0), self.duration_s)
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2))
        a = (t - self.t[k]) / (self.t[k + 1] - self.t[k])
        row = (1.0 - a) * self._table[k] + a * self._table[k + 1]
        values = {name: row[sl].reshape(shape) for name, (sl, shape) in self._slices.items() if name != "rpy"}
        rotation = self.rotations[k] @ pin.exp3(a * self._relative_rotation[k])
        # Contact is a phase: hold the knot's flag until the next knot starts a new phase.
        kc = k + 1 if a >= 1.0 - 1e-9 else k
        return ReferenceSample(time_s=t, base_rotation=rotation, contact=self.contact[kc].copy(), **values)

    def sample_many(self, times_s: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised samples of the interpolated fields (and ``rpy``, ``contact``) at ``times_s``, stacked."""
        t = np.clip(np.asarray(times_s, dtype=float), 0.0, self.duration_s)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        a = ((t - self.t[k]) / (self.t[k + 1] - self.t[k]))[:, None]
        rows = (1.0 - a) * self._table[k] + a * self._table[k + 1]
        out = {name: rows[:, sl].reshape(len(t), *shape) for name, (sl, shape) in self._slices.items()}
        kc = np.clip(np.searchsorted(self.t, t + 1e-12, side="right") - 1, 0, len(self.t) - 1)
        out["contact"] = self.contact[kc]
        return out

    def next_touchdown(self, leg: int, time_s: float) -> np.ndarray | None:
        """Where (m) foot ``leg`` lands next after ``time_s``: its position at its next stance knot; None if none."""
        later = np.flatnonzero((self.t > time_s) & self.contact[:, leg])
        return None if later.size == 0 else np.asarray(self.trajectory.foot_positions[later[0], leg], dtype=float)

    def contact_at(self, time_s: float) -> np.ndarray:
        """Planned stance flags (4,) at ``time_s``."""
        t = min(max(float(time_s), 0.0), self.duration_s)
        k = int(np.clip(np.searchsorted(self.t, t + 1e-12, side="right") - 1, 0, len(self.t) - 1))
        return self.contact[k].copy()


def _angular_velocities(rotations: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World-frame angular velocity at each knot (central differences of the rotation log)."""
    omega = np.zeros((len(t), 3))
    for k in range(len(t)):
        i, j = max(k - 1, 0), min(k + 1, len(t) - 1)
        # log3(R_i^T R_j) is expressed in the frame of R_i: rotate it into the world frame.
        omega[k] = rotations[i] @ pin.log3(rotations[i].T @ rotations[j]) / (t[j] - t[i])
    return omega


# ----------------------------------------------------------------------------- hand-built references


@dataclass(frozen=True)
class CrawlParameters:
    """Timing and geometry of the hand-built stand-up and crawl references."""

    knot_dt_s: float = 0.01
    stand_up_s: float = 1.0
    crouch_height_m: float = 0.20  # base height above the foot contact plane in the crouch
    settle_s: float = 0.5
    shift_s: float = 0.8  # CoM shift into the next support triangle
    swing_s: float = 0.5  # paper: T = 0.5 s per transition
    swing_height_m: float = 0.07  # apex of the swing-foot arc above the higher end
    support_margin_m: float = 0.03  # the CoM goes at least this far inside the support triangle


def leg_inverse_kinematics(robot: RobotModel, base_position: np.ndarray, base_rotation: np.ndarray,
                           feet: np.ndarray, joints_guess: np.ndarray, iterations: int = 20,
                           tolerance_m: float = 1e-7) -> np.ndarray:
    """Joint angles putting the foot frames at ``feet`` (4, 3) with the base fixed (damped Gauss-Newton)."""
    quat = pin.Quaternion(base_rotation).coeffs()
    q = np.concatenate([base_position, quat, joints_guess])
    model, data = robot.model, robot.data
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        err = np.concatenate([feet[i] - data.oMf[fid].translation for i, fid in enumerate(robot.foot_frame_ids)])
        if np.max(np.abs(err)) < tolerance_m:
            break
        jac = np.vstack([pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, 6:]
                         for fid in robot.foot_frame_ids])
        dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-8 * np.eye(len(err)), err)
        q[7:] = np.clip(q[7:] + dq, robot.lower_joint_limits, robot.upper_joint_limits)
    return q[7:].copy()


def static_contact_forces(mass_kg: float, com: np.ndarray, feet: np.ndarray, contact: np.ndarray,
                          com_acceleration: np.ndarray | None = None) -> np.ndarray:
    """Contact forces (4, 3) N that hold the CoM: vertical, moment-free about the CoM, least norm."""
    acc = np.zeros(3) if com_acceleration is None else com_acceleration
    forces = np.zeros((len(feet), 3))
    idx = np.flatnonzero(contact)
    if len(idx) == 0:
        return forces
    total = mass_kg * (acc + np.array([0.0, 0.0, GRAVITY_M_S2]))
    rel = feet[idx, :2] - com[:2]
    a = np.vstack([np.ones(len(idx)), rel[:, 0], rel[:, 1]])
    fz, *_ = np.linalg.lstsq(a, np.array([total[2], 0.0, 0.0]), rcond=None)
    forces[idx, 2] = fz
    forces[idx, 0:2] = total[:2] / len(idx)
    return forces


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


class _Builder:
    """Accumulates knots of a hand-built reference; each phase continues from the last knot."""

    def __init__(self, robot: RobotModel, base: np.ndarray, yaw_rad: float, feet: np.ndarray, dt_s: float) -> None:
        self.robot, self.dt = robot, dt_s
        self.yaw = yaw_rad
        self.rotation = pin.rpy.rpyToMatrix(0.0, 0.0, yaw_rad)
        self.com_offset = robot.com(robot.configuration(np.zeros(3), yaw_rad))  # base -> CoM, nominal joints
        self.bases, self.feet, self.contacts = [base.copy()], [feet.copy()], [np.ones(4, dtype=bool)]

    def phase(self, duration_s: float, base_to: np.ndarray, swing: int | None = None,
              foot_to: np.ndarray | None = None, swing_height_m: float = 0.0) -> None:
        steps = max(round(duration_s / self.dt), 1)
        base_from, feet_from = self.bases[-1], self.feet[-1]
        for i in range(1, steps + 1):
            s = i / steps
            b = base_from + _min_jerk(np.array(s)) * (base_to - base_from)
            feet = feet_from.copy()
            contact = np.ones(4, dtype=bool)
            if swing is not None and foot_to is not None:
                start, end = feet_from[swing], foot_to
                feet[swing] = start + _min_jerk(np.array(s)) * (end - start)
                feet[swing, 2] += swing_height_m * 64.0 * s ** 3 * (1.0 - s) ** 3  # smooth bump, peak 1 at s=0.5
                contact[swing] = i == steps
            self.bases.append(b)
            self.feet.append(feet)
            self.contacts.append(contact)

    def trajectory(self) -> WholeBodyTrajectory:
        robot = self.robot
        k = len(self.bases)
        t = np.arange(k) * self.dt
        quat = pin.Quaternion(self.rotation).coeffs()
        joints = np.zeros((k, robot.nj))
        guess = robot.nominal_joints.copy()
        for i in range(k):
            joints[i] = guess = leg_inverse_kinematics(robot, self.bases[i], self.rotation, self.feet[i], guess)
        base_pose = np.hstack([np.array(self.bases), np.tile(quat, (k, 1))])
        coms = np.array([robot.com(np.concatenate([base_pose[i], joints[i]])) for i in range(k)])
        com_vel = np.gradient(coms, t, axis=0)
        com_acc = np.gradient(com_vel, t, axis=0)
        feet = np.array(self.feet)
        contacts = np.array(self.contacts)
        forces = np.array([static_contact_forces(robot.mass_kg, coms[i], feet[i], contacts[i], com_acc[i])
                           for i in range(k)])
        momentum = np.hstack([robot.mass_kg * com_vel, np.zeros((k, 3))])
        return WholeBodyTrajectory(time_s=t, base_pose=base_pose, joint_positions=joints, momentum=momentum,
                                   joint_velocities=np.gradient(joints, t, axis=0), contact_forces=forces,
                                   foot_positions=feet, contact=contacts, joint_names=list(robot.joint_names))


def foothold_positions(robot: RobotModel, grid: RebarGrid, footholds: list[Foothold]) -> np.ndarray:
    """Foot-frame positions (4, 3) m of one foothold per leg, in leg order."""
    by_leg = {f.leg: f for f in footholds}
    missing = [leg for leg in LEGS if leg not in by_leg]
    if missing:
        raise ValueError(f"footholds: no foothold for legs {missing}")
    return np.array([robot.foot_target_above_bar(grid.point_on_bar(by_leg[leg].bar_id, by_leg[leg].coparameter),
                                                 grid.bar(by_leg[leg].bar_id).diameter_m) for leg in LEGS])


def stance_base_position(robot: RobotModel, feet: np.ndarray, height_m: float | None = None) -> np.ndarray:
    """Base position centred over the feet at the nominal (or given) height above their mean height."""
    centre = feet.mean(axis=0) - robot.nominal_foot_offsets.mean(axis=0)
    h = robot.nominal_base_height_m - robot.config.foot_radius_m if height_m is None else height_m
    return np.array([centre[0], centre[1], feet[:, 2].mean() + h])


def stance_configuration(robot: RobotModel, grid: RebarGrid, footholds: list[Foothold], yaw_rad: float = 0.0,
                         height_m: float | None = None) -> np.ndarray:
    """Pinocchio configuration with the feet on ``footholds`` and the base centred above them."""
    feet = foothold_positions(robot, grid, footholds)
    base = stance_base_position(robot, feet, height_m)
    rotation = pin.rpy.rpyToMatrix(0.0, 0.0, yaw_rad)
    joints = leg_inverse_kinematics(robot, base, rotation, feet, robot.nominal_joints)
    return np.concatenate([base, pin.Quaternion(rotation).coeffs(), joints])


def standing_reference(robot: RobotModel, grid: RebarGrid, footholds: list[Foothold], yaw_rad: float = 0.0,
                       params: CrawlParameters | None = None, from_crouch: bool = True) -> WholeBodyTrajectory:
    """Rise from a crouch (or hold) to the nominal stance with the feet on ``footholds``, then settle."""
    p = params or CrawlParameters()
    feet = foothold_positions(robot, grid, footholds)
    top = stance_base_position(robot, feet)
    start = stance_base_position(robot, feet, p.crouch_height_m) if from_crouch else top
    b = _Builder(robot, start, yaw_rad, feet, p.knot_dt_s)
    b.phase(p.stand_up_s, top)
    b.phase(p.settle_s, top)
    return b.trajectory()


def _closest_point_in_triangle(point: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """The point of the (filled) triangle ``tri`` (3, 2) closest to ``point`` (2,)."""
    a, b, c = tri
    v0, v1, v2 = c - a, b - a, point - a
    d00, d01, d11, d02, d12 = v0 @ v0, v0 @ v1, v1 @ v1, v0 @ v2, v1 @ v2
    denom = d00 * d11 - d01 * d01
    u = (d11 * d02 - d01 * d12) / denom
    w = (d00 * d12 - d01 * d02) / denom
    if u >= 0.0 and w >= 0.0 and u + w <= 1.0:
        return point.copy()
    best, best_d = point, np.inf
    for p0, p1 in ((a, b), (b, c), (c, a)):
        _, candidate = closest_on_segment(point, p0, p1)
        d = float(np.linalg.norm(candidate - point))
        if d < best_d:
            best, best_d = candidate, d
    return best


def _support_target(feet: np.ndarray, stance: np.ndarray, com_xy: np.ndarray, com_offset: np.ndarray,
                    margin_m: float) -> np.ndarray:
    """Base xy that moves the CoM the least distance into the support triangle shrunk by ``margin_m``.

    The triangle is shrunk about its incenter; a margin beyond the inradius leaves the incenter itself.
    """
    tri = feet[stance, :2]
    sides = np.array([np.linalg.norm(tri[(i + 1) % 3] - tri[(i + 2) % 3]) for i in range(3)])
    incenter = (sides[:, None] * tri).sum(axis=0) / sides.sum()
    s = 0.5 * sides.sum()
    inradius = np.sqrt(max(s * np.prod(s - sides), 0.0)) / s
    scale = max(inradius - margin_m, 0.0) / inradius if inradius > 0.0 else 0.0
    inset = incenter + scale * (tri - incenter)
    return _closest_point_in_triangle(com_xy, inset) - com_offset[:2]


def crawl_reference(robot: RobotModel, grid: RebarGrid, start_footholds: list[Foothold], landings: list[Foothold],
                    yaw_rad: float = 0.0, params: CrawlParameters | None = None,
                    stand_up: bool = True) -> WholeBodyTrajectory:
    """A crawl: optionally stand up, then for each landing shift the CoM over the other three feet and swing.

    ``landings`` are the successive swing feet's target footholds (one foot moves per step).
    """
    p = params or CrawlParameters()
    feet = foothold_positions(robot, grid, start_footholds)
    top = stance_base_position(robot, feet)
    start = stance_base_position(robot, feet, p.crouch_height_m) if stand_up else top
    b = _Builder(robot, start, yaw_rad, feet, p.knot_dt_s)
    if stand_up:
        b.phase(p.stand_up_s, top)
    b.phase(p.settle_s, top)
    height = top[2] - feet[:, 2].mean()
    for landing in landings:
        leg = LEGS.index(landing.leg)
        target = robot.foot_target_above_bar(grid.point_on_bar(landing.bar_id, landing.coparameter),
                                             grid.bar(landing.bar_id).diameter_m)
        current = b.feet[-1]
        stance = np.array([i != leg for i in range(4)])
        base_xy = _support_target(current, stance, b.bases[-1][:2] + b.com_offset[:2], b.com_offset,
                                  p.support_margin_m)
        base_z = current[:, 2].mean() + height
        b.phase(p.shift_s, np.array([base_xy[0], base_xy[1], base_z]))
        b.phase(p.swing_s, b.bases[-1], swing=leg, foot_to=target,
                swing_height_m=p.swing_height_m + max(0.0, target[2] - current[leg, 2]))
    final = b.feet[-1]
    b.phase(p.shift_s, stance_base_position(robot, final, height))
    b.phase(p.settle_s, b.bases[-1])
    return b.trajectory()


def stand_reference_from_state(robot: RobotModel, base_position: np.ndarray, yaw_rad: float, feet: np.ndarray,
                               params: CrawlParameters | None = None) -> WholeBodyTrajectory:
    """Move the base from where it is to the nominal height above the feet where they stand, then hold."""
    p = params or CrawlParameters()
    b = _Builder(robot, np.asarray(base_position, dtype=float), yaw_rad, np.asarray(feet, dtype=float), p.knot_dt_s)
    b.phase(p.stand_up_s, stance_base_position(robot, b.feet[-1]))
    b.phase(p.settle_s, b.bases[-1])
    return b.trajectory()


def safe_stance_reference(robot: RobotModel, base_position: np.ndarray, yaw_rad: float, feet: np.ndarray,
                          landings: dict[int, np.ndarray], swing_s: float, swing_height_m: float,
                          params: CrawlParameters | None = None) -> WholeBodyTrajectory:
    """Four feet down, then stand: each foot of ``landings`` (leg -> m) swings there, base held; the others
    stay where they are (a slipped foot included); then the base centres over the four feet and holds."""
    p = params or CrawlParameters()
    b = _Builder(robot, np.asarray(base_position, dtype=float), yaw_rad, np.asarray(feet, dtype=float), p.knot_dt_s)
    for leg, target in sorted(landings.items()):
        b.phase(swing_s, b.bases[-1], swing=leg, foot_to=np.asarray(target, dtype=float),
                swing_height_m=swing_height_m)
    b.phase(p.stand_up_s, stance_base_position(robot, b.feet[-1]))
    b.phase(p.settle_s, b.bases[-1])
    return b.trajectory()


def restep_reference(robot: RobotModel, base_position: np.ndarray, yaw_rad: float, feet: np.ndarray,
                     target_feet: np.ndarray, target_base: np.ndarray, tolerance_m: float,
                     params: CrawlParameters | None = None) -> WholeBodyTrajectory:
    """From where the robot stands to a plan's first stance: each foot farther than ``tolerance_m`` from its
    target steps there in turn (the CoM first shifted over the other three), then the base moves to
    ``target_base`` (m). What a re-plan from the feet the robot really has starts with."""
    p = params or CrawlParameters()
    target_feet = np.asarray(target_feet, dtype=float)
    b = _Builder(robot, np.asarray(base_position, dtype=float), yaw_rad, np.asarray(feet, dtype=float), p.knot_dt_s)
    height = b.bases[-1][2] - b.feet[-1][:, 2].mean()
    for leg in range(4):
        current = b.feet[-1]
        if np.linalg.norm(current[leg] - target_feet[leg]) <= tolerance_m:
            continue
        stance = np.arange(4) != leg
        base_xy = _support_target(current, stance, b.bases[-1][:2] + b.com_offset[:2], b.com_offset,
                                  p.support_margin_m)
        b.phase(p.shift_s, np.array([base_xy[0], base_xy[1], current[:, 2].mean() + height]))
        b.phase(p.swing_s, b.bases[-1], swing=leg, foot_to=target_feet[leg],
                swing_height_m=p.swing_height_m + max(0.0, target_feet[leg, 2] - current[leg, 2]))
    b.phase(p.shift_s, np.asarray(target_base, dtype=float))
    return b.trajectory()


def two_bar_crawl_footholds(left_bar: int, right_bar: int, rear_coparameter: float, front_coparameter: float,
                            step_coparameter: float, cycles: int = 1,
                            sequence: tuple[str, ...] = ("RL", "FL", "RR", "FR")) -> tuple[list[Foothold],
                                                                                         list[Foothold]]:
    """Start footholds and landings of a crawl along two parallel bars (left feet on one, right on the other).

    Every foot advances ``step_coparameter`` along its bar per cycle, in the footfall ``sequence``.
    """
    start = {"FL": Foothold("FL", left_bar, front_coparameter), "FR": Foothold("FR", right_bar, front_coparameter),
             "RL": Foothold("RL", left_bar, rear_coparameter), "RR": Foothold("RR", right_bar, rear_coparameter)}
    current = dict(start)
    landings = []
    for _ in range(cycles):
        for leg in sequence:
            f = current[leg]
            chi = f.coparameter + step_coparameter
            if not 0.0 <= chi <= 1.0:
                raise ValueError(f"crawl: leg {leg} would leave bar {f.bar_id} (coparameter {chi:.3f})")
            current[leg] = Foothold(leg, f.bar_id, chi)
            landings.append(current[leg])
    return [start[leg] for leg in LEGS], landings


def bar_stance_footholds(robot: RobotModel, grid: RebarGrid, x: float, y: float, yaw_rad: float = 0.0,
                         obstacle_margin_m: float = 0.01) -> list[Foothold]:
    """Each foot's nominal point under a torso at (x, y, yaw) snapped to the nearest bar point it can stand on.

    A candidate is the closest point of a bar to the nominal foot; it is kept when the foot sphere on it
    clears every obstacle by ``obstacle_margin_m`` and does not rest on another bar.
    """
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    rotation = np.array([[c, -s], [s, c]])
    footholds = []
    for leg, offset in zip(LEGS, robot.nominal_foot_offsets, strict=True):
        nominal = np.array([x, y]) + rotation @ offset[:2]
        best: tuple[float, Foothold] | None = None
        for bar in grid.bars:
            chi = float(segment_coparameter(nominal, bar.start[:2], bar.end[:2]))
            foot = robot.foot_target_above_bar(bar.point_at(chi), bar.diameter_m)
            if grid.obstacle_clearance(foot, robot.config.foot_radius_m) < obstacle_margin_m:
                continue
            touching = robot.config.foot_radius_m + 0.5 * bar.diameter_m - 1e-6
            if any(other.id != bar.id and other.distance_to(foot) < touching for other in grid.bars):
                continue
            distance = float(np.linalg.norm(foot[:2] - nominal))
            if best is None or distance < best[0]:
                best = (distance, Foothold(leg, bar.id, chi))
        if best is None:
            raise ValueError(f"no bar point for leg {leg} near ({nominal[0]:.3f}, {nominal[1]:.3f})")
        footholds.append(best[1])
    return footholds


def held_start(robot: RobotModel, trajectory: WholeBodyTrajectory, hold_s: float) -> WholeBodyTrajectory:
    """``trajectory`` after ``hold_s`` of standing still in its first configuration, all four feet in stance.

    The hold lets the controller settle on the plan's own first knot (after a reset there) before the
    planned motion starts; the hold's forces hold the CoM statically.
    """
    if hold_s <= 0.0:
        return trajectory
    dt = float(np.min(np.diff(trajectory.time_s)))
    k = max(round(hold_s / dt), 1)
    q = np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]])
    feet = trajectory.foot_positions[0]
    stance = np.ones(4, dtype=bool)
    forces = static_contact_forces(robot.mass_kg, robot.com(q), feet, stance)
    hold = WholeBodyTrajectory(
        time_s=np.arange(k + 1) * dt, base_pose=np.tile(trajectory.base_pose[0], (k + 1, 1)),
        joint_positions=np.tile(trajectory.joint_positions[0], (k + 1, 1)), momentum=np.zeros((k + 1, 6)),
        joint_velocities=np.zeros((k + 1, robot.nj)), contact_forces=np.tile(forces, (k + 1, 1, 1)),
        foot_positions=np.tile(feet, (k + 1, 1, 1)), contact=np.tile(stance, (k + 1, 1)),
        joint_names=list(trajectory.joint_names))
    joined = WholeBodyTrajectory.concatenate([hold, trajectory])
    joined.segment_starts = [0] + [k + s for s in trajectory.segment_starts]
    return joined



def held_end(robot: RobotModel, trajectory: WholeBodyTrajectory, hold_s: float) -> WholeBodyTrajectory:
    """``trajectory`` followed by ``hold_s`` of standing still in its last configuration and stance.

    A plan's last transition touches down on its last knot: the hold lets that touchdown be tracked and
    measured before the run ends.
    """
    if hold_s <= 0.0:
        return trajectory
    dt = float(np.min(np.diff(trajectory.time_s)))
    k = max(round(hold_s / dt), 1)
    q = np.concatenate([trajectory.base_pose[-1], trajectory.joint_positions[-1]])
    feet, stance = trajectory.foot_positions[-1], np.asarray(trajectory.contact[-1], dtype=bool)
    forces = static_contact_forces(robot.mass_kg, robot.com(q), feet, stance)
    hold = WholeBodyTrajectory(
        time_s=np.arange(k + 1) * dt, base_pose=np.tile(trajectory.base_pose[-1], (k + 1, 1)),
        joint_positions=np.tile(trajectory.joint_positions[-1], (k + 1, 1)), momentum=np.zeros((k + 1, 6)),
        joint_velocities=np.zeros((k + 1, robot.nj)), contact_forces=np.tile(forces, (k + 1, 1, 1)),
        foot_positions=np.tile(feet, (k + 1, 1, 1)), contact=np.tile(stance, (k + 1, 1)),
        joint_names=list(trajectory.joint_names))
    joined = WholeBodyTrajectory.concatenate([trajectory, hold])
    joined.segment_starts = list(trajectory.segment_starts)
    return joined
