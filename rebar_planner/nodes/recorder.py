"""recorder node: records topics into a rosbag2 directory (MCAP), as ``ros2 bag record -s mcap`` would.

Polls the graph for the chosen topics (they may appear late), subscribes to each once it has a
publisher, with a QoS that matches every publisher (transient_local where all publishers are
latched, so their last message is recorded too), raw: payloads are written as received. The
bag (``rebar_planner.bag.BagWriter``) is flushed every ``flush_period_s``, split by size or
duration, and closed cleanly on SIGINT; a killed recorder still leaves a bag that opens.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.parameter import Parameter

from rebar_planner.bag import BagError, BagWriter, TopicMetadata, WriterOptions
from rebar_planner.bag.qos import request_for_offers
from rebar_planner.bag.ros_interop import from_rclpy, message_class, to_rclpy
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.spin import run_node

# Every topic of the project (the README's node table), relative: resolved in the recorder's namespace.
PROJECT_TOPICS = [
    "rebar_grid", "rebar_grid/markers", "torso_path", "contact_plan", "contact_plan/markers",
    "whole_body_trajectory", "joint_states", "imu", "odom", "joint_command", "/clock",
    "trial_report", "tf", "tf_static", "robot_description", "diagnostics",
]  # fmt: skip


def default_bag_name() -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, the name ``ros2 bag record`` picks."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class RecorderNode(Node):
    """Subscribes to the chosen topics as they appear and writes what arrives into one bag."""

    def __init__(self) -> None:
        super().__init__("recorder")
        declared = NodeParameters(self)
        declare = declared.declare_plain
        p = {
            "bag_path": declare("bag_path", "", "bag directory; empty: ./rosbag2_YYYY_MM_DD-HH_MM_SS"),
            "topics": declare("topics", PROJECT_TOPICS, "topics to record (those that appear later are picked up)"),
            "all_topics": declare("all_topics", False, "true: record every topic that has a publisher"),
            "discovery_period_s": declare("discovery_period_s", 0.1, "graph polling period for new topics, s",
                                          low=0.0),
            "flush_period_s": declare("flush_period_s", 1.0, "at most this much data is lost if killed, s", low=0.0),
            "subscription_depth": declare("subscription_depth", 100, "history depth of each subscription", low=1),
            "compression": declare("compression", "zstd", "chunk compression", choices=("zstd", "lz4", "none")),
            "chunk_size_bytes": declare("chunk_size_bytes", WriterOptions.chunk_size_bytes, "MCAP chunk size, bytes",
                                        low=1),
            "max_bagfile_size_bytes": declare("max_bagfile_size_bytes", 0,
                                              "split when a file reaches this size, bytes (0: never)", low=0),
            "max_bagfile_duration_s": declare("max_bagfile_duration_s", 0.0,
                                              "split when a file spans longer than this, s (0: never)", low=0.0),
            "custom_data": declare("custom_data", Parameter.Type.STRING_ARRAY,
                                   "key=value entries stored in the bag's metadata"),
        }
        declared.refuse_unknown_overrides()
        bag_path = Path(p["bag_path"] or default_bag_name())
        custom = dict(entry.partition("=")[::2] for entry in p["custom_data"] or [] if entry)
        options = WriterOptions(
            compression=p["compression"],
            chunk_size_bytes=p["chunk_size_bytes"],
            max_bagfile_size_bytes=p["max_bagfile_size_bytes"],
            max_bagfile_duration_s=p["max_bagfile_duration_s"],
            custom_data=custom,
        )
        self._writer: BagWriter | None = BagWriter(bag_path, options)
        self._wanted = {self.resolve_topic_name(t) for t in p["topics"] if t}
        self._all_topics = bool(p["all_topics"])
        self._depth = int(p["subscription_depth"])
        self._recording: dict[str, object] = {}
        self._skipped: set[str] = set()
        what = "all topics" if self._all_topics else ", ".join(sorted(self._wanted))
        self.get_logger().info(f"recording into {bag_path}: {what}")
        self.create_timer(p["discovery_period_s"], self._discover)
        self.create_timer(p["flush_period_s"], self._flush)
        self._discover()

    @property
    def bag_path(self) -> Path:
        return self._writer.path if self._writer else Path()

    def _wants(self, topic: str) -> bool:
        return self._all_topics or topic in self._wanted

    def _skip(self, topic: str, reason: str) -> None:
        if topic not in self._skipped:
            self._skipped.add(topic)
            self.get_logger().warning(f"not recording {topic}: {reason}")

    def _discover(self) -> None:
        """Subscribe to every wanted topic that now has a publisher."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recording or topic in self._skipped or not self._wants(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"published with several types {types}")
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # subscribing before a latched publisher exists would miss its message
            self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic: str, type_name: str, publishers: list) -> None:
        try:
            msg_type = message_class(type_name)
            offered = [from_rclpy(info.qos_profile) for info in publishers]
            type_hash = str(publishers[0].topic_type_hash)  # "INVALID" if the rmw has none: the writer looks it up
            self._writer.create_topic(
                TopicMetadata(topic, type_name, "cdr", offered, type_hash if type_hash.startswith("RIHS") else "")
            )
        except BagError as exc:
            self._skip(topic, str(exc))
            return
        qos = to_rclpy(request_for_offers(offered, self._depth))
        callback = functools.partial(self._on_message, topic)
        self._recording[topic] = self.create_subscription(msg_type, topic, callback, qos, raw=True)
        self.get_logger().info(f"recording {topic} [{type_name}] ({qos.reliability.name}, {qos.durability.name})")

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self._writer is not None:
            self._writer.write(topic, data, self.get_clock().now().nanoseconds, info.get("source_timestamp"))

    def _flush(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    def close_bag(self) -> None:
        """Finish the bag (summary, final metadata.yaml); safe to call twice."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()
            if self.context.ok():  # after SIGINT the context is already shut down: no /rosout
                self.get_logger().info(f"bag closed: {writer.path} ({writer.metadata.message_count} messages)")

    def destroy_node(self) -> None:
        self.close_bag()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(RecorderNode, args, startup_errors=(BagError,))


if __name__ == "__main__":
    main()
