"""contact_planner node: mode-graph search with experience, trials and plans over the TO servers.

Subscribes ``/rebar_grid`` and ``/torso_path`` (latched). Serves ``/plan``
(rebar_msgs_py/PlanTraversal) and the action ``/accumulate_experience``
(rebar_msgs_py/AccumulateExperience, feedback per trial, cancel after the current
transition). Publishes the latest lead on ``/contact_plan`` and ``/contact_plan/markers``,
a planned trajectory on ``/whole_body_trajectory`` (all latched) and each trial on
``/trial_report``. Transitions go to every SolveTransition server that is up. Experience
lives in an SQLite store that survives restarts and crashes; a trial that reaches the goal
keeps its plan there, and ``/plan`` answers with the best one for the same request (or
re-plans when there is none, or with ``reuse_stored_plans`` false).

Every request gets an answer: the services and the action keep ``service_queue_depth``
requests, stored-plan lookups run concurrently with each other and with a running
accumulation or re-plan (their own read-only store connections), and a request that needs
the planner while another job holds it is answered BUSY at once. ``/diagnostics`` once a
second (wall): /plan answers and trials by status with their times and rates, and the size
of the experience store.
"""

from __future__ import annotations

import math
import sqlite3
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from nav_msgs.msg import Path as PathMsg
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rebar_msgs_py.action import AccumulateExperience
from rebar_msgs_py.msg import ContactPlan, TrialReport, WholeBodyTrajectory
from rebar_msgs_py.msg import RebarGrid as RebarGridMsg
from rebar_msgs_py.srv import PlanTraversal
from visualization_msgs.msg import MarkerArray

from rebar_planner.core.accumulate import (
    END_CANCELLED,
    END_GOAL,
    END_NO_LEAD,
    AccumulateParameters,
    ExperienceAccumulator,
    TrialRecord,
)
from rebar_planner.core.experience import ExperienceParameters
from rebar_planner.core.experience_store import ExperienceKey, ExperienceStore, ExperienceStoreWriteError
from rebar_planner.core.grid import GridError, Pose2D, RebarGrid
from rebar_planner.core.mode_graph import ModeGraphParameters
from rebar_planner.core.modes import Foothold, stance_footholds
from rebar_planner.core.planning import (
    GridPlanner,
    StartStateError,
    default_experience_db,
    plan_from_store,
    plan_query,
)
from rebar_planner.core.reachability import ReachabilityParameters, load_or_fit_reachability
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.search import DiscretePlannerParameters, SearchParameters
from rebar_planner.core.service_stats import ServiceStatistics
from rebar_planner.core.status import PlanStatus
from rebar_planner.core.torso import TorsoPathUnreachable, TorsoPlanner
from rebar_planner.core.trajectory import WholeBodyTrajectory as CoreTrajectory
from rebar_planner.nodes.conversions import (
    MessageError,
    foothold_from_msg,
    grid_from_msg,
    lead_to_msg,
    trajectory_to_msg,
)
from rebar_planner.nodes.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher, diagnostic_status
from rebar_planner.nodes.markers import foothold_markers
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.qos import LATCHED, RELIABLE, SERVICE_QUEUE_DEPTH, action_qos, service_qos
from rebar_planner.nodes.spin import run_node
from rebar_planner.nodes.transition_pool import (
    RETRY_BACKOFF_MAX_S,
    RETRY_BACKOFF_S,
    NoTransitionServer,
    TransitionClientPool,
)

NAN = float("nan")
STORED_ANSWERS_KEPT = 16  # converted stored plans kept for lookups (about 1 MB each), least recently used dropped
BYTES_PER_MB = 1_000_000
BUSY_MESSAGE = "another planning job (an accumulation or a re-plan) is running: retry later; stored plans are served"


@dataclass(frozen=True)
class _StoredAnswer:
    """A stored plan converted once for every lookup that asks for it: its messages and the answer's text."""

    identity: tuple[str, str, int]  # grid fingerprint, query, plan row
    plan: ContactPlan
    trajectory: WholeBodyTrajectory
    message: str


