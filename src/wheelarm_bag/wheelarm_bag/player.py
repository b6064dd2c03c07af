"""The player: publish a bag's serialized messages at their recorded timing.

``player BAG [--rate R] [--clock | --include-clock] [--topics T ...] [--sensors]``.
Messages are published from the stored CDR bytes (no deserialisation), in bag order,
each at ``t0 + (stamp - stamp0) / rate`` of wall time.

There is never more than one clock source: a recorded ``/clock`` is *not* replayed
unless asked for (``--include-clock``, or ``/clock`` named in ``--topics``), and
``--clock`` (the player publishes ``/clock`` itself at each message's stamp, before
the message, so a controller with ``use_sim_time`` runs on the bag's time line)
cannot be combined with replaying the recorded one. ``--sensors`` selects the sensor
stream the controller consumes (imu/data, gyro/data, joint_states), which with
``--clock`` lets the controller be fed a recorded run.

Errors are one line on stderr and exit 1 (tool.py), before any ROS set-up when the
bag is unreadable.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from wheelarm_control.conventions import set_stamp

from .errors import BagError
from .reader import RawRecord, iter_raw, topic_types
from .tool import OneLineParser, held_stderr, ros_tool_main, stop_on_signals
from .topics import SENSOR_TOPICS, message_class

#: Reliable so subscribers of either reliability match; a deep queue so a burst is kept.
PLAY_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_TOPIC = "/clock"
PROG = "player"


class Player(Node):
    """Publishers for the topics of a bag (and /clock); ``publish`` takes raw bytes."""

    def __init__(
        self,
        topics: Mapping[str, str],
        *,
        publish_clock: bool = False,
        qos: QoSProfile = PLAY_QOS,
        **kwargs: Any,
    ) -> None:
        super().__init__("player", **kwargs)
        self._pubs = {
            topic: self.create_publisher(message_class(msgtype), topic, qos)
            for topic, msgtype in topics.items()
        }
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, qos) if publish_clock else None
        self._clock_msg = Clock()
        self.last_clock_ns = -1

    def matched(self) -> bool:
        """True when every publisher has at least one subscriber."""
        pubs = list(self._pubs.values())
        if self._clock_pub is not None:
            pubs.append(self._clock_pub)
        return all(p.get_subscription_count() > 0 for p in pubs)

    def wait_delivered(self, timeout_s: float) -> bool:
        """Wait (up to ``timeout_s`` wall in all) until every subscriber has acknowledged
        everything published: a player that exits at once loses its last messages."""
        pubs = list(self._pubs.values())
        if self._clock_pub is not None:
            pubs.append(self._clock_pub)
        deadline = time.monotonic() + timeout_s
        ok = True
        for pub in pubs:
            left = max(0.0, deadline - time.monotonic())
            ok = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and ok
        return ok

    def publish(self, record: RawRecord) -> None:
        """Publish (the clock at its stamp and) one raw record."""
        if self._clock_pub is not None and record.timestamp_ns > self.last_clock_ns:
            self.publish_clock(record.timestamp_ns)
        self._pubs[record.topic].publish(record.data)

    def publish_clock(self, stamp_ns: int) -> None:
        """Publish /clock = ``stamp_ns``."""
        if self._clock_pub is None:
            return
        set_stamp(self._clock_msg.clock, stamp_ns)
        self._clock_pub.publish(self._clock_msg)
        self.last_clock_ns = stamp_ns


def play(
    player: Player,
    records: Iterable[RawRecord],
    *,
    rate: float = 1.0,
    stop: Callable[[], bool] = lambda: False,
    now: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Publish ``records`` at their recorded spacing divided by ``rate``; return the count.

    Parameters
    ----------
    rate : float
        Playback speed factor (> 0): 2 plays twice as fast as recorded.
    stop : callable
        Polled between messages; playback ends when it returns True.
    """
    if not rate > 0:
        raise BagError(f"rate = {rate}: must be > 0")
    count = 0
    t0_wall = None
    t0_bag = 0
    for rec in records:
        if stop():
            break
        if t0_wall is None:
            t0_wall, t0_bag = now(), rec.timestamp_ns
        due = t0_wall + (rec.timestamp_ns - t0_bag) * 1e-9 / rate
        while (wait := due - now()) > 0:
            if stop():
                return count
            sleep(min(wait, 0.05))
        player.publish(rec)
        count += 1
    return count


