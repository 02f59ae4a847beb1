"""Issue #17: names compose. Two planning stacks under /robotA and /robotB on one domain plan independently.

Each stack is grid_map, torso_planner, a fake TO server (test/support/fake_to_server.py) and a
contact planner whose store holds a case1 plan, every node started with ``-r __ns:=/robotX``.
Nothing may land in the root namespace, a grid loaded into one stack leaves the other alone,
and a stack's re-plan goes to its own TO server only.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Pose2D
from rebar_msgs_py.srv import LoadGrid, PlanTraversal

from rebar_planner.core.grid import load_grid

FAKE_TO_SERVER = Path(__file__).parent / "support" / "fake_to_server.py"
NAMESPACES = ("/robotA", "/robotB")
OK, NO_EXPERIENCE, NO_GRID = (PlanTraversal.Response.OK, PlanTraversal.Response.NO_EXPERIENCE,
                              PlanTraversal.Response.NO_GRID)


def start_stack(harness, namespace: str, grid: Path, db: Path):
    """One planning stack in ``namespace``; returns its fake TO server's process (its log counts requests)."""
    harness.start("grid_map", parameters={"grid_file": str(grid)}, namespace=namespace,
                  ready_service=f"{namespace}/grid_map/load_grid")
    harness.start("torso_planner", namespace=namespace, ready_topic=f"{namespace}/torso_path")
    server = harness.start_command([sys.executable, str(FAKE_TO_SERVER), "fake_to/solve_transition", "--delay-s",
                                    "0.05", "--ros-args", "-r", f"__ns:={namespace}"],
                                   f"{namespace.strip('/')}.fake_to",
                                   ready_service=f"{namespace}/fake_to/solve_transition", timeout_s=60.0)
    harness.start("contact_planner", parameters={"experience_db": str(db), "server_discovery_timeout": 5.0},
                  namespace=namespace, ready_service=f"{namespace}/plan", timeout_s=120.0)
    return server


def lookup(harness, namespace: str) -> PlanTraversal.Response:
    """The grid's start-to-goal plan, from the store (no TO)."""
    return harness.call(PlanTraversal, f"{namespace}/plan",
                        PlanTraversal.Request(use_grid_poses=True, use_torso_path=True), timeout_s=60.0)


def wait_for_grid(harness, namespace: str, fingerprint: str, timeout_s: float = 60.0) -> PlanTraversal.Response:
    """Ask until the stack's contact planner answers on the grid of ``fingerprint`` (or no longer says NO_GRID)."""
    deadline = time.monotonic() + timeout_s
    while True:
        response = lookup(harness, namespace)
        on_grid = response.status == OK and response.plan.grid_fingerprint == fingerprint
        if on_grid or (response.status not in (OK, NO_GRID)) or time.monotonic() > deadline:
            return response
        time.sleep(0.2)


def requests_served(server) -> int:
    return server.log(tail_chars=1_000_000).count("request ")


@pytest.mark.slow
def test_two_namespaced_stacks_on_one_domain_plan_independently(harness, grid_file, tmp_path):
    from test.support.stored_plan import seed_store

    case1 = load_grid(grid_file("case1"))
    servers = {}
    for namespace in NAMESPACES:
        db = tmp_path / f"{namespace.strip('/')}.sqlite"
        seed_store(db, case1)
        servers[namespace] = start_stack(harness, namespace, grid_file("case1"), db)

    for namespace in NAMESPACES:
        response = wait_for_grid(harness, namespace, case1.fingerprint())
        assert response.status == OK, (namespace, response.message)
        assert response.plan.grid_fingerprint == case1.fingerprint()

    graph = harness.node
    topics = dict(graph.get_topic_names_and_types())
    services = dict(graph.get_service_names_and_types())
    for name in ("/rebar_grid", "/torso_path", "/contact_plan", "/whole_body_trajectory", "/trial_report"):
        assert graph.count_publishers(name) == 0, f"{name} is published in the root namespace"
        for namespace in NAMESPACES:
            assert f"{namespace}{name}" in topics, f"{namespace}{name} missing"
    assert "/plan" not in services and "/grid_map/load_grid" not in services
    assert {f"{ns}/accumulate_experience/_action/send_goal" for ns in NAMESPACES} <= set(services)

    # A grid loaded into /robotA reaches /robotA's planners only (the bug: it switched every stack).
    loaded = harness.call(LoadGrid, "/robotA/grid_map/load_grid", LoadGrid.Request(path=str(grid_file("case2"))))
    assert loaded.success, loaded.message
    deadline = time.monotonic() + 60.0
    while (response := lookup(harness, "/robotA")).status == OK and time.monotonic() < deadline:
        time.sleep(0.2)  # until /robotA's contact planner has the new grid
    assert response.status == NO_EXPERIENCE, response.message  # its store has no case2 experience
    other = lookup(harness, "/robotB")
    assert other.status == OK and other.plan.grid_fingerprint == case1.fingerprint(), other.message

    # A re-plan in /robotB asks /robotB's TO server only.
    before = {ns: requests_served(server) for ns, server in servers.items()}
    replan = PlanTraversal.Request(use_grid_poses=False, start=Pose2D(x=0.45, y=0.75), goal=Pose2D(x=0.6, y=0.75),
                                   use_torso_path=False, timeout=60.0)
    answer = harness.call(PlanTraversal, "/robotB/plan", replan, timeout_s=90.0)
    assert answer.status == OK, answer.message
    after = {ns: requests_served(server) for ns, server in servers.items()}
    assert after["/robotB"] > before["/robotB"], after
    assert after["/robotA"] == before["/robotA"], after
