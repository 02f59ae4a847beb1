"""Send a burst of concurrent service requests from one process and time every answer.

A context of its own in the harness's ROS domain, ``clients`` client nodes (each with one
client per service, the project's service QoS) spun by a MultiThreadedExecutor in a
background thread; every request goes out with ``call_async`` back to back (request i to
service i mod S), and each answer is timed from the moment the burst started. Requests
without an answer by the deadline are counted, never waited for forever.
"""

from __future__ import annotations

import contextlib
import statistics
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class BurstResult:
    """What became of a burst: per request its latency (s, None: no answer) and its status."""

    latencies_s: list[float | None]
    statuses: list[int | None]
    status_names: dict[int, str] = field(default_factory=dict)

    @property
    def sent(self) -> int:
        return len(self.latencies_s)

    @property
    def answered(self) -> int:
        return sum(t is not None for t in self.latencies_s)

    @property
    def answered_fraction(self) -> float:
        return self.answered / self.sent if self.sent else 1.0

    def latency_s(self, percentile: float, status: int | None = None) -> float | None:
        """A percentile (0-100) of the answers' latencies, of those with ``status`` if given."""
        times = [t for t, s in zip(self.latencies_s, self.statuses, strict=True)
                 if t is not None and (status is None or s == status)]
        if not times:
            return None
        return statistics.median(times) if percentile == 50 else float(np.percentile(times, percentile))

    def by_status(self) -> dict[str, int]:
        """Answers counted by status name; 'unanswered' for the lost ones."""
        names = Counter(self.status_names.get(s, str(s)) if s is not None else "unanswered" for s in self.statuses)
        return dict(sorted(names.items()))


def status_names(srv_type) -> dict[int, str]:
    """The ``uint8`` constants of a service's response, value -> name."""
    response = srv_type.Response
    return {int(getattr(response, n)): n for n in dir(response)
            if n.isupper() and isinstance(getattr(response, n), int)}


class BurstClient:
    """Client nodes in ``domain_id`` for one or more services of one type; ``burst(n, make_request)`` fires n
    concurrent requests, spread over the services in turn."""

    def __init__(self, domain_id: int, srv_type, service: str | list[str], clients: int = 10, threads: int = 4,
                 queue_depth: int | None = None) -> None:
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        from rebar_planner.nodes.qos import SERVICE_QUEUE_DEPTH, service_qos

        self.srv_type = srv_type
        self.services = [service] if isinstance(service, str) else list(service)
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        qos = service_qos(queue_depth or SERVICE_QUEUE_DEPTH)
        self._nodes = [rclpy.create_node(f"burst_client_{i}_{id(self) % 100000}", context=self._context,
                                        start_parameter_services=False, enable_rosout=False)
                       for i in range(clients)]
        # node-major: request i, sent on self._clients[i % len], goes to service i % S
        self._clients = [n.create_client(srv_type, s, qos_profile=qos) for n in self._nodes for s in self.services]
        self._executor = MultiThreadedExecutor(num_threads=threads, context=self._context)
        for node in self._nodes:
            self._executor.add_node(node)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        with contextlib.suppress(ExternalShutdownException, RuntimeError):
            self._executor.spin()

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Until every client has matched the service."""
        deadline = time.monotonic() + timeout_s
        while not all(c.service_is_ready() for c in self._clients):
            if time.monotonic() > deadline:
                raise TimeoutError(f"{', '.join(self.services)} not ready after {timeout_s} s")
            time.sleep(0.05)

    def burst(self, count: int, make_request: Callable[[int], Any], timeout_s: float = 60.0) -> BurstResult:
        """Send ``count`` requests at once (request i = ``make_request(i)``); wait for answers up to ``timeout_s``."""
        latencies: list[float | None] = [None] * count
        statuses: list[int | None] = [None] * count
        done = threading.Semaphore(0)
        requests = [make_request(i) for i in range(count)]
        started = time.perf_counter()

        def answered(i: int, future) -> None:
            latencies[i] = time.perf_counter() - started
            result = future.result() if future.exception() is None else None
            statuses[i] = None if result is None else int(getattr(result, "status", 0))
            if result is None:
                latencies[i] = None
            done.release()

        futures = []
        for i, request in enumerate(requests):
            future = self._clients[i % len(self._clients)].call_async(request)
            future.add_done_callback(lambda f, i=i: answered(i, f))
            futures.append(future)
        deadline = started + timeout_s
        for _ in range(count):
            if not done.acquire(timeout=max(0.0, deadline - time.perf_counter())):
                break
        for client, future in zip(self._clients * (count // len(self._clients) + 1), futures, strict=False):
            if not future.done():
                client.remove_pending_request(future)
        return BurstResult(list(latencies), list(statuses), status_names(self.srv_type))

    def close(self) -> None:
        self._executor.shutdown()
        for node in self._nodes:
            node.destroy_node()
        self._context.try_shutdown()
        self._spinner.join(timeout=5.0)

    def __enter__(self) -> BurstClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
