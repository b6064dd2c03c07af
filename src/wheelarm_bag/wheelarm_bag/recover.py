"""Rebuild a bag left by a killed recorder: ``recover <bag>``.

What a SIGKILL leaves (see writer.py): closed splits ``<bag>/<name>_<i>.mcap``, a
``metadata.yaml`` listing all but possibly the newest of them, and the open split in
``<bag>/.partial/<name>_<k>/`` as an MCAP file without summary or footer (often only
its header: rosbags keeps a chunk in memory until it passes 1 MiB). ``recover``:

1. scans every closed file record by record (the ``mcap`` package's non-seeking
   ``StreamReader``) for its channels, counts and time range;
2. salvages the complete chunks of each open split with the same reader, stopping
   at the first truncated record, and rewrites them as a closed file (the damaged
   original is renamed ``*.salvaged``, never deleted);
3. writes ``metadata.yaml`` anew (temporary file + rename) from the files present,
   keeping the old ``custom_data`` (the run's parameters).

sqlite3 bags: closed ``.db3`` splits are listed again; an open split (never
committed by rosbags) is reported as lost.
"""

from __future__ import annotations

import argparse
import json
import re
import sqlite3
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.records import Metadata as McapMetadata
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos

from .errors import BagError
from .metadata import FileInfo, TopicSpec, bag_metadata, read_metadata, write_metadata
from .typestore import make_typestore, msgdef_and_hash
from .writer import PARTIAL_DIR


class FileScan(NamedTuple):
    """What one storage file holds; ``complete`` is False when it ended early."""

    path: Path
    info: FileInfo
    topics: dict[str, TopicSpec]
    counts: dict[str, int]
    complete: bool


class RecoverResult(NamedTuple):
    """Outcome of ``recover``: files listed, messages in them, and what was salvaged."""

    files: list[str]
    message_count: int
    salvaged_messages: int
    lost_splits: list[str]


_INDEX = re.compile(r"_(\d+)\.(mcap|db3)$")


def _split_index(name: str) -> int:
    m = _INDEX.search(name)
    return int(m.group(1)) if m else -1


def _iter_mcap(path: Path) -> Iterator[Any]:
    """Records of an MCAP file in order, stopping quietly where the file is truncated."""
    with path.open("rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            yield from reader.records
        except (McapError, EOFError, ValueError, OSError):  # truncated or damaged tail
            return


def _embedded_hashes(record: McapMetadata) -> dict[str, str]:
    """Topic -> type hash from the rosbag2 metadata record rosbags writes into each file."""
    if record.name != "rosbag2" or "serialized_metadata" not in record.metadata:
        return {}
    try:
        meta = yaml.safe_load(record.metadata["serialized_metadata"]) or {}
    except yaml.YAMLError:
        return {}
    out = {}
    for t in meta.get("topics_with_message_count", []):
        tm = t.get("topic_metadata", {})
        if tm.get("name") and tm.get("type_description_hash"):
            out[tm["name"]] = tm["type_description_hash"]
    return out


def scan_mcap(
    path: Path, hashes: dict[str, str], messages: list[tuple[str, int, bytes]] | None = None
) -> FileScan:
    """Scan an MCAP file record by record; append (topic, log_time, data) to ``messages``."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: dict[str, int] = {}
    start, end, total = 2**63 - 1, 0, 0
    complete = False
    for rec in _iter_mcap(path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            channel = channels.get(rec.channel_id)
            if channel is None:
                continue
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            start, end, total = min(start, rec.log_time), max(end, rec.log_time), total + 1
            if messages is not None:
                messages.append((channel.topic, rec.log_time, rec.data))
        elif isinstance(rec, McapMetadata):
            hashes.update({k: v for k, v in _embedded_hashes(rec).items() if k not in hashes})
        elif isinstance(rec, Footer):
            complete = True
    topics = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        if schema is None:
            continue
        qos_text = ch.metadata.get("offered_qos_profiles", "")
        try:
            qos = tuple(parse_qos(yaml.safe_load(qos_text) or [])) if qos_text else ()
        except (yaml.YAMLError, KeyError, ValueError, TypeError):
            qos = ()
        topics[ch.topic] = TopicSpec(
            ch.topic,
            schema.name,
            schema.data.decode("utf-8"),
            hashes.get(ch.topic, ""),
            qos,
            ch.message_encoding,
        )
    info = FileInfo(path.name, start if total else 0, (end - start) if total else 0, total)
    return FileScan(path, info, topics, counts, complete)


def scan_db3(path: Path) -> FileScan:
    """Counts and topics of a rosbag2 sqlite3 file (only what was committed)."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            rows = con.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles,"
                " type_description_hash FROM topics"
            ).fetchall()
            stats = con.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages"
                " GROUP BY topic_id"
            ).fetchall()
            defs = dict(
                con.execute(
                    "SELECT topic_type, encoded_message_definition FROM message_definitions"
                ).fetchall()
            )
        finally:
            con.close()
    except sqlite3.Error:
        return FileScan(path, FileInfo(path.name, 0, 0, 0), {}, {}, False)
    by_id = {r[0]: r for r in rows}
    topics, counts = {}, {}
    for r in rows:
        try:
            qos = tuple(parse_qos(yaml.safe_load(r[4]) or [])) if r[4] else ()
        except (yaml.YAMLError, KeyError, ValueError, TypeError):
            qos = ()
        topics[r[1]] = TopicSpec(r[1], r[2], defs.get(r[2], ""), r[5] or "", qos, r[3])
    start, end, total = 2**63 - 1, 0, 0
    for tid, n, lo, hi in stats:
        counts[by_id[tid][1]] = n
        start, end, total = min(start, lo), max(end, hi), total + n
    info = FileInfo(path.name, start if total else 0, (end - start) if total else 0, total)
    return FileScan(path, info, topics, counts, True)


