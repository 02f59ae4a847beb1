"""BagWriter: the bag directory Jazzy's ``ros2 bag record -s mcap`` writes, read by independent readers."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rebar_planner.bag import BagError, BagReader, BagWriter, QosProfile, TopicMetadata, WriterOptions
from rebar_planner.bag.qos import (
    INFINITE_NS,
    offer_for_playback,
    profiles_from_yaml,
    profiles_to_yaml,
    request_for_offers,
)
from rebar_planner.bag.schemas import SEPARATOR, message_definition, type_description_hash

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_000_000_000
LATCHED = QosProfile(history="unknown", depth=0, reliability="reliable", durability="transient_local",
                     deadline_ns=INFINITE_NS, lifespan_ns=INFINITE_NS, liveliness="automatic",
                     liveliness_lease_duration_ns=INFINITE_NS)


def read_ros2_messages(path: Path) -> list:
    """Every message of one MCAP file decoded by mcap_ros2 from the file's own schemas."""
    with Path(path).open("rb") as f:
        return list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def string_cdr(text: str) -> bytes:
    msg = TYPESTORE.types["std_msgs/msg/String"](data=text)
    return bytes(TYPESTORE.serialize_cdr(msg, "std_msgs/msg/String"))


def joint_state_cdr(i: int) -> bytes:
    t = TYPESTORE.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=7 * i), frame_id="base"),
        name=["FL_hip_joint", "FR_hip_joint"],
        position=np.array([0.1 * i, -0.2 * i]),
        velocity=np.array([1.0, 2.0]),
        effort=np.array([], dtype=np.float64),
    )
    return bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def write_sample_bag(path: Path, n: int = 50, options: WriterOptions | None = None) -> list[tuple[str, int, bytes]]:
    """Two topics interleaved, 10 ms apart; returns (topic, log time ns, payload) in write order."""
    written = []
    with BagWriter(path, options) as writer:
        writer.create_topic(TopicMetadata("/chatter", "std_msgs/msg/String", offered_qos_profiles=[LATCHED]))
        writer.create_topic(TopicMetadata("/joint_states", "sensor_msgs/msg/JointState"))
        for i in range(n):
            for topic, data in (("/chatter", string_cdr(f"hello {i}")), ("/joint_states", joint_state_cdr(i))):
                t = T0_NS + 10_000_000 * len(written)
                writer.write(topic, data, t, t - 1000)
                written.append((topic, t, data))
    return written


def test_metadata_yaml_is_version_9_as_jazzy_writes_it(tmp_path: Path) -> None:
    written = write_sample_bag(tmp_path / "run", n=20)
    text = (tmp_path / "run" / "metadata.yaml").read_text()
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert list(info) == [
        "version", "storage_identifier", "duration", "starting_time", "message_count", "topics_with_message_count",
        "compression_format", "compression_mode", "relative_file_paths", "files", "custom_data", "ros_distro",
    ]  # fmt: skip
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["message_count"] == len(written) == info["files"][0]["message_count"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == written[0][1]
    assert info["duration"]["nanoseconds"] == written[-1][1] - written[0][1]
    assert info["compression_format"] == "" and info["compression_mode"] == "" and info["custom_data"] is None
    chatter = info["topics_with_message_count"][0]
    assert chatter["message_count"] == 20
    meta = chatter["topic_metadata"]
    assert meta["type_description_hash"] == type_description_hash("std_msgs/msg/String")
    assert meta["type_description_hash"].startswith("RIHS01_")
    qos = meta["offered_qos_profiles"][0]  # v9: a YAML list, policies by name
    assert qos["durability"] == "transient_local" and qos["reliability"] == "reliable"
    assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert 'compression_format: ""' in text and "custom_data: ~" in text


def test_mcap_file_has_ros2_profile_schemas_channels_and_rosbag2_record(tmp_path: Path) -> None:
    write_sample_bag(tmp_path / "run", n=5)
    with (tmp_path / "run" / "run_0.mcap").open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        joint_text = schemas["sensor_msgs/msg/JointState"].data.decode()
        assert joint_text == message_definition("sensor_msgs/msg/JointState")
        assert SEPARATOR + "MSG: std_msgs/Header\n" in joint_text
        assert SEPARATOR + "MSG: builtin_interfaces/Time\n" in joint_text
        channels = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in channels.values())
        chatter = channels["/chatter"].metadata
        assert isinstance(chatter["offered_qos_profiles"], str)
        assert profiles_from_yaml(chatter["offered_qos_profiles"]) == [LATCHED]
        assert chatter["topic_type_hash"] == type_description_hash("std_msgs/msg/String")
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 2  # at open and at close, like rosbag2's update_metadata
    final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    assert final["version"] == 9 and final["message_count"] == 10


