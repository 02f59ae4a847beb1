"""Issue #21 over DDS: grid_map killed (SIGKILL) and restarted, with the same grid and then another.

While grid_map is down the planners keep the grid they have: a stored-plan /plan lookup is
answered, the torso planner plans, a to_server checks requests against its grid, and the
sim keeps stepping its world. When grid_map comes back with the same grid, nothing is rebuilt:
the sim keeps its robot and its time (it used to rebuild the world, putting the robot back at
the start with time 0, in the middle of whatever it was doing). With another grid, every one
of them takes the new one.
"""

from __future__ import annotations

import itertools
import signal
import time
from pathlib import Path

import pytest

pytest.importorskip("rebar_msgs_py.srv")

from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
from rebar_msgs_py.srv import PlanTraversal, SolveTransition
from rosgraph_msgs.msg import Clock

from rebar_planner.core.grid import load_grid
from rebar_planner.harness import Harness
from test.support.stored_plan import seed_store

REPO = Path(__file__).resolve().parents[1]
GRIDS = REPO / "config" / "grids"
PARAMS = REPO / "config" / "params"
TO_SERVICE = "/to_server_0/solve_transition"
REAL_TIME_FACTOR = 0.2  # the sim steps its world in real time, slowed down for a shared 2-core machine
DELIVERY_WALL_S = 5.0  # a restarted grid_map's latched grid reaches every subscriber within this


@pytest.fixture
def h(tmp_path):
    """A harness whose nodes run this source tree (PYTHONPATH), not an installed copy that may be older."""
    with Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(REPO)}) as harness:
        yield harness


def start_grid_map(h, grid: str):
    return h.start("grid_map", parameters={"grid_file": str(GRIDS / f"{grid}.yaml")},
                   ready_service="/grid_map/load_grid")


def kill(h, process) -> None:
    process.send_signal(signal.SIGKILL)
    process.process.wait(10.0)
    h.processes.remove(process)


def lookup(h) -> PlanTraversal.Response:
    return h.call(PlanTraversal, "/plan", PlanTraversal.Request(use_grid_poses=True, use_torso_path=True),
                  timeout_s=60.0)


def transition_answer(h, fingerprint: str) -> str:
    """The to_server's message for a request on ``fingerprint`` with empty modes (invalid, answered at once)."""
    return h.call(SolveTransition, TO_SERVICE, SolveTransition.Request(grid_fingerprint=fingerprint),
                  timeout_s=60.0).message


def torso_path_goal(h) -> tuple[float, float]:
    """The end of the torso planner's path between its grid's start and goal (the zero request)."""
    request = GetPlan.Request(start=PoseStamped(), goal=PoseStamped())
    response = h.call(GetPlan, "/plan_torso_path", request, timeout_s=30.0)
    assert response.plan.poses, "the torso planner answered no path"
    end = response.plan.poses[-1].pose.position
    return end.x, end.y


def wait_log(h, process, text: str, count: int, what: str) -> None:
    h.spin_until(lambda: process.log(100_000).count(text) >= count, DELIVERY_WALL_S + 30.0, what)


@pytest.mark.slow
def test_planners_keep_their_grid_while_grid_map_is_down_and_take_the_new_one(h, tmp_path):
    db = tmp_path / "exp.sqlite"
    case1, case3 = load_grid(GRIDS / "case1.yaml"), load_grid(GRIDS / "case3.yaml")
    seed_store(db, case1)
    grid_map = start_grid_map(h, "case1")
    torso = h.start("torso_planner", ready_topic="/torso_path")
    to_server = h.start("to_server", name="to_server_0", params_file=PARAMS / "to_server.yaml",
                        parameters={"service_name": TO_SERVICE}, ready_service=TO_SERVICE, timeout_s=120.0)
    planner = h.start("contact_planner", parameters={"experience_db": str(db)}, ready_service="/plan",
                      timeout_s=120.0)
    sim = h.start("sim", params_file=PARAMS / "sim.yaml", ready_service="/sim/reset", timeout_s=60.0,
                  parameters={"lockstep": False, "real_time_factor": REAL_TIME_FACTOR})
    clock: list[float] = []
    h.node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec + 1e-9 * m.clock.nanosec), 10)
    h.spin_until(lambda: lookup(h).success, 60.0, "a stored-plan lookup")
    wait_log(h, sim, "world built from grid 'case1", 1, "the sim's world")
    assert "no grid" not in transition_answer(h, case1.fingerprint())

    # grid_map down: everyone keeps what they have.
    kill(h, grid_map)
    h.spin_until(lambda: h.node.count_publishers("/rebar_grid") == 0, 60.0, "grid_map to leave the graph")
    response = lookup(h)
    assert response.success and "stored plan" in response.message, response.message
    message = transition_answer(h, case1.fingerprint())
    assert "no grid" not in message and "mismatch" not in message, message
    assert torso_path_goal(h) == pytest.approx((case1.goal.x, case1.goal.y), abs=0.05)
    h.spin_until(lambda: clock and clock[-1] > 0.5, 60.0, "sim time past 0.5 s")

    # Back with the same grid: nothing is rebuilt, the sim's robot and time go on.
    mark = len(clock)
    grid_map = start_grid_map(h, "case1")
    h.spin_until(lambda: "again (unchanged)" in sim.log(100_000) or sim.log(100_000).count("world built") > 1,
                 DELIVERY_WALL_S + 30.0, "the same grid at the sim")
    wait_log(h, planner, "grid 'case1_low_obstacles' again (unchanged)", 1, "the same grid at the planner")
    settled = time.monotonic() + 1.0
    h.spin_until(lambda: time.monotonic() > settled, 5.0, "the sim to step on")
    since = clock[mark - 1:]
    assert all(b >= a for a, b in itertools.pairwise(since)), "sim time went back: the world was rebuilt"
    assert sim.log(100_000).count("world built from grid") == 1, "the sim rebuilt its world for the same grid"
    assert lookup(h).success

    # Back with another grid: each takes it.
    kill(h, grid_map)
    h.spin_until(lambda: h.node.count_publishers("/rebar_grid") == 0, 60.0, "grid_map to leave the graph")
    grid_map = start_grid_map(h, "case3")
    wait_log(h, sim, "world built from grid 'case3", 1, "the new grid at the sim")
    h.spin_until(lambda: "mismatch" in transition_answer(h, case1.fingerprint()), DELIVERY_WALL_S + 30.0,
                 "the to_server to take the new grid")
    assert "mismatch" not in transition_answer(h, case3.fingerprint())
    h.spin_until(lambda: lookup(h).status == PlanTraversal.Response.NO_EXPERIENCE, DELIVERY_WALL_S + 30.0,
                 "the contact planner to take the new grid (no experience on it)")
    assert torso_path_goal(h) == pytest.approx((case3.goal.x, case3.goal.y), abs=0.05)
    for process in (torso, to_server, planner, sim):
        assert process.alive(), process.log()
