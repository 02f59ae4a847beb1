"""BagReader: order across files, filters, and bags left behind by a crash (stale metadata, no summary)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import Reader as RosbagsReader

from rebar_planner.bag import BagError, BagReader, BagWriter, TopicMetadata, WriterOptions
from rebar_planner.bag.reader import reindex

T0_NS = 1_700_000_000_000_000_000


def string_cdr(text: str) -> bytes:
    body = text.encode() + b"\0"
    return b"\x00\x01\x00\x00" + len(body).to_bytes(4, "little") + body


def snapshot(bag: Path, into: Path) -> Path:
    """Copy a bag as it is on disk right now: what a crash at this instant would leave."""
    shutil.copytree(bag, into)
    return into


def test_messages_in_log_time_order_across_split_files(tmp_path: Path) -> None:
    options = WriterOptions(max_bagfile_duration_s=0.05)
    with BagWriter(tmp_path / "run", options) as writer:
        writer.create_topic(TopicMetadata("/a", "std_msgs/msg/String"))
        writer.create_topic(TopicMetadata("/b", "std_msgs/msg/String"))
        for i in range(40):
            writer.write("/a" if i % 3 else "/b", string_cdr(str(i)), T0_NS + i * 5_000_000)
    reader = BagReader(tmp_path / "run")
    assert len(reader.files) > 2 and reader.complete and not reader.metadata_was_stale
    times = [m.log_time_ns for m in reader.messages()]
    assert times == sorted(times) and len(times) == 40
    only_b = list(reader.messages(topics=["/b"]))
    assert [m.data for m in only_b] == [string_cdr(str(i)) for i in range(0, 40, 3)]
    assert all(m.type == "std_msgs/msg/String" for m in only_b)
    window = list(reader.messages(start_ns=T0_NS + 50_000_000, stop_ns=T0_NS + 100_000_000))
    assert [m.log_time_ns for m in window] == [T0_NS + i * 5_000_000 for i in range(10, 20)]
    with pytest.raises(BagError, match=r"no topic\(s\) \['/c'\]"):
        list(reader.messages(topics=["/c"]))


def test_crash_snapshot_without_summary_reads_up_to_last_commit(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "run", WriterOptions(compression="lz4"))
    writer.create_topic(TopicMetadata("/a", "std_msgs/msg/String"))
    for i in range(25):
        writer.write("/a", string_cdr(str(i)), T0_NS + i)
    writer.flush()
    for i in range(25, 30):
        writer.write("/a", string_cdr(str(i)), T0_NS + i)  # still in memory at the "crash"
    crashed = snapshot(tmp_path / "run", tmp_path / "crashed")
    writer.close()
    reader = BagReader(crashed)
    assert not reader.complete and not reader.metadata_was_stale
    assert [m.data for m in reader.messages()] == [string_cdr(str(i)) for i in range(25)]
    with RosbagsReader(crashed) as rosbags:
        assert len(list(rosbags.messages())) == 25


def test_stale_metadata_is_rebuilt_from_the_files_and_reindexed(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "run", WriterOptions(chunk_size_bytes=512))
    writer.create_topic(TopicMetadata("/a", "std_msgs/msg/String"))
    stale_yaml = (tmp_path / "run" / "metadata.yaml").read_text()  # no message yet
    for i in range(200):
        writer.write("/a", string_cdr(f"message {i}"), T0_NS + i * 1000)
    writer.close()
    (tmp_path / "run" / "metadata.yaml").write_text(stale_yaml)
    reader = BagReader(tmp_path / "run")
    assert reader.metadata_was_stale
    assert reader.metadata.message_count == 200 and reader.metadata.topic("/a").message_count == 200
    assert reader.metadata.files[0].duration_ns == 199 * 1000
    reindex(tmp_path / "run")
    fixed = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert fixed["message_count"] == 200 and fixed["topics_with_message_count"][0]["message_count"] == 200
    assert not BagReader(tmp_path / "run").metadata_was_stale


def test_damaged_tail_ends_the_readable_part(tmp_path: Path) -> None:
    """A chunk cut short (a write interrupted mid-way) hides only itself, for our reader."""
    writer = BagWriter(tmp_path / "run", WriterOptions(compression="none"))
    writer.create_topic(TopicMetadata("/a", "std_msgs/msg/String"))
    for i in range(10):
        writer.write("/a", string_cdr(str(i)), T0_NS + i)
    writer.flush()
    size_after_first = (tmp_path / "run" / "run_0.mcap").stat().st_size
    for i in range(10, 20):
        writer.write("/a", string_cdr(str(i)), T0_NS + i)
    writer.flush()
    crashed = snapshot(tmp_path / "run", tmp_path / "crashed")
    writer.close()
    mcap = crashed / "run_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[: size_after_first + 40])
    reader = BagReader(crashed)
    assert reader.metadata_was_stale and reader.metadata.message_count == 10
    assert [m.data for m in reader.messages()] == [string_cdr(str(i)) for i in range(10)]


def test_single_mcap_file_and_missing_pieces(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "run") as writer:
        writer.create_topic(TopicMetadata("/a", "std_msgs/msg/String"))
        writer.write("/a", string_cdr("x"), T0_NS)
    single = BagReader(tmp_path / "run" / "run_0.mcap")
    assert single.metadata.message_count == 1 and single.topics["/a"].type == "std_msgs/msg/String"
    assert single.metadata.ros_distro == "jazzy"  # from the file's rosbag2 record
    with pytest.raises(BagError, match="no bag at"):
        BagReader(tmp_path / "nothing")
    (tmp_path / "run" / "run_0.mcap").rename(tmp_path / "elsewhere.mcap")
    with pytest.raises(BagError, match=r"missing: \['run_0.mcap'\]"):
        BagReader(tmp_path / "run")


# ------------------------------------------------------------------ rebar bag info|plot|reindex


def write_run_bag(path: Path) -> None:
    """A small recorded "run": grid, torso path, reference trajectory, odometry 1 cm beside it, joint states."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import serialize_message
    from rebar_msgs_py.msg import Bar, RebarGrid, WholeBodyTrajectory
    from sensor_msgs.msg import JointState

    knots = 11
    times = [0.1 * k for k in range(knots)]
    base = [(0.3 + 0.1 * k, 0.75, 0.3) for k in range(knots)]
    poses = [v for x, y, z in base for v in (x, y, z, 0, 0, 0, 1)]
    trajectory = WholeBodyTrajectory(time_from_start=times, base_pose=poses)
    trajectory.header.stamp.sec = 100  # stamped: the reference starts at t = 100 s
    grid = RebarGrid(name="case", bars=[Bar(id=i) for i in range(3)])
    for i, bar in enumerate(grid.bars):
        bar.start.y = bar.end.y = 0.15 * i
        bar.end.x = 2.0
    torso = PathMsg(poses=[PoseStamped() for _ in range(3)])
    with BagWriter(path) as writer:
        for topic, type_name in (("/rebar_grid", "rebar_msgs_py/msg/RebarGrid"), ("/torso_path", "nav_msgs/msg/Path"),
                                 ("/whole_body_trajectory", "rebar_msgs_py/msg/WholeBodyTrajectory"),
                                 ("/odom", "nav_msgs/msg/Odometry"), ("/joint_states", "sensor_msgs/msg/JointState")):
            writer.create_topic(TopicMetadata(topic, type_name))
        writer.write("/rebar_grid", serialize_message(grid), T0_NS)
        writer.write("/torso_path", serialize_message(torso), T0_NS + 1)
        writer.write("/whole_body_trajectory", serialize_message(trajectory), T0_NS + 2)
        for k in range(2 * knots):  # every 50 ms over the trajectory's second, 1 cm off in y
            odom, joints = Odometry(), JointState(name=["a", "b"], position=[0.1 * k, -0.1 * k])
            odom.header.stamp.sec, odom.header.stamp.nanosec = 100, 50_000_000 * k
            joints.header.stamp = odom.header.stamp
            odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = 0.3 + 0.05 * k, 0.76, 0.3
            writer.write("/odom", serialize_message(odom), T0_NS + 10 + k)
            writer.write("/joint_states", serialize_message(joints), T0_NS + 10 + k)


