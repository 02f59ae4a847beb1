"""sim node: the MuJoCo simulator of the robot on the rebar grid (docs/architecture.md).

Subscribes ``/rebar_grid`` (latched; the world is built when a grid arrives, and kept, robot and time, when
the same grid arrives again from a restarted grid_map) and
``/joint_command`` (rebar_msgs_py/JointCommand). Publishes ``/clock``, ``/joint_states``,
``/imu`` and ``/odom`` (motion-capture-like base pose and twist, twist in the base frame).
Lockstep mode: the world advances one control period only when the command for the
current step (JointCommand.step) has arrived; the state is re-sent while it waits.
Real-time mode: a thread advances it at ``real_time_factor`` against absolute wall-clock deadlines with
the latest command, and counts the steps that started late and the steps taken without a command for the
state just before them (a control period the controller missed).
A command takes effect ``latency_s`` of sim time after it arrives (in lockstep, deterministically).
Services: ``~/reset`` (std_srvs/Trigger: time restarts at 0 with the robot at rest in the
configuration of parameter ``reset_configuration`` (pinocchio q: base x y z, quaternion x y z w,
joints), so that a planned trajectory starts where it was planned; while that parameter is unset
or empty, the nominal stance at the grid's start with each foot snapped to the nearest bar point
clear of obstacles) and
``~/mute_sensors`` (std_srvs/SetBool: stop publishing state, for watchdog tests). Topics
``~/push`` (std_msgs/Float64MultiArray ``[fx, fy, fz, duration_s]``, N and s, world frame: a force on
the base) and ``~/slip`` (std_msgs/Float64MultiArray ``[leg_index, duration_s, friction_scale]``: the
sliding friction of that foot, robot leg order, times ``friction_scale`` in [0, 1] for ``duration_s``
from now, then restored; a reset restores it too). A malformed push or slip is logged and ignored.
``/diagnostics`` once a second (wall): steps, the real-time factor reached, late steps and steps
without a fresh command. The joint drivers' command watchdog (``command_timeout_s`` of sim time
without a new command, once one came: a dead controller) puts them on damping only; the
diagnostics then say so (ERROR, ``command_timed_out``, when), and so do the published efforts.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rebar_msgs_py.msg import JointCommand as JointCommandMsg
from rebar_msgs_py.msg import RebarGrid as RebarGridMsg
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from rebar_planner.core.control.reference import bar_stance_footholds, stance_configuration
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim import JointCommand, RebarSim, SensorReading, SimParameters
from rebar_planner.nodes.conversions import MessageError, grid_from_msg, stamp_msg
from rebar_planner.nodes.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher, diagnostic_status
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.qos import LATCHED, RELIABLE, SENSOR
from rebar_planner.nodes.spin import run_node

REPUBLISH_PERIOD_S = 0.05  # lockstep: re-send the state this often (wall) while no command arrives


def sensor_messages(reading: SensorReading, joint_names: list[str], frame_id: str = "map",
                    base_frame: str = "base") -> tuple[JointState, Imu, Odometry]:
    """The three state messages of one sensor reading, stamped with its time."""
    stamp = stamp_msg(reading.time_s)
    joints = JointState()
    joints.header.stamp, joints.header.frame_id = stamp, base_frame
    joints.name = list(joint_names)
    joints.position = reading.joint_positions.tolist()
    joints.velocity = reading.joint_velocities.tolist()
    joints.effort = reading.joint_efforts.tolist()
    imu = Imu()
    imu.header.stamp, imu.header.frame_id = stamp, base_frame
    imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = map(float, reading.imu_orientation)
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = map(float, reading.imu_angular_velocity)
    a = reading.imu_linear_acceleration
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = map(float, a)
    odom = Odometry()
    odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, frame_id, base_frame
    p, q = reading.base_position, reading.base_orientation
    odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = map(float, p)
    o = odom.pose.pose.orientation
    o.x, o.y, o.z, o.w = map(float, q)
    rotation = _rotation(q)
    v = rotation.T @ reading.base_linear_velocity  # nav_msgs/Odometry: twist in the child frame
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = map(float, v)
    w = reading.base_angular_velocity
    odom.twist.twist.angular.x, odom.twist.twist.angular.y, odom.twist.twist.angular.z = map(float, w)
    return joints, imu, odom


def _rotation(xyzw: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return pin.Quaternion(float(xyzw[3]), float(xyzw[0]), float(xyzw[1]), float(xyzw[2])).normalized().matrix()


def command_from_msg(msg: JointCommandMsg, joint_names: list[str]) -> JointCommand:
    """A JointCommand in the robot's joint order; missing kp/kd/velocity/effort default to zero."""
    if len(msg.name) != len(joint_names) or set(msg.name) != set(joint_names):
        raise MessageError(f"joint command names {list(msg.name)} do not match the robot's {joint_names}")
    order = [list(msg.name).index(n) for n in joint_names]
    n = len(joint_names)

    def field(name: str, default_zero: bool) -> np.ndarray:
        values = np.asarray(getattr(msg, name), dtype=float)
        if values.size == 0 and default_zero:
            return np.zeros(n)
        if values.size != n:
            raise MessageError(f"joint command {name}: {values.size} values for {n} joints")
        if not np.all(np.isfinite(values)):
            raise MessageError(f"joint command {name} is not finite: {values.tolist()}")
        return values[order]

    return JointCommand(position=field("position", False), velocity=field("velocity", True),
                        effort=field("effort", True), kp=field("kp", True), kd=field("kd", True))


