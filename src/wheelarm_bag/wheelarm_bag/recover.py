"""Repair a bag left by a killed (or disk-full) recorder, and say what was lost: ``recover BAG``.

What a SIGKILL leaves (see writer.py): the storage file(s) in ``<bag>/``, the last one
without its MCAP summary and footer (it holds every chunk up to the recorder's last
checkpoint), and a ``metadata.yaml`` that lists every file with what it held at that
checkpoint. ``recover``:

1. reads what ``metadata.yaml`` says (files, messages per file and per topic, times;
   after a first repair, the original saved as ``metadata.yaml.before-recover``);
2. scans every storage file record by record (the ``mcap`` package's non-seeking
   ``StreamReader``, stopping at the first incomplete record; sqlite3: what was
   committed) for its channels, counts and time range;
3. compares the two and reports every file that is missing, empty, unreadable,
   truncated (fewer messages than listed) or unfinished (never closed: what the
   recorder held after its last checkpoint is gone, and cannot be counted), with the
   messages and seconds lost, per file and per topic (:mod:`wheelarm_bag.recover_report`);
4. repairs: the complete records of an unfinished MCAP file are rewritten as a closed
   file in its place (the original is kept beside it as ``*.salvaged``, never
   deleted); ``metadata.yaml`` is written anew (temporary file + rename) from the
   files present, keeping ``custom_data`` (the run's parameters). Each topic is listed
   with the channel (type, offered QoS, hash) under which most of its messages are
   stored (``bag_topics``, :mod:`wheelarm_bag.recover_channels`): rosbags' Reader
   skips every file whose channel differs, so a split closed before the topic's
   publishers were known (a channel without their QoS) must not decide it. A closed
   file that holds messages on a channel of another QoS is given the listed one
   (MCAP: rewritten, the original kept as ``*.before-recover``; sqlite3: its
   ``topics`` row updated).

Nothing is changed before the scan has found something to keep; a bag with no
readable storage file is an error and is left as it is. Exit status: 0 complete,
3 repaired but data was lost (``tool.EXIT_DATA_LOST``), 1 error.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sqlite3
import sys
from collections.abc import Iterator
from contextlib import suppress
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Footer, Message, Schema
from mcap.records import Metadata as McapMetadata
from rosbags.rosbag2 import StoragePlugin, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from .errors import BagError
from .integrity import Damage, check_mcap, iter_checked
from .metadata import METADATA_NAME, VERSION, FileInfo, TopicSpec, bag_metadata, write_metadata
from .recover_channels import bag_topics, file_channels, mismatched_topics
from .recover_report import (
    BEFORE_RECOVER,
    Expected,
    FileScan,
    RecoverResult,
    compare_files,
    load_bag_info,
    read_expected,
    recover_result,
    result_json,
    split_index,
    summary_lines,
)
from .storage import RosbagWriter
from .tool import EXIT_DATA_LOST, OneLineParser, parse_args, run
from .writer import PARTIAL_DIR, RESERVE_NAME

PROG = "recover"
SALVAGED_SUFFIX = ".salvaged"
#: A closed file with a damaged chunk (CRC mismatch), rewritten without it.
DAMAGED_SUFFIX = ".damaged"
#: A closed file rewritten only to give its channels the QoS metadata.yaml lists.
RELABELLED_SUFFIX = ".before-recover"
_WORK_DIR = ".recover"
_INDEXED = re.compile(r"_\d+\.(mcap|db3)$")


# -- scanning storage files -------------------------------------------------------------


def _iter_mcap(path: Path, damage: list[Damage] | None = None) -> Iterator[Any]:
    """Records of an MCAP file in order: the messages of its intact chunks (a chunk whose
    CRC does not match is skipped, and listed in ``damage``), stopping quietly where the
    file is truncated."""
    try:
        yield from iter_checked(path, [] if damage is None else damage)
    except UnicodeError:
        return  # a damaged name or string the CRC did not cover (a file without CRCs)


def _embedded_hashes(record: McapMetadata) -> dict[str, str]:
    """Topic -> type hash from the rosbag2 metadata record rosbags writes into each file."""
    if record.name != "rosbag2" or "serialized_metadata" not in record.metadata:
        return {}
    try:
        meta = yaml.safe_load(record.metadata["serialized_metadata"]) or {}
    except yaml.YAMLError:
        return {}
    out = {}
    for t in meta.get("topics_with_message_count", []) if isinstance(meta, dict) else []:
        tm = t.get("topic_metadata", {}) if isinstance(t, dict) else {}
        if tm.get("name") and tm.get("type_description_hash"):
            out[tm["name"]] = tm["type_description_hash"]
    return out


def _parse_qos(text: str) -> tuple[Any, ...]:
    try:
        return tuple(parse_qos(yaml.safe_load(text) or [])) if text else ()
    except (yaml.YAMLError, KeyError, ValueError, TypeError, AttributeError):
        return ()


def scan_mcap(path: Path, hashes: dict[str, str]) -> FileScan:
    """Scan an MCAP file record by record (``hashes`` gets the type hashes it names)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: dict[str, int] = {}
    start, end, total = 2**63 - 1, 0, 0
    complete = False
    readable = False
    damage: list[Damage] = []
    for rec in _iter_mcap(path, damage):
        readable = True
        if isinstance(rec, Message):
            channel = channels.get(rec.channel_id)
            if channel is None:
                continue
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            start, end, total = min(start, rec.log_time), max(end, rec.log_time), total + 1
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, McapMetadata):
            hashes.update({k: v for k, v in _embedded_hashes(rec).items() if k not in hashes})
        elif isinstance(rec, Footer):
            complete = True
    topics = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        if schema is None:
            continue
        try:
            msgdef = schema.data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        topics[ch.topic] = TopicSpec(
            ch.topic,
            schema.name,
            msgdef,
            ch.metadata.get("topic_type_hash") or hashes.get(ch.topic, ""),
            _parse_qos(ch.metadata.get("offered_qos_profiles", "")),
            ch.message_encoding,
        )
    info = FileInfo(path.name, start if total else 0, (end - start) if total else 0, total)
    return FileScan(path, info, topics, counts, complete, readable, tuple(damage))


