"""contact_planner over DDS: request validation and failure reasons (no TO server needed here)."""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Pose2D
from rebar_msgs_py.msg import Foothold as FootholdMsg
from rebar_msgs_py.srv import PlanTraversal

from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore
from rebar_planner.core.modes import Mode, ModeFamily
from rebar_planner.pipeline import StackOptions, accumulate, start_planning_stack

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


@pytest.mark.parametrize("bad, named", [
    ({"start": Pose2D(x=math.nan, y=0.7)}, "start.x = nan"),
    ({"goal": Pose2D(x=1.0, y=math.inf)}, "goal.y = inf"),
    ({"timeout": -1.0}, "timeout = -1.0 (negative)"),
    ({"start": Pose2D(x=9.0, y=0.7), "goal": Pose2D(x=1.6, y=0.7)}, "start (9.0, 0.7) is off the mat"),
])
def test_bad_requests_get_invalid_request_naming_the_field_and_the_node_survives(planner, bad, named):
    wait_for_grid(planner)
    fields = {"use_grid_poses": False, "start": Pose2D(x=0.4, y=0.75), "goal": Pose2D(x=1.6, y=0.75), **bad}
    response = plan(planner, **fields)
    assert response.status == INVALID, response.message
    assert named in response.message, response.message
    assert wait_for_grid(planner).status == NO_EXPERIENCE  # still serving


def test_accumulation_without_to_servers_aborts_with_the_reason(planner):
    wait_for_grid(planner)
    reports: list = []
    summary = accumulate(planner, trials=2, seed=0, use_torso_path=True, on_report=reports.append, timeout_s=60.0)
    assert not summary["success"]
    assert "no SolveTransition server" in summary["message"]
    assert reports == []  # an infrastructure fault commits no trial


# ----------------------------------------------------------------------------- re-planning from the robot's stance
SLIP_M = {"FL": 0.04, "FR": 0.04, "RL": -0.04, "RR": -0.04}  # along each foot's bar, clear of the crossings
NEAR_GOAL = Pose2D(x=0.6, y=0.75)  # 15 cm ahead of case 1's start: a two-transition plan keeps the test short
FOOT_AT_FOOTHOLD_M = 0.001  # a planned foot stands this close to its requested foothold


def slipped_start_footholds(robot, grid, shift_m: dict[str, float] = SLIP_M) -> list[FootholdMsg]:
    """The grid start's footholds (its nominal stance on the nearest bars) moved ``shift_m[leg]`` along each bar."""
    feet = robot.foot_positions(robot.nominal_configuration(grid.start.x, grid.start.y, grid.start.yaw))
    footholds = []
    for leg, foot in zip(robot.legs, feet, strict=True):
        nearest = grid.nearest_bar_point(np.array([foot[0], foot[1], 0.0]))
        chi = nearest.coparameter + shift_m[leg] / grid.bar(nearest.bar_id).length_m
        footholds.append(FootholdMsg(leg=leg, bar_id=nearest.bar_id, coparameter=chi))
    return footholds


def wait_for_grid_without_planning(h) -> None:
    """Wait until the contact planner has the grid, with requests it refuses (a valid one would plan)."""
    deadline = time.monotonic() + 30.0
    while plan(h, use_grid_poses=True, timeout=-1.0).status == NO_GRID and time.monotonic() < deadline:
        time.sleep(0.2)


def first_knot_feet(robot, trajectory) -> np.ndarray:
    """Foot-sphere centres (4, 3) of a WholeBodyTrajectory message's first knot, from its configuration."""
    q = np.concatenate([np.asarray(trajectory.base_pose[:7]), np.asarray(trajectory.joint_positions[:robot.nj])])
    return robot.foot_positions(q)


def test_bad_start_footholds_get_invalid_request_naming_the_field_and_leg(planner, robot, case1_grid):
    wait_for_grid(planner)
    good = slipped_start_footholds(robot, case1_grid)
    nan = [FootholdMsg(leg=f.leg, bar_id=f.bar_id, coparameter=math.nan if f.leg == "RL" else f.coparameter)
           for f in good]
    unknown_bar = [FootholdMsg(leg=f.leg, bar_id=999 if f.leg == "FR" else f.bar_id, coparameter=f.coparameter)
                   for f in good]
    for footholds, named in ((nan, "RL"), (unknown_bar, "FR"), (good[:3], "FL, FR, RL, RR"),
                             ([*good[:3], good[0]], "FL, FR, RL, RR")):
        response = plan(planner, use_grid_poses=True, use_torso_path=False, start_footholds=footholds)
        assert response.status == INVALID, response.message
        assert response.message.startswith("start_footholds") and named in response.message, response.message
    assert wait_for_grid(planner).status == NO_EXPERIENCE  # still serving


