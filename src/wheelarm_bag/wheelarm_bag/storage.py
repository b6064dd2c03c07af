"""rosbags' storage writers, adapted for a recorder that must survive a hard kill.

This module is the one place that knows rosbags' storage internals (rosbags 0.11.9,
pinned in requirements/constraints.txt; ``test_bag_writer`` breaks if they change).
Three changes to ``rosbags.rosbag2.storage_mcap.McapWriter`` and ``Sqlite3Writer``:

* **The file is in place while it is written.** rosbags writes ``<dir>/<dir>.mcap``
  inside the directory it is given; the writer here is given
  ``<bag>/.partial/<name>/`` and the storage file goes to ``<bag>/<name>.mcap`` (or
  ``.db3``) at once, so a file that is never closed is still where tools look for it.
* **Checkpoints.** ``checkpoint()`` makes everything written so far durable against a
  SIGKILL without closing the file: MCAP closes its pending chunk (rosbags otherwise
  keeps up to 1 MiB in memory) and flushes it to the OS; sqlite3 commits (rosbags
  otherwise commits only on close). ``finish_at_checkpoint()`` closes the file as it
  was at the last checkpoint (for a full disk: what did not fit is cut off, the rest
  gets its summary and footer).
* **CRCs.** rosbags writes 0 ("not computed") in every MCAP CRC, so a flipped bit
  passed unnoticed. Each chunk gets its ``uncompressed_crc`` as it is written, and a
  closed file its data-section and summary CRCs (:mod:`wheelarm_bag.integrity`).
* **MCAP channel metadata as rosbag2 writes it:** ``offered_qos_profiles`` and
  ``topic_type_hash`` (rosbags writes only the first). Schemas and channels are written
  as top-level records (allowed by the MCAP spec) rather than into the pending chunk,
  so a channel can be added whenever its topic's publishers are known.
"""

from __future__ import annotations

import sqlite3
import struct
import zlib
from collections import defaultdict
from contextlib import suppress
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import cast

from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinitionFormat
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import (
    Channel,
    McapWriter,
    PendingChunk,
    Schema,
    write_channel,
    write_schema,
    write_string,
)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from .integrity import CHUNK_CRC_OFFSET, seal_crcs

__all__ = ["McapStorage", "RosbagWriter", "Sqlite3Storage", "storage_file_of"]


def storage_file_of(writer_dir: Path, suffix: str) -> Path:
    """Where the storage file of a writer directory ``<bag>/.partial/<name>`` goes."""
    return writer_dir.parent.parent / f"{writer_dir.name}{suffix}"


@dataclass(frozen=True)
class _Checkpoint:
    """The MCAP writer's state when the file on disk last ended at a record boundary."""

    offset: int
    chunks: int
    channel_stats: dict[int, int]
    start_ns: int
    end_ns: int


def _new_chunk() -> PendingChunk:
    return PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


