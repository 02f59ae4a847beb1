"""recorder node, as a process: what it records is read back identical by rosbags and mcap_ros2.

The nodes run as child processes of the launch-free harness (test/conftest.py's ``harness``
fixture: its own ROS domain, localhost discovery); the test's own publishers live on the
harness's in-process node in that domain.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from rebar_planner.bag import BagReader
from rebar_planner.harness import Harness, NodeProcess

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ fixtures shared with test_player_node


@pytest.fixture
def bag_domain(harness: Harness) -> int:
    """The harness's exclusive ROS_DOMAIN_ID (for nodes built in-process)."""
    return harness.domain_id


class Peer:
    """The harness's in-process rclpy node, for publishing and subscribing in the nodes' domain."""

    def __init__(self, harness: Harness) -> None:
        self.harness = harness
        self.node = harness.node

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        self.harness.spin_until(predicate, timeout_s, what)

    def spin_for(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.harness.spin_once(0.005)


@pytest.fixture
def peer(harness: Harness) -> Peer:
    return Peer(harness)


class NodeProcesses:
    """Node executables started through the harness, handed out as their Popen; the harness stops them."""

    def __init__(self, harness: Harness) -> None:
        self.harness = harness
        self.started: dict[int, NodeProcess] = {}  # by pid

    def start(self, executable: str, parameters: dict[str, Any]) -> subprocess.Popen:
        """Start without waiting for readiness (some tests expect the node to exit at once)."""
        same = sum(1 for node in self.started.values() if node.command[0].endswith(f"/{executable}"))
        name = executable if same == 0 else f"{executable}_{same}"  # one log file per process
        node = self.harness.start(executable, name=name, parameters=parameters)
        self.started[node.process.pid] = node
        return node.process

    def log(self, process: subprocess.Popen) -> str:
        return self.started[process.pid].log(tail_chars=1_000_000)

    def stop(self, process: subprocess.Popen) -> int:
        """SIGINT, then SIGTERM, then SIGKILL (the harness's order); the exit code."""
        return self.harness.stop(self.started[process.pid])


@pytest.fixture
def nodes(harness: Harness) -> NodeProcesses:
    return NodeProcesses(harness)


# ------------------------------------------------------------------ helpers


def wait_recording(peer: Peer, nodes: NodeProcesses, recorder: subprocess.Popen, topics: list[str]) -> None:
    """Until the recorder has subscribed to every topic (seen from the peer's graph)."""

    def subscribed() -> bool:
        if recorder.poll() is not None:
            raise AssertionError(f"recorder exited with {recorder.returncode}:\n{nodes.log(recorder)}")
        return all(peer.node.count_subscribers(t) > 0 for t in topics)

    peer.spin_until(subscribed, 30.0, f"the recorder to subscribe to {topics}")


def mcap_decoded(bag: Path) -> list[tuple[str, Any]]:
    out = []
    for path in sorted(bag.glob("*.mcap")):
        with path.open("rb") as f:
            out += [(c.topic, ros) for _, c, _, ros in make_reader(f, decoder_factories=[DecoderFactory()])
                    .iter_decoded_messages()]
    return out


# ------------------------------------------------------------------ tests


@pytest.mark.slow
def test_recorded_bag_reads_back_identical_with_both_readers(peer: Peer, nodes: NodeProcesses, tmp_path: Path) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from rebar_planner.nodes.qos import LATCHED

    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched_pub = peer.node.create_publisher(String, "/latched", LATCHED)
    chatter_pub = peer.node.create_publisher(String, "/chatter", reliable)
    joints_pub = peer.node.create_publisher(JointState, "/joint_states", reliable)
    sensor_pub = peer.node.create_publisher(String, "/sensor", qos_profile_sensor_data)
    latched = String(data="published before the recorder started")
    latched_pub.publish(latched)

    topics = ["/latched", "/chatter", "/joint_states", "/sensor"]
    bag = tmp_path / "run"
    recorder = nodes.start("recorder", {"bag_path": str(bag), "topics": topics, "flush_period_s": 0.2})
    wait_recording(peer, nodes, recorder, topics)
    peer.spin_for(0.5)  # let the recorder's subscriptions match on its side too

    published: dict[str, list] = {"/latched": [latched], "/chatter": [], "/joint_states": []}
    for i in range(30):
        chatter = String(data=f"message {i}")
        joints = JointState(name=["FL_hip_joint", "RR_calf_joint"], position=[0.01 * i, -1.5], velocity=[i * 1.0, 0.0])
        joints.header.stamp.sec, joints.header.frame_id = i, "base"
        chatter_pub.publish(chatter)
        joints_pub.publish(joints)
        sensor_pub.publish(String(data=f"sensor {i}"))
        published["/chatter"].append(chatter)
        published["/joint_states"].append(joints)
        peer.spin_for(0.01)
    peer.spin_for(0.5)
    assert nodes.stop(recorder) == 0, nodes.log(recorder)

    classes = {"/latched": String, "/chatter": String, "/joint_states": JointState, "/sensor": String}
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as reader:
        read: dict[str, list] = {t: [] for t in topics}
        for connection, _, raw in reader.messages():
            read[connection.topic].append(bytes(raw))
            typestore.deserialize_cdr(raw, connection.msgtype)  # rosbags can decode what DDS delivered
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    for topic, messages in published.items():
        assert [deserialize_message(raw, classes[topic]) for raw in read[topic]] == messages, topic
    sensor = [deserialize_message(raw, String).data for raw in read["/sensor"]]
    assert sensor and sensor == [f"sensor {i}" for i in range(30)][: len(sensor)]  # best effort: a prefix at least
    assert qos["/latched"].durability.name == "TRANSIENT_LOCAL" and qos["/sensor"].reliability.name == "BEST_EFFORT"

    decoded = mcap_decoded(bag)
    assert [ros.data for topic, ros in decoded if topic == "/chatter"] == [m.data for m in published["/chatter"]]
    joints = [ros for topic, ros in decoded if topic == "/joint_states"]
    assert [list(j.position) for j in joints] == [list(m.position) for m in published["/joint_states"]]
    assert [j.header.stamp.sec for j in joints] == list(range(30))

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in info["topics_with_message_count"]}
    assert hashes["/joint_states"] == str(peer.node.get_publishers_info_by_topic("/joint_states")[0].topic_type_hash)
    assert not BagReader(bag).metadata_was_stale and BagReader(bag).complete


