"""Issue #21: the transition pool over DDS: BUSY servers, moved work, backoff, typed statuses.

The servers are test peers (test/support/fake_to_server.py) that solve one request at a time
and answer BUSY to the rest; the pool runs in this process on a node of its own, spun by a
MultiThreadedExecutor as in the contact planner.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.grid import load_grid
from rebar_planner.core.status import TransitionStatus

FAKE = Path(__file__).parent / "support" / "fake_to_server.py"
REPO = Path(__file__).resolve().parents[1]


def start_fake(harness, name: str, *options: str) -> str:
    service = f"/{name}/solve_transition"
    harness.start_command([sys.executable, str(FAKE), service, *options], name, ready_service=service, timeout_s=60.0)
    return service


@pytest.fixture
def pool_node(harness):
    """A node with a spinning MultiThreadedExecutor in the harness's domain; yields a pool factory."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from rebar_planner.nodes.transition_pool import TransitionClientPool

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=harness.domain_id)
    node = rclpy.create_node("pool_test", context=context)
    executor = MultiThreadedExecutor(num_threads=3, context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    yield node, lambda **kw: TransitionClientPool(node, **{"discovery_timeout_s": 10.0, "request_timeout_s": 30.0,
                                                            **kw})
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()


@pytest.fixture(scope="module")
def transition():
    """(grid, source, destination, initial state) of the first step of a straight case1 lead."""
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.to.example_lead import straight_lead

    robot, grid = RobotModel.from_yaml(), load_grid(REPO / "config" / "grids" / "case1.yaml")
    source, destination = straight_lead(robot, grid, 1).modes[:2]
    state = np.concatenate([robot.nominal_configuration(grid.start.x, grid.start.y, 0.0), np.zeros(6)])
    return grid, source, destination, state


def occupy(node, service: str, state: np.ndarray):
    """Keep ``service`` solving another client's request (its answer comes after the server's delay)."""
    from rebar_msgs_py.srv import SolveTransition

    from rebar_planner.nodes.qos import service_qos

    client = node.create_client(SolveTransition, service, qos_profile=service_qos())
    assert client.wait_for_service(timeout_sec=20.0)
    future = client.call_async(SolveTransition.Request(initial_state=[float(v) for v in state]))
    time.sleep(0.5)  # the request is being solved
    return future


def servers_up(node, pool, count: int) -> None:
    deadline = time.monotonic() + 20.0
    while len(pool.servers()) < count and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(pool.servers()) == count


def test_a_busy_servers_share_moves_to_the_free_one(harness, pool_node, transition):
    node, make_pool = pool_node
    slow = start_fake(harness, "slow", "--delay-s", "4.0")
    start_fake(harness, "free", "--delay-s", "0.0")
    pool = make_pool()
    servers_up(node, pool, 2)
    occupy(node, slow, transition[3])
    started = time.monotonic()
    outcome = pool.solve(*transition)
    assert outcome.success and outcome.status == TransitionStatus.OK and outcome.cost == 1.0
    assert time.monotonic() - started < 3.0  # not queued behind the slow server's other client


def test_when_every_server_is_busy_the_pool_retries_with_backoff(harness, pool_node, transition):
    node, make_pool = pool_node
    only = start_fake(harness, "only", "--delay-s", "2.0")
    pool = make_pool(retry_backoff_s=0.05, retry_backoff_max_s=0.4)
    servers_up(node, pool, 1)
    occupy(node, only, transition[3])
    started = time.monotonic()
    outcome = pool.solve(*transition)
    elapsed = time.monotonic() - started
    assert outcome.success and outcome.status == TransitionStatus.OK
    assert 2.0 < elapsed < 6.0  # the other client's solve (1.5 s left), then ours (2 s)


def test_busy_until_the_timeout_is_no_verdict(harness, pool_node, transition):
    from rebar_planner.nodes.transition_pool import NoTransitionServer

    node, make_pool = pool_node
    only = start_fake(harness, "only", "--delay-s", "8.0")
    pool = make_pool(request_timeout_s=2.0, retry_backoff_s=0.1, retry_backoff_max_s=0.5)
    servers_up(node, pool, 1)
    occupy(node, only, transition[3])
    with pytest.raises(NoTransitionServer, match=r"no verdict within 2\.0 s.* busy answers"):
        pool.solve(*transition)


@pytest.mark.parametrize("status", [TransitionStatus.INFEASIBLE, TransitionStatus.COST_ABOVE_MAX,
                                    TransitionStatus.SOLVER_FAILURE])
def test_a_failure_keeps_its_typed_status(harness, pool_node, transition, status):
    node, make_pool = pool_node
    start_fake(harness, "failing", "--delay-s", "0.0", "--fail-status", str(int(status)))
    pool = make_pool()
    servers_up(node, pool, 1)
    outcome = pool.solve(*transition)
    assert not outcome.success and outcome.status is status and math.isinf(outcome.cost)
