"""What the robot's joints are commanded and what its sensors report: the data the controller exchanges
with the simulator (core/sim) or a real robot, kept apart from both so that neither imports the other."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class JointCommand:
    """PD + feed-forward joint command in the robot's joint order (rad, rad/s, N m, N m/rad, N m s/rad)."""

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    @classmethod
    def zero(cls, nj: int) -> JointCommand:
        z = np.zeros(nj)
        return cls(z.copy(), z.copy(), z.copy(), z.copy(), z.copy())

    def torques(self, q: np.ndarray, dq: np.ndarray, effort_limits: np.ndarray) -> np.ndarray:
        """Joint torques (N m) this command asks for at joint state (q, dq), clamped to the limits."""
        tau = self.effort + self.kp * (self.position - q) + self.kd * (self.velocity - dq)
        return np.clip(tau, -effort_limits, effort_limits)


@dataclass
class SensorReading:
    """What the robot's sensors report at one instant."""

    time_s: float
    joint_positions: np.ndarray  # rad, robot joint order
    joint_velocities: np.ndarray  # rad/s
    joint_efforts: np.ndarray  # N m, applied
    imu_orientation: np.ndarray  # quaternion x y z w, world from base
    imu_angular_velocity: np.ndarray  # rad/s, base frame
    imu_linear_acceleration: np.ndarray  # m/s^2, base frame, specific force (reads +g at rest)
    base_position: np.ndarray  # m, motion capture, world
    base_orientation: np.ndarray  # quaternion x y z w, motion capture
    base_linear_velocity: np.ndarray  # m/s, world frame (motion capture)
    base_angular_velocity: np.ndarray  # rad/s, base frame (motion capture)
