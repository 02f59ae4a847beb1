"""Clients for every SolveTransition server that is up (one per to_server process).

A transition is sent to every idle server at once, each with its own seed for the sampled
target configuration (paper section IV-C); the first success wins, so more servers mean
faster and more reliable trials. Servers are discovered by service type, on one machine
or many (DDS connects them).

Only an answer that judges the transition (OK, INFEASIBLE, COST_ABOVE_MAX, SOLVER_FAILURE,
INVALID_REQUEST) is returned, with its typed status. A server that answers BUSY (another
client's work), or that leaves the graph while it holds the call (killed, crashed), has said
nothing about the transition: the work moves to a free server, and when every server is busy
the pool retries with exponential backoff, within the request timeout. When that runs out
with no verdict, ``NoTransitionServer`` says so: an infrastructure fault, kept out of the
experience.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rebar_msgs_py.srv import SolveTransition

from rebar_planner.core.accumulate import TransitionOutcome
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Mode
from rebar_planner.core.status import TransitionStatus
from rebar_planner.nodes.conversions import mode_to_msg, trajectory_from_msg
from rebar_planner.nodes.qos import service_qos

SERVICE_TYPE = "rebar_msgs_py/srv/SolveTransition"
RETRY_BACKOFF_S = 0.1  # first wait when every server answered BUSY (contact_planner.yaml transition_retry_backoff_s)
RETRY_BACKOFF_MAX_S = 2.0  # the waits double up to this (transition_retry_backoff_max_s)

_WAIT_SLICE_S = 0.2  # how often a blocked solve checks its servers and that the node is still running
PENDING, ANSWERED, LOST = "pending", "answered", "lost"


class NoTransitionServer(RuntimeError):
    """No SolveTransition server is up, or none gave a verdict in time."""


@dataclass
class _Call:
    """One request to one server and what became of it."""

    server: str
    done: threading.Condition  # shared by the calls of one dispatch (reentrant: an RLock)
    future: object = None
    state: str = PENDING
    response: SolveTransition.Response | None = None

    @property
    def status(self) -> TransitionStatus | None:
        return None if self.response is None else TransitionStatus.of(self.response.status)


class TransitionClientPool:
    """Sends each transition to all idle servers and returns the first success (or the last verdict)."""

    def __init__(self, node: Node, discovery_timeout_s: float = 10.0, request_timeout_s: float = 120.0,
                 solver: str = "", retry_backoff_s: float = RETRY_BACKOFF_S,
                 retry_backoff_max_s: float = RETRY_BACKOFF_MAX_S, qos: QoSProfile | None = None) -> None:
        if not 0.0 < retry_backoff_s <= retry_backoff_max_s:
            raise ValueError(f"need 0 < transition_retry_backoff_s ({retry_backoff_s}) <= "
                             f"transition_retry_backoff_max_s ({retry_backoff_max_s})")
        self._node = node
        self._group = ReentrantCallbackGroup()
        self._qos = qos or service_qos()
        self._clients: dict[str, object] = {}
        self._busy: dict[str, _Call] = {}  # server -> this pool's call it is working on
        self._lock = threading.Lock()
        self.discovery_timeout_s = discovery_timeout_s
        self.request_timeout_s = request_timeout_s
        self.retry_backoff_s = retry_backoff_s
        self.retry_backoff_max_s = retry_backoff_max_s
        self.solver = solver
        self._seed = 0
        self.lost_calls = 0  # calls whose server left the graph before answering (for logs and tests)

    def reseed(self, seed: int) -> None:
        """Start the per-request seeds of the sampled target configurations at ``seed``'s block."""
        self._seed = seed * 1_000_000

    def servers(self) -> list[str]:
        """Names of the SolveTransition services that nodes in this node's namespace offer now: a stack under
        ``__ns:=/robotA`` uses its own servers, never another stack's (they hold another grid)."""
        namespace = self._node.get_namespace()
        names: set[str] = set()
        for node_name, node_namespace in self._node.get_node_names_and_namespaces():
            if node_namespace != namespace:
                continue
            try:
                services = self._node.get_service_names_and_types_by_node(node_name, node_namespace)
            except RuntimeError:  # rclpy's NodeNameNonExistentError: it left the graph between the two queries
                continue
            names.update(name for name, types in services if SERVICE_TYPE in types)
        return sorted(names)

    def _client(self, name: str):
        if name not in self._clients:
            self._clients[name] = self._node.create_client(SolveTransition, name, qos_profile=self._qos,
                                                           callback_group=self._group)
        return self._clients[name]

    # ------------------------------------------------------------------ one transition

    def solve(self, grid: RebarGrid, source: Mode, destination: Mode,
              initial_state: np.ndarray | None) -> TransitionOutcome:
        """Blocking: solve on every idle server with distinct seeds; first success wins, BUSY and lost calls retry."""
        request = self._request(grid, source, destination, initial_state)
        started = time.monotonic()
        deadline = started + self.request_timeout_s
        backoff = self.retry_backoff_s
        busy = lost = 0
        while True:
            calls = self._dispatch(request, self._idle_servers(deadline))
            self._await(calls, deadline)
            answered = [c for c in calls if c.state == ANSWERED and c.status != TransitionStatus.BUSY]
            successes = [c.response for c in answered if c.response.success]
            if successes:
                return self.outcome(min(successes, key=lambda r: r.cost))
            if answered:
                return self.outcome(answered[-1].response)
            refused = sum(c.state == ANSWERED for c in calls)
            busy, lost = busy + refused, lost + sum(c.state == LOST for c in calls)
            if any(c.state == PENDING for c in calls) or time.monotonic() + backoff > deadline:
                raise NoTransitionServer(f"no verdict within {self.request_timeout_s} s "
                                         f"({time.monotonic() - started:.1f} s elapsed): {busy} busy answers, "
                                         f"{lost} calls lost with their server, "
                                         f"{sum(c.state == PENDING for c in calls)} unanswered")
            if refused:  # every server asked was busy: wait before asking again
                self._sleep(backoff)
                backoff = min(2.0 * backoff, self.retry_backoff_max_s)

    def _request(self, grid: RebarGrid, source: Mode, destination: Mode,
                 initial_state: np.ndarray | None) -> SolveTransition.Request:
        request = SolveTransition.Request(grid_fingerprint=grid.fingerprint(), solver=self.solver,
                                          source=mode_to_msg(source, grid), destination=mode_to_msg(destination, grid))
        if initial_state is not None:
            request.initial_state = [float(v) for v in initial_state]
        return request

    def _idle_servers(self, deadline: float) -> list[str]:
        """Servers up and not working on this pool's calls; waits for one (the discovery timeout while none is up)."""
        discovery_deadline = time.monotonic() + self.discovery_timeout_s
        while True:
            with self._lock:
                held = list(self._busy.values())
            self._release_lost(held)
            with self._lock:
                ready = [n for n in self.servers() if n not in self._busy and self._client(n).service_is_ready()]
                working = bool(self._busy)
            if ready:
                return ready
            self._raise_if_shutting_down()
            now = time.monotonic()
            if working:  # servers exist: they are busy with this pool's calls
                discovery_deadline = now + self.discovery_timeout_s
            elif now > discovery_deadline:
                raise NoTransitionServer(f"no SolveTransition server is up (waited {self.discovery_timeout_s} s)")
            if now > deadline:
                raise NoTransitionServer(f"no SolveTransition server became free within {self.request_timeout_s} s")
            time.sleep(0.05)

    def _dispatch(self, request: SolveTransition.Request, names: list[str]) -> list[_Call]:
        """Send ``request`` to each server in ``names``, each with the next seed."""
        done = threading.Condition()
        calls = []
        for name in names:
            per_server = SolveTransition.Request()
            for field_name in request.get_fields_and_field_types():
                setattr(per_server, field_name, getattr(request, field_name))
            per_server.seed = self._seed
            self._seed += 1
            call = _Call(name, done)
            with self._lock:
                self._busy[name] = call
            with done:  # the answer may come before the future is stored
                call.future = self._client(name).call_async(per_server)
                call.future.add_done_callback(lambda f, c=call: self._finished(c, f))
            calls.append(call)
        return calls

    def _await(self, calls: list[_Call], deadline: float) -> None:
        """Until a success, or every call answered or lost, or the deadline."""
        if not calls:
            return
        done = calls[0].done

        def settled() -> bool:
            return any(c.response is not None and c.response.success for c in calls) or \
                all(c.state != PENDING for c in calls)

        with done:
            # In slices, so that a node shutting down (SIGINT, SIGTERM) is not held up by a pending solve,
            # and a server that left the graph is noticed.
            while not done.wait_for(settled, timeout=_WAIT_SLICE_S) and time.monotonic() < deadline:
                self._raise_if_shutting_down()
                self._release_lost(calls)

    def _release_lost(self, calls: list[_Call]) -> None:
        """A pending call whose server is no longer in the graph will never be answered: release it."""
        for call in calls:
            with call.done:
                if call.state != PENDING or self._client(call.server).service_is_ready():
                    continue
                call.state = LOST
            self.lost_calls += 1
            self._client(call.server).remove_pending_request(call.future)
            with self._lock:
                if self._busy.get(call.server) is call:
                    del self._busy[call.server]
            self._node.get_logger().warning(f"{call.server} left the graph before answering a transition: "
                                            "the work goes to another server")

    def _sleep(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0.0:
            self._raise_if_shutting_down()
            time.sleep(min(left, _WAIT_SLICE_S))

    def _raise_if_shutting_down(self) -> None:
        if not self._node.context.ok():
            raise NoTransitionServer("the node is shutting down")

    def _finished(self, call: _Call, future) -> None:
        with self._lock:
            if self._busy.get(call.server) is call:
                del self._busy[call.server]
        with call.done:
            if call.state == PENDING:
                call.response = future.result() if future.exception() is None else None
                call.state = ANSWERED if call.response is not None else LOST
            call.done.notify_all()

    @staticmethod
    def outcome(response: SolveTransition.Response) -> TransitionOutcome:
        """The core's view of one server answer, its typed status included."""
        trajectory = trajectory_from_msg(response.segment) if response.success else None
        final_state = np.asarray(response.final_state, dtype=float) if len(response.final_state) else None
        return TransitionOutcome(success=bool(response.success), cost=float(response.cost),
                                 solve_time_s=float(response.solve_time), final_state=final_state,
                                 trajectory=trajectory, message=response.message,
                                 status=TransitionStatus.of(response.status))
