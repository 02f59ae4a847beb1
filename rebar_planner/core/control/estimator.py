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

from rebar_planner.core.control.foot_kinematics import foot_kinematics, stance_base_velocities
from rebar_planner.core.params_doc import param
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import SensorReading

GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class EstimatorParameters:
    """Which estimator runs, the complementary filter's blend gains (per update, in [0, 1]) and the
    kinematic-inertial filter's noise levels (core/control/ekf.py)."""

    # True: this complementary filter on the motion-capture pose (the paper's robot); False: the kinematic-inertial
    # Kalman filter of core/control/ekf.py, which reads the motion-capture pose only for its start.
    use_motion_capture: bool = param(
        True, "true: complementary filter on motion capture; false: the kinematic-inertial EKF")
    mocap_orientation_gain: float = param(0.05, "blend gain of the motion-capture orientation, per update",
                                          low=0.0, high=1.0)
    mocap_position_gain: float = param(0.2, "blend gain of the motion-capture position, per update", low=0.0, high=1.0)
    kinematic_velocity_gain: float = param(0.3, "blend gain of the leg-kinematics velocity, per update",
                                           low=0.0, high=1.0)
    mocap_velocity_gain: float = param(0.05, "blend gain of the motion-capture velocity, per update", low=0.0, high=1.0)
    # a longer gap resets the filter (to the motion-capture state; the EKF to its own)
    max_dt_s: float = param(0.05, "a longer gap between readings resets the filter, s", low=0.0)
    rolling_contact: bool = param(False, "as the WBC's: which foot point stands still")
    # Kinematic-inertial filter: sensor standard deviations per reading, the realistic profile's datasheet
    # levels (config/profiles/realistic/sim.yaml noise_*), and how far the feet move.
    ekf_accelerometer_noise_m_s2: float = param(0.1, "EKF accelerometer noise std, m/s^2", low=0.0)
    # noise_orientation_rad: tilts gravity and the leg offsets
    ekf_orientation_noise_rad: float = param(0.005, "EKF orientation noise std, rad", low=0.0)
    ekf_gyro_noise_rad_s: float = param(0.01, "EKF gyro noise std, rad/s", low=0.0)
    ekf_joint_position_noise_rad: float = param(0.001, "EKF joint position noise std, rad", low=0.0)
    ekf_joint_velocity_noise_rad_s: float = param(0.05, "EKF joint velocity noise std, rad/s", low=0.0)
    # A standing foot's still point creeps (a random walk: the soft contact under load); its larger moves (rolling
    # off, sliding, bouncing) are the slip gates' below.
    ekf_stance_foot_drift_m_sqrt_s: float = param(0.002, "EKF random walk of a standing foot, m/sqrt(s)", low=0.0)
    # The stance velocity's model error: on the realistic profile's case1 plans the still points of planned stance
    # feet move at 30-45 mm/s (std per axis) even without sensor noise.
    ekf_stance_foot_speed_m_s: float = param(0.05, "EKF model error of a standing foot's velocity, m/s", low=0.0)
    # a swinging foot moves freely: its state follows the kinematics
    ekf_swing_foot_drift_m_sqrt_s: float = param(10.0, "EKF random walk of a swinging foot, m/sqrt(s)", low=0.0)
    # A standing foot whose kinematic base velocity, or whose offset from the base, is this far (squared Mahalanobis
    # distance, 3 degrees of freedom: 16.3 rejects 0.1 % of good readings) from the prediction slips: it is
    # re-anchored, not believed.
    ekf_slip_velocity_chi2: float = param(16.3, "EKF slip gate on a standing foot's kinematic velocity (chi^2, 3 dof)",
                                          low=0.0)
    ekf_slip_offset_chi2: float = param(16.3, "EKF slip gate on a standing foot's offset (chi^2, 3 dof)", low=0.0)
    # the start pose's uncertainty (noise_mocap_position_m)
    ekf_initial_position_noise_m: float = param(0.001, "EKF start position std, m", low=0.0)
    ekf_initial_velocity_noise_m_s: float = param(0.05, "EKF start velocity std, m/s", low=0.0)


def _quat_matrix(xyzw: np.ndarray) -> np.ndarray:
    return pin.Quaternion(float(xyzw[3]), float(xyzw[0]), float(xyzw[1]), float(xyzw[2])).normalized().matrix()


def pinocchio_state(estimate) -> tuple[np.ndarray, np.ndarray]:
    """An estimator's base position, rotation, world velocity, angular velocity and joints as pinocchio (q, v)."""
    q = np.concatenate([estimate.position, pin.Quaternion(estimate.rotation).coeffs(), estimate.joints])
    v = np.concatenate([estimate.rotation.T @ estimate.velocity, estimate.angular_velocity,
                        estimate.joint_velocities])
    return q, v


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
        return pinocchio_state(self)

    def _kinematic_velocity(self, stance: np.ndarray) -> np.ndarray | None:
        """Base velocity (world) that keeps the stance feet still, averaged over the stance feet."""
        if not np.any(stance):
            return None
        _, v = self.configuration()
        kinematics = foot_kinematics(self.robot, self.data, self.rotation, self.joints, self.p.rolling_contact)
        return stance_base_velocities(kinematics, v)[np.asarray(stance, dtype=bool)].mean(axis=0)
