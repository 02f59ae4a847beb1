"""controller node: state estimation, 100 Hz MPC and 500 Hz WBC (paper section VI-D).

Subscribes ``/joint_states``, ``/imu``, ``/odom`` (sensor QoS); each complete state (the
three messages with one stamp) is fused and answered with one ``/joint_command`` whose
``step`` is the state's control step, so a lockstep simulator can advance. The MPC runs
when 10 ms (parameter) of node time have passed, the WBC on every state. A watchdog timer
on the node clock (sim time with ``use_sim_time``) enters the safe stop (zero feed-forward,
joint damping) when no state arrived for ``state_timeout_s``, and a second one on the wall clock when none
arrived for ``state_timeout_wall_s`` (a killed sim stops sim time too); the core enters it too when the
estimated base has fallen. Services ``stand`` and ``stop`` (std_srvs/Trigger); action
``execute_trajectory`` (rebar_msgs_py/ExecuteTrajectory) tracks a whole-body reference, reports the
base position error as feedback, and ends with a typed ``code`` (core/control/outcome.py StopCode):
succeeded at the reference's end, aborted on the tick the controller left tracking (a fall, a slip, a
stale state, an error, a stop), canceled or preempted; after a slip the controller keeps standing on four
feet (its safe stance) for the client to re-plan from; the result also counts the goal's ticks, the control
periods that got no timely command (core/control/tick_monitor.py) and the WBC QP failures. Publishes
``/diagnostics`` once a second (wall): the loop (ticks, skipped periods, overruns, computation time),
QP failures, watchdog trips and the controller's mode. Publishes the estimated robot for RViz and Foxglove
(nodes/robot_tf.py): ``/robot_description``, ``/tf_static``, and ``/tf`` every ``tf_period_s``.
"""

from __future__ import annotations

import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rebar_msgs_py.action import ExecuteTrajectory
from rebar_msgs_py.msg import JointCommand as JointCommandMsg
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from rebar_planner.core.control.controller import ControllerMode, ControllerParameters, LocomotionController
from rebar_planner.core.control.estimator import EstimatorParameters
from rebar_planner.core.control.mpc import MpcParameters
from rebar_planner.core.control.outcome import StopCode
from rebar_planner.core.control.reference import Reference
from rebar_planner.core.control.tick_monitor import TickMonitor
from rebar_planner.core.control.wbc import WbcParameters
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.robot_io import JointCommand, SensorReading
from rebar_planner.nodes.conversions import MessageError, stamp_msg, trajectory_from_msg
from rebar_planner.nodes.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher, diagnostic_status
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.qos import RELIABLE, SENSOR
from rebar_planner.nodes.robot_tf import RobotTfPublisher
from rebar_planner.nodes.spin import run_node

FEEDBACK_PERIOD_S = 0.1


