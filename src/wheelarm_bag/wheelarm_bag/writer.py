"""A rosbag2 writer that keeps one storage file per run and survives a hard kill.

**One file per run** (the default): ``<bag>/<name>_0.mcap`` is the whole run, so tools
that open a single file (Foxglove, PlotJuggler, ``mcap`` readers) get all of it.
Splitting into a new file every ``split_period_s`` of wall time stays an option.

**Crash safety without closing the file.** rosbags' MCAP writer keeps its current
chunk (up to 1 MiB, about 9 s of this stack's data) in memory and its sqlite3 writer
commits only on close; both write ``metadata.yaml`` only on close. So every
``flush_period_s`` of wall time (checked on each write, and by ``poll()``, which the
recorder calls from a wall timer) this writer makes a *checkpoint*
(``storage.McapStorage.checkpoint``): the pending chunk is written as a complete MCAP
chunk and flushed to the OS (sqlite3: a commit), and ``metadata.yaml`` is rewritten
(temporary file + rename) listing every file with what it held at that checkpoint.
A SIGKILL at any moment thus loses at most the messages since the last checkpoint
(one period plus the time a flush takes); the open file lacks only its summary and
footer, which ``recover`` rebuilds from the complete chunks.

**A full disk** (``DiskFullError``): the writer stops, cuts the open file back to its
last checkpoint and closes it there (summary and footer written into the space of a
small reserve file it keeps in ``<bag>/.partial/`` for this), so every message up to
that checkpoint stays in a bag any reader opens. The open file's checkpoint and the
reserve are :mod:`wheelarm_bag.checkpoint`.

Layout while recording: the storage files in ``<bag>/``, rosbags' per-file working
directories (and the reserve) in ``<bag>/.partial/``, removed by ``close``.
"""

from __future__ import annotations

import math
import shutil
import sqlite3
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from types import TracebackType
from typing import Literal, Self

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, WriterError

from .checkpoint import RESERVE_NAME, DiskReserve, OpenFile, file_info, is_disk_full
from .errors import BagError, DiskFullError
from .metadata import (
    CHECKPOINT_MESSAGES_KEY,
    DROPPED_KEY,
    FLUSH_PERIOD_KEY,
    VERSION,
    FileInfo,
    TopicSpec,
    bag_metadata,
    write_metadata,
)
from .storage import RosbagWriter

PARTIAL_DIR = ".partial"
#: Wall time between checkpoints [s]: a hard kill loses at most this plus a flush.
DEFAULT_FLUSH_PERIOD_S = 0.5
#: Disk space held back for closing the bag when the disk fills up [bytes].
DEFAULT_RESERVE_BYTES = 256 * 1024
STORAGES: dict[str, tuple[StoragePlugin, str]] = {
    "mcap": (StoragePlugin.MCAP, ".mcap"),
    "sqlite3": (StoragePlugin.SQLITE3, ".db3"),
}


