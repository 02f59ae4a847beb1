"""Execution in the simulator, harness side: what `rebar demo` runs after planning (docs/architecture.md).

Starts the MuJoCo ``sim`` node (lockstep) and the ``controller`` node (sim time) for a grid,
resets the robot to the plan's own first knot (the sim's ``reset_configuration`` parameter) and
holds it there for a moment (or, optionally, resets it to the grid's start and stands it up),
sends the planned WholeBodyTrajectory through the controller's ``execute_trajectory`` action,
follows its feedback, stops the
controller, and turns the measured ``/odom`` and ``/joint_states`` into the tracking numbers
of core/tracking.py (base RMS, landing errors; paper Fig. 8c). The outcome is typed (the action
result's ``code``, core/control/outcome.py StopCode), and a fall is judged twice: by the controller
on its estimate, and here on the measured ground truth with the controller's own limits
(core/control/fall.py), so that a run that fell is never reported as tracked to its end. The
recorder node is started here too, so that one bag holds the whole run.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rebar_planner import stacks
from rebar_planner.core.control.controller import CONTROLLER_NODE_PARAMETERS, ControllerParameters
from rebar_planner.core.control.fall import FallEvent, FallLimits, first_fall
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.control.reference import held_end, held_start
from rebar_planner.core.geometry import line_distance_xy, point_segment_distance
from rebar_planner.core.grid import RebarGrid
from rebar_planner.core.modes import LEGS
from rebar_planner.core.params_file import load_parameters
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.tracking import TrackingReport, tracking_report
from rebar_planner.core.trajectory import WholeBodyTrajectory
from rebar_planner.harness import Harness, HarnessError, NodeProcess, find_executable, process_name, ros_arguments
from rebar_planner.paths import node_params_file

SIM_RESET_SERVICE = stacks.qualified("", stacks.SIM_READY_SERVICE)  # /sim/reset at the root
SIM_SET_PARAMETERS_SERVICE = "/sim/set_parameters"
SIM_MUTE_SERVICE = "/sim/mute_sensors"
STAND_SERVICE = stacks.qualified("", stacks.CONTROLLER_READY_SERVICE)  # /stand
STOP_SERVICE = "/stop"
EXECUTE_ACTION = "/execute_trajectory"


class ExecutionError(RuntimeError):
    """A part of the execution failed; the message names the part and the reason."""


class ServiceRefused(ExecutionError):
    """A Trigger service answered, with success false (the node is up but cannot do it now)."""


@dataclass(frozen=True)
class ExecutionParameters:
    """How the run in the simulator is staged and judged (times in sim seconds unless named wall)."""

    start_at_first_knot: bool = True  # reset to the plan's first configuration (False: grid start, stand up)
    first_knot_hold_s: float = 1.0  # the first knot held, all feet in stance, before the planned motion
    last_knot_hold_s: float = 0.5  # the last knot held after it: a TO plan touches down on its last knot
    stand_settle_s: float = 2.0  # stand-up before the trajectory starts (the controller's stand-up and settle)
    reset_settle_s: float = 0.05  # sim time after the reset before standing up or holding the first knot
    contact_tolerance_m: float = 0.0005  # a foot closer than this to a bar's surface (or the floor) is in contact
    start_timeout_wall_s: float = 90.0  # per node start
    service_timeout_wall_s: float = 30.0
    sim_time_factor_wall: float = 40.0  # wall seconds allowed per sim second before the run is given up
    min_run_timeout_wall_s: float = 60.0
    max_run_timeout_wall_s: float = math.inf  # a caller's own time budget
    lockstep: bool = True  # False: the sim runs in real time at its real_time_factor parameter

    def wall_timeout_s(self, sim_duration_s: float) -> float:
        """Wall seconds to wait for ``sim_duration_s`` of simulated time."""
        return min(max(self.min_run_timeout_wall_s, self.sim_time_factor_wall * sim_duration_s),
                   self.max_run_timeout_wall_s)


@dataclass
class MeasuredRun:
    """The robot as measured during the trajectory, on the reference's time axis (s from its start)."""

    time_s: np.ndarray  # (K,)
    base_position: np.ndarray  # (K, 3) m
    base_quat: np.ndarray  # (K, 4) xyzw
    foot_positions: np.ndarray  # (K, 4, 3) m
    measured_contact: np.ndarray  # (K, 4) bool
    reference_base_position: np.ndarray  # (K, 3)
    reference_base_quat: np.ndarray  # (K, 4)
    reference_foot_positions: np.ndarray  # (K, 4, 3)
    planned_contact: np.ndarray  # (K, 4) bool


