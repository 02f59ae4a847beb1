"""Issue #17: the run as an animated image, recorded states replayed in the MuJoCo world (offscreen, EGL)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.sim.video import RecordedRun, VideoParameters, frame_times, render_run, save_animation

SMALL = VideoParameters(width_px=96, height_px=72, fps=5.0)


def standing_run(robot, grid, duration_s: float = 1.0, forward_m: float = 0.2) -> RecordedRun:
    """The robot standing at the grid's start, its base sliding ``forward_m`` along x over ``duration_s``."""
    q = robot.nominal_configuration(grid.start.x, grid.start.y, grid.start.yaw)
    times = np.linspace(0.0, duration_s, 21)
    xyz = np.tile(q[:3], (times.size, 1))
    xyz[:, 0] += np.linspace(0.0, forward_m, times.size)
    return RecordedRun(times, xyz, np.tile(q[3:7], (times.size, 1)), times, list(robot.joint_names),
                       np.tile(q[7:], (times.size, 1)))


def test_frames_follow_the_recorded_run(robot, case1_grid):
    run = standing_run(robot, case1_grid)
    frames = render_run(robot, case1_grid, run, SMALL)
    assert len(frames) == len(frame_times(run, SMALL)) == 6  # 1 s at 5 fps, both ends
    assert all(f.shape == (72, 96, 3) and f.dtype == np.uint8 for f in frames)
    assert frames[0].std() > 5.0  # a scene, not a blank image
    # The camera follows the base, so the robot stays put while the mat moves past: frames differ.
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0
    bent = RecordedRun(run.base_time_s, run.base_xyz, run.base_quat_xyzw, run.joint_time_s,
                       run.joint_names, run.joint_positions + 0.5)
    assert np.abs(render_run(robot, case1_grid, bent, SMALL)[0].astype(int) - frames[0].astype(int)).mean() > 0.5


def test_a_long_run_is_capped_and_series_must_overlap(robot, case1_grid):
    run = standing_run(robot, case1_grid, duration_s=100.0)
    assert len(frame_times(run, VideoParameters(fps=10.0, max_frames=40))) == 40
    late = RecordedRun(run.base_time_s, run.base_xyz, run.base_quat_xyzw, run.joint_time_s + 200.0, run.joint_names,
                       run.joint_positions)
    with pytest.raises(ValueError, match="do not overlap"):
        frame_times(late, SMALL)
    with pytest.raises(ValueError, match="fps"):
        VideoParameters(fps=0.0)


def test_the_gif_has_every_frame(tmp_path: Path, robot, case1_grid):
    from PIL import Image

    frames = render_run(robot, case1_grid, standing_run(robot, case1_grid), SMALL)
    path = save_animation(frames, tmp_path / "run.gif", SMALL.fps)
    with Image.open(path) as gif:
        assert gif.n_frames == len(frames) and gif.size == (96, 72)
        assert gif.info["duration"] == 200 and gif.info["loop"] == 0


def test_rebar_bag_render_writes_the_gif_or_says_what_is_missing(tmp_path: Path, robot, case1_grid, capsys):
    from nav_msgs.msg import Odometry
    from PIL import Image
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from rebar_planner.bag import BagWriter, TopicMetadata
    from rebar_planner.cli import main

    run = standing_run(robot, case1_grid)
    with BagWriter(tmp_path / "run") as writer:
        writer.create_topic(TopicMetadata("/odom", "nav_msgs/msg/Odometry"))
        writer.create_topic(TopicMetadata("/joint_states", "sensor_msgs/msg/JointState"))
        for k, t in enumerate(run.base_time_s):
            odom = Odometry()
            odom.header.stamp.sec, odom.header.stamp.nanosec = 100 + int(t), round((t % 1.0) * 1e9)
            p, q = odom.pose.pose.position, odom.pose.pose.orientation
            p.x, p.y, p.z = run.base_xyz[k]
            q.x, q.y, q.z, q.w = run.base_quat_xyzw[k]
            joints = JointState(name=run.joint_names, position=run.joint_positions[k].tolist())
            joints.header.stamp = odom.header.stamp
            writer.write("/odom", serialize_message(odom), 1_000_000 + k)
            writer.write("/joint_states", serialize_message(joints), 1_000_000 + k)
    out = tmp_path / "video" / "run.gif"
    assert main(["bag", "render", str(tmp_path / "run"), "--grid", "case1", "--out", str(out), "--fps", "5"]) == 0
    with Image.open(out) as gif:
        assert gif.n_frames == 6
    with BagWriter(tmp_path / "empty") as writer:
        writer.create_topic(TopicMetadata("/odom", "nav_msgs/msg/Odometry"))
    assert main(["bag", "render", str(tmp_path / "empty"), "--grid", "case1", "--out", str(out)]) == 1
    assert "no messages on /odom, /joint_states" in capsys.readouterr().err
