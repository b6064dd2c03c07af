"""What several test modules share about bags and the tools that read them: a bag
written without ROS (a fake wall clock, every default topic), the bad inputs of the tool
tables and their builders, a file tree's snapshot, a tiny tmpfs, a disk that fills, and
the environment a tool's child process gets."""

from __future__ import annotations

import atexit
import errno
import functools
import os
import random
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from conftest import next_domain_id
from wheelarm_bag.metadata import TopicSpec
from wheelarm_bag.storage import McapStorage
from wheelarm_bag.topics import DEFAULT_TOPICS
from wheelarm_bag.typestore import make_typestore, msgdef_and_hash
from wheelarm_bag.writer import BagWriter

N_TOPICS = len(DEFAULT_TOPICS)
#: What a reliable publisher with default QoS offers, as rosbag2 stores it.
PUB_QOS = Qos(
    QosHistory.KEEP_LAST,
    0,
    QosReliability.RELIABLE,
    QosDurability.VOLATILE,
    QosTime(9223372036, 854775807),
    QosTime(9223372036, 854775807),
    QosLiveliness.AUTOMATIC,
    QosTime(9223372036, 854775807),
    False,
)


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


def open_writer(path: Path, *, storage="mcap", period_s=None, clock=None, **kwargs):
    """An open BagWriter with every default topic added (QoS set on all); return (writer, idx)."""
    ts = helper_typestore()
    writer = BagWriter(
        path,
        storage=storage,
        split_period_s=period_s,
        clock=clock or FakeClock(),
        custom_data={"wheelarm.test": "yes"},
        **kwargs,
    )
    writer.open()
    idx = {}
    for topic in DEFAULT_TOPICS:
        msgdef, rihs01 = msgdef_and_hash(ts, topic.msgtype)
        idx[topic] = writer.add_topic(
            TopicSpec("/" + topic.name.lstrip("/"), topic.msgtype, msgdef, rihs01)
        )
        writer.set_qos(idx[topic], [PUB_QOS])
    return writer, idx


def serialized(n: int) -> list[list[tuple[object, bytes]]]:
    """For each step i < n: (topic, CDR bytes) of every default topic."""
    return [list(_serialized_step(i)) for i in range(n)]


@functools.cache
def helper_typestore():
    """One typestore for the helpers: rosbags compiles a serializer per store and type
    (about 10 ms each), so a fresh store per message made bag writing 40x slower."""
    return make_typestore()


@functools.cache
def _serialized_step(i: int) -> tuple[tuple[object, bytes], ...]:
    # the same bytes for the same i: made once per session (bytes are immutable)
    ts = helper_typestore()
    return tuple(
        (t, bytes(ts.serialize_cdr(make_msg(ts, t.msgtype, i), t.msgtype))) for t in DEFAULT_TOPICS
    )


def write_bag(
    path: Path, n: int, *, storage="mcap", period_s=None, close=True, snapshot=None, clock=None
):
    """Write n messages per default topic at 100 Hz of fake wall time; return the writer.

    ``period_s``: split period (None: one file). ``snapshot``: a directory to copy the
    bag to before closing, i.e. what a SIGKILL at that moment leaves on disk. ``clock``:
    the FakeClock to use, for a test that goes on from where the writing stopped.
    """
    clock = clock or FakeClock()
    writer, idx = open_writer(path, storage=storage, period_s=period_s, clock=clock)
    for i, step in enumerate(serialized(n)):
        clock.t = i * 0.01
        for topic, data in step:
            writer.write(idx[topic], 1_000_000_000 + i * 10_000_000, data)
    if snapshot is not None:
        shutil.copytree(path, snapshot)
    if close:
        writer.close()
    return writer


def fail_after(monkeypatch, n_chunks: int) -> None:
    """Make the n-th chunk write fail half-way with ENOSPC, as a full disk does."""
    state = {"chunks": 0}
    original = McapStorage.close_chunk

    def close_chunk(self):
        state["chunks"] += 1
        if state["chunks"] >= n_chunks:
            self.bio.write(b"\x06" + b"partial chunk" * 100)  # what got out before the error
            raise OSError(errno.ENOSPC, "No space left on device")
        original(self)

    monkeypatch.setattr(McapStorage, "close_chunk", close_chunk)


