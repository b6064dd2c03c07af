"""MCAP integrity: the CRCs of the MCAP spec, written into each closed file and checked.

The MCAP spec (https://mcap.dev/spec) gives a file three CRC-32 checksums (zlib's
``crc32``, the spec's own algorithm):

* each **Chunk** record: ``uncompressed_crc``, over its (uncompressed) records;
* the **Data End** record: ``data_section_crc``, over every byte from the start of the
  file to the Data End record (header, schemas, channels, chunks, message indexes,
  metadata);
* the **Footer**: ``summary_crc``, over the summary section and the footer's fields
  before the CRC.

rosbags 0.11.9's MCAP writer writes 0 in all three ("not computed"), so a flipped bit went
unnoticed. :func:`seal_crcs` puts the data-section and summary CRCs into a file rosbags
has just closed (``storage.McapStorage`` puts each chunk's CRC in place as it writes the
chunk). :func:`iter_checked` reads a file record by record with the ``mcap`` package's
``StreamReader`` (chunks emitted whole, so a bad one is skipped and reading goes on),
checks every CRC and lists each :class:`Damage`: the damaged chunk with its time range,
its topics and its message count (from the message index that follows it).
:func:`check_mcap` and :func:`check_bag` are the readers' check; ``recover`` uses
:func:`iter_checked` to keep every intact chunk.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, NamedTuple

from mcap.exceptions import McapError
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Message,
    MessageIndex,
    Schema,
)
from mcap.stream_reader import (
    CRCValidationError,
    StreamReader,
    breakup_chunk,
    get_chunk_data_stream,
)

__all__ = [
    "CHUNK_CRC_OFFSET",
    "Damage",
    "check_bag",
    "check_mcap",
    "damage_summary",
    "iter_checked",
    "seal_crcs",
]

_MAGIC = b"\x89MCAP\x30\r\n"
#: Byte offset of ``uncompressed_crc`` in a Chunk record: opcode, length, start, end, size.
CHUNK_CRC_OFFSET = 1 + 8 + 8 + 8 + 8
_DATA_END_SIZE = 1 + 8 + 4  # opcode, length, data_section_crc
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_OP_DATA_END, _OP_FOOTER = 0x0F, 0x02
#: What a damaged file makes the ``mcap`` reader (or a decompressor) raise.
_READ_ERRORS = (McapError, EOFError, ValueError, OSError, KeyError, IndexError, struct.error)
_NS = 1e-9


class Damage(NamedTuple):
    """One damaged region of an MCAP file.

    ``region``: ``chunk`` (its CRC does not match: its messages are lost), ``data
    section`` (the CRC over the records outside the chunks does not match: a schema,
    channel, message index or chunk header is damaged), ``summary`` (the summary's CRC
    does not match), ``structure`` (the records cannot be read on from ``offset``).
    ``start_ns``/``end_ns``: the time range of the messages it held (0, 0: unknown; a
    ``structure`` damage: the last message read before it, 0);
    ``messages``: how many (None: unknown).
    """

    file: str
    region: str
    offset: int
    start_ns: int
    end_ns: int
    topics: tuple[str, ...]
    messages: int | None
    detail: str

    def describe(self, origin_ns: int, *, with_file: bool = True) -> str:
        """One phrase: where, what, which messages (times in s from ``origin_ns``)."""
        text = f"{self.file}: " if with_file else ""
        text += f"damaged {self.region} at byte {self.offset}"
        a, b = (self.start_ns - origin_ns) * _NS, (self.end_ns - origin_ns) * _NS
        if self.end_ns:
            text += f", {a:.2f}-{b:.2f} s"
        elif self.start_ns:
            text += f", after {a:.2f} s"
        if self.messages is not None:
            text += f", {self.messages} messages"
        if self.topics:
            text += f" of {', '.join(self.topics)}"
        return f"{text} ({self.detail})"


def _crc_of(fd: int, start: int, stop: int) -> int:
    crc, pos = 0, start
    while pos < stop:
        block = os.pread(fd, min(1 << 20, stop - pos), pos)
        if not block:
            break
        crc = zlib.crc32(block, crc)
        pos += len(block)
    return crc


def _footer_at(fd: int, size: int) -> tuple[int, int, int] | None:
    """(footer offset, summary_start, summary_crc) of a closed file, else None."""
    at = size - len(_MAGIC) - _FOOTER_SIZE
    if at < len(_MAGIC) or os.pread(fd, len(_MAGIC), size - len(_MAGIC)) != _MAGIC:
        return None
    op, length, summary_start, _, crc = struct.unpack("<BQQQI", os.pread(fd, _FOOTER_SIZE, at))
    if op != _OP_FOOTER or length != _FOOTER_SIZE - 9:
        return None
    return at, summary_start, crc


def seal_crcs(path: Path) -> None:
    """Write the data-section and summary CRCs into the closed MCAP file ``path``.

    rosbags' writer ends the data section with a Data End record and starts the summary
    right after it (``summary_start``), so the Data End record is the 13 bytes before it.

    Raises
    ------
    OSError
        The file cannot be rewritten in place; ValueError: it is not laid out as above.
    """
    fd = os.open(path, os.O_RDWR)
    try:
        size = os.fstat(fd).st_size
        footer = _footer_at(fd, size)
        if footer is None or footer[1] < len(_MAGIC) + _DATA_END_SIZE:
            raise ValueError(f"{path}: no MCAP footer with a summary to seal")
        at, summary_start, _ = footer
        data_end = summary_start - _DATA_END_SIZE
        op, length = struct.unpack("<BQ", os.pread(fd, 9, data_end))
        if op != _OP_DATA_END or length != 4:
            raise ValueError(f"{path}: no Data End record before the summary")
        os.pwrite(fd, struct.pack("<I", _crc_of(fd, 0, data_end)), data_end + 9)
        crc_at = at + _FOOTER_SIZE - 4
        os.pwrite(fd, struct.pack("<I", _crc_of(fd, summary_start, crc_at)), crc_at)
    finally:
        os.close(fd)


class _CrcStream:
    """A file read forwards, with the CRC of every byte read so far at each read."""

    def __init__(self, f: IO[bytes]) -> None:
        self._f = f
        self.pos = 0
        self.crc = 0
        self._marks: list[tuple[int, int]] = [(0, 0)]  # (pos, crc) at recent read starts

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        self.crc = zlib.crc32(data, self.crc)
        self.pos += len(data)
        self._marks = [*self._marks[-7:], (self.pos, self.crc)]
        return data

    def crc_at(self, pos: int) -> int | None:
        """The CRC of the bytes before ``pos`` (a recent read boundary), else None."""
        return next((c for p, c in self._marks if p == pos), None)


class _Pending:
    """A chunk whose message indexes are still being read."""

    def __init__(self, chunk: Chunk, offset: int, damaged: str) -> None:
        self.chunk, self.offset, self.damaged = chunk, offset, damaged
        self.channels: set[int] = set()
        self.times: list[int] = []


def _chunk_damage(name: str, p: _Pending, topics: dict[int, str], records: int | None) -> Damage:
    start, end = p.chunk.message_start_time, p.chunk.message_end_time
    if p.times:  # the message index is a second record of the times
        start, end = min(p.times), max(p.times)
    count = len(p.times) if p.channels else records
    names = tuple(sorted(topics.get(c, f"channel {c}") for c in p.channels))
    return Damage(name, "chunk", p.offset, start, end, names, count, p.damaged)


def iter_checked(path: Path, damage: list[Damage], *, messages: bool = True) -> Iterator[Any]:
    """Records of the MCAP file ``path`` in order, the messages of intact chunks only.

    ``messages=False`` (the check alone) yields no chunk's records, only checks them.
    Each damaged region found is appended to ``damage`` (a chunk whose CRC does not match
    is skipped and reading goes on). The records of a file without its footer (a killed
    recorder) end quietly where they break off; those of a closed file (a footer at its
    end) breaking off before the footer are a ``structure`` damage. Chunks with CRC 0
    (files written before CRCs were) cannot be checked and count as intact.
    """
    name = path.name
    with path.open("rb") as f:
        size = max(os.fstat(f.fileno()).st_size, 1)
        closed = _footer_at(f.fileno(), size) is not None
        stream = _CrcStream(f)
        reader = StreamReader(stream, emit_chunks=True, record_size_limit=size)  # type: ignore[arg-type]
        topics: dict[int, str] = {}
        pending: _Pending | None = None
        last_ns = 0
        data_end = False  # the Data End record was read: the data section is whole
        records = iter(reader.records)
        while True:
            start = stream.pos
            try:
                rec = next(records)
            except StopIteration:
                if pending is not None and pending.damaged:
                    damage.append(_chunk_damage(name, pending, topics, None))
                return
            except _READ_ERRORS as err:  # the records break off here
                if pending is not None and pending.damaged:
                    damage.append(_chunk_damage(name, pending, topics, None))
                if closed and data_end:  # the data is whole: only the summary is hit
                    what = f"records cannot be read on: {type(err).__name__}"
                    damage.append(Damage(name, "summary", start, 0, 0, (), None, what))
                elif closed:  # (a file without its footer just ends: a killed recorder)
                    what = f"records cannot be read on ({type(err).__name__}); the chunks "
                    what += "after it were found by the summary's chunk index"
                    damage.append(Damage(name, "structure", start, last_ns, 0, (), None, what))
                    yield from _resync(f, size, start, topics, damage)
                return
            if isinstance(rec, MessageIndex) and pending is not None:
                pending.channels.add(rec.channel_id)
                pending.times.extend(t for t, _ in rec.records)
                continue
            if pending is not None and pending.damaged:
                damage.append(_chunk_damage(name, pending, topics, None))
            pending = None
            if isinstance(rec, Chunk):
                try:
                    if not messages:  # the check alone: the CRC, not the records
                        get_chunk_data_stream(rec, validate_crc=True)
                        pending = _Pending(rec, start, "")
                        last_ns = max(last_ns, rec.message_end_time)
                        continue
                    inner = breakup_chunk(rec, validate_crc=True)
                except CRCValidationError:
                    pending = _Pending(rec, start, "CRC mismatch: its messages are lost")
                    continue
                except _READ_ERRORS as err:
                    pending = _Pending(rec, start, f"unreadable ({type(err).__name__})")
                    continue
                pending = _Pending(rec, start, "")
                for r in inner:
                    if isinstance(r, Channel):
                        topics[r.id] = r.topic
                    elif isinstance(r, Message):
                        last_ns = max(last_ns, r.log_time)
                    yield r
                continue
            if isinstance(rec, Channel):
                topics[rec.id] = rec.topic
            elif isinstance(rec, DataEnd):
                data_end = True
                want = stream.crc_at(stream.pos - _DATA_END_SIZE)
                bad = rec.data_section_crc and want is not None and rec.data_section_crc != want
                if bad and not any(d.file == name and d.region == "chunk" for d in damage):
                    # (a damaged chunk explains a mismatch here too: it is not listed twice)
                    detail = "CRC mismatch: a schema, channel, index or chunk header"
                    damage.append(Damage(name, "data section", 0, 0, 0, (), None, detail))
            elif isinstance(rec, Footer) and rec.summary_crc and rec.summary_start:
                crc_end = stream.pos - 4
                if _crc_of(f.fileno(), rec.summary_start, crc_end) != rec.summary_crc:
                    damage.append(
                        Damage(name, "summary", rec.summary_start, 0, 0, (), None, "CRC mismatch")
                    )
            yield rec


def _records_at(f: IO[bytes], offset: int, size: int) -> Iterator[Any]:
    """The records of ``f`` from byte ``offset`` on (no magic expected there)."""
    f.seek(offset)
    return iter(StreamReader(f, skip_magic=True, emit_chunks=True, record_size_limit=size).records)


def _resync(
    f: IO[bytes], size: int, broken_at: int, topics: dict[int, str], damage: list[Damage]
) -> Iterator[Any]:
    """After the records of a closed file broke off at ``broken_at``: the schemas and
    channels of its summary, then every intact chunk after the break, found by the
    summary's chunk index (each checked by its CRC; a bad one is listed in ``damage``)."""
    footer = _footer_at(f.fileno(), size)
    if footer is None or not footer[1]:
        return
    index: list[ChunkIndex] = []
    try:
        for rec in _records_at(f, footer[1], size):
            if isinstance(rec, ChunkIndex):
                index.append(rec)
            elif isinstance(rec, Schema | Channel):
                if isinstance(rec, Channel):
                    topics.setdefault(rec.id, rec.topic)
                yield rec
            elif isinstance(rec, Footer):
                break
    except _READ_ERRORS:
        pass  # a damaged summary: the chunks it still listed
    name = Path(getattr(f, "name", "")).name
    for ci in sorted(index, key=lambda c: c.chunk_start_offset):
        if ci.chunk_start_offset + ci.chunk_length <= broken_at:
            continue  # read before the break
        try:
            rec = next(_records_at(f, ci.chunk_start_offset, size))
            if not isinstance(rec, Chunk):
                raise ValueError("no chunk at the offset the chunk index gives")
            inner = breakup_chunk(rec, validate_crc=True)
        except (StopIteration, *_READ_ERRORS) as err:  # CRCValidationError is a ValueError
            names = tuple(sorted(topics.get(c, f"channel {c}") for c in ci.message_index_offsets))
            detail = f"unreadable ({type(err).__name__}): its messages are lost"
            start, end = ci.message_start_time, ci.message_end_time
            damage.append(
                Damage(name, "chunk", ci.chunk_start_offset, start, end, names, None, detail)
            )
            continue
        yield from inner


def check_mcap(path: Path) -> list[Damage]:
    """Every damaged region of the MCAP file ``path`` (empty: intact)."""
    damage: list[Damage] = []
    for _ in iter_checked(path, damage, messages=False):
        pass
    return damage


def check_bag(bag: Path, files: list[str]) -> list[Damage]:
    """Every damaged region of the MCAP ``files`` (names) of ``bag``; others are skipped."""
    out: list[Damage] = []
    for name in files:
        path = bag / name
        if path.suffix == ".mcap" and path.is_file():
            out.extend(check_mcap(path))
    return out


def damage_summary(damage: list[Damage], origin_ns: int) -> str:
    """The damage in one sentence (times in s from ``origin_ns``)."""
    return "; ".join(d.describe(origin_ns) for d in damage)
