"""The recorder node: raw subscriptions straight into a BagWriter.

Hot path: the subscription callback gets the serialized CDR bytes (``raw=True``),
stamps them with the node clock and hands them to the writer; nothing is
deserialised. Timestamps are the *receive time on the recorder's ROS clock*, as
``ros2 bag record`` does: with ``use_sim_time`` that is sim time, so a lockstep
run that goes 5x faster than real time is stored on its own time line and a
player at rate 1 replays it at the speed of the simulated world (wall receive
times would squeeze it by the speed-up and change from run to run). The price:
sim time advances only with ``/clock``, so messages of one step share a stamp or
carry the previous step's one, and messages before the first ``/clock`` get 0.
The message's own ``header.stamp`` is kept inside the data for exact analysis.

Nothing is lost: subscriptions are RELIABLE with KEEP_ALL history, so the recorder
may lag behind the publishers; on SIGINT/SIGTERM it stops, drains what DDS still
holds (until no message arrived for ``drain_idle_s``), then closes the bag. One
storage file per run, checkpointed every ``flush_period_s`` of wall time (see
writer.py), bounds what a SIGKILL loses; ``--split-period-s`` splits files as an
option. The publishers' QoS (``get_publishers_info_by_topic``) is stored per topic
as ``offered_qos_profiles``, as rosbag2 does: looked up when the subscription is
made and again at the topic's first message (its channel is made then).

Errors are one line on stderr and a non-zero exit (tool.py); a recorder that fails
while starting removes the bag directory it made, and ``--force`` puts back what it
was to replace.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from wheelarm_control.files import write_text_atomic
from wheelarm_control.params import read_param_file
from wheelarm_control.ros.spin import default_executor, make_executor

from .errors import BagError, DiskFullError
from .metadata import METADATA_NAME, TopicSpec
from .tool import OneLineParser, held_stderr, ros_tool_main, stop_on_signals
from .topics import RECORDED_TOPICS, TopicType, message_class, parse_topic
from .typestore import make_typestore, msgdef_and_hash
from .writer import DEFAULT_FLUSH_PERIOD_S, STORAGES, BagWriter

#: What the recorder asks for: reliable (matches the stack's reliable publishers and
#: makes them resend), KEEP_ALL so a lagging recorder drops nothing, volatile
#: (matches volatile and transient-local publishers).
RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=0,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
PARAMS_DIR = "params"
PROG = "recorder"


def _qos_time(duration: Any) -> QosTime:
    return QosTime(*divmod(int(duration.nanoseconds), 1_000_000_000))


def qos_from_rclpy(profile: QoSProfile) -> Qos:
    """An rclpy QoSProfile (e.g. a publisher's, from ``get_publishers_info_by_topic``) as
    rosbags' Qos, which metadata.yaml stores as rosbag2 does (infinite durations as
    ``sec: 9223372036, nsec: 854775807``, depth 0 as DDS reports it)."""
    return Qos(
        QosHistory[profile.history.name],
        int(profile.depth),
        QosReliability[profile.reliability.name],
        QosDurability[profile.durability.name],
        _qos_time(profile.deadline),
        _qos_time(profile.lifespan),
        QosLiveliness[profile.liveliness.name],
        _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def topic_specs(topics: Sequence[TopicType]) -> list[tuple[TopicType, Any, str, str]]:
    """(topic, message class, definition, type hash) of each topic; checks them all.

    Raises
    ------
    BagError
        A type has no importable message class or no definition (checked before the
        recorder creates anything).
    """
    classes = []
    for topic in topics:
        try:
            classes.append(message_class(topic.msgtype))
        except BagError as err:
            raise BagError(f"topic {topic.name}: {err}") from None
    typestore = make_typestore(tuple(t.msgtype for t in topics))
    out = []
    for topic, cls in zip(topics, classes, strict=True):
        msgdef, rihs01 = msgdef_and_hash(typestore, topic.msgtype)
        out.append((topic, cls, msgdef, rihs01))
    return out


class Recorder(Node):
    """Subscribe to ``topics`` (raw) and write every message to ``writer``.

    The writer is opened and closed by the caller; the node only writes to it and
    calls ``writer.poll()`` from a wall-clock timer, so an idle recorder checkpoints
    (and closes a due split) in time.
    """

    def __init__(
        self,
        writer: BagWriter,
        topics: Sequence[TopicType],
        *,
        qos: QoSProfile = RECORD_QOS,
        poll_period_s: float = 0.1,
        status_path: Path | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__("recorder", **kwargs)
        self._writer = writer
        self._status_path = status_path
        self.received = 0
        self.last_receive_s = time.monotonic()
        self.error: BagError | None = None
        self._subs: list[Any] = []
        self._qos_known: list[bool] = []
        for topic, cls, msgdef, rihs01 in topic_specs(topics):
            try:
                name = self.resolve_topic_name(topic.name)
            except Exception as err:  # rclpy's RCLError: an invalid name
                raise BagError(f"topic {topic.name!r}: {err}") from None
            index = writer.add_topic(TopicSpec(name, topic.msgtype, msgdef, rihs01))
            self._subs.append(
                self.create_subscription(
                    cls, name, functools.partial(self._on_message, index), qos, raw=True
                )
            )
            self._qos_known.append(False)
            self._discover_qos(index)
        self._poll_timer = self.create_timer(
            poll_period_s, self._on_poll, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _discover_qos(self, index: int) -> None:
        """Store the offered QoS of the topic's publishers (once some are known)."""
        infos = self.get_publishers_info_by_topic(self._subs[index].topic_name)
        if infos:
            self._writer.set_qos(index, [qos_from_rclpy(i.qos_profile) for i in infos])
            self._qos_known[index] = True

    def _on_message(self, index: int, data: bytes) -> None:
        if self.error is not None:
            return
        try:
            if not self._qos_known[index] and not self._writer.has_channel(index):
                self._discover_qos(index)  # before its channel is made
            self._writer.write(index, self.get_clock().now().nanoseconds, data)
        except BagError as err:  # no exception may escape a callback; main() stops on it
            self.error = err
            return
        self.received += 1
        self.last_receive_s = time.monotonic()

    def _on_poll(self) -> None:
        if self.error is not None:
            return
        try:
            for index, known in enumerate(self._qos_known):
                if not known:
                    self._discover_qos(index)
            self._writer.poll()
            if self._status_path is not None:
                self.write_status(self._status_path)
        except BagError as err:
            self.error = err
        except OSError as err:
            self.error = BagError(f"status file {self._status_path}: {err}")

    def status(self) -> dict[str, Any]:
        """Per topic: matched publishers and messages written; totals (JSON-able)."""
        counts = self._writer.topic_counts()
        return {
            "bag": str(self._writer.path),
            "messages": self._writer.message_count,
            "files": len(self._writer.file_names),
            "topics": {
                sub.topic_name: {
                    "publishers": sub.get_publisher_count(),
                    "messages": counts.get(sub.topic_name, 0),
                }
                for sub in self._subs
            },
        }

    def write_status(self, path: Path) -> None:
        """Write ``status()`` to ``path`` as JSON (temporary file + rename)."""
        write_text_atomic(path, json.dumps(self.status()))


