"""player node, as a process: every message arrives, in order, with the recorded spacing; QoS and options."""

from __future__ import annotations

import functools
import itertools
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from rebar_planner.bag import BagWriter, QosProfile, TopicMetadata
from test import test_recorder_node as node_fixtures
from test.test_recorder_node import NodeProcesses, Peer

# The recorder tests' fixtures: a domain from 140-149, an in-process peer, node processes.
bag_domain, peer, nodes = node_fixtures.bag_domain, node_fixtures.peer, node_fixtures.nodes

T0_NS = 1_700_000_000_000_000_000
LATCHED = QosProfile(reliability="reliable", durability="transient_local", depth=1)
# Irregular spacing (ms from the first message), as a real run has.
OFFSETS_MS = [0, 30, 35, 80, 160, 161, 300, 310, 420, 480, 600, 610, 612, 700, 850]


def write_bag(path: Path, offsets_ms: list[int] = OFFSETS_MS) -> list[tuple[str, int, str]]:
    """/chatter and /other interleaved at the given offsets, /latched once; returns (topic, t ns, text)."""
    written = []
    with BagWriter(path) as writer:
        writer.create_topic(TopicMetadata("/chatter", "std_msgs/msg/String"))
        writer.create_topic(TopicMetadata("/other", "std_msgs/msg/String"))
        writer.create_topic(TopicMetadata("/latched", "std_msgs/msg/String", offered_qos_profiles=[LATCHED]))
        writer.write("/latched", serialize_message(String(data="the grid")), T0_NS)
        for i, ms in enumerate(offsets_ms):
            topic = "/other" if i % 4 == 3 else "/chatter"
            t = T0_NS + ms * 1_000_000
            writer.write(topic, serialize_message(String(data=f"{topic} {i}")), t)
            written.append((topic, t, f"{topic} {i}"))
    return written


def receive(peer: Peer, topics: list[str], qos: QoSProfile) -> list[tuple[str, int, str]]:
    """Subscribe; received messages are appended as (topic, reception time ns, text)."""
    received: list[tuple[str, int, str]] = []

    def keep(topic: str, msg: String, info: dict) -> None:
        # The middleware's reception time: free of this test process's executor latency.
        received.append((topic, info["received_timestamp"], msg.data))

    for topic in topics:
        peer.node.create_subscription(String, topic, functools.partial(keep, topic), qos)
    return received


RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def play_and_measure(peer: Peer, nodes: NodeProcesses, bag: Path, written: list, rate: float) -> tuple[list, str]:
    """Play the bag once to a fresh subscriber; (spacing errors in ms, the player's last log line)."""
    topics = sorted({topic for topic, _, _ in written})
    received = receive(peer, topics, RELIABLE)
    player = nodes.start("player", {"bag_path": str(bag), "rate": rate, "topics": topics,
                                    "wait_for_subscribers_s": 20.0, "delay_s": 0.3})
    peer.spin_until(lambda: len(received) == len(written), 40.0, f"{len(written)} messages")
    assert player.wait(10) == 0, nodes.log(player)
    for subscription in list(peer.node.subscriptions):
        peer.node.destroy_subscription(subscription)
    assert [(t, text) for t, _, text in received] == [(t, text) for t, _, text in written]
    recorded_gaps_ms = [(b[1] - a[1]) / 1e6 / rate for a, b in itertools.pairwise(written)]
    received_gaps_ms = [(b[1] - a[1]) / 1e6 for a, b in itertools.pairwise(received)]
    errors = [abs(r - w) for r, w in zip(received_gaps_ms, recorded_gaps_ms, strict=True)]
    return errors, nodes.log(player).strip().splitlines()[-1]


@pytest.mark.slow
@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_every_message_in_order_with_recorded_spacing(
    peer: Peer, nodes: NodeProcesses, tmp_path: Path, rate: float
) -> None:
    """Within 5 ms of the recorded spacing. This machine's 2 cores are shared by several test runs: a
    run that misses by scheduling delay gets one more try; a timing bug misses both."""
    written = write_bag(tmp_path / "run")
    tries = []
    for _ in range(2):
        errors, player_log = play_and_measure(peer, nodes, tmp_path / "run", written, rate)
        tries.append(f"max {max(errors):.2f} ms, mean {sum(errors) / len(errors):.2f} ms ({player_log})")
        print(f"rate {rate}: spacing error {tries[-1]}")
        if max(errors) < 5.0:
            return
    pytest.fail(f"spacing off by 5 ms or more in both tries: {tries}")


@pytest.mark.slow
def test_a_recorded_run_replays_in_order_with_its_spacing(peer: Peer, nodes: NodeProcesses, tmp_path: Path) -> None:
    """recorder -> bag -> player -> subscriber: the same messages, in order, spaced as they were received."""
    from rebar_planner.bag import BagReader
    from test.test_recorder_node import wait_recording

    publisher = peer.node.create_publisher(String, "/chatter", RELIABLE)
    recorder = nodes.start("recorder", {"bag_path": str(tmp_path / "run"), "topics": ["/chatter"]})
    wait_recording(peer, nodes, recorder, ["/chatter"])
    peer.spin_for(0.5)
    for i, pause_s in enumerate([0.02, 0.05, 0.01, 0.1, 0.03, 0.2, 0.04, 0.06, 0.01, 0.08]):
        publisher.publish(String(data=f"run {i}"))
        peer.spin_for(pause_s)
    peer.spin_for(0.3)
    assert nodes.stop(recorder) == 0, nodes.log(recorder)
    peer.node.destroy_publisher(publisher)
    recorded = [(m.topic, m.log_time_ns, deserialize_message(m.data, String).data)
                for m in BagReader(tmp_path / "run").messages()]
    assert [text for _, _, text in recorded] == [f"run {i}" for i in range(10)]
    for _ in range(2):  # one more try if the shared machine delayed a message (see above)
        errors, player_log = play_and_measure(peer, nodes, tmp_path / "run", recorded, 1.0)
        print(f"recorded run: spacing error max {max(errors):.2f} ms ({player_log})")
        if max(errors) < 5.0:
            return
    pytest.fail(f"spacing off by {max(errors):.2f} ms")


