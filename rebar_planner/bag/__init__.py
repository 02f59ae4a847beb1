"""rosbag2 recording and replay: bag directories as Jazzy's ``ros2 bag record -s mcap`` writes them.

ROS-free: payloads are CDR bytes, QoS profiles are plain data (``qos.QosProfile``), and message
definitions come from the ``.msg`` files installed under an ament prefix; only ``ros_interop``
(QoS and message classes for the nodes) imports rclpy. The recorder and player nodes
(``rebar_planner.nodes.recorder`` / ``player``) are the ROS plumbing around this package.
"""

from rebar_planner.bag.errors import BagError
from rebar_planner.bag.metadata import BagMetadata, FileInformation, TopicInformation, TopicMetadata
from rebar_planner.bag.qos import QosProfile
from rebar_planner.bag.reader import BagMessage, BagReader
from rebar_planner.bag.writer import BagWriter, WriterOptions

__all__ = [
    "BagError",
    "BagMessage",
    "BagMetadata",
    "BagReader",
    "BagWriter",
    "FileInformation",
    "QosProfile",
    "TopicInformation",
    "TopicMetadata",
    "WriterOptions",
]
