"""What ``recover`` reports: what metadata.yaml listed against what the files hold.

The recorder's ``metadata.yaml`` lists every storage file with what it held at the last
checkpoint (after a first repair, the original is kept as ``metadata.yaml.before-recover``
and read in its place). :func:`read_expected` reads it; :func:`compare_files` sets it
against the scans of the files found (:class:`FileScan`, made by ``recover``) and gives one
:class:`FileReport` per file, ``ok`` or ``missing``, ``empty``, ``unreadable``,
``truncated``, ``unfinished``, ``salvaged``, ``unlisted``, with the messages and seconds
known to be lost; :func:`recover_result` adds them up, per topic too, into the
:class:`RecoverResult`; :func:`summary_lines` and :func:`result_json` are its text and
JSON forms (``recover BAG [--json]``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from .integrity import Damage
from .metadata import (
    CHECKPOINT_MESSAGES_KEY,
    DROPPED_KEY,
    FLUSH_PERIOD_KEY,
    METADATA_NAME,
    FileInfo,
    TopicSpec,
)

__all__ = [
    "BEFORE_RECOVER",
    "Expected",
    "FileReport",
    "FileScan",
    "RecoverResult",
    "compare_files",
    "load_bag_info",
    "read_expected",
    "recover_result",
    "result_json",
    "split_index",
    "summary_lines",
]

BEFORE_RECOVER = METADATA_NAME + ".before-recover"
_INDEX = re.compile(r"_(\d+)\.(mcap|db3)$")
_NS = 1e-9


class FileScan(NamedTuple):
    """What one storage file holds.

    ``complete`` is False when the file was never closed (MCAP: no footer, sqlite3: no
    rosbag2 metadata row); ``readable`` is False when not even its header could be read;
    ``damage``: the regions whose CRC does not match (``info`` and ``counts`` hold the
    intact chunks only).
    """

    path: Path
    info: FileInfo
    topics: dict[str, TopicSpec]
    counts: dict[str, int]
    complete: bool
    readable: bool = True
    damage: tuple[Damage, ...] = ()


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
    """Outcome of ``recover``.

    ``lost_messages``/``lost_s`` are what is known to be lost; ``lost_messages_max``/
    ``lost_s_max`` bound it, the tail a hard kill took included (the most messages the
    recorder took between two checkpoints, and its checkpoint period of wall time, per
    unfinished file); None when the bag does not record them (an older recorder).
    """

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
    lost_messages_max: int | None = None
    lost_s_max: float | None = None
    dropped_messages: int = 0  # the recorder's own count of what it could not store


class Expected(NamedTuple):
    """What metadata.yaml said."""

    files: dict[str, FileInfo | None]  # name -> listed info (None: listed, no numbers)
    topic_counts: dict[str, int]
    hashes: dict[str, str]
    custom: dict[str, str]
    storage: str | None
    readable: bool


def split_index(name: str) -> int:
    """The split index of a storage file name (``<bag>_3.mcap`` -> 3; -1 for none)."""
    m = _INDEX.search(name)
    return int(m.group(1)) if m else -1


# -- reading what metadata.yaml says ---------------------------------------------------


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _list(value: Any) -> list[Any]:
    """``value`` if it is a list (a garbage metadata.yaml may hold anything), else []."""
    return value if isinstance(value, list) else []


def _dict(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def load_bag_info(path: Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of a metadata.yaml; None if unreadable."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    info = data.get("rosbag2_bagfile_information")
    return info if isinstance(info, dict) else None


def read_expected(bag: Path) -> Expected:
    """What the bag's metadata says (the pre-repair original when there is one)."""
    info = None
    for name in (BEFORE_RECOVER, METADATA_NAME):
        if (bag / name).is_file():
            info = load_bag_info(bag / name)
            if info is not None:
                break
    if info is None:
        return Expected({}, {}, {}, {}, None, False)
    files: dict[str, FileInfo | None] = {}
    for entry in _list(info.get("files")):
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            continue
        name = Path(entry["path"]).name
        count = _int(entry.get("message_count"))
        start = _int(_dict(entry.get("starting_time")).get("nanoseconds_since_epoch"))
        duration = _int(_dict(entry.get("duration")).get("nanoseconds"))
        ok = None not in (count, start, duration)
        files[name] = FileInfo(name, start, duration, count) if ok else None  # type: ignore[arg-type]
    for path in _list(info.get("relative_file_paths")):
        if isinstance(path, str):
            files.setdefault(Path(path).name, None)
    topic_counts: dict[str, int] = {}
    hashes: dict[str, str] = {}
    for t in _list(info.get("topics_with_message_count")):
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
    return Expected(
        files, topic_counts, hashes, custom, storage if isinstance(storage, str) else None, True
    )


