"""BagWriter and recover without ROS: layout, readers, checkpoints, splitting, disk full,
and recover's account of what was lost."""

from __future__ import annotations

import glob
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import pytest
import yaml
from bag_helpers import (
    N_TOPICS,
    PUB_QOS,
    FakeClock,
    fail_after,
    open_writer,
    serialized,
    tiny_tmpfs,
    write_bag,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from wheelarm_bag.errors import BagError, DiskFullError
from wheelarm_bag.metadata import METADATA_NAME, read_metadata
from wheelarm_bag.reader import iter_raw
from wheelarm_bag.recover import main as recover_main
from wheelarm_bag.recover import recover
from wheelarm_bag.tool import EXIT_DATA_LOST
from wheelarm_bag.topics import DEFAULT_TOPICS
from wheelarm_bag.typestore import make_typestore, msgdef_and_hash
from wheelarm_bag.writer import PARTIAL_DIR, BagWriter


def numbers_by_topic(bag: Path) -> dict[str, list[int]]:
    """Topic -> the message numbers (header.stamp.sec, clock.sec) in the bag, in order."""
    out: dict[str, list[int]] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out.setdefault(conn.topic, []).append(
                msg.clock.sec if conn.msgtype == "rosgraph_msgs/msg/Clock" else msg.header.stamp.sec
            )
    return out


def assert_prefix(bag: Path) -> int:
    """Every topic holds a gap-free prefix 0, 1, 2, ... of what was written; return the
    shortest prefix."""
    numbers = numbers_by_topic(bag)
    for topic, got in numbers.items():
        assert got == list(range(len(got))), topic
    return min(len(v) for v in numbers.values())


# -- one file per run, what it holds, who reads it ----------------------------------------


def test_one_file_layout_metadata_and_rosbags_anyreader(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 250)
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag_0.mcap"]  # one file for the whole run
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    assert meta["message_count"] == 250 * N_TOPICS
    assert meta["files"][0]["message_count"] == 250 * N_TOPICS
    assert meta["duration"]["nanoseconds"] == 249 * 10_000_000
    # the caller's entries, and the writer's own record for recover's bound on a kill
    assert meta["custom_data"] == {
        "wheelarm.test": "yes",
        "wheelarm.flush_period_s": "0.5",
        "wheelarm.max_checkpoint_messages": str(50 * N_TOPICS + 1),  # 0.5 s at 100 Hz
    }
    ts = make_typestore()
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        assert t["message_count"] == 250
        # rosbag2 v9 fields: the type hash (RIHS01) and the publishers' QoS
        assert tm["type_description_hash"] == msgdef_and_hash(ts, tm["type"])[1]
        assert tm["offered_qos_profiles"] == [
            {
                "history": "keep_last",
                "depth": 0,
                "reliability": "reliable",
                "durability": "volatile",
                "deadline": {"sec": 9223372036, "nsec": 854775807},
                "lifespan": {"sec": 9223372036, "nsec": 854775807},
                "liveliness": "automatic",
                "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                "avoid_ros_namespace_conventions": False,
            }
        ]
    counts = Counter()
    with AnyReader([bag]) as reader:  # builds its types from the definitions in the bag
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            if conn.msgtype == "wheelarm_msgs/msg/ControllerState":
                assert msg.arm_current_a == 1.5 and msg.saturated
            assert conn.ext.offered_qos_profiles == [PUB_QOS]
    assert set(counts.values()) == {250} and len(counts) == N_TOPICS


def test_mcap_file_alone_decodes_and_carries_rosbag2_channel_metadata(tmp_path):
    """The one file is what Foxglove opens: mcap + mcap_ros2 decode every type from it, and
    each channel has rosbag2's offered_qos_profiles and topic_type_hash."""
    bag = tmp_path / "bag"
    write_bag(bag, 120)
    counts = Counter()
    seen = {}
    ts = make_typestore()
    (path,) = glob.glob(str(bag / "*.mcap"))
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            seen[schema.name] = decoded
        summary = reader.get_summary()
    assert set(counts.values()) == {120}
    assert set(seen) == {t.msgtype for t in DEFAULT_TOPICS}
    assert seen["wheelarm_msgs/msg/ControllerState"].wheel_current_a == -2.5
    assert seen["wheelarm_msgs/msg/MotorCommand"].mode == 1
    assert list(seen["sensor_msgs/msg/JointState"].name) == ["wheel_left", "arm_left"]
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.metadata["topic_type_hash"] == msgdef_and_hash(ts, schema.name)[1]
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos[0]["reliability"] == "reliable" and qos[0]["durability"] == "volatile"
    # checkpoints: one chunk per half second of (fake) wall time, not one per MiB
    assert len(summary.chunk_indexes) == 3


def test_type_hash_matches_ros(tmp_path):
    import json
    import sys

    ts = make_typestore()
    for name in ("ControllerState", "MotorCommand"):
        desc = Path(sys.prefix) / "share" / "wheelarm_msgs" / "msg" / f"{name}.json"
        want = json.loads(desc.read_text())["type_hashes"][0]["hash_string"]
        assert msgdef_and_hash(ts, f"wheelarm_msgs/msg/{name}")[1] == want


def test_split_files_are_an_option(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 250, period_s=1.0)
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f"bag_{i}.mcap" for i in range(3)]
    assert [f["message_count"] for f in meta["files"]] == [800, 800, 400]
    assert not (bag / PARTIAL_DIR).exists()
    assert assert_prefix(bag) == 250


