"""to_server node: whole-body TO of one mode transition as a service (paper section IV-C).

Subscribes to ``/rebar_grid`` (latched) and serves rebar_msgs_py/srv/SolveTransition on
the service named by the parameter ``service_name`` (default ``solve_transition``). Several
servers may run at once under different node names (``--ros-args -r __node:=...``). A bad
request (NaN, unknown bar, grid fingerprint mismatch, inconsistent modes) is answered with
status INVALID_REQUEST and the reason; it never stops the server. One transition is solved at a
time: a request that arrives meanwhile is answered BUSY at once (no verdict on the transition), so
that its client moves it to another server instead of queueing behind this one. ``/diagnostics``
once a second (wall): answers by status, solve times (median, p99 of the last 200), solves per
minute, internal errors.
"""

from __future__ import annotations

import math
import threading
import time

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rebar_msgs_py.msg import Foothold as FootholdMsg
from rebar_msgs_py.msg import RebarGrid as RebarGridMsg
from rebar_msgs_py.srv import SolveTransition

from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.projection import ProjectionParameters
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.service_stats import ServiceStatistics
from rebar_planner.core.status import TransitionStatus
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.solve import INVALID_REQUEST, SOLVER_FAILURE, TransitionResult, TransitionSolver
from rebar_planner.nodes.conversions import (
    MessageError,
    grid_from_msg,
    mode_from_msg,
    point_msg,
    trajectory_to_msg,
)
from rebar_planner.nodes.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher, diagnostic_status
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.qos import LATCHED, SERVICE_QUEUE_DEPTH, service_qos
from rebar_planner.nodes.spin import run_node


