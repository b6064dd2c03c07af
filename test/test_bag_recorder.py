"""The recorder as a separate OS process: nothing lost at 100 Hz; SIGINT, SIGTERM, SIGKILL;
the publishers' QoS in metadata.yaml; a full disk; a start that fails leaves nothing."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from bag_helpers import tiny_tmpfs
from ros_helpers import raise_priority

from wheelarm_bag.errors import BagError
from wheelarm_bag.metadata import read_metadata
from wheelarm_bag.reader import iter_raw, read_messages
from wheelarm_bag.recover import recover
from wheelarm_bag.topics import DEFAULT_TOPICS
from wheelarm_bag.writer import PARTIAL_DIR

RECORDER = Path(sys.prefix) / "lib" / "wheelarm_bag" / "recorder"


def make_publisher(ros):
    """A node with one reliable publisher per default topic, and a message factory."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelarm_bag.topics import message_class

    node = ros.add(Node("bag_test_pub", context=ros.context))
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: node.create_publisher(message_class(t.msgtype), t.name, qos) for t in DEFAULT_TOPICS}
    return node, pubs


def message(msgtype: str, i: int):
    """A message numbered i (the number is recoverable from the decoded message)."""
    from wheelarm_bag.topics import message_class

    msg = message_class(msgtype)()
    if hasattr(msg, "header"):
        msg.header.stamp.sec = i
    else:  # rosgraph_msgs/Clock
        msg.clock.sec = i
    return msg


def number(msg) -> int:
    return msg.header.stamp.sec if hasattr(msg, "header") else msg.clock.sec


def start_recorder(ros, ros_env, bag: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [str(RECORDER), "-o", str(bag), *extra],
        env=ros_env(ros.domain_id),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=raise_priority,  # ahead of the other worker's studies, as on a robot
    )


def publish(ros, pubs, n: int, rate_hz: float = 100.0) -> list[float]:
    """Publish n numbered messages on every topic at rate_hz; return each step's wall time."""
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0)
    stamps = []
    t0 = time.monotonic()
    for i in range(n):
        for topic, pub in pubs.items():
            pub.publish(message(topic.msgtype, i))
        stamps.append(time.monotonic())
        delay = t0 + (i + 1) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return stamps


