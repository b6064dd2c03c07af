"""A bag proves its integrity: the writer writes every MCAP CRC, and one flipped bit is
reported by recover and refused by every reader (series, report, rerun, player) with the
damaged chunk's time range and topics. Also recover's account of what else goes wrong:
a stray copy, a kill's bound, a garbage metadata.yaml, a full disk."""

from __future__ import annotations

import errno
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from bag_helpers import N_TOPICS, FakeClock, open_writer, serialized, tiny_tmpfs, write_bag
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from wheelarm_bag.errors import BagError
from wheelarm_bag.metadata import METADATA_NAME, read_metadata
from wheelarm_bag.reader import iter_raw, read_messages
from wheelarm_bag.recover import main as recover_main
from wheelarm_bag.recover import recover
from wheelarm_bag.tool import EXIT_DATA_LOST
from wheelarm_bag.writer import PARTIAL_DIR

ORIGIN_NS = 1_000_000_000  # write_bag's first receive time
TOPICS = ("/motor_command", "/controller/state", "/imu/data")


def layout(path: Path) -> dict:
    """Where the regions of a closed MCAP file are (byte offsets), from its summary."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    data = path.read_bytes()
    summary_start = int.from_bytes(data[-8 - 20 : -8 - 12], "little")
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    return {"chunks": chunks, "summary_start": summary_start, "size": len(data)}


def flip(path: Path, offset: int, mask: int = 0x01) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    path.write_bytes(bytes(data))


def middle_chunk(path: Path):
    chunks = layout(path)["chunks"]
    return chunks[len(chunks) // 2]


def messages_in(path: Path, offset: int) -> int:
    """How many messages the chunk record at byte ``offset`` holds."""
    with path.open("rb") as f:
        f.seek(offset)
        reader = StreamReader(f, skip_magic=True, emit_chunks=True)
        chunk = next(iter(reader.records))
    return sum(isinstance(r, Message) for r in breakup_chunk(chunk))


def span(chunk) -> str:
    a = (chunk.message_start_time - ORIGIN_NS) * 1e-9
    b = (chunk.message_end_time - ORIGIN_NS) * 1e-9
    return f"{a:.2f}-{b:.2f} s"


@pytest.mark.slow  # a long bag written and every CRC read back
def test_the_writer_writes_every_mcap_crc(tmp_path):
    """rosbags writes CRC 0 (unchecked) everywhere; each is now the spec's CRC-32, and the
    mcap package's own validating reader accepts the file."""
    bag = tmp_path / "bag"
    write_bag(bag, 600)
    path = bag / "bag_0.mcap"
    crcs = {"chunk": [], "data": [], "summary": []}
    with path.open("rb") as f:
        for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(rec, Chunk):
                crcs["chunk"].append(rec.uncompressed_crc)
            elif isinstance(rec, DataEnd):
                crcs["data"].append(rec.data_section_crc)
            elif isinstance(rec, Footer):
                crcs["summary"].append(rec.summary_crc)
    assert len(crcs["chunk"]) >= 5 and all(crcs["chunk"]), crcs
    assert all(crcs["data"]) and all(crcs["summary"]) and crcs["data"] and crcs["summary"]
    with path.open("rb") as f:
        n = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    assert n == 600 * N_TOPICS
    assert sum(1 for _ in iter_raw(bag)) == n


ROS_ENV_TOOLS = {
    "player": Path(sys.prefix) / "lib" / "wheelarm_bag" / "player",
    "rerun": Path(sys.prefix) / "lib" / "wheelarm_bag" / "rerun",
    "report": Path(sys.prefix) / "lib" / "wheelarm_tools" / "report",
}


