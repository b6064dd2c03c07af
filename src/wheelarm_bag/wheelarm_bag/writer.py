"""A rosbag2 writer that splits the bag into a new file every ``split_period_s`` (wall).

Crash safety by design. rosbags' MCAP writer keeps its current chunk (up to 1 MiB,
about 9 s of this stack's data) in memory, and its sqlite3 writer commits only on
close; both write ``metadata.yaml`` only on close. So this writer:

* writes each split with a rosbags ``Writer`` into ``<bag>/.partial/<name>_<i>/``;
* every ``split_period_s`` of wall time (checked on each write, and by ``poll()``
  which the recorder calls from a wall timer) closes that writer, moves the finished
  ``<name>_<i>.mcap`` into ``<bag>/`` and rewrites ``<bag>/metadata.yaml`` (temporary
  file + rename) listing every closed split.

A process killed at any moment therefore leaves a bag that rosbag2 tools read up to
the last closed split: it loses at most the open split (one period plus the time a
close takes). ``recover`` salvages what is on disk of the open split and rebuilds
``metadata.yaml`` from the files present.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Literal, Self

from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from .errors import BagError
from .metadata import FileInfo, TopicSpec, bag_metadata, write_metadata

PARTIAL_DIR = ".partial"
#: Wall time per file [s]: a hard kill loses at most this plus the time a close takes,
#: which keeps the loss under one second.
DEFAULT_SPLIT_PERIOD_S = 0.5
STORAGES: dict[str, tuple[StoragePlugin, str]] = {
    "mcap": (StoragePlugin.MCAP, ".mcap"),
    "sqlite3": (StoragePlugin.SQLITE3, ".db3"),
}


class _Split:
    """The open split: its rosbags writer, connections and statistics."""

    __slots__ = (
        "connections",
        "count",
        "counts",
        "end_ns",
        "index",
        "opened_s",
        "start_ns",
        "writer",
    )

    def __init__(self, index: int, writer: Writer, opened_s: float) -> None:
        self.index = index
        self.writer = writer
        self.opened_s = opened_s
        self.connections: list[Connection] = []
        self.counts: list[int] = []
        self.count = 0
        self.start_ns = 2**63 - 1
        self.end_ns = 0


class SplitWriter:
    """Write a rosbag2 bag as a sequence of closed files, one per ``split_period_s``.

    Use as a context manager: ``__exit__`` closes the bag on success and aborts it on
    an exception (the open split is then left for ``recover``; closed ones stay listed).

    Parameters
    ----------
    path : Path or str
        The bag directory; it must not exist.
    storage : {"mcap", "sqlite3"}
        Storage plugin of every split.
    split_period_s : float
        Wall time after which the open split is closed and a new one started (> 0).
    custom_data : mapping of str to str, optional
        Stored in ``metadata.yaml`` (``custom_data``), e.g. the run's parameters.
    clock : callable returning float seconds, optional
        The wall clock used for splitting (default ``time.monotonic``).
    """

    def __init__(
        self,
        path: Path | str,
        *,
        storage: str = "mcap",
        split_period_s: float = DEFAULT_SPLIT_PERIOD_S,
        custom_data: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"storage {storage!r}: expected one of {sorted(STORAGES)}")
        if not split_period_s > 0:
            raise BagError(f"split_period_s = {split_period_s}: must be > 0")
        self.storage = storage
        self.split_period_s = float(split_period_s)
        self.custom_data = dict(custom_data or {})
        self._clock = clock
        self._plugin, self._suffix = STORAGES[storage]
        self.topics: list[TopicSpec] = []
        self.counts: list[int] = []
        self.files: list[FileInfo] = []
        self._split: _Split | None = None
        self._next_index = 0
        self._open = False

    # -- lifecycle ---------------------------------------------------------------

    def open(self) -> None:
        """Create the bag directory and an empty metadata.yaml."""
        if self.path.exists():
            raise BagError(f"{self.path}: exists already, not overwriting")
        try:
            (self.path / PARTIAL_DIR).mkdir(parents=True)
        except OSError as err:
            raise BagError(f"{self.path}: cannot create bag directory: {err}") from err
        self._open = True
        self._write_metadata()

    def close(self) -> None:
        """Close the open split and write the final metadata.yaml."""
        self._check_open()
        self._close_split()
        self._open = False
        self._write_metadata()
        shutil.rmtree(self.path / PARTIAL_DIR, ignore_errors=True)

    def abort(self) -> None:
        """Stop without closing the open split (left in .partial/ for ``recover``)."""
        split, self._split = self._split, None
        if split is not None:
            split.writer.abort()
        if self._open:
            self._open = False
            self._write_metadata()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    # -- writing -----------------------------------------------------------------

    def add_topic(self, spec: TopicSpec) -> int:
        """Add a topic; return the index to pass to ``write``."""
        self._check_open()
        if any(t.topic == spec.topic for t in self.topics):
            raise BagError(f"topic {spec.topic}: added twice")
        self.topics.append(spec)
        self.counts.append(0)
        if self._split is not None:
            self._add_connection(self._split, spec)
        return len(self.topics) - 1

    def write(self, index: int, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message of topic ``index`` at ``timestamp_ns`` (receive time, ns).

        Starts a split when none is open and closes the open one first when it is older
        than ``split_period_s``.
        """
        split = self._split
        now = self._clock()
        if split is not None and now - split.opened_s >= self.split_period_s:
            self._close_split()
            split = None
        if split is None:
            split = self._start_split(now)
        split.writer.write(split.connections[index], timestamp_ns, data)
        split.counts[index] += 1
        split.count += 1
        split.start_ns = min(split.start_ns, timestamp_ns)
        split.end_ns = max(split.end_ns, timestamp_ns)

    def poll(self) -> bool:
        """Close the open split if it is due (call from a wall timer); True if one was closed."""
        split = self._split
        if split is not None and self._clock() - split.opened_s >= self.split_period_s:
            self._close_split()
            return True
        return False

    @property
    def message_count(self) -> int:
        """Messages written so far, closed and open splits together."""
        return sum(self.counts) + (self._split.count if self._split else 0)

    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        open_counts = self._split.counts if self._split else [0] * len(self.topics)
        return {
            t.topic: c + o for t, c, o in zip(self.topics, self.counts, open_counts, strict=True)
        }

    # -- internals ---------------------------------------------------------------

    def _check_open(self) -> None:
        if not self._open:
            raise BagError(f"{self.path}: bag is not open")

    def _split_name(self, index: int) -> str:
        return f"{self.path.name}_{index}"

    def _add_connection(self, split: _Split, spec: TopicSpec) -> None:
        try:
            conn = split.writer.add_connection(
                spec.topic,
                spec.msgtype,
                msgdef=spec.msgdef,
                rihs01=spec.rihs01,
                serialization_format=spec.serialization_format,
                offered_qos_profiles=list(spec.qos),
            )
        except WriterError as err:
            raise BagError(f"{self.path}: topic {spec.topic}: {err}") from err
        split.connections.append(conn)
        split.counts.append(0)

    def _start_split(self, now: float) -> _Split:
        self._check_open()
        index = self._next_index
        self._next_index += 1
        writer = Writer(
            self.path / PARTIAL_DIR / self._split_name(index),
            version=9,
            storage_plugin=self._plugin,
        )
        try:
            writer.open()
        except WriterError as err:
            raise BagError(f"{self.path}: cannot open split {index}: {err}") from err
        split = _Split(index, writer, now)
        for spec in self.topics:
            self._add_connection(split, spec)
        self._split = split
        return split

    def _close_split(self) -> None:
        split, self._split = self._split, None
        if split is None:
            return
        name = self._split_name(split.index)
        tmp_dir = self.path / PARTIAL_DIR / name
        try:
            split.writer.close()
        except (WriterError, OSError) as err:
            raise BagError(f"{self.path}: cannot close split {name}: {err}") from err
        final = self.path / f"{name}{self._suffix}"
        (tmp_dir / final.name).replace(final)
        shutil.rmtree(tmp_dir, ignore_errors=True)
        self.files.append(
            FileInfo(final.name, split.start_ns, split.end_ns - split.start_ns, split.count)
        )
        for i, count in enumerate(split.counts):
            self.counts[i] += count
        self._write_metadata()

    def _write_metadata(self) -> None:
        meta = bag_metadata(
            self.storage,
            self.files,
            list(zip(self.topics, self.counts, strict=True)),
            self.custom_data,
        )
        write_metadata(self.path, meta)
