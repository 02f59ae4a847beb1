"""State estimation without motion capture: a kinematic-inertial Kalman filter (Bloesch et al. 2013, MIT Cheetah 3).

State: base position and velocity and the four feet's positions (sphere centres), all in the world. Orientation
and angular velocity are the IMU's own. Prediction: the IMU's specific force rotated to the world, gravity
removed, moves the base; a standing foot stays where it is (its centre rolls with it under ``rolling_contact``,
as in the WBC) up to a small drift, a swinging foot may move anywhere. Measurements from forward kinematics of
the measured joints: each foot's offset from the base, and for each standing foot the base velocity that keeps
it still. A foot touching down is re-anchored to its kinematic position; so is a standing foot whose velocity or
offset is beyond a chi-square gate from the prediction (it slips), which is then not believed. The base position
is not observed: it drifts with the feet's creep and slips. The output is a pinocchio (q, v), as
core/control/estimator.py gives, and the same interface (update, reset, configuration, joints).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rebar_planner.core.control.estimator import GRAVITY, EstimatorParameters, pinocchio_state
from rebar_planner.core.control.foot_kinematics import FootKinematics, foot_kinematics, stance_base_velocities
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import SensorReading

_N_LEGS = 4
_N_STATE = 6 + 3 * _N_LEGS
_P = slice(0, 3)  # base position
_V = slice(3, 6)  # base velocity
_FEET = [slice(6 + 3 * leg, 9 + 3 * leg) for leg in range(_N_LEGS)]
_I3 = np.eye(3)
_LEGS = np.arange(_N_LEGS)


def _measurement_matrix() -> np.ndarray:
    """(24, 18) every measurement row: the four feet's offsets (foot - base), then four base velocities."""
    h = np.zeros((6 * _N_LEGS, _N_STATE))
    for leg in range(_N_LEGS):
        h[3 * leg:3 * leg + 3, _FEET[leg]] = _I3
        h[3 * leg:3 * leg + 3, _P] = -_I3
        h[3 * (_N_LEGS + leg):3 * (_N_LEGS + leg) + 3, _V] = _I3
    return h


_H = _measurement_matrix()
_READ = ("joint_positions", "joint_velocities", "imu_orientation", "imu_angular_velocity", "imu_linear_acceleration")
_START = ("base_position",)  # read at a start only: on a real robot the known start pose


@dataclass(frozen=True)
class _Legs:
    """What the legs measure at one reading, leg order, world axes."""

    offsets_m: np.ndarray  # (4, 3) foot centre - base
    offset_covariance: np.ndarray  # (4, 3, 3)
    base_velocities_m_s: np.ndarray  # (4, 3) the base velocity that keeps each foot's still point still
    velocity_covariance: np.ndarray  # (4, 3, 3)
    rolling_m_s: np.ndarray  # (4, 3) a standing foot centre's own velocity (it rolls; zero without rolling)


def _quat_matrix(xyzw: np.ndarray) -> np.ndarray:
    return pin.Quaternion(float(xyzw[3]), float(xyzw[0]), float(xyzw[1]), float(xyzw[2])).normalized().matrix()


def _check_finite(reading: SensorReading, names: tuple[str, ...]) -> None:
    for name in names:
        if not np.all(np.isfinite(getattr(reading, name))):
            raise ValueError(f"sensor reading {name} is not finite: {getattr(reading, name)}")


def _gram(jacobians: np.ndarray) -> np.ndarray:
    """(n, 3, 3) J J^T of a stack of (n, 3, k) Jacobians."""
    return jacobians @ jacobians.transpose(0, 2, 1)


def _mahalanobis2(innovations: np.ndarray, spreads: np.ndarray) -> np.ndarray:
    """(n,) squared Mahalanobis distances of (n, 3) innovations under (n, 3, 3) covariances."""
    return np.einsum("ni,ni->n", innovations, np.linalg.solve(spreads, innovations[:, :, None])[:, :, 0])