def select_topics(available: Mapping[str, str], wanted: Iterable[str] | None) -> dict[str, str]:
    """The topics of ``available`` named in ``wanted`` (all when None); leading '/' optional."""
    if wanted is None:
        return dict(available)
    out = {}
    for name in wanted:
        topic = "/" + name.lstrip("/")
        if topic not in available:
            raise BagError(f"topic {topic}: not in the bag ({', '.join(sorted(available))})")
        out[topic] = available[topic]
    return out


def playable_topics(
    available: Mapping[str, str],
    wanted: Iterable[str] | None = None,
    *,
    include_clock: bool = False,
    publish_clock: bool = False,
) -> dict[str, str]:
    """The topics to replay: ``wanted`` (all when None) without a recorded ``/clock``
    unless it is asked for (``include_clock``, or ``/clock`` named in ``wanted``).

    Raises
    ------
    BagError
        A topic is not in the bag, or the recorded ``/clock`` is asked for together
        with ``publish_clock`` (two clock sources).
    """
    wanted = None if wanted is None else list(wanted)
    topics = select_topics(available, wanted)
    named = wanted is not None and CLOCK_TOPIC in {"/" + w.lstrip("/") for w in wanted}
    if include_clock or named:
        if publish_clock:
            raise BagError(
                "--clock publishes /clock itself; replaying the recorded /clock too would "
                "make two clock sources (use one of them)"
            )
        if CLOCK_TOPIC not in available:
            raise BagError(f"topic {CLOCK_TOPIC}: not in the bag ({', '.join(sorted(available))})")
        topics[CLOCK_TOPIC] = available[CLOCK_TOPIC]
    else:
        topics.pop(CLOCK_TOPIC, None)
    return topics


def build_parser() -> OneLineParser:
    p = OneLineParser(prog=PROG, description="Play a rosbag2 bag from raw bytes.")
    p.add_argument("bag", type=Path)
    p.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor (default 1)")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument(
        "--clock", action="store_true", help="publish /clock at the bag's stamps (the player's own)"
    )
    clock.add_argument(
        "--include-clock",
        action="store_true",
        help="replay the recorded /clock topic too (left out by default)",
    )
    p.add_argument("-t", "--topics", nargs="+", default=None, help="topics to play")
    p.add_argument("--sensors", action="store_true", help="play the controller's sensor topics")
    p.add_argument(
        "--wait-for-subscribers-s",
        type=float,
        default=0.0,
        help="wait up to this long (wall) until every topic has a subscriber",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Play a bag; exit 0 when done or stopped by SIGINT/SIGTERM, 1 on an error (one line)."""
    return ros_tool_main(PROG, argv, build_parser, _play)


def _play(args: Any, args_all: list[str]) -> int:
    stop = stop_on_signals()
    if not args.rate > 0 or args.rate == float("inf"):
        raise BagError(f"--rate {args.rate}: must be a positive number")
    wanted = list(SENSOR_TOPICS) if args.sensors else args.topics
    topics = playable_topics(
        topic_types(args.bag), wanted, include_clock=args.include_clock, publish_clock=args.clock
    )
    try:
        with held_stderr():
            rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:
        raise BagError(f"cannot start ROS: {type(err).__name__}: {err}") from None
    node = None
    try:
        node = Player(topics, publish_clock=args.clock)
        deadline = time.monotonic() + args.wait_for_subscribers_s
        while not node.matched() and time.monotonic() < deadline and not stop["signal"]:
            time.sleep(0.02)
        n = play(
            node,
            iter_raw(args.bag, topics, check=False),
            rate=args.rate,
            stop=lambda: bool(stop["signal"]),
        )
        node.wait_delivered(5.0)
        print(f"player: {n} messages from {args.bag}", file=sys.stderr)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
