"""Symbolic kinematics of the robot for the TO (paper section III-A, eq. 1-2), in casadi.

Foot positions and orientations, the CoM and the centroidal momentum matrix ``A(q)`` come from
``adam-robotics`` on a sanitised copy of the robot's URDF. The base pose is written as a
position and ZYX Euler angles ``(yaw, pitch, roll)``; base velocities are in adam's mixed
representation ``[p_dot (world), omega (world)]``, so that ``h = A_b [p_dot; omega] + A_j v_j``.
"""

from __future__ import annotations

import importlib
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as cs
import numpy as np

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.cache import cache_dir, digest

_SANITISER_VERSION = 2  # bump when sanitised_urdf changes what it writes


def _adam_kindyn_class() -> type:
    """adam's casadi KinDynComputations, imported without its optional IK module (needs liecasadi)."""
    try:
        from adam.casadi import KinDynComputations
        return KinDynComputations
    except ModuleNotFoundError as exc:
        if exc.name != "liecasadi":
            raise
    import adam

    package = types.ModuleType("adam.casadi")
    package.__path__ = [str(Path(adam.__file__).parent / "casadi")]
    sys.modules["adam.casadi"] = package
    package.KinDynComputations = importlib.import_module("adam.casadi.computations").KinDynComputations
    return package.KinDynComputations


def sanitised_urdf(urdf_path: Path) -> Path:
    """A copy of the URDF where every ``<inertial>`` has an ``<origin>`` (adam needs one), cached."""
    text = Path(urdf_path).read_text()
    out = cache_dir("urdf") / f"{Path(urdf_path).stem}_{digest(text, _SANITISER_VERSION)}.urdf"
    if out.is_file():
        return out
    tree = ET.ElementTree(ET.fromstring(text))
    root = tree.getroot()
    for transmission in root.findall("transmission"):  # unused by adam; its parser warns on them
        root.remove(transmission)
    for inertial in tree.iter("inertial"):
        if inertial.find("origin") is None:
            inertial.insert(0, ET.Element("origin", {"xyz": "0 0 0", "rpy": "0 0 0"}))
    tmp = out.with_suffix(".tmp")
    tree.write(tmp, encoding="unicode")
    tmp.replace(out)
    return out


def rotation_zyx(euler_zyx: cs.SX) -> cs.SX:
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll) from ``[yaw, pitch, roll]`` (rad)."""
    yaw, pitch, roll = euler_zyx[0], euler_zyx[1], euler_zyx[2]
    cy, sy, cp, sp, cr, sr = cs.cos(yaw), cs.sin(yaw), cs.cos(pitch), cs.sin(pitch), cs.cos(roll), cs.sin(roll)
    return cs.vertcat(
        cs.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        cs.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        cs.horzcat(-sp, cp * sr, cp * cr),
    )


def euler_rate_matrix(euler_zyx: cs.SX) -> cs.SX:
    """E with omega_world = E(yaw, pitch) d/dt [yaw, pitch, roll]."""
    yaw, pitch = euler_zyx[0], euler_zyx[1]
    cy, sy, cp, sp = cs.cos(yaw), cs.sin(yaw), cs.cos(pitch), cs.sin(pitch)
    return cs.vertcat(
        cs.horzcat(0.0, -sy, cy * cp),
        cs.horzcat(0.0, cy, sy * cp),
        cs.horzcat(1.0, 0.0, -sp),
    )


def homogeneous(base_xyz: cs.SX, euler_zyx: cs.SX) -> cs.SX:
    """4x4 base-to-world transform, adam's base-pose convention."""
    return cs.vertcat(cs.horzcat(rotation_zyx(euler_zyx), base_xyz), cs.DM([[0.0, 0.0, 0.0, 1.0]]))


class SymbolicRobot:
    """casadi functions of ``(base_xyz, euler_zyx, joints)``: feet, their rotations, CoM, CMM; built once per
    robot."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.urdf_path = sanitised_urdf(robot.config.urdf_path)
        kindyn_class = _adam_kindyn_class()
        self.kindyn = kindyn_class(str(self.urdf_path), list(robot.joint_names))
        from adam.core.constants import Representations

        self.kindyn.set_frame_velocity_representation(Representations.MIXED_REPRESENTATION)
        self.mass_kg = float(self.kindyn.get_total_mass())
        self.nj = robot.nj
        p, e, s = cs.SX.sym("p", 3), cs.SX.sym("e", 3), cs.SX.sym("s", self.nj)
        H = homogeneous(p, e)
        placements = [self.kindyn.forward_kinematics(robot.config.foot_frames[leg], H, s) for leg in robot.legs]
        feet = cs.horzcat(*[placement[:3, 3] for placement in placements]).T
        rotations = cs.horzcat(*[placement[:3, :3] for placement in placements])  # (3, 12): leg l in columns 3l..
        com = self.kindyn.CoM_position(H, s)
        cmm = self.kindyn.centroidal_momentum_matrix(H, s)
        args, names = [p, e, s], ["base_xyz", "euler_zyx", "joints"]
        self.feet = cs.Function("feet", args, [feet], names, ["feet"], {"cse": True})
        self.foot_rotations = cs.Function("foot_rotations", args, [rotations], names, ["rotations"], {"cse": True})
        self.com = cs.Function("com", args, [com], names, ["com"], {"cse": True})
        self.cmm = cs.Function("cmm", args, [cmm], names, ["cmm"], {"cse": True})

    def base_velocity(self, base_xyz, euler_zyx, joints, momentum, joint_velocities):
        """Base velocity ``[p_dot, omega]`` (world) from ``h = A_b v_b + A_j v_j`` (paper eq. 10).

        ``A_b`` is block upper triangular (a pure base translation has no angular momentum
        about the CoM), so only its 3x3 locked inertia needs a solve.
        """
        A = self.cmm(base_xyz, euler_zyx, joints)
        rhs = momentum - A[:, 6:] @ joint_velocities
        omega = cs.solve(A[3:6, 3:6], rhs[3:6])
        p_dot = (rhs[0:3] - A[0:3, 3:6] @ omega) / A[0, 0]
        return p_dot, omega


def euler_zyx_from_quaternion(quat_xyzw: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``[yaw, pitch, roll]`` (rad) of unit quaternions ``[x, y, z, w]`` (..., 4).

    Closed form (scipy's Rotation costs about 100 us a call, and the TO converts every knot);
    pitch is clipped to [-pi/2, pi/2] at the gimbal lock.
    """
    q = np.asarray(quat_xyzw, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return np.stack([yaw, pitch, roll], axis=-1)


def quaternion_from_euler_zyx(euler_zyx: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[x, y, z, w]`` (..., 4) of ZYX Euler angles ``[yaw, pitch, roll]`` (rad):
    ``q = q_z(yaw) q_y(pitch) q_x(roll)``."""
    half = 0.5 * np.asarray(euler_zyx, dtype=float)
    c, s = np.cos(half), np.sin(half)
    cy, cp, cr, sy, sp, sr = c[..., 0], c[..., 1], c[..., 2], s[..., 0], s[..., 1], s[..., 2]
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=-1)
