"""to_server over DDS: two servers side by side, a solved transition, bad requests answered."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOMAIN_ID = 123  # this suite's own ROS_DOMAIN_ID range is 120-129


@pytest.fixture
def servers(tmp_path):
    from rebar_planner.harness import Harness

    with Harness(log_dir=tmp_path / "logs") as h:
        # The harness leases ids below 101; these tests keep to their own range.
        h.domain_id = DOMAIN_ID
        h.env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
        h.env["PYTHONPATH"] = str(REPO)
        for name in ("to_a", "to_b"):
            h.start_command([sys.executable, "-m", "rebar_planner.nodes.to_server", "--ros-args",
                             "--params-file", str(REPO / "config" / "params" / "to_server.yaml"),
                             "-r", f"__node:={name}", "-p", f"service_name:=/{name}/solve_transition"],
                            name=name, ready_service=f"/{name}/solve_transition", timeout_s=120.0)
        yield h


def publish_grid(h, grid):
    from rebar_msgs_py.msg import RebarGrid

    from rebar_planner.nodes.conversions import grid_to_msg
    from rebar_planner.nodes.qos import LATCHED

    publisher = h.node.create_publisher(RebarGrid, "/rebar_grid", LATCHED)
    publisher.publish(grid_to_msg(grid))
    return publisher


def request_for(grid, source, destination):
    from rebar_msgs_py.srv import SolveTransition

    from rebar_planner.nodes.conversions import mode_to_msg

    return SolveTransition.Request(grid_fingerprint=grid.fingerprint(), source=mode_to_msg(source, grid),
                                   destination=mode_to_msg(destination, grid), solver="ipopt", seed=0)


@pytest.mark.slow
def test_two_servers_solve_and_reject_bad_requests(servers):
    from rebar_msgs_py.srv import SolveTransition

    from rebar_planner.core.grid import load_grid
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.to.example_lead import straight_lead
    from rebar_planner.nodes.conversions import trajectory_from_msg

    h = servers
    robot = RobotModel.from_yaml()
    grid = load_grid(REPO / "config" / "grids" / "case1.yaml")
    publisher = publish_grid(h, grid)
    source, destination = straight_lead(robot, grid, 1).modes[:2]

    def call(name, request):
        deadline_s = 120.0
        for _ in range(50):  # the latched grid may reach the server a moment after it serves
            response = h.call(SolveTransition, f"/{name}/solve_transition", request, timeout_s=deadline_s)
            if "no grid received" not in response.message:
                return response
            h.spin_once(0.1)
        return response

    ok = call("to_a", request_for(grid, source, destination))
    assert ok.success and ok.status == SolveTransition.Response.OK, ok.message
    assert math.isfinite(ok.cost) and ok.iterations > 0 and ok.solve_time > 0.0
    assert ok.landing.leg == "RL" and ok.landing.bar_id == destination.family.bar_of("RL")
    assert 0.0 <= ok.landing_coparameter <= 1.0
    assert len(ok.final_state) == robot.nq + 6
    assert trajectory_from_msg(ok.segment).knots == 51

    chained = request_for(grid, source, destination)
    chained.initial_state = list(ok.final_state)[:-3]  # wrong length
    bad = {"initial state": chained}
    nan = request_for(grid, source, destination)
    nan.source.stance[0].coparameter = float("nan")
    bad["coparameter"] = nan
    unknown = request_for(grid, source, destination)
    unknown.destination.stance[2].bar_id = 9999
    bad["unknown bar id 9999"] = unknown
    mismatch = request_for(grid, source, destination)
    mismatch.grid_fingerprint = "not-this-grid"
    bad["fingerprint mismatch"] = mismatch
    bad["inconsistent modes"] = request_for(grid, source, source)
    for expected, request in bad.items():
        response = call("to_b", request)
        assert not response.success and response.status == SolveTransition.Response.INVALID_REQUEST
        assert expected in response.message, response.message
        assert math.isinf(response.cost)
    assert all(p.alive() for p in h.processes)
    h.node.destroy_publisher(publisher)


@pytest.mark.slow
def test_a_busy_server_answers_busy_at_once_and_then_solves(servers):
    """Issue #21: while one transition is solved, every other request is answered BUSY, none queued or lost."""
    from rebar_msgs_py.srv import SolveTransition

    from rebar_planner.core.grid import load_grid
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.status import TransitionStatus
    from rebar_planner.core.to.example_lead import straight_lead
    from test.support.burst import BurstClient
    from test.support.diagnostics import DiagnosticsWatch

    h = servers
    robot = RobotModel.from_yaml()
    grid = load_grid(REPO / "config" / "grids" / "case1.yaml")
    publisher = publish_grid(h, grid)
    source, destination = straight_lead(robot, grid, 1).modes[:2]
    request = request_for(grid, source, destination)
    deadline = time.monotonic() + 60.0
    while _grid_missing(h, request) and time.monotonic() < deadline:  # the latched grid may come a moment later
        h.spin_once(0.1)
    watch = DiagnosticsWatch(h)
    with BurstClient(h.domain_id, SolveTransition, "/to_a/solve_transition", clients=2, threads=2) as burst:
        burst.wait_ready()
        result = burst.burst(31, lambda i: request, timeout_s=120.0)
    statuses = [TransitionStatus(s) for s in result.statuses]
    assert result.answered_fraction == 1.0, result.by_status()
    assert statuses.count(TransitionStatus.OK) >= 1 and statuses.count(TransitionStatus.BUSY) >= 25, statuses
    solved_s = result.latency_s(50, status=TransitionStatus.OK)
    assert result.latency_s(100, status=TransitionStatus.BUSY) < solved_s  # BUSY at once, not after the solve
    # /diagnostics counts the same answers (issue #17): by status, with solve times (the grid probe above
    # was solved too).
    solves = watch.wait_for("to_a: transition solves", lambda v: int(v.get("answered", 0)) >= 32, timeout_s=10.0)
    assert int(solves["status_OK"]) == statuses.count(TransitionStatus.OK) + 1, solves
    assert int(solves["status_BUSY"]) == statuses.count(TransitionStatus.BUSY), solves
    assert float(solves["duration_p99_s"]) >= float(solves["duration_median_s"]) > 0.0, solves
    assert solves["internal_errors"] == "0" and len(solves["grid_fingerprint"]) > 0, solves
    watch.close()
    assert all(p.alive() for p in h.processes)
    h.node.destroy_publisher(publisher)


def _grid_missing(h, request) -> bool:
    from rebar_msgs_py.srv import SolveTransition

    return "no grid received" in h.call(SolveTransition, "/to_a/solve_transition", request, timeout_s=120.0).message
