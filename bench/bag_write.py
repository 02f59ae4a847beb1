"""Benchmark: writing a recorded run into a rosbag2 MCAP bag (our BagWriter against PyPI rosbags).

Workload: a 500 Hz joint-state stream (12 joints) and 100 Hz odometry, as the controller and
simulator publish them, for ``--seconds`` of recording. Each run creates, fills and closes a bag;
the baseline is ``rosbags.rosbag2.Writer`` (MCAP storage, no compression) on the same payloads.
Usage: .venv/bin/python bench/bag_write.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from rebar_planner.bag import BagWriter, TopicMetadata, WriterOptions

T0_NS = 1_700_000_000_000_000_000
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def payloads(seconds: float) -> list[tuple[str, str, int, bytes]]:
    """(topic, type, log time ns, CDR bytes) in time order."""
    t = TYPESTORE.types
    out = []
    for k in range(int(seconds * 500)):
        stamp = T0_NS + k * 2_000_000
        js = t["sensor_msgs/msg/JointState"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=k // 500, nanosec=0),
                                            frame_id="base"),
            name=[f"joint_{j}" for j in range(12)], position=np.sin(np.arange(12) + k * 0.01),
            velocity=np.cos(np.arange(12) + k * 0.01), effort=np.zeros(12))
        out.append(("/joint_states", "sensor_msgs/msg/JointState", stamp,
                    bytes(TYPESTORE.serialize_cdr(js, "sensor_msgs/msg/JointState"))))
        if k % 5 == 0:
            odom = t["nav_msgs/msg/Odometry"](
                header=js.header, child_frame_id="base",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](
                    pose=t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=k * 1e-4, y=0.0, z=0.3),
                                                     orientation=t["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1)),
                    covariance=np.zeros(36)),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](linear=t["geometry_msgs/msg/Vector3"](x=0.1, y=0, z=0),
                                                       angular=t["geometry_msgs/msg/Vector3"](x=0, y=0, z=0)),
                    covariance=np.zeros(36)))
            out.append(("/odom", "nav_msgs/msg/Odometry", stamp + 1,
                        bytes(TYPESTORE.serialize_cdr(odom, "nav_msgs/msg/Odometry"))))
    return out


def write_ours(path: Path, messages: list, compression: str) -> None:
    with BagWriter(path, WriterOptions(compression=compression)) as writer:
        for topic, type_name in {(m[0], m[1]) for m in messages}:
            writer.create_topic(TopicMetadata(topic, type_name))
        for topic, _, stamp, data in messages:
            writer.write(topic, data, stamp)


def write_rosbags(path: Path, messages: list) -> None:
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for topic, type_name in sorted({(m[0], m[1]) for m in messages}):
            connections[topic] = writer.add_connection(topic, type_name, typestore=TYPESTORE)
        for topic, _, stamp, data in messages:
            writer.write(connections[topic], stamp, data)


def measure(fn, repeats: int, warmup: int) -> np.ndarray:
    times = []
    for i in range(warmup + repeats):
        directory = Path(tempfile.mkdtemp(prefix="bench_bag_"))
        start = time.perf_counter()
        fn(directory / "run")
        elapsed = time.perf_counter() - start
        shutil.rmtree(directory)
        if i >= warmup:
            times.append(elapsed)
    return np.asarray(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run (CI smoke test)")
    parser.add_argument("--seconds", type=float, default=None, help="seconds of recording per bag (default 10)")
    args = parser.parse_args()
    seconds = args.seconds or (1.0 if args.quick else 10.0)
    repeats, warmup = (3, 1) if args.quick else (15, 2)
    messages = payloads(seconds)
    cases = {
        "ours (zstd)": lambda p: write_ours(p, messages, "zstd"),
        "ours (none)": lambda p: write_ours(p, messages, "none"),
        "rosbags (baseline)": lambda p: write_rosbags(p, messages),
    }
    results = {name: measure(fn, repeats, warmup) for name, fn in cases.items()}
    baseline = np.median(results["rosbags (baseline)"])
    print(f"{len(messages)} messages ({seconds:g} s of 500 Hz joint states + 100 Hz odometry), {repeats} runs")
    print(f"{'writer':<20} {'median [s]':>11} {'p99 [s]':>9} {'us/msg':>8} {'vs rosbags':>11}")
    for name, t in results.items():
        print(f"{name:<20} {np.median(t):>11.4f} {np.percentile(t, 99):>9.4f} "
              f"{np.median(t) / len(messages) * 1e6:>8.1f} {np.median(t) / baseline:>10.2f}x")
    ours = results["ours (zstd)"]
    print(json.dumps({
        "bench": "bag_write", "median_s": float(np.median(ours)), "p99_s": float(np.percentile(ours, 99)),
        "messages": len(messages), "us_per_message": float(np.median(ours) / len(messages) * 1e6),
        "uncompressed_median_s": float(np.median(results["ours (none)"])),
        "rosbags_median_s": float(baseline), "ratio_vs_rosbags": float(np.median(ours) / baseline),
    }))


if __name__ == "__main__":
    main()