@dataclass
class ExecutionResult:
    """What the controller said and what was measured."""

    success: bool  # tracked to its end (code SUCCEEDED) and the measured base did not fall
    message: str
    base_position_rms_m: float | None = None  # the controller's own figure (action result)
    # How the run ended: the action result's code, TIMEOUT or REJECTED from this side, FELL where the controller
    # reported success but the measured base fell.
    code: StopCode = StopCode.UNKNOWN
    fell: bool = False  # the controller detected a fall, or the measured base fell (measured_fall)
    measured_fall: FallEvent | None = None  # the first measured sample beyond the fall limits, on the reference clock
    feedback: list[tuple[float, float]] = field(default_factory=list)  # (time_from_start s, base error m)
    start_foot_offset_m: float | None = None  # largest distance of a foot from the plan's first knot at its start
    start_base_offset_m: float | None = None  # distance of the base from the plan's first knot when it starts
    tracking: TrackingReport | None = None
    measured: MeasuredRun | None = None
    wall_time_s: float = 0.0
    trajectory_duration_s: float = 0.0
    real_time: bool = False  # the sim ran in real time (an overrun is then a missed tick)
    loop: dict = field(default_factory=dict)  # the controller's ticks, skipped_ticks, overrun_ticks, ... (action)

    @property
    def missed_ticks(self) -> int | None:
        """Control periods without a timely command: skipped ones, and in real time the overruns too."""
        if not self.loop:
            return None
        return self.loop["skipped_ticks"] + (self.loop["overrun_ticks"] if self.real_time else 0)

    def to_dict(self) -> dict:
        return {
            "success": self.success, "message": self.message, "base_position_rms_m": self.base_position_rms_m,
            "code": int(self.code), "code_name": self.code.name, "fell": self.fell,
            "measured_fall": self.measured_fall.describe() if self.measured_fall is not None else None,
            "start_foot_offset_m": self.start_foot_offset_m, "start_base_offset_m": self.start_base_offset_m,
            "wall_time_s": self.wall_time_s,
            "trajectory_duration_s": self.trajectory_duration_s, "feedback_messages": len(self.feedback),
            "tracking": self.tracking.to_dict() if self.tracking is not None else None,
            "real_time": self.real_time, "loop": self.loop, "missed_ticks": self.missed_ticks,
        }


# ----------------------------------------------------------------------------- starting nodes

def package_source_root() -> Path:
    """The directory that holds the imported ``rebar_planner`` package (for ``python -m`` children)."""
    import rebar_planner

    return Path(rebar_planner.__file__).resolve().parents[1]


def start_spec(harness: Harness, spec: stacks.NodeSpec, timeout_s: float) -> NodeProcess:
    """Start ``spec`` as ``ros2 run`` would; the source module (``python -m``) until setup.sh installs it."""
    try:
        find_executable(spec.executable)
    except HarnessError:
        command = [sys.executable, "-m", f"rebar_planner.nodes.{spec.executable}",
                   *ros_arguments(spec.name, spec.namespace, spec.params_file, spec.parameters)]
        return harness.start_command(command, process_name(spec.name, spec.namespace), spec.ready_service_name,
                                     spec.ready_topic_name, timeout_s)
    return stacks.start(harness, spec, timeout_s)


def start_recorder(harness: Harness, bag_dir: Path, timeout_s: float = 60.0,
                   params_dir: Path | None = None, namespace: str = "") -> NodeProcess:
    """The recorder node writing every project topic (its recorder.yaml) into the new rosbag2 ``bag_dir``."""
    return start_spec(harness, stacks.recorder_node(bag_dir, params_dir, namespace), timeout_s)


def stop_node(harness: Harness, node: NodeProcess) -> int:
    """SIGINT first (the recorder closes its bag on it), as the harness does."""
    return harness.stop(node)


def start_execution_nodes(harness: Harness, grid_file: Path | None = None,
                          params: ExecutionParameters | None = None, params_dir: Path | None = None,
                          namespace: str = "") -> None:
    """grid_map (when ``grid_file`` is given), sim in lockstep and controller on sim time, each with its file of
    ``params_dir`` where there is one; raise naming the one that did not come up."""
    p = params or ExecutionParameters()
    for spec in stacks.execution_nodes(grid_file, p.lockstep, params_dir, namespace):
        try:
            start_spec(harness, spec, p.start_timeout_wall_s)
        except HarnessError as exc:
            raise ExecutionError(f"{spec.name} did not start: {str(exc).splitlines()[0]} "
                                 f"(log in {harness.log_dir})") from None


