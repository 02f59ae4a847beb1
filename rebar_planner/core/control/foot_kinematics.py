"""Leg kinematics of the measured joints for the state estimators: where the feet are and which point stands still.

The foot frame is the sphere's centre. With ``rolling_contact`` (as in the WBC) the sphere rolls on its bar,
so the point a radius below its centre stands still in stance, not the centre; otherwise the centre does.
Both estimators (core/control/estimator.py, core/control/ekf.py) take stance kinematics from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rebar_planner.core.robot import RobotModel

_SKEW_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # [z]x: z cross (.)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class FootKinematics:
    """The feet at one instant, leg order, world-aligned axes, the base at the origin."""

    offsets_m: np.ndarray  # (4, 3) foot centres minus the base position, world axes
    centre_jacobians: np.ndarray  # (4, 3, nv) of the foot centres, LOCAL_WORLD_ALIGNED
    contact_jacobians: np.ndarray  # (4, 3, nv) of the points that stand still in stance


def foot_kinematics(robot: RobotModel, data: pin.Data, rotation: np.ndarray, joints: np.ndarray,
                    rolling_contact: bool) -> FootKinematics:
    """Foot offsets and Jacobians for base ``rotation`` (world from base) and ``joints``, in pinocchio ``data``."""
    model = robot.model
    q = np.concatenate([np.zeros(3), pin.Quaternion(rotation).coeffs(), joints])
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rolling = robot.config.foot_radius_m * float(rolling_contact) * _SKEW_Z
    offsets, centres, contacts = [], [], []
    for fid in robot.foot_frame_ids:
        jac = pin.getFrameJacobian(model, data, fid, LWA)
        offsets.append(data.oMf[fid].translation.copy())
        centres.append(jac[:3])
        # The rolling foot's contact point stands still; J[:3, 0:3] = R maps the base's own velocity.
        contacts.append(jac[:3] + rolling @ jac[3:])
    return FootKinematics(np.array(offsets), np.array(centres), np.array(contacts))


def stance_base_velocities(kinematics: FootKinematics, v: np.ndarray) -> np.ndarray:
    """(4, 3) per foot, the base velocity (world) that keeps its still point still, given pinocchio ``v``
    (base linear part ignored: base angular velocity in the base frame, then joint velocities)."""
    relative = np.asarray(v, dtype=float).copy()
    relative[0:3] = 0.0
    return -(kinematics.contact_jacobians @ relative)
