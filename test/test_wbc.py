"""Whole-body QP: its torques and forces satisfy the full dynamics, limits hold, the swing foot is tracked; the
strict hierarchy keeps each level optimal whatever the levels below ask, the weighted QP trades them off."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import proxsuite
import pytest

from rebar_planner.core.control.reference import (
    Reference,
)
from rebar_planner.core.control.wbc import CONTACTS_INFEASIBLE, HIERARCHIES, WbcParameters, WholeBodyController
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


@pytest.mark.parametrize("hierarchy", HIERARCHIES)
def test_standing_solution_satisfies_dynamics_friction_and_limits(setup, hierarchy):
    robot, _, stand = setup
    wbc = WholeBodyController(robot, WbcParameters(hierarchy=hierarchy))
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


@pytest.mark.parametrize("hierarchy", HIERARCHIES)
def test_torque_limits_hold_when_the_tasks_ask_for_more(setup, hierarchy):
    robot, _, stand = setup
    wbc = WholeBodyController(robot, WbcParameters(hierarchy=hierarchy, kp_base_position=1e5, kd_base_position=1e3,
                                                   max_normal_force_n=5000.0))
    q, v = _configuration(stand, 0.3)
    q[2] -= 0.08  # far below the reference: the base task wants a violent push
    solution = wbc.solve(q, v, stand.sample(0.3), stand.sample(0.3).contact_forces)
    tau = solution.command.effort
    assert np.all(np.abs(tau) <= robot.effort_limits + 1e-9)
    assert np.isclose(np.abs(tau), robot.effort_limits, rtol=1e-3).any()  # some joint is at its limit


@pytest.mark.parametrize("hierarchy", HIERARCHIES)
def test_swing_foot_follows_its_reference_and_carries_no_force(setup, hierarchy):
    robot, crawl, _ = setup
    p = WbcParameters(hierarchy=hierarchy)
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
    # Level 2's heaviest task; only small trade-offs against the base task (weighted: and the force task).
    assert np.linalg.norm(achieved - desired) < 0.05 * np.linalg.norm(desired)
    # The stance feet do not accelerate.
    for leg in np.flatnonzero(ref.contact):
        fid = robot.foot_frame_ids[leg]
        acc = pin.getFrameClassicalAcceleration(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        vel = pin.getFrameVelocity(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        pull = wbc.p.kp_stance * (ref.foot_positions[leg] - data.oMf[fid].translation) - wbc.p.kd_stance * vel
        # Level 1 (weighted: up to a slack weighted 1e4 over the swing task, nearly hard).
        np.testing.assert_allclose(acc, pull, atol=0.02 * np.linalg.norm(desired) / np.sqrt(p.weight_contact_slack))
    assert solution.command.kp[3 * swing] == p.joint_kp_swing


@pytest.mark.parametrize("hierarchy", HIERARCHIES)
def test_pd_targets_integrate_the_qp_accelerations(setup, hierarchy):
    robot, _, stand = setup
    wbc = WholeBodyController(robot, WbcParameters(hierarchy=hierarchy))
    q, v = _configuration(stand, 0.3)
    v[6:] = 0.1
    solution = wbc.solve(q, v, stand.sample(0.3), stand.sample(0.3).contact_forces)
    dt = wbc.p.control_period_s
    qdd = solution.joint_accelerations[6:]
    np.testing.assert_allclose(solution.command.velocity, v[6:] + qdd * dt)
    np.testing.assert_allclose(solution.command.position, q[7:] + v[6:] * dt + 0.5 * qdd * dt * dt)


# ------------------------------------------------------------------ strict priorities (issue #14)

def _qp(h, g, a, b, c, lower, upper) -> np.ndarray:
    """A tightly solved proxsuite QP, the reference the hierarchy is checked against."""
    result = proxsuite.proxqp.dense.solve(h, g, a, b, c, lower, upper, eps_abs=1e-9, max_iter=10000, verbose=False)
    assert result.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return np.asarray(result.x)


def _x(solution) -> np.ndarray:
    return np.concatenate([solution.joint_accelerations, solution.contact_forces.ravel()])


def _level2_optimum(h) -> float:
    """The least level-2 residual within level 1 (dynamics, contacts, friction, torque limits), levels 3 ignored."""
    a2, b2 = h.tasks[0]
    x = _qp(a2.T @ a2, -a2.T @ b2, h.equality_matrix, h.equality_target, h.inequality_matrix, h.lower, h.upper)
    return float(np.linalg.norm(a2 @ x - b2))


def _swing_state(crawl):
    """Mid-swing on the crawl, the swing foot 5 cm off its arc, and a posture that wants the swing leg 0.8 rad away."""
    t = next(t for t in np.arange(0.0, crawl.duration_s, 0.01) if not crawl.contact_at(t).all()) + 0.2
    ref = crawl.sample(t)
    swing = int(np.flatnonzero(~ref.contact)[0])
    q, v = _configuration(crawl, t)
    q[7 + 3 * swing:10 + 3 * swing] += 0.05
    conflicting = replace(ref, joint_positions=ref.joint_positions.copy())
    conflicting.joint_positions[3 * swing:3 * swing + 3] -= 0.8
    return q, v, ref, conflicting


def test_strict_swing_and_base_tasks_ignore_a_conflicting_posture(setup):
    robot, crawl, _ = setup
    q, v, ref, conflicting = _swing_state(crawl)
    residuals = {}
    for hierarchy in HIERARCHIES:
        for weight in (1e-3, 10.0):
            params = WbcParameters(hierarchy=hierarchy, weight_posture=weight, kp_posture=400.0)
            wbc = WholeBodyController(robot, params)
            solution = wbc.solve(q, v, conflicting, ref.contact_forces)
            assert solution.status == "PROXQP_SOLVED"
            h = wbc.problem(q, v, conflicting, ref.contact_forces, ref.contact).hierarchy
            a2, b2 = h.tasks[0]
            residuals[hierarchy, weight] = float(np.linalg.norm(a2 @ _x(solution) - b2))
    optimum = _level2_optimum(h)  # level 2 alone: here every swing and base row is met
    assert optimum < 1e-6
    # Strict: level 2 at its own optimum, however hard the posture pulls.
    assert residuals["strict", 1e-3] < 1e-6 and residuals["strict", 10.0] < 1e-6
    # Weighted: the posture is traded against the swing foot and the base, more as it weighs more.
    assert residuals["weighted", 1e-3] > 0.1
    assert residuals["weighted", 10.0] > 100.0 * residuals["weighted", 1e-3]


def test_strict_level_2_stays_at_its_optimum_when_torque_limits_bind(setup):
    robot, _, stand = setup
    q, v = _configuration(stand, 0.3)
    q[2] -= 0.08  # far below the reference: the base task asks for more than the joints can give
    ref = stand.sample(0.3)
    contact = ref.contact
    residuals = {}
    for hierarchy in HIERARCHIES:
        wbc = WholeBodyController(robot, WbcParameters(hierarchy=hierarchy, kp_base_position=1e5,
                                                       kd_base_position=1e3, max_normal_force_n=5000.0,
                                                       weight_posture=10.0))
        solution = wbc.solve(q, v, ref, ref.contact_forces)
        h = wbc.problem(q, v, ref, ref.contact_forces, contact).hierarchy
        a2, b2 = h.tasks[0]
        x = _x(solution)
        residuals[hierarchy] = float(np.linalg.norm(a2 @ x - b2))
        if hierarchy == "strict":
            assert solution.status == "PROXQP_SOLVED" and 2 in solution.qp_levels  # the inequalities bind
            cx = h.inequality_matrix @ x
            assert np.all(cx >= h.lower - 1e-5) and np.all(cx <= h.upper + 1e-5)  # friction polygons, torques
            assert np.all(np.abs(solution.command.effort) <= robot.effort_limits + 1e-9)
            assert np.isclose(np.abs(solution.command.effort), robot.effort_limits, rtol=1e-3).any()
            np.testing.assert_allclose(solution.contact_slack, 0.0, atol=1e-9)  # stance feet held still
    optimum = _level2_optimum(h)
    assert residuals["strict"] == pytest.approx(optimum, rel=1e-6)
    assert residuals["weighted"] > optimum + 10.0  # the heavy posture took some of it


def test_strict_hierarchy_is_the_lexicographic_optimum_when_the_tasks_are_compatible(setup):
    robot, crawl, _ = setup
    q, v, ref, _ = _swing_state(crawl)
    wbc = WholeBodyController(robot)
    solution = wbc.solve(q, v, ref, ref.contact_forces)
    assert solution.status == "PROXQP_SOLVED" and solution.qp_levels == ()  # closed form: no inequality binds
    h = wbc.problem(q, v, ref, ref.contact_forces, ref.contact).hierarchy
    a2, b2 = h.tasks[0]
    # Level 3 alone, with level 1 and level 2's rows (all met) as constraints: the same x.
    expected = _qp(np.diag(h.last_hessian_diagonal), h.last_gradient, np.vstack([h.equality_matrix, a2]),
                   np.concatenate([h.equality_target, b2]), h.inequality_matrix, h.lower, h.upper)
    np.testing.assert_allclose(_x(solution), expected, rtol=1e-6, atol=1e-5)


def test_strict_takes_the_least_contact_slack_and_calls_a_large_one_infeasible(setup):
    robot, _, stand = setup
    q, v = _configuration(stand, 0.3)
    q[8::3] += 0.2  # every thigh off: the stance feet 4-6 cm from their footholds
    ref = stand.sample(0.3)
    brutal = WbcParameters(kp_stance=1e7)  # a pull back far beyond the torque limits
    solution = WholeBodyController(robot, brutal).solve(q, v, ref, ref.contact_forces)
    assert solution.status == CONTACTS_INFEASIBLE  # the controller falls back to holding the reference
    wbc = WholeBodyController(robot, replace(brutal, max_contact_slack_m_s2=np.inf))
    solution = wbc.solve(q, v, ref, ref.contact_forces)
    assert solution.status == "PROXQP_SOLVED" and solution.qp_levels[0] == 1
    h = wbc.problem(q, v, ref, ref.contact_forces, ref.contact).hierarchy
    rows = h.slack_rows
    # Level 1 alone: the least violation of the stance rows with the dynamics, friction and torque limits hard.
    e_s, b_s = h.equality_matrix[rows], h.equality_target[rows]
    x = _qp(e_s.T @ e_s, -e_s.T @ b_s, h.equality_matrix[~rows], h.equality_target[~rows], h.inequality_matrix,
            h.lower, h.upper)
    least = e_s @ x - b_s
    np.testing.assert_allclose(solution.contact_slack.ravel(), least, rtol=1e-4, atol=1e-3 * np.abs(least).max())
    assert np.abs(least).max() > brutal.max_contact_slack_m_s2


def test_unknown_hierarchy_is_refused():
    with pytest.raises(ValueError, match="hierarchy"):
        WbcParameters(hierarchy="soft")