@pytest.mark.slow
def test_plan_from_slipped_start_footholds_starts_standing_on_them(harness, grid_file, tmp_path, robot, case1_grid):
    """The robot's feet slipped 4 cm along their bars: /plan from those footholds plans a trajectory whose
    first knot stands on them; the same start gets that stored plan, another start a plan of its own; a NaN
    coparameter is refused."""
    db = tmp_path / "experience.sqlite"
    family = ModeFamily((("FL", 6), ("FR", 4), ("RR", 4)), "RL")  # /plan needs some experience of the grid
    with ExperienceStore(db) as store:
        store.record_update(ExperienceKey.of(robot.config.name, case1_grid), Mode(family, (0.9, 0.9, 0.8)),
                            Mode(family, (0.95, 0.9, 0.8)), 1.0)
    started = time.monotonic()
    start_planning_stack(harness, StackOptions(grid_file("case1"), db, servers=1, start_timeout_s=300.0,
                                               contact_planner_parameters={"server_discovery_timeout": 60.0}))
    wait_for_grid_without_planning(harness)
    stack_s = time.monotonic() - started
    footholds = slipped_start_footholds(robot, case1_grid)
    less = slipped_start_footholds(robot, case1_grid, {leg: 0.75 * shift for leg, shift in SLIP_M.items()})
    request = {"use_grid_poses": False, "goal": NEAR_GOAL, "use_torso_path": False, "timeout": 300.0}
    starts = [footholds, footholds, less]  # planned; the stored plan of the same start; another start: planned
    responses, call_s = [], []
    for start in starts:
        started = time.monotonic()
        responses.append(harness.call(PlanTraversal, "/plan", PlanTraversal.Request(**request, start_footholds=start),
                                      timeout_s=330.0))
        call_s.append(time.monotonic() - started)
    print(f"stack up {stack_s:.1f} s; /plan calls {', '.join(f'{t:.1f}' for t in call_s)} s")
    for start, response in zip(starts, responses, strict=True):
        assert response.status == OK, response.message
        assert [(f.leg, f.bar_id) for f in response.plan.start_footholds] == [(f.leg, f.bar_id) for f in start]
        assert [f.coparameter for f in response.plan.start_footholds] == pytest.approx(
            [f.coparameter for f in start], abs=1e-9)
        targets = np.array([robot.foot_target_above_bar(case1_grid.point_on_bar(f.bar_id, f.coparameter),
                                                        case1_grid.bar(f.bar_id).diameter_m) for f in start])
        error_m = np.linalg.norm(first_knot_feet(robot, response.trajectory) - targets, axis=1)
        assert error_m.max() < FOOT_AT_FOOTHOLD_M, error_m
    assert [r.message.startswith("stored plan") for r in responses] == [False, True, False], \
        [r.message for r in responses]

    nan = [FootholdMsg(leg=f.leg, bar_id=f.bar_id, coparameter=math.nan if f.leg == "FL" else f.coparameter)
           for f in footholds]
    refused = harness.call(PlanTraversal, "/plan", PlanTraversal.Request(**request, start_footholds=nan),
                           timeout_s=60.0)
    assert refused.status == INVALID, refused.message
    assert "start_footholds" in refused.message and "FL" in refused.message, refused.message


# ------------------------------------------------------------------ issue #21: every request gets an answer

FAKE_TO_SERVER = Path(__file__).parent / "support" / "fake_to_server.py"


