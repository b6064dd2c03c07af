"""Outputs are written whole or not at all, readable by others."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest

from wheelarm_control.files import FILE_MODE, write_atomic, write_text_atomic


def test_text_lands_whole_with_the_shared_mode(tmp_path: Path) -> None:
    out = write_text_atomic(tmp_path / "sub" / "summary.json", '{"ok": true}\n')
    assert out.read_text(encoding="utf-8") == '{"ok": true}\n'
    assert stat.S_IMODE(out.stat().st_mode) == FILE_MODE == 0o644
    assert [p.name for p in out.parent.iterdir()] == ["summary.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "figure.png"
    target.write_bytes(b"old")

    def fail(fh) -> None:
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(target, fail)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]
