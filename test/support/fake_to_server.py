"""A test peer process: a SolveTransition server that answers in ``delay_s`` without solving anything.

    fake_to_server.py SERVICE [--delay-s S] [--hang-from N] [--fail-status CODE]

Each answer is a success of cost 1 whose final state is the request's initial state (the
contact planner keeps a foot whose state is off its planned bar at the planned coparameter)
and whose segment is two knots of that state, so trials run to the goal in well under a
second per transition. From request number ``N`` on (1-based) it prints ``hanging on request
N`` and never answers: a server killed in the middle of a solve. Like the to_server it solves
one request at a time and answers BUSY to the others. With ``--fail-status`` every answer is a
failure with that SolveTransition status instead.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import threading
import time

import numpy as np
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rebar_msgs_py.srv import SolveTransition

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.status import TransitionStatus
from rebar_planner.core.trajectory import WholeBodyTrajectory
from rebar_planner.nodes.conversions import trajectory_to_msg
from rebar_planner.nodes.qos import service_qos


class FakeToServer(Node):
    """Answers every SolveTransition with a standing-still success after ``delay_s``."""

    def __init__(self, service: str, delay_s: float, hang_from: int, fail_status: int = 0) -> None:
        super().__init__(service.strip("/").split("/")[0] or "fake_to_server")
        self.robot = RobotModel.from_yaml()
        self.delay_s, self.hang_from, self.fail_status = delay_s, hang_from, fail_status
        self.count = 0
        self._solving = threading.Lock()
        self.create_service(SolveTransition, service, self._on_request, qos_profile=service_qos(),
                            callback_group=ReentrantCallbackGroup())
        print(f"serving {service}", flush=True)

    def _on_request(self, request: SolveTransition.Request, response: SolveTransition.Response):
        if not self._solving.acquire(blocking=False):
            response.status, response.cost, response.message = int(TransitionStatus.BUSY), math.inf, "busy"
            return response
        try:
            self.count += 1
            print(f"request {self.count} seed {request.seed}", flush=True)
            if self.hang_from and self.count >= self.hang_from:
                print(f"hanging on request {self.count}", flush=True)
                while rclpy.ok():
                    time.sleep(1.0)
            time.sleep(self.delay_s)
            if self.fail_status:
                response.status, response.cost, response.message = self.fail_status, math.inf, "failed (fake)"
                response.solve_time = self.delay_s
                return response
            return self._standing_still(request, response)
        finally:
            self._solving.release()

    def _standing_still(self, request: SolveTransition.Request, response: SolveTransition.Response):
        state = np.asarray(request.initial_state, dtype=float)
        nq, nj = self.robot.nq, self.robot.nq - 7
        q = state[:nq]
        feet = self.robot.foot_positions(q)
        segment = WholeBodyTrajectory(
            time_s=np.array([0.0, 0.5]), base_pose=np.tile(q[:7], (2, 1)), joint_positions=np.tile(q[7:], (2, 1)),
            momentum=np.zeros((2, 6)), joint_velocities=np.zeros((2, nj)), contact_forces=np.zeros((2, 4, 3)),
            foot_positions=np.tile(feet, (2, 1, 1)), contact=np.ones((2, 4), dtype=bool),
            joint_names=list(self.robot.joint_names))
        response.success, response.status, response.cost = True, int(TransitionStatus.OK), 1.0
        response.message, response.solve_time = "standing still (fake)", self.delay_s
        response.segment, response.final_state = trajectory_to_msg(segment), [float(v) for v in state]
        response.landing_coparameter = 0.5
        return response


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("service")
    parser.add_argument("--delay-s", type=float, default=0.05)
    parser.add_argument("--hang-from", type=int, default=0, help="never answer from this request on (0: never)")
    parser.add_argument("--fail-status", type=int, default=0, help="answer every request with this failure status")
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=ros_args)
    node = FakeToServer(args.service, args.delay_s, args.hang_from, args.fail_status)
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        executor.spin()


if __name__ == "__main__":
    main()
