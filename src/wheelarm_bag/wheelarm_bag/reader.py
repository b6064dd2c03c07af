"""Reading a bag: raw records only; decoding is a separate step (``decode``).

Every read first checks the bag: ``metadata.yaml`` must be rosbag2 metadata, and each MCAP
file it lists must pass its CRCs (:mod:`wheelarm_bag.integrity`); a damaged bag is a
``BagError`` that names the damaged chunk (time range, topics, messages) and ``recover``.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys.store import Typestore

from .errors import BagError
from .integrity import check_bag, damage_summary
from .metadata import METADATA_NAME, read_metadata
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


#: The keys of metadata.yaml that rosbags' Reader needs, with their types.
_METADATA_KEYS: dict[str, type] = {
    "version": int,
    "storage_identifier": str,
    "relative_file_paths": list,
    "topics_with_message_count": list,
    "starting_time": dict,
    "duration": dict,
    "message_count": int,
}


def check_bag_intact(bag: Path | str) -> Path:
    """:func:`check_bag_dir`, then the bag's metadata and CRCs; a BagError names the damage."""
    path = check_bag_dir(bag)
    data = read_metadata(path)
    info = data.get("rosbag2_bagfile_information") if data is not None else None
    why = "not YAML with a rosbag2_bagfile_information mapping"
    if isinstance(info, dict):
        why = next(
            (
                f"{key}: missing or not {kind.__name__}"
                for key, kind in _METADATA_KEYS.items()
                if not isinstance(info.get(key), kind) or isinstance(info.get(key), bool)
            ),
            "",
        )
    if why:
        raise BagError(
            f"{bag}: its {METADATA_NAME} is not rosbag2 metadata ({why}); "
            f"`recover {bag}` rebuilds it from the storage files"
        )
    names = [Path(f).name for f in info["relative_file_paths"] if isinstance(f, str)]
    start = info.get("starting_time")
    origin = start.get("nanoseconds_since_epoch") if isinstance(start, dict) else 0
    damage = check_bag(path, names)
    if damage:
        origin = origin if isinstance(origin, int) else 0
        raise BagError(
            f"{bag}: damaged, not read: {damage_summary(damage, origin)} "
            f"(times from the bag's start); `recover {bag}` keeps the intact rest"
        )
    return path


def _bag_error(bag: Path | str, err: BaseException) -> BagError:
    """A BagError for anything rosbags raised reading ``bag`` (its errors, or the
    KeyError/TypeError/struct.error a malformed file gives it)."""
    text = str(err).rstrip(".") or type(err).__name__
    if not isinstance(err, ReaderError | OSError):
        text = f"unreadable ({type(err).__name__}: {text})"
    return BagError(f"{bag}: {text} (a bag left by a killed recorder: `recover {bag}`)")


@contextlib.contextmanager
def _opened(bag: Path | str, path: Path) -> Iterator[Reader]:
    """rosbags' Reader of ``path`` (``bag``, checked); whatever rosbags raises in the block
    is a BagError naming ``bag`` (a foreign file), and a BagError passes as it is."""
    try:
        with Reader(path) as reader:
            yield reader
    except BagError:
        raise
    except Exception as err:
        raise _bag_error(bag, err) from None


def topic_types(bag: Path | str) -> dict[str, str]:
    """Topic -> message type of every topic in ``bag``."""
    with _opened(bag, check_bag_intact(bag)) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def iter_raw(
    bag: Path | str, topics: Iterable[str] | None = None, *, check: bool = True
) -> Iterator[RawRecord]:
    """Yield the raw records of ``bag`` (all topics, or those named; leading '/' optional).

    ``check=False`` skips the integrity check, for a caller that has just made it
    (``topic_types`` does).

    Records come file by file, each file in time order (the recorder's files do not
    overlap in time, so the whole stream is in time order).

    Raises
    ------
    BagError
        The bag is missing, has no readable metadata.yaml, or a file is damaged
        (``recover`` repairs a bag left by a killed recorder).
    """
    with _opened(bag, check_bag_intact(bag) if check else check_bag_dir(bag)) as reader:
        yield from _records(reader, topics)


def _records(reader: Reader, topics: Iterable[str] | None) -> Iterator[RawRecord]:
    """The raw records of an open reader (all topics, or those named)."""
    wanted = None if topics is None else {_norm(t) for t in topics}
    conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
    if not conns:
        return
    for conn, timestamp, data in reader.messages(connections=conns):
        yield RawRecord(conn.topic, conn.msgtype, timestamp, bytes(data))


def decode(typestore: Typestore, record: RawRecord) -> Any:
    """The message object (rosbags dataclass) of a raw record."""
    return typestore.deserialize_cdr(record.data, record.msgtype)


def read_messages(
    bag: Path | str,
    topics: Iterable[str] | None = None,
    typestore: Typestore | None = None,
    *,
    check: bool = True,
) -> dict[str, list[tuple[int, Any]]]:
    """Topic -> [(timestamp_ns, decoded message)] for the topics named (or all).

    ``check``: as for :func:`iter_raw`; without a ``typestore`` the bag is always checked,
    and the typestore is made for its topics' types (the bag opened once: rosbags parses
    the metadata and each topic's QoS again at every open).
    """
    path = check_bag_intact(bag) if check or typestore is None else check_bag_dir(bag)
    out: dict[str, list[tuple[int, Any]]] = {}
    with _opened(bag, path) as reader:
        ts = typestore or make_typestore(tuple(c.msgtype for c in reader.connections))
        for rec in _records(reader, topics):
            out.setdefault(rec.topic, []).append((rec.timestamp_ns, _decoded(bag, ts, rec)))
    return out


def _decoded(bag: Path | str, typestore: Typestore, rec: RawRecord) -> Any:
    try:
        return decode(typestore, rec)
    except (SerdeError, ValueError, IndexError, struct.error) as err:
        # a bag without CRCs (written before them) can hide a damaged message
        raise BagError(
            f"{bag}: a {rec.topic} message at {rec.timestamp_ns} ns cannot be decoded "
            f"({type(err).__name__}): the bag is damaged; `recover {bag}` checks it"
        ) from None