def default_output() -> Path:
    """``bags/<local time>`` in the current directory."""
    return Path("bags") / datetime.now().strftime("%Y%m%d-%H%M%S")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(text) from None
    if not value > 0 or value == float("inf"):
        raise ValueError(text)
    return value


_positive.__name__ = "positive number"  # argparse: "invalid positive number value: '0'"

#: Longest checkpoint period and drain [s]: a kill loses a checkpoint period of data, and a
#: stop waits up to the drain; beyond a minute either is a typo, not a choice.
MAX_PERIOD_S = 60.0


def _seconds(text: str) -> float:
    """A duration in (0, MAX_PERIOD_S] seconds (argparse type; NaN, inf, 1e308 refused)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value <= MAX_PERIOD_S:  # False for NaN too
        raise argparse.ArgumentTypeError(
            f"{text!r}: must be a number of seconds > 0 and <= {MAX_PERIOD_S:g}"
        )
    return value


def build_parser() -> OneLineParser:
    p = OneLineParser(
        prog=PROG,
        description="Record wheelarm topics to a rosbag2 bag (one MCAP file, crash-safe).",
    )
    p.add_argument("-o", "--output", type=Path, default=None, help="bag directory (must not exist)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --output (a file, an empty directory or a bag directory)",
    )
    p.add_argument(
        "-t",
        "--topics",
        nargs="+",
        default=None,
        metavar="TOPIC[:pkg/msg/Type]",
        help="topics to record (default: everything in docs/CONTRACTS.md)",
    )
    p.add_argument("-s", "--storage", choices=sorted(STORAGES), default="mcap")
    p.add_argument(
        "--split-period-s",
        type=_positive,
        default=None,
        metavar="S",
        help="start a new storage file every S seconds of wall time (default: one file)",
    )
    p.add_argument(
        "--flush-period-s",
        type=_seconds,
        default=DEFAULT_FLUSH_PERIOD_S,
        metavar="S",
        help="wall time between checkpoints [s]; bounds what a hard kill loses "
        "(default %(default)s)",
    )
    p.add_argument(
        "--params-file",
        action="append",
        type=Path,
        default=[],
        help="parameter YAML of the run (a YAML mapping), copied to <bag>/params/ (repeatable)",
    )
    p.add_argument("--use-sim-time", action="store_true", help="stamp with /clock time")
    p.add_argument(
        "--status-file",
        type=Path,
        default=None,
        help="JSON written 10x/s: matched publishers and messages per topic (for orchestration)",
    )
    p.add_argument(
        "--drain-idle-s",
        type=_seconds,
        default=0.3,
        help="on stop, keep reading until nothing arrived for this long (wall)",
    )
    return p


def _copy_params(bag: Path, files: Sequence[Path]) -> dict[str, str]:
    """Copy the run's parameter files to <bag>/params/; return custom_data entries."""
    custom: dict[str, str] = {}
    if not files:
        return custom
    dest = bag / PARAMS_DIR
    for src in files:
        try:
            dest.mkdir(exist_ok=True)
            shutil.copyfile(src, dest / src.name)
        except OSError as err:
            raise BagError(f"params file {src}: {err.strerror or err}") from None
        custom[f"wheelarm.params.{src.name}"] = f"{PARAMS_DIR}/{src.name}"
    return custom


