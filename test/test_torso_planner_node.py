"""torso_planner node over DDS: latched /torso_path, GetPlan service, recompute on grid change."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan

from rebar_planner.core.grid import load_grid
from rebar_planner.core.torso import TorsoPlannerParameters, footprint_clearance
from rebar_planner.harness import HarnessError, find_executable
from rebar_planner.nodes.qos import LATCHED

pytestmark = pytest.mark.slow  # starts two node processes


def start_torso_planner(harness):
    """The installed executable, as ros2 run finds it; the source module until setup.sh installs it."""
    try:
        find_executable("torso_planner")
    except HarnessError:
        command = [sys.executable, "-m", "rebar_planner.nodes.torso_planner", "--ros-args", "-r",
                   "__node:=torso_planner"]
        return harness.start_command(command, "torso_planner", ready_service="/plan_torso_path")
    return harness.start("torso_planner", ready_service="/plan_torso_path")


def path_xy(msg: Path) -> np.ndarray:
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)


def pose(x: float, y: float) -> PoseStamped:
    p = PoseStamped()
    p.header.frame_id = "map"
    p.pose.position.x, p.pose.position.y = x, y
    p.pose.orientation.w = 1.0
    return p


@pytest.fixture
def planner(harness, grid_file):
    harness.start("grid_map", parameters={"grid_file": str(grid_file("case2"))}, ready_service="/grid_map/load_grid")
    start_torso_planner(harness)
    return harness


def test_publishes_a_latched_path_around_the_pillar(planner, grid_file):
    grid = load_grid(grid_file("case2"))
    msg = planner.wait_for_message(Path, "/torso_path", LATCHED, timeout_s=30.0, predicate=lambda m: len(m.poses) > 0)
    xy = path_xy(msg)
    assert msg.header.frame_id == "map"
    assert np.linalg.norm(xy[0] - grid.start.xy) < 0.05 and np.linalg.norm(xy[-1] - grid.goal.xy) < 0.05
    clearance = footprint_clearance(xy, grid.obstacles[0])
    assert np.all(clearance > TorsoPlannerParameters().body_half_width_m)


def test_get_plan_serves_any_start_and_goal(planner):
    planner.wait_for_message(Path, "/torso_path", LATCHED, timeout_s=30.0, predicate=lambda m: len(m.poses) > 0)
    request = GetPlan.Request(start=pose(0.3, 0.3), goal=pose(1.7, 0.3))
    xy = path_xy(planner.call(GetPlan, "/plan_torso_path", request).plan)
    assert len(xy) > 2 and np.linalg.norm(xy[0] - [0.3, 0.3]) < 0.05 and np.linalg.norm(xy[-1] - [1.7, 0.3]) < 0.05
    default = path_xy(planner.call(GetPlan, "/plan_torso_path", GetPlan.Request()).plan)  # zero poses: the grid's
    latched = path_xy(planner.wait_for_message(Path, "/torso_path", LATCHED, timeout_s=10.0))
    assert default.shape == latched.shape and np.allclose(default, latched)
    bad = GetPlan.Request(start=pose(float("nan"), 0.3), goal=pose(1.7, 0.3))
    assert len(planner.call(GetPlan, "/plan_torso_path", bad).plan.poses) == 0  # an error, not a crash
    assert len(planner.call(GetPlan, "/plan_torso_path", request).plan.poses) > 0  # still serving


def test_recomputes_the_path_when_the_grid_changes(planner, grid_file):
    from rebar_msgs_py.srv import LoadGrid

    first = path_xy(planner.wait_for_message(Path, "/torso_path", LATCHED, timeout_s=30.0,
                                             predicate=lambda m: len(m.poses) > 0))
    response = planner.call(LoadGrid, "/grid_map/load_grid", LoadGrid.Request(path=str(grid_file("case1"))))
    assert response.success, response.message
    grid = load_grid(grid_file("case1"))

    def straight(msg: Path) -> bool:  # case 1 has no tall obstacle: the path stays near y = 0.75
        xy = path_xy(msg)
        return len(xy) > 0 and np.max(np.abs(xy[:, 1] - grid.start.y)) < 0.2

    second = path_xy(planner.wait_for_message(Path, "/torso_path", LATCHED, timeout_s=30.0, predicate=straight))
    assert np.max(np.abs(first[:, 1] - 0.75)) > 0.3  # case 2's path detoured round the pillar
    assert second.shape != first.shape or not np.allclose(second, first)
