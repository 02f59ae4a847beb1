"""sim + controller nodes over DDS: lockstep stand-up, execute-trajectory action, fall, stop, watchdog."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rebar_msgs_py.action")

from action_msgs.msg import GoalStatus
from nav_msgs.msg import Odometry
from rclpy.action import ActionClient
from rebar_msgs_py.action import ExecuteTrajectory
from rebar_msgs_py.msg import JointCommand
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from rebar_planner import harness as harness_module
from rebar_planner.core.control.reference import CrawlParameters, stand_reference_from_state
from rebar_planner.core.robot import RobotModel
from rebar_planner.execution import reset_sim
from rebar_planner.nodes.conversions import trajectory_to_msg
from rebar_planner.nodes.qos import RELIABLE, SENSOR
from test.support.diagnostics import DiagnosticsWatch

REPO = Path(__file__).resolve().parents[1]
DOMAINS = range(130, 140)  # this suite's ROS_DOMAIN_IDs


@pytest.fixture
def nodes(tmp_path, monkeypatch):
    """A harness in domain 130-139 running the source tree's sim and controller (python -m ...)."""
    monkeypatch.setattr(harness_module, "DOMAIN_ID_RANGE", DOMAINS)
    with harness_module.Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(REPO)}) as h:
        assert h.domain_id in DOMAINS
        yield h


def _start(h, module: str, name: str, parameters: dict, ready_service: str):
    command = [sys.executable, "-m", f"rebar_planner.nodes.{module}", "--ros-args", "-r", f"__node:={name}",
               "--params-file", str(REPO / "config" / "params" / f"{module}.yaml")]
    for key, value in parameters.items():
        command += ["-p", harness_module.parameter_argument(key, value)]
    return h.start_command(command, name, ready_service=ready_service, timeout_s=60.0)


def _start_all(h, lockstep: bool, real_time_factor: float = 1.0) -> None:
    h.start("grid_map", parameters={"grid_file": str(REPO / "config" / "grids" / "case1.yaml")},
            ready_service="/grid_map/load_grid")
    _start(h, "sim", "sim", {"lockstep": lockstep, "real_time_factor": real_time_factor}, "/sim/reset")
    _start(h, "controller", "controller", {"use_sim_time": True}, "/stand")


class Latest:
    """Keeps the last message of a topic (and every one, when asked)."""

    def __init__(self, h, msg_type, topic: str, qos, keep_all: bool = False) -> None:
        self.msg, self.all = None, []
        self.keep_all = keep_all
        h.node.create_subscription(msg_type, topic, self._on, qos)

    def clear(self) -> None:
        self.msg, self.all = None, []

    def _on(self, msg) -> None:
        self.msg = msg
        if self.keep_all:
            self.all.append(msg)


def _t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _wait_sim_time(h, odom: Latest, t_s: float, timeout_s: float = 120.0) -> None:
    h.spin_until(lambda: odom.msg is not None and _t(odom.msg.header.stamp) >= t_s, timeout_s,
                 f"sim time {t_s} s")


def _stand(h, timeout_s: float = 30.0) -> Trigger.Response:
    """``/stand``, retried while the controller has not yet received its first state."""
    deadline = time.monotonic() + timeout_s
    while True:
        response = h.call(Trigger, "/stand", Trigger.Request())
        if response.success or time.monotonic() > deadline:
            return response
        retry_at = time.monotonic() + 0.2
        h.spin_until(lambda at=retry_at: time.monotonic() > at, 5.0, "a stand retry")


def _robot_state(robot: RobotModel, joints: JointState, odom: Odometry) -> np.ndarray:
    order = [list(joints.name).index(n) for n in robot.joint_names]
    p, o = odom.pose.pose.position, odom.pose.pose.orientation
    return np.concatenate([[p.x, p.y, p.z, o.x, o.y, o.z, o.w], np.asarray(joints.position)[order]])