class KinematicInertialEstimator:
    """Fuses one SensorReading at a time (IMU + joint encoders, no motion capture) into the base state."""

    def __init__(self, robot: RobotModel, params: EstimatorParameters | None = None) -> None:
        self.robot = robot
        self.p = params or EstimatorParameters()
        self.data = robot.model.createData()
        self.time_s: float | None = None
        self.x = np.zeros(_N_STATE)
        self.covariance = np.eye(_N_STATE)
        self.rotation = np.eye(3)
        self.angular_velocity = np.zeros(3)  # base frame
        self.joints = robot.nominal_joints.copy()
        self.joint_velocities = np.zeros(robot.nj)
        self.slipping = np.zeros(_N_LEGS, dtype=bool)  # the latest update's standing feet judged slipping
        self._stance = np.ones(_N_LEGS, dtype=bool)  # the feet standing at the last update
        self._start_position_m: np.ndarray | None = None
        # The base acceleration's noise: the accelerometer's, and gravity tilted by the orientation's.
        tilted_gravity = np.linalg.norm(GRAVITY) * self.p.ekf_orientation_noise_rad
        self._accel_var = self.p.ekf_accelerometer_noise_m_s2 ** 2 + tilted_gravity ** 2

    @property
    def position(self) -> np.ndarray:
        return self.x[_P]

    @property
    def velocity(self) -> np.ndarray:  # world
        return self.x[_V]

    @property
    def feet(self) -> np.ndarray:
        """(4, 3) the filter's foot positions (sphere centres, world), leg order."""
        return self.x[6:].reshape(_N_LEGS, 3)

    def reset(self, start_position_m: np.ndarray | None = None) -> None:
        """Start again at the next reading, from ``start_position_m`` (the known start of a plan) or, without it,
        from that reading's base position: the sim's motion capture stands for the robot's known start pose."""
        self.time_s = None
        self._start_position_m = None if start_position_m is None else np.asarray(start_position_m, float).copy()

    def update(self, reading: SensorReading, stance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fuse ``reading`` given which feet are planned in stance; returns pinocchio (q, v)."""
        _check_finite(reading, _READ)
        stance = np.asarray(stance, dtype=bool)
        self.joints = np.asarray(reading.joint_positions, dtype=float).copy()
        self.joint_velocities = np.asarray(reading.joint_velocities, dtype=float).copy()
        self.angular_velocity = np.asarray(reading.imu_angular_velocity, dtype=float).copy()
        self.rotation = _quat_matrix(reading.imu_orientation)
        legs = self._measure(foot_kinematics(self.robot, self.data, self.rotation, self.joints,
                                             self.p.rolling_contact))
        dt = None if self.time_s is None else reading.time_s - self.time_s
        if dt == 0.0:  # the same instant again: nothing to predict, the legs' reading is already in
            return self.configuration()
        if dt is None or dt < 0.0:  # the first reading, after reset, or time went back (a new run)
            self._restart(self._start_position(reading), legs)
        elif dt > self.p.max_dt_s:  # a gap: restart from the filter's own position, at rest
            self._restart(self.position.copy(), legs)
        else:
            self._predict(reading, legs, stance, dt)
            self.slipping = self._slipping(legs, stance)
            # Touchdown, or a standing foot that slips: the foot is where the legs say, and not believed now.
            for leg in np.flatnonzero(stance & (~self._stance | self.slipping)):
                self._anchor(leg, legs)
            self._correct(legs, stance & ~self.slipping, ~self.slipping)
        self._stance = stance.copy()
        self.time_s = reading.time_s
        return self.configuration()

    def configuration(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimate as pinocchio (q, v), base twist in the base frame."""
        return pinocchio_state(self)

    # ------------------------------------------------------------------ filter steps
    def _start_position(self, reading: SensorReading) -> np.ndarray:
        """The known start: given to reset, else the reading's base position."""
        if self._start_position_m is not None:
            return self._start_position_m
        _check_finite(reading, _START)
        return np.asarray(reading.base_position, dtype=float).copy()

    def _measure(self, kinematics: FootKinematics) -> _Legs:
        """Leg offsets and stance velocities with their noise (joint encoders, gyro, IMU tilt, foot creep)."""
        p = self.p
        relative_v = np.concatenate([np.zeros(3), self.angular_velocity, self.joint_velocities])
        offsets = kinematics.offsets_m
        # An orientation error d (rad) moves an offset r by d x r: covariance s^2 [r]x [r]x^T = s^2 (|r|^2 I - r r^T).
        tilt = (np.einsum("ni,ni->n", offsets, offsets)[:, None, None] * _I3
                - offsets[:, :, None] * offsets[:, None, :])
        offset_cov = (p.ekf_joint_position_noise_rad ** 2 * _gram(kinematics.centre_jacobians[:, :, 6:])
                      + p.ekf_orientation_noise_rad ** 2 * tilt)
        contact = kinematics.contact_jacobians
        velocity_cov = (p.ekf_joint_velocity_noise_rad_s ** 2 * _gram(contact[:, :, 6:])
                        + p.ekf_gyro_noise_rad_s ** 2 * _gram(contact[:, :, 3:6])
                        + p.ekf_stance_foot_speed_m_s ** 2 * _I3)
        rolling = (kinematics.centre_jacobians - contact) @ relative_v
        return _Legs(offsets, offset_cov, stance_base_velocities(kinematics, relative_v), velocity_cov, rolling)

    def _restart(self, position_m: np.ndarray, legs: _Legs) -> None:
        """Base at ``position_m`` at rest, every foot anchored to its kinematic position."""
        p = self.p
        self.x[:] = 0.0
        self.x[_P] = position_m
        self.covariance = np.zeros((_N_STATE, _N_STATE))
        self.covariance[_P, _P] = p.ekf_initial_position_noise_m ** 2 * _I3
        self.covariance[_V, _V] = p.ekf_initial_velocity_noise_m_s ** 2 * _I3
        for leg in range(_N_LEGS):
            self._anchor(leg, legs)
        self.slipping = np.zeros(_N_LEGS, dtype=bool)

    def _predict(self, reading: SensorReading, legs: _Legs, stance: np.ndarray, dt: float) -> None:
        """IMU-driven base motion; standing feet stay (their centres roll), swinging feet diffuse widely."""
        p = self.p
        accel = self.rotation @ np.asarray(reading.imu_linear_acceleration, dtype=float) + GRAVITY
        self.x[_P] += self.velocity * dt + 0.5 * accel * dt ** 2
        self.x[_V] += accel * dt
        self.x[6:] += (legs.rolling_m_s * stance[:, None] * dt).ravel()
        cov = self.covariance  # F P F^T with F = I + dt (position <- velocity)
        cov[_P, :] += dt * cov[_V, :]
        cov[:, _P] += dt * cov[:, _V]
        drift = np.where(stance, p.ekf_stance_foot_drift_m_sqrt_s, p.ekf_swing_foot_drift_m_sqrt_s)
        q = np.concatenate([np.full(3, 0.25 * self._accel_var * dt ** 4), np.full(3, self._accel_var * dt ** 2),
                            np.repeat(drift ** 2 * dt, 3)])
        cov[np.diag_indices(_N_STATE)] += q

    def _slipping(self, legs: _Legs, stance: np.ndarray) -> np.ndarray:
        """(4,) bool: standing feet whose kinematic base velocity or offset is beyond the gate from the prediction."""
        slipping = np.zeros(_N_LEGS, dtype=bool)
        if not stance.any():
            return slipping
        cov = self.covariance
        feet = cov[6:, 6:].reshape(_N_LEGS, 3, _N_LEGS, 3)[_LEGS, :, _LEGS, :]  # (4, 3, 3) each foot's own
        with_base = cov[6:, _P].reshape(_N_LEGS, 3, 3)
        offset_spread = feet - with_base - with_base.transpose(0, 2, 1) + cov[_P, _P] + legs.offset_covariance
        distances = _mahalanobis2(
            np.concatenate([legs.base_velocities_m_s - self.velocity, legs.offsets_m - (self.feet - self.position)]),
            np.concatenate([cov[_V, _V] + legs.velocity_covariance, offset_spread]))
        return stance & ((distances[:_N_LEGS] > self.p.ekf_slip_velocity_chi2)
                         | (distances[_N_LEGS:] > self.p.ekf_slip_offset_chi2))

    def _anchor(self, leg: int, legs: _Legs) -> None:
        """Put foot ``leg`` at the base plus its kinematic offset, correlated with the base as that implies."""
        f = _FEET[leg]
        self.x[f] = self.x[_P] + legs.offsets_m[leg]
        cov = self.covariance
        cov[f, :] = cov[_P, :]
        cov[:, f] = cov[:, _P]
        cov[f, f] = cov[_P, _P] + legs.offset_covariance[leg]

    def _correct(self, legs: _Legs, stance: np.ndarray, measured: np.ndarray) -> None:
        """Kalman update on the ``measured`` feet's offsets and each ``stance`` foot's base velocity."""
        blocks = np.concatenate([measured, stance])
        if not blocks.any():
            return
        rows = np.repeat(blocks, 3)
        h = _H[rows]
        z = np.concatenate([legs.offsets_m.ravel(), legs.base_velocities_m_s.ravel()])[rows]
        noise = np.zeros((2 * _N_LEGS, 3, 2 * _N_LEGS, 3))  # block diagonal: each foot's own noise
        every = np.arange(2 * _N_LEGS)
        noise[every, :, every, :] = np.concatenate([legs.offset_covariance, legs.velocity_covariance])
        noise = noise.reshape(6 * _N_LEGS, 6 * _N_LEGS)[np.ix_(rows, rows)]
        cov = self.covariance
        ph = cov @ h.T
        gain = np.linalg.solve(h @ ph + noise, ph.T).T
        self.x += gain @ (z - h @ self.x)
        cov = cov - gain @ ph.T
        self.covariance = 0.5 * (cov + cov.T)