def test_dependency_text_follows_rosbag2_order_and_parses() -> None:
    text = message_definition("nav_msgs/msg/Odometry")
    order = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert order == [
        "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3", "std_msgs/Header",
        "builtin_interfaces/Time",
    ]  # fmt: skip
    types = get_types_from_msg(text, "nav_msgs/msg/Odometry")
    assert "geometry_msgs/msg/TwistWithCovariance" in types


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_rosbags_and_mcap_ros2_read_every_message(tmp_path: Path, compression: str) -> None:
    written = write_sample_bag(tmp_path / "run", n=30, options=WriterOptions(compression=compression))
    with RosbagsReader(tmp_path / "run") as reader:
        read = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        assert {c.topic: c.msgcount for c in reader.connections} == {"/chatter": 30, "/joint_states": 30}
    assert read == written
    decoded = read_ros2_messages(tmp_path / "run" / "run_0.mcap")
    assert [m.log_time for _, _, m, _ in decoded] == [t for _, t, _ in written]
    joints = [ros for _, channel, _, ros in decoded if channel.topic == "/joint_states"]
    for i, ros in enumerate(joints):
        assert ros.header.stamp.sec == i and list(ros.position) == [0.1 * i, -0.2 * i]
        assert ros.name == ["FL_hip_joint", "FR_hip_joint"] and ros.header.frame_id == "base"


def test_split_by_size_lists_every_file(tmp_path: Path) -> None:
    options = WriterOptions(compression="none", chunk_size_bytes=4096, max_bagfile_size_bytes=64 * 1024)
    written = write_sample_bag(tmp_path / "run", n=1500, options=options)
    meta = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    files = meta["relative_file_paths"]
    assert len(files) >= 3 and files == [f"run_{i}.mcap" for i in range(len(files))]
    assert sum(f["message_count"] for f in meta["files"]) == len(written)
    for name in files[:-1]:
        assert (tmp_path / "run" / name).stat().st_size < 64 * 1024 + 8 * 4096
    with RosbagsReader(tmp_path / "run") as reader:
        assert [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()] == written


def test_split_by_duration(tmp_path: Path) -> None:
    written = write_sample_bag(tmp_path / "run", n=50, options=WriterOptions(max_bagfile_duration_s=0.25))
    meta = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    # 100 messages 10 ms apart: a new file once a file spans more than 0.25 s.
    assert len(meta["files"]) == 4
    assert all(f["duration"]["nanoseconds"] <= 250_000_000 for f in meta["files"])
    with RosbagsReader(tmp_path / "run") as reader:
        assert [t for _, t, _ in reader.messages()] == [t for _, t, _ in written]