def _sag_and_freeze(h, odom: Latest, joints: Latest, sag_s: float = 0.15, latest_s: float = 0.4,
                    tries: int = 3) -> np.ndarray:
    """Reset, let the robot sag on damping alone for ``sag_s``, then freeze the lockstep sim (muted sensors:
    no state, no command, no step); the frozen configuration. Past ``latest_s`` the body lands on the mat and
    the feet kick up off the bars, so a freeze that came later is tried again."""
    robot = RobotModel.from_yaml()
    for _ in range(tries):
        reset_sim(h, on_reset=lambda: (odom.clear(), joints.clear()))  # nothing from before the reset is kept
        _wait_sim_time(h, odom, sag_s)
        assert h.call(SetBool, "/sim/mute_sensors", SetBool.Request(data=True)).success
        if _t(odom.msg.header.stamp) < latest_s:
            return _robot_state(robot, joints.msg, odom.msg)
        assert h.call(SetBool, "/sim/mute_sensors", SetBool.Request(data=False)).success
    raise AssertionError(f"the sim could not be frozen before {latest_s} s of sag in {tries} tries")


@pytest.mark.slow
def test_lockstep_stand_execute_and_stop(nodes):
    h = nodes
    _start_all(h, lockstep=True)
    odom = Latest(h, Odometry, "/odom", SENSOR)
    joints = Latest(h, JointState, "/joint_states", SENSOR)
    commands = Latest(h, JointCommand, "/joint_command", RELIABLE, keep_all=True)
    diagnostics = DiagnosticsWatch(h).values  # status name -> its values, the newest of each
    robot = RobotModel.from_yaml()
    nominal = robot.nominal_base_height_m - robot.config.foot_radius_m  # base above the foot centres, m
    q = _sag_and_freeze(h, odom, joints)  # the reset waits for the sim's world (built from the latched grid)
    sagged = q[2] - robot.foot_positions(q)[:, 2].mean()
    assert sagged < nominal - 0.02
    response = _stand(h)
    assert response.success, response.message
    stand_s = _t(odom.msg.header.stamp)
    assert h.call(SetBool, "/sim/mute_sensors", SetBool.Request(data=False)).success
    _wait_sim_time(h, odom, stand_s + 2.0)
    q = _robot_state(robot, joints.msg, odom.msg)
    feet = robot.foot_positions(q)
    assert q[2] - feet[:, 2].mean() == pytest.approx(nominal, abs=0.005), (stand_s, q[:3], feet)
    # Lockstep: one command per control step, in order.
    h.spin_until(lambda: commands.all[-1].step >= 1200, 30.0, "the commands up to step 1200")
    steps = [c.step for c in commands.all]
    steps = steps[len(steps) - 1 - steps[::-1].index(0):]  # since the reset (the sim ran before it)
    assert steps == sorted(steps) and steps[-1] >= 1200

    # Execute a short hold-and-rise trajectory through the action.
    trajectory = stand_reference_from_state(robot, q[:3] - np.array([0.0, 0.0, 0.03]), 0.0, feet)
    client = ActionClient(h.node, ExecuteTrajectory, "/execute_trajectory")
    assert client.wait_for_server(timeout_sec=20.0)
    feedback = []
    goal_future = client.send_goal_async(ExecuteTrajectory.Goal(trajectory=trajectory_to_msg(trajectory)),
                                         feedback_callback=lambda f: feedback.append(f.feedback))
    h.spin_until(goal_future.done, 30.0, "goal accepted")
    goal = goal_future.result()
    assert goal.accepted
    result_future = goal.get_result_async()
    h.spin_until(result_future.done, 120.0, "trajectory result")
    result = result_future.result().result
    assert result.success, result.message
    assert result.code == ExecuteTrajectory.Result.SUCCEEDED
    assert result.base_position_rms < 0.02
    assert feedback and max(f.time_from_start for f in feedback) > 1.0
    assert all(f.base_position_error < 0.05 for f in feedback)
    # The loop as the controller counted it: lockstep answers every state, so no period is skipped.
    duration_s = trajectory.time_s[-1] - trajectory.time_s[0]
    assert result.ticks >= 0.95 * duration_s / 0.002 and result.skipped_ticks == 0
    assert result.tick_compute_p99 > 0.0 and result.qp_failures == 0
    # Both sides say so on /diagnostics (once a second, wall): the goal's loop, once its last tick is in.
    h.spin_until(lambda: "sim: simulation" in diagnostics and int(diagnostics.get(
        "controller: control loop", {}).get("ticks", -1)) == result.ticks, 10.0,
        "/diagnostics from the controller (the goal's ticks) and the sim")
    loop = diagnostics["controller: control loop"]
    assert loop["mode"] == "tracking"
    assert int(loop["skipped_ticks"]) == 0 and loop["watchdog_trips"] == "0"
    assert diagnostics["sim: simulation"]["lockstep"] == "True"
    assert int(diagnostics["sim: simulation"]["steps"]) > 1200

    # A 30 N, 0.1 s push while standing: the base moves and comes back.
    t_push = _t(odom.msg.header.stamp)
    y_before = odom.msg.pose.pose.position.y
    push_log = Latest(h, Odometry, "/odom", SENSOR, keep_all=True)
    pusher = h.node.create_publisher(Float64MultiArray, "/sim/push", RELIABLE)
    h.spin_until(lambda: pusher.get_subscription_count() > 0, 20.0, "push subscriber")
    pusher.publish(Float64MultiArray(data=[0.0, 30.0, 0.0, 0.1]))
    _wait_sim_time(h, odom, t_push + 1.5)
    ys = [m.pose.pose.position.y - y_before for m in push_log.all]
    assert max(ys) > 0.001  # it was pushed
    assert abs(ys[-1]) < 0.005  # and recovered

    # A bad trajectory is rejected, not a crash.
    bad = trajectory_to_msg(trajectory)
    bad.base_pose[3] = float("nan")
    bad_future = client.send_goal_async(ExecuteTrajectory.Goal(trajectory=bad))
    h.spin_until(bad_future.done, 30.0, "bad goal answered")
    assert not bad_future.result().accepted

    # A canceled goal ends as canceled, and the robot keeps standing (tracking, non-zero torques).
    long_goal = client.send_goal_async(ExecuteTrajectory.Goal(trajectory=trajectory_to_msg(trajectory)))
    h.spin_until(long_goal.done, 30.0, "second goal accepted")
    handle = long_goal.result()
    assert handle.accepted
    _wait_sim_time(h, odom, _t(odom.msg.header.stamp) + 0.2)
    cancel = handle.cancel_goal_async()
    h.spin_until(cancel.done, 30.0, "cancel answered")
    canceled = handle.get_result_async()
    h.spin_until(canceled.done, 60.0, "canceled result")
    assert canceled.result().status == GoalStatus.STATUS_CANCELED
    assert canceled.result().result.code == ExecuteTrajectory.Result.CANCELED
    count = len(commands.all)
    h.spin_until(lambda: len(commands.all) > count + 5, 30.0, "commands after the cancel")
    assert np.any(np.asarray(commands.all[-1].effort) != 0.0)

    # A shove that throws the robot off its bars during a 6 s goal: the controller detects the fall, ends the
    # goal on the spot (aborted, code FELL), logs it, and damps only from then on.
    q = _robot_state(robot, joints.msg, odom.msg)
    hold = stand_reference_from_state(robot, q[:3], 0.0, robot.foot_positions(q), CrawlParameters(settle_s=5.0))
    fall_goal = client.send_goal_async(ExecuteTrajectory.Goal(trajectory=trajectory_to_msg(hold)))
    h.spin_until(fall_goal.done, 30.0, "the goal to be shoved off")
    handle = fall_goal.result()
    assert handle.accepted
    _wait_sim_time(h, odom, _t(odom.msg.header.stamp) + 0.1)
    t_push = _t(odom.msg.header.stamp)
    pusher.publish(Float64MultiArray(data=[0.0, 300.0, 0.0, 0.1]))
    fell = handle.get_result_async()
    h.spin_until(fell.done, 60.0, "the fall to end the goal")
    assert _t(odom.msg.header.stamp) - t_push < 1.0  # at once, not at the goal's end
    assert fell.result().status == GoalStatus.STATUS_ABORTED
    outcome = fell.result().result
    assert outcome.code == ExecuteTrajectory.Result.FELL and not outcome.success
    assert outcome.message.startswith("fell: "), outcome.message
    count = len(commands.all)
    h.spin_until(lambda: len(commands.all) > count + 5, 30.0, "commands after the fall")
    assert np.all(np.asarray(commands.all[-1].effort) == 0.0)
    log = h.log_dir / "controller.log"
    h.spin_until(lambda: "left tracking (FELL): fell: " in log.read_text(), 10.0, "the fall in the controller's log")

    assert h.call(Trigger, "/stop", Trigger.Request()).success
    # Commands sent before the stop may still be queued (reliable): wait for the first damping-only one.
    h.spin_until(lambda: np.all(np.asarray(commands.all[-1].effort) == 0.0), 30.0, "a damping-only command")
    count = len(commands.all)
    h.spin_until(lambda: len(commands.all) > count + 5, 30.0, "commands after stop")
    for command in commands.all[count - 1:]:
        assert np.all(np.asarray(command.effort) == 0.0) and np.all(np.asarray(command.kd) > 0.0)


