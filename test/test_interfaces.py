"""Every rebar_msgs_py message crosses a process boundary intact; every service and action type answers."""

from __future__ import annotations

import inspect
import random
import sys
from pathlib import Path

import pytest
import rebar_msgs_py.action
import rebar_msgs_py.msg
import rebar_msgs_py.srv
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from test.support.fill import differences, fill

ECHO = Path(__file__).parent / "support" / "echo_node.py"
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def types_in(module, marker: str) -> list[type]:
    return [c for name, c in inspect.getmembers(module, inspect.isclass) if "_" not in name and hasattr(c, marker)]


MESSAGES = types_in(rebar_msgs_py.msg, "get_fields_and_field_types")
SERVICES = types_in(rebar_msgs_py.srv, "Request")
ACTIONS = types_in(rebar_msgs_py.action, "Goal")


def test_every_designed_interface_is_generated():
    names = {c.__name__ for c in MESSAGES + SERVICES + ACTIONS}
    assert {"Bar", "Obstacle", "RebarGrid", "Foothold", "ContactMode", "ContactPlan", "WholeBodyTrajectory",
            "TrialReport", "PlanTraversal", "SolveTransition", "AccumulateExperience"} <= names


@pytest.fixture
def echo(harness):
    harness.start_command([sys.executable, str(ECHO)], "echo", ready_service="/echo/SolveTransition")
    return harness


def test_messages_round_trip_between_processes(echo):
    for cls in MESSAGES:
        sent = fill(cls(), random.Random(cls.__name__))
        received = []
        sub = echo.node.create_subscription(cls, f"/echo/out/{cls.__name__}", received.append, QOS)
        pub = echo.node.create_publisher(cls, f"/echo/in/{cls.__name__}", QOS)
        echo.spin_until(lambda p=pub, s=sub: p.get_subscription_count() > 0 and s.get_publisher_count() > 0,
                        20.0, f"echo of {cls.__name__} matched")
        pub.publish(sent)
        echo.spin_until(lambda r=received: bool(r), 20.0, f"{cls.__name__} echoed")
        assert differences(sent, received[0]) == [], cls.__name__
        assert sent == received[0]
        echo.node.destroy_publisher(pub)
        echo.node.destroy_subscription(sub)


def test_every_service_type_is_callable_between_processes(echo):
    for cls in SERVICES:
        request = fill(cls.Request(), random.Random(cls.__name__))
        response = echo.call(cls, f"/echo/{cls.__name__}", request, timeout_s=20.0)
        expected = fill(cls.Response(), random.Random(len(serialize_message(request))))
        assert differences(expected, response) == [], cls.__name__


def test_every_action_type_gives_feedback_and_result(echo):
    for cls in ACTIONS:
        client = ActionClient(echo.node, cls, f"/echo/{cls.__name__}")
        echo.spin_until(client.server_is_ready, 20.0, f"action server {cls.__name__}")
        goal = fill(cls.Goal(), random.Random(cls.__name__))
        feedback: list = []
        sent = client.send_goal_async(goal, feedback_callback=lambda f, out=feedback: out.append(f.feedback))
        echo.spin_until(sent.done, 20.0, "goal accepted")
        result = sent.result().get_result_async()
        echo.spin_until(result.done, 20.0, "action result")
        echo.spin_until(lambda f=feedback: bool(f), 5.0, "action feedback")
        seed = len(serialize_message(goal))
        assert differences(fill(cls.Feedback(), random.Random(seed)), feedback[0]) == []
        assert differences(fill(cls.Result(), random.Random(seed + 1)), result.result().result) == []
        client.destroy()


def test_stop_codes_equal_the_execute_trajectory_result_constants():
    from rebar_msgs_py.action import ExecuteTrajectory

    from rebar_planner.core.control.outcome import StopCode

    constants = {name: value for name, value in inspect.getmembers(ExecuteTrajectory.Result)
                 if name.isupper() and isinstance(value, int)}
    assert constants == {code.name: code.value for code in StopCode}
    assert ExecuteTrajectory.Result().code == StopCode.UNKNOWN  # an unfilled result claims nothing


@pytest.mark.parametrize("srv, status_type", [("PlanTraversal", "PlanStatus"), ("SolveTransition", "TransitionStatus")])
def test_planning_statuses_equal_the_service_response_constants(srv, status_type):
    import rebar_planner.core.status as status

    response = getattr(rebar_msgs_py.srv, srv).Response
    enum_type = getattr(status, status_type)
    constants = {name: value for name, value in inspect.getmembers(response)
                 if name.isupper() and isinstance(value, int)}
    assert constants == {code.name: code.value for code in enum_type}
    assert response().status == enum_type.OK  # an unfilled response's status is 0
    assert enum_type.of(255) == enum_type.SOLVER_FAILURE  # a newer interface's code is no success
    assert enum_type.BUSY.name == "BUSY"
