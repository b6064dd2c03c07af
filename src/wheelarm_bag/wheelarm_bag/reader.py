"""Reading a bag: raw records only; decoding is a separate step (``decode``)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys.store import Typestore

from .errors import BagError
from .typestore import make_typestore


class RawRecord(NamedTuple):
    """One message of a bag as stored: receive time (ns) and CDR bytes."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def _norm(topic: str) -> str:
    return "/" + topic.lstrip("/")


def topic_types(bag: Path | str) -> dict[str, str]:
    """Topic -> message type of every topic in ``bag``."""
    try:
        with Reader(Path(bag)) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except ReaderError as err:
        raise BagError(f"{bag}: {err}") from None


def iter_raw(bag: Path | str, topics: Iterable[str] | None = None) -> Iterator[RawRecord]:
    """Yield the raw records of ``bag`` (all topics, or those named; leading '/' optional).

    Records come file by file, each file in time order (the recorder's files do not
    overlap in time, so the whole stream is in time order).

    Raises
    ------
    BagError
        The bag is missing, has no readable metadata.yaml, or a file is damaged
        (``recover`` repairs a bag left by a killed recorder).
    """
    wanted = None if topics is None else {_norm(t) for t in topics}
    try:
        with Reader(Path(bag)) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            for conn, timestamp, data in reader.messages(connections=conns):
                yield RawRecord(conn.topic, conn.msgtype, timestamp, bytes(data))
    except ReaderError as err:
        raise BagError(f"{bag}: {err}") from None


def decode(typestore: Typestore, record: RawRecord) -> Any:
    """The message object (rosbags dataclass) of a raw record."""
    return typestore.deserialize_cdr(record.data, record.msgtype)


def read_messages(
    bag: Path | str, topics: Iterable[str] | None = None, typestore: Typestore | None = None
) -> dict[str, list[tuple[int, Any]]]:
    """Topic -> [(timestamp_ns, decoded message)] for the topics named (or all)."""
    ts = typestore if typestore is not None else make_typestore(tuple(topic_types(bag).values()))
    out: dict[str, list[tuple[int, Any]]] = {}
    for rec in iter_raw(bag, topics):
        out.setdefault(rec.topic, []).append((rec.timestamp_ns, decode(ts, rec)))
    return out
