"""Symbolic kinematics (adam on casadi) against pinocchio at random configurations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.symbolic import (
    SymbolicRobot,
    euler_zyx_from_quaternion,
    quaternion_from_euler_zyx,
    rotation_zyx,
    sanitised_urdf,
)

TOL = 1e-9


@pytest.fixture(scope="module")
def models():
    robot = RobotModel.from_yaml()
    return robot, SymbolicRobot(robot)


def random_state(robot: RobotModel, rng: np.random.Generator):
    p = rng.uniform(-1.0, 1.0, 3)
    e = rng.uniform([-np.pi, -1.0, -1.0], [np.pi, 1.0, 1.0])
    joints = rng.uniform(robot.lower_joint_limits, robot.upper_joint_limits)
    q = np.concatenate([p, quaternion_from_euler_zyx(e), joints])
    return p, e, joints, q


def test_sanitised_urdf_gives_every_inertial_an_origin(models):
    robot, sym = models
    text = sanitised_urdf(robot.config.urdf_path).read_text()
    import xml.etree.ElementTree as ET

    inertials = list(ET.fromstring(text).iter("inertial"))
    assert inertials and all(i.find("origin") is not None for i in inertials)
    assert abs(sym.mass_kg - robot.mass_kg) < 1e-9


def test_rotation_and_quaternion_conventions_match_scipy():
    rng = np.random.default_rng(1)
    for _ in range(10):
        e = rng.uniform([-np.pi, -1.2, -np.pi], [np.pi, 1.2, np.pi])
        expected = Rotation.from_euler("ZYX", e).as_matrix()
        assert np.abs(np.array(rotation_zyx(e)) - expected).max() < 1e-12
        assert np.allclose(euler_zyx_from_quaternion(quaternion_from_euler_zyx(e)), e, atol=1e-9)


def test_feet_and_com_match_pinocchio(models):
    robot, sym = models
    rng = np.random.default_rng(2)
    for _ in range(20):
        p, e, joints, q = random_state(robot, rng)
        assert np.abs(np.array(sym.feet(p, e, joints)) - robot.foot_positions(q)).max() <= TOL
        assert np.abs(np.array(sym.com(p, e, joints)).ravel() - robot.com(q)).max() <= TOL


def test_centroidal_momentum_matrix_matches_pinocchio(models):
    """adam's mixed base velocity [p_dot, omega] (world) = R [v, w] of pinocchio's local free-flyer."""
    robot, sym = models
    rng = np.random.default_rng(3)
    for _ in range(20):
        p, e, joints, q = random_state(robot, rng)
        A = np.array(sym.cmm(p, e, joints))
        Ag = pin.computeCentroidalMap(robot.model, robot.data, q)
        R = Rotation.from_quat(q[3:7]).as_matrix()
        T = np.eye(robot.nv)
        T[:3, :3], T[3:6, 3:6] = R, R
        assert np.abs(A @ T - Ag).max() <= TOL
        Ag_ccrba = pin.ccrba(robot.model, robot.data, q, np.zeros(robot.nv))
        assert np.abs(A @ T - Ag_ccrba).max() <= TOL


def test_base_velocity_inverts_the_momentum_map(models):
    """A_b^-1 (h - A_j v_j) (eq. 10) recovers the base velocity pinocchio's momentum came from."""
    robot, sym = models
    rng = np.random.default_rng(4)
    for _ in range(10):
        p, e, joints, q = random_state(robot, rng)
        v = rng.normal(size=robot.nv)
        h = pin.computeCentroidalMap(robot.model, robot.data, q) @ v
        p_dot, omega = sym.base_velocity(p, e, joints, h, v[6:])
        R = Rotation.from_quat(q[3:7]).as_matrix()
        assert np.abs(np.array(p_dot).ravel() - R @ v[:3]).max() <= TOL
        assert np.abs(np.array(omega).ravel() - R @ v[3:6]).max() <= TOL