def test_killed_writer_leaves_a_bag_that_opens(tmp_path: Path) -> None:
    """SIGKILL after 40 flushed and 7 unflushed messages: both readers see exactly the 40."""
    script = textwrap.dedent(
        f"""
        import os, signal
        from rebar_planner.bag import BagWriter, TopicMetadata
        w = BagWriter({str(tmp_path / "run")!r})
        w.create_topic(TopicMetadata("/chatter", "std_msgs/msg/String"))
        payload = bytes.fromhex("00010000") + (4).to_bytes(4, "little") + b"abc\\0"
        for i in range(47):
            w.write("/chatter", payload, {T0_NS} + i * 1000)
            if i == 39:
                w.flush()
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    result = subprocess.run([sys.executable, "-c", script], cwd=Path(__file__).parents[1], timeout=60)
    assert result.returncode == -9
    with RosbagsReader(tmp_path / "run") as reader:
        times = [t for _, t, _ in reader.messages()]
    assert times == [T0_NS + i * 1000 for i in range(40)]
    decoded = read_ros2_messages(tmp_path / "run" / "run_0.mcap")
    assert [ros.data for _, _, _, ros in decoded] == ["abc"] * 40
    ours = BagReader(tmp_path / "run")
    assert not ours.complete and not ours.metadata_was_stale and ours.metadata.message_count == 40


def test_writer_rejects_bad_use(tmp_path: Path) -> None:
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "taken")
    with pytest.raises(BagError, match="compression 'gzip'"):
        WriterOptions(compression="gzip")
    with pytest.raises(BagError, match="unknown writer option"):
        WriterOptions.from_dict({"chunk_size": 3})
    with BagWriter(tmp_path / "run") as writer:
        with pytest.raises(BagError, match="'/nope' was not created"):
            writer.write("/nope", b"\x00\x01\x00\x00", T0_NS)
        with pytest.raises(BagError, match=r"no Nope\.msg"):
            writer.create_topic(TopicMetadata("/x", "std_msgs/msg/Nope"))
        writer.create_topic(TopicMetadata("/x", "std_msgs/msg/String"))
        with pytest.raises(BagError, match="already recorded as std_msgs/msg/String"):
            writer.create_topic(TopicMetadata("/x", "std_msgs/msg/Bool"))


# ------------------------------------------------------------------ QoS as rosbag2 stores it


def test_qos_reads_v8_integers_foxy_infinities_and_v9_names() -> None:
    v8 = ("- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n  deadline:\n    sec: 2147483647\n"
          "    nsec: 4294967295\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n  liveliness_lease_duration:\n"
          "    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false")
    (profile,) = profiles_from_yaml(v8)
    assert (profile.history, profile.depth, profile.reliability, profile.durability) == (
        "keep_last", 5, "best_effort", "transient_local")
    assert profile.deadline_ns == INFINITE_NS and profile.liveliness == "automatic"
    latched_yaml = profiles_to_yaml([LATCHED])
    assert profiles_from_yaml(latched_yaml) == [LATCHED]
    assert latched_yaml.startswith("- history: unknown\n  depth: 0\n  reliability: reliable\n")
    with pytest.raises(BagError, match="unknown policy 'sometimes'"):
        profiles_from_yaml(latched_yaml.replace("reliability: reliable", "reliability: sometimes"))


def test_subscription_and_playback_qos_follow_the_recorded_offers() -> None:
    volatile = QosProfile(durability="volatile")
    best_effort = QosProfile(reliability="best_effort")
    assert request_for_offers([LATCHED, LATCHED], 100).durability == "transient_local"
    mixed = request_for_offers([LATCHED, volatile], 100)
    assert (mixed.durability, mixed.reliability, mixed.depth) == ("volatile", "reliable", 100)
    assert request_for_offers([LATCHED, best_effort], 10).reliability == "best_effort"
    latched_again = offer_for_playback([LATCHED], 10)
    assert (latched_again.durability, latched_again.reliability, latched_again.depth) == ("transient_local",
                                                                                         "reliable", 1)
    assert offer_for_playback([best_effort], 10).reliability == "best_effort"
    assert offer_for_playback([LATCHED, volatile], 10).durability == "volatile"  # disagreeing offers
    assert offer_for_playback([], 10) == QosProfile(depth=10)


def test_rclpy_profiles_convert_both_ways() -> None:
    from rclpy.qos import qos_profile_sensor_data

    from rebar_planner.bag.ros_interop import from_rclpy, message_class, to_rclpy
    from rebar_planner.nodes.qos import LATCHED as LATCHED_RCLPY

    assert from_rclpy(LATCHED_RCLPY).latched and from_rclpy(LATCHED_RCLPY).depth == 1
    assert to_rclpy(from_rclpy(qos_profile_sensor_data)) == qos_profile_sensor_data
    assert to_rclpy(LATCHED).history.name == "SYSTEM_DEFAULT"  # "unknown" (as Fast DDS reports offers)
    assert message_class("sensor_msgs/msg/JointState").__name__ == "JointState"
    with pytest.raises(BagError, match="not importable"):
        message_class("no_such_pkg/msg/Thing")
