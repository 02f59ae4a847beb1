"""Contact projection (paper section IV-C): pull a sampled configuration into a mode's contacts.

A randomly sampled configuration near the nominal stance is projected onto the
constraint manifold of a mode, ``F(q) = 0``: chosen feet on given points, optionally one
foot anywhere on a bar (its coparameter a free variable), by damped Gauss-Newton on
pinocchio frame Jacobians with joint limits. The result must also keep the base height
and tilt within bounds; a failure is reported with its reason (the TO then has J = inf).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from rebar_planner.core.geometry import stance_yaw
from rebar_planner.core.params_doc import param
from rebar_planner.core.params_file import load_parameters, parameters_from_mapping
from rebar_planner.core.robot import RobotModel


@dataclass(frozen=True)
class ProjectionParameters:
    """Gauss-Newton settings, sampling spread and the base bounds a projection must meet."""

    max_iterations: int = param(60, "Gauss-Newton iterations of a contact projection", low=1)
    damping: float = param(1e-4, "Levenberg-Marquardt term added to J^T J", low=0.0)
    max_step: float = param(0.2, "largest tangent step per iteration, m or rad", low=0.0)
    tolerance_m: float = param(1e-7, "largest foot residual accepted, m", low=0.0)
    sample_base_xy_std_m: float = param(0.02, "sampled base xy spread, m", low=0.0)
    sample_base_height_std_m: float = param(0.01, "sampled base height spread, m", low=0.0)
    sample_base_angle_std_rad: float = param(0.03, "sampled base angle spread, rad", low=0.0)
    sample_joint_std_rad: float = param(0.05, "sampled joint spread, rad", low=0.0)
    min_base_height_m: float = param(0.18, "least base height above the mean foot contact height, m", low=0.0)
    max_base_height_m: float = param(0.40, "largest base height above the mean foot contact height, m", low=0.0)
    max_tilt_rad: float = param(0.35, "largest base roll and pitch, rad", low=0.0)
    # Metric of the least-norm steps: a base roll or pitch (rad) costs this many times a base
    # translation (m) or a joint angle (rad), so the body shifts rather than tilts to reach.
    base_tilt_weight: float = param(100.0, "step metric: a base roll/pitch costs this times a shift", low=0.0)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ProjectionParameters:
        """Build from a mapping; a key that is not a field is an error naming it."""
        return parameters_from_mapping(cls, data)

    @classmethod
    def from_yaml(cls, path: str | Path, key: str = "projection") -> ProjectionParameters:
        """Read the ``key`` group of a parameter file (config/params/to_server.yaml)."""
        return load_parameters(cls, path, key)


DEFAULT_PARAMETERS = ProjectionParameters()


@dataclass(frozen=True)
class BarConstraint:
    """One foot anywhere on a bar: its foot-frame target runs from ``start`` to ``end`` (m)."""

    leg: str
    start: np.ndarray
    end: np.ndarray
    coparameter: float  # initial guess in [0, 1]


@dataclass
class ProjectionResult:
    """Outcome of one projection; ``configuration`` is the last iterate even on failure."""

    success: bool
    configuration: np.ndarray
    coparameter: float | None
    residual_m: float
    iterations: int
    message: str


def sample_configuration(robot: RobotModel, rng: np.random.Generator, base_xyz: np.ndarray, yaw_rad: float,
                         params: ProjectionParameters = DEFAULT_PARAMETERS) -> np.ndarray:
    """A random configuration near the nominal stance with the base at ``base_xyz`` (m), yawed."""
    xyz = np.asarray(base_xyz, dtype=float) + rng.normal(0.0, [params.sample_base_xy_std_m] * 2
                                                          + [params.sample_base_height_std_m])
    roll, pitch, dyaw = rng.normal(0.0, params.sample_base_angle_std_rad, 3)
    joints = robot.nominal_joints + rng.normal(0.0, params.sample_joint_std_rad, robot.nj)
    joints = np.clip(joints, robot.lower_joint_limits, robot.upper_joint_limits)
    q = robot.configuration(xyz, yaw_rad + dyaw, joints)
    rot = pin.rpy.rpyToMatrix(roll, pitch, yaw_rad + dyaw)
    q[3:7] = pin.Quaternion(rot).coeffs()
    return q


def nominal_base_pose(robot: RobotModel, foot_targets: np.ndarray) -> tuple[np.ndarray, float]:
    """Base position (m) and yaw (rad) of the nominal stance whose feet best fit ``foot_targets`` (4, 3)."""
    feet = np.asarray(foot_targets, dtype=float)
    yaw = stance_yaw(feet)
    c, s = np.cos(yaw), np.sin(yaw)
    offsets = robot.nominal_foot_offsets.mean(axis=0)
    xy = feet[:, :2].mean(axis=0) - np.array([[c, -s], [s, c]]) @ offsets[:2]
    z = feet[:, 2].mean() + robot.nominal_base_height_m - robot.config.foot_radius_m
    return np.array([xy[0], xy[1], z]), yaw


def project_to_contacts(robot: RobotModel, q_init: np.ndarray, fixed: dict[str, np.ndarray],
                        on_bar: BarConstraint | None = None,
                        params: ProjectionParameters = DEFAULT_PARAMETERS,
                        com_xy: np.ndarray | None = None) -> ProjectionResult:
    """Project ``q_init`` so the ``fixed`` feet sit on their targets and ``on_bar``'s foot on its bar.

    Targets are foot-frame (sphere-centre) positions, m; ``com_xy`` (m), when given, also
    places the CoM over that ground point (balance over a support polygon). Damped
    Gauss-Newton in the tangent space, with joints clamped to their limits and the bar
    coparameter to [0, 1].
    """
    legs = list(robot.legs)
    fixed_ids = [legs.index(leg) for leg in fixed]
    targets = np.array([fixed[leg] for leg in fixed], dtype=float).reshape(-1, 3)
    bar_id = legs.index(on_bar.leg) if on_bar is not None else None
    chi = float(np.clip(on_bar.coparameter, 0.0, 1.0)) if on_bar is not None else 0.0
    q = np.array(q_init, dtype=float)
    nv = robot.nv
    n_var = nv + (1 if on_bar is not None else 0)
    inverse_metric = np.ones(n_var)
    inverse_metric[3:5] = 1.0 / params.base_tilt_weight  # free-flyer angular velocity about local x, y
    residual = np.inf
    for iteration in range(params.max_iterations + 1):
        r, J = _residual_and_jacobian(robot, q, fixed_ids, targets, bar_id, on_bar, chi, n_var, com_xy)
        residual = float(np.abs(r).max()) if r.size else 0.0
        if residual <= params.tolerance_m:
            return _check_bounds(robot, q, chi if on_bar is not None else None, residual, iteration, params)
        if iteration == params.max_iterations:
            break
        # Damped least-norm step in the metric W: -W^-1 J^T (J W^-1 J^T + damping I)^-1 r.
        step = -inverse_metric * (J.T @ np.linalg.solve((J * inverse_metric) @ J.T + params.damping * np.eye(len(r)),
                                                        r))
        largest = np.abs(step).max()
        if largest > params.max_step:
            step *= params.max_step / largest
        q = pin.integrate(robot.model, q, step[:nv])
        q[7:] = np.clip(q[7:], robot.lower_joint_limits, robot.upper_joint_limits)
        if on_bar is not None:
            chi = float(np.clip(chi + step[nv], 0.0, 1.0))
    return ProjectionResult(False, q, chi if on_bar is not None else None, residual, params.max_iterations,
                            f"contact projection did not converge: foot residual {residual:.3g} m after "
                            f"{params.max_iterations} iterations (target out of reach?)")


def _residual_and_jacobian(robot: RobotModel, q: np.ndarray, fixed_ids: list[int], targets: np.ndarray,
                           bar_id: int | None, on_bar: BarConstraint | None, chi: float,
                           n_var: int, com_xy: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    model, data = robot.model, robot.data
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows_r, rows_J = [], []
    for leg_id, target in zip(fixed_ids, targets, strict=True):
        frame = robot.foot_frame_ids[leg_id]
        rows_r.append(data.oMf[frame].translation - target)
        J = np.zeros((3, n_var))
        J[:, :robot.nv] = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        rows_J.append(J)
    if bar_id is not None and on_bar is not None:
        frame = robot.foot_frame_ids[bar_id]
        along = np.asarray(on_bar.end, dtype=float) - np.asarray(on_bar.start, dtype=float)
        rows_r.append(data.oMf[frame].translation - (on_bar.start + chi * along))
        J = np.zeros((3, n_var))
        J[:, :robot.nv] = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        J[:, robot.nv] = -along
        rows_J.append(J)
    if com_xy is not None:
        J = np.zeros((2, n_var))
        J[:, :robot.nv] = pin.jacobianCenterOfMass(model, data, q)[:2]
        rows_r.append(data.com[0][:2] - np.asarray(com_xy, dtype=float))
        rows_J.append(J)
    if not rows_r:
        return np.zeros(0), np.zeros((0, n_var))
    return np.concatenate(rows_r), np.vstack(rows_J)


def _check_bounds(robot: RobotModel, q: np.ndarray, chi: float | None, residual: float, iterations: int,
                  params: ProjectionParameters) -> ProjectionResult:
    feet = robot.foot_positions(q)
    height = float(q[2] - (feet[:, 2].mean() - robot.config.foot_radius_m))
    rpy = pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())
    if not params.min_base_height_m <= height <= params.max_base_height_m:
        return ProjectionResult(False, q, chi, residual, iterations,
                                f"projected base height {height:.3f} m is outside "
                                f"[{params.min_base_height_m}, {params.max_base_height_m}] m")
    tilt = float(np.abs(rpy[:2]).max())
    if tilt > params.max_tilt_rad:
        return ProjectionResult(False, q, chi, residual, iterations,
                                f"projected base tilt {tilt:.3f} rad exceeds {params.max_tilt_rad} rad")
    return ProjectionResult(True, q, chi, residual, iterations, "projected")
