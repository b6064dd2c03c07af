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
   messages and seconds lost, per file and per topic;
4. repairs: the complete records of an unfinished MCAP file are rewritten as a closed
   file in its place (the original is kept beside it as ``*.salvaged``, never
   deleted); ``metadata.yaml`` is written anew (temporary file + rename) from the
   files present, keeping ``custom_data`` (the run's parameters).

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
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.records import Metadata as McapMetadata
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import StoragePlugin, WriterError
from rosbags.rosbag2.metadata import parse_qos

from .errors import BagError
from .metadata import METADATA_NAME, VERSION, FileInfo, TopicSpec, bag_metadata, write_metadata
from .storage import RosbagWriter
from .tool import EXIT_DATA_LOST, OneLineParser, run
from .typestore import make_typestore, msgdef_and_hash
from .writer import PARTIAL_DIR

PROG = "recover"
BEFORE_RECOVER = METADATA_NAME + ".before-recover"
SALVAGED_SUFFIX = ".salvaged"
_WORK_DIR = ".recover"
_INDEX = re.compile(r"_(\d+)\.(mcap|db3)$")
_NS = 1e-9


class FileScan(NamedTuple):
    """What one storage file holds.

    ``complete`` is False when the file was never closed (MCAP: no footer, sqlite3: no
    rosbag2 metadata row); ``readable`` is False when not even its header could be read.
    """

    path: Path
    info: FileInfo
    topics: dict[str, TopicSpec]
    counts: dict[str, int]
    complete: bool
    readable: bool = True


class FileReport(NamedTuple):
    """One storage file: what metadata.yaml listed, what was found, what was lost.

    ``status``: ``ok``, ``missing``, ``empty``, ``unreadable``, ``truncated`` (fewer
    messages than listed), ``unfinished`` (never closed; its tail after the recorder's
    last checkpoint is lost and cannot be counted), ``salvaged`` (a previous recover
    rewrote it from an unfinished file), ``unlisted`` (found, not in metadata.yaml).
    ``lost_messages``/``lost_s`` count what is known to be lost (listed, not found).
    """

    name: str
    status: str
    listed_messages: int | None
    found_messages: int
    lost_messages: int
    lost_s: float
    detail: str


class RecoverResult(NamedTuple):
    """Outcome of ``recover``."""

    files: list[str]  # storage files listed in metadata.yaml now
    message_count: int  # messages in them
    salvaged_messages: int  # messages rewritten from unfinished files by this run
    lost_splits: list[str]  # listed files of which nothing at all is left
    reports: list[FileReport]
    lost_messages: int  # known lost (listed in metadata.yaml, not found)
    lost_s: float
    lost_topics: dict[str, int]  # per topic, known lost
    data_lost: bool  # anything lost, known or not (an unfinished file)
    metadata_checked: bool  # False: no readable metadata.yaml to compare with
    changed: bool  # the bag was modified


class _Expected(NamedTuple):
    """What metadata.yaml said."""

    files: dict[str, FileInfo | None]  # name -> listed info (None: listed, no numbers)
    topic_counts: dict[str, int]
    hashes: dict[str, str]
    custom: dict[str, str]
    storage: str | None
    readable: bool


def _split_index(name: str) -> int:
    m = _INDEX.search(name)
    return int(m.group(1)) if m else -1


# -- reading what metadata.yaml says ---------------------------------------------------


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _load_yaml(path: Path) -> dict[str, Any] | None:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    info = data.get("rosbag2_bagfile_information")
    return info if isinstance(info, dict) else None


def _expected(bag: Path) -> _Expected:
    """What the bag's metadata says (the pre-repair original when there is one)."""
    info = None
    for name in (BEFORE_RECOVER, METADATA_NAME):
        if (bag / name).is_file():
            info = _load_yaml(bag / name)
            if info is not None:
                break
    if info is None:
        return _Expected({}, {}, {}, {}, None, False)
    files: dict[str, FileInfo | None] = {}
    for entry in info.get("files") or []:
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            continue
        name = Path(entry["path"]).name
        count = _int(entry.get("message_count"))
        start = _int((entry.get("starting_time") or {}).get("nanoseconds_since_epoch"))
        duration = _int((entry.get("duration") or {}).get("nanoseconds"))
        ok = None not in (count, start, duration)
        files[name] = FileInfo(name, start, duration, count) if ok else None  # type: ignore[arg-type]
    for path in info.get("relative_file_paths") or []:
        if isinstance(path, str):
            files.setdefault(Path(path).name, None)
    topic_counts: dict[str, int] = {}
    hashes: dict[str, str] = {}
    for t in info.get("topics_with_message_count") or []:
        meta = t.get("topic_metadata") if isinstance(t, dict) else None
        if not isinstance(meta, dict) or not isinstance(meta.get("name"), str):
            continue
        if (count := _int(t.get("message_count"))) is not None:
            topic_counts[meta["name"]] = count
        if isinstance(meta.get("type_description_hash"), str):
            hashes[meta["name"]] = meta["type_description_hash"]
    custom = info.get("custom_data")
    custom = {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}
    storage = info.get("storage_identifier")
    return _Expected(
        files, topic_counts, hashes, custom, storage if isinstance(storage, str) else None, True
    )


# -- scanning storage files -------------------------------------------------------------


def _iter_mcap(path: Path) -> Iterator[Any]:
    """Records of an MCAP file in order, stopping quietly where the file is truncated."""
    with path.open("rb") as f:
        size = max(os.fstat(f.fileno()).st_size, 1)
        reader = StreamReader(f, validate_crcs=True, record_size_limit=size)
        try:
            yield from reader.records
        except (McapError, EOFError, ValueError, OSError, KeyError, IndexError, UnicodeError):
            return  # truncated or damaged from here on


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
    for rec in _iter_mcap(path):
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
    return FileScan(path, info, topics, counts, complete, readable)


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


def _fill_hashes(topics: dict[str, TopicSpec], old: dict[str, str]) -> dict[str, TopicSpec]:
    """Give every topic a type hash: the file's or old metadata.yaml's, else the typestore's."""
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


# -- comparing -------------------------------------------------------------------------


def _span(info: FileInfo, origin: int) -> str:
    a, b = (info.start_ns - origin) * _NS, (info.start_ns + info.duration_ns - origin) * _NS
    return f"{a:.2f}-{b:.2f} s"


def _compare(
    expected: _Expected, scans: dict[str, FileScan], salvaged_before: set[str]
) -> list[FileReport]:
    listed = [i for i in expected.files.values() if i is not None and i.message_count]
    origin = min((i.start_ns for i in listed), default=0)
    reports = []
    names = list(expected.files) + [n for n in scans if n not in expected.files]
    for name in sorted(names, key=lambda n: (_split_index(n), n)):
        want = expected.files.get(name)
        want_n = want.message_count if want is not None else None
        scan = scans.get(name)
        found = scan.info if scan is not None else None
        got = found.message_count if found is not None else 0
        lost = max(0, (want_n or 0) - got)
        lost_s = 0.0
        if want is not None and lost:
            if found is None or got == 0:
                lost_s = want.duration_ns * _NS
            else:
                lost_s = max(
                    0, want.start_ns + want.duration_ns - found.start_ns - found.duration_ns
                )
                lost_s = lost_s * _NS
        unlisted = name not in expected.files and expected.readable
        if scan is None:
            status = "missing"
            detail = f"listed with {want_n} messages" if want_n is not None else "listed"
            if want is not None and want_n:
                detail += f" ({_span(want, origin)})"
        elif not scan.readable:
            status, detail = ("empty" if scan.path.stat().st_size == 0 else "unreadable"), ""
            detail = "no readable record" if status == "unreadable" else "0 bytes"
        elif lost:
            status = "truncated"
            detail = f"{got} of {want_n} listed messages"
            if want is not None:
                detail += f" ({_span(want, origin)} listed, {_span(found, origin)} found)"
            if not scan.complete:
                detail += "; no MCAP footer (cut short, or never closed)"
        elif not scan.complete:
            status = "unfinished"
            end = (found.start_ns + found.duration_ns - origin) * _NS if got else 0.0
            detail = (
                f"never closed (recorder killed or out of disk): {got} messages to {end:.2f} s "
                "kept; what it received after its last checkpoint is lost, count unknown"
            )
        elif name in salvaged_before:
            status = "salvaged"
            detail = "rewritten by an earlier recover from a file that was never closed; "
            detail += "its tail after the recorder's last checkpoint is lost"
        elif unlisted:
            status, detail = "unlisted", ""
        else:
            status, detail = "ok", ""
        if unlisted:
            detail = "; ".join(d for d in (detail, "not in metadata.yaml, added") if d)
        reports.append(FileReport(name, status, want_n, got, lost, lost_s, detail))
    return reports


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
    expected = _expected(bag)
    hashes = dict(expected.hashes)
    paths = _storage_files(bag)
    if not paths:
        raise BagError(f"{bag}: not a bag: no storage file (*.mcap, *.db3) in it")
    try:
        scans = {name: _scan(path, hashes) for name, path in paths.items()}
    except OSError as err:
        raise BagError(f"{bag}: cannot read it: {err.strerror or err}") from None
    usable = {n: s for n, s in scans.items() if s.readable and (s.info.message_count or s.topics)}
    if not usable:
        raise BagError(f"{bag}: no storage file with readable records ({', '.join(sorted(paths))})")
    kinds = {Path(n).suffix for n in usable}
    if len(kinds) > 1:
        raise BagError(f"{bag}: both MCAP and sqlite3 files; not a bag of one storage")
    storage = "sqlite3" if kinds == {".db3"} else "mcap"
    salvaged_before = {p.name[: -len(SALVAGED_SUFFIX)] for p in bag.glob("*" + SALVAGED_SUFFIX)}
    reports = _compare(expected, scans, salvaged_before)

    # repair: rewrite unfinished files, then metadata.yaml
    changed = False
    salvaged = 0
    work = bag / PARTIAL_DIR / _WORK_DIR
    final_scans: list[FileScan] = []
    for name, scan in sorted(usable.items(), key=lambda kv: (_split_index(kv[0]), kv[0])):
        place = bag / name
        if scan.complete:
            if scan.path != place:  # old layout: closed but not yet moved
                scan.path.replace(place)
                changed = True
            final_scans.append(scan._replace(path=place))
            continue
        changed = True
        topics = _fill_hashes(scan.topics, hashes)
        if storage == "sqlite3":
            _finish_db3(scan.path)
            if scan.path != place:
                scan.path.replace(place)
            scan = scan_db3(place)  # what is left after the rollback
        else:
            shutil.rmtree(work, ignore_errors=True)
            try:
                work.mkdir(parents=True)
                out = _rewrite_mcap(scan, topics, work)
                keep = bag / (name + SALVAGED_SUFFIX)
                if not keep.exists():
                    os.link(scan.path, keep)  # the original stays, under another name
                out.replace(place)  # atomically: the place is never empty
                if scan.path != place:
                    scan.path.unlink()
            except OSError as err:
                raise BagError(f"{scan.path}: cannot repair it: {err.strerror or err}") from None
            finally:
                shutil.rmtree(work, ignore_errors=True)
            salvaged += scan.info.message_count
        final_scans.append(scan._replace(path=place, topics=topics, complete=True))

    topics: dict[str, TopicSpec] = {}
    counts: dict[str, int] = {}
    for s in final_scans:
        for name, spec in s.topics.items():
            topics.setdefault(name, spec)
        for name, n in s.counts.items():
            counts[name] = counts.get(name, 0) + n
    topics = _fill_hashes(topics, hashes)
    meta = bag_metadata(
        storage,
        [s.info for s in final_scans],
        [(spec, counts.get(name, 0)) for name, spec in topics.items()],
        expected.custom,
    )
    current = _load_yaml(bag / METADATA_NAME)
    if current != meta["rosbag2_bagfile_information"]:
        changed = True
        if (bag / METADATA_NAME).exists() and not (bag / BEFORE_RECOVER).exists():
            shutil.copyfile(bag / METADATA_NAME, bag / BEFORE_RECOVER)
        write_metadata(bag, meta)
    partial = bag / PARTIAL_DIR
    if partial.is_dir():  # what a killed recorder left: its work dirs and disk reserve
        shutil.rmtree(partial, ignore_errors=True)
        changed = True

    lost_topics = {
        t: n - counts.get(t, 0) for t, n in expected.topic_counts.items() if n > counts.get(t, 0)
    }
    lost_messages = sum(r.lost_messages for r in reports)
    bad = {"missing", "empty", "unreadable", "truncated", "unfinished", "salvaged"}
    return RecoverResult(
        files=[s.info.name for s in final_scans],
        message_count=sum(s.info.message_count for s in final_scans),
        salvaged_messages=salvaged,
        lost_splits=[r.name for r in reports if r.status in {"missing", "empty", "unreadable"}],
        reports=reports,
        lost_messages=lost_messages,
        lost_s=sum(r.lost_s for r in reports),
        lost_topics=lost_topics,
        data_lost=bool(lost_messages or lost_topics or any(r.status in bad for r in reports)),
        metadata_checked=expected.readable,
        changed=changed,
    )


def summary_lines(bag: Path | str, result: RecoverResult) -> list[str]:
    """The report: one line for the bag, then one per file that is not ok."""
    head = f"{bag}: {len(result.files)} file(s), {result.message_count} messages"
    if result.salvaged_messages:
        head += f" ({result.salvaged_messages} salvaged from files without a footer)"
    lost = []
    if result.lost_messages or result.lost_topics:
        text = f"{result.lost_messages} messages ({result.lost_s:.2f} s) listed in metadata.yaml"
        if result.lost_topics:
            per = ", ".join(f"{t} {n}" for t, n in sorted(result.lost_topics.items()))
            text += f" (per topic: {per})"
        lost.append(text)
    if any(r.status in {"unfinished", "salvaged"} for r in result.reports):
        lost.append("what the recorder held after its last checkpoint (count unknown)")
    if any(
        r.status in {"missing", "empty", "unreadable"} and r.listed_messages is None
        for r in result.reports
    ):
        lost.append("files listed without counts")
    if lost:
        head += "; DATA LOST: " + "; ".join(lost)
    elif not result.metadata_checked:
        head += "; no readable metadata.yaml, so what was lost cannot be checked"
    else:
        head += "; nothing lost"
    lines = [head]
    for r in result.reports:
        if r.status != "ok":
            lost = (
                f", lost {r.lost_messages} messages ({r.lost_s:.2f} s)" if r.lost_messages else ""
            )
            lines.append(f"  {r.name}: {r.status}{lost}" + (f": {r.detail}" if r.detail else ""))
    return lines


def main(argv: list[str] | None = None) -> int:
    """``recover BAG [--json]``: exit 0 complete, 3 repaired with data lost, 1 error."""
    p = OneLineParser(
        prog=PROG,
        description="Repair a bag left by a killed recorder and report what was lost "
        "(exit 0: complete, 3: data lost, 1: error).",
    )
    p.add_argument("bag", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    return run(PROG, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    result = recover(args.bag)
    if args.json:
        out = {
            "bag": str(args.bag),
            "files": result.files,
            "message_count": result.message_count,
            "salvaged_messages": result.salvaged_messages,
            "lost_splits": result.lost_splits,
            "lost_messages": result.lost_messages,
            "lost_s": round(result.lost_s, 6),
            "lost_topics": result.lost_topics,
            "data_lost": result.data_lost,
            "metadata_checked": result.metadata_checked,
            "changed": result.changed,
            "reports": [r._asdict() for r in result.reports],
        }
        print(json.dumps(out))
    else:
        print("\n".join(summary_lines(args.bag, result)))
    return EXIT_DATA_LOST if result.data_lost else 0


if __name__ == "__main__":
    sys.exit(main())
