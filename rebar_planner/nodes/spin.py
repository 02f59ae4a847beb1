"""The one ``main`` every node executable shares: init, build, spin, clean up."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, *,
             executor: Callable[[], Executor] = SingleThreadedExecutor,
             startup_errors: tuple[type[Exception], ...] = (),
             until: Callable[[Node], Future | None] | None = None) -> None:
    """Spin the node until Ctrl-C or shutdown (or ``until(node)`` completes), then destroy it.

    An exception of ``startup_errors`` while building the node is logged as one line and the
    process exits with code 1, as a bad parameter should end a node. A Ctrl-C that arrives
    while the node is still being built ends it cleanly too.
    """
    rclpy.init(args=args)
    try:
        node = make_node()
    except startup_errors as exc:
        rclpy.logging.get_logger("rebar_planner").error(f"cannot start: {exc}")
        _shutdown()
        sys.exit(1)
    except (KeyboardInterrupt, ExternalShutdownException):
        _shutdown()
        return
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT shut the context down while the node was still being built: a clean stop.
        _shutdown()
        return
    spinner = executor()
    spinner.add_node(node)
    try:
        future = until(node) if until is not None else None
        if future is None:
            spinner.spin()
        else:
            spinner.spin_until_future_complete(future)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        spinner.shutdown()
        node.destroy_node()
        _shutdown()


def _shutdown() -> None:
    """``rclpy.try_shutdown``, which can still find the context shut by a concurrent SIGINT handler."""
    try:
        rclpy.try_shutdown()
    except RCLError:
        if rclpy.ok():
            raise