@pytest.mark.slow
def test_watchdog_stops_within_50_ms_of_sim_time_when_the_state_goes_stale(nodes):
    h = nodes
    # Real time, slowed down so that the controller keeps up on a shared 2-core machine.
    _start_all(h, lockstep=False, real_time_factor=0.05)
    odom = Latest(h, Odometry, "/odom", SENSOR, keep_all=True)
    commands = Latest(h, JointCommand, "/joint_command", RELIABLE, keep_all=True)
    # The service is up before the latched grid has built the world (under load, seconds later).
    h.spin_until(lambda: h.call(Trigger, "/sim/reset", Trigger.Request()).success, 30.0, "the sim's world")
    _wait_sim_time(h, odom, 0.05)
    assert _stand(h).success
    t_stand = _t(odom.msg.header.stamp)
    _wait_sim_time(h, odom, 0.25)
    assert h.call(SetBool, "/sim/mute_sensors", SetBool.Request(data=True)).success
    t_mute = time.monotonic()
    h.spin_until(lambda: time.monotonic() - t_mute > 2.0, 10.0, "a pause")
    last_state = max(_t(m.header.stamp) for m in odom.all)
    stops = [c for c in commands.all if _t(c.header.stamp) > t_stand and np.all(np.asarray(c.effort) == 0.0)]
    late = [(_t(c.header.stamp), float(np.abs(c.effort).max())) for c in commands.all][-5:]
    assert stops, f"no safe-stop command after the state went stale at {last_state}: {late}"
    assert _t(stops[0].header.stamp) - last_state <= 0.05, (last_state, late)
    assert np.all(np.asarray(stops[-1].kd) > 0.0)
    tracking = [c for c in commands.all if _t(c.header.stamp) <= last_state]
    assert any(np.any(np.asarray(c.effort) != 0.0) for c in tracking)  # it was tracking before


