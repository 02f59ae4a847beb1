"""The quadruped's kinematic and dynamic model (paper section III-A), built on pinocchio.

The robot is configuration, not code: a YAML file names the URDF, the four foot frames,
the foot radius and the nominal joint angles. Configuration vectors follow pinocchio's
free-flyer convention ``q = [x, y, z, qx, qy, qz, qw, joints...]``.
"""

from __future__ import annotations

import site
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

_ERD_PREFIX = "example-robot-data:"


def default_robot_file() -> Path:
    """The shipped Go1 description, ``config/robot/go1.yaml``."""
    from rebar_planner.paths import config_path

    return config_path("robot", "go1.yaml")


class RobotConfigError(ValueError):
    """The robot YAML file or its URDF is invalid."""


def resolve_urdf(spec: str, relative_to: Path | None = None) -> Path:
    """Resolve ``example-robot-data:<path>`` inside the installed package, or a file path."""
    if spec.startswith(_ERD_PREFIX):
        rel = spec[len(_ERD_PREFIX):]
        roots = [Path(p) for p in (*site.getsitepackages(), site.getusersitepackages(), *sys.path) if p]
        for root in roots:
            candidate = root / "cmeel.prefix" / "share" / "example-robot-data" / rel
            if candidate.is_file():
                return candidate
        raise RobotConfigError(f"urdf: {spec!r} not found (is the PyPI package example-robot-data installed?)")
    path = Path(spec)
    if not path.is_absolute() and relative_to is not None:
        path = relative_to / path
    if not path.is_file():
        raise RobotConfigError(f"urdf: file {str(path)!r} does not exist")
    return path


@dataclass(frozen=True)
class RobotConfig:
    """What the planner needs to know about a four-footed robot."""

    name: str
    urdf_path: Path
    legs: tuple[str, ...]
    foot_frames: dict[str, str]
    hip_frames: dict[str, str]
    foot_radius_m: float
    nominal_joint_positions: tuple[float, ...]

    @classmethod
    def from_yaml(cls, path: str | Path | None = None) -> RobotConfig:
        """Read a robot file; the default is the Go1 of ``config/robot/go1.yaml``."""
        path = Path(path) if path is not None else default_robot_file()
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise RobotConfigError(f"{path}: cannot read robot file ({exc})") from None
        try:
            legs = tuple(data["legs"])
            if len(legs) != 4:
                raise RobotConfigError(f"{path}: legs: expected four legs, got {legs!r}")
            return cls(
                name=str(data["name"]),
                urdf_path=resolve_urdf(str(data["urdf"]), path.parent),
                legs=legs,
                foot_frames={leg: str(data["foot_frames"][leg]) for leg in legs},
                hip_frames={leg: str(data["hip_frames"][leg]) for leg in legs},
                foot_radius_m=float(data["foot_radius"]),
                nominal_joint_positions=tuple(float(x) for x in data["nominal_joint_positions"]),
            )
        except KeyError as exc:
            raise RobotConfigError(f"{path}: missing required key {exc}") from None


class RobotModel:
    """Pinocchio model and data of the robot with a free-flyer base, and the queries on it."""

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.model = pin.buildModelFromUrdf(str(config.urdf_path), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.legs = config.legs
        self.foot_frame_ids = [self._frame_id(config.foot_frames[leg]) for leg in self.legs]
        self.hip_frame_ids = [self._frame_id(config.hip_frames[leg]) for leg in self.legs]
        self.mass_kg = float(pin.computeTotalMass(self.model))
        self.joint_names = [self.model.names[i] for i in range(2, self.model.njoints)]
        self.nq, self.nv = self.model.nq, self.model.nv
        self.nj = self.nv - 6
        per_leg = np.asarray(config.nominal_joint_positions, dtype=float)
        if self.nj % len(per_leg) == 0 and self.nj // len(per_leg) == len(self.legs):
            self.nominal_joints = np.tile(per_leg, len(self.legs))
        elif len(per_leg) == self.nj:
            self.nominal_joints = per_leg
        else:
            raise RobotConfigError(f"nominal_joint_positions: {len(per_leg)} values do not fit {self.nj} joints")
        self.lower_joint_limits = self.model.lowerPositionLimit[7:].copy()
        self.upper_joint_limits = self.model.upperPositionLimit[7:].copy()
        self.effort_limits = self.model.effortLimit[6:].copy()
        self.velocity_limits = self.model.velocityLimit[6:].copy()
        q = self.configuration(np.zeros(3), 0.0, self.nominal_joints)
        feet = self.foot_positions(q)
        # Nominal standing height: foot spheres touch the ground plane z = 0.
        self.nominal_base_height_m = float(-feet[:, 2].mean() + config.foot_radius_m)
        self.nominal_foot_offsets = feet  # base frame: the base sits at the origin here
        self.nominal_hip_offsets = self.frame_positions(q, self.hip_frame_ids)

    @classmethod
    def from_yaml(cls, path: str | Path | None = None) -> RobotModel:
        return cls(RobotConfig.from_yaml(path))

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise RobotConfigError(f"frame {name!r} is not in {self.config.urdf_path}")
        return self.model.getFrameId(name)

    def configuration(self, base_xyz: np.ndarray, yaw_rad: float, joints: np.ndarray | None = None) -> np.ndarray:
        """Free-flyer configuration with the base at ``base_xyz`` (m), yawed by ``yaw_rad``."""
        q = pin.neutral(self.model)
        q[:3] = base_xyz
        q[3:7] = [0.0, 0.0, np.sin(0.5 * yaw_rad), np.cos(0.5 * yaw_rad)]
        q[7:] = self.nominal_joints if joints is None else joints
        return q

    def nominal_configuration(self, x: float, y: float, yaw_rad: float, ground_z: float = 0.0) -> np.ndarray:
        """Nominal stance with the base above (x, y) and the foot spheres on ``ground_z``."""
        return self.configuration(np.array([x, y, ground_z + self.nominal_base_height_m]), yaw_rad)

    def frame_positions(self, q: np.ndarray, frame_ids: list[int]) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[i].translation for i in frame_ids])

    def foot_positions(self, q: np.ndarray) -> np.ndarray:
        """World positions (4, 3) of the foot frames (sphere centres), leg order, m."""
        return self.frame_positions(q, self.foot_frame_ids)

    def foot_rotations(self, q: np.ndarray) -> np.ndarray:
        """World rotations (4, 3, 3) of the foot frames, leg order: a rigid ball foot turns with them."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[i].rotation for i in self.foot_frame_ids])

    def com(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass (m)."""
        return pin.centerOfMass(self.model, self.data, q).copy()

    def foot_target_above_bar(self, bar_point: np.ndarray, bar_diameter_m: float) -> np.ndarray:
        """Foot-frame position of a foot resting on a bar at axis point ``bar_point``, m."""
        lift_m = 0.5 * bar_diameter_m + self.config.foot_radius_m
        return np.asarray(bar_point, dtype=float) + np.array([0.0, 0.0, lift_m])