def make_room(output: Path, *, force: bool) -> Path | None:
    """Refuse an existing ``output`` unless ``force``; with it, move ``output`` aside.

    Returns the place it was moved to (``restore`` puts it back if the start fails,
    ``shutil.rmtree`` deletes it once recording runs), or None when nothing was there.
    Even with ``force``, a non-empty directory that is not a bag is never replaced.
    """
    if not (output.exists() or output.is_symlink()):
        return None
    if not force:
        raise BagError(f"{output}: exists already; not overwriting it (--force replaces it)")
    if output.is_dir() and not output.is_symlink():
        try:
            entries = list(output.iterdir())
        except OSError as err:
            raise BagError(f"{output}: {err.strerror or err}") from None
        if entries and not (output / METADATA_NAME).is_file():
            raise BagError(
                f"{output}: a non-empty directory without {METADATA_NAME} is not a bag; "
                "not replacing it, even with --force"
            )
    aside = output.with_name(f".{output.name}.replaced-{os.getpid()}")
    try:
        output.rename(aside)
    except OSError as err:
        raise BagError(f"{output}: cannot replace it: {err.strerror or err}") from None
    return aside


def _restore(aside: Path | None, output: Path) -> None:
    if aside is not None and not output.exists():
        aside.rename(output)


def _remove(path: Path | None) -> None:
    if path is None:
        return
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM; exit 0 on a clean close, 1 on an error (one line)."""
    return ros_tool_main(PROG, argv, build_parser, _record)


def _record(args: Any, args_all: list[str]) -> int:
    stop = stop_on_signals()

    # everything that can be checked is checked before anything is created
    topics = [parse_topic(t) for t in args.topics] if args.topics else list(RECORDED_TOPICS)
    topic_specs(topics)
    for path in args.params_file:
        if not path.is_file():
            raise BagError(f"params file {path}: not a file")
        read_param_file(path)  # kept for rerun and report: a YAML mapping, or refused now
    output = args.output or default_output()
    aside = make_room(output, force=args.force)
    writer = BagWriter(
        output,
        storage=args.storage,
        split_period_s=args.split_period_s,
        flush_period_s=args.flush_period_s,
    )
    node = None
    executor = None
    try:
        try:
            with held_stderr():
                rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
            executor = make_executor(default_executor())  # events, as the nodes
            writer.open()
            writer.custom_data.update(_copy_params(output, args.params_file))
            node = Recorder(
                writer,
                topics,
                status_path=args.status_file,
                parameter_overrides=[Parameter("use_sim_time", value=args.use_sim_time)],
            )
            executor.add_node(node)
        except BaseException as err:  # a failed start leaves nothing behind
            writer.discard()
            _restore(aside, output)
            if isinstance(err, BagError | KeyboardInterrupt):
                raise
            raise BagError(f"cannot start: {type(err).__name__}: {err}") from None
        _remove(aside)
        return _spin(node, executor, writer, args, stop)
    finally:
        if node is not None and executor is not None:
            executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()


def _spin(node: Recorder, executor: Any, writer: BagWriter, args: Any, stop: dict) -> int:
    """Record until a signal or an error; close the bag (at its last checkpoint on error)."""
    output = writer.path
    try:
        while not stop["signal"] and node.error is None:
            executor.spin_once(timeout_sec=0.05)
        # drain: what DDS delivered before the stop is still to be taken
        while node.error is None and time.monotonic() - node.last_receive_s < args.drain_idle_s:
            executor.spin_once(timeout_sec=0.02)
        if node.error is not None:
            raise node.error
        if args.status_file is not None:
            node.write_status(args.status_file)
        writer.close()
    except ExternalShutdownException:
        writer.abort()
        return 0
    except BaseException as err:
        writer.abort()
        kept = f"kept {writer.durable_count} messages in {output}"
        if writer.dropped:
            kept += f", dropped the last {writer.dropped} (not yet on disk)"
        if isinstance(err, DiskFullError):
            raise DiskFullError(f"{err}; stopped recording, {kept}") from None
        if isinstance(err, BagError):
            raise BagError(f"{err}; {kept}") from None
        raise
    print(f"recorder: {writer.message_count} messages in {output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
