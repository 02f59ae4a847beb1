"""contact_planner over DDS: request validation and failure reasons (no TO server needed here)."""

from __future__ import annotations

import math
import time

import pytest
from geometry_msgs.msg import Pose2D
from rebar_msgs_py.srv import PlanTraversal

from rebar_planner.pipeline import accumulate

OK, NO_EXPERIENCE, INVALID, NO_GRID = (PlanTraversal.Response.OK, PlanTraversal.Response.NO_EXPERIENCE,
                                      PlanTraversal.Response.INVALID_REQUEST, PlanTraversal.Response.NO_GRID)


@pytest.fixture
def planner(harness, grid_file, tmp_path):
    harness.start("grid_map", parameters={"grid_file": str(grid_file("case1"))}, ready_service="/grid_map/load_grid")
    harness.start("torso_planner", ready_topic="/torso_path")
    harness.start("contact_planner", parameters={"experience_db": str(tmp_path / "exp.sqlite"),
                                                 "server_discovery_timeout": 1.0},
                  ready_service="/plan", timeout_s=120.0)
    return harness


def plan(h, **fields) -> PlanTraversal.Response:
    return h.call(PlanTraversal, "/plan", PlanTraversal.Request(**fields), timeout_s=60.0)


def wait_for_grid(h) -> PlanTraversal.Response:
    deadline = time.monotonic() + 30.0
    while True:
        response = plan(h, use_grid_poses=True, use_torso_path=False)
        if response.status != NO_GRID or time.monotonic() > deadline:
            return response
        time.sleep(0.2)


def test_plan_without_experience_says_so(planner):
    response = wait_for_grid(planner)
    assert not response.success
    assert response.status == NO_EXPERIENCE, response.message
    assert "no experience yet" in response.message


@pytest.mark.parametrize("bad", [
    {"start": Pose2D(x=math.nan, y=0.7)},
    {"goal": Pose2D(x=1.0, y=math.inf)},
    {"timeout": -1.0},
    {"start": Pose2D(x=9.0, y=0.7), "goal": Pose2D(x=1.6, y=0.7)},
])
def test_bad_requests_get_invalid_request_and_the_node_survives(planner, bad):
    wait_for_grid(planner)
    fields = {"use_grid_poses": False, "start": Pose2D(x=0.4, y=0.75), "goal": Pose2D(x=1.6, y=0.75), **bad}
    response = plan(planner, **fields)
    assert response.status == INVALID, response.message
    assert wait_for_grid(planner).status == NO_EXPERIENCE  # still serving


def test_accumulation_without_to_servers_aborts_with_the_reason(planner):
    wait_for_grid(planner)
    reports: list = []
    summary = accumulate(planner, trials=2, seed=0, use_torso_path=True, on_report=reports.append, timeout_s=60.0)
    assert not summary["success"]
    assert "no SolveTransition server" in summary["message"]
    assert reports == []  # an infrastructure fault commits no trial