@pytest.mark.slow
def test_reset_puts_the_robot_at_the_reset_configuration_parameter(nodes):
    """A plan starts where it was planned: ``/sim/reset`` uses parameter reset_configuration when it is set."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from rebar_planner.core.control.reference import bar_stance_footholds, stance_configuration
    from rebar_planner.core.grid import load_grid

    h = nodes
    h.start("grid_map", parameters={"grid_file": str(REPO / "config" / "grids" / "case1.yaml")},
            ready_service="/grid_map/load_grid")
    _start(h, "sim", "sim", {"lockstep": True}, "/sim/reset")
    odom = Latest(h, Odometry, "/odom", SENSOR)
    joints = Latest(h, JointState, "/joint_states", SENSOR)
    robot, grid = RobotModel.from_yaml(), load_grid(REPO / "config" / "grids" / "case1.yaml")
    q = stance_configuration(robot, grid, bar_stance_footholds(robot, grid, 0.62, 0.80), 0.1)

    def set_reset(values) -> bool:
        parameter = Parameter("reset_configuration", Parameter.Type.DOUBLE_ARRAY, [float(v) for v in values])
        request = SetParameters.Request(parameters=[parameter.to_parameter_msg()])
        return h.call(SetParameters, "/sim/set_parameters", request).results[0].successful

    h.spin_until(lambda: h.call(Trigger, "/sim/reset", Trigger.Request()).success, 30.0, "the sim's world")
    assert set_reset(q)
    response = h.call(Trigger, "/sim/reset", Trigger.Request())
    assert response.success and "reset_configuration" in response.message
    # Both resets restart at t = 0 and the topics arrive independently: a joint state of the first reset can
    # still come in after the second's odometry, so wait for each topic to show the second reset's robot.
    h.spin_until(lambda: joints.msg is not None and odom.msg is not None and _t(odom.msg.header.stamp) == 0.0
                 and abs(odom.msg.pose.pose.position.x - q[0]) < 1e-9
                 and np.allclose(_robot_state(robot, joints.msg, odom.msg), q, atol=1e-9), 10.0,
                 "the state after the reset at the reset configuration")
    np.testing.assert_allclose(_robot_state(robot, joints.msg, odom.msg), q, atol=1e-9)
    assert set_reset(q[:7])  # a configuration of the wrong size is refused at the reset, with the reason
    response = h.call(Trigger, "/sim/reset", Trigger.Request())
    assert not response.success and "(19,)" in response.message and "(7,)" in response.message
    assert set_reset([])  # empty: back to the stance at the grid's start
    response = h.call(Trigger, "/sim/reset", Trigger.Request())
    assert response.success and "grid start" in response.message


@pytest.mark.slow
def test_an_execution_after_a_longer_one_and_a_sim_reset_still_gets_feedback(nodes):
    """Feedback restarts with each goal: a reset restarts the sim clock below the previous goal's last stamp."""
    from rebar_planner import execution as ex
    from rebar_planner.core.control.reference import bar_stance_footholds, stance_configuration
    from rebar_planner.core.grid import load_grid

    h = nodes
    _start_all(h, lockstep=True)
    robot, grid = RobotModel.from_yaml(), load_grid(REPO / "config" / "grids" / "case1.yaml")
    start = grid.start
    q = stance_configuration(robot, grid, bar_stance_footholds(robot, grid, start.x, start.y, start.yaw), start.yaw)
    p = ex.ExecutionParameters(first_knot_hold_s=0.1, last_knot_hold_s=0.1)
    results = []
    for settle_s in (1.5, 0.5):  # the second goal ends (sim time) before the first one's last feedback
        hold = stand_reference_from_state(robot, q[:3], start.yaw, robot.foot_positions(q),
                                          CrawlParameters(stand_up_s=0.1, settle_s=settle_s))
        results.append(ex.execute_trajectory(h, hold, grid, robot, p))
    for result in results:
        assert result.success, result.message
        assert result.feedback and min(t for t, _ in result.feedback) < 0.1, result.feedback[:3]