def stamp_seconds(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def reading_from_msgs(joints: JointState, imu: Imu, odom: Odometry, joint_names: list[str]) -> SensorReading:
    """A SensorReading in the robot's joint order from the three state messages."""
    if set(joints.name) != set(joint_names) or len(joints.position) != len(joints.name) \
            or len(joints.velocity) != len(joints.name):
        raise MessageError(f"joint state names/values do not match the robot's joints {joint_names}")
    order = [list(joints.name).index(n) for n in joint_names]
    effort = np.asarray(joints.effort, dtype=float)[order] if len(joints.effort) == len(joints.name) \
        else np.zeros(len(joint_names))
    o = odom.pose.pose.orientation
    quat = np.array([o.x, o.y, o.z, o.w])
    import pinocchio as pin

    rotation = pin.Quaternion(o.w, o.x, o.y, o.z).normalized().matrix()
    t = odom.twist.twist
    return SensorReading(
        time_s=stamp_seconds(joints.header.stamp),
        joint_positions=np.asarray(joints.position, dtype=float)[order],
        joint_velocities=np.asarray(joints.velocity, dtype=float)[order], joint_efforts=effort,
        imu_orientation=np.array([imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w]),
        imu_angular_velocity=np.array([imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z]),
        imu_linear_acceleration=np.array([imu.linear_acceleration.x, imu.linear_acceleration.y,
                                          imu.linear_acceleration.z]),
        base_position=np.array([odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z]),
        base_orientation=quat,
        base_linear_velocity=rotation @ np.array([t.linear.x, t.linear.y, t.linear.z]),
        base_angular_velocity=np.array([t.angular.x, t.angular.y, t.angular.z]))


def command_to_msg(command: JointCommand, joint_names: list[str], step: int, stamp) -> JointCommandMsg:
    msg = JointCommandMsg()
    msg.header.stamp = stamp
    msg.step = int(step)
    msg.name = list(joint_names)
    msg.position = command.position.astype(float).tolist()
    msg.velocity = command.velocity.astype(float).tolist()
    msg.effort = command.effort.astype(float).tolist()
    msg.kp = command.kp.astype(float).tolist()
    msg.kd = command.kd.astype(float).tolist()
    return msg


class ControllerNode(Node):
    """ROS plumbing around core.control.LocomotionController."""

    def __init__(self) -> None:
        super().__init__("controller")
        declared = NodeParameters(self)
        robot_file = declared.declare_plain("robot_file", "", "robot description file; empty: config/robot/go1.yaml")
        self._tf_period_s = float(declared.declare_plain(
            "tf_period_s", 0.02, "period of /tf of the estimated robot (node clock), s; 0: no /tf", low=0.0))
        world_frame = declared.declare_plain("world_frame", "map",
                                             "the frame /tf_static places the estimate's odom frame in")
        # Gains, weights and limits are live: a change is applied to the running controller (retune).
        params = declared.declare(ControllerParameters, on_change=lambda p: self.controller.retune(params=p))
        mpc = declared.declare(MpcParameters, "mpc.", on_change=lambda p: self.controller.retune(mpc_params=p))
        wbc = declared.declare(WbcParameters, "wbc.", exclude=("control_period_s",),  # one period: the controller's
                               fixed={"control_period_s": params.wbc_period_s},
                               on_change=lambda p: self.controller.retune(wbc_params=p))
        estimator = declared.declare(EstimatorParameters, "estimator.")
        declared.refuse_unknown_overrides()
        self.robot = RobotModel.from_yaml(robot_file or None)  # empty: the default robot
        self.controller = LocomotionController(self.robot, params, mpc, wbc, estimator)
        self._joints: JointState | None = None
        self._imu: Imu | None = None
        self._odom: Odometry | None = None
        self._last_stamp: float | None = None
        self._goal_done: Future | None = None
        self._goal_result: ExecuteTrajectory.Result | None = None
        self._goal_handle = None
        self._errors: list[float] = []
        self._last_feedback_s = -np.inf
        self._ticks = TickMonitor(params.wbc_period_s)  # the running (or last) goal's loop
        self._qp_failures = 0  # the running (or last) goal's
        self._qp_failures_total = 0
        self._watchdog_trips = 0
        self._command_pub = self.create_publisher(JointCommandMsg, "joint_command", RELIABLE)
        self.create_subscription(JointState, "joint_states", self._on_joints, SENSOR)
        self.create_subscription(Imu, "imu", self._on_imu, SENSOR)
        self.create_subscription(Odometry, "odom", self._on_odom, SENSOR)
        self.create_service(Trigger, "stand", self._on_stand)
        self.create_service(Trigger, "stop", self._on_stop)
        self._action = ActionServer(self, ExecuteTrajectory, "execute_trajectory", self._execute,
                                    goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.create_timer(params.state_timeout_s / 4.0, self._watchdog)
        self._last_state_wall_s = time.monotonic()  # of the newest complete state, new or re-sent
        self.create_timer(params.state_timeout_wall_s / 4.0, self._wall_watchdog, clock=Clock(
            clock_type=ClockType.STEADY_TIME))
        DiagnosticsPublisher(self, self._diagnostics)
        self._tf = RobotTfPublisher(self, self.robot, world_frame) if self._tf_period_s > 0.0 else None
        self._last_tf_s = -np.inf

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ state in, command out
    def _on_joints(self, msg: JointState) -> None:
        self._joints = msg
        self._try_tick()

    def _on_imu(self, msg: Imu) -> None:
        self._imu = msg
        self._try_tick()

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = msg
        self._try_tick()

    def _try_tick(self) -> None:
        started = time.perf_counter()
        if self._joints is None or self._imu is None or self._odom is None:
            return
        stamps = {stamp_seconds(m.header.stamp) for m in (self._joints, self._imu, self._odom)}
        if len(stamps) != 1:
            return
        stamp = stamps.pop()
        self._last_state_wall_s = time.monotonic()
        if stamp == self._last_stamp:  # a re-sent state (lockstep): answer it again, in the current mode
            self._publish(self.controller.tick(stamp).command, stamp)
            return
        if self._last_stamp is not None and stamp < self._last_stamp:
            self.controller.estimator.reset()  # the simulator was reset
        try:
            reading = reading_from_msgs(self._joints, self._imu, self._odom, self.robot.joint_names)
            self.controller.update_state(reading, stamp)
        except (MessageError, ValueError) as exc:
            self.get_logger().warning(f"bad state ignored: {exc}")
            return
        self._last_stamp = stamp
        was_tracking = self.controller.mode == ControllerMode.TRACKING
        try:
            result = self.controller.tick(stamp)
        except ValueError as exc:
            self.controller.stop(f"controller error: {exc}", StopCode.CONTROLLER_ERROR)
            self.get_logger().error(str(exc))
            result = self.controller.tick(stamp)
        if was_tracking and self.controller.mode != ControllerMode.TRACKING:
            self._log_stop()
        self._publish(result.command, stamp)
        if was_tracking and self._goal_handle is not None:  # the goal's loop
            self._ticks.record(stamp, time.perf_counter() - started)
            self._qp_failures += result.qp_fallback
            self._qp_failures_total += result.qp_fallback
        self._track_goal(stamp, result)
        self._publish_tf(stamp)

    def _publish_tf(self, stamp: float) -> None:
        """/tf of the estimated robot every ``tf_period_s`` (and at once after a sim reset)."""
        q = self.controller.estimated_configuration
        if self._tf is None or q is None or self._last_tf_s <= stamp < self._last_tf_s + self._tf_period_s:
            return
        self._tf.publish(q, stamp_msg(stamp))
        self._last_tf_s = stamp

    def _log_stop(self) -> None:
        """Say why the controller just left tracking: a fall as an error, a slip or any other stop as a warning."""
        code = self.controller.stop_code or StopCode.UNKNOWN
        line = f"left tracking ({code.name}): {self.controller.stop_reason}"
        if code == StopCode.FELL:
            self.get_logger().error(line)
        else:
            self.get_logger().warning(line)

    def _publish(self, command: JointCommand, stamp: float) -> None:
        step = round(stamp / self.controller.p.wbc_period_s)
        self._command_pub.publish(command_to_msg(command, self.robot.joint_names, step,
                                                 self.get_clock().now().to_msg()))

    def _watchdog(self) -> None:
        now = self.now_s()
        if self.controller.follows_reference and self.controller.is_stale(now):
            result = self.controller.tick(now)  # enters the safe stop
            self._watchdog_trips += 1
            self._log_stop()
            self._publish(result.command, now)
            self._finish_goal(self.controller.stop_code or StopCode.UNKNOWN, self.controller.stop_reason)

    def _wall_watchdog(self) -> None:
        """The safe stop when no state came for ``state_timeout_wall_s`` wall seconds (sim time may have stopped)."""
        silent_s = time.monotonic() - self._last_state_wall_s
        if not (self.controller.follows_reference and silent_s > self.controller.p.state_timeout_wall_s):
            return
        self.controller.stop(f"state stale: none for {silent_s:.2f} s of wall time (the sim's clock stopped too)",
                             StopCode.STATE_STALE)
        self._watchdog_trips += 1
        self._log_stop()
        if self._last_stamp is not None:
            self._publish(self.controller.tick(self._last_stamp).command, self._last_stamp)
        self._finish_goal(StopCode.STATE_STALE, self.controller.stop_reason)

    def _restart_watchdogs(self) -> None:
        """Count state age from now on both clocks: after work that blocked the state callbacks."""
        self.controller.restart_watchdog(self.now_s())
        self._last_state_wall_s = time.monotonic()

    # ------------------------------------------------------------------ services and the action
    def _on_stand(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._last_stamp is None:
            response.success, response.message = False, "no robot state received yet"
            return response
        self._finish_goal(StopCode.PREEMPTED, "preempted by stand")
        self.controller.stand(self._last_stamp)
        self._restart_watchdogs()  # building the reference blocked the state callbacks
        response.success, response.message = True, "standing up over the current footholds"
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.controller.stop("stop requested", StopCode.STOP_REQUESTED)
        self._finish_goal(StopCode.STOP_REQUESTED, "stopped")
        response.success, response.message = True, "safe stop: damping only"
        return response

    def _on_goal(self, goal: ExecuteTrajectory.Goal) -> GoalResponse:
        try:
            trajectory = trajectory_from_msg(goal.trajectory)
            if trajectory.knots < 2 or not np.all(np.diff(trajectory.time_s) > 0.0):
                raise ValueError(f"need >= 2 knots with increasing times, got {trajectory.knots}")
            if trajectory.joint_positions.shape[1] != self.robot.nj:
                raise ValueError(f"{trajectory.joint_positions.shape[1]} joints, the robot has {self.robot.nj}")
        except (MessageError, ValueError) as exc:
            self.get_logger().warning(f"rejected trajectory: {exc}")
            return GoalResponse.REJECT
        if self._last_stamp is None:
            self.get_logger().warning("rejected trajectory: no robot state received yet")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute(self, goal_handle) -> ExecuteTrajectory.Result:
        self._finish_goal(StopCode.PREEMPTED, "preempted by a new trajectory")
        try:
            reference = Reference(trajectory_from_msg(goal_handle.request.trajectory), self.robot)
        except (MessageError, ValueError) as exc:
            goal_handle.abort()
            return ExecuteTrajectory.Result(success=False, code=StopCode.INVALID_TRAJECTORY,
                                            message=f"bad trajectory: {exc}")
        # Each goal's feedback starts afresh: after a sim reset the clock restarts below the last goal's stamps.
        self._goal_handle, self._errors, self._last_feedback_s = goal_handle, [], -np.inf
        self._ticks.reset()
        self._qp_failures = 0
        self._goal_done = Future()
        self.controller.execute(reference, self._last_stamp)
        self._restart_watchdogs()
        await self._goal_done
        result = self._goal_result
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.code == StopCode.SUCCEEDED:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _track_goal(self, stamp: float, tick) -> None:
        if self._goal_handle is None:
            return
        if self._goal_handle.is_cancel_requested:
            self.controller.stand(stamp)
            self.controller.restart_watchdog(self.now_s())
            self._finish_goal(StopCode.CANCELED, "canceled")
            return
        if self.controller.mode != ControllerMode.TRACKING:  # a fall ends the goal on the tick it was detected
            code = self.controller.stop_code or StopCode.UNKNOWN
            reason = self.controller.stop_reason
            self._finish_goal(code, reason if code == StopCode.FELL else f"controller left tracking: {reason}")
            return
        self._errors.append(tick.base_position_error_m)
        if stamp - self._last_feedback_s >= FEEDBACK_PERIOD_S:
            feedback = ExecuteTrajectory.Feedback(time_from_start=tick.reference_time_s,
                                                  base_position_error=tick.base_position_error_m)
            self._goal_handle.publish_feedback(feedback)
            self._last_feedback_s = stamp
        if self.controller.finished(stamp):
            self._finish_goal(StopCode.SUCCEEDED, "trajectory tracked to its end")

    def _finish_goal(self, code: StopCode, message: str) -> None:
        """End the running goal (if any) with ``code``: success exactly when it is SUCCEEDED."""
        if self._goal_handle is None or self._goal_done is None:
            return
        rms = float(np.sqrt(np.mean(np.square(self._errors)))) if self._errors else 0.0
        loop = self._ticks.summary()
        self._goal_result = ExecuteTrajectory.Result(
            success=code == StopCode.SUCCEEDED, code=int(code), message=message, base_position_rms=rms,
            ticks=loop.ticks, skipped_ticks=loop.skipped_periods, overrun_ticks=loop.overruns,
            tick_compute_p99=loop.compute_p99_s, qp_failures=self._qp_failures)
        done, self._goal_handle, self._goal_done = self._goal_done, None, None
        done.set_result(True)

    def _diagnostics(self) -> list:
        """The loop of the running (or last) goal, QP failures, watchdog trips and the mode."""
        loop = self._ticks.summary()
        mode = self.controller.mode
        code = self.controller.stop_code
        level = OK
        if loop.skipped_periods or loop.overruns or self._qp_failures or mode == ControllerMode.SAFE_STANCE:
            level = WARN
        if mode == ControllerMode.SAFE_STOP and code in (StopCode.FELL, StopCode.STATE_STALE,
                                                         StopCode.CONTROLLER_ERROR):
            level = ERROR
        message = mode.value if code is None or mode == ControllerMode.TRACKING else f"{mode.value} ({code.name})"
        return [
            diagnostic_status(self, "control loop", level, message, {
                "mode": mode.value, "ticks": loop.ticks, "skipped_ticks": loop.skipped_periods,
                "overrun_ticks": loop.overruns, "period_s": self._ticks.period_s,
                "compute_median_s": loop.compute_median_s, "compute_p99_s": loop.compute_p99_s,
                "compute_max_s": loop.compute_max_s, "qp_failures": self._qp_failures,
                "qp_failures_total": self._qp_failures_total, "watchdog_trips": self._watchdog_trips,
                "stop_code": code.name if code else "", "stop_reason": self.controller.stop_reason or ""}),
        ]


def main(args: list[str] | None = None) -> None:
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