def _fill_hashes(topics: dict[str, TopicSpec], old: dict[str, str]) -> dict[str, TopicSpec]:
    """Give every topic a type hash: old metadata.yaml first, else the typestore."""
    ts = None
    out = {}
    for name, spec in topics.items():
        rihs01 = spec.rihs01 or old.get(name, "")
        if not rihs01:
            try:
                ts = ts or make_typestore((spec.msgtype,))
                rihs01 = msgdef_and_hash(ts, spec.msgtype)[1]
            except BagError:
                rihs01 = ""
        out[name] = spec._replace(rihs01=rihs01)
    return out


def _salvage(partial: Path, bag: Path, hashes: dict[str, str]) -> tuple[FileScan | None, int]:
    """Rewrite the complete records of an unterminated split as a closed file in ``bag``."""
    messages: list[tuple[str, int, bytes]] = []
    scan = scan_mcap(partial, hashes, messages)
    final = bag / partial.name
    if scan.complete:  # closed but killed before it was moved: take it as it is
        partial.replace(final)
        return scan._replace(path=final), 0
    if not messages:
        partial.rename(partial.with_name(partial.name + ".salvaged"))
        return None, 0
    topics = _fill_hashes(scan.topics, hashes)
    tmp = partial.parent / (partial.stem + ".recovering") / partial.stem
    try:
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = {}
            for name, spec in topics.items():
                conns[name] = writer.add_connection(
                    name,
                    spec.msgtype,
                    msgdef=spec.msgdef,
                    rihs01=spec.rihs01 or "RIHS01_" + "0" * 64,
                    serialization_format=spec.serialization_format,
                    offered_qos_profiles=list(spec.qos),
                )
            for topic, stamp, data in messages:
                writer.write(conns[topic], stamp, data)
    except WriterError as err:
        raise BagError(f"{partial}: cannot rewrite salvaged messages: {err}") from err
    (tmp / f"{partial.stem}.mcap").replace(final)
    partial.rename(partial.with_name(partial.name + ".salvaged"))
    return scan._replace(path=final, topics=topics, complete=True), len(messages)


def recover(bag: Path | str) -> RecoverResult:
    """Rebuild ``bag/metadata.yaml`` from the files present, salvaging open splits.

    Parameters
    ----------
    bag : Path or str
        A bag directory written by the recorder (possibly killed).

    Returns
    -------
    RecoverResult
        The files now listed, their message count, how many messages were salvaged
        from unterminated splits, and the open splits that held nothing readable.

    Raises
    ------
    BagError
        ``bag`` is not a directory, or holds no storage file at all.
    """
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    old = read_metadata(bag) or {}
    info = old.get("rosbag2_bagfile_information", {}) if isinstance(old, dict) else {}
    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash", "")
        for t in info.get("topics_with_message_count", [])
        if isinstance(t, dict) and "topic_metadata" in t
    }
    custom = info.get("custom_data") or {}

    scans: list[FileScan] = []
    salvaged = 0
    lost: list[str] = []
    db3 = sorted(bag.glob("*.db3"))
    storage = "sqlite3" if db3 else "mcap"
    for path in sorted(bag.glob("*.mcap")):
        scans.append(scan_mcap(path, hashes))
    for path in db3:
        scans.append(scan_db3(path))
    for path in sorted((bag / PARTIAL_DIR).glob("*/*.mcap")):
        scan, n = _salvage(path, bag, hashes)
        salvaged += n
        if scan is None:
            lost.append(path.name)
        else:
            scans.append(scan)
    for path in sorted((bag / PARTIAL_DIR).glob("*/*.db3")):
        lost.append(path.name)
    scans = [s for s in scans if s.info.message_count > 0 or s.topics]
    if not scans:
        raise BagError(f"{bag}: no storage file with readable records")
    scans.sort(key=lambda s: (_split_index(s.path.name), s.path.name))

    topics: dict[str, TopicSpec] = {}
    counts: dict[str, int] = {}
    for s in scans:
        for name, spec in s.topics.items():
            topics.setdefault(name, spec)
        for name, n in s.counts.items():
            counts[name] = counts.get(name, 0) + n
    topics = _fill_hashes(topics, hashes)
    meta = bag_metadata(
        storage,
        [s.info for s in scans],
        [(spec, counts.get(name, 0)) for name, spec in topics.items()],
        custom,
    )
    write_metadata(bag, meta)
    files = [s.info.name for s in scans]
    return RecoverResult(files, sum(s.info.message_count for s in scans), salvaged, lost)


def main(argv: list[str] | None = None) -> int:
    """``recover BAG [--json]``: rebuild metadata.yaml; exit 1 on a bag error."""
    p = argparse.ArgumentParser(
        prog="recover", description="Rebuild a bag left by a killed recorder."
    )
    p.add_argument("bag", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    try:
        result = recover(args.bag)
    except BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    out = {
        "bag": str(args.bag),
        "files": result.files,
        "message_count": result.message_count,
        "salvaged_messages": result.salvaged_messages,
        "lost_splits": result.lost_splits,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{args.bag}: {len(result.files)} files, {result.message_count} messages "
            f"({result.salvaged_messages} salvaged; lost splits: {result.lost_splits or 'none'})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
