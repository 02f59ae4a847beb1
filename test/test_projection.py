"""Contact projection onto a mode: feet on their bar points, limits kept, failures reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.grid import load_grid
from rebar_planner.core.projection import (
    BarConstraint,
    ProjectionParameters,
    nominal_base_pose,
    project_to_contacts,
    sample_configuration,
)
from rebar_planner.core.robot import RobotModel

GRID = Path(__file__).resolve().parents[1] / "config" / "grids" / "case1.yaml"


@pytest.fixture(scope="module")
def setup():
    robot, grid = RobotModel.from_yaml(), load_grid(GRID)
    # Upper-layer bars along y at x = 0.15 i have ids 11 + i; chi = y / 1.5.
    points = {"FL": (15, 0.877), "FR": (15, 0.623), "RL": (12, 0.877), "RR": (12, 0.623)}
    targets = {leg: robot.foot_target_above_bar(grid.point_on_bar(bar, y / 1.5), grid.bar(bar).diameter_m)
               for leg, (bar, y) in points.items()}
    return robot, grid, targets


def test_projects_a_sample_onto_four_footholds(setup):
    robot, _, targets = setup
    feet = np.array([targets[leg] for leg in robot.legs])
    base, yaw = nominal_base_pose(robot, feet)
    for seed in range(5):
        q0 = sample_configuration(robot, np.random.default_rng(seed), base, yaw)
        result = project_to_contacts(robot, q0, targets)
        assert result.success, result.message
        assert np.abs(robot.foot_positions(result.configuration) - feet).max() <= 1e-7
        joints = result.configuration[7:]
        assert np.all(joints >= robot.lower_joint_limits - 1e-12)
        assert np.all(joints <= robot.upper_joint_limits + 1e-12)


def test_free_foot_lands_somewhere_on_its_bar(setup):
    robot, grid, targets = setup
    bar = grid.bar(16)
    on_bar = BarConstraint("FL", robot.foot_target_above_bar(bar.start, bar.diameter_m),
                           robot.foot_target_above_bar(bar.end, bar.diameter_m), coparameter=0.3)
    fixed = {leg: targets[leg] for leg in ("FR", "RL", "RR")}
    feet = np.array([targets[leg] for leg in robot.legs])
    base, yaw = nominal_base_pose(robot, feet)
    result = project_to_contacts(robot, sample_configuration(robot, np.random.default_rng(0), base, yaw), fixed,
                                 on_bar)
    assert result.success, result.message
    assert 0.0 <= result.coparameter <= 1.0
    foot = robot.foot_positions(result.configuration)[0]
    expected = robot.foot_target_above_bar(bar.point_at(result.coparameter), bar.diameter_m)
    assert np.linalg.norm(foot - expected) <= 1e-7


def test_out_of_reach_target_fails_with_reason(setup):
    robot, _, targets = setup
    far = dict(targets)
    far["FL"] = targets["FL"] + np.array([0.6, 0.0, 0.0])  # 0.6 m beyond the leg's reach
    feet = np.array([targets[leg] for leg in robot.legs])
    base, yaw = nominal_base_pose(robot, feet)
    params = ProjectionParameters(max_iterations=40)
    result = project_to_contacts(robot, sample_configuration(robot, np.random.default_rng(0), base, yaw), far,
                                 None, params)
    assert not result.success
    assert "did not converge" in result.message or "outside" in result.message or "tilt" in result.message
    assert result.iterations <= params.max_iterations


def test_base_height_bound_is_enforced(setup):
    robot, _, targets = setup
    feet = np.array([targets[leg] for leg in robot.legs])
    base, yaw = nominal_base_pose(robot, feet)
    params = ProjectionParameters(min_base_height_m=0.35)  # above what the stance reaches
    result = project_to_contacts(robot, sample_configuration(robot, np.random.default_rng(0), base, yaw), targets,
                                 None, params)
    assert not result.success and "base height" in result.message


def test_parameters_from_ros_yaml(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    projection:\n      max_iterations: 7\n")
    assert ProjectionParameters.from_yaml(path).max_iterations == 7
    path.write_text("/**:\n  ros__parameters:\n    projection:\n      bogus: 1\n")
    with pytest.raises(ValueError, match="bogus"):
        ProjectionParameters.from_yaml(path)
