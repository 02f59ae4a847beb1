"""Launch-free process harness (docs/architecture.md): what the commands and tests start nodes with.

Starts node executables (the very files ``ros2 run rebar_planner <exe>`` runs) as child
processes with ``--ros-args``, in an isolated ``ROS_DOMAIN_ID`` with localhost-only
discovery, waits until each is ready (a service or topic appears), and stops them all
(SIGINT, then SIGTERM, then SIGKILL), also when the caller fails. Children are killed by
the kernel if the harness process itself dies (PR_SET_PDEATHSIG), so none is orphaned.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PACKAGE = "rebar_planner"
DOMAIN_ID_RANGE = range(1, 101)  # Fast DDS supports 0..232 on Linux; keep clear of 0 (the default)
_DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "rebar_planner_domains"
_PR_SET_PDEATHSIG = 1

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# Fast DDS 2.14's shared-memory transport can stop delivering to a process that reuses the port of one
# that was killed (eProsima/Fast-DDS#5053, #5469): the harness kills nodes, so its DDS goes over UDP on
# loopback only. A user's own shell keeps its setting.
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")


class HarnessError(RuntimeError):
    """A node did not start, did not become ready, or could not be found; carries its log."""


def find_executable(executable: str, package: str = PACKAGE) -> Path:
    """Locate ``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` does (AMENT_PREFIX_PATH, then sys.prefix)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        if (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package).is_file():
            candidate = Path(prefix) / "lib" / package / executable
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
            raise HarnessError(f"package {package} in {prefix} has no executable {executable!r}")
    raise HarnessError(f"package {package} not found on AMENT_PREFIX_PATH or in {sys.prefix} (run scripts/setup.sh)")


def parameter_argument(name: str, value: Any) -> str:
    """One ``-p name:=value`` argument in the YAML syntax rcl expects."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (list, tuple)):
        text = json.dumps(list(value))
    else:
        text = str(value)
    return f"{name}:={text}"


def ros_arguments(name: str, namespace: str = "", params_file: str | Path | None = None,
                  parameters: dict[str, Any] | None = None, remappings: dict[str, str] | None = None) -> list[str]:
    """``--ros-args`` naming the node, its namespace, its parameter file, then parameters and remappings over it."""
    arguments = ["--ros-args", "-r", f"__node:={name}"]
    if namespace:
        arguments += ["-r", f"__ns:={namespace}"]
    if params_file is not None:
        arguments += ["--params-file", str(params_file)]
    for key, value in (parameters or {}).items():
        arguments += ["-p", parameter_argument(key, value)]
    for source, target in (remappings or {}).items():
        arguments += ["-r", f"{source}:={target}"]
    return arguments


def process_name(name: str, namespace: str = "") -> str:
    """The harness's name of a node process (its log file's stem): ``robotA.grid_map`` in ``/robotA``."""
    return f"{namespace.strip('/').replace('/', '.')}.{name}" if namespace else name


class DomainLease:
    """An exclusive ROS_DOMAIN_ID for this process, held through a lock file until released."""

    def __init__(self, preferred: int | None = None) -> None:
        _DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
        start = preferred if preferred is not None else (os.getpid() % len(DOMAIN_ID_RANGE)) + DOMAIN_ID_RANGE.start
        order = [d for d in DOMAIN_ID_RANGE if d >= start] + [d for d in DOMAIN_ID_RANGE if d < start]
        for domain_id in order:
            fd = os.open(_DOMAIN_LOCK_DIR / f"{domain_id}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.domain_id, self._fd = domain_id, fd
            return
        raise HarnessError(f"every ROS_DOMAIN_ID in {DOMAIN_ID_RANGE} is taken by another harness")

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM when the harness process dies."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class NodeProcess:
    """A started node executable and where its output goes."""

    name: str
    command: list[str]
    log_path: Path
    process: subprocess.Popen
    _log_file: Any = field(repr=False, default=None)

    def alive(self) -> bool:
        return self.process.poll() is None

    def log(self, tail_chars: int = 4000) -> str:
        if self._log_file is not None:
            self._log_file.flush()
        try:
            return self.log_path.read_text(errors="replace")[-tail_chars:]
        except OSError:
            return ""

    def send_signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, sig)

    def stop(self, sigint_timeout_s: float = 5.0, sigterm_timeout_s: float = 3.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL to the node's process group; returns the exit code."""
        for sig, timeout in ((signal.SIGINT, sigint_timeout_s), (signal.SIGTERM, sigterm_timeout_s)):
            if not self.alive():
                break
            self.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout)
        if self.alive():
            self.send_signal(signal.SIGKILL)
            self.process.wait()
        self.send_signal(signal.SIGKILL)  # anything the node left in its group
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        return self.process.returncode


class Harness:
    """Starts and stops node processes in one isolated DDS domain; use as a context manager."""

    def __init__(self, domain_id: int | None = None, log_dir: Path | None = None,
                 env: dict[str, str] | None = None) -> None:
        self._lease = DomainLease(domain_id)
        self.domain_id = self._lease.domain_id
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="rebar_harness_"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = {**os.environ, **(env or {}), "ROS_DOMAIN_ID": str(self.domain_id),
                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1",
                    "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}
        self.env.pop("ROS_STATIC_PEERS", None)
        self.processes: list[NodeProcess] = []
        self._context = None
        self._node = None
        self._executor = None

    # ------------------------------------------------------------ processes

    def start(self, executable: str, name: str | None = None, parameters: dict[str, Any] | None = None,
              params_file: str | Path | None = None, remappings: dict[str, str] | None = None,
              ready_service: str | None = None, ready_topic: str | None = None,
              timeout_s: float = 30.0, extra_args: list[str] | None = None,
              namespace: str = "") -> NodeProcess:
        """Start ``executable`` (in ``namespace``, e.g. ``/robotA``; "" is the root) and wait until
        ``ready_service`` / ``ready_topic`` (fully qualified names) appears, if given."""
        name = name or executable
        command = [str(find_executable(executable)), *(extra_args or []),
                   *ros_arguments(name, namespace, params_file, parameters, remappings)]
        return self.start_command(command, process_name(name, namespace), ready_service, ready_topic, timeout_s)

    def start_command(self, command: list[str], name: str, ready_service: str | None = None,
                      ready_topic: str | None = None, timeout_s: float = 30.0) -> NodeProcess:
        """Start any command (a node script, a test peer) in the harness's domain and wait for it."""
        log_path = self.log_dir / f"{name}.log"
        log_file = open(log_path, "ab")  # noqa: SIM115 - closed in NodeProcess.stop
        process = subprocess.Popen(command, stdout=log_file, stderr=subprocess.STDOUT, env=self.env,
                                   start_new_session=True, preexec_fn=_die_with_parent)
        node = NodeProcess(name, command, log_path, process, log_file)
        self.processes.append(node)
        if ready_service or ready_topic:
            self.wait_ready(node, ready_service, ready_topic, timeout_s)
        return node

    def wait_ready(self, node: NodeProcess, service: str | None, topic: str | None, timeout_s: float) -> None:
        """Block until the service or topic is in the graph; raise with the node's log otherwise."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not node.alive():
                raise HarnessError(f"{node.name} exited with code {node.process.returncode} before it was ready; "
                                   f"log:\n{node.log()}")
            if service and service in dict(self.node.get_service_names_and_types()):
                return
            if topic and self.node.count_publishers(topic) > 0:
                return
            self.spin_once(0.05)
        raise HarnessError(f"{node.name} not ready after {timeout_s} s (waiting for "
                           f"{service or topic}); log:\n{node.log()}")

    def stop(self, node: NodeProcess) -> int:
        code = node.stop()
        if node in self.processes:
            self.processes.remove(node)
        return code

    def close(self) -> None:
        """Stop every child (last started first), then drop the graph node and the domain lease."""
        for node in reversed(list(self.processes)):
            node.stop()
        self.processes.clear()
        if self._node is not None:
            self._executor.shutdown()
            self._node.destroy_node()
            self._context.try_shutdown()
            self._node = self._executor = self._context = None
        self._lease.release()

    def __enter__(self) -> Harness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ a client node in the same domain

    @property
    def node(self):
        """An rclpy node in the harness's domain, for graph queries and test clients."""
        if self._node is None:
            import rclpy
            from rclpy.executors import SingleThreadedExecutor

            self._context = rclpy.Context()
            rclpy.init(context=self._context, domain_id=self.domain_id)
            self._node = rclpy.create_node(f"rebar_harness_{os.getpid()}", context=self._context)
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
        return self._node

    def spin_once(self, timeout_s: float = 0.05) -> None:
        _ = self.node
        self._executor.spin_once(timeout_sec=timeout_s)

    def spin_until(self, predicate, timeout_s: float, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise HarnessError(f"timed out after {timeout_s} s waiting for {what}")
            self.spin_once(0.02)

    def call(self, srv_type, service: str, request, timeout_s: float = 30.0):
        """Call a service from the harness node and return the response."""
        client = self.node.create_client(srv_type, service)
        try:
            self.spin_until(lambda: client.service_is_ready(), timeout_s, f"service {service}")
            future = client.call_async(request)
            self.spin_until(future.done, timeout_s, f"response from {service}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def wait_for_message(self, msg_type, topic: str, qos, timeout_s: float = 30.0, predicate=None):
        """The first message on ``topic`` (optionally the first one that satisfies ``predicate``)."""
        received: list = []

        def keep(msg) -> None:
            if predicate is None or predicate(msg):
                received.append(msg)

        subscription = self.node.create_subscription(msg_type, topic, keep, qos)
        try:
            self.spin_until(lambda: bool(received), timeout_s, f"a message on {topic}")
            return received[0]
        finally:
            self.node.destroy_subscription(subscription)