def run_tool(tool: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    from bag_helpers import env

    return subprocess.run(
        [str(ROS_ENV_TOOLS[tool]), *args], cwd=cwd, env=env(), capture_output=True, timeout=120
    )


def test_one_flipped_bit_in_a_chunk_is_reported_by_every_tool(tmp_path, capsys):
    bag = tmp_path / "bag"
    write_bag(bag, 600)  # 6 s at 100 Hz, chunks of 0.5 s (one per checkpoint)
    path = bag / "bag_0.mcap"
    chunk = middle_chunk(path)
    in_chunk = messages_in(path, chunk.chunk_start_offset)
    flip(path, chunk.chunk_start_offset + chunk.chunk_length // 2)
    where = span(chunk)

    # the readers refuse it, naming the damage and recover
    for read in (lambda: list(iter_raw(bag)), lambda: read_messages(bag, ["/motor_command"])):
        with pytest.raises(BagError, match="damaged") as info:
            read()
        text = str(info.value)
        assert where in text and all(t in text for t in TOPICS) and "recover" in text, text
        assert f"{in_chunk} messages" in text, text
    for tool, args in {
        "player": [str(bag)],
        "rerun": [str(bag), "--json"],
        "report": [str(bag), "-o", str(tmp_path / "report")],
    }.items():
        proc = run_tool(tool, args, tmp_path)
        err = proc.stderr.decode(errors="replace")
        assert proc.returncode == 1, (tool, proc.returncode, err)
        assert "Traceback" not in err and "internal error" not in err, (tool, err)
        assert "damaged" in err and where in err and "/motor_command" in err, (tool, err)
    assert not (tmp_path / "report").exists()

    # recover: says what is lost, keeps every intact chunk, keeps the original
    assert recover_main([str(bag), "--json"]) == EXIT_DATA_LOST
    out = json.loads(capsys.readouterr().out)
    (report,) = out["reports"]
    assert report["status"] == "damaged" and where in report["detail"]
    assert out["lost_messages"] == report["lost_messages"] == in_chunk
    assert out["lost_s"] == pytest.approx(
        (chunk.message_end_time - chunk.message_start_time) * 1e-9
    )
    assert set(out["lost_topics"]) >= set(TOPICS)
    assert out["message_count"] == 600 * N_TOPICS - in_chunk
    kept = [r.timestamp_ns for r in iter_raw(bag)]  # the repaired bag reads
    assert len(kept) == out["message_count"]
    assert not any(chunk.message_start_time < t < chunk.message_end_time for t in kept)
    assert (bag / "bag_0.mcap.damaged").is_file()
    again = recover(bag)  # the same account from the kept original
    assert again.lost_messages == in_chunk and again.data_lost
    assert again.reports[0].status == "damaged"


def _regions(path: Path) -> dict[str, int]:
    """One byte in each region of a closed MCAP file, by what covers it."""
    lay = layout(path)
    chunk = lay["chunks"][len(lay["chunks"]) // 2]
    index_at = min(chunk.message_index_offsets.values())
    s = lay["summary_start"]
    return {
        "header": 8 + 9 + 4 + 1,  # the profile string of the Header record
        "chunk records": chunk.chunk_start_offset + chunk.chunk_length // 2,
        "chunk header": chunk.chunk_start_offset + 9 + 3,  # message_start_time
        "message index": index_at + 9 + 2 + 4 + 8 + 3,  # an entry's offset
        "data end": s - 2,  # its CRC
        "summary": s + 40,
        "footer": lay["size"] - 8 - 20 + 2,  # summary_start
    }


REGIONS = [
    "header", "chunk records", "chunk header", "message index", "data end", "summary", "footer"
]  # fmt: skip


@pytest.mark.parametrize("region", REGIONS)
def test_one_flipped_byte_in_each_region_is_reported(tmp_path, region):
    bag = tmp_path / "bag"
    write_bag(bag, 300)
    path = bag / "bag_0.mcap"
    # a bit of ASCII in the header (0xFF there is not UTF-8: the file would not parse)
    flip(path, _regions(path)[region], 0x01 if region == "header" else 0xFF)
    with pytest.raises(BagError, match="damaged"):
        list(iter_raw(bag))
    result = recover(bag)
    (report,) = result.reports
    assert report.status in {"damaged", "repaired"}, report
    if region in {"summary", "footer"}:  # only the index of the data: rebuilt
        assert report.status == "repaired" and not result.data_lost
    else:
        assert result.data_lost
    if region == "chunk records":
        assert report.lost_messages > 0
    assert sum(1 for _ in iter_raw(bag)) == result.message_count  # readable again


def test_a_broken_record_loses_only_its_chunk(tmp_path):
    """A flipped byte in a chunk's record length: the records cannot be read on from
    there, but the summary's chunk index finds every chunk after it, so only that chunk
    is lost, and it is reported with its time range (not as a truncated tail)."""
    bag = tmp_path / "bag"
    write_bag(bag, 600)
    path = bag / "bag_0.mcap"
    chunk = middle_chunk(path)
    in_chunk = messages_in(path, chunk.chunk_start_offset)
    flip(path, chunk.chunk_start_offset + 1 + 5, 0xFF)  # its length: 2**40 bytes more
    with pytest.raises(BagError, match="damaged"):
        list(iter_raw(bag))
    result = recover(bag)
    (report,) = result.reports
    assert report.status == "damaged" and span(chunk) in report.detail, report
    assert result.lost_messages == in_chunk
    assert result.lost_s == pytest.approx(
        (chunk.message_end_time - chunk.message_start_time) * 1e-9
    )
    kept = [r.timestamp_ns for r in iter_raw(bag)]
    assert len(kept) == result.message_count == 600 * N_TOPICS - in_chunk
    assert max(kept) == ORIGIN_NS + 599 * 10_000_000  # the chunks after it are kept


def test_recover_ignores_a_stray_copy_of_the_bags_file(tmp_path):
    """A copy of bag_0.mcap, under another name or as the next split: not part of the
    bag (no message counted twice), left where it is."""
    bag = tmp_path / "bag"
    write_bag(bag, 100)
    before = (bag / METADATA_NAME).read_text()
    shutil.copy(bag / "bag_0.mcap", bag / "copy of bag_0.mcap")
    shutil.copy(bag / "bag_0.mcap", bag / "bag_1.mcap")
    result = recover(bag)
    assert result.files == ["bag_0.mcap"] and result.message_count == 100 * N_TOPICS
    assert not result.data_lost and not result.changed
    statuses = {r.name: r.status for r in result.reports}
    assert statuses == {
        "bag_0.mcap": "ok",
        "bag_1.mcap": "ignored",
        "copy of bag_0.mcap": "ignored",
    }
    assert (bag / METADATA_NAME).read_text() == before
    assert (bag / "bag_1.mcap").is_file() and (bag / "copy of bag_0.mcap").is_file()


def test_recover_bounds_what_a_kill_lost(tmp_path, capsys):
    """A SIGKILL loses what came after the last checkpoint: recover cannot count it, but
    bounds it from the recorder's own record (its checkpoint period, and the most
    messages it took between two checkpoints)."""
    bag, killed = tmp_path / "bag", tmp_path / "killed"
    write_bag(bag, 249, close=False, snapshot=killed)  # the last checkpoint at 2.0 s
    written = 249 * N_TOPICS
    assert recover_main([str(killed), "--json"]) == EXIT_DATA_LOST
    out = json.loads(capsys.readouterr().out)
    lost = written - out["message_count"]
    assert out["data_lost"] and out["lost_messages"] == 0  # known lost: none
    assert 0 < lost <= out["lost_messages_max"] <= 50 * N_TOPICS + 1  # one period at 100 Hz
    assert out["lost_s_max"] == pytest.approx(0.5)  # the checkpoint period (wall time)


def test_recover_agrees_with_the_recorders_drop_count(tmp_path, monkeypatch):
    """A full disk: the writer closes the bag at its last checkpoint and counts what it
    dropped; recover reports that count, not "nothing lost"."""
    from bag_helpers import fail_after

    bag = tmp_path / "bag"
    fail_after(monkeypatch, 4)
    clock = FakeClock()
    writer, idx = open_writer(bag, clock=clock)
    with pytest.raises(BagError):
        for i, step in enumerate(serialized(300)):
            clock.t = i * 0.01
            for topic, data in step:
                writer.write(idx[topic], ORIGIN_NS + i * 10_000_000, data)
    writer.abort()
    assert writer.dropped > 0
    monkeypatch.undo()
    result = recover(bag)
    assert result.data_lost and result.dropped_messages == writer.dropped
    assert result.lost_messages >= writer.dropped


@pytest.mark.parametrize(
    "garbage",
    [
        "rosbag2_bagfile_information: {files: 5, relative_file_paths: 7, "
        "topics_with_message_count: 3, starting_time: 2}",
        "rosbag2_bagfile_information: [1, 2]",
        "files: [a, b]",
        "- 1\n- 2\n",
    ],
)
def test_a_garbage_metadata_yaml_is_one_sentence(tmp_path, garbage, capsys):
    bag = tmp_path / "bag"
    write_bag(bag, 20)
    (bag / METADATA_NAME).write_text(garbage)
    with pytest.raises(BagError, match=r"not rosbag2 metadata.*recover"):
        list(iter_raw(bag))
    assert recover_main([str(bag)]) in (0, EXIT_DATA_LOST)
    captured = capsys.readouterr()
    assert "internal error" not in captured.err and "Error" not in captured.err, captured.err
    assert read_metadata(bag)["rosbag2_bagfile_information"]["message_count"] == 20 * N_TOPICS


def _fill(fs: Path) -> None:
    """Fill the file system ``fs`` to the last block."""
    with (fs / "filler").open("wb", buffering=0) as f:
        for block in (1 << 16, 512):
            try:
                while True:
                    f.write(b"\0" * block)
            except OSError as err:
                assert err.errno == errno.ENOSPC


@pytest.mark.slow  # bags that fill a disk
@pytest.mark.parametrize("steps", [100, 900])
def test_recover_on_a_full_disk_leaves_no_partial_dir(tmp_path, steps):
    """A killed recorder's bag on a full disk: recover uses the recorder's disk reserve
    for the rewrite (a small bag fits); if even that is too small it fails in one
    sentence, leaves the bag as it was and no empty .partial/ behind."""
    with tiny_tmpfs(tmp_path / "tiny", "4m") as fs:
        bag = fs / "bag"
        writer = write_bag(bag, steps, close=False)
        assert (bag / PARTIAL_DIR).is_dir()
        _fill(fs)
        listed = read_metadata(bag)["rosbag2_bagfile_information"]["message_count"]
        try:
            result = recover(bag)
        except BagError as err:
            assert steps == 900, err
            assert "space" in str(err).lower(), err
            assert read_metadata(bag)["rosbag2_bagfile_information"]["message_count"] == listed
        else:
            assert steps == 100 and result.message_count >= listed
            assert sum(1 for _ in iter_raw(bag)) == result.message_count
        assert not (bag / PARTIAL_DIR).exists()
        writer.abort()  # (the test's own writer; the bag was judged above)
