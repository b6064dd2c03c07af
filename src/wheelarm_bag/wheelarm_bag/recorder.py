"""The recorder node: raw subscriptions straight into a SplitWriter.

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
holds (until no message arrived for ``drain_idle_s``), then closes the bag. Files
split every ``split_period_s`` of wall time (see writer.py) bound what SIGKILL loses.
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from wheelarm_control.files import write_text_atomic

from .errors import BagError
from .metadata import TopicSpec
from .topics import DEFAULT_TOPICS, TopicType, message_class, parse_topic
from .typestore import make_typestore, msgdef_and_hash
from .writer import DEFAULT_SPLIT_PERIOD_S, SplitWriter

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


class Recorder(Node):
    """Subscribe to ``topics`` (raw) and write every message to ``writer``.

    The writer is opened and closed by the caller; the node only writes to it and
    calls ``writer.poll()`` from a wall-clock timer so an idle split is closed in time.
    """

    def __init__(
        self,
        writer: SplitWriter,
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
        msgtypes = tuple(t.msgtype for t in topics)
        typestore = make_typestore(msgtypes)
        self._subs = []
        for topic in topics:
            cls = message_class(topic.msgtype)
            name = self.resolve_topic_name(topic.name)
            msgdef, rihs01 = msgdef_and_hash(typestore, topic.msgtype)
            index = writer.add_topic(TopicSpec(name, topic.msgtype, msgdef, rihs01))
            self._subs.append(
                self.create_subscription(
                    cls, name, functools.partial(self._on_message, index), qos, raw=True
                )
            )
        self._poll_timer = self.create_timer(
            poll_period_s, self._on_poll, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _on_message(self, index: int, data: bytes) -> None:
        if self.error is not None:
            return
        try:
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
            "files": len(self._writer.files),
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="recorder",
        description="Record wheelarm topics to a rosbag2 bag (MCAP, split every half second).",
    )
    p.add_argument("-o", "--output", type=Path, default=None, help="bag directory (must not exist)")
    p.add_argument(
        "-t",
        "--topics",
        nargs="+",
        default=None,
        metavar="TOPIC[:pkg/msg/Type]",
        help="topics to record (default: everything in docs/CONTRACTS.md)",
    )
    p.add_argument("-s", "--storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument(
        "--split-period-s",
        type=float,
        default=DEFAULT_SPLIT_PERIOD_S,
        help="wall time per file [s]; bounds what a hard kill loses (default %(default)s)",
    )
    p.add_argument(
        "--params-file",
        action="append",
        type=Path,
        default=[],
        help="parameter YAML of the run, copied to <bag>/params/ (repeatable)",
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
        type=float,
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
    dest.mkdir(exist_ok=True)
    for src in files:
        try:
            shutil.copyfile(src, dest / src.name)
        except OSError as err:
            raise BagError(f"params file {src}: {err}") from err
        custom[f"wheelarm.params.{src.name}"] = f"{PARAMS_DIR}/{src.name}"
    return custom


def main(argv: list[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM; exit 0 on a clean close, 1 on a bag error."""
    args_all = sys.argv if argv is None else ["recorder", *argv]
    ros_argv = rclpy.utilities.remove_ros_args(args_all)[1:]
    args = build_parser().parse_args(ros_argv)
    stop = {"signal": 0}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    try:
        topics = [parse_topic(t) for t in args.topics] if args.topics else list(DEFAULT_TOPICS)
        for path in args.params_file:
            if not path.is_file():
                raise BagError(f"params file {path}: not a file")
    except BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    output = args.output or default_output()

    rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = SingleThreadedExecutor()
    writer = SplitWriter(output, storage=args.storage, split_period_s=args.split_period_s)
    try:
        with writer:
            writer.custom_data.update(_copy_params(output, args.params_file))
            node = Recorder(
                writer,
                topics,
                status_path=args.status_file,
                parameter_overrides=[Parameter("use_sim_time", value=args.use_sim_time)],
            )
            executor.add_node(node)
            while not stop["signal"] and node.error is None:
                executor.spin_once(timeout_sec=0.05)
            # drain: what DDS delivered before the stop is still to be taken
            while node.error is None and time.monotonic() - node.last_receive_s < args.drain_idle_s:
                executor.spin_once(timeout_sec=0.02)
            if node.error is not None:
                raise node.error
            if args.status_file is not None:
                node.write_status(args.status_file)
        print(f"recorder: {writer.message_count} messages in {output}", file=sys.stderr)
        return 0
    except BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except ExternalShutdownException:
        return 0
    finally:
        if node is not None:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