@pytest.fixture
def stack_with_a_stored_plan(harness, grid_file, tmp_path):
    """grid_map, torso_planner, a fake TO server (0.2 s a transition) and a contact planner whose store holds
    a case1 plan between the grid's start and goal (test/support/stored_plan.py)."""
    from rebar_planner.core.grid import load_grid
    from test.support.stored_plan import seed_store

    db = tmp_path / "exp.sqlite"
    seed_store(db, load_grid(grid_file("case1")))
    harness.start("grid_map", parameters={"grid_file": str(grid_file("case1"))}, ready_service="/grid_map/load_grid")
    harness.start("torso_planner", ready_topic="/torso_path")
    service = "/fake_to/solve_transition"
    harness.start_command([sys.executable, str(FAKE_TO_SERVER), service, "--delay-s", "0.2"], "fake_to",
                          ready_service=service, timeout_s=60.0)
    harness.start("contact_planner", parameters={"experience_db": str(db)}, ready_service="/plan", timeout_s=120.0)
    wait_for_grid(harness)
    return harness


def lookup(i: int) -> PlanTraversal.Request:
    return PlanTraversal.Request(use_grid_poses=True, use_torso_path=True)


def replan(i: int) -> PlanTraversal.Request:
    """Poses no stored plan answers: only a re-plan can."""
    return PlanTraversal.Request(use_grid_poses=False, start=Pose2D(x=0.45, y=0.75), goal=Pose2D(x=1.5, y=0.75),
                                 use_torso_path=False, timeout=30.0)


@pytest.mark.slow
def test_a_burst_of_lookups_during_an_accumulation_is_answered_and_a_replan_gets_busy(stack_with_a_stored_plan):
    from test.support.burst import BurstClient
    from test.support.diagnostics import DiagnosticsWatch

    h = stack_with_a_stored_plan
    running, stop = threading.Event(), threading.Event()
    summary: dict = {}

    def accumulation() -> None:
        summary.update(accumulate(h, trials=100, seed=0, use_torso_path=True, on_report=lambda r: running.set(),
                                  timeout_s=240.0, stop_when=lambda records: stop.is_set()))

    worker = threading.Thread(target=accumulation)
    worker.start()
    try:
        assert running.wait(120.0), "no trial report from the accumulation"
        with BurstClient(h.domain_id, PlanTraversal, "/plan", clients=5, threads=2) as client:
            client.wait_ready()
            lookups = client.burst(50, lookup, timeout_s=60.0)
            busy = client.burst(1, replan, timeout_s=60.0)
    finally:
        stop.set()
        worker.join(240.0)
    assert lookups.answered_fraction == 1.0, lookups.by_status()
    assert lookups.by_status() == {"OK": 50}, lookups.by_status()  # served beside the accumulation, not BUSY
    assert lookups.latency_s(99) < 5.0, lookups.latency_s(99)  # bench/load.py measures the 0.5 s goal
    assert busy.by_status() == {"BUSY": 1}
    assert busy.latency_s(100) < 2.0, busy.latency_s(100)  # at once, not after the accumulation
    assert summary["trials_completed"] >= 1 and not summary["stopped_by_time_budget"], summary
    # /diagnostics counts the same (issue #17): /plan answers by status, trials, the store's rows.
    watch = DiagnosticsWatch(h)
    requests = watch.wait_for("contact_planner: plan requests", lambda v: int(v.get("answered", 0)) >= 51)
    assert int(requests["status_OK"]) >= 50 and int(requests["status_BUSY"]) >= 1, requests
    trials = watch.wait_for("contact_planner: trials",
                            lambda v: int(v.get("answered", 0)) >= summary["trials_completed"])
    assert float(trials["per_minute"]) > 0.0, trials
    store = watch.values["contact_planner: experience store"]
    assert int(store["store_trials"]) >= 1 + summary["trials_completed"] and int(store["store_plans"]) >= 1, store
    watch.close()


@pytest.mark.slow
def test_a_replan_while_another_replan_runs_is_answered_busy_at_once(stack_with_a_stored_plan):
    from test.support.burst import BurstClient

    h = stack_with_a_stored_plan
    with BurstClient(h.domain_id, PlanTraversal, "/plan", clients=2, threads=2) as client:
        client.wait_ready()
        result = client.burst(10, replan, timeout_s=90.0)
    statuses = result.by_status()
    assert result.answered_fraction == 1.0, statuses
    assert statuses.get("BUSY", 0) >= 8, statuses  # one (or two, if the first ends early) ran, the rest got BUSY
    busy_p100 = result.latency_s(100, status=PlanTraversal.Response.BUSY)
    assert busy_p100 < 5.0, busy_p100
