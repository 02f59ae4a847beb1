"""Issue #21 over DDS: the recorder killed (SIGKILL) while every project topic runs at full rate.

The execution stack runs in lockstep as fast as the machine lets it (grid_map, sim, controller:
/clock, /joint_states, /imu, /odom, /joint_command, /tf, /tf_static, /robot_description,
/diagnostics and the latched grid and markers) and the test publishes the planner's topics
(/torso_path, /contact_plan, /contact_plan/markers, /whole_body_trajectory, /trial_report) at
PLANNER_RATE_HZ. The recorder records every project topic and is killed mid-run. The bag then
reads back, with our reader and with the ``mcap`` library alike, up to the last flushed chunk:
every topic is there, the newest recorded command is at most a flush period (plus delivery
slack) older than the kill, and ``rebar bag reindex`` brings metadata.yaml up to the files.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

pytest.importorskip("rebar_msgs_py.msg")

from mcap.reader import make_reader
from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message
from rebar_msgs_py.msg import ContactPlan, JointCommand, TrialReport, WholeBodyTrajectory
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from rebar_planner.bag import BagReader
from rebar_planner.harness import Harness
from rebar_planner.nodes.qos import LATCHED, RELIABLE

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "params"
FLUSH_PERIOD_S = 0.5  # the demo's (rebar_planner/execution.py start_recorder)
DELIVERY_SLACK_S = 1.0  # wall: DDS delivery and a writer behind on a loaded 2-core machine
RECORD_WALL_S = 6.0
PLANNER_RATE_HZ = 20.0
STREAMS = ["/clock", "/joint_states", "/imu", "/odom", "/joint_command", "/tf", "/diagnostics"]
LATCHED_TOPICS = ["/rebar_grid", "/rebar_grid/markers", "/tf_static", "/robot_description"]
PLANNER_TOPICS = {"/torso_path": (PathMsg, LATCHED), "/contact_plan": (ContactPlan, LATCHED),
                  "/contact_plan/markers": (MarkerArray, LATCHED),
                  "/whole_body_trajectory": (WholeBodyTrajectory, LATCHED), "/trial_report": (TrialReport, RELIABLE)}


@pytest.fixture
def h(tmp_path):
    """A harness whose nodes run this source tree (PYTHONPATH), not an installed copy that may be older."""
    with Harness(log_dir=tmp_path / "logs", env={"PYTHONPATH": str(REPO)}) as harness:
        yield harness


def planner_message(topic: str, i: int):
    msg_type, _ = PLANNER_TOPICS[topic]
    if msg_type is MarkerArray:
        return MarkerArray(markers=[Marker(id=i)])
    if msg_type is TrialReport:
        return TrialReport(index=i)
    if msg_type is ContactPlan:
        return ContactPlan(cost=float(i))
    return msg_type()


def mcap_counts(bag: Path) -> Counter:
    """Messages per topic as the mcap library reads the (unfinished) files."""
    counts: Counter = Counter()
    for path in sorted(bag.glob("*.mcap")):
        with path.open("rb") as f:
            for _, channel, _ in make_reader(f).iter_messages():
                counts[channel.topic] += 1
    return counts


@pytest.mark.slow
def test_a_recorder_killed_at_full_rate_leaves_a_bag_that_reads_to_its_last_chunk(h, tmp_path):
    h.start("grid_map", parameters={"grid_file": str(REPO / "config" / "grids" / "case1.yaml")},
            ready_service="/grid_map/load_grid")
    h.start("sim", params_file=PARAMS / "sim.yaml", parameters={"lockstep": True}, ready_service="/sim/reset",
            timeout_s=60.0)
    h.start("controller", params_file=PARAMS / "controller.yaml", parameters={"use_sim_time": True},
            ready_service="/stand", timeout_s=60.0)
    publishers = {t: h.node.create_publisher(m, t, qos) for t, (m, qos) in PLANNER_TOPICS.items()}
    commands: list[tuple[float, int]] = []  # (arrival wall s, step) of every /joint_command the test sees
    h.node.create_subscription(JointCommand, "/joint_command", lambda m: commands.append((time.monotonic(), m.step)),
                               RELIABLE)
    h.spin_until(lambda: h.call(Trigger, "/sim/reset", Trigger.Request()).success, 60.0, "the sim's world")

    bag = tmp_path / "bag"
    recorder = h.start("recorder", parameters={"bag_path": str(bag), "flush_period_s": FLUSH_PERIOD_S},
                       ready_service="/recorder/get_parameters", timeout_s=60.0)
    topics = STREAMS + LATCHED_TOPICS + list(PLANNER_TOPICS)
    h.spin_until(lambda: all(f"recording {t} [" in recorder.log(200_000) for t in topics), 60.0,
                 "the recorder to subscribe to every topic")

    sent = 0
    started = time.monotonic()
    while time.monotonic() - started < RECORD_WALL_S:
        for topic, publisher in publishers.items():
            publisher.publish(planner_message(topic, sent))
        sent += 1
        next_at = started + sent / PLANNER_RATE_HZ
        while time.monotonic() < next_at:
            h.spin_once(0.005)
    os.killpg(recorder.process.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    recorder.process.wait(10.0)
    assert recorder.process.returncode == -signal.SIGKILL

    ours = BagReader(bag)
    assert not ours.complete  # no summary: the files end at their last flushed chunk
    counts = Counter(m.topic for m in ours.messages())
    assert set(topics) <= set(counts), f"topics missing from the bag: {set(topics) - set(counts)}"
    assert mcap_counts(bag) == counts  # the mcap library reads exactly what ours reads
    duration_s = killed_at - started
    rates = {t: round(counts[t] / duration_s, 1) for t in STREAMS}
    assert counts["/joint_command"] > 100, rates  # it was running at a real rate
    # Up to the last flushed chunk: the newest command in the bag was sent at most a flush period (and slack)
    # before the kill.
    steps = [deserialize_message(m.data, JointCommand).step for m in ours.messages(topics=["/joint_command"])]
    settled = [step for arrived, step in commands if arrived < killed_at - FLUSH_PERIOD_S - DELIVERY_SLACK_S]
    assert settled, "no command seen long enough before the kill"
    assert max(steps) >= max(settled), (max(steps), max(settled), rates)
    assert counts["/trial_report"] >= PLANNER_RATE_HZ * (duration_s - FLUSH_PERIOD_S - DELIVERY_SLACK_S) * 0.9

    reindex = subprocess.run([sys.executable, "-m", "rebar_planner.cli", "bag", "reindex", str(bag)],
                             capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120)
    assert reindex.returncode == 0, reindex.stderr
    after = BagReader(bag)
    assert after.has_metadata_file and not after.metadata_was_stale
    recorded = {t.topic_metadata.name: t.message_count for t in after.metadata.topics_with_message_count}
    assert recorded == dict(counts)
    print(f"messages/s while recording: {rates}; bag: {sum(counts.values())} messages, {len(counts)} topics")