class BagWriter:
    """Write a rosbag2 bag: one storage file (or one per ``split_period_s``), checkpointed.

    Use as a context manager: ``__exit__`` closes the bag on success; on an exception it
    calls ``abort()`` (a normal close if the storage is healthy, else the open file is
    closed at its last checkpoint).

    Parameters
    ----------
    path : Path or str
        The bag directory; it must not exist.
    storage : {"mcap", "sqlite3"}
        Storage plugin of every file.
    split_period_s : float, optional
        Start a new file when the open one's first message is this old (wall time,
        > 0; a file without messages is never closed for its age); None (the default)
        keeps one file for the whole run.
    flush_period_s : float
        Wall time between checkpoints (> 0): what a hard kill can lose.
    custom_data : mapping of str to str, optional
        Stored in ``metadata.yaml`` (``custom_data``), e.g. the run's parameters; the
        writer adds its own ``wheelarm.*`` keys (``FLUSH_PERIOD_KEY`` and the others).
    clock : callable returning float seconds, optional
        The wall clock for splitting and checkpoints (default ``time.monotonic``).
    reserve_bytes : int
        Disk space held back (a file in ``.partial/``) to close the bag on a full disk.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        storage: str = "mcap",
        split_period_s: float | None = None,
        flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
        custom_data: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
        reserve_bytes: int = DEFAULT_RESERVE_BYTES,
    ) -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"storage {storage!r}: expected one of {sorted(STORAGES)}")
        if split_period_s is not None and not split_period_s > 0:
            raise BagError(f"split_period_s = {split_period_s}: must be > 0 (or None: one file)")
        if not 0 < flush_period_s < math.inf:
            raise BagError(f"flush_period_s = {flush_period_s}: must be finite and > 0")
        self.storage = storage
        self.split_period_s = None if split_period_s is None else float(split_period_s)
        self.flush_period_s = float(flush_period_s)
        self.custom_data = dict(custom_data or {})
        self._clock = clock
        self._plugin, self._suffix = STORAGES[storage]
        self._reserve = DiskReserve(self.path / PARTIAL_DIR / RESERVE_NAME, reserve_bytes)
        self.topics: list[TopicSpec] = []
        self.counts: list[int] = []  # per topic, in closed files
        self.files: list[FileInfo] = []  # closed files
        self._file: OpenFile | None = None
        self._left_open: OpenFile | None = None  # could not be closed even at its checkpoint
        self._next_index = 0
        self._open = False
        self._created = False
        self._broken = False
        self._meta_dirty = False
        self.dropped = 0  # messages written to the writer but not kept (after abort)

    # -- lifecycle ---------------------------------------------------------------

    def open(self) -> None:
        """Create the bag directory, the first storage file and metadata.yaml."""
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f"{self.path}: exists already, not overwriting")
        try:
            (self.path / PARTIAL_DIR).mkdir(parents=True)
        except OSError as err:
            raise BagError(
                f"{self.path}: cannot create the bag directory: {_reason(err)}"
            ) from None
        self._created = True
        self._open = True
        self.custom_data[FLUSH_PERIOD_KEY] = repr(self.flush_period_s)
        self._ensure_reserve()
        self._start_file(self._clock())
        self._write_metadata()

    def close(self) -> None:
        """Close the open file and write the final metadata.yaml."""
        self._check_open()
        if self._broken:
            raise BagError(f"{self.path}: the writer failed earlier; abort() keeps what is safe")
        self._reserve.release()  # its space is for this close
        self._close_file()
        self._open = False
        self._write_metadata()
        shutil.rmtree(self.path / PARTIAL_DIR, ignore_errors=True)

    def abort(self) -> None:
        """Stop after an error, keeping what is safe; never raises.

        A healthy writer is closed normally (every message kept). After a storage error
        (e.g. a full disk) the open file is closed at its last checkpoint: what came
        after it is dropped (counted in ``dropped``), everything before stays readable.
        If even that fails, the file is left as a crash would leave it, for ``recover``.
        """
        if not self._open:
            return
        total = self.message_count
        if not self._broken:
            with suppress(BagError):
                self.close()
                return
        self._reserve.release()
        f, self._file = self._file, None
        if f is not None:
            self._finish_at_checkpoint(f)
        self._open = False
        self.dropped = total - self.durable_count
        if self.dropped:  # so recover can say what the recorder lost
            self.custom_data[DROPPED_KEY] = str(self.dropped)
        with suppress(BagError):
            self._write_metadata()
        if self._left_open is None:
            shutil.rmtree(self.path / PARTIAL_DIR, ignore_errors=True)

    def discard(self) -> None:
        """Remove the bag directory this writer created (a start-up that failed)."""
        f, self._file = self._file, None
        if f is not None:
            with suppress(Exception):
                f.writer.abort()
        self._open = False
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)
            self._created = False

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
        """Add a topic; return the index to pass to ``write``.

        Its channel in the storage file is made at its first message (or at close), so
        ``set_qos`` before that reaches the file too.
        """
        self._check_open()
        if any(t.topic == spec.topic for t in self.topics):
            raise BagError(f"topic {spec.topic}: added twice")
        self.topics.append(spec)
        self.counts.append(0)
        if self._file is not None:
            self._file.add_topic()
        self._meta_dirty = True
        return len(self.topics) - 1

    def set_qos(self, index: int, qos: Sequence[Qos]) -> bool:
        """Set the offered QoS profiles of topic ``index`` (its publishers' QoS).

        Only while no message of the topic is stored yet; after that the QoS stays what
        its channels were made with, and False is returned. rosbags' Reader reads a
        file's messages of a topic only if the file's channel has the QoS that
        ``metadata.yaml`` lists for the topic; a later change would hide them.
        """
        qos = tuple(qos)
        if self.topics[index].qos == qos:
            return True
        if self._stored(index):
            return False
        self.topics[index] = self.topics[index]._replace(qos=qos)
        self._meta_dirty = True
        return True

    def has_channel(self, index: int) -> bool:
        """True when topic ``index`` has its channel in the open file."""
        return self._file is not None and self._file.connections[index] is not None

    def write(self, index: int, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message of topic ``index`` at ``timestamp_ns`` (receive time, ns).

        Raises
        ------
        DiskFullError
            No space left; call ``abort()`` (the context manager does).
        BagError
            Any other storage error.
        """
        if self._broken:
            raise BagError(f"{self.path}: the writer failed earlier")
        f = self._file
        now = self._clock()
        if f is not None and not f.count:
            f.opened_s = now  # a file's split period runs from its first message
        if f is not None and self.split_period_s and now - f.opened_s >= self.split_period_s:
            self._close_file()
            f = None
        if f is None:
            f = self._start_file(now)
        conn = f.connections[index]
        if conn is None:
            conn = self._connect(f, index)
        try:
            f.writer.write(conn, timestamp_ns, data)
        except (OSError, sqlite3.Error, WriterError) as err:
            raise self._failed("writing a message", err) from None
        f.counts[index] += 1
        f.count += 1
        if timestamp_ns < f.start_ns:
            f.start_ns = timestamp_ns
        if timestamp_ns > f.end_ns:
            f.end_ns = timestamp_ns
        if now - f.cp_wall_s >= self.flush_period_s:
            self._checkpoint(f, now)

    def poll(self) -> bool:
        """Close a split that is due, or make a checkpoint that is due (call from a wall
        timer, so an idle recorder is durable too); True if anything was done."""
        f = self._file
        if f is None or self._broken or not self._open:
            return False
        now = self._clock()
        if self.split_period_s and f.count and now - f.opened_s >= self.split_period_s:
            self._close_file()
            return True
        if now - f.cp_wall_s >= self.flush_period_s:
            return self._checkpoint(f, now)
        return False

    def checkpoint(self) -> None:
        """Make a checkpoint now."""
        if self._file is not None and not self._broken:
            self._checkpoint(self._file, self._clock(), force=True)

    @property
    def message_count(self) -> int:
        """Messages written so far (all files, including the unflushed part)."""
        return sum(self.counts) + sum(f.count for f in self._unclosed())

    @property
    def durable_count(self) -> int:
        """Messages safe on disk: closed files and the open file's last checkpoint."""
        return sum(self.counts) + sum(f.cp_count for f in self._unclosed())

    @property
    def file_names(self) -> list[str]:
        """Every storage file of the bag, closed and open, in order."""
        return [f.name for f in self._metadata_files()]

    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        open_counts = self._file.counts if self._file else [0] * len(self.topics)
        return {
            t.topic: c + o for t, c, o in zip(self.topics, self.counts, open_counts, strict=True)
        }

    # -- internals ---------------------------------------------------------------

    def _stored(self, index: int) -> bool:
        """True when some message of topic ``index`` is in a file (closed or open)."""
        return bool(self.counts[index] or any(f.counts[index] for f in self._unclosed()))

    def _unclosed(self) -> list[OpenFile]:
        return [f for f in (self._file, self._left_open) if f is not None]

    def _check_open(self) -> None:
        if not self._open:
            raise BagError(f"{self.path}: bag is not open")

    def _failed(self, what: str, err: BaseException) -> BagError:
        """Mark the writer broken; the error to raise for ``err`` while doing ``what``."""
        self._broken = True
        if is_disk_full(err):
            return DiskFullError(f"{self.path}: disk full while {what}")
        return BagError(f"{self.path}: {what}: {_reason(err)}")

    @contextmanager
    def _guard(self, what: str) -> Iterator[None]:
        try:
            yield
        except (OSError, sqlite3.Error, WriterError) as err:
            raise self._failed(what, err) from None

    def _file_name(self, index: int) -> str:
        return f"{self.path.name}_{index}"

    def _connect(self, f: OpenFile, index: int) -> Connection:
        spec = self.topics[index]
        with self._guard(f"adding topic {spec.topic}"):
            conn = f.writer.add_connection(
                spec.topic,
                spec.msgtype,
                msgdef=spec.msgdef,
                rihs01=spec.rihs01,
                serialization_format=spec.serialization_format,
                offered_qos_profiles=list(spec.qos),
            )
        f.connections[index] = conn
        return conn

    def _start_file(self, now: float) -> OpenFile:
        self._check_open()
        name = self._file_name(self._next_index)
        self._next_index += 1
        writer = RosbagWriter(
            self.path / PARTIAL_DIR / name, version=VERSION, storage_plugin=self._plugin
        )
        with self._guard(f"creating {name}{self._suffix}"):
            writer.open()
        f = OpenFile(f"{name}{self._suffix}", writer, now, len(self.topics))
        self._file = f
        self._meta_dirty = True
        return f

    def _checkpoint(self, f: OpenFile, now: float, *, force: bool = False) -> bool:
        f.cp_wall_s = now
        if f.count == f.cp_count and not self._meta_dirty and not force:
            return False
        with self._guard(f"flushing {f.name}"):
            f.storage.checkpoint()
        taken = f.count - f.cp_count
        if taken > int(self.custom_data.get(CHECKPOINT_MESSAGES_KEY, "0")):
            self.custom_data[CHECKPOINT_MESSAGES_KEY] = str(taken)
        f.mark_checkpoint(now)
        self._ensure_reserve()
        self._write_metadata()
        return True

    def _close_file(self) -> None:
        f = self._file
        if f is None:
            return
        for index, conn in enumerate(f.connections):  # every topic has its channel
            if conn is None:
                self._connect(f, index)
        with self._guard(f"closing {f.name}"):
            f.writer.close()
        self._file = None
        shutil.rmtree(f.writer.path, ignore_errors=True)
        self._file_closed(f, f.count, f.counts, f.start_ns, f.end_ns)

    def _file_closed(
        self, f: OpenFile, count: int, counts: Sequence[int], start_ns: int, end_ns: int
    ) -> None:
        self.files.append(file_info(f.name, count, start_ns, end_ns))
        for i, n in enumerate(counts):
            self.counts[i] += n
        self._meta_dirty = True
        self._write_metadata()

    def _finish_at_checkpoint(self, f: OpenFile) -> None:
        """Close ``f`` as its last checkpoint left it (after a storage error)."""
        storage = f.storage
        if storage is None:
            return
        record = f.checkpoint_metadata(self.storage, self.topics, self.custom_data)
        try:
            storage.finish_at_checkpoint(VERSION, record)
        except (OSError, sqlite3.Error, WriterError):
            self._left_open = f  # listed at its checkpoint; recover salvages it
            return
        finally:
            f.writer.storage = None
        shutil.rmtree(f.writer.path, ignore_errors=True)
        self._file_closed(f, f.cp_count, f.cp_counts, f.cp_start_ns, f.cp_end_ns)

    def _metadata_files(self) -> list[FileInfo]:
        """Closed files, then the unclosed one as its last checkpoint left it."""
        return [*self.files, *(f.checkpoint_info() for f in self._unclosed())]

    def _write_metadata(self) -> None:
        counts = list(self.counts)
        for f in self._unclosed():
            counts = [c + n for c, n in zip(counts, f.cp_counts, strict=True)]
        meta = bag_metadata(
            self.storage,
            self._metadata_files(),
            list(zip(self.topics, counts, strict=True)),
            self.custom_data,
        )
        with self._guard("writing metadata.yaml"):
            write_metadata(self.path, meta)
        self._meta_dirty = False

    def _ensure_reserve(self) -> None:
        """Grow the disk reserve to what closing the open file needs."""
        storage = self._file.storage if self._file is not None else None
        with self._guard("reserving disk space"):
            self._reserve.ensure(storage)


def _reason(err: BaseException) -> str:
    """A short reason: the strerror of an OSError (without the path), else the message."""
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    return str(err) or type(err).__name__


#: The old name (the writer used to split every half second by default).
SplitWriter = BagWriter