@pytest.mark.slow
def test_latched_topic_is_latched_again_remapped_and_filtered(peer: Peer, nodes: NodeProcesses, tmp_path: Path) -> None:
    from rebar_planner.nodes.qos import LATCHED as LATCHED_QOS

    write_bag(tmp_path / "run")
    player = nodes.start("player", {"bag_path": str(tmp_path / "run"), "topics": ["/latched"],
                                    "remap": ["/latched:=/rebar_grid"], "exit_when_done": False})
    peer.spin_until(lambda: peer.node.count_publishers("/rebar_grid") > 0, 30.0, "the player's /rebar_grid publisher")
    assert player.poll() is None, nodes.log(player)
    peer.spin_for(1.5)  # the one message was published at playback start, before anyone subscribed
    assert peer.node.count_publishers("/chatter") == 0 and peer.node.count_publishers("/latched") == 0
    info = peer.node.get_publishers_info_by_topic("/rebar_grid")[0]
    assert info.qos_profile.durability.name == "TRANSIENT_LOCAL"
    late = receive(peer, ["/rebar_grid"], LATCHED_QOS)
    peer.spin_until(lambda: bool(late), 10.0, "the latched message for a late subscriber")
    assert [text for _, _, text in late] == ["the grid"]


@pytest.mark.slow
def test_loop_offset_and_clock(peer: Peer, nodes: NodeProcesses, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    written = write_bag(tmp_path / "run")
    received = receive(peer, ["/chatter"], RELIABLE)
    clocks: list[int] = []
    peer.node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 10)
    offset_ms = 300  # skips the first seven messages of each pass
    nodes.start("player", {"bag_path": str(tmp_path / "run"), "topics": ["/chatter"], "loop": True,
                           "start_offset_s": offset_ms / 1000, "clock_publish_frequency_hz": 50.0,
                           "wait_for_subscribers_s": 20.0})
    one_pass = [text for topic, t, text in written if topic == "/chatter" and t >= T0_NS + offset_ms * 1_000_000]
    peer.spin_until(lambda: len(received) >= 2 * len(one_pass) + 1, 40.0, "two passes over the bag")
    texts = [text for _, _, text in received]
    assert texts[: 2 * len(one_pass)] == one_pass * 2
    assert clocks and all(T0_NS + offset_ms * 1_000_000 <= c <= T0_NS + 900_000_000 for c in clocks)


@pytest.mark.slow
def test_bad_parameters_end_the_player_with_a_reason(nodes: NodeProcesses, tmp_path: Path) -> None:
    write_bag(tmp_path / "run")
    missing = nodes.start("player", {"bag_path": str(tmp_path / "nothing")})
    bad_topic = nodes.start("player", {"bag_path": str(tmp_path / "run"), "topics": ["/nope"]})
    bad_remap = nodes.start("player", {"bag_path": str(tmp_path / "run"), "remap": ["/chatter=/x"]})
    expected = ((missing, "no bag at"), (bad_topic, "['/nope'] are not in"), (bad_remap, "is not of the form"))
    for process, reason in expected:
        assert process.wait(30) == 1
        assert reason in nodes.log(process)


def test_playback_timing_maps_bag_time_to_wall_time() -> None:
    from rebar_planner.bag import BagError
    from rebar_planner.bag.playback import PlaybackTiming, parse_remaps

    timing = PlaybackTiming(bag_start_ns=10 * 10**9, wall_start_ns=500, rate=2.0, start_offset_ns=10**9)
    assert timing.due_wall_ns(11 * 10**9) == 500  # the first message after the offset is due at once
    assert timing.due_wall_ns(13 * 10**9) == 500 + 10**9  # 2 s of bag in 1 s at rate 2
    assert timing.bag_time_at(500 + 10**9) == 13 * 10**9
    for bad in ({"rate": 0.0}, {"rate": -1.0}, {"start_offset_ns": -1}):
        with pytest.raises(BagError):
            PlaybackTiming(0, 0, **bad)
    assert parse_remaps(["/a:=/b", " /c := /d "]) == {"/a": "/b", "/c": "/d"}
    with pytest.raises(BagError, match="'/a=/b' is not of the form"):
        parse_remaps(["/a=/b"])


def test_player_yaml_lists_the_node_defaults(bag_domain: int, tmp_path: Path) -> None:
    from rebar_planner.nodes.player import PlayerNode
    from test.test_recorder_node import declared_parameters, parameter_file

    write_bag(tmp_path / "run")
    declared = declared_parameters(PlayerNode, bag_domain, [f"bag_path:={tmp_path / 'run'}"])
    in_file = parameter_file("player")
    assert set(in_file) == set(declared)
    placeholders = {"bag_path", "topics", "remap"}  # no default / empty lists ([""] in YAML)
    assert {k: v for k, v in in_file.items() if k not in placeholders} == {
        k: declared[k] for k in in_file if k not in placeholders}