def scan_db3(path: Path) -> FileScan:
    """Counts and topics of a rosbag2 sqlite3 file (what was committed)."""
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
            closed = con.execute("SELECT COUNT(*) FROM metadata").fetchone()[0] > 0
        finally:
            con.close()
    except sqlite3.Error:
        return FileScan(path, FileInfo(path.name, 0, 0, 0), {}, {}, False, False)
    by_id = {r[0]: r for r in rows}
    topics, counts = {}, {}
    for r in rows:
        topics[r[1]] = TopicSpec(r[1], r[2], defs.get(r[2], ""), r[5] or "", _parse_qos(r[4]), r[3])
    start, end, total = 2**63 - 1, 0, 0
    for tid, n, lo, hi in stats:
        if tid in by_id:
            counts[by_id[tid][1]] = n
            start, end, total = min(start, lo), max(end, hi), total + n
    info = FileInfo(path.name, start if total else 0, (end - start) if total else 0, total)
    return FileScan(path, info, topics, counts, closed)


def _scan(path: Path, hashes: dict[str, str]) -> FileScan:
    if path.stat().st_size == 0:
        return FileScan(path, FileInfo(path.name, 0, 0, 0), {}, {}, False, False)
    return scan_db3(path) if path.suffix == ".db3" else scan_mcap(path, hashes)


# -- repairing -------------------------------------------------------------------------


def _rewrite_mcap(scan: FileScan, topics: dict[str, TopicSpec], work: Path) -> Path:
    """Write the complete messages of ``scan.path`` to a closed MCAP file under ``work``."""
    name = scan.path.stem
    writer = RosbagWriter(
        work / PARTIAL_DIR / name, version=VERSION, storage_plugin=StoragePlugin.MCAP
    )
    out = work / f"{name}.mcap"
    try:
        with writer:
            conns = {}
            for topic, spec in topics.items():
                conns[topic] = writer.add_connection(
                    topic,
                    spec.msgtype,
                    msgdef=spec.msgdef,
                    rihs01=spec.rihs01 or "RIHS01_" + "0" * 64,
                    serialization_format=spec.serialization_format,
                    offered_qos_profiles=list(spec.qos),
                )
            channels: dict[int, str] = {}
            for rec in _iter_mcap(scan.path):
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message) and channels.get(rec.channel_id) in conns:
                    writer.write(conns[channels[rec.channel_id]], rec.log_time, rec.data)
    except (WriterError, OSError) as err:
        raise BagError(f"{scan.path}: cannot rewrite its messages: {err}") from None
    return out