@contextmanager
def tiny_tmpfs(path: Path, size: str = "2m"):
    """A tmpfs of ``size`` at ``path`` (needs root and mount; the test is skipped otherwise)."""
    path.mkdir()
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {proc.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def env() -> dict[str, str]:
    out = dict(os.environ)
    out.update(
        ROS_DOMAIN_ID=str(next_domain_id()),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=sys.prefix,
        PYTHONUNBUFFERED="1",
    )
    out.pop("WHEELARM_DEBUG", None)
    return out


def noise(n: int, seed: int = 0) -> bytes:
    return random.Random(seed).randbytes(n)


# -- inputs: each builds its thing in the case directory d and returns the path to pass ----


def missing(d: Path) -> Path:
    return d / "nope"


def empty_dir(d: Path) -> Path:
    (d / "empty").mkdir()
    return d / "empty"


def tiny_file(d: Path) -> Path:
    (d / "tiny").write_bytes(b"\x89M")
    return d / "tiny"


def random_storage(d: Path) -> Path:
    (d / "bag").mkdir()
    (d / "bag" / "bag_0.mcap").write_bytes(noise(4096))
    return d / "bag"


def good_bag(d: Path) -> Path:
    """A closed bag of 20 messages per default topic at d/bag (written once per session,
    then copied: its metadata.yaml alone takes a second to write)."""
    global _GOOD_BAG
    if _GOOD_BAG is None:
        template = Path(tempfile.mkdtemp(prefix="wheelarm_good_bag_"))
        atexit.register(shutil.rmtree, template, True)
        write_bag(template / "bag", 20)
        _GOOD_BAG = template / "bag"
    shutil.copytree(_GOOD_BAG, d / "bag")
    return d / "bag"


_GOOD_BAG: Path | None = None


def random_storage_listed(d: Path) -> Path:
    bag = good_bag(d)
    (bag / "bag_0.mcap").write_bytes(noise(4096))
    return bag


def tiny_storage_listed(d: Path) -> Path:
    bag = good_bag(d)
    (bag / "bag_0.mcap").write_bytes(b"\x89MC")
    return bag


def random_metadata(d: Path) -> Path:
    (d / "bag").mkdir()
    (d / "bag" / "metadata.yaml").write_bytes(noise(2048, 1))
    return d / "bag"


def random_metadata_with_storage(d: Path) -> Path:
    bag = good_bag(d)
    (bag / "metadata.yaml").write_bytes(noise(2048, 1))
    return bag


def text_metadata(d: Path) -> Path:
    (d / "bag").mkdir()
    (d / "bag" / "metadata.yaml").write_text("just some text\n")
    return d / "bag"


def a_file(d: Path) -> Path:
    (d / "out").write_text("important\n")
    return d / "out"


def a_dir(d: Path) -> Path:
    (d / "out").mkdir()
    (d / "out" / "notes.txt").write_text("important\n")
    return d / "out"


def under_a_file(d: Path) -> Path:
    return a_file(d) / "bag"


def params_missing(d: Path) -> Path:
    return d / "controller.yaml"


def params_binary(d: Path) -> Path:
    (d / "controller.yaml").write_bytes(b"\xff\xfe" + noise(510, 2))
    return d / "controller.yaml"


def params_bad_yaml(d: Path) -> Path:
    (d / "controller.yaml").write_text("/**:\n  ros__parameters: [unclosed\n")
    return d / "controller.yaml"


def params_not_a_mapping(d: Path) -> Path:
    (d / "controller.yaml").write_text("- lambda1\n- 4.0\n")
    return d / "controller.yaml"


BAD_INPUTS = [
    missing, empty_dir, tiny_file, random_storage, random_storage_listed,
    tiny_storage_listed, random_metadata, text_metadata,
]  # fmt: skip


def snapshot(root: Path) -> dict[str, tuple[int, int, int]]:
    """Every file and directory under root: (mode, size, mtime_ns)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_mode, st.st_size, st.st_mtime_ns)
    return out
