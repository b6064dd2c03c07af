"""Rewrite the ROS 2 wheels' hard-coded builder paths inside the venv (idempotent).

The wheels' exported CMake files name the build machine's Python and numpy
include directories (/opt/python/cp311-cp311/...). CMake then cannot find
Python.h or numpy's headers when building wheelarm_msgs. The fix is made inside
the venv only; nothing outside the project tree is touched.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

import numpy

BUILDER_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILDER_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def main() -> int:
    prefix = Path(sys.prefix)
    replacements = {
        BUILDER_NUMPY_INCLUDE: numpy.get_include(),
        BUILDER_PYTHON_INCLUDE: sysconfig.get_paths()["include"],
    }
    changed = 0
    for path in (prefix / "share").rglob("*.cmake"):
        text = path.read_text(encoding="utf-8", errors="surrogateescape")
        new = text
        for old, repl in replacements.items():
            new = new.replace(old, repl)
        if new != text:
            path.write_text(new, encoding="utf-8", errors="surrogateescape")
            changed += 1
    if changed:
        print(f"fix_cmake_paths: rewrote builder paths in {changed} files", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