def _replace_mcap(
    scan: FileScan, topics: dict[str, TopicSpec], work: Path, place: Path, keep: Path
) -> None:
    """Rewrite ``scan.path`` (its complete messages, with the channels ``topics``) as a
    closed file at ``place``; the original stays as ``keep``."""
    shutil.rmtree(work, ignore_errors=True)
    partial_made = not work.parent.exists()
    try:
        work.mkdir(parents=True)
        out = _rewrite_mcap(scan, topics, work)
        if not keep.exists():
            os.link(scan.path, keep)  # the original stays, under another name
        out.replace(place)  # atomically: the place is never empty
        if scan.path != place:
            scan.path.unlink()
    except OSError as err:
        raise BagError(f"{scan.path}: cannot repair it: {err.strerror or err}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if partial_made:  # a failed repair (a full disk) leaves no empty .partial/ behind
            with suppress(OSError):
                work.parent.rmdir()


def _dump_qos(qos: tuple[Any, ...]) -> str:
    """Offered QoS profiles as rosbags' writer stores them in a storage file."""
    dumped = dump_qos_v9(list(qos))
    return dumped if isinstance(dumped, str) else yaml.safe_dump(dumped).strip()


def _relabel_db3(path: Path, topics: dict[str, TopicSpec]) -> None:
    """Give the ``topics`` rows of a sqlite3 file the offered QoS and type hash of ``topics``
    (what metadata.yaml lists), so rosbags' Reader reads their messages."""
    try:
        con = sqlite3.connect(f"file:{path}", uri=True)
        try:
            for name, spec in topics.items():
                con.execute(
                    "UPDATE topics SET offered_qos_profiles = ?, type_description_hash = ?"
                    " WHERE name = ?",
                    (_dump_qos(spec.qos), spec.rihs01, name),
                )
            con.commit()
        finally:
            con.close()
    except sqlite3.Error as err:
        raise BagError(f"{path}: cannot relabel its topics: {err}") from None


def _finish_db3(path: Path) -> None:
    """Close an unfinished sqlite3 file: roll back what was not committed, mark it closed."""
    try:
        con = sqlite3.connect(f"file:{path}", uri=True)  # rolls back a hot journal
        try:
            con.execute(
                "INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)",
                (VERSION, "recovered"),
            )
            con.commit()
        finally:
            con.close()
    except sqlite3.Error as err:
        raise BagError(f"{path}: cannot close it: {err}") from None


def _storage_files(bag: Path) -> dict[str, Path]:
    """Storage files of the bag: ``<bag>/*.mcap|*.db3`` and (old recorder) ``.partial/*/``."""
    found: dict[str, Path] = {}
    for pattern in ("*.mcap", "*.db3"):
        for path in bag.glob(pattern):
            if path.is_file():
                found[path.name] = path
    for path in sorted((bag / PARTIAL_DIR).glob("*/*.mcap")):
        if path.is_file() and path.name not in found:
            found[path.name] = path
    return found


def _prune_partial(bag: Path) -> None:
    """Remove the empty directories in ``<bag>/.partial/``, and it too if then empty."""
    partial = bag / PARTIAL_DIR
    for d in sorted(partial.glob("**/"), key=lambda p: -len(p.parts)):
        with suppress(OSError):
            d.rmdir()


def _overlap(a: FileInfo, b: FileInfo) -> bool:
    """True when two files with messages share some time (ns)."""
    if not (a.message_count and b.message_count):
        return False
    return a.start_ns <= b.start_ns + b.duration_ns and b.start_ns <= a.start_ns + a.duration_ns


def _strays(bag: Path, expected: Expected, scans: dict[str, FileScan]) -> dict[str, str]:
    """Files found that are not part of the bag (name -> why): neither listed in
    metadata.yaml nor named as the bag names its files (``<name>_<index>.mcap``, the
    name of the listed files or of the bag), or overlapping a listed file in time (a
    copy). A recorder's files never overlap in time."""
    prefixes = {bag.name} | {_INDEXED.sub("", n) for n in expected.files if _INDEXED.search(n)}
    listed = [scans[n] for n in expected.files if n in scans]
    out = {}
    for name, scan in scans.items():
        if name in expected.files:
            continue
        m = _INDEXED.search(name)
        if m is None or name[: m.start()] not in prefixes:
            out[name] = f"not in {METADATA_NAME} and not named as its files are"
            continue
        for other in listed:
            if _overlap(scan.info, other.info):
                why = f"not in {METADATA_NAME} and overlaps {other.path.name} in time (a copy?)"
                out[name] = why
                break
    return out


def recover(bag: Path | str) -> RecoverResult:
    """Compare ``bag`` with its metadata.yaml, report what was lost, and repair it.

    Parameters
    ----------
    bag : Path or str
        A bag directory written by the recorder (possibly killed).

    Raises
    ------
    BagError
        ``bag`` is not a directory, or holds no storage file with readable records
        (then nothing is changed).
    """
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag (nothing at that path)")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory (a rosbag2 bag is a directory)")
    expected = read_expected(bag)
    hashes = dict(expected.hashes)
    paths = _storage_files(bag)
    if not paths:
        raise BagError(f"{bag}: not a bag: no storage file (*.mcap, *.db3) in it")
    try:
        scans = {name: _scan(path, hashes) for name, path in paths.items()}
    except OSError as err:
        raise BagError(f"{bag}: cannot read it: {err.strerror or err}") from None
    ignored = _strays(bag, expected, scans)
    usable = {
        n: s
        for n, s in scans.items()
        if n not in ignored and s.readable and (s.info.message_count or s.topics)
    }
    if not usable:
        raise BagError(f"{bag}: no storage file with readable records ({', '.join(sorted(paths))})")
    kinds = {Path(n).suffix for n in usable}
    if len(kinds) > 1:
        raise BagError(f"{bag}: both MCAP and sqlite3 files; not a bag of one storage")
    storage = "sqlite3" if kinds == {".db3"} else "mcap"
    salvaged_before = {p.name[: -len(SALVAGED_SUFFIX)] for p in bag.glob("*" + SALVAGED_SUFFIX)}
    damaged_before = {
        p.name[: -len(DAMAGED_SUFFIX)]: tuple(check_mcap(p))
        for p in bag.glob("*" + DAMAGED_SUFFIX)
        if p.name[: -len(DAMAGED_SUFFIX)] in usable and p.is_file()
    }
    reports = compare_files(expected, scans, salvaged_before, ignored, damaged_before)

    # repair: rewrite unfinished files, then metadata.yaml. The recorder's disk reserve
    # goes first: on a full disk its space is what the rewrite needs.
    with suppress(OSError):
        (bag / PARTIAL_DIR / RESERVE_NAME).unlink()
    changed = False
    salvaged = 0
    work = bag / PARTIAL_DIR / _WORK_DIR
    final_scans: list[FileScan] = []
    ordered = sorted(usable.items(), key=lambda kv: (split_index(kv[0]), kv[0]))
    listed = bag_topics([s for _, s in ordered], hashes)  # metadata.yaml's topic entries
    try:
        for name, scan in ordered:
            place = bag / name
            topics = file_channels(scan, listed, hashes)
            relabel = mismatched_topics(scan, listed)
            if scan.complete and not relabel and not scan.damage:
                if scan.path != place:  # old layout: closed but not yet moved
                    scan.path.replace(place)
                    changed = True
                final_scans.append(scan._replace(path=place))
                continue
            changed = True
            if storage == "sqlite3":
                if not scan.complete:
                    _finish_db3(scan.path)
                if relabel:
                    _relabel_db3(scan.path, {t: listed[t] for t in relabel})
                if scan.path != place:
                    scan.path.replace(place)
                scan = scan_db3(place)  # what is left after the rollback
            elif scan.damage:  # a CRC does not match: rewritten from its intact chunks
                _replace_mcap(scan, topics, work, place, bag / (name + DAMAGED_SUFFIX))
            elif scan.complete:  # closed, but channels metadata.yaml cannot list: rewrite it
                keep = bag / (name + RELABELLED_SUFFIX)
                _replace_mcap(scan, topics, work, place, keep)
            else:
                _replace_mcap(scan, topics, work, place, bag / (name + SALVAGED_SUFFIX))
                salvaged += scan.info.message_count
            final_scans.append(scan._replace(path=place, topics=topics, complete=True, damage=()))
    except BagError:
        _prune_partial(bag)  # what this run made (or the recorder left empty) goes
        raise

    topics: dict[str, TopicSpec] = {}
    counts: dict[str, int] = {}
    for s in final_scans:
        for name in s.topics:
            topics.setdefault(name, listed[name])
        for name, n in s.counts.items():
            counts[name] = counts.get(name, 0) + n
    meta = bag_metadata(
        storage,
        [s.info for s in final_scans],
        [(spec, counts.get(name, 0)) for name, spec in topics.items()],
        expected.custom,
    )
    current = load_bag_info(bag / METADATA_NAME)
    if current != meta["rosbag2_bagfile_information"]:
        changed = True
        if (bag / METADATA_NAME).exists() and not (bag / BEFORE_RECOVER).exists():
            shutil.copyfile(bag / METADATA_NAME, bag / BEFORE_RECOVER)
        write_metadata(bag, meta)
    partial = bag / PARTIAL_DIR
    if partial.is_dir():  # what a killed recorder left: its work dirs and disk reserve
        shutil.rmtree(partial, ignore_errors=True)
        changed = True

    return recover_result(expected, reports, final_scans, counts, salvaged, changed)


def main(argv: list[str] | None = None) -> int:
    """``recover BAG [--json]``: exit 0 complete, 3 repaired with data lost, 1 error."""
    p = OneLineParser(
        prog=PROG,
        description="Repair a bag left by a killed recorder and report what was lost "
        "(exit 0: complete, 3: data lost, 1: error).",
    )
    p.add_argument("bag", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = parse_args(p, argv)
    if isinstance(args, int):  # a usage error or --help
        return args
    return run(PROG, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    result = recover(args.bag)
    if args.json:
        print(json.dumps(result_json(args.bag, result)))
    else:
        print("\n".join(summary_lines(args.bag, result)))
    return EXIT_DATA_LOST if result.data_lost else 0


if __name__ == "__main__":
    sys.exit(main())