@pytest.mark.slow
def test_rebar_bag_plot_writes_figures_and_tracking_error(tmp_path: Path, capsys) -> None:
    import json

    from rebar_planner.cli import main

    write_run_bag(tmp_path / "run")
    assert main(["bag", "plot", str(tmp_path / "run"), "--out", str(tmp_path / "figs")]) == 0
    report = json.loads((tmp_path / "figs" / "plots.json").read_text())
    assert set(report["figures"]) == {"top_view", "joint_states", "tracking"}
    assert all(Path(p).stat().st_size > 10_000 for p in report["figures"].values())
    assert report["tracking"]["samples"] == 21  # odom samples inside the reference's 1 s
    assert report["tracking"]["rms_position_error_m"] == pytest.approx(0.01, abs=1e-9)
    assert report["joint_states"] == {"samples": 22, "joints": ["a", "b"]}

    assert main(["bag", "info", str(tmp_path / "run"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {t["name"]: t["message_count"] for t in info["topics"]}["/odom"] == 22
    assert main(["bag", "info", str(tmp_path / "run")]) == 0
    assert "rebar_msgs_py/msg/WholeBodyTrajectory" in capsys.readouterr().out


def test_rebar_bag_reports_bad_input_in_one_line(tmp_path: Path, capsys) -> None:
    from rebar_planner.cli import main

    assert main(["bag", "info", str(tmp_path / "nothing")]) == 1
    assert "no bag at" in capsys.readouterr().err
    with BagWriter(tmp_path / "run") as writer:
        writer.create_topic(TopicMetadata("/a", "std_msgs/msg/String"))
        writer.write("/a", string_cdr("x"), T0_NS)
    assert main(["bag", "plot", str(tmp_path / "run"), "--out", str(tmp_path / "figs")]) == 1
    assert "none of the topics" in capsys.readouterr().err
    assert main(["bag", "reindex", str(tmp_path / "run")]) == 0