@pytest.mark.parametrize(
    ("period_s", "files"), [(None, ["bag_0.db3"]), (1.0, ["bag_0.db3", "bag_1.db3"])]
)
def test_sqlite3_storage(tmp_path, period_s, files):
    bag = tmp_path / "bag"
    write_bag(bag, 150, storage="sqlite3", period_s=period_s)
    assert sorted(p.name for p in bag.glob("*.db3")) == files
    counts = Counter(r.topic for r in iter_raw(bag))
    assert set(counts.values()) == {150}
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    assert all(
        t["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
        for t in meta["topics_with_message_count"]
    )


def test_writer_refuses_existing_path_and_bad_options(tmp_path):
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path).open()
    with pytest.raises(BagError, match="split_period_s"):
        BagWriter(tmp_path / "x", split_period_s=0)
    with pytest.raises(BagError, match="flush_period_s"):
        BagWriter(tmp_path / "x", flush_period_s=-1)
    with pytest.raises(BagError, match="storage"):
        BagWriter(tmp_path / "x", storage="rosbag1")
    assert not (tmp_path / "x").exists()


def test_discard_removes_the_bag_it_made(tmp_path):
    writer, _ = open_writer(tmp_path / "bag")
    writer.discard()
    assert list(tmp_path.iterdir()) == []


# -- a hard kill: checkpoints, and recover -------------------------------------------------


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_killed_one_file_bag_keeps_every_checkpoint(tmp_path, storage):
    """What a SIGKILL after 2.49 s leaves: the one file with every checkpoint (each 0.5 s)."""
    bag, killed = tmp_path / "bag", tmp_path / "killed"
    write_bag(bag, 250, storage=storage, close=False, snapshot=killed)
    meta = read_metadata(killed)["rosbag2_bagfile_information"]
    # metadata.yaml lists the open file with what its last checkpoint (at 2.0 s) holds
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert meta["relative_file_paths"] == [f"bag_0{suffix}"]
    listed = meta["message_count"]
    assert 200 * N_TOPICS <= listed <= 201 * N_TOPICS
    if storage == "mcap":  # no footer yet: rosbags refuses it, and says what to do
        with pytest.raises(BagError, match="recover"):
            list(iter_raw(killed))
    result = recover(killed)
    assert result.files == [f"bag_0{suffix}"]
    assert result.message_count >= listed  # nothing that was checkpointed is lost
    assert result.data_lost  # the unflushed tail (2.0-2.49 s) is gone and cannot be counted
    (report,) = result.reports
    assert report.status == "unfinished" and report.lost_messages == 0
    assert 200 <= assert_prefix(killed) <= 201  # a gap-free prefix on every topic
    assert not (killed / PARTIAL_DIR).exists()