def slip_from_msg(values: list[float] | np.ndarray) -> tuple[int, float, float]:
    """``(leg, duration_s, friction_scale)`` of a ``~/slip`` message's data; RebarSim.slip checks the ranges."""
    data = np.asarray(values, dtype=float)
    if data.shape != (3,):
        raise MessageError(f"slip needs [leg_index, duration_s, friction_scale], got {data.tolist()}")
    if not (np.isfinite(data[0]) and float(data[0]).is_integer()):
        raise MessageError(f"slip: leg_index must be a whole number, got {data[0]}")
    return int(data[0]), float(data[1]), float(data[2])


class SimNode(Node):
    """Owns a RebarSim and turns it into ROS topics and services."""

    def __init__(self) -> None:
        super().__init__("sim")
        declared = NodeParameters(self)
        robot_file = declared.declare_plain("robot_file", "", "robot description file; empty: config/robot/go1.yaml")
        self.lockstep = bool(declared.declare_plain(
            "lockstep", True, "true: advance one control period per JointCommand (its step field); false: real time"))
        rtf = float(declared.declare_plain("real_time_factor", 1.0, "real-time mode: sim time per wall time",
                                           low=0.0))
        declared.declare_plain(  # read at each reset: set by the execution before it resets the sim
            "reset_configuration", Parameter.Type.DOUBLE_ARRAY,
            "where ~/reset puts the robot: pinocchio q (base x y z, quaternion x y z w, joints); unset or empty: "
            "the nominal stance at the grid's start", live=True)
        self.params = declared.declare(SimParameters)
        declared.refuse_unknown_overrides()
        self.robot = RobotModel.from_yaml(robot_file or None)  # empty: the default robot
        self.sim: RebarSim | None = None
        self.muted = False
        self._lock = threading.Lock()  # the sim is stepped by the real-time thread and reset by callbacks
        self._last_command_step: int | None = None  # of the newest command since the last reset
        self.late_steps = 0  # real time: steps that started more than a period after their deadline
        self.stale_command_steps = 0  # steps taken without the command for the state before them
        self.steps = 0
        self._rate_mark = (time.monotonic(), 0.0)  # (wall s, sim s) at the last diagnostics
        self._clock_pub = self.create_publisher(Clock, "/clock", 10)
        self._joint_pub = self.create_publisher(JointState, "joint_states", SENSOR)
        self._imu_pub = self.create_publisher(Imu, "imu", SENSOR)
        self._odom_pub = self.create_publisher(Odometry, "odom", SENSOR)
        self.create_subscription(RebarGridMsg, "rebar_grid", self._on_grid, LATCHED)
        self.create_subscription(JointCommandMsg, "joint_command", self._on_command, RELIABLE)
        self.create_subscription(Float64MultiArray, "~/push", self._on_push, RELIABLE)
        self.create_subscription(Float64MultiArray, "~/slip", self._on_slip, RELIABLE)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/mute_sensors", self._on_mute)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.lockstep:
            self.create_timer(REPUBLISH_PERIOD_S, self._republish)
        else:
            if not rtf > 0.0:
                raise ValueError(f"real_time_factor must be positive, got {rtf}")
            self._thread = threading.Thread(target=self._run_real_time, args=(self.params.control_period_s / rtf,),
                                            name="sim-real-time", daemon=True)
            self._thread.start()
        DiagnosticsPublisher(self, self._diagnostics)

    def destroy_node(self) -> None:
        """Stop the real-time thread before the node goes."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        super().destroy_node()

    @property
    def step_index(self) -> int:
        return round(self.sim.time_s / self.params.control_period_s) if self.sim else 0

    def _on_grid(self, msg: RebarGridMsg) -> None:
        """Build the world from a new grid; the grid it already has again (a restarted grid_map) changes nothing."""
        try:
            grid = grid_from_msg(msg)
            if self.sim is not None and grid.fingerprint() == self.sim.grid.fingerprint():
                self.get_logger().info(f"grid '{grid.name}' again (unchanged): the world and the robot are kept")
                return
            sim = RebarSim(self.robot, grid, self.params)
        except (MessageError, ValueError) as exc:
            self.get_logger().error(f"cannot build the world from the grid: {exc}")
            return
        self.get_logger().info(f"world built from grid '{grid.name}': {len(grid.bars)} bars, "
                               f"{len(grid.obstacles)} obstacles; lockstep={self.lockstep}")
        with self._lock:
            self.sim, self._last_command_step = sim, None
            self._publish_state()

    def _on_command(self, msg: JointCommandMsg) -> None:
        if self.sim is None:
            return
        with self._lock:
            if self.lockstep and msg.step != self.step_index:
                return  # a late command for an earlier step, or one from before a reset
            try:
                self.sim.set_command(command_from_msg(msg, self.robot.joint_names))
            except (MessageError, ValueError) as exc:
                self.get_logger().warning(f"rejected joint command: {exc}")
                return
            self._last_command_step = int(msg.step)
            if self.lockstep:
                self._step()

    def _run_real_time(self, period_wall_s: float) -> None:
        """Step every ``period_wall_s`` against absolute deadlines; a step that starts a period late is counted."""
        deadline = time.monotonic()
        while not self._stop.is_set():
            deadline += period_wall_s
            wait_s = deadline - time.monotonic()
            if wait_s > 0.0:
                if self._stop.wait(wait_s):
                    return
            elif -wait_s > period_wall_s:
                self.late_steps += 1
            with self._lock:
                if self.sim is not None:
                    self._count_stale_command()
                    if self.sim.check_command_timeout():  # a dead controller: damping only (lockstep waits instead)
                        self.get_logger().error(
                            f"no joint command for {self.params.command_timeout_s} s of sim time: joint drivers on "
                            f"damping only at t = {self.sim.command_timed_out_at_s:.3f} s")
                    self._step()

    def _count_stale_command(self) -> None:
        """Real time: count a step whose newest command answered an older state than the current one."""
        if self._last_command_step is not None and not self.muted and self._last_command_step < self.step_index:
            self.stale_command_steps += 1

    def _step(self) -> None:
        self.sim.advance()
        self.steps += 1
        self._publish_state()

    def _republish(self) -> None:
        with self._lock:
            if self.sim is not None:
                self._publish_state()

    def _publish_state(self) -> None:
        sim = self.sim
        self._clock_pub.publish(Clock(clock=stamp_msg(sim.time_s)))
        if self.muted:
            return
        joints, imu, odom = sensor_messages(sim.read_sensors(), self.robot.joint_names, sim.grid.frame_id)
        self._imu_pub.publish(imu)
        self._odom_pub.publish(odom)
        self._joint_pub.publish(joints)  # last: the controller ticks on it

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            response = self._reset(response)
            self._last_command_step = None  # the commands from before the reset answered states no longer there
        return response

    def _reset(self, response: Trigger.Response) -> Trigger.Response:
        """Reset the world (caller holds the lock) and say where the robot is."""
        if self.sim is None:
            response.success, response.message = False, "no grid received yet on /rebar_grid"
            return response
        configuration = self.get_parameter_or(
            "reset_configuration", Parameter("reset_configuration", Parameter.Type.DOUBLE_ARRAY, [])).value
        if configuration is not None and len(configuration):
            try:
                self.sim.reset(np.asarray(configuration, dtype=float))
            except ValueError as exc:
                response.success, response.message = False, f"parameter reset_configuration: {exc}"
                return response
            response.success = True
            response.message = (f"reset to parameter reset_configuration: base at "
                                f"({configuration[0]:.3f}, {configuration[1]:.3f}, {configuration[2]:.3f}), time 0")
            self._publish_state()
            return response
        grid, start = self.sim.grid, self.sim.grid.start
        try:
            footholds = bar_stance_footholds(self.robot, grid, start.x, start.y, start.yaw)
            q = stance_configuration(self.robot, grid, footholds, start.yaw)
            where = "feet on " + ", ".join(f"{f.leg}: bar {f.bar_id}" for f in footholds)
        except ValueError as exc:  # no bar under some foot: drop the nominal stance onto the mat
            top = max(max(b.start[2], b.end[2]) + 0.5 * b.diameter_m for b in grid.bars)
            q = self.robot.nominal_configuration(start.x, start.y, start.yaw, top)
            where = f"nominal stance dropped onto the mat ({exc})"
        self.sim.reset(q)
        response.success = True
        response.message = f"reset at the grid start ({start.x:.3f}, {start.y:.3f}), time 0: {where}"
        self._publish_state()
        return response

    def _on_mute(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.muted = bool(request.data)
        response.success, response.message = True, "sensors muted" if self.muted else "sensors publishing"
        return response

    def _on_push(self, msg: Float64MultiArray) -> None:
        values = np.asarray(msg.data, dtype=float)
        if self.sim is None or values.size != 4:
            self.get_logger().warning(f"push needs [fx, fy, fz, duration_s] and a world, got {values.tolist()}")
            return
        try:
            with self._lock:
                self.sim.push(values[:3], float(values[3]))
        except ValueError as exc:
            self.get_logger().warning(str(exc))
            return
        self.get_logger().info(f"push {values[:3].tolist()} N for {values[3]} s at t = {self.sim.time_s:.3f} s")

    def _on_slip(self, msg: Float64MultiArray) -> None:
        """Start the slip the message asks for; a malformed one is logged and ignored."""
        if self.sim is None:
            self.get_logger().warning(f"slip before a world was built (no grid yet), ignored: {list(msg.data)}")
            return
        try:
            leg, duration_s, friction_scale = slip_from_msg(msg.data)
            with self._lock:
                self.sim.slip(leg, duration_s, friction_scale)
        except (MessageError, ValueError) as exc:
            self.get_logger().warning(f"rejected slip: {exc}")
            return
        self.get_logger().info(f"slip: {self.robot.legs[leg]} foot friction x {friction_scale} for {duration_s} s "
                               f"at t = {self.sim.time_s:.3f} s")

    def _diagnostics(self) -> list:
        """Steps, the real-time factor since the last report, late steps and steps without a fresh command."""
        now_wall = time.monotonic()
        sim_s = self.sim.time_s if self.sim is not None else 0.0
        wall0, sim0 = self._rate_mark
        self._rate_mark = (now_wall, sim_s)
        factor = (sim_s - sim0) / (now_wall - wall0) if now_wall > wall0 and sim_s >= sim0 else float("nan")
        missed = self.late_steps + self.stale_command_steps
        level = WARN if missed and not self.lockstep else OK
        message = "lockstep" if self.lockstep else f"real time, {missed} missed steps"
        sim = self.sim
        timed_out = sim is not None and sim.command_timed_out
        if timed_out:
            level, message = ERROR, f"{message}; no joint command since t = {sim.command_set_s:.3f} s: damping only"
        return [diagnostic_status(self, "simulation", level, message, {
            "lockstep": self.lockstep, "steps": self.steps, "sim_time_s": sim_s, "real_time_factor": factor,
            "late_steps": self.late_steps, "stale_command_steps": self.stale_command_steps,
            "control_period_s": self.params.control_period_s, "command_timed_out": timed_out,
            "command_timed_out_at_s": sim.command_timed_out_at_s if timed_out else float("nan"),
            "last_command_at_s": sim.command_set_s if sim is not None and sim.command_set_s is not None
            else float("nan"), "command_timeouts": sim.command_timeouts if sim is not None else 0,
            "command_timeout_s": self.params.command_timeout_s})]


def main(args: list[str] | None = None) -> None:
    run_node(SimNode, args)


if __name__ == "__main__":
    main()
