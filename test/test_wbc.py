"""Whole-body QP: its torques and forces satisfy the full dynamics, limits hold, the swing foot is tracked."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.control.reference import (
    Reference,
)
from rebar_planner.core.control.wbc import WbcParameters, WholeBodyController
from rebar_planner.core.robot import RobotModel

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup(crawl_references):
    return crawl_references


def _configuration(ref: Reference, t: float) -> tuple[np.ndarray, np.ndarray]:
    s = ref.sample(t)
    q = np.concatenate([s.base_position, pin.Quaternion(s.base_rotation).coeffs(), s.joint_positions])
    v = np.concatenate([s.base_rotation.T @ s.base_linear_velocity, s.base_rotation.T @ s.base_angular_velocity,
                        s.joint_velocities])
    return q, v


def _dynamics_residual(robot: RobotModel, q, v, qdd, tau, forces) -> np.ndarray:
    data = robot.model.createData()
    mass = pin.crba(robot.model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    nle = pin.nonLinearEffects(robot.model, data, q, v)
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    generalized = np.concatenate([np.zeros(6), tau])
    for leg, fid in enumerate(robot.foot_frame_ids):
        jac = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        generalized += jac.T @ forces[leg]
    return mass @ qdd + nle - generalized


def test_standing_solution_satisfies_dynamics_friction_and_limits(setup):
    robot, _, stand = setup
    wbc = WholeBodyController(robot)
    q, v = _configuration(stand, 0.3)
    ref = stand.sample(0.3)
    solution = wbc.solve(q, v, ref, ref.contact_forces)
    assert solution.status == "PROXQP_SOLVED"
    forces = solution.contact_forces
    residual = _dynamics_residual(robot, q, v, solution.joint_accelerations, solution.command.effort, forces)
    assert np.max(np.abs(residual)) < 1e-3
    assert forces[:, 2].sum() == pytest.approx(robot.mass_kg * 9.81, rel=0.02)
    mu = wbc.p.friction
    assert np.all(np.linalg.norm(forces[:, :2], axis=1) <= mu * forces[:, 2] + 1e-5)  # in the cone
    assert np.all(np.abs(solution.command.effort) <= robot.effort_limits + 1e-9)
    # On its reference the base need not accelerate.
    assert np.linalg.norm(solution.joint_accelerations[:6]) < 0.05


def test_torque_limits_hold_when_the_tasks_ask_for_more(setup):
    robot, _, stand = setup
    wbc = WholeBodyController(robot, replace(WbcParameters(), kp_base_position=1e5, kd_base_position=1e3,
                                                 max_normal_force_n=5000.0))
    q, v = _configuration(stand, 0.3)
    q[2] -= 0.08  # far below the reference: the base task wants a violent push
    solution = wbc.solve(q, v, stand.sample(0.3), stand.sample(0.3).contact_forces)
    tau = solution.command.effort
    assert np.all(np.abs(tau) <= robot.effort_limits + 1e-9)
    assert np.isclose(np.abs(tau), robot.effort_limits, rtol=1e-3).any()  # some joint is at its limit


def test_swing_foot_follows_its_reference_and_carries_no_force(setup):
    robot, crawl, _ = setup
    p = WbcParameters()
    wbc = WholeBodyController(robot, p)
    t = next(t for t in np.arange(0.0, crawl.duration_s, 0.01) if not crawl.contact_at(t).all()) + 0.2
    ref = crawl.sample(t)
    swing = int(np.flatnonzero(~ref.contact)[0])
    q, v = _configuration(crawl, t)
    data = robot.model.createData()
    fid = robot.foot_frame_ids[swing]
    leg_joints = slice(7 + 3 * swing, 10 + 3 * swing)
    q[leg_joints] += 0.05  # displace the swing foot
    solution = wbc.solve(q, v, ref, ref.contact_forces)
    np.testing.assert_allclose(solution.contact_forces[swing], 0.0, atol=1e-6)
    pin.forwardKinematics(robot.model, data, q, v, solution.joint_accelerations)
    pin.updateFramePlacements(robot.model, data)
    achieved = pin.getFrameClassicalAcceleration(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
    velocity = pin.getFrameVelocity(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
    desired = (ref.foot_accelerations[swing] + p.kp_swing * (ref.foot_positions[swing] - data.oMf[fid].translation)
               + p.kd_swing * (ref.foot_velocities[swing] - velocity))
    # Level 2's heaviest task; only small trade-offs against the base and force tasks.
    assert np.linalg.norm(achieved - desired) < 0.05 * np.linalg.norm(desired)
    # The stance feet do not accelerate.
    for leg in np.flatnonzero(ref.contact):
        fid = robot.foot_frame_ids[leg]
        acc = pin.getFrameClassicalAcceleration(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        vel = pin.getFrameVelocity(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        pull = wbc.p.kp_stance * (ref.foot_positions[leg] - data.oMf[fid].translation) - wbc.p.kd_stance * vel
        # Level 1 up to a slack weighted 1e4 over the swing task: nearly hard.
        np.testing.assert_allclose(acc, pull, atol=0.02 * np.linalg.norm(desired) / np.sqrt(p.weight_contact_slack))
    assert solution.command.kp[3 * swing] == p.joint_kp_swing


def test_pd_targets_integrate_the_qp_accelerations(setup):
    robot, _, stand = setup
    wbc = WholeBodyController(robot)
    q, v = _configuration(stand, 0.3)
    v[6:] = 0.1
    solution = wbc.solve(q, v, stand.sample(0.3), stand.sample(0.3).contact_forces)
    dt = wbc.p.control_period_s
    qdd = solution.joint_accelerations[6:]
    np.testing.assert_allclose(solution.command.velocity, v[6:] + qdd * dt)
    np.testing.assert_allclose(solution.command.position, q[7:] + v[6:] * dt + 0.5 * qdd * dt * dt)
