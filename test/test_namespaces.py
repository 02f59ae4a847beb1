"""Issue #17: names compose. Two planning stacks under /robotA and /robotB on one domain plan independently.

Each is the stack `rebar demo` starts (pipeline.start_planning_stack: grid_map, torso_planner,
a to_server, contact_planner; every node with ``-r __ns:=/robotX``) over a store that holds a
case1 plan. Nothing may land in the root namespace, a grid loaded into one stack leaves the
other alone, and a stack's re-plan goes to its own TO server only.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Pose2D
from rebar_msgs_py.srv import LoadGrid, PlanTraversal

from rebar_planner.core.grid import load_grid
from rebar_planner.harness import process_name
from rebar_planner.pipeline import StackOptions, plan, start_planning_stack

NAMESPACES = ("/robotA", "/robotB")
OK, NO_EXPERIENCE, NO_GRID = (PlanTraversal.Response.OK, PlanTraversal.Response.NO_EXPERIENCE,
                              PlanTraversal.Response.NO_GRID)


def lookup(harness, namespace: str) -> PlanTraversal.Response:
    """The grid's start-to-goal plan, from the store (no TO)."""
    return plan(harness, use_torso_path=True, timeout_s=30.0, namespace=namespace)


def wait_for_plan(harness, namespace: str, fingerprint: str, timeout_s: float = 60.0) -> PlanTraversal.Response:
    """Ask until the stack answers with a plan on the grid of ``fingerprint`` (or with another verdict than NO_GRID)."""
    deadline = time.monotonic() + timeout_s
    while True:
        response = lookup(harness, namespace)
        on_grid = response.status == OK and response.plan.grid_fingerprint == fingerprint
        if on_grid or response.status not in (OK, NO_GRID) or time.monotonic() > deadline:
            return response
        time.sleep(0.2)


def solves_logged(harness, namespace: str) -> int:
    """Transitions the stack's to_server solved, from its log (one 'J = ...' line per solve)."""
    server = next(p for p in harness.processes if p.name == process_name("to_server_0", namespace))
    return server.log(tail_chars=10_000_000).count("(J = ")


@pytest.mark.slow
def test_two_namespaced_stacks_on_one_domain_plan_independently(harness, grid_file, tmp_path: Path):
    from test.support.stored_plan import seed_store

    case1 = load_grid(grid_file("case1"))
    for namespace in NAMESPACES:
        db = tmp_path / f"{namespace.strip('/')}.sqlite"
        seed_store(db, case1)
        start_planning_stack(harness, StackOptions(grid_file("case1"), db, servers=1, start_timeout_s=300.0,
                                                   namespace=namespace))
    for namespace in NAMESPACES:
        response = wait_for_plan(harness, namespace, case1.fingerprint())
        assert response.status == OK, (namespace, response.message)

    graph = harness.node
    topics = dict(graph.get_topic_names_and_types())
    services = dict(graph.get_service_names_and_types())
    for name in ("/rebar_grid", "/torso_path", "/contact_plan", "/whole_body_trajectory", "/trial_report",
                 "/diagnostics"):
        assert graph.count_publishers(name) == 0, f"{name} is published in the root namespace"
        for namespace in NAMESPACES:
            assert f"{namespace}{name}" in topics, f"{namespace}{name} missing"
    assert not {"/plan", "/grid_map/load_grid", "/to_server_0/solve_transition"} & set(services)
    for namespace in NAMESPACES:
        assert {f"{namespace}/plan", f"{namespace}/to_server_0/solve_transition",
                f"{namespace}/accumulate_experience/_action/send_goal"} <= set(services)

    # A grid loaded into /robotA reaches /robotA's planners only (the bug: it switched every stack).
    loaded = harness.call(LoadGrid, "/robotA/grid_map/load_grid", LoadGrid.Request(path=str(grid_file("case2"))))
    assert loaded.success, loaded.message
    deadline = time.monotonic() + 60.0
    while (response := lookup(harness, "/robotA")).status == OK and time.monotonic() < deadline:
        time.sleep(0.2)  # until /robotA's contact planner has the new grid
    assert response.status == NO_EXPERIENCE, response.message  # its store has no case2 experience
    other = lookup(harness, "/robotB")
    assert other.status == OK and other.plan.grid_fingerprint == case1.fingerprint(), other.message

    # A re-plan in /robotB (15 cm ahead of the start: two or three transitions) asks /robotB's TO server only.
    before = {ns: solves_logged(harness, ns) for ns in NAMESPACES}
    replan = PlanTraversal.Request(use_grid_poses=False, start=Pose2D(x=0.45, y=0.75), goal=Pose2D(x=0.6, y=0.75),
                                   use_torso_path=False, timeout=240.0)
    answer = harness.call(PlanTraversal, "/robotB/plan", replan, timeout_s=270.0)
    assert answer.status == OK, answer.message
    after = {ns: solves_logged(harness, ns) for ns in NAMESPACES}
    assert after["/robotB"] > before["/robotB"], after
    assert after["/robotA"] == before["/robotA"], after
