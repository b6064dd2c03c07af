"""The player: every selected message published once, in order, from raw bytes; /clock."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from test_bag_writer import write_bag

from wheelarm_bag.errors import BagError
from wheelarm_bag.player import Player, play, select_topics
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
