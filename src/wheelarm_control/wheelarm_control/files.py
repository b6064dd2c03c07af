"""Output files written whole or not at all.

Every output of the stack (figures, time series, summaries, bag metadata) goes
through :func:`write_atomic`: the bytes go to a temporary file beside the target,
which is then renamed over it, so a reader or a crash never sees half a file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["FILE_MODE", "write_atomic", "write_text_atomic"]

#: Mode of the files written (mkstemp creates 0600; outputs are meant to be shared).
FILE_MODE = 0o644


def write_atomic(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``.

    Parent directories are created. On any error the temporary file is removed and
    ``path`` is left as it was. The final file has mode :data:`FILE_MODE`.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            os.fchmod(fh.fileno(), FILE_MODE)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`write_atomic`."""
    data = text.encode("utf-8")
    return write_atomic(path, lambda fh: fh.write(data))
