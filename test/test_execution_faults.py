"""Issue #21 over DDS: the sim or the controller killed (SIGKILL) in the middle of an ExecuteTrajectory.

- The sim killed (lockstep, the demo's execution): on sim time the controller's clock stops with
  the sim, so only its wall-clock watchdog (``state_timeout_wall_s``) can see it; the goal ends
  STATE_STALE within that time and the last command is the safe stop (damping only).
- The controller killed (real-time sim): the sim's joint drivers go to damping only after
  ``command_timeout_s`` of sim time without a command, said on /diagnostics and visible in the
  published efforts (torque = -kd * joint velocity, no feed-forward).
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rebar_msgs_py.action")

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.action import ActionClient
from rebar_msgs_py.action import ExecuteTrajectory
from rebar_msgs_py.msg import JointCommand
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rebar_planner.core.control.controller import CONTROLLER_NODE_PARAMETERS, ControllerParameters
from rebar_planner.core.control.reference import CrawlParameters, stand_reference_from_state
from rebar_planner.core.params_file import load_parameters
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim.parameters import SimParameters
from rebar_planner.harness import Harness
from rebar_planner.nodes.conversions import trajectory_to_msg
from rebar_planner.nodes.qos import RELIABLE, SENSOR

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "params"
CONTROLLER = load_parameters(ControllerParameters, PARAMS / "controller.yaml", ignore=CONTROLLER_NODE_PARAMETERS)
SIM = SimParameters.from_yaml(PARAMS / "sim.yaml")
DDS_SLACK_S = 2.0  # wall: a timer period, the result's way over DDS, a loaded 2-core machine
REAL_TIME_FACTOR = 0.05  # the real-time sim slowed down so that the controller keeps up on a shared machine


@pytest.fixture
def h(tmp_path):
    """A harness whose nodes run this source tree (PYTHONPATH), as `rebar demo` starts them."""
    with Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(REPO)}) as harness:
        yield harness


class Log:
    """Every message of a topic, as (arrival wall s, message)."""

    def __init__(self, h, msg_type, topic: str, qos) -> None:
        self.all: list[tuple[float, object]] = []
        h.node.create_subscription(msg_type, topic, lambda m: self.all.append((time.monotonic(), m)), qos)

    @property
    def last(self):
        return self.all[-1][1] if self.all else None


def _t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def start(h, lockstep: bool):
    h.start("grid_map", parameters={"grid_file": str(REPO / "config" / "grids" / "case1.yaml")},
            ready_service="/grid_map/load_grid")
    sim = h.start("sim", params_file=PARAMS / "sim.yaml", ready_service="/sim/reset", timeout_s=60.0,
                  parameters={"lockstep": lockstep, "real_time_factor": REAL_TIME_FACTOR})
    controller = h.start("controller", params_file=PARAMS / "controller.yaml", ready_service="/stand",
                         timeout_s=60.0, parameters={"use_sim_time": True})
    return sim, controller


def executing(h, odom: Log, joints: Log, hold_s: float, stand_s: float):
    """Reset the sim, stand up for ``stand_s`` of sim time (a robot left on damping sags onto the mat), then send
    a stand-and-hold goal from the robot's state; its handle once feedback flows."""
    h.spin_until(lambda: h.call(Trigger, "/sim/reset", Trigger.Request()).success, 60.0, "the sim's world")
    h.spin_until(lambda: odom.last is not None and 0.02 <= _t(odom.last.header.stamp) < 1.0, 120.0,
                 "the sim's state after the reset")
    h.spin_until(lambda: h.call(Trigger, "/stand", Trigger.Request()).success, 60.0,
                 "the controller to stand (it needs a first state)")
    stood_s = _t(odom.last.header.stamp)
    h.spin_until(lambda: _t(odom.last.header.stamp) >= stood_s + stand_s, 120.0, "the stand-up")
    robot = RobotModel.from_yaml()
    j, o = joints.last, odom.last
    order = [list(j.name).index(n) for n in robot.joint_names]
    p, r = o.pose.pose.position, o.pose.pose.orientation
    q = np.concatenate([[p.x, p.y, p.z, r.x, r.y, r.z, r.w], np.asarray(j.position)[order]])
    trajectory = stand_reference_from_state(robot, q[:3], 0.0, robot.foot_positions(q),
                                            CrawlParameters(settle_s=hold_s))
    client = ActionClient(h.node, ExecuteTrajectory, "/execute_trajectory")
    h.spin_until(client.server_is_ready, 30.0, "the execute_trajectory action")
    feedback: list = []
    sent = client.send_goal_async(ExecuteTrajectory.Goal(trajectory=trajectory_to_msg(trajectory)),
                                  feedback_callback=lambda f: feedback.append(f.feedback))
    h.spin_until(sent.done, 30.0, "the goal to be answered")
    handle = sent.result()
    assert handle.accepted
    done = handle.get_result_async()
    h.spin_until(lambda: done.done() or (feedback and feedback[-1].time_from_start > 0.1), 120.0,
                 "feedback of the goal")
    assert not done.done(), f"the goal ended before the fault: {done.result().result.message}"
    return handle