def trial_report_msg(record: TrialRecord) -> TrialReport:
    times = record.to_time_s
    return TrialReport(
        index=record.index, reached_goal=record.reached_goal, search_time=record.search_time_s,
        to_time_min=NAN if times["min"] is None else times["min"],
        to_time_mean=NAN if times["mean"] is None else times["mean"],
        to_time_max=NAN if times["max"] is None else times["max"],
        succeeded=record.succeeded, failed=record.failed, not_attempted=record.not_attempted,
        path_cost=NAN if record.path_cost is None else record.path_cost, lead_length=record.lead_length)


def start_footholds_from_msgs(msgs, grid: RebarGrid) -> tuple[Foothold, ...]:
    """A request's start footholds in leg order: each leg once, known bars, coparameters in [0, 1]; or MessageError."""
    try:
        return stance_footholds([foothold_from_msg(m, grid) for m in msgs])
    except ValueError as exc:
        raise MessageError(f"start_footholds: {exc}") from None


class ContactPlannerNode(Node):
    """Owns the search, the experience store and the trial loop; thin over core/."""

    def __init__(self) -> None:
        super().__init__("contact_planner")
        declared = NodeParameters(self)
        p = declared.declare_plain
        p("robot_file", "", "robot description file; empty: config/robot/go1.yaml")
        p("experience_db", "", "experience store (SQLite); empty: ~/.local/share/rebar_planner/experience.sqlite")
        p("reachability_cache_dir", "", "reachability fit cache; empty: ~/.cache/rebar_planner")
        # Read per request: live.
        p("plan_timeout", 600.0, "PlanTraversal budget when the request gives 0, s", low=0.0, live=True)
        p("plan_attempts", 3, "trials a PlanTraversal may run before it reports the failure", low=1, live=True)
        # Accumulation trials end at the first failed solve, as in the paper.
        p("plan_transition_attempts", 3, "TO solves (fresh seeds) a PlanTraversal tries per transition before its "
          "trial fails", low=1, live=True)
        p("reuse_stored_plans", True, "answer PlanTraversal with the lowest-cost stored plan to the same goal (same "
          "start, same torso-path use); false: always re-plan", live=True)
        p("input_timeout", 10.0, "a request waits this long for a grid or torso path still on its way, s", low=0.0,
          live=True)
        p("solver", "", "TO method requested from the servers; empty: theirs", choices=("", "sqp", "ipopt", "fatrop"))
        p("server_discovery_timeout", 30.0, "wait for a SolveTransition server, s", low=0.0)
        p("transition_timeout", 300.0, "one SolveTransition call, BUSY answers and lost servers retried within, s",
          low=0.0)
        p("transition_retry_backoff_s", RETRY_BACKOFF_S, "first wait when every TO server answered BUSY, s", low=0.0)
        p("transition_retry_backoff_max_s", RETRY_BACKOFF_MAX_S, "the BUSY waits double up to this, s", low=0.0)
        p("service_queue_depth", SERVICE_QUEUE_DEPTH, "requests (and answers) /plan and the action keep", low=1)
        p("experience_db_max_mb", 0.0, "MB the experience store may grow to (0: no cap); beyond it a trial fails as "
          "on a full disk (STORE_ERROR)", low=0.0)
        value = lambda name: self.get_parameter(name).value  # noqa: E731

        self.robot = RobotModel.from_yaml(value("robot_file") or None)
        # The search weights are live: a set applies to the next search; the graph and reachability need a restart.
        self.search_params = DiscretePlannerParameters(
            declared.declare(ReachabilityParameters, "reachability."),
            declared.declare(ModeGraphParameters, "mode_graph."),
            declared.declare(SearchParameters, "search.", on_change=self._on_search_parameters))
        cache = value("reachability_cache_dir") or None
        self.reachability = (load_or_fit_reachability(self.robot, self.search_params.reachability, cache)
                             if cache else load_or_fit_reachability(self.robot, self.search_params.reachability))
        self.experience_params = declared.declare(ExperienceParameters, "experience.")
        trial = declared.declare(AccumulateParameters, "trial.", exclude=("use_torso_path", "run_name"))
        self.cost_max = trial.cost_max  # J_max; the torso-path use and the run name are per request
        declared.refuse_unknown_overrides()
        db = Path(value("experience_db")).expanduser() if value("experience_db") else default_experience_db()
        db.parent.mkdir(parents=True, exist_ok=True)
        max_bytes = int(value("experience_db_max_mb") * BYTES_PER_MB)
        self.store = ExperienceStore(db, max_size_bytes=max_bytes)  # thread-safe: lookups read on their own connections
        if not self.store.writable:
            self.get_logger().error(f"experience store {db} is read-only ({self.store.read_only_reason}): stored "
                                    f"plans are served, every trial fails")
        queue = service_qos(value("service_queue_depth"))
        self.pool = TransitionClientPool(self, value("server_discovery_timeout"), value("transition_timeout"),
                                         value("solver"), value("transition_retry_backoff_s"),
                                         value("transition_retry_backoff_max_s"), queue)
        self._grid: RebarGrid | None = None
        self._grid_key: ExperienceKey | None = None  # the grid's experience key (its fingerprint takes a ms)
        self._planner: GridPlanner | None = None
        self._torso_path: np.ndarray | None = None
        self._state_lock = threading.Lock()
        self._job_lock = threading.Lock()
        self._answers: OrderedDict[tuple[str, str], _StoredAnswer] = OrderedDict()  # (grid, query) -> best plan
        self._answers_lock = threading.Lock()
        self._publish_lock = threading.Lock()
        self._latched: tuple[str, str, int] | None = None  # the stored plan /contact_plan holds now, if one

        inputs = MutuallyExclusiveCallbackGroup()
        jobs = ReentrantCallbackGroup()
        self.create_subscription(RebarGridMsg, "rebar_grid", self._on_grid, LATCHED, callback_group=inputs)
        self.create_subscription(PathMsg, "torso_path", self._on_torso_path, LATCHED, callback_group=inputs)
        self._plan_pub = self.create_publisher(ContactPlan, "contact_plan", LATCHED)
        self._markers_pub = self.create_publisher(MarkerArray, "contact_plan/markers", LATCHED)
        self._trajectory_pub = self.create_publisher(WholeBodyTrajectory, "whole_body_trajectory", LATCHED)
        self._report_pub = self.create_publisher(TrialReport, "trial_report", RELIABLE)
        self.create_service(PlanTraversal, "plan", self._on_plan, qos_profile=queue, callback_group=jobs)
        self._requests = ServiceStatistics()  # /plan answers
        self._trials = ServiceStatistics()  # trials by how they ended
        DiagnosticsPublisher(self, self._diagnostics)
        self._action = ActionServer(self, AccumulateExperience, "accumulate_experience", self._on_accumulate,
                                    goal_callback=self._accept_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
                                    callback_group=jobs, **action_qos(value("service_queue_depth")))

    def _on_search_parameters(self, search: SearchParameters) -> None:
        """A live change of the search weights or budgets: the next search uses them."""
        with self._state_lock:
            self.search_params = replace(self.search_params, search=search)
            if self._planner is not None:
                self._planner.params = self.search_params

    # ------------------------------------------------------------------ inputs

    def _on_grid(self, msg: RebarGridMsg) -> None:
        """A new grid replaces the planner; the same grid again (a restarted grid_map) keeps it and its torso path."""
        try:
            grid = grid_from_msg(msg)
            with self._state_lock:
                if self._grid is not None and self._grid.fingerprint() == grid.fingerprint():
                    self.get_logger().info(f"grid '{grid.name}' again (unchanged): the mode graph is kept")
                    return
            planner = GridPlanner(grid, self.robot, self.search_params, self.reachability)
        except (GridError, MessageError, ValueError) as exc:
            self.get_logger().error(f"ignoring grid '{msg.name}': {exc}")
            return
        with self._state_lock:
            if self._grid is not None and self._grid.fingerprint() != grid.fingerprint():
                self._torso_path = None  # the old grid's; the torso planner sends the new one
            self._grid, self._planner = grid, planner
            self._grid_key = ExperienceKey.of(self.robot.config.name, grid)
        self.get_logger().info(f"grid '{grid.name}' ({grid.fingerprint()[:12]}): mode graph ready")

    def _on_torso_path(self, msg: PathMsg) -> None:
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])
        with self._state_lock:
            self._torso_path = xy if len(xy) >= 2 else None

    def _experience_key(self, grid: RebarGrid) -> ExperienceKey:
        """Whose experience a request on ``grid`` reads: this robot's on that grid."""
        with self._state_lock:
            if grid is self._grid and self._grid_key is not None:
                return self._grid_key
        return ExperienceKey.of(self.robot.config.name, grid)

    def _snapshot(self, need_torso_path: bool = False) -> tuple[RebarGrid | None, GridPlanner | None,
                                                                np.ndarray | None]:
        """Grid, planner and torso path now; waits up to ``input_timeout`` for those still missing."""
        deadline = time.monotonic() + self.get_parameter("input_timeout").value
        while True:
            with self._state_lock:
                state = self._grid, self._planner, self._torso_path
            if (state[0] is not None and (state[2] is not None or not need_torso_path)) \
                    or time.monotonic() > deadline:
                return state
            time.sleep(0.05)

    # ------------------------------------------------------------------ shared trial machinery

    def _accumulator(self, grid: RebarGrid, planner: GridPlanner, torso_path: np.ndarray | None,
                     use_torso_path: bool, run_name: str, seed: int, on_trial, should_stop,
                     transition_attempts: int = 1) -> ExperienceAccumulator:
        key = ExperienceKey.of(self.robot.config.name, grid)
        experience = self.store.load(grid, self.robot.config.name, self.experience_params,
                                     self.robot.nominal_foot_offsets)
        self.pool.reseed(seed)
        solve = planner.consistent_solver(lambda s, d, x: self.pool.solve(grid, s, d, x))

        def first_state_then(source, destination, state):
            if state is None:  # the lead's first transition starts standing on its start footholds
                state = planner.start_state(planner.last_search.lead)
            outcome = solve(source, destination, state)
            for _ in range(transition_attempts - 1):  # each request draws fresh seeds
                if outcome.success or should_stop():
                    break
                outcome = solve(source, destination, state)
            return outcome

        guided = use_torso_path and torso_path is not None

        def report(record: TrialRecord) -> None:
            self._trials.record(record.end, record.search_time_s + sum(record.to_times_s))
            self._publish_lead(grid, planner, guided)
            self._report_pub.publish(trial_report_msg(record))
            on_trial(record)

        return ExperienceAccumulator(
            grid, experience, planner.lead_search(torso_path), first_state_then,
            AccumulateParameters(cost_max=self.cost_max, use_torso_path=use_torso_path, run_name=run_name),
            store=self.store, key=key, on_trial=report, should_stop=should_stop,
            plan_of=lambda trial: planner.stored_plan(trial, guided))

    def _publish_lead(self, grid: RebarGrid, planner: GridPlanner, used_torso_path: bool,
                      lead=None) -> ContactPlan | None:
        """Publish ``lead`` (default: the last search's) on /contact_plan with its markers."""
        result = planner.last_search
        if result is None:
            return None
        msg = lead_to_msg(lead or result.lead, grid, planner.nominal_coms())
        msg.search_time = result.statistics.time_s
        msg.expanded_nodes = result.statistics.expanded_nodes
        msg.used_torso_path = used_torso_path
        return self._publish_plan(msg, grid)

    def _publish_plan(self, msg: ContactPlan, grid: RebarGrid) -> ContactPlan:
        """Stamp ``msg`` and publish it on /contact_plan (latched) with its markers."""
        msg.header.stamp = self.get_clock().now().to_msg()
        with self._publish_lock:
            self._latched = None
            self._plan_pub.publish(msg)
            self._markers_pub.publish(foothold_markers(msg, grid.frame_id))
        return msg

    # ------------------------------------------------------------------ accumulate action

    def _accept_goal(self, goal: AccumulateExperience.Goal) -> GoalResponse:
        if goal.trials == 0 or self._job_lock.locked():
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_accumulate(self, goal_handle) -> AccumulateExperience.Result:
        goal = goal_handle.request
        grid, planner, torso_path = self._snapshot(goal.use_torso_path)
        result = AccumulateExperience.Result(first_success_trial=-1)
        if not self._job_lock.acquire(blocking=False):
            goal_handle.abort()
            result.message = "another planning job is running"
            return result
        try:
            run_name = "torso" if goal.use_torso_path else "no_torso"
            if grid is None:
                goal_handle.abort()
                result.message = "no grid received on /rebar_grid"
                return result
            if goal.use_torso_path and torso_path is None:
                goal_handle.abort()
                result.message = "no torso path received on /torso_path"
                return result

            def feedback(record: TrialRecord) -> None:
                goal_handle.publish_feedback(AccumulateExperience.Feedback(report=trial_report_msg(record),
                                                                           trials_completed=record.index + 1))

            accumulator = self._accumulator(grid, planner, torso_path, goal.use_torso_path, run_name, goal.seed,
                                            feedback,
                                            lambda: goal_handle.is_cancel_requested or not self.context.ok())
            outcome = accumulator.run(goal.trials)
            records = self.store.trials(accumulator.key, run_name)
            first = next((r["index"] for r in records if r["reached_goal"]), -1)
            result.trials_completed = len(records)
            result.first_success_trial = first
            result.success = first >= 0
            result.message = (f"{len(outcome.trials)} trials this call ({outcome.stopped}); "
                              f"{len(records)} in run '{run_name}'; first success: {first if first >= 0 else 'none'}")
            if outcome.stopped == END_CANCELLED:
                goal_handle.canceled()
            else:
                goal_handle.succeed()
        except (NoTransitionServer, StartStateError) as exc:
            goal_handle.abort()
            result.message = str(exc)
        except ExperienceStoreWriteError as exc:  # the trial that could not be kept is not counted
            goal_handle.abort()
            result.message = f"trial not recorded: {exc}"
            self.get_logger().error(result.message)
        finally:
            self._job_lock.release()
        self.get_logger().info(f"accumulation: {result.message}")
        return result

    def destroy_node(self) -> None:
        self.store.close()
        super().destroy_node()

    # ------------------------------------------------------------------ plan service

    def _on_plan(self, request: PlanTraversal.Request, response: PlanTraversal.Response) -> PlanTraversal.Response:
        """Answer from the store when it holds a plan, else re-plan, or BUSY at once while another job runs."""
        started = time.monotonic()
        response = self._answer_plan(request, response, started)
        self._requests.record(PlanStatus.of(response.status).name, time.monotonic() - started)
        return response

    def _answer_plan(self, request: PlanTraversal.Request, response: PlanTraversal.Response,
                     started: float) -> PlanTraversal.Response:
        grid, planner, torso_path = self._snapshot(request.use_torso_path and request.use_grid_poses)
        status, message = self._validate(request, grid)
        if status == PlanStatus.OK:
            status, message = self._check_inputs(request, grid, torso_path)
        if status != PlanStatus.OK:
            return _failed(response, status, message)
        if self.get_parameter("reuse_stored_plans").value:
            stored = self._stored_answer(request, grid)
            if stored is not None:
                return self._respond_stored(response, stored, grid)
        if not self._job_lock.acquire(blocking=False):
            return _failed(response, PlanStatus.BUSY, BUSY_MESSAGE)
        try:
            return self._plan(request, response, grid, planner, torso_path, started)
        finally:
            self._job_lock.release()

    def _validate(self, request: PlanTraversal.Request, grid: RebarGrid | None) -> tuple[PlanStatus, str]:
        if grid is None:
            return PlanStatus.NO_GRID, "no grid received on /rebar_grid yet"
        poses = [] if request.use_grid_poses else [("start", request.start), ("goal", request.goal)]
        if request.start_footholds:
            poses = [(name, pose) for name, pose in poses if name != "start"]  # the footholds are the start
            try:
                start_footholds_from_msgs(request.start_footholds, grid)
            except MessageError as exc:
                return PlanStatus.INVALID_REQUEST, str(exc)
        numbers = {"timeout": request.timeout, **{f"{name}.{axis}": getattr(pose, axis)
                                                  for name, pose in poses for axis in ("x", "y", "theta")}}
        bad = [f"{field} = {value}" for field, value in numbers.items() if not math.isfinite(value)]
        if request.timeout < 0.0:
            bad.append(f"timeout = {request.timeout} (negative)")
        if bad:
            return PlanStatus.INVALID_REQUEST, f"invalid number in the request: {', '.join(bad)}"
        lo, hi = grid.extent()
        for name, pose in poses:
            if not (lo[0] <= pose.x <= hi[0] and lo[1] <= pose.y <= hi[1]):
                return PlanStatus.INVALID_REQUEST, f"{name} ({pose.x}, {pose.y}) is off the mat"
        return PlanStatus.OK, ""

    def _check_inputs(self, request: PlanTraversal.Request, grid: RebarGrid,
                      torso_path: np.ndarray | None) -> tuple[PlanStatus, str]:
        """NO_EXPERIENCE without stored attempts; NO_GRID without the torso path a grid-pose request asks for."""
        if not self.store.has_experience(self._experience_key(grid)):
            return (PlanStatus.NO_EXPERIENCE,
                    f"no experience yet for grid '{grid.name}': run the accumulate_experience action")
        if request.use_grid_poses and request.use_torso_path and torso_path is None:
            return PlanStatus.NO_GRID, "no torso path on /torso_path yet"
        return PlanStatus.OK, ""

    # ------------------------------------------------------------------ stored plans

    def _stored_answer(self, request: PlanTraversal.Request, grid: RebarGrid) -> _StoredAnswer | None:
        """The best stored plan for the request, converted once per plan (None: the store holds none)."""
        key = self._experience_key(grid)
        start, goal = ((grid.start, grid.goal) if request.use_grid_poses else
                       (Pose2D(request.start.x, request.start.y, request.start.theta),
                        Pose2D(request.goal.x, request.goal.y, request.goal.theta)))
        footholds = start_footholds_from_msgs(request.start_footholds, grid) if request.start_footholds else None
        query = plan_query(start, goal, request.use_torso_path, footholds, grid)
        row = self.store.best_plan_id(key, query)
        if row is None:
            return None
        with self._answers_lock:  # one conversion per plan; the lookups after it share the messages
            cached = self._answers.get((key.grid, query))
            if cached is None or cached.identity[2] != row:
                cached = self._convert_stored(key, query, grid, request.use_torso_path)
                if cached is None:
                    return None
                self._answers[(key.grid, query)] = cached
            self._answers.move_to_end((key.grid, query))
            while len(self._answers) > STORED_ANSWERS_KEPT:
                self._answers.popitem(last=False)
        return cached

    def _convert_stored(self, key: ExperienceKey, query: str, grid: RebarGrid,
                        used_torso_path: bool) -> _StoredAnswer | None:
        stored = self.store.best_plan(key, query)
        if stored is None:
            return None
        lead, coms, trajectory = plan_from_store(stored)
        plan = lead_to_msg(lead, grid, coms)
        plan.used_torso_path = used_torso_path
        plan.header.stamp = self.get_clock().now().to_msg()
        trajectory_msg = trajectory_to_msg(trajectory, grid.frame_id)
        trajectory_msg.header.stamp = plan.header.stamp
        return _StoredAnswer((key.grid, query, stored.id), plan, trajectory_msg,
                             f"stored plan of trial {stored.trial_index} (run '{stored.run}'): "
                             f"{len(lead.modes)} modes, cost {stored.cost:.4g}")

    def _respond_stored(self, response: PlanTraversal.Response, stored: _StoredAnswer,
                        grid: RebarGrid) -> PlanTraversal.Response:
        """Latch the stored plan unless /contact_plan already holds it, and answer with it."""
        with self._publish_lock:
            if self._latched != stored.identity:
                self._plan_pub.publish(stored.plan)
                self._markers_pub.publish(foothold_markers(stored.plan, grid.frame_id))
                self._trajectory_pub.publish(stored.trajectory)
                self._latched = stored.identity
        response.success, response.status, response.message = True, int(PlanStatus.OK), stored.message
        response.plan, response.trajectory = stored.plan, stored.trajectory
        return response

    # ------------------------------------------------------------------ re-planning

    def _plan(self, request, response, grid: RebarGrid, planner: GridPlanner, torso_path, started: float):
        """Re-plan: up to ``plan_attempts`` trials within the request's budget (holds the job lock)."""
        if request.start_footholds or not request.use_grid_poses:
            try:
                planner = self._request_planner(request, grid)
            except MessageError as exc:
                return _failed(response, PlanStatus.INVALID_REQUEST, str(exc))
            start, goal = planner.graph.torso_start, planner.goal_pose or grid.goal
            torso_path = None
            if request.use_torso_path:
                try:
                    torso_path = TorsoPlanner(grid).plan(start.xy, goal.xy).points_xy
                except TorsoPathUnreachable as exc:
                    return _failed(response, PlanStatus.GOAL_UNREACHABLE, str(exc))
        budget = request.timeout or self.get_parameter("plan_timeout").value
        deadline = started + budget
        accumulator = self._accumulator(grid, planner, torso_path, request.use_torso_path, "plan", 0,
                                        lambda record: None, lambda: time.monotonic() > deadline,
                                        max(1, int(self.get_parameter("plan_transition_attempts").value)))
        last = "no attempt"
        try:
            for _ in range(max(1, int(self.get_parameter("plan_attempts").value))):
                trial = accumulator.run_trial(accumulator.next_index())
                if trial.record.end == END_GOAL:
                    return self._planned(response, grid, planner, trial, request.use_torso_path)
                last = trial.record.message
                if trial.record.end == END_NO_LEAD:
                    return _failed(response, PlanStatus.GOAL_UNREACHABLE, last)
                if time.monotonic() > deadline or trial.record.end == END_CANCELLED:
                    return _failed(response, PlanStatus.TIMEOUT, f"no plan within {budget:.0f} s: {last}")
        except (NoTransitionServer, StartStateError) as exc:
            return _failed(response, PlanStatus.SOLVER_FAILURE, str(exc))
        except ExperienceStoreWriteError as exc:
            self.get_logger().error(f"plan: trial not recorded: {exc}")
            return _failed(response, PlanStatus.STORE_ERROR, f"trial not recorded: {exc}")
        return _failed(response, PlanStatus.SOLVER_FAILURE, last)

    def _request_planner(self, request: PlanTraversal.Request, grid: RebarGrid) -> GridPlanner:
        """A planner from the request's start (its footholds, else its pose) to its goal (or the grid's)."""
        goal = None if request.use_grid_poses else Pose2D(request.goal.x, request.goal.y, request.goal.theta)
        if not request.start_footholds:
            start = Pose2D(request.start.x, request.start.y, request.start.theta)
            return GridPlanner(grid, self.robot, self.search_params, self.reachability, start, goal)
        footholds = start_footholds_from_msgs(request.start_footholds, grid)
        try:
            return GridPlanner(grid, self.robot, self.search_params, self.reachability, goal_pose=goal,
                               start_footholds=footholds)
        except ValueError as exc:  # a foothold the mode graph does not allow: near an obstacle or crossing, or reach
            raise MessageError(f"start_footholds: {exc}") from None

    def _planned(self, response, grid: RebarGrid, planner: GridPlanner, trial, used_torso_path: bool):
        plan = self._publish_lead(grid, planner, used_torso_path, planner.executed_lead(trial.lead, trial.segments))
        return self._respond(response, grid, plan, CoreTrajectory.concatenate(trial.segments),
                             f"planned {len(trial.lead.modes)} modes, cost {trial.record.path_cost:.4g}")

    def _respond(self, response, grid: RebarGrid, plan: ContactPlan, trajectory: CoreTrajectory, message: str):
        """Publish the plan (latched) and its trajectory, and fill the successful response."""
        msg = trajectory_to_msg(trajectory, grid.frame_id)
        msg.header.stamp = plan.header.stamp
        with self._publish_lock:
            self._trajectory_pub.publish(msg)
        response.success, response.status, response.message = True, int(PlanStatus.OK), message
        response.plan, response.trajectory = plan, msg
        return response


    def _diagnostics(self) -> list:
        """The grid, whether a job runs, /plan answers and trials (by status, times, rate) and the store's size."""
        with self._state_lock:
            grid = self._grid
        level, message = (WARN, "no grid yet") if grid is None else (
            OK, "planning" if self._job_lock.locked() else "idle")
        values: dict[str, object] = {"grid": grid.name if grid else "", "job_running": self._job_lock.locked()}
        try:
            values.update({f"store_{table}": n for table, n in self.store.counts().items()})
            values["store_bytes"] = self.store.path.stat().st_size
        except (sqlite3.Error, OSError) as exc:
            level, message = ERROR, f"experience store unreadable: {exc}"
        return [diagnostic_status(self, "plan requests", level, message, self._requests.summary().values()),
                diagnostic_status(self, "trials", level, message, self._trials.summary().values()),
                diagnostic_status(self, "experience store", level, message, values)]


def _failed(response: PlanTraversal.Response, status: PlanStatus, message: str) -> PlanTraversal.Response:
    """A response without a plan: ``status`` and why."""
    response.success, response.status, response.message = False, int(status), message
    return response


def main(args: list[str] | None = None) -> None:
    run_node(ContactPlannerNode, args, executor=lambda: MultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    main()
