"""State estimation from joint encoders, the IMU and a motion-capture pose (paper section VI-D).

A complementary filter: the IMU's orientation is blended toward the motion-capture
orientation, the gyro gives the angular velocity; the base velocity is predicted from the
IMU's acceleration and corrected toward leg kinematics (stance feet do not move) and toward
the motion-capture position's derivative; the position is predicted from that velocity and
corrected toward the motion-capture position. The output is a pinocchio (q, v).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim.simulator import SensorReading

GRAVITY = np.array([0.0, 0.0, -9.81])
_SKEW_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class EstimatorParameters:
    """Blend gains (per update, in [0, 1]) of the complementary filter."""

    mocap_orientation_gain: float = 0.05
    mocap_position_gain: float = 0.2
    kinematic_velocity_gain: float = 0.3
    mocap_velocity_gain: float = 0.05
    max_dt_s: float = 0.05  # a longer gap resets the filter to the motion-capture state
    rolling_contact: bool = False  # as in the WBC: which foot point stands still


def _quat_matrix(xyzw: np.ndarray) -> np.ndarray:
    return pin.Quaternion(float(xyzw[3]), float(xyzw[0]), float(xyzw[1]), float(xyzw[2])).normalized().matrix()


class StateEstimator:
    """Fuses one SensorReading at a time into the base state."""

    def __init__(self, robot: RobotModel, params: EstimatorParameters | None = None) -> None:
        self.robot = robot
        self.p = params or EstimatorParameters()
        self.data = robot.model.createData()
        self.time_s: float | None = None
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self.velocity = np.zeros(3)  # world
        self.angular_velocity = np.zeros(3)  # base frame
        self.joints = robot.nominal_joints.copy()
        self.joint_velocities = np.zeros(robot.nj)
        self._last_mocap: np.ndarray | None = None

    def reset(self) -> None:
        self.time_s = None

    def update(self, reading: SensorReading, stance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fuse ``reading`` given which feet are planned in stance; returns pinocchio (q, v)."""
        for name in ("joint_positions", "joint_velocities", "imu_orientation", "imu_angular_velocity",
                     "imu_linear_acceleration", "base_position", "base_orientation"):
            if not np.all(np.isfinite(getattr(reading, name))):
                raise ValueError(f"sensor reading {name} is not finite: {getattr(reading, name)}")
        p = self.p
        self.joints = np.asarray(reading.joint_positions, dtype=float).copy()
        self.joint_velocities = np.asarray(reading.joint_velocities, dtype=float).copy()
        self.angular_velocity = np.asarray(reading.imu_angular_velocity, dtype=float).copy()
        mocap_rotation = _quat_matrix(reading.base_orientation)
        imu_rotation = _quat_matrix(reading.imu_orientation)
        mocap_position = np.asarray(reading.base_position, dtype=float)
        dt = None if self.time_s is None else reading.time_s - self.time_s
        if dt is None or dt <= 0.0 or dt > p.max_dt_s:
            self.position = mocap_position.copy()
            self.rotation = mocap_rotation
            self.velocity = np.asarray(reading.base_linear_velocity, dtype=float).copy()
        else:
            self.rotation = imu_rotation @ pin.exp3(p.mocap_orientation_gain
                                                    * pin.log3(imu_rotation.T @ mocap_rotation))
            accel_world = self.rotation @ np.asarray(reading.imu_linear_acceleration, dtype=float) + GRAVITY
            predicted_v = self.velocity + accel_world * dt
            kinematic_v = self._kinematic_velocity(stance)
            if kinematic_v is not None:
                predicted_v += p.kinematic_velocity_gain * (kinematic_v - predicted_v)
            mocap_v = (mocap_position - self._last_mocap) / dt
            self.velocity = predicted_v + p.mocap_velocity_gain * (mocap_v - predicted_v)
            predicted_p = self.position + self.velocity * dt
            self.position = predicted_p + p.mocap_position_gain * (mocap_position - predicted_p)
        self._last_mocap = mocap_position.copy()
        self.time_s = reading.time_s
        return self.configuration()

    def configuration(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimate as pinocchio (q, v), base twist in the base frame."""
        q = np.concatenate([self.position, pin.Quaternion(self.rotation).coeffs(), self.joints])
        v = np.concatenate([self.rotation.T @ self.velocity, self.angular_velocity, self.joint_velocities])
        return q, v

    def _kinematic_velocity(self, stance: np.ndarray) -> np.ndarray | None:
        """Base velocity (world) that keeps the stance feet still, averaged over the stance feet."""
        if not np.any(stance):
            return None
        q, v = self.configuration()
        v[0:3] = 0.0
        model, data = self.robot.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        estimates = []
        for leg, fid in enumerate(self.robot.foot_frame_ids):
            if stance[leg]:
                jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                # The rolling foot's contact point stands still; J[:3, 0:3] = R maps the base's own velocity.
                contact = jac[:3] + self.robot.config.foot_radius_m * float(self.p.rolling_contact) * _SKEW_Z @ jac[3:]
                estimates.append(-(contact @ v))
        return np.mean(estimates, axis=0)