@pytest.mark.slow
def test_the_controller_publishes_the_robot_for_rviz_and_foxglove(nodes):
    """/robot_description (a URDF pinocchio loads), /tf_static and /tf: one tree from map to every foot, and
    the /tf base pose is the controller's estimate (the sim's motion-capture pose here)."""
    import pinocchio as pin
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    from rebar_planner.nodes.qos import LATCHED, TF

    h = nodes
    _start_all(h, lockstep=True)
    description = Latest(h, String, "/robot_description", LATCHED)
    static = Latest(h, TFMessage, "/tf_static", LATCHED)
    dynamic = Latest(h, TFMessage, "/tf", TF, keep_all=True)
    odom = Latest(h, Odometry, "/odom", SENSOR, keep_all=True)
    h.spin_until(lambda: h.call(Trigger, "/sim/reset", Trigger.Request()).success, 30.0, "the sim's world")
    h.spin_until(lambda: description.msg is not None and static.msg is not None and len(dynamic.all) >= 3,
                 30.0, "/robot_description, /tf_static and /tf")
    model = pin.buildModelFromXML(description.msg.data, pin.JointModelFreeFlyer())
    robot = RobotModel.from_yaml()
    assert model.nq == robot.model.nq and model.nv == robot.model.nv
    parent = {t.child_frame_id: t.header.frame_id for t in static.msg.transforms}
    latest = dynamic.all[-1]
    parent.update({t.child_frame_id: t.header.frame_id for t in latest.transforms})
    for foot in robot.config.foot_frames.values():
        chain, frame = [foot], foot
        while frame in parent and len(chain) < 20:
            frame = parent[frame]
            chain.append(frame)
        assert chain[-1] == "map", chain
    base = next(t for t in latest.transforms if t.child_frame_id == "base")
    stamp = _t(latest.transforms[0].header.stamp)
    assert base.header.frame_id == "odom" and all(_t(t.header.stamp) == stamp for t in latest.transforms)
    same = [m for m in odom.all if _t(m.header.stamp) == stamp]  # the robot sags on damping: same stamp only
    assert same, f"no /odom stamped {stamp}"
    p = same[-1].pose.pose.position
    assert np.allclose([base.transform.translation.x, base.transform.translation.y, base.transform.translation.z],
                       [p.x, p.y, p.z], atol=0.005)