class McapStorage(McapWriter):
    """rosbags' MCAP writer with the file in place, checkpoints and rosbag2 channel metadata."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        final = storage_file_of(path, ".mcap")
        if final.exists():
            raise WriterError(f"{final} exists already, not overwriting.")
        super().__init__(path, compression)  # opens <path>/<name>.mcap, header buffered
        self.path.rename(final)  # the open file handle follows the inode
        self.path = final
        self.bio.flush()
        self._checkpoint = self._state()

    def _state(self) -> _Checkpoint:
        return _Checkpoint(
            self.bio.tell(),
            len(self.chunks),
            dict(self.channel_stats),
            self.message_start_time,
            self.message_end_time,
        )

    def add_msgtype(self, connection: Connection) -> None:
        """Add a schema (a top-level record, before any message that uses it)."""
        fmt = "ros2msg" if connection.msgdef.format == MessageDefinitionFormat.MSG else "ros2idl"
        self.schemas.append(
            Schema(len(self.schemas) + 1, connection.msgtype, fmt, connection.msgdef.data)
        )
        write_schema(self.bio, self.schemas[-1])

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Add a channel with rosbag2's metadata keys (a top-level record)."""
        metadata = BytesIO()
        write_string(metadata, "offered_qos_profiles")
        write_string(metadata, offered_qos_profiles)
        write_string(metadata, "topic_type_hash")
        write_string(metadata, connection.digest)
        ext = cast("ConnectionExtRosbag2", connection.ext)
        self.channels.append(
            Channel(
                connection.id,
                connection.msgtype,
                connection.topic,
                ext.serialization_format,
                metadata.getvalue(),
            )
        )
        self.channel_stats[connection.id] = 0
        write_channel(self.bio, self.channels[-1], self.schemas)

    def close_chunk(self) -> None:
        """Write the pending chunk (rosbags), then put its CRC in place of rosbags' 0."""
        crc = zlib.crc32(self.chunk.bio.getvalue())
        start = self.bio.tell()
        super().close_chunk()
        end = self.bio.tell()
        self.bio.seek(start + CHUNK_CRC_OFFSET)
        self.bio.write(struct.pack("<I", crc))
        self.bio.seek(end)

    def close(self, version: int, metadata: str) -> None:
        """Write the summary and footer (rosbags), then the data-section and summary CRCs."""
        super().close(version, metadata)
        try:
            seal_crcs(self.path)
        except ValueError as err:  # rosbags laid the file out otherwise: a bug here
            raise WriterError(str(err)) from None

    def checkpoint(self) -> None:
        """Write the pending chunk and flush: what was written so far survives a SIGKILL."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()
        self._checkpoint = self._state()

    @property
    def checkpoint_offset(self) -> int:
        """File size at the last checkpoint (everything before it is complete records)."""
        return self._checkpoint.offset

    def finish_at_checkpoint(self, version: int, metadata: str) -> None:
        """Close the file as it was at the last checkpoint: cut the rest, add the summary.

        For a write that failed (a full disk): the file handle may hold unwritten bytes
        and the file a partial record; both are dropped. If the summary does not fit
        either, the file is cut back to the checkpoint again (``recover`` salvages it)
        and the error is raised.
        """
        cp = self._checkpoint
        with suppress(OSError):
            self.bio.close()  # flushing may fail again; the OS file is closed regardless
        self.bio = self.path.open("r+b")
        self.bio.truncate(cp.offset)
        self.bio.seek(cp.offset)
        del self.chunks[cp.chunks :]
        self.channel_stats = {cid: cp.channel_stats.get(cid, 0) for cid in self.channel_stats}
        self.message_start_time, self.message_end_time = cp.start_ns, cp.end_ns
        self.chunk = _new_chunk()
        try:
            self.close(version, metadata)
        except OSError:
            with suppress(OSError):
                self.bio.close()
            with suppress(OSError), self.path.open("r+b") as fh:
                fh.truncate(cp.offset)
            raise


class Sqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 writer with the file in place and checkpoints (commits)."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        if compression == CompressionMode.STORAGE:
            raise WriterError("SQLITE3 writer does not support storage-side compression.")
        self.path = storage_file_of(path, ".db3")
        if self.path.exists():
            raise WriterError(f"{self.path} exists already, not overwriting.")
        self.conn = sqlite3.connect(f"file:{self.path}", uri=True)
        self.conn.executescript(self.SQLITE_SCHEMA)  # autocommitted
        self.cursor = self.conn.cursor()

    def checkpoint(self) -> None:
        """Commit: the messages written so far survive a SIGKILL."""
        self.conn.commit()

    @property
    def checkpoint_offset(self) -> int:
        """Not meaningful for sqlite3 (the database keeps itself consistent)."""
        return 0

    def finish_at_checkpoint(self, version: int, metadata: str) -> None:
        """Roll back what was not committed and close the database properly."""
        try:
            self.conn.rollback()
            self.close(version, metadata)
        except sqlite3.Error:
            with suppress(sqlite3.Error):
                self.conn.close()
            raise


class RosbagWriter(Writer):
    """rosbags' rosbag2 ``Writer`` on the storages above."""

    STORAGE_PLUGINS = {  # noqa: RUF012 (rosbags' own class attribute, overridden)
        StoragePlugin.MCAP: McapStorage,
        StoragePlugin.SQLITE3: Sqlite3Storage,
    }
