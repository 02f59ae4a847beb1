"""Clients for every SolveTransition server that is up (one per to_server process).

A transition is sent to every idle server at once, each with its own seed for the sampled
target configuration (paper section IV-C); the first success wins, so more servers mean
faster and more reliable trials. Servers are discovered by service type, on one machine
or many (DDS connects them).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rebar_msgs_py.srv import SolveTransition

from rebar_planner.core.accumulate import TransitionOutcome
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import Mode
from rebar_planner.nodes.conversions import mode_to_msg, trajectory_from_msg

SERVICE_TYPE = "rebar_msgs_py/srv/SolveTransition"


_WAIT_SLICE_S = 0.2  # how often a blocked solve checks that the node is still running


class NoTransitionServer(RuntimeError):
    """No SolveTransition server is up, or none answered in time."""


class TransitionClientPool:
    """Sends each transition to all idle servers and returns the first success (or the last failure)."""

    def __init__(self, node: Node, discovery_timeout_s: float = 10.0, request_timeout_s: float = 120.0,
                 solver: str = "") -> None:
        self._node = node
        self._group = ReentrantCallbackGroup()
        self._clients: dict[str, object] = {}
        self._busy: set[str] = set()
        self._lock = threading.Lock()
        self.discovery_timeout_s = discovery_timeout_s
        self.request_timeout_s = request_timeout_s
        self.solver = solver
        self._seed = 0

    def reseed(self, seed: int) -> None:
        """Start the per-request seeds of the sampled target configurations at ``seed``'s block."""
        self._seed = seed * 1_000_000

    def servers(self) -> list[str]:
        """Names of the SolveTransition services in the graph now."""
        return sorted(name for name, types in self._node.get_service_names_and_types() if SERVICE_TYPE in types)

    def _client(self, name: str):
        if name not in self._clients:
            self._clients[name] = self._node.create_client(SolveTransition, name, callback_group=self._group)
        return self._clients[name]

    def _idle_servers(self) -> list[str]:
        deadline = time.monotonic() + self.discovery_timeout_s
        while True:
            with self._lock:
                ready = [n for n in self.servers() if n not in self._busy and self._client(n).service_is_ready()]
            if ready:
                return ready
            self._raise_if_shutting_down()
            if time.monotonic() > deadline:
                raise NoTransitionServer(f"no SolveTransition server is up (waited {self.discovery_timeout_s} s)")
            time.sleep(0.05)

    def solve(self, grid: RebarGrid, source: Mode, destination: Mode,
              initial_state: np.ndarray | None) -> TransitionOutcome:
        """Blocking: solve on every idle server with distinct seeds; first success wins."""
        names = self._idle_servers()
        request = SolveTransition.Request(grid_fingerprint=grid.fingerprint(), solver=self.solver,
                                          source=mode_to_msg(source, grid), destination=mode_to_msg(destination, grid))
        if initial_state is not None:
            request.initial_state = [float(v) for v in initial_state]
        done = threading.Condition()
        responses: list[tuple[str, SolveTransition.Response | None]] = []
        started = time.perf_counter()
        for name in names:
            per_server = SolveTransition.Request()
            for field in request.get_fields_and_field_types():
                setattr(per_server, field, getattr(request, field))
            per_server.seed = self._seed
            self._seed += 1
            with self._lock:
                self._busy.add(name)
            future = self._client(name).call_async(per_server)
            future.add_done_callback(lambda f, n=name: self._finished(n, f, responses, done))
        with done:
            def settled() -> bool:
                return any(r is not None and r.success for _, r in responses) or len(responses) == len(names)

            deadline = time.monotonic() + self.request_timeout_s
            # In slices, so that a node shutting down (SIGINT, SIGTERM) is not held up by a pending solve.
            while not done.wait_for(settled, timeout=_WAIT_SLICE_S) and time.monotonic() < deadline:
                self._raise_if_shutting_down()
            answered = list(responses)
        elapsed = time.perf_counter() - started
        successes = [r for _, r in answered if r is not None and r.success]
        if successes:
            return self.outcome(min(successes, key=lambda r: r.cost))
        failures = [r for _, r in answered if r is not None]
        if failures:
            return self.outcome(failures[-1])
        # An infrastructure fault, not a transition's verdict: keep it out of the experience.
        raise NoTransitionServer(f"no answer within {self.request_timeout_s} s from {', '.join(names)} "
                                 f"({elapsed:.1f} s elapsed)")

    def _raise_if_shutting_down(self) -> None:
        if not self._node.context.ok():
            raise NoTransitionServer("the node is shutting down")

    def _finished(self, name: str, future, responses: list, done: threading.Condition) -> None:
        with self._lock:
            self._busy.discard(name)
        with done:
            responses.append((name, future.result() if future.exception() is None else None))
            done.notify_all()

    @staticmethod
    def outcome(response: SolveTransition.Response) -> TransitionOutcome:
        """The core's view of one server answer."""
        trajectory = trajectory_from_msg(response.segment) if response.success else None
        final_state = np.asarray(response.final_state, dtype=float) if len(response.final_state) else None
        return TransitionOutcome(success=bool(response.success), cost=float(response.cost),
                                 solve_time_s=float(response.solve_time), final_state=final_state,
                                 trajectory=trajectory, message=response.message)
