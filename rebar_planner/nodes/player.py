"""player node: replays a rosbag2 directory (MCAP) with its recorded timing, like ``ros2 bag play``.

Each topic is published with the QoS its publishers offered when recorded (latched topics are
latched again), as the raw CDR bytes from the bag. Parameters: ``rate`` factor, ``loop``,
``start_offset_s`` (skip the bag's first seconds), ``topics`` filter, ``remap`` ("/from:=/to"),
``clock_publish_frequency_hz`` (publish /clock with bag time; 0 = off), ``delay_s`` and
``wait_for_subscribers_s`` before the first message. Playback runs on its own thread so that
timing does not wait for the executor; the node exits when done unless ``exit_when_done`` is false.
"""

from __future__ import annotations

import itertools
import threading
import time

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from rebar_planner.bag import BagError, BagReader
from rebar_planner.bag.playback import PlaybackTiming, parse_remaps
from rebar_planner.bag.qos import offer_for_playback
from rebar_planner.bag.ros_interop import message_class, to_rclpy
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.spin import run_node

_SLEEP_SLICE_S = 0.05  # longest single sleep, so that shutdown is noticed quickly


class PlayerNode(Node):
    """Publishes a bag's messages on their topics at their recorded times (scaled by ``rate``)."""

    def __init__(self) -> None:
        super().__init__("player")
        declared = NodeParameters(self)
        declare = declared.declare_plain
        p = {
            "bag_path": declare("bag_path", "", "required: the bag directory (or one .mcap file)"),
            "rate": declare("rate", 1.0, "playback speed factor", low=0.0),
            "loop": declare("loop", False, "true: start again at the end"),
            "start_offset_s": declare("start_offset_s", 0.0, "skipped from the bag's start, s", low=0.0),
            "topics": declare("topics", Parameter.Type.STRING_ARRAY,
                              "topics to replay (empty entries ignored); none: every topic of the bag"),
            "remap": declare("remap", Parameter.Type.STRING_ARRAY, "topic remappings, /from:=/to"),
            "clock_publish_frequency_hz": declare("clock_publish_frequency_hz", 0.0,
                                                  "publish /clock with bag time at this rate, Hz (0: off)", low=0.0),
            "delay_s": declare("delay_s", 0.0, "wait before the first message, s", low=0.0),
            "wait_for_subscribers_s": declare("wait_for_subscribers_s", 0.0,
                                              "wait at most this long until every topic has a subscriber, s", low=0.0),
            "publisher_depth": declare("publisher_depth", 10, "history of volatile topics (latched keep 1)", low=1),
            "exit_when_done": declare("exit_when_done", True, "false: stay up (latched topics stay available)"),
        }
        declared.refuse_unknown_overrides()

        if not p["bag_path"]:
            raise BagError("parameter bag_path is empty: which bag should be played?")
        self._reader = BagReader(p["bag_path"])
        if self._reader.metadata_was_stale:
            self.get_logger().warning(f"{p['bag_path']}: metadata.yaml is stale, using metadata rebuilt from the files")
        self._rate = float(p["rate"])
        self._loop = bool(p["loop"])
        self._offset_ns = round(float(p["start_offset_s"]) * 1e9)
        PlaybackTiming(0, 0, self._rate, self._offset_ns)  # validates rate and offset
        self._delay_s = float(p["delay_s"])
        self._wait_s = float(p["wait_for_subscribers_s"])
        self.exit_when_done = bool(p["exit_when_done"])
        remaps = parse_remaps([r for r in p["remap"] or [] if r])
        clock_hz = float(p["clock_publish_frequency_hz"])

        wanted = [t for t in p["topics"] or [] if t] or list(self._reader.topics)
        unknown = sorted(set(wanted) - set(self._reader.topics))
        if unknown:
            raise BagError(f"topics {unknown} are not in {p['bag_path']} (it has {sorted(self._reader.topics)})")
        if clock_hz > 0 and "/clock" in wanted:
            self.get_logger().info("publishing /clock from playback time; the recorded /clock is not replayed")
            wanted = [t for t in wanted if t != "/clock"]
        self._bag_publishers: dict[str, object] = {}
        for topic in wanted:
            meta = self._reader.topics[topic]
            try:
                msg_type = message_class(meta.type)
            except BagError as exc:
                self.get_logger().warning(f"not replaying {topic}: {exc}")
                continue
            qos = to_rclpy(offer_for_playback(meta.offered_qos_profiles, int(p["publisher_depth"])))
            self._bag_publishers[topic] = self.create_publisher(msg_type, remaps.get(topic, topic), qos)
        self._topics = list(self._bag_publishers)

        self._timing: PlaybackTiming | None = None
        self._timing_lock = threading.Lock()
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if clock_hz > 0 else None
        if self._clock_pub is not None:
            self.create_timer(1.0 / clock_hz, self._publish_clock)
        self.finished = Future()
        self.published = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name="playback", daemon=True)
        self._thread.start()

    # --- playback thread ------------------------------------------------------------------------
    def _sleep_until(self, wall_ns: int) -> bool:
        """Sleep until a ``time.monotonic_ns`` instant; False if playback is being stopped."""
        while not self._stop.is_set():
            remaining_s = (wall_ns - time.monotonic_ns()) / 1e9
            if remaining_s <= 0:
                return True
            time.sleep(min(remaining_s, _SLEEP_SLICE_S))
        return False

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self._wait_s
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(pub.get_subscription_count() > 0 for pub in self._bag_publishers.values()):
                return
            time.sleep(0.01)
        self.get_logger().warning(f"not every topic has a subscriber after {self._wait_s} s; playing anyway")

    def _play(self) -> None:
        try:
            if self._wait_s > 0:
                self._wait_for_subscribers()
            if not self._sleep_until(time.monotonic_ns() + round(self._delay_s * 1e9)):
                return
            bag_start = self._reader.metadata.starting_time_ns
            lateness_ns: list[int] = []
            while not self._stop.is_set():
                # Open the bag and decode the first chunk before the clock starts, so that the
                # first message is not late by the file's opening time.
                messages = self._reader.messages(self._topics, start_ns=bag_start + self._offset_ns)
                first = next(messages, None)
                if first is None:
                    break  # nothing (left) to play: no looping over an empty selection
                timing = PlaybackTiming(bag_start, time.monotonic_ns(), self._rate, self._offset_ns)
                with self._timing_lock:
                    self._timing = timing
                for message in itertools.chain([first], messages):
                    if not self._sleep_until(timing.due_wall_ns(message.log_time_ns)):
                        return
                    self._bag_publishers[message.topic].publish(message.data)
                    lateness_ns.append(time.monotonic_ns() - timing.due_wall_ns(message.log_time_ns))
                    self.published += 1
                if not self._loop:
                    break
            late_ms = sorted(x / 1e6 for x in lateness_ns) or [0.0]
            self.get_logger().info(f"playback finished: {self.published} messages, published late by "
                                   f"median {late_ms[len(late_ms) // 2]:.3f} ms, max {late_ms[-1]:.3f} ms")
        except Exception as exc:  # report on the node's log instead of dying silently in a thread
            self.get_logger().error(f"playback failed: {exc}")
        finally:
            self.finished.set_result(self.published)

    def _publish_clock(self) -> None:
        with self._timing_lock:
            timing = self._timing
        if timing is None or self.finished.done():
            return
        bag_ns = timing.bag_time_at(time.monotonic_ns())
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, 1_000_000_000)
        self._clock_pub.publish(msg)

    def destroy_node(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(PlayerNode, args, startup_errors=(BagError,),
             until=lambda node: node.finished if node.exit_when_done else None)


if __name__ == "__main__":
    main()