class ToServerNode(Node):
    """Answers SolveTransition requests on the latest grid with one TransitionSolver."""

    def __init__(self) -> None:
        super().__init__("to_server")
        declared = NodeParameters(self)
        service = declared.declare_plain("service_name", "solve_transition",
                                         "SolveTransition service name (relative: remap or set per process)")
        robot_file = declared.declare_plain("robot_file", "", "robot description file; empty: config/robot/go1.yaml")
        queue_depth = declared.declare_plain("service_queue_depth", SERVICE_QUEUE_DEPTH,
                                             "requests (and answers) kept; one is solved, the others answered BUSY",
                                             low=1)
        to_params = declared.declare(TOParameters)
        projection = declared.declare(ProjectionParameters, "projection.")
        declared.refuse_unknown_overrides()
        robot_file = robot_file or None  # None: the shipped Go1
        started = time.perf_counter()
        self.solver = TransitionSolver(RobotModel.from_yaml(robot_file), to_params, projection)
        self.get_logger().info(f"TO problem ready in {time.perf_counter() - started:.1f} s "
                               f"(solver {to_params.solver}, N = {to_params.knots}, T = {to_params.horizon_s} s)")
        self._grid: tuple[RebarGrid, str] | None = None  # the latest grid and its fingerprint, swapped as one
        self._solving = threading.Lock()
        self.create_subscription(RebarGridMsg, "rebar_grid", self._on_grid, LATCHED,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(SolveTransition, service, self._on_request, qos_profile=service_qos(queue_depth),
                            callback_group=ReentrantCallbackGroup())
        self._answers = ServiceStatistics()
        self._internal_errors = 0
        DiagnosticsPublisher(self, self._diagnostics)

    def _on_grid(self, msg: RebarGridMsg) -> None:
        try:
            grid = grid_from_msg(msg)
        except (MessageError, ValueError) as exc:
            self.get_logger().error(f"ignoring the grid on /rebar_grid: {exc}")
            return
        self._grid = grid, msg.fingerprint or grid.fingerprint()  # one assignment: a solve sees both or neither

    def _on_request(self, request: SolveTransition.Request,
                    response: SolveTransition.Response) -> SolveTransition.Response:
        """Solve, or answer BUSY at once while another request is being solved."""
        started = time.perf_counter()
        if not self._solving.acquire(blocking=False):
            response = _busy(response)
        else:
            try:
                response = self._on_solve(request, response)
            finally:
                self._solving.release()
        self._answers.record(TransitionStatus.of(response.status).name, time.perf_counter() - started)
        return response

    def _on_solve(self, request: SolveTransition.Request,
                  response: SolveTransition.Response) -> SolveTransition.Response:
        try:
            grid = self._check_grid(request.grid_fingerprint)
            source, destination = mode_from_msg(request.source, grid), mode_from_msg(request.destination, grid)
            initial_state = list(request.initial_state) or None
            result = self.solver.solve(grid, source, destination, initial_state, seed=int(request.seed),
                                       solver=request.solver or None)
        except (MessageError, ValueError, KeyError) as exc:
            return _invalid(response, str(exc).strip("'\""))
        except Exception as exc:  # a solver fault is an answer, never a crash
            self._internal_errors += 1
            self.get_logger().error(f"transition solve failed: {exc!r}")
            response.success, response.status, response.cost = False, int(SOLVER_FAILURE), math.inf
            response.message = f"internal error: {exc!r}"
            return response
        self.get_logger().info(f"{result.solver}: {result.message} (J = {result.cost:.4g}, "
                               f"{result.solve_time_s:.3f} s)")
        return _fill(response, result, source.family.swing_leg, grid)

    def _check_grid(self, fingerprint: str) -> RebarGrid:
        state = self._grid
        if state is None:
            raise ValueError("no grid received on /rebar_grid yet")
        grid, ours = state
        if fingerprint != ours:
            raise ValueError(f"grid fingerprint mismatch: request {fingerprint!r}, server {ours!r}")
        return grid

    def _diagnostics(self) -> list:
        """Answers by status, solve times and rate; WARN without a grid, ERROR after an internal error."""
        state = self._grid
        level, message = (WARN, "no grid yet") if state is None else (OK, "solving" if self._solving.locked()
                                                                       else "idle")
        if self._internal_errors:
            level, message = ERROR, f"{message}; {self._internal_errors} internal solver errors"
        solves = self._answers.summary()
        return [diagnostic_status(self, "transition solves", level, message, {
            **solves.values(), "internal_errors": self._internal_errors,
            "grid_fingerprint": state[1] if state else "", "solver": self.solver.params.solver})]


def _busy(response: SolveTransition.Response) -> SolveTransition.Response:
    response.success, response.status, response.cost = False, int(TransitionStatus.BUSY), math.inf
    response.landing_coparameter = math.nan
    response.message = "busy: solving another transition"
    return response


def _invalid(response: SolveTransition.Response, message: str) -> SolveTransition.Response:
    response.success, response.status, response.cost = False, int(INVALID_REQUEST), math.inf
    response.landing_coparameter = math.nan
    response.message = f"invalid request: {message}"
    return response


def _fill(response: SolveTransition.Response, result: TransitionResult, swing_leg: str,
          grid: RebarGrid) -> SolveTransition.Response:
    response.success, response.status = bool(result.success), int(result.status)
    response.message, response.cost = result.message, float(result.cost)
    response.landing_coparameter = float(result.landing_coparameter)
    response.iterations, response.solve_time = int(result.iterations), float(result.solve_time_s)
    if result.trajectory is not None:
        response.segment = trajectory_to_msg(result.trajectory, grid.frame_id)
    if result.final_state is not None:
        response.final_state = [float(v) for v in result.final_state]
    if math.isfinite(result.landing_coparameter):
        response.landing = FootholdMsg(leg=swing_leg, bar_id=int(result.landing_bar_id),
                                       coparameter=float(result.landing_coparameter),
                                       position=point_msg(grid.point_on_bar(result.landing_bar_id,
                                                                            result.landing_coparameter)))
    return response


def main(args: list[str] | None = None) -> None:
    # Two threads: one solves, the other answers what arrives meanwhile (BUSY) and takes new grids.
    run_node(ToServerNode, args, executor=lambda: MultiThreadedExecutor(num_threads=2))


if __name__ == "__main__":
    main()
