"""torso_planner node: the guiding torso path over the rebar grid (paper section VI-B).

Subscribes ``/rebar_grid`` (rebar_msgs_py/RebarGrid, latched); publishes ``/torso_path``
(nav_msgs/Path, latched) from the grid's start to its goal, recomputed whenever the grid
changes; serves ``plan_torso_path`` (nav_msgs/srv/GetPlan) for any start and goal (both
zero poses: the grid's). A failed request gets an empty path and a logged reason.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan
from rclpy.node import Node
from rebar_msgs_py.msg import RebarGrid as RebarGridMsg

from rebar_planner.core.torso import TorsoPath, TorsoPlanner, TorsoPlannerParameters
from rebar_planner.nodes.conversions import MessageError, grid_from_msg
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.qos import LATCHED
from rebar_planner.nodes.spin import run_node


class TorsoPlannerNode(Node):
    """Plans torso paths on the latest grid with core.torso.TorsoPlanner."""

    def __init__(self) -> None:
        super().__init__("torso_planner")
        declared = NodeParameters(self)
        self._params = declared.declare(TorsoPlannerParameters)
        declared.refuse_unknown_overrides()
        self.planner: TorsoPlanner | None = None
        self._fingerprint: str | None = None
        self._path_pub = self.create_publisher(Path, "torso_path", LATCHED)
        self.create_subscription(RebarGridMsg, "rebar_grid", self._on_grid, LATCHED)
        self.create_service(GetPlan, "plan_torso_path", self._on_plan)

    def _on_grid(self, msg: RebarGridMsg) -> None:
        try:
            grid = grid_from_msg(msg)
            if grid.fingerprint() == self._fingerprint and self.planner is not None:
                return
            self.planner = TorsoPlanner(grid, self._params)
            self._fingerprint = grid.fingerprint()
        except (MessageError, ValueError) as exc:
            self.get_logger().error(f"ignoring grid '{msg.name}': {exc}")
            return
        try:
            path = self.planner.plan()
        except ValueError as exc:
            self.get_logger().warning(f"grid '{grid.name}': no torso path from start to goal: {exc}")
            self._path_pub.publish(self._path_msg(None))
            return
        self._path_pub.publish(self._path_msg(path))
        self.get_logger().info(f"grid '{grid.name}': torso path of {len(path.points_xy)} points, cost {path.cost:.3f}")

    def _on_plan(self, request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        response.plan = self._path_msg(None)
        if self.planner is None:
            self.get_logger().warning("plan_torso_path: no grid received on /rebar_grid yet")
            return response
        start, goal = _xy(request.start.pose), _xy(request.goal.pose)
        if _is_zero(request.start.pose) and _is_zero(request.goal.pose):
            start, goal = None, None
        try:
            response.plan = self._path_msg(self.planner.plan(start, goal))
        except ValueError as exc:
            self.get_logger().warning(f"plan_torso_path: {exc}")
        return response

    def _path_msg(self, path: TorsoPath | None) -> Path:
        msg = Path()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.planner.grid.frame_id if self.planner is not None else "map"
        if path is None:
            return msg
        for (x, y), yaw in zip(path.points_xy.tolist(), path.headings().tolist(), strict=True):
            pose = PoseStamped()
            pose.header = msg.header
            pose.pose.position.x, pose.pose.position.y = x, y
            pose.pose.orientation.z, pose.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
            msg.poses.append(pose)
        return msg


def _xy(pose: Pose) -> np.ndarray:
    return np.array([pose.position.x, pose.position.y])


def _is_zero(pose: Pose) -> bool:
    p, q = pose.position, pose.orientation
    return all(v == 0.0 for v in (p.x, p.y, p.z, q.x, q.y, q.z)) and q.w in (0.0, 1.0)


def main(args: list[str] | None = None) -> None:
    run_node(TorsoPlannerNode, args)


if __name__ == "__main__":
    main()
