"""A topic's offered QoS in metadata.yaml against its channels in each storage file.

rosbags' Reader reads a file's messages of a topic only when the file's channel has the
offered QoS that metadata.yaml lists for the topic (anything else is skipped without a
word), so every channel that holds messages must agree with metadata.yaml. What broke
it: the recorder learns a topic's QoS from DDS discovery, so a split closed before the
topic's publishers were known gets a channel without their QoS; ``recover`` listed each
topic as the first file had it, and every later file's messages of the topic became
unreadable (test_bag_recorder's SIGKILL test under CPU load: recover counted
8 x 315 messages, reading the bag gave 315, one topic's).
"""

from __future__ import annotations

import shutil
import sqlite3
from collections import Counter
from pathlib import Path

import pytest
from bag_helpers import N_TOPICS, PUB_QOS, FakeClock, serialized
from mcap.reader import make_reader

from wheelarm_bag.metadata import TopicSpec, read_metadata
from wheelarm_bag.reader import iter_raw
from wheelarm_bag.recover import RELABELLED_SUFFIX, recover
from wheelarm_bag.topics import DEFAULT_TOPICS
from wheelarm_bag.typestore import make_typestore, msgdef_and_hash
from wheelarm_bag.writer import BagWriter

FIRST = DEFAULT_TOPICS[0]
T0_NS = 1_000_000_000


def writer_without_qos(path: Path, clock: FakeClock, **kwargs) -> tuple[BagWriter, dict]:
    """An open writer with every default topic, none with its QoS yet (as the recorder
    starts: the publishers' QoS comes from discovery)."""
    ts = make_typestore()
    writer = BagWriter(path, clock=clock, **kwargs)
    writer.open()
    idx = {}
    for topic in DEFAULT_TOPICS:
        msgdef, rihs01 = msgdef_and_hash(ts, topic.msgtype)
        idx[topic] = writer.add_topic(
            TopicSpec("/" + topic.name.lstrip("/"), topic.msgtype, msgdef, rihs01)
        )
    return writer, idx


def channel_qos(path: Path) -> dict[str, str]:
    """Topic -> the offered_qos_profiles text of its channel in one MCAP file."""
    with path.open("rb") as fh:
        channels = make_reader(fh).get_summary().channels.values()
    return {c.topic: c.metadata.get("offered_qos_profiles", "") for c in channels}


def write_late_publishers(bag: Path, n: int, *, storage: str = "mcap") -> BagWriter:
    """A split bag (0.5 s) in which only FIRST publishes (QoS known) for 0.5 s; the other
    topics' publishers appear, QoS known, at 0.5 s, just after bag_0 closed with their
    channels (no messages) without QoS. Steps every 10 ms of fake wall time."""
    clock = FakeClock()
    writer, idx = writer_without_qos(bag, clock, split_period_s=0.5, storage=storage)
    writer.set_qos(idx[FIRST], [PUB_QOS])
    for i, step in enumerate(serialized(n)):
        clock.t = i * 0.01
        for topic, data in step:
            if i < 50 and topic is not FIRST:
                continue
            writer.write(idx[topic], T0_NS + i * 10_000_000, data)
            if i == 50 and topic is FIRST:  # bag_0 has just been closed
                for other in DEFAULT_TOPICS[1:]:
                    assert writer.set_qos(idx[other], [PUB_QOS])
    return writer


