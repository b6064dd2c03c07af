"""The player: every selected message published once, in order, from raw bytes; /clock."""

from __future__ import annotations

import pytest
from bag_helpers import write_bag
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from wheelarm_bag.errors import BagError
from wheelarm_bag.player import Player, play, playable_topics, select_topics
from wheelarm_bag.reader import iter_raw, topic_types
from wheelarm_bag.topics import SENSOR_TOPICS, message_class


def test_player_feeds_the_sensor_stream_with_clock(ros, tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 100)  # 1 s of all topics at 100 Hz
    topics = select_topics(topic_types(bag), SENSOR_TOPICS)
    player = ros.add(Player(topics, publish_clock=True, context=ros.context))
    sink = ros.add(Node("sink", context=ros.context))
    got: dict[str, list[int]] = {t: [] for t in topics}
    clocks: list[int] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    for topic, msgtype in topics.items():
        sink.create_subscription(
            message_class(msgtype), topic, lambda m, t=topic: got[t].append(m.header.stamp.sec), qos
        )
    sink.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), qos
    )
    assert ros.spin_until(player.matched, 10.0)
    n = play(player, iter_raw(bag, topics), rate=5.0)
    assert n == 300
    assert ros.spin_until(lambda: sum(map(len, got.values())) == 300 and len(clocks) == 100, 10.0)
    for topic in topics:
        assert got[topic] == list(range(100)), topic
    assert clocks == sorted(clocks) and len(clocks) == 100  # one tick per distinct stamp
    assert clocks[-1] == 1_000_000_000 + 99 * 10_000_000


def test_player_rejects_unknown_topic_and_bad_rate(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 5)
    with pytest.raises(BagError, match="/nope"):
        select_topics(topic_types(bag), ["nope"])
    with pytest.raises(BagError, match="rate"):
        play(None, [], rate=0.0)


def test_recorded_clock_is_left_out_unless_asked_for(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 5)
    available = topic_types(bag)
    assert "/clock" in available
    assert "/clock" not in playable_topics(available)  # all topics: but not the clock
    assert "/clock" not in playable_topics(available, publish_clock=True)
    assert set(playable_topics(available, SENSOR_TOPICS)) == {"/" + t for t in SENSOR_TOPICS}
    assert "/clock" in playable_topics(available, include_clock=True)
    assert "/clock" in playable_topics(available, ["imu/data", "clock"])  # named: asked for
    with pytest.raises(BagError, match="two clock sources"):
        playable_topics(available, include_clock=True, publish_clock=True)
    with pytest.raises(BagError, match="two clock sources"):
        playable_topics(available, ["/clock"], publish_clock=True)


def _run_player(ros, ros_env, bag, *args):
    """Run the player process on bag; return (exit code, stderr, {topic: [messages]})."""
    import subprocess
    import sys
    from pathlib import Path

    from wheelarm_bag.topics import DEFAULT_TOPICS

    sink = ros.add(Node(f"sink_{len(ros.nodes)}", context=ros.context))
    got: dict[str, list] = {}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    for t in DEFAULT_TOPICS:
        name = "/" + t.name.lstrip("/")
        sink.create_subscription(
            message_class(t.msgtype), name, lambda m, n=name: got.setdefault(n, []).append(m), qos
        )
    proc = subprocess.Popen(
        [str(Path(sys.prefix) / "lib/wheelarm_bag/player"), str(bag), "-r", "10",
         "--wait-for-subscribers-s", "20", *args],
        env=ros_env(ros.domain_id), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        assert ros.spin_until(lambda: proc.poll() is not None, 60.0)
        ros.spin_until(lambda: len(got.get("/imu/data", [])) >= 100, 5.0)
        ros.spin_until(lambda: False, 0.3)  # anything still in flight
    finally:
        proc.kill()
        proc.wait()
    return proc.returncode, proc.stderr.read().decode(), got


@pytest.mark.slow  # player processes
@pytest.mark.parametrize(
    ("args", "clock"),
    [((), "none"), (("--include-clock",), "recorded"), (("--clock",), "player")],
)
def test_player_process_publishes_one_clock_source_at_most(ros, ros_env, tmp_path, args, clock):
    bag = tmp_path / "bag"
    write_bag(bag, 100)  # recorded /clock messages carry nanosec = 5
    rc, err, got = _run_player(ros, ros_env, bag, *args)
    assert rc == 0, err
    assert len(got["/imu/data"]) == 100
    clocks = got.get("/clock", [])
    if clock == "none":
        assert clocks == []
    elif clock == "recorded":
        assert len(clocks) == 100 and {c.clock.nanosec for c in clocks} == {5}
    else:  # the player's own: the bag's stamps, 1 s + i * 10 ms
        assert len(clocks) == 100 and {c.clock.nanosec for c in clocks} != {5}
        assert clocks[-1].clock.sec == 1 and clocks[-1].clock.nanosec == 990_000_000