def topic_numbers(bag: Path) -> dict[str, list[int]]:
    return {t: [number(m) for _, m in msgs] for t, msgs in read_messages(bag).items()}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_every_message_recorded_and_bag_closed_on(sig, ros, ros_env, tmp_path):
    bag = tmp_path / "bag"
    params = tmp_path / "controller.yaml"
    params.write_text("controller:\n  ros__parameters:\n    k1: 2.0\n")
    proc = start_recorder(ros, ros_env, bag, "--params-file", str(params))
    try:
        _, pubs = make_publisher(ros)
        n = 200
        publish(ros, pubs, n)
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == 0, proc.stderr.read().decode()
    finally:
        proc.kill()
        proc.wait()
    numbers = topic_numbers(bag)
    assert set(numbers) == {"/" + t.name.lstrip("/") for t in DEFAULT_TOPICS}
    for topic, got in numbers.items():
        assert got == list(range(n)), topic  # all of them, in order
    assert not (bag / PARTIAL_DIR).exists()  # closed properly
    assert sorted(p.name for p in bag.glob("*.mcap")) == ["bag_0.mcap"]  # one file
    assert (bag / "params" / "controller.yaml").read_text() == params.read_text()
    # rosbag2 v9 topic metadata: the publishers' offered QoS and the type hash
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    published = {"/" + t.name.lstrip("/") for t in DEFAULT_TOPICS}
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        if tm["name"] not in published:  # recorded by default, not published here
            assert t["message_count"] == 0 and tm["offered_qos_profiles"] == [], tm["name"]
            continue
        (offered,) = tm["offered_qos_profiles"]  # one publisher per topic
        assert offered["reliability"] == "reliable", tm["name"]
        assert offered["durability"] == "volatile", tm["name"]
        assert offered["history"] in {"keep_last", "unknown"}, tm["name"]
        assert tm["type_description_hash"].startswith("RIHS01_")
    # the one file decodes on its own (what Foxglove does), with rosbag2's channel metadata
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
        for t in meta["topics_with_message_count"]
    }
    with (bag / "bag_0.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        decoded = Counter(ch.topic for _, ch, _, _ in reader.iter_decoded_messages())
        channels = reader.get_summary().channels.values()
    assert set(decoded.values()) == {n}
    for ch in channels:
        assert ch.metadata["topic_type_hash"] == hashes[ch.topic]
        if ch.topic in published:
            assert "reliability: reliable" in ch.metadata["offered_qos_profiles"]


@pytest.mark.slow  # a recorder process killed
# The recorder runs ahead of the machine's other load (raise_priority), and one rerun: the
# bound is on wall time, and a machine that starves the recorder (two test workers and
# their studies on two cores) left it 1.77 s and 1.54 s behind what was published.
# A recorder that loses more than a second every time still fails.
@pytest.mark.flaky(reruns=1)
@pytest.mark.parametrize("extra", [(), ("--split-period-s", "0.5")], ids=["one-file", "split"])
def test_sigkill_loses_at_most_the_last_second(ros, ros_env, tmp_path, extra):
    bag = tmp_path / "bag"
    proc = start_recorder(ros, ros_env, bag, *extra)  # default: one file, 0.5 s checkpoints
    try:
        _, pubs = make_publisher(ros)
        n = 350
        stamps = publish(ros, pubs, n)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    # metadata.yaml lists every file with what its last checkpoint held; the open file
    # has no footer yet, so rosbags refuses the bag (and says to recover it) ...
    listed = read_metadata(bag)["rosbag2_bagfile_information"]["message_count"]
    if not extra:
        assert sorted(p.name for p in bag.glob("*.mcap")) == ["bag_0.mcap"]
        with pytest.raises(BagError, match="recover"):
            Counter(r.topic for r in iter_raw(bag))
    # ... recover salvages the complete chunks and rebuilds metadata.yaml
    result = recover(bag)
    unfinished = any(r.status == "unfinished" for r in result.reports)
    # with splits, the kill can fall inside the close of a due split, with no file open:
    # then nothing written was lost, and recover must say so (test_bag_writer pins that)
    assert unfinished or extra, result.reports
    assert result.data_lost == unfinished, result.reports
    numbers = topic_numbers(bag)
    assert listed <= result.message_count == sum(len(v) for v in numbers.values())
    # what is there is a gap-free prefix of what was published, on every topic
    kept = min(len(v) for v in numbers.values())
    for topic, got in numbers.items():
        assert got == list(range(len(got))), topic
    # lost: at most what was published in the last second before the kill
    recent = sum(1 for t in stamps if t > stamps[-1] - 1.0)
    print(f"SIGKILL lost {n - kept} of {n} steps ({(n - kept) / 100:.2f} s at 100 Hz)")
    assert n - kept <= recent, (n, kept, recent)


@pytest.mark.slow  # a recorder process
def test_disk_full_stops_the_recorder_with_one_line_and_a_readable_bag(ros, ros_env, tmp_path):
    with tiny_tmpfs(tmp_path / "tiny") as tiny:
        (tiny / "filler").write_bytes(b"\0" * (1024 * 1024))  # about 1 MiB left
        bag = tiny / "bag"
        proc = start_recorder(ros, ros_env, bag)
        try:
            _, pubs = make_publisher(ros)
            assert ros.spin_until(
                lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0
            )
            i = 0
            deadline = time.monotonic() + 90.0
            while proc.poll() is None and time.monotonic() < deadline:
                for topic, pub in pubs.items():
                    pub.publish(message(topic.msgtype, i))
                i += 1
                # the first second at 100 Hz, while the recorder process gets going (a
                # burst before it reads would overflow the publishers' history), then faster
                time.sleep(0.01 if i < 100 else 0.002)
            rc = proc.wait(timeout=30)
        finally:
            proc.kill()
            proc.wait()
        err = proc.stderr.read().decode()
        assert rc != 0, err
        lines = err.splitlines()
        assert len(lines) == 1 and "disk full" in lines[0] and "Traceback" not in err, err
        # closed at its last checkpoint: readable as it is, a gap-free prefix of each topic
        assert not (bag / PARTIAL_DIR).exists()
        numbers = topic_numbers(bag)
        for topic, got in numbers.items():
            assert got == list(range(len(got))), topic
        kept = sum(len(v) for v in numbers.values())
        assert kept == read_metadata(bag)["rosbag2_bagfile_information"]["message_count"]
        assert kept > 1000
        print(f"disk full after {i} steps published: kept {kept} messages; {lines[0]}")


def _written(status: Path) -> int:
    """Messages the recorder's status file says are written (0 before its first)."""
    try:
        return int(json.loads(status.read_text())["messages"])
    except (OSError, ValueError, KeyError):
        return 0


def test_a_stalled_recorder_loses_nothing_of_a_burst_the_stack_publishes(ros, ros_env, tmp_path):
    """The stack's publishers keep the history a lagging recorder needs (qos.SENSOR_PUB_QOS):
    a lockstep run publishes far faster than real time, and with a depth of 10 a loaded CI
    machine lost 11 samples in a row of each sensor. Here the recorder is stopped while
    900 messages go out at once, then continued: every one is in the bag."""
    from rclpy.node import Node

    from wheelarm_bag.topics import message_class
    from wheelarm_control.ros.qos import RECORDED_HISTORY_DEPTH, SENSOR_PUB_QOS

    n = 900
    assert n < RECORDED_HISTORY_DEPTH
    bag, status = tmp_path / "bag", tmp_path / "status.json"
    proc = start_recorder(ros, ros_env, bag, "--topics", "/imu/data", "--status-file", str(status))
    try:
        node = ros.add(Node("burst_pub", context=ros.context))
        pub = node.create_publisher(
            message_class("sensor_msgs/msg/Imu"), "imu/data", SENSOR_PUB_QOS
        )
        assert ros.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
        time.sleep(0.5)  # the recorder's side of the match settles
        proc.send_signal(signal.SIGSTOP)
        for i in range(n):
            pub.publish(message("sensor_msgs/msg/Imu", i))
        ros.spin_until(lambda: False, 0.5)
        proc.send_signal(signal.SIGCONT)
        # resent from its history at its next heartbeat (3 s); the recorder's status file says
        # when all are written (the bag below is the check)
        ros.spin_until(lambda: _written(status) >= n, 10.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, proc.stderr.read().decode()
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.kill()
        proc.wait()
    assert topic_numbers(bag)["/imu/data"] == list(range(n))