@pytest.mark.slow  # long split bags written and recovered
def test_recover_lists_each_topic_as_the_files_holding_its_messages(tmp_path):
    """The failing state built directly: a SIGKILL after the late publishers' first
    checkpoints; recover must leave every message it counts readable."""
    bag, killed = tmp_path / "bag", tmp_path / "killed"
    writer = write_late_publishers(bag, 300)
    shutil.copytree(bag, killed)  # what a SIGKILL leaves
    # the state: bag_0's channels of the late topics have no QoS, the later files' have
    qos0, qos1 = channel_qos(killed / "bag_0.mcap"), channel_qos(killed / "bag_1.mcap")
    assert [t for t, q in qos0.items() if "reliab" not in q] == [
        "/" + t.name.lstrip("/") for t in DEFAULT_TOPICS[1:]
    ]
    assert all("reliab" in q for q in qos1.values())
    listed = read_metadata(killed)["rosbag2_bagfile_information"]["message_count"]

    result = recover(killed)
    counts = Counter(r.topic for r in iter_raw(killed))
    assert sum(counts.values()) == result.message_count >= listed
    assert len(counts) == N_TOPICS
    assert counts["/" + FIRST.name.lstrip("/")] - min(counts.values()) == 50
    meta = read_metadata(killed)["rosbag2_bagfile_information"]
    for t in meta["topics_with_message_count"]:  # the publishers' QoS, not bag_0's none
        assert t["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert not list(killed.glob("*.mcap" + RELABELLED_SUFFIX))  # bag_0 readable as it is
    again = recover(killed)
    assert not again.changed and again.message_count == result.message_count

    writer.close()  # the writer's own metadata.yaml reads every message too
    assert sum(Counter(r.topic for r in iter_raw(bag)).values()) == 300 * N_TOPICS - 50 * 7


def test_a_split_without_messages_is_not_closed_for_its_age(tmp_path):
    """The recorder opens bag_0 before its publishers are there: the first message,
    whenever it comes, goes into bag_0 (not into bag_1 after an empty bag_0 whose
    channels were made before their QoS was known)."""
    clock = FakeClock()
    writer, idx = writer_without_qos(tmp_path / "bag", clock, split_period_s=0.5)
    clock.t = 5.0
    for topic in DEFAULT_TOPICS:
        assert writer.set_qos(idx[topic], [PUB_QOS])
    for i, step in enumerate(serialized(100)):
        clock.t = 5.0 + i * 0.01
        for topic, data in step:
            writer.write(idx[topic], T0_NS + i * 10_000_000, data)
    writer.close()
    meta = read_metadata(tmp_path / "bag")["rosbag2_bagfile_information"]
    assert [f["message_count"] for f in meta["files"]] == [50 * N_TOPICS, 50 * N_TOPICS]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_qos_is_kept_once_a_topic_has_messages(tmp_path, storage):
    """A message that comes before its publishers' QoS is known makes the channel without
    it; metadata.yaml then keeps that QoS, so the message stays readable."""
    clock = FakeClock()
    writer, idx = writer_without_qos(tmp_path / "bag", clock, storage=storage)
    step = serialized(1)[0]
    for topic, data in step:
        writer.write(idx[topic], T0_NS, data)
    assert not writer.set_qos(idx[FIRST], [PUB_QOS])  # too late: refused
    writer.close()
    assert sum(Counter(r.topic for r in iter_raw(tmp_path / "bag")).values()) == N_TOPICS


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recover_relabels_closed_files_whose_channels_disagree(tmp_path, storage, monkeypatch):
    """A bag of an older writer: FIRST's messages in bag_0 on a channel without QoS, in
    the later files with it. recover lists the QoS most of its messages have and gives
    bag_0's channel the same (MCAP: rewritten, the original kept), so all are readable."""
    monkeypatch.setattr(BagWriter, "_stored", lambda self, index: False)  # the old writer
    clock = FakeClock()
    bag = tmp_path / "bag"
    writer, idx = writer_without_qos(bag, clock, split_period_s=0.5, storage=storage)
    for i, step in enumerate(serialized(150)):
        clock.t = i * 0.01
        for topic, data in step:
            writer.write(idx[topic], T0_NS + i * 10_000_000, data)
        if i == 0:
            for topic in DEFAULT_TOPICS:
                writer.set_qos(idx[topic], [PUB_QOS])
    writer.close()
    assert sum(1 for _ in iter_raw(bag)) == 100 * N_TOPICS  # bag_0 (0-0.5 s) hidden

    result = recover(bag)
    assert result.changed and not result.data_lost
    assert sum(1 for _ in iter_raw(bag)) == result.message_count == 150 * N_TOPICS
    suffix = ".mcap" if storage == "mcap" else ".db3"
    if storage == "mcap":
        assert (bag / f"bag_0{suffix}{RELABELLED_SUFFIX}").is_file()
        assert all("reliab" in q for q in channel_qos(bag / "bag_0.mcap").values())
    else:
        with sqlite3.connect(bag / "bag_0.db3") as con:
            rows = con.execute("SELECT offered_qos_profiles FROM topics").fetchall()
        assert all("reliab" in r[0] for r in rows)
    again = recover(bag)
    assert not again.changed and again.message_count == result.message_count
