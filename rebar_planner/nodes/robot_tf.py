"""The robot for RViz and Foxglove: ``/robot_description``, ``/tf_static`` and ``/tf`` of every URDF link.

What robot_state_publisher would send, from the controller's estimated state: the URDF text latched on
``/robot_description``; on ``/tf_static`` the world -> odom frame (identity: the estimate's world is the
grid's) and every fixed joint; on ``/tf`` the odom -> root-link transform (the estimated base pose) and
every moving joint, stamped with the state's time.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from rebar_planner.core.link_transforms import edge_transforms, link_tree
from rebar_planner.core.robot import RobotModel
from rebar_planner.nodes.qos import LATCHED, TF

ODOM_FRAME = "odom"


def transform_msg(parent: str, child: str, pose: pin.SE3, stamp) -> TransformStamped:
    """A TransformStamped of ``child`` in ``parent`` (m, quaternion xyzw)."""
    msg = TransformStamped()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, parent, child
    t, quat = pose.translation, pin.Quaternion(pose.rotation).coeffs()  # x, y, z, w
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = map(float, t)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = map(float, quat)
    return msg


class RobotTfPublisher:
    """Publishes the robot's description and link transforms for ``robot`` from a node."""

    def __init__(self, node: Node, robot: RobotModel, world_frame: str = "map") -> None:
        self.robot = robot
        self.data = robot.model.createData()
        self.root, edges = link_tree(robot.model)
        self._moving = [e for e in edges if not e.fixed]
        self._tf_pub = node.create_publisher(TFMessage, "tf", TF)
        static_pub = node.create_publisher(TFMessage, "tf_static", LATCHED)
        description_pub = node.create_publisher(String, "robot_description", LATCHED)
        description_pub.publish(String(data=robot.config.urdf_path.read_text()))
        stamp = node.get_clock().now().to_msg()
        fixed = edge_transforms(robot.model, self.data, pin.neutral(robot.model), [e for e in edges if e.fixed])
        static_pub.publish(TFMessage(transforms=[transform_msg(world_frame, ODOM_FRAME, pin.SE3.Identity(), stamp)]
                                     + [transform_msg(e.parent, e.child, pose, stamp) for e, pose in fixed]))
        self._keep = (static_pub, description_pub)  # latched publishers must live as long as the node

    def publish(self, q: np.ndarray, stamp) -> None:
        """``/tf`` at pinocchio configuration ``q`` (base xyz, quaternion xyzw, joints), stamped ``stamp``."""
        base = pin.XYZQUATToSE3(q[0:7])
        moving = edge_transforms(self.robot.model, self.data, q, self._moving)
        self._tf_pub.publish(TFMessage(transforms=[transform_msg(ODOM_FRAME, self.root, base, stamp)]
                                       + [transform_msg(e.parent, e.child, pose, stamp) for e, pose in moving]))