@pytest.mark.slow
def test_kill_9_mid_run_leaves_a_bag_that_opens(peer: Peer, nodes: NodeProcesses, tmp_path: Path) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    bag = tmp_path / "run"
    flush_period_s = 0.2
    recorder = nodes.start("recorder", {"bag_path": str(bag), "topics": ["/chatter"], "flush_period_s": flush_period_s})
    time.sleep(1.0)
    pub = peer.node.create_publisher(String, "/chatter", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    wait_recording(peer, nodes, recorder, ["/chatter"])  # the topic appeared after the recorder started
    peer.spin_for(0.5)
    sent: list[tuple[float, str]] = []
    for i in range(150):
        pub.publish(String(data=f"message {i}"))
        sent.append((time.monotonic(), f"message {i}"))
        peer.spin_for(0.01)
    os.killpg(recorder.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    recorder.wait()
    assert recorder.returncode == -signal.SIGKILL

    texts = [m for _, m in sent]
    with RosbagsReader(bag) as reader:
        rosbags_texts = [deserialize_message(bytes(raw), String).data for _, _, raw in reader.messages()]
    mcap_texts = [ros.data for _, ros in mcap_decoded(bag)]
    assert rosbags_texts == mcap_texts == texts[: len(rosbags_texts)]
    # Everything sent more than a flush period (plus delivery slack) before the kill is on disk.
    settled = sum(1 for t, _ in sent if t < killed_at - flush_period_s - 0.3)
    assert len(rosbags_texts) >= settled > 50
    ours = BagReader(bag)
    assert not ours.complete
    assert [deserialize_message(m.data, String).data for m in ours.messages()] == rosbags_texts


@pytest.mark.slow
def test_recorder_refuses_an_existing_bag_directory(nodes: NodeProcesses, tmp_path: Path) -> None:
    (tmp_path / "taken").mkdir()
    recorder = nodes.start("recorder", {"bag_path": str(tmp_path / "taken")})
    assert recorder.wait(30) == 1
    assert "already exists" in nodes.log(recorder)


def same(published: Any, decoded: Any, path: str = "msg") -> list[str]:
    """Field-by-field differences between an rclpy message and a decoded one (rosbags or mcap_ros2)."""
    if hasattr(published, "get_fields_and_field_types"):
        out = []
        for name in published.get_fields_and_field_types():
            out += same(getattr(published, name), getattr(decoded, name), f"{path}.{name}")
        return out
    if hasattr(published, "__len__") and not isinstance(published, (str, bytes)):
        if len(published) != len(decoded):
            return [f"{path}: length {len(published)} != {len(decoded)}"]
        return [d for i, (x, y) in enumerate(zip(published, decoded, strict=True)) for d in same(x, y, f"{path}[{i}]")]
    if isinstance(published, bytes) and not isinstance(decoded, bytes):
        decoded = bytes([decoded]) if isinstance(decoded, int) else bytes(decoded)
    return [] if published == decoded else [f"{path}: {published!r} != {decoded!r}"]


@pytest.mark.slow
def test_project_message_types_are_recorded_with_their_definitions(
    peer: Peer, nodes: NodeProcesses, tmp_path: Path
) -> None:
    import random

    import rebar_msgs_py.msg as project
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.typesys import get_types_from_msg

    from rebar_planner.nodes.qos import LATCHED
    from test.support.fill import fill

    names = sorted(n for n in dir(project) if isinstance(getattr(project, n), type) and not n.startswith("_"))
    assert {"RebarGrid", "ContactPlan", "WholeBodyTrajectory", "TrialReport"} <= set(names)
    rng = random.Random(7)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    publishers, published = {}, {}
    for name in names:
        topic = f"/project/{name}"
        publishers[topic] = peer.node.create_publisher(getattr(project, name), topic,
                                                       LATCHED if name == "RebarGrid" else reliable)
        published[topic] = [fill(getattr(project, name)(), rng) for _ in range(3)]
    bag = tmp_path / "run"
    recorder = nodes.start("recorder", {"bag_path": str(bag), "topics": list(publishers), "flush_period_s": 0.2})
    wait_recording(peer, nodes, recorder, list(publishers))
    peer.spin_for(0.5)
    for topic, messages in published.items():
        for msg in messages:
            publishers[topic].publish(msg)
            peer.spin_for(0.005)
    peer.spin_for(0.5)
    assert nodes.stop(recorder) == 0, nodes.log(recorder)

    typestore = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as reader:
        for connection in reader.connections:
            assert connection.msgdef.data.startswith(Path(
                sys.prefix, "share", "rebar_msgs_py", "msg", connection.msgtype.split("/")[-1] + ".msg").read_text())
            typestore.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        read: dict[str, list] = {}
        for connection, _, raw in reader.messages():
            read.setdefault(connection.topic, []).append(typestore.deserialize_cdr(raw, connection.msgtype))
    decoded: dict[str, list] = {}
    for topic, ros in mcap_decoded(bag):
        decoded.setdefault(topic, []).append(ros)
    for topic, messages in published.items():
        assert len(read[topic]) == len(decoded[topic]) == len(messages), topic
        for sent, by_rosbags, by_mcap in zip(messages, read[topic], decoded[topic], strict=True):
            assert same(sent, by_rosbags) == [] and same(sent, by_mcap) == [], topic


RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")  # every rclpy node has these


def declared_parameters(node_class, bag_domain: int, overrides: list[str]) -> dict[str, Any]:
    """Build the node in-process (default context on the test's domain); its parameters and values."""
    import rclpy

    rclpy.init(args=["--ros-args", *[a for o in overrides for a in ("-p", o)]], domain_id=bag_domain)
    try:
        node = node_class()
        try:
            params = node.get_parameters_by_prefix("").items()
            return {name: p.value for name, p in params if name not in RCLPY_PARAMETERS}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def parameter_file(name: str) -> dict[str, Any]:
    return yaml.safe_load((REPO / "config" / "params" / f"{name}.yaml").read_text())["/**"]["ros__parameters"]


def test_recorder_yaml_lists_the_node_defaults(bag_domain: int, tmp_path: Path) -> None:
    from rebar_planner.nodes.recorder import RecorderNode

    declared = declared_parameters(RecorderNode, bag_domain, [f"bag_path:={tmp_path / 'run'}"])
    in_file = parameter_file("recorder")
    assert set(in_file) == set(declared)
    unset = ("bag_path", "custom_data")  # custom_data has no default: the file lists [""], its empty entry ignored
    assert {k: v for k, v in in_file.items() if k not in unset} == {k: declared[k] for k in in_file if k not in unset}
    assert (tmp_path / "run" / "metadata.yaml").is_file()