# -- comparing -------------------------------------------------------------------------


def _span(info: FileInfo, origin: int) -> str:
    a, b = (info.start_ns - origin) * _NS, (info.start_ns + info.duration_ns - origin) * _NS
    return f"{a:.2f}-{b:.2f} s"


def compare_files(
    expected: Expected,
    scans: dict[str, FileScan],
    salvaged_before: set[str],
    ignored: dict[str, str] | None = None,
    damaged_before: dict[str, tuple[Damage, ...]] | None = None,
) -> list[FileReport]:
    """One report per file, listed or found, in split order (see :class:`FileReport`).

    ``ignored``: files found that are not part of the bag (name -> why);
    ``damaged_before``: files an earlier recover rewrote without their damage (name ->
    the damage its kept original shows).
    """
    ignored = ignored or {}
    damaged_before = damaged_before or {}
    listed = [i for i in expected.files.values() if i is not None and i.message_count]
    origin = min((i.start_ns for i in listed), default=0)
    if not listed:
        origin = min((s.info.start_ns for s in scans.values() if s.info.message_count), default=0)
    reports = []
    names = list(expected.files) + [n for n in scans if n not in expected.files]
    for name in sorted(names, key=lambda n: (split_index(n), n)):
        if name in ignored:
            detail = f"{ignored[name]}; left as it is, not part of the bag"
            got = scans[name].info.message_count
            reports.append(FileReport(name, "ignored", None, got, 0, 0.0, detail))
            continue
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
        elif not scan.readable and unlisted and scan.path.stat().st_size == 0:
            # a split the recorder was creating when it was killed (before its header
            # reached the file): like a header-only file, unfinished, not a lost split
            status = "unfinished"
            detail = (
                "0 bytes: being created when the recorder was killed; what it received "
                "for it is lost, count unknown"
            )
        elif not scan.readable:
            status, detail = ("empty" if scan.path.stat().st_size == 0 else "unreadable"), ""
            detail = "no readable record" if status == "unreadable" else "0 bytes"
        elif scan.damage or name in damaged_before:
            damage = scan.damage or damaged_before[name]
            lossy = any(d.region != "summary" for d in damage)
            status = "damaged" if lossy else "repaired"
            chunks = [d for d in damage if d.region == "chunk"]
            if name not in damaged_before:  # this scan skipped the damaged chunks
                lost = max(lost, sum(d.messages or 0 for d in chunks))
            lost_s += sum(d.end_ns - d.start_ns for d in chunks if d.end_ns) * _NS
            detail = "; ".join(d.describe(origin, with_file=False) for d in damage)
            if name in damaged_before:
                detail = "rewritten by an earlier recover without: " + detail
            elif lossy:
                detail += "; rewritten without it, the original kept"
            else:
                detail += "; summary rebuilt, no message lost"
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
                "kept; what it received after its last checkpoint is lost (at most one "
                "checkpoint period)"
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
            kept = scan is not None and scan.readable and (got or scan.topics)
            note = "not in metadata.yaml, added" if kept else "not in metadata.yaml"
            detail = "; ".join(d for d in (detail, note) if d)
        reports.append(FileReport(name, status, want_n, got, lost, lost_s, detail))
    return reports