@pytest.mark.slow
def test_a_killed_sim_ends_the_goal_state_stale_within_the_wall_watchdog(h):
    sim, controller = start(h, lockstep=True)
    odom, joints = Log(h, Odometry, "/odom", SENSOR), Log(h, JointState, "/joint_states", SENSOR)
    commands = Log(h, JointCommand, "/joint_command", RELIABLE)
    handle = executing(h, odom, joints, hold_s=30.0, stand_s=1.5)  # far longer than the test: a stop ends it
    done = handle.get_result_async()
    sim.send_signal(signal.SIGKILL)
    killed_at = time.monotonic()
    limit_s = CONTROLLER.state_timeout_wall_s + DDS_SLACK_S
    h.spin_until(done.done, 3.0 * limit_s + 10.0, "the goal to end after the sim was killed")
    ended_s = time.monotonic() - killed_at
    result = done.result().result
    assert result.code == ExecuteTrajectory.Result.STATE_STALE, (result.code, result.message)
    assert not result.success and "state stale" in result.message
    assert ended_s <= limit_s, f"the goal ended {ended_s:.2f} s after the kill (limit {limit_s} s)"
    print(f"sim killed: the goal ended STATE_STALE {ended_s:.2f} s (wall) after the kill "
          f"(state_timeout_wall_s {CONTROLLER.state_timeout_wall_s} s)")
    h.spin_until(lambda: commands.all and commands.all[-1][0] > killed_at, 10.0, "the safe-stop command")
    settled_at = time.monotonic() + 1.0  # commands sent before the kill may still be on their way (reliable)
    h.spin_until(lambda: time.monotonic() > settled_at, 5.0, "commands in flight")
    safe = commands.last
    assert np.all(np.asarray(safe.effort) == 0.0) and np.all(np.asarray(safe.kd) > 0.0)  # damping only
    assert controller.alive(), controller.log()
    assert "left tracking (STATE_STALE)" in controller.log()


@pytest.mark.slow
def test_a_killed_controller_puts_the_sim_on_damping_within_its_command_timeout(h):
    sim, controller = start(h, lockstep=False)
    odom, joints = Log(h, Odometry, "/odom", SENSOR), Log(h, JointState, "/joint_states", SENSOR)
    commands = Log(h, JointCommand, "/joint_command", RELIABLE)
    diagnostics = Log(h, DiagnosticArray, "/diagnostics", 10)
    executing(h, odom, joints, hold_s=30.0, stand_s=0.3)
    controller.send_signal(signal.SIGKILL)
    killed_at = time.monotonic()

    def sim_status() -> dict[str, str] | None:
        for arrived, message in reversed(diagnostics.all):
            for status in message.status:
                if status.name == "sim: simulation" and arrived > killed_at:
                    level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                    return {kv.key: kv.value for kv in status.values} | {"level": level}
        return None

    # command_timeout_s of sim time is command_timeout_s / REAL_TIME_FACTOR of wall time, plus a report (1 s wall)
    wait_s = SIM.command_timeout_s / REAL_TIME_FACTOR + DDS_SLACK_S + 1.0
    h.spin_until(lambda: (sim_status() or {}).get("command_timed_out") == "True", 3.0 * wait_s,
                 "the sim to report its command timeout")
    status = sim_status()
    last_command_s = float(status["last_command_at_s"])
    timed_out_s = float(status["command_timed_out_at_s"])
    assert status["level"] == 2  # ERROR
    # The sim's own account against what was sent: the last command the test saw is the one it names.
    sent_s = max(_t(m.header.stamp) for _, m in commands.all)
    assert abs(last_command_s - sent_s) <= 0.05, (last_command_s, sent_s)
    # The node checks before each control period's step: at most one period past the timeout (and float slack).
    latest_s = SIM.command_timeout_s + 1.5 * SIM.control_period_s
    assert SIM.command_timeout_s <= timed_out_s - last_command_s <= latest_s, (last_command_s, timed_out_s)
    # What the joints got: before the timeout the controller's torques (holding the stance against gravity),
    # after it damping only, tau = -kd * dq (the published effort is the last physics step's, half a period old).
    robot = RobotModel.from_yaml()

    def residual(message) -> float:
        order = [list(message.name).index(n) for n in robot.joint_names]
        effort, velocity = np.asarray(message.effort)[order], np.asarray(message.velocity)[order]
        return float(np.median(np.abs(effort + SIM.command_timeout_kd_n_m_s_rad * velocity)))

    states = [m for _, m in joints.all]
    before = [residual(m) for m in states if last_command_s - 0.05 < _t(m.header.stamp) < last_command_s]
    after = [residual(m) for m in states if _t(m.header.stamp) > timed_out_s + SIM.control_period_s]
    assert before and after
    assert np.median(before) > 1.0, before  # N m: the controller was holding the robot up
    assert np.median(after) < 0.3, after  # damping only
    print(f"controller killed: damping only {timed_out_s - last_command_s:.4f} s (sim) after the last command "
          f"(command_timeout_s {SIM.command_timeout_s} s); |tau + kd dq| median {np.median(before):.2f} N m before, "
          f"{np.median(after):.4f} N m after")
    assert sim.alive(), sim.log()
    assert "joint drivers on damping only" in sim.log()
