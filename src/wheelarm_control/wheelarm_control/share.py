"""Where the stack's installed data lives: ``<prefix>/share/<package>/...``.

One lookup for the parameter files and the message definitions, in the order a
ROS 2 user expects: the ament index (``AMENT_PREFIX_PATH``, a colcon install or
/opt/ros), then this Python's prefix (the venv is the ament prefix on machines
without apt ROS), then the source tree (``src/<package>/``) for a checkout.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import WheelarmError

__all__ = ["config_file", "share_path"]

#: src/ of a source checkout (this file is src/wheelarm_control/wheelarm_control/share.py).
_SRC_DIR = Path(__file__).resolve().parents[2]


def _candidates(package: str) -> list[Path]:
    """The share directories of ``package``, most specific first."""
    found = []
    try:
        from ament_index_python.packages import get_package_share_directory

        found.append(Path(get_package_share_directory(package)))
    except (ImportError, LookupError, OSError, ValueError):
        pass  # not in the ament index (or no AMENT_PREFIX_PATH): try the prefix and src/
    found.append(Path(sys.prefix) / "share" / package)
    found.append(_SRC_DIR / package)
    return found


def share_path(package: str, relative: str) -> Path:
    """The first existing ``<share of package>/<relative>`` (a file or a directory).

    Raises
    ------
    WheelarmError
        It exists nowhere; the message lists where it was looked for.
    """
    tried = [base / relative for base in _candidates(package)]
    for path in tried:
        if path.exists():
            return path
    raise WheelarmError(f"{package}/{relative}: not found in {[str(p) for p in tried]}")


def config_file(name: str, package: str = "wheelarm_control") -> Path:
    """An installed parameter file, e.g. ``config_file("robot.yaml")``."""
    return share_path(package, f"config/{name}")
