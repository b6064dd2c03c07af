"""SplitWriter and recover without ROS: layout, readers, splitting, crash recovery."""

from __future__ import annotations

import glob
import shutil
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from wheelarm_bag.errors import BagError
from wheelarm_bag.metadata import TopicSpec, read_metadata
from wheelarm_bag.reader import iter_raw
from wheelarm_bag.recover import main as recover_main
from wheelarm_bag.recover import recover
from wheelarm_bag.topics import DEFAULT_TOPICS
from wheelarm_bag.typestore import make_typestore, msgdef_and_hash
from wheelarm_bag.writer import PARTIAL_DIR, SplitWriter


class FakeClock:
    """A wall clock the test advances by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def make_msg(ts, msgtype: str, i: int):
    """A message of msgtype with values that depend on i (rosbags dataclass)."""
    import numpy as np
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header

    header = Header(stamp=Time(sec=i, nanosec=0), frame_id="base")
    cls = ts.types[msgtype]
    if msgtype == "wheelarm_msgs/msg/ControllerState":
        return cls(
            header=header,
            mode=i % 4,
            q_rad=np.array([0.1, 0.2, i]),
            dq_rad_s=np.zeros(3),
            theta_g_rad=0.5,
            dtheta_g_rad_s=0.0,
            s1=1.0,
            s2=-1.0,
            det_b=float("nan"),
            arm_current_a=1.5,
            wheel_current_a=-2.5,
            saturated=True,
            switch_time_s=float("nan"),
            compute_time_s=1e-4,
            fault_reason="r" * (i % 3),
        )
    if msgtype == "wheelarm_msgs/msg/MotorCommand":
        return cls(header=header, arm_current_a=0.5 * i, wheel_current_a=-0.1, mode=1)
    if msgtype == "sensor_msgs/msg/Imu":
        from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__Quaternion as Quat
        from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__Vector3 as Vec

        return cls(
            header=header,
            orientation=Quat(x=0.0, y=0.1, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9),
            angular_velocity=Vec(x=0.0, y=float(i), z=0.0),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=Vec(x=0.0, y=0.0, z=9.8),
            linear_acceleration_covariance=np.zeros(9),
        )
    if msgtype == "sensor_msgs/msg/JointState":
        return cls(
            header=header,
            name=["wheel_left", "arm_left"],
            position=np.array([0.1 * i, -1.0]),
            velocity=np.zeros(2),
            effort=np.zeros(0),
        )
    if msgtype == "rosgraph_msgs/msg/Clock":
        return cls(clock=Time(sec=i, nanosec=5))
    if msgtype == "diagnostic_msgs/msg/DiagnosticArray":
        from rosbags.typesys.stores.ros2_jazzy import diagnostic_msgs__msg__DiagnosticStatus as St
        from rosbags.typesys.stores.ros2_jazzy import diagnostic_msgs__msg__KeyValue as KV

        return cls(
            header=header,
            status=[
                St(
                    level=b"\x00"[0],
                    name="c",
                    message="ok",
                    hardware_id="",
                    values=[KV(key="k", value="v")],
                )
            ],
        )
    raise AssertionError(msgtype)


def write_bag(path: Path, n: int, *, storage="mcap", period_s=1.0, close=True):
    """Write n messages per default topic at 100 Hz of fake wall time; return the writer."""
    ts = make_typestore()
    clock = FakeClock()
    writer = SplitWriter(
        path,
        storage=storage,
        split_period_s=period_s,
        clock=clock,
        custom_data={"wheelarm.test": "yes"},
    )
    writer.open()
    idx = {}
    for topic in DEFAULT_TOPICS:
        msgdef, rihs01 = msgdef_and_hash(ts, topic.msgtype)
        idx[topic] = writer.add_topic(
            TopicSpec("/" + topic.name.lstrip("/"), topic.msgtype, msgdef, rihs01)
        )
    for i in range(n):
        clock.t = i * 0.01
        for topic in DEFAULT_TOPICS:
            data = bytes(ts.serialize_cdr(make_msg(ts, topic.msgtype, i), topic.msgtype))
            writer.write(idx[topic], 1_000_000_000 + i * 10_000_000, data)
    if close:
        writer.close()
    return writer


def test_bag_layout_and_rosbags_anyreader(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 250)
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == [f"bag_{i}.mcap" for i in range(3)]
    assert meta["message_count"] == 250 * len(DEFAULT_TOPICS)
    assert meta["custom_data"] == {"wheelarm.test": "yes"}
    assert all(t["message_count"] == 250 for t in meta["topics_with_message_count"])
    assert all(
        t["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
        for t in meta["topics_with_message_count"]
    )
    assert not (bag / PARTIAL_DIR).exists()
    counts = Counter()
    with AnyReader([bag]) as reader:  # builds its types from the definitions in the bag
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            if conn.msgtype == "wheelarm_msgs/msg/ControllerState":
                assert msg.arm_current_a == 1.5 and msg.saturated
    assert set(counts.values()) == {250} and len(counts) == len(DEFAULT_TOPICS)


def test_bag_mcap_reader_decodes_every_type_from_the_file_alone(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 120)
    counts = Counter()
    seen = {}
    for f in sorted(glob.glob(str(bag / "*.mcap"))):
        with open(f, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for schema, channel, _, decoded in reader.iter_decoded_messages():
                counts[channel.topic] += 1
                seen[schema.name] = decoded
    assert set(counts.values()) == {120}
    assert set(seen) == {t.msgtype for t in DEFAULT_TOPICS}
    assert seen["wheelarm_msgs/msg/ControllerState"].wheel_current_a == -2.5
    assert seen["wheelarm_msgs/msg/MotorCommand"].mode == 1
    assert list(seen["sensor_msgs/msg/JointState"].name) == ["wheel_left", "arm_left"]


def test_type_hash_matches_ros(tmp_path):
    import json
    import sys

    ts = make_typestore()
    for name in ("ControllerState", "MotorCommand"):
        desc = Path(sys.prefix) / "share" / "wheelarm_msgs" / "msg" / f"{name}.json"
        want = json.loads(desc.read_text())["type_hashes"][0]["hash_string"]
        assert msgdef_and_hash(ts, f"wheelarm_msgs/msg/{name}")[1] == want


def test_sqlite3_storage(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 150, storage="sqlite3")
    assert sorted(p.name for p in bag.glob("*.db3")) == ["bag_0.db3", "bag_1.db3"]
    counts = Counter(r.topic for r in iter_raw(bag))
    assert set(counts.values()) == {150}


def test_writer_refuses_existing_path_and_bad_options(tmp_path):
    with pytest.raises(BagError, match="exists already"):
        SplitWriter(tmp_path).open()
    with pytest.raises(BagError, match="split_period_s"):
        SplitWriter(tmp_path / "x", split_period_s=0)
    with pytest.raises(BagError, match="storage"):
        SplitWriter(tmp_path / "x", storage="rosbag1")


def test_killed_writer_is_readable_up_to_last_split_and_recoverable(tmp_path):
    bag = tmp_path / "bag"
    writer = write_bag(bag, 250, close=False)  # like a SIGKILL: nothing closed, nothing flushed
    # 2 splits closed (0-1 s, 1-2 s), the third (2.0-2.49 s) open in .partial/
    counts = Counter(r.topic for r in iter_raw(bag))
    assert set(counts.values()) == {200}
    assert writer.message_count == 250 * len(DEFAULT_TOPICS)
    # simulate the kill: drop the in-memory writer without closing
    del writer
    result = recover(bag)
    assert result.files == ["bag_0.mcap", "bag_1.mcap"]  # the open chunk never reached disk
    assert result.lost_splits == ["bag_2.mcap"]
    assert read_metadata(bag)["rosbag2_bagfile_information"]["custom_data"] == {
        "wheelarm.test": "yes"
    }


def test_recover_salvages_complete_chunks_of_an_unterminated_file(tmp_path):
    bag = tmp_path / "bag"
    # a long split period: one file of several 1 MiB chunks, then truncated mid-chunk
    write_bag(bag, 1200, period_s=1000.0)
    src = bag / "bag_0.mcap"
    data = src.read_bytes()
    partial = bag / PARTIAL_DIR / "bag_0"
    partial.mkdir(parents=True)
    (partial / "bag_0.mcap").write_bytes(data[: int(len(data) * 0.7)])
    src.unlink()
    (bag / "metadata.yaml").unlink()
    assert recover_main([str(bag), "--json"]) == 0
    meta = read_metadata(bag)["rosbag2_bagfile_information"]
    n = meta["message_count"]
    assert 0 < n < 1200 * len(DEFAULT_TOPICS)
    with AnyReader([bag]) as reader:
        got = sum(1 for _ in reader.messages())
    assert got == n
    assert (partial / "bag_0.mcap.salvaged").exists()


def test_recover_is_idempotent_on_a_good_bag(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, 150)
    before = read_metadata(bag)
    result = recover(bag)
    assert result.message_count == 150 * len(DEFAULT_TOPICS)
    after = read_metadata(bag)
    assert (
        after["rosbag2_bagfile_information"]["files"]
        == before["rosbag2_bagfile_information"]["files"]
    )
    shutil.rmtree(bag)
    with pytest.raises(BagError, match="not a bag directory"):
        recover(bag)
