"""What lets a bag outlive its recorder: the open file's checkpoint, the disk reserve.

:class:`OpenFile` is the storage file a ``writer.BagWriter`` is writing: its rosbags
writer, its connections, its counts, and the same numbers as they were at its last
*checkpoint* (``storage.McapStorage.checkpoint``: the pending chunk written as a complete
MCAP chunk and flushed; sqlite3: a commit). ``metadata.yaml`` lists the open file as its
last checkpoint left it, so that is what a SIGKILL or a full disk leaves readable.

:class:`DiskReserve` is the space held back for a full disk (:func:`is_disk_full`): a
file in ``<bag>/.partial/``, as large as closing the open file needs (its MCAP summary
and ``metadata.yaml``), removed just before that close so the close fits.
"""

from __future__ import annotations

import errno
import os
import sqlite3
from collections.abc import Mapping, Sequence
from contextlib import suppress
from pathlib import Path

from rosbags.interfaces import Connection

from .metadata import FileInfo, TopicSpec, bag_metadata, dump_yaml
from .storage import McapStorage, RosbagWriter, Sqlite3Storage

__all__ = ["RESERVE_NAME", "DiskReserve", "OpenFile", "file_info", "is_disk_full"]

RESERVE_NAME = "disk-reserve"
_NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


def is_disk_full(err: BaseException) -> bool:
    """True for the errors a full file system gives (ENOSPC, EDQUOT, SQLITE_FULL)."""
    if isinstance(err, OSError):
        return err.errno in _NO_SPACE
    if isinstance(err, sqlite3.Error):
        return getattr(err, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL
    return False


def file_info(name: str, count: int, start_ns: int, end_ns: int) -> FileInfo:
    """A storage file's entry in metadata.yaml: ``count`` messages from start to end (ns)."""
    if not count:
        return FileInfo(name, 0, 0, 0)
    return FileInfo(name, start_ns, end_ns - start_ns, count)


class OpenFile:
    """The open storage file: its rosbags writer, connections, counts and checkpoint."""

    __slots__ = (
        "connections",
        "count",
        "counts",
        "cp_count",
        "cp_counts",
        "cp_end_ns",
        "cp_start_ns",
        "cp_wall_s",
        "end_ns",
        "name",
        "opened_s",
        "start_ns",
        "writer",
    )

    def __init__(self, name: str, writer: RosbagWriter, opened_s: float, ntopics: int) -> None:
        self.name = name
        self.writer = writer
        self.opened_s = opened_s
        self.connections: list[Connection | None] = [None] * ntopics
        self.counts = [0] * ntopics
        self.count = 0
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self.cp_wall_s = opened_s
        self.cp_count = 0
        self.cp_counts = [0] * ntopics
        self.cp_start_ns = 2**63 - 1
        self.cp_end_ns = 0

    @property
    def storage(self) -> McapStorage | Sqlite3Storage:
        return self.writer.storage  # type: ignore[return-value]

    def add_topic(self) -> None:
        """Room for one more topic (no channel yet, no messages)."""
        self.connections.append(None)
        self.counts.append(0)
        self.cp_counts.append(0)

    def mark_checkpoint(self, now: float) -> None:
        self.cp_wall_s = now
        self.cp_count = self.count
        self.cp_counts = list(self.counts)
        self.cp_start_ns, self.cp_end_ns = self.start_ns, self.end_ns

    def checkpoint_info(self) -> FileInfo:
        """The file as the last checkpoint left it on disk."""
        return file_info(self.name, self.cp_count, self.cp_start_ns, self.cp_end_ns)

    def checkpoint_metadata(
        self, storage_id: str, topics: Sequence[TopicSpec], custom_data: Mapping[str, str]
    ) -> str:
        """The rosbag2 metadata (YAML) of this file alone, as its last checkpoint left it."""
        meta = bag_metadata(
            storage_id,
            [self.checkpoint_info()],
            list(zip(topics, self.cp_counts, strict=True)),
            custom_data,
        )["rosbag2_bagfile_information"]
        return dump_yaml(meta).strip()


class DiskReserve:
    """Disk space held back, in the file ``path``, to close the bag on a full disk.

    Parameters
    ----------
    path : Path
        The reserve file (``<bag>/.partial/disk-reserve``).
    base_bytes : int
        Held back in any case; what the open MCAP file's summary needs comes on top.
    """

    __slots__ = ("base_bytes", "path", "size")

    def __init__(self, path: Path, base_bytes: int) -> None:
        self.path = path
        self.base_bytes = int(base_bytes)
        self.size = 0

    def needed(self, storage: McapStorage | Sqlite3Storage | None) -> int:
        """Space a close needs: summary (schemas, channels, chunk index) and metadata."""
        need = self.base_bytes
        if isinstance(storage, McapStorage):
            need += 2 * sum(len(s.data) + 64 for s in storage.schemas)
            need += 2 * sum(len(c.metadata) + 64 for c in storage.channels)
            need += 200 * len(storage.chunks)
        return need

    def ensure(self, storage: McapStorage | Sqlite3Storage | None) -> None:
        """Grow the reserve to what closing ``storage`` needs (doubling); OSError if not."""
        need = self.needed(storage)
        if need <= self.size:
            return
        size = 2 * need if self.size else need
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            os.posix_fallocate(fd, 0, size)
        finally:
            os.close(fd)
        self.size = size

    def release(self) -> None:
        """Remove the reserve: its space is for the close that follows."""
        with suppress(OSError):
            self.path.unlink()
        self.size = 0
