"""Centroidal MPC: forces hold the robot, stay in the friction pyramids, and swing feet carry none."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rebar_planner.core.control.mpc import CentroidalMpc, CentroidalState, MpcParameters
from rebar_planner.core.control.reference import (
    GRAVITY_M_S2,
    Reference,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup(crawl_references):
    robot, crawl, stand = crawl_references
    q0 = robot.configuration(np.zeros(3), 0.0)
    pin.ccrba(robot.model, robot.data, q0, np.zeros(robot.nv))
    return robot, crawl, stand, robot.data.Ig.inertia.copy()


def _state_from_reference(ref: Reference, t: float) -> CentroidalState:
    s = ref.sample(t)
    return CentroidalState(rpy=pin.rpy.matrixToRpy(s.base_rotation), com=s.com,
                           angular_velocity=s.base_angular_velocity, com_velocity=s.com_velocity)


def _check_cones(forces: np.ndarray, contact: np.ndarray, mu: float, fmin: float) -> None:
    for leg in range(4):
        f = forces[leg]
        if contact[leg]:
            assert f[2] >= fmin - 1e-4
            assert np.linalg.norm(f[:2]) <= mu * f[2] + 1e-4  # in the cone
        else:
            np.testing.assert_allclose(f, 0.0, atol=1e-9)


def test_standing_forces_carry_the_weight(setup):
    robot, _, stand, inertia = setup
    params = MpcParameters()
    mpc = CentroidalMpc(robot.mass_kg, inertia, params)
    solution = mpc.solve(_state_from_reference(stand, 0.2), stand, 0.2)
    assert solution.status == "PROXQP_SOLVED"
    assert solution.forces[:, 2].sum() == pytest.approx(robot.mass_kg * GRAVITY_M_S2, rel=0.03)
    for k in range(params.horizon_steps):
        _check_cones(solution.force_plan[k], np.ones(4, dtype=bool), params.friction, params.min_normal_force_n)
    # Started on the reference, the predicted CoM stays on it.
    np.testing.assert_allclose(solution.predicted_states[:, 3:6], np.tile(stand.sample(0.2).com, (10, 1)), atol=2e-3)


def test_swing_foot_carries_no_force_over_the_horizon(setup):
    robot, crawl, _, inertia = setup
    params = MpcParameters()
    mpc = CentroidalMpc(robot.mass_kg, inertia, params)
    swing_times = [t for t in np.arange(0.0, crawl.duration_s, 0.01) if not crawl.contact_at(t).all()]
    t0 = swing_times[0] - 0.05  # the horizon crosses a lift-off
    solution = mpc.solve(_state_from_reference(crawl, t0), crawl, t0)
    for k in range(params.horizon_steps):
        contact = crawl.contact_at(t0 + k * params.step_dt_s)
        _check_cones(solution.force_plan[k], contact, params.friction, params.min_normal_force_n)
    assert not crawl.contact_at(t0 + (params.horizon_steps - 1) * params.step_dt_s).all()


def test_perturbed_state_is_pushed_back(setup):
    robot, _, stand, inertia = setup
    mpc = CentroidalMpc(robot.mass_kg, inertia)
    state = _state_from_reference(stand, 0.2)
    state.com = state.com + np.array([0.0, 0.02, 0.0])
    solution = mpc.solve(state, stand, 0.2)
    assert solution.forces[:, 1].sum() < -1.0  # lateral force back toward the reference
    assert abs(solution.predicted_states[-1, 4] - stand.sample(0.4).com[1]) < 0.02


def test_nonfinite_state_is_an_error(setup):
    robot, _, stand, inertia = setup
    mpc = CentroidalMpc(robot.mass_kg, inertia)
    state = _state_from_reference(stand, 0.1)
    state.com = np.array([np.nan, 0.0, 0.3])
    with pytest.raises(ValueError, match="finite"):
        mpc.solve(state, stand, 0.1)
