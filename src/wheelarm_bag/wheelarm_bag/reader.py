"""Reading a bag: raw records only; decoding is a separate step (``decode``)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys.store import Typestore

from .errors import BagError
from .metadata import METADATA_NAME
from .typestore import make_typestore


class RawRecord(NamedTuple):
    """One message of a bag as stored: receive time (ns) and CDR bytes."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def _norm(topic: str) -> str:
    return "/" + topic.lstrip("/")


def check_bag_dir(bag: Path | str) -> Path:
    """``bag`` as a Path if it is a directory holding ``metadata.yaml``; else a BagError
    that says what it is instead (missing, a file, a directory without metadata)."""
    path = Path(bag)
    if not path.exists():
        raise BagError(f"{bag}: no such bag (nothing at that path)")
    if not path.is_dir():
        raise BagError(
            f"{bag}: not a bag directory (a rosbag2 bag is the directory holding {METADATA_NAME})"
        )
    if not (path / METADATA_NAME).is_file():
        raise BagError(f"{bag}: not a bag: no {METADATA_NAME} (`recover {bag}` rebuilds it)")
    return path


def _bag_error(bag: Path | str, err: BaseException) -> BagError:
    """A BagError for anything rosbags raised reading ``bag`` (its errors, or the
    KeyError/TypeError/struct.error a malformed file gives it)."""
    text = str(err).rstrip(".") or type(err).__name__
    if not isinstance(err, ReaderError | OSError):
        text = f"unreadable ({type(err).__name__}: {text})"
    return BagError(f"{bag}: {text} (a bag left by a killed recorder: `recover {bag}`)")


def topic_types(bag: Path | str) -> dict[str, str]:
    """Topic -> message type of every topic in ``bag``."""
    path = check_bag_dir(bag)
    try:
        with Reader(path) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except Exception as err:  # a foreign file: whatever rosbags raises is a bag error
        raise _bag_error(bag, err) from None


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
    path = check_bag_dir(bag)
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            for conn, timestamp, data in reader.messages(connections=conns):
                yield RawRecord(conn.topic, conn.msgtype, timestamp, bytes(data))
    except Exception as err:  # a foreign file: whatever rosbags raises is a bag error
        raise _bag_error(bag, err) from None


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
