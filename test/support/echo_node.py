"""A test peer process: echoes every rebar_msgs_py message, serves every service and action type.

Messages on /echo/in/<Type> come back on /echo/out/<Type>. Service /echo/<Type> answers
with a response filled from a seed equal to the request's serialized length; action
/echo/<Type> sends one such feedback and result.
"""

import inspect
import random
import sys
import time

import rclpy
import rebar_msgs_py.action
import rebar_msgs_py.msg
import rebar_msgs_py.srv
from rclpy.action import ActionServer
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

sys.path.insert(0, __file__.rsplit("/support/", 1)[0])
from support.fill import fill

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def interface_types(module):
    """The top-level interface classes of a generated module (not their _Request/_Event parts)."""
    return [c for name, c in inspect.getmembers(module, inspect.isclass) if "_" not in name]


class EchoNode(Node):
    def __init__(self) -> None:
        super().__init__("echo")
        self._pubs = {}
        for cls in interface_types(rebar_msgs_py.msg):
            name = cls.__name__
            self._pubs[name] = self.create_publisher(cls, f"/echo/out/{name}", QOS)
            self.create_subscription(cls, f"/echo/in/{name}", lambda m, n=name: self._pubs[n].publish(m), QOS)
        for cls in interface_types(rebar_msgs_py.srv):
            self.create_service(cls, f"/echo/{cls.__name__}", self._answer)
        self._actions = [ActionServer(self, cls, f"/echo/{cls.__name__}", self._execute(cls))
                         for cls in interface_types(rebar_msgs_py.action)]

    def _answer(self, request, response):
        return fill(response, random.Random(len(serialize_message(request))))

    def _execute(self, cls):
        def execute(goal_handle):
            seed = len(serialize_message(goal_handle.request))
            for _ in range(10):  # repeated: the client's feedback subscription may still be matching
                goal_handle.publish_feedback(fill(cls.Feedback(), random.Random(seed)))
                time.sleep(0.05)
            goal_handle.succeed()
            return fill(cls.Result(), random.Random(seed + 1))
        return execute


def main() -> None:
    rclpy.init()
    node = EchoNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