# ----------------------------------------------------------------------------- measuring

class StateLog:
    """Every /odom and /joint_states message of the run, keyed by their (shared) sim stamp."""

    def __init__(self, harness: Harness) -> None:
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        from rebar_planner.nodes.qos import SENSOR

        self.odom: dict[int, tuple] = {}
        self.joints: dict[int, tuple] = {}
        self.latest_s = -np.inf
        self._subs = [harness.node.create_subscription(Odometry, "/odom", self._on_odom, SENSOR),
                      harness.node.create_subscription(JointState, "/joint_states", self._on_joints, SENSOR)]
        self._harness = harness

    @staticmethod
    def _ns(stamp) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    def _on_odom(self, msg) -> None:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        self.odom[self._ns(msg.header.stamp)] = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
        self.latest_s = self._ns(msg.header.stamp) * 1e-9  # the newest, not the largest: a reset restarts at 0

    def _on_joints(self, msg) -> None:
        self.joints[self._ns(msg.header.stamp)] = (list(msg.name), tuple(msg.position))

    def clear(self) -> None:
        self.odom.clear()
        self.joints.clear()
        self.latest_s = -np.inf

    def configurations(self, joint_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Sim times (K,) s and pinocchio configurations (K, nq) where both messages of a stamp arrived."""
        stamps = sorted(set(self.odom) & set(self.joints))
        qs = []
        for s in stamps:
            names, position = self.joints[s]
            order = [names.index(n) for n in joint_names]
            qs.append(np.concatenate([self.odom[s], np.asarray(position)[order]]))
        return np.asarray(stamps, dtype=float) * 1e-9, np.asarray(qs, dtype=float).reshape(len(stamps), -1)

    def close(self) -> None:
        for sub in self._subs:
            self._harness.node.destroy_subscription(sub)


def measured_contacts(grid: RebarGrid, feet: np.ndarray, foot_radius_m: float, tolerance_m: float) -> np.ndarray:
    """(K, 4) bool: a foot centre within ``tolerance_m`` of touching a bar (cylinder) or the floor (z = 0)."""
    starts = np.array([b.start for b in grid.bars])
    ends = np.array([b.end for b in grid.bars])
    radii = np.array([0.5 * b.diameter_m for b in grid.bars])
    points = feet.reshape(-1, 3)
    gap = point_segment_distance(points[:, None, :], starts, ends) - radii[None, :] - foot_radius_m
    on_bar = gap.min(axis=1) <= tolerance_m
    on_floor = points[:, 2] - foot_radius_m <= tolerance_m
    return (on_bar | on_floor).reshape(feet.shape[:-1])


def _interpolate(t: np.ndarray, knots_t: np.ndarray, values: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(knots_t), -1)
    out = np.column_stack([np.interp(t, knots_t, flat[:, i]) for i in range(flat.shape[1])])
    return out.reshape((len(t), *values.shape[1:]))


def measured_run(trajectory: WholeBodyTrajectory, robot: RobotModel, grid: RebarGrid, sim_times_s: np.ndarray,
                 configurations: np.ndarray, start_s: float, tolerance_m: float) -> MeasuredRun:
    """The samples taken while the reference ran (``start_s`` = sim time of its first knot) against it."""
    knots_t = trajectory.time_s - trajectory.time_s[0]
    t = sim_times_s - start_s
    inside = (t >= 0.0) & (t <= knots_t[-1])
    t, qs = t[inside], configurations[inside]
    if len(t) == 0:
        raise ExecutionError("no robot state was received while the trajectory ran")
    feet = np.array([robot.foot_positions(q) for q in qs]).reshape(len(t), 4, 3)
    ref_quat = _interpolate(t, knots_t, trajectory.base_pose[:, 3:7])
    ref_quat /= np.linalg.norm(ref_quat, axis=1, keepdims=True)
    last_knot = np.clip(np.searchsorted(knots_t, t, side="right") - 1, 0, len(knots_t) - 1)
    return MeasuredRun(
        time_s=t, base_position=qs[:, 0:3], base_quat=qs[:, 3:7], foot_positions=feet,
        measured_contact=measured_contacts(grid, feet, robot.config.foot_radius_m, tolerance_m),
        reference_base_position=_interpolate(t, knots_t, trajectory.base_pose[:, 0:3]),
        reference_base_quat=ref_quat,
        reference_foot_positions=_interpolate(t, knots_t, trajectory.foot_positions),
        planned_contact=np.asarray(trajectory.contact, dtype=bool)[last_knot])


def landing_bar(grid: RebarGrid, planned_foot: np.ndarray, foot_radius_m: float) -> int:
    """The bar a planned foot centre rests on (RebarGrid.bar_under)."""
    return grid.bar_under(planned_foot, foot_radius_m)


def report_of(run: MeasuredRun, grid: RebarGrid, foot_radius_m: float) -> TrackingReport:
    """core.tracking's report, each landing judged against the bar its planned foothold rests on."""
    report = tracking_report(run.time_s, run.base_position, run.base_quat, run.reference_base_position,
                             run.reference_base_quat, run.foot_positions, run.reference_foot_positions,
                             run.planned_contact, run.measured_contact, grid)
    landings = []
    for landing in report.landings:
        leg = LEGS.index(landing.leg)
        planned = run.reference_foot_positions[int(np.argmin(np.abs(run.time_s - landing.planned_time_s))), leg]
        touchdown = run.foot_positions[int(np.argmin(np.abs(run.time_s - landing.touchdown_time_s))), leg]
        bar = grid.bar(landing_bar(grid, planned, foot_radius_m))
        landings.append(replace(landing, bar_id=bar.id,
                                lateral_error_m=float(line_distance_xy(touchdown, bar.start, bar.end))))
    return replace(report, landings=tuple(landings))


def controller_fall_limits(params_dir: Path | None = None) -> FallLimits:
    """The controller's fall limits from the parameter file it is started with (start_node's choice for
    ``params_dir``), else the core defaults: the measured base is judged by the controller's own limits."""
    path = node_params_file("controller", params_dir)
    params = load_parameters(ControllerParameters, path, ignore=CONTROLLER_NODE_PARAMETERS) if path is not None \
        else ControllerParameters()
    return params.fall_limits


def judge_measured_fall(result: ExecutionResult, run: MeasuredRun, limits: FallLimits) -> None:
    """Mark ``result`` fallen when the measured base broke a fall limit; a reported success becomes FELL."""
    fall = first_fall(run.time_s, run.base_position, run.base_quat, run.reference_base_position,
                      run.reference_base_quat, limits)
    if fall is None:
        return
    result.measured_fall, result.fell = fall, True
    if result.code == StopCode.SUCCEEDED:
        result.code, result.success = StopCode.FELL, False
        result.message += f"; but the measured base fell {fall.describe()}"


# ----------------------------------------------------------------------------- the run

def _trigger(harness: Harness, service: str, timeout_s: float) -> str:
    from std_srvs.srv import Trigger

    try:
        response = harness.call(Trigger, service, Trigger.Request(), timeout_s=timeout_s)
    except HarnessError as exc:
        raise ExecutionError(f"{service}: {exc}") from None
    if not response.success:
        raise ServiceRefused(f"{service} refused: {response.message}")
    return response.message


def _set_reset_configuration(harness: Harness, configuration: np.ndarray | list[float], timeout_s: float) -> None:
    """Set the sim's ``reset_configuration`` parameter (empty: the grid start) through its parameter service."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    value = [float(x) for x in configuration]
    request = SetParameters.Request(parameters=[
        Parameter("reset_configuration", Parameter.Type.DOUBLE_ARRAY, value).to_parameter_msg()])
    try:
        response = harness.call(SetParameters, SIM_SET_PARAMETERS_SERVICE, request, timeout_s=timeout_s)
    except HarnessError as exc:
        raise ExecutionError(f"{SIM_SET_PARAMETERS_SERVICE}: {exc}") from None
    if not response.results or not response.results[0].successful:
        reason = response.results[0].reason if response.results else "no result"
        raise ExecutionError(f"the sim refused reset_configuration ({len(value)} values): {reason}")


def _reset_sim(harness: Harness, timeout_s: float) -> str:
    """``/sim/reset``, retried while the sim is up but has not got the latched grid yet."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return _trigger(harness, SIM_RESET_SERVICE, timeout_s)
        except ServiceRefused:  # up, but without the latched grid yet; any other error is final
            if time.monotonic() > deadline:
                raise
            retry_at = time.monotonic() + 0.2
            harness.spin_until(lambda at=retry_at: time.monotonic() > at, 5.0, "a retry of the sim reset")


def _mute_sensors(harness: Harness, muted: bool, timeout_s: float) -> None:
    from std_srvs.srv import SetBool

    try:
        response = harness.call(SetBool, SIM_MUTE_SERVICE, SetBool.Request(data=muted), timeout_s=timeout_s)
    except HarnessError as exc:
        raise ExecutionError(f"{SIM_MUTE_SERVICE}: {exc}") from None
    if not response.success:
        raise ExecutionError(f"{SIM_MUTE_SERVICE} refused: {response.message}")


def reset_sim(harness: Harness, on_reset: Callable[[], None] = lambda: None, timeout_s: float = 30.0,
              flush_wall_s: float = 0.2) -> str:
    """Reset the lockstep sim with its sensors muted, so that no state from before the reset passes for one
    after it: muted, it publishes no state, the controller sends no command, and it does not step. States
    still in flight are delivered for ``flush_wall_s`` (wall), then the reset, then ``on_reset()`` (forget
    what was logged), then the sensors again. The sim's answer to the reset is returned."""
    _mute_sensors(harness, True, timeout_s)
    try:
        flushed_at = time.monotonic() + flush_wall_s
        harness.spin_until(lambda: time.monotonic() > flushed_at, flush_wall_s + 5.0, "states in flight")
        message = _reset_sim(harness, timeout_s)
        on_reset()
    finally:
        _mute_sensors(harness, False, timeout_s)
    return message


def wait_sim_time(harness: Harness, log: StateLog, time_s: float, timeout_s: float, what: str) -> None:
    try:
        harness.spin_until(lambda: log.latest_s >= time_s, timeout_s, f"sim time {time_s:.2f} s ({what})")
    except HarnessError as exc:
        raise ExecutionError(f"{exc}; is the sim stepping? (logs in {harness.log_dir})") from None


def execute_trajectory(harness: Harness, trajectory: WholeBodyTrajectory, grid: RebarGrid, robot: RobotModel,
                       params: ExecutionParameters | None = None,
                       on_feedback: Callable[[float, float], None] | None = None,
                       fall_limits: FallLimits | None = None, from_current_state: bool = False) -> ExecutionResult:
    """Reset, hold the first knot (or stand), track ``trajectory`` to its end, stop; the nodes must be up.

    ``from_current_state``: no reset and no hold; ``trajectory`` must start where the robot stands (a recovery
    re-plan, core/control/reference.py restep_reference). A goal that ends SLIPPED leaves the controller in its
    safe stance (not stopped), for rebar_planner/recovery.py to re-plan from.

    Failures of the controller (rejected goal, safe stop, fall, timeout) come back as an unsuccessful result
    with a code, the reason and whatever was measured; a node that does not answer at all raises
    ExecutionError. ``fall_limits`` judge the measured base (None: the controller's, controller_fall_limits()).
    """
    from rclpy.action import ActionClient
    from rebar_msgs_py.action import ExecuteTrajectory

    from rebar_planner.nodes.conversions import trajectory_to_msg

    p = params or ExecutionParameters()
    limits = fall_limits if fall_limits is not None else controller_fall_limits()
    wall_start = time.monotonic()
    duration = trajectory.duration_s
    result = ExecutionResult(False, "not started", trajectory_duration_s=duration, real_time=not p.lockstep)
    log = StateLog(harness)
    client = ActionClient(harness.node, ExecuteTrajectory, EXECUTE_ACTION)
    try:
        measured_trajectory = held_end(robot, trajectory, p.last_knot_hold_s)
        if from_current_state:
            harness.spin_until(lambda: log.latest_s > -np.inf, p.service_timeout_wall_s, "the robot's state")
        else:
            first_q = np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]])
            _set_reset_configuration(harness, first_q if p.start_at_first_knot else [], p.service_timeout_wall_s)
            reset_sim(harness, log.clear, p.service_timeout_wall_s)
            # The sim steps only on the controller's commands: once it has moved, the controller has a state.
            wait_sim_time(harness, log, p.reset_settle_s, p.service_timeout_wall_s, "after the reset")
        if from_current_state:
            goal_trajectory = measured_trajectory
        elif p.start_at_first_knot:
            goal_trajectory = held_start(robot, measured_trajectory, p.first_knot_hold_s)
        else:
            goal_trajectory = measured_trajectory
            _trigger(harness, STAND_SERVICE, p.service_timeout_wall_s)
            wait_sim_time(harness, log, p.reset_settle_s + p.stand_settle_s, p.wall_timeout_s(p.stand_settle_s),
                           "standing up")
        hold_s = goal_trajectory.duration_s - measured_trajectory.duration_s
        latest_at: list[tuple[float, float]] = []  # (time_from_start, newest sim stamp seen) per feedback

        def feedback(message) -> None:
            f = message.feedback
            result.feedback.append((float(f.time_from_start), float(f.base_position_error)))
            latest_at.append((float(f.time_from_start), log.latest_s))
            if on_feedback is not None:
                on_feedback(float(f.time_from_start), float(f.base_position_error))

        # Lockstep: pause the sim (sensors muted: no state, no command, no step) until the controller has the goal.
        # Otherwise the idle controller's damping-only commands step it on while this process gets the goal out,
        # and on a loaded machine the robot sagged 14 cm in those 0.8 s (FELL at the goal's first tick).
        paused = p.lockstep and not from_current_state
        if paused:
            _mute_sensors(harness, True, p.service_timeout_wall_s)
        try:
            try:
                harness.spin_until(client.server_is_ready, p.service_timeout_wall_s, f"the {EXECUTE_ACTION} action")
            except HarnessError as exc:
                raise ExecutionError(str(exc)) from None
            sent_at_s = log.latest_s
            goal = ExecuteTrajectory.Goal(trajectory=trajectory_to_msg(goal_trajectory, grid.frame_id))
            sent = client.send_goal_async(goal, feedback_callback=feedback)
            harness.spin_until(sent.done, p.service_timeout_wall_s, "the controller to answer the trajectory goal")
        finally:
            if paused:
                _mute_sensors(harness, False, p.service_timeout_wall_s)
        handle = sent.result()
        if not handle.accepted:
            result.message, result.code = "the controller rejected the trajectory (see its log)", StopCode.REJECTED
            return result
        done = handle.get_result_async()
        run_timeout = p.wall_timeout_s(goal_trajectory.duration_s)
        try:
            harness.spin_until(done.done, run_timeout, "the trajectory to be tracked to its end")
        except HarnessError:
            cancel = handle.cancel_goal_async()
            harness.spin_until(cancel.done, p.service_timeout_wall_s, "the cancel to be answered")
            result.message = f"gave up after {run_timeout:.0f} s wall at sim time {log.latest_s:.2f} s"
            result.code = StopCode.TIMEOUT
        else:
            r = done.result().result
            result.code, result.message, result.base_position_rms_m = StopCode.of(r.code), r.message, \
                float(r.base_position_rms)
            result.success, result.fell = result.code == StopCode.SUCCEEDED, result.code == StopCode.FELL
            result.loop = {"ticks": int(r.ticks), "skipped_ticks": int(r.skipped_ticks),
                           "overrun_ticks": int(r.overrun_ticks), "tick_compute_p99_s": float(r.tick_compute_p99),
                           "qp_failures": int(r.qp_failures)}
        if result.code != StopCode.SLIPPED:  # after a slip the controller stands on four feet: a re-plan starts there
            _trigger(harness, STOP_SERVICE, p.service_timeout_wall_s)
        # The controller starts the reference at the last state it had: the newest stamp when a feedback
        # arrived, less its time_from_start, bounds that instant from above by at most a control period or two.
        start_s = min((seen - tff for tff, seen in latest_at), default=sent_at_s) + hold_s
        times, qs = log.configurations(robot.joint_names)
        if len(qs):
            at_start = qs[int(np.argmin(np.abs(times - start_s)))]
            result.start_foot_offset_m = float(np.max(np.linalg.norm(
                robot.foot_positions(at_start) - trajectory.foot_positions[0], axis=1)))
            result.start_base_offset_m = float(np.linalg.norm(at_start[0:3] - trajectory.base_pose[0, 0:3]))
        try:
            result.measured = measured_run(measured_trajectory, robot, grid, times, qs, start_s,
                                           p.contact_tolerance_m)
            judge_measured_fall(result, result.measured, limits)
            result.tracking = report_of(result.measured, grid, robot.config.foot_radius_m)
        except (ExecutionError, ValueError) as exc:
            result.message += f"; no tracking numbers: {exc}"
        return result
    finally:
        result.wall_time_s = time.monotonic() - wall_start
        client.destroy()
        log.close()