@pytest.mark.slow  # a writer process killed
def test_killed_writer_in_a_real_process(tmp_path):
    """A writer process SIGKILLed for real: recover salvages every checkpoint."""
    import sys

    bag = tmp_path / "bag"
    script = f"""
import os, signal, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from bag_helpers import FakeClock, open_writer, serialized
clock = FakeClock()
writer, idx = open_writer({str(bag)!r}, clock=clock)
for i, step in enumerate(serialized(180)):
    clock.t = i * 0.01
    for topic, data in step:
        writer.write(idx[topic], 1_000_000_000 + i * 10_000_000, data)
os.kill(os.getpid(), signal.SIGKILL)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()[-2000:]
    listed = read_metadata(bag)["rosbag2_bagfile_information"]["message_count"]
    assert listed == 150 * N_TOPICS + 1  # the checkpoint at 1.5 s (after its first message)
    result = recover(bag)
    assert result.message_count == listed and result.data_lost
    assert assert_prefix(bag) == 150


def test_killed_while_creating_a_split(tmp_path):
    """A SIGKILL inside the recorder's start of a new split (after the previous one was
    closed, before the new file's header was written): an empty file in .partial/. It is
    the unfinished last file (not a lost split: metadata.yaml never listed it)."""
    clock = FakeClock()
    bag, killed = tmp_path / "bag", tmp_path / "killed"
    writer = write_bag(bag, 100, period_s=0.5, close=False, clock=clock)
    clock.t = 1.0
    assert writer.poll()  # bag_1 closed; bag_2 is made at the next message
    shutil.copytree(bag, killed)
    (killed / PARTIAL_DIR / "bag_2").mkdir()
    (killed / PARTIAL_DIR / "bag_2" / "bag_2.mcap").touch()  # rosbags opened it, no more
    writer.close()
    listed = read_metadata(killed)["rosbag2_bagfile_information"]["message_count"]
    assert listed == 100 * N_TOPICS
    result = recover(killed)
    assert result.data_lost and result.lost_splits == [] and result.lost_messages == 0
    assert [r.status for r in result.reports] == ["ok", "ok", "unfinished"]
    assert result.files == ["bag_0.mcap", "bag_1.mcap"]
    assert sum(1 for _ in iter_raw(killed)) == result.message_count == listed
    assert not (killed / PARTIAL_DIR).exists()


def test_killed_inside_the_close_of_a_split_loses_nothing(tmp_path):
    """A SIGKILL inside the close of a due split, after the file got its footer and before
    metadata.yaml listed it (the recorder's idle timer closes a due split; the next file
    starts with the next message): every file is complete, so nothing written is lost and
    recover says so; it adds the unlisted file to metadata.yaml."""
    clock = FakeClock()
    bag, killed = tmp_path / "bag", tmp_path / "killed"
    writer = write_bag(bag, 100, period_s=0.5, close=False, clock=clock)
    before = (bag / METADATA_NAME).read_text()  # lists bag_0 only: bag_1 had no checkpoint
    clock.t = 1.0
    assert writer.poll()  # bag_1 closed, then listed
    shutil.copytree(bag, killed)
    (killed / METADATA_NAME).write_text(before)  # the kill came before that listing
    writer.close()
    assert read_metadata(killed)["rosbag2_bagfile_information"]["relative_file_paths"] == [
        "bag_0.mcap"
    ]
    result = recover(killed)
    assert [r.status for r in result.reports] == ["ok", "unlisted"]
    assert not result.data_lost and result.lost_messages == 0 and result.lost_splits == []
    assert result.files == ["bag_0.mcap", "bag_1.mcap"]
    meta = read_metadata(killed)["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == result.files
    assert meta["message_count"] == result.message_count == 100 * N_TOPICS
    assert assert_prefix(killed) == 100
    assert not (killed / PARTIAL_DIR).exists()


def _damage(path: Path, how: str) -> None:
    if how == "missing":
        path.unlink()
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: int(len(data) * 0.6)])


@pytest.mark.parametrize("how", ["missing", "empty", "truncated"])
def test_recover_reports_a_damaged_middle_split(tmp_path, how, capsys):
    bag = tmp_path / "bag"
    write_bag(bag, 300, period_s=1.0)  # bag_0: 0-0.99 s, bag_1: 1-1.99 s, bag_2: 2-2.99 s
    _damage(bag / "bag_1.mcap", how)
    assert recover_main([str(bag)]) == EXIT_DATA_LOST
    out = capsys.readouterr().out
    assert "DATA LOST" in out and f"bag_1.mcap: {how}" in out
    result = recover(bag)  # again: the same account (compared with the original metadata)
    assert result.data_lost
    statuses = {r.name: r.status for r in result.reports}
    assert statuses == {"bag_0.mcap": "ok", "bag_1.mcap": how, "bag_2.mcap": "ok"}
    (middle,) = [r for r in result.reports if r.name == "bag_1.mcap"]
    if how == "truncated":
        assert 0 < middle.lost_messages < 800
        assert 0 < middle.lost_s < 1.0
        assert middle.found_messages + middle.lost_messages == 800
    else:
        assert middle.lost_messages == 800
        assert middle.lost_s == pytest.approx(0.99)
        assert result.lost_topics == {"/" + t.name.lstrip("/"): 100 for t in DEFAULT_TOPICS}
    assert result.lost_messages == middle.lost_messages
    # the repaired bag: readable, metadata.yaml agrees with it, the original is kept
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == result.message_count
    assert result.message_count == 2400 - middle.lost_messages
    assert (bag / "metadata.yaml.before-recover").is_file()


def test_recover_reports_a_truncated_one_file_bag(tmp_path):
    """The one file of a killed recorder cut short (e.g. a copy that stopped)."""
    bag = tmp_path / "bag"
    write_bag(bag, 600)  # metadata.yaml: 4800 messages in bag_0.mcap
    _damage(bag / "bag_0.mcap", "truncated")
    result = recover(bag)
    (report,) = result.reports
    assert report.status == "truncated" and result.data_lost
    assert 0 < report.found_messages < 4800
    assert report.lost_messages == 4800 - report.found_messages == result.lost_messages
    assert 0 < report.lost_s < 6.0
    assert (bag / "bag_0.mcap.salvaged").is_file()  # the damaged original, never deleted
    assert assert_prefix(bag) * N_TOPICS <= report.found_messages
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == report.found_messages


def test_recover_reports_a_killed_one_file_bag_cut_below_its_checkpoint(tmp_path, capsys):
    """SIGKILL, then the file lost more than its unflushed tail (cut short on the way)."""
    bag, killed = tmp_path / "bag", tmp_path / "killed"
    write_bag(bag, 400, close=False, snapshot=killed)
    listed = read_metadata(killed)["rosbag2_bagfile_information"]["message_count"]
    _damage(killed / "bag_0.mcap", "truncated")
    assert recover_main([str(killed)]) == EXIT_DATA_LOST
    out = capsys.readouterr().out
    assert "bag_0.mcap: truncated" in out and "DATA LOST" in out
    result = recover(killed)
    (report,) = result.reports
    assert report.status == "truncated" and report.listed_messages == listed
    assert report.lost_messages == listed - report.found_messages > 0
    assert 0 < report.lost_s < 4.0
    assert assert_prefix(killed) * N_TOPICS <= report.found_messages


def test_recover_is_idempotent_on_a_good_bag(tmp_path, capsys):
    bag = tmp_path / "bag"
    write_bag(bag, 150)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in bag.iterdir())
    assert recover_main([str(bag)]) == 0
    assert "nothing lost" in capsys.readouterr().out
    result = recover(bag)
    assert result.message_count == 150 * N_TOPICS
    assert not result.data_lost and not result.changed
    assert sorted((p.name, p.stat().st_mtime_ns) for p in bag.iterdir()) == before
    shutil.rmtree(bag)
    with pytest.raises(BagError, match="no such bag"):
        recover(bag)


# -- a full disk ---------------------------------------------------------------------------


def test_disk_full_closes_the_bag_at_its_last_checkpoint(tmp_path, monkeypatch):
    bag = tmp_path / "bag"
    fail_after(monkeypatch, 4)  # checkpoints at 0.5, 1.0, 1.5 s written; the 2.0 s one fails
    clock = FakeClock()
    writer, idx = open_writer(bag, clock=clock)
    written = 0
    with pytest.raises(DiskFullError, match="disk full"):
        for i, step in enumerate(serialized(300)):
            clock.t = i * 0.01
            for topic, data in step:
                writer.write(idx[topic], 1_000_000_000 + i * 10_000_000, data)
                written += 1
    writer.abort()
    kept = 150 * N_TOPICS + 1
    assert writer.durable_count == kept and writer.dropped == written + 1 - kept
    # a closed, readable bag: every message up to the last checkpoint, in order
    assert not (bag / PARTIAL_DIR).exists()
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    assert meta["message_count"] == kept
    assert assert_prefix(bag) == 150
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == kept
    # recover agrees with the writer's own count of what it could not store
    result = recover(bag)
    assert result.data_lost and result.dropped_messages == writer.dropped
    assert result.lost_messages == writer.dropped and result.message_count == kept


@pytest.fixture
def tiny_fs(tmp_path):
    """A 2 MiB file system that fills up."""
    with tiny_tmpfs(tmp_path / "tiny") as mnt:
        yield mnt


def test_disk_full_on_a_real_tiny_file_system(tiny_fs):
    (tiny_fs / "filler").write_bytes(b"\0" * (1024 * 1024))  # leave about 1 MiB
    bag = tiny_fs / "bag"
    clock = FakeClock()
    writer, idx = open_writer(bag, clock=clock)
    steps = serialized(100)
    with pytest.raises(DiskFullError, match="disk full"):
        for i in range(100_000):
            clock.t = i * 0.01
            for topic, data in steps[i % 100]:
                writer.write(idx[topic], 1_000_000_000 + i * 10_000_000, data)
    writer.abort()
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    with AnyReader([bag]) as reader:
        got = sum(1 for _ in reader.messages())
    assert got == meta["message_count"] == writer.durable_count > 1000
    assert not (bag / PARTIAL_DIR).exists()
