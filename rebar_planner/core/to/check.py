"""Independent check of a solved transition (paper eq. 9 constraints) with pinocchio and coal.

Nothing here uses the casadi expressions that produced the solution: kinematics, CoM and
the centroidal map come from pinocchio, distances from coal. The dynamics residual is the
one-step explicit-Euler defect of eq. 10 that the multiple shooting enforces.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from rebar_planner.core.geometry import wrap_angle
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Mode
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.rolling import stance_roll_m
from rebar_planner.core.to.clearance import bar_body, sphere_distance
from rebar_planner.core.trajectory import WholeBodyTrajectory


@dataclass(frozen=True)
class CheckTolerances:
    """Acceptance thresholds of the checker."""

    foothold_m: float = 1e-3
    force_n: float = 1e-4
    dynamics: float = 1e-4  # N s for momentum, m and rad for the pose, per step
    clearance_m: float = 1e-5  # a foot resting on a bar touches it: allow round-off
    roll_m: float = 1e-4
    # The TO bounds a small-angle form of the roll; this checker measures the rolled distance along the path,
    # which reads up to ~15 % higher where the calf also turns far about other axes (core/rolling.py).
    roll_relative: float = 0.2


@dataclass
class CheckReport:
    """The largest violation of each constraint family, and which ones failed."""

    foothold_error_m: float = 0.0
    landing_error_m: float = 0.0
    friction_violation_n: float = 0.0
    swing_force_n: float = 0.0
    dynamics_residual: float = 0.0
    min_clearance_m: float = np.inf
    stance_roll_m: float = 0.0  # largest roll of a standing foot across its bar (m), from the first knot
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


def _euler_rate_inverse(euler_zyx: np.ndarray) -> np.ndarray:
    yaw, pitch = euler_zyx[0], euler_zyx[1]
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    E = np.array([[0.0, -sy, cy * cp], [0.0, cy, sy * cp], [1.0, 0.0, -sp]])
    return np.linalg.inv(E)


def check_transition(robot: RobotModel, grid: RebarGrid, source: Mode, destination: Mode,
                     trajectory: WholeBodyTrajectory, landing_coparameter: float, friction_coefficient: float,
                     gravity_mps2: float = 9.81, tol: CheckTolerances = CheckTolerances(),
                     max_stance_roll_m: float = 0.0) -> CheckReport:
    """Re-check every constraint of eq. 9 on the trajectory's knots; ``report.ok`` if all hold.

    ``max_stance_roll_m`` > 0 also bounds how far each standing foot rolls across its bar (core/rolling.py)."""
    report = CheckReport()
    legs = list(robot.legs)
    swing = legs.index(source.family.swing_leg)
    stance = [legs.index(leg) for leg in source.family.stance_legs]
    targets = {legs.index(leg): robot.foot_target_above_bar(p, grid.bar(bar).diameter_m)
               for (leg, bar), p in zip(source.family.stance, source.foothold_points(grid).values(), strict=True)}
    landing_bar = grid.bar(destination.family.bar_of(source.family.swing_leg))
    landing_target = robot.foot_target_above_bar(landing_bar.point_at(landing_coparameter), landing_bar.diameter_m)
    K = trajectory.knots
    support = support_knots(trajectory.contact, swing)
    dt = np.diff(trajectory.time_s)
    qs = np.hstack([trajectory.base_pose, trajectory.joint_positions])
    radius = robot.config.foot_radius_m
    bars = [bar_body(grid, bar.id) for bar in grid.bars]
    contact_offset = np.array([0.0, 0.0, radius])
    lift_off = robot.foot_positions(qs[0])[swing]
    for k in range(K):
        q = qs[k]
        feet = robot.foot_positions(q)
        for leg in stance:
            report.foothold_error_m = max(report.foothold_error_m, float(np.linalg.norm(feet[leg] - targets[leg])))
        foot = feet[swing]
        if k <= support:  # the support phase: the swing foot stands on its lift-off point
            report.foothold_error_m = max(report.foothold_error_m, float(np.linalg.norm(foot - lift_off)))
        else:
            clearance = grid.obstacle_clearance(foot, radius)
            for body in bars:  # the landing bar too, but where the foot touches down on it
                if k < K - 1 or body.bar_id != landing_bar.id:
                    clearance = min(clearance, sphere_distance(foot, radius, body)[0])
            report.min_clearance_m = min(report.min_clearance_m, clearance)
        if k == K - 1:
            report.landing_error_m = float(np.linalg.norm(foot - landing_target))
            continue
        f = trajectory.contact_forces[k]
        for leg in [*stance, swing] if k < support else stance:
            tangential = float(np.hypot(f[leg, 0], f[leg, 1]))
            report.friction_violation_n = max(report.friction_violation_n,
                                              tangential - friction_coefficient * f[leg, 2], -f[leg, 2])
        if k >= support:
            report.swing_force_n = max(report.swing_force_n, float(np.abs(f[swing]).max()))
        report.dynamics_residual = max(report.dynamics_residual,
                                       dynamics_defect(robot, q, qs[k + 1], trajectory.momentum[k],
                                                        trajectory.momentum[k + 1], f,
                                                        trajectory.joint_velocities[k], feet - contact_offset,
                                                        float(dt[k]), gravity_mps2))
    bars_under = dict(zip(stance, (bar for _, bar in source.family.stance), strict=True))
    bars_under[swing] = grid.bar_under(lift_off, radius)
    for leg, bar_id in bars_under.items():
        standing = qs if leg != swing else qs[:support + 1]
        report.stance_roll_m = max(report.stance_roll_m,
                                   float(np.abs(stance_roll_m(robot, grid, standing, leg, bar_id)).max()))
    if max_stance_roll_m > 0.0 and report.stance_roll_m > max_stance_roll_m * (1.0 + tol.roll_relative) + tol.roll_m:
        report.failures.append(f"a standing foot rolls {report.stance_roll_m:.2e} m across its bar (bound "
                               f"{max_stance_roll_m:.2e} m)")
    if report.foothold_error_m > tol.foothold_m:
        report.failures.append(f"stance foot (or the swing foot before lift-off) {report.foothold_error_m:.2e} m "
                               f"off its bar point")
    if report.landing_error_m > tol.foothold_m:
        report.failures.append(f"landing foot {report.landing_error_m:.2e} m off its bar")
    if report.friction_violation_n > tol.force_n:
        report.failures.append(f"friction cone violated by {report.friction_violation_n:.2e} N")
    if report.swing_force_n > tol.force_n:
        report.failures.append(f"swing foot carries {report.swing_force_n:.2e} N")
    if report.dynamics_residual > tol.dynamics:
        report.failures.append(f"centroidal dynamics residual {report.dynamics_residual:.2e}")
    if report.min_clearance_m < -tol.clearance_m:
        report.failures.append(f"swing foot penetrates by {-report.min_clearance_m:.2e} m")
    return report


def support_knots(contact: np.ndarray, swing: int) -> int:
    """How many knots a transition opens with its swing foot still in contact (its support phase)."""
    flight = np.flatnonzero(~np.asarray(contact, dtype=bool)[:, swing])
    return int(flight[0]) if len(flight) else 0


def dynamics_defect(robot: RobotModel, q: np.ndarray, q_next: np.ndarray, h: np.ndarray, h_next: np.ndarray,
                     forces: np.ndarray, joint_velocities: np.ndarray, contacts: np.ndarray, dt_s: float,
                     gravity_mps2: float) -> float:
    """Largest one-step defect of eq. 10 between knots k and k+1 (explicit Euler)."""
    model, data = robot.model, robot.data
    com = pin.centerOfMass(model, data, q)
    h_dot = np.concatenate([forces.sum(axis=0) + robot.mass_kg * np.array([0.0, 0.0, -gravity_mps2]),
                            np.cross(contacts - com, forces).sum(axis=0)])
    Ag = pin.computeCentroidalMap(model, data, q)  # free-flyer velocity in the base frame
    v_base_local = np.linalg.solve(Ag[:, :6], h - Ag[:, 6:] @ joint_velocities)
    R = Rotation.from_quat(q[3:7]).as_matrix()
    p_dot, omega = R @ v_base_local[:3], R @ v_base_local[3:]
    euler, euler_next = (Rotation.from_quat(x[3:7]).as_euler("ZYX") for x in (q, q_next))
    d_euler = wrap_angle(euler_next - euler)
    defects = [
        h_next - h - dt_s * h_dot,
        q_next[:3] - q[:3] - dt_s * p_dot,
        d_euler - dt_s * _euler_rate_inverse(euler) @ omega,
        q_next[7:] - q[7:] - dt_s * joint_velocities,
    ]
    return float(max(np.abs(d).max() for d in defects))