def recover_result(
    expected: Expected,
    reports: list[FileReport],
    final_scans: list[FileScan],
    counts: dict[str, int],
    salvaged: int,
    changed: bool,
) -> RecoverResult:
    """The result of ``recover``: the files it left (``final_scans``, their messages per
    topic ``counts``), the reports of :func:`compare_files`, and what was lost in all."""
    lost_topics = {
        t: n - counts.get(t, 0) for t, n in expected.topic_counts.items() if n > counts.get(t, 0)
    }
    dropped = _custom_int(expected.custom, DROPPED_KEY) or 0
    lost_messages = sum(r.lost_messages for r in reports) + dropped
    lost_s = sum(r.lost_s for r in reports)
    bad = {"missing", "empty", "unreadable", "truncated", "unfinished", "salvaged", "damaged"}
    # a hard kill's tail: at most one checkpoint period's messages per unfinished file
    tails = sum(r.status in {"unfinished", "salvaged"} for r in reports)
    per_cp = _custom_int(expected.custom, CHECKPOINT_MESSAGES_KEY)
    period_s = _custom_float(expected.custom, FLUSH_PERIOD_KEY)
    unknown = any(
        r.status in {"missing", "empty", "unreadable"} and r.listed_messages is None
        for r in reports
    )
    lost_max: int | None = None
    lost_s_max: float | None = None
    if not unknown and (per_cp is not None or not tails):
        lost_max = lost_messages + tails * (per_cp or 0)
    if not unknown and (period_s is not None or not (tails or dropped)):
        lost_s_max = lost_s + (tails + bool(dropped)) * (period_s or 0.0)
    return RecoverResult(
        files=[s.info.name for s in final_scans],
        message_count=sum(s.info.message_count for s in final_scans),
        salvaged_messages=salvaged,
        lost_splits=[r.name for r in reports if r.status in {"missing", "empty", "unreadable"}],
        reports=reports,
        lost_messages=lost_messages,
        lost_s=lost_s,
        lost_topics=lost_topics,
        data_lost=bool(lost_messages or lost_topics or any(r.status in bad for r in reports)),
        metadata_checked=expected.readable,
        changed=changed,
        lost_messages_max=lost_max,
        lost_s_max=lost_s_max,
        dropped_messages=dropped,
    )


def _custom_int(custom: dict[str, str], key: str) -> int | None:
    try:
        value = int(custom[key])
    except (KeyError, ValueError):
        return None
    return value if value >= 0 else None


def _custom_float(custom: dict[str, str], key: str) -> float | None:
    try:
        value = float(custom[key])
    except (KeyError, ValueError):
        return None
    return value if value > 0 and value < float("inf") else None


def summary_lines(bag: Path | str, result: RecoverResult) -> list[str]:
    """The report: one line for the bag, then one per file that is not ok."""
    head = f"{bag}: {len(result.files)} file(s), {result.message_count} messages"
    if result.salvaged_messages:
        head += f" ({result.salvaged_messages} salvaged from files without a footer)"
    lost = []
    listed_lost = result.lost_messages - result.dropped_messages
    if listed_lost or result.lost_topics:
        text = f"{listed_lost} messages ({result.lost_s:.2f} s) listed in metadata.yaml"
        if result.lost_topics:
            per = ", ".join(f"{t} {n}" for t, n in sorted(result.lost_topics.items()))
            text += f" (per topic: {per})"
        lost.append(text)
    if result.dropped_messages:
        lost.append(
            f"the last {result.dropped_messages} messages the recorder took, which it "
            "could not store (it counted them; e.g. the disk filled up)"
        )
    if any(r.status == "damaged" for r in result.reports):
        lost.append("damaged chunks (CRC mismatch)")
    if any(r.status in {"unfinished", "salvaged"} for r in result.reports):
        lost.append("what the recorder held after its last checkpoint")
    if any(
        r.status in {"missing", "empty", "unreadable"} and r.listed_messages is None
        for r in result.reports
    ):
        lost.append("files listed without counts")
    if lost:
        head += "; DATA LOST: " + "; ".join(lost)
        if result.lost_messages_max is not None and result.lost_s_max is not None:
            head += (
                f"; in all at most {result.lost_messages_max} messages, at most "
                f"{result.lost_s_max:.2f} s (a hard kill's tail: one checkpoint period of "
                "wall time)"
            )
        else:
            head += "; no upper bound (the bag does not record the recorder's checkpoints)"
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


def result_json(bag: Path | str, result: RecoverResult) -> dict[str, Any]:
    """The JSON form of the report (``recover BAG --json``)."""
    return {
        "bag": str(bag),
        "files": result.files,
        "message_count": result.message_count,
        "salvaged_messages": result.salvaged_messages,
        "lost_splits": result.lost_splits,
        "lost_messages": result.lost_messages,
        "lost_s": round(result.lost_s, 6),
        "lost_topics": result.lost_topics,
        "lost_messages_max": result.lost_messages_max,
        "lost_s_max": None if result.lost_s_max is None else round(result.lost_s_max, 6),
        "dropped_messages": result.dropped_messages,
        "data_lost": result.data_lost,
        "metadata_checked": result.metadata_checked,
        "changed": result.changed,
        "reports": [r._asdict() for r in result.reports],
    }
