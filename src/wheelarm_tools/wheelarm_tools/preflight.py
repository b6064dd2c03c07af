"""Checks before the work: where the outputs go, and whether memory and disk suffice.

The tools (``wheelarm``, ``report``, ``demo``) refuse a bad request before they compute
anything, in one line (a :class:`~wheelarm_control.errors.WheelarmError`, printed by
``wheelarm_bag.tool.run``), and leave nothing behind when they fail later.

Outputs: a command declares the files it will write into a directory with
:func:`plan_outputs`, which checks, before any work:

* the directory may exist (the files go into it, beside what is there) or not (it is
  made, with its parents, when the first file is written);
* a path that exists and is not a directory, or that lies under a file, is refused;
* a file of the plan that exists already is refused, unless ``force`` (then it is
  replaced); a directory in its place is refused even then;
* a directory on a read-only file system, or one this user cannot write, is refused
  (``os.access`` reports a read-only mount even to root, who ignores permission bits).

``with plan.writing():`` then runs the writes. Each file goes through
:func:`wheelarm_control.files.write_atomic`, so it is complete or absent; if the block
fails (an error, a full disk, Ctrl-C), the files it made and the directories the plan
made are removed again, and an ``OSError`` becomes one ``WheelarmError`` naming the
path. (A file replaced with ``force`` before the failure keeps its new, complete
content.)

Memory: :func:`check_memory` compares an estimate with :func:`available_memory_bytes`
(``MemAvailable`` of ``/proc/meminfo``, bounded by a cgroup limit when there is one).
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from wheelarm_control.errors import WheelarmError

T = TypeVar("T")

__all__ = [
    "OutputPlan",
    "Problems",
    "available_memory_bytes",
    "check_disk",
    "check_memory",
    "check_range",
    "plan_outputs",
    "writable_problem",
]


# ------------------------------------------------------------------ arguments


def check_range(
    option: str,
    value: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``value`` if it is finite and in [lo, hi] (``lo_open``: (lo, hi]), else raise.

    The message names the option, the value and the rule, e.g.
    ``"--duration -1: must be > 0 s"``.
    """
    if lo is not None and hi is not None:
        rule = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    elif lo is not None:
        rule = f"{'>' if lo_open else '>='} {lo:g}"
    elif hi is not None:
        rule = f"<= {hi:g}"
    else:
        rule = "a finite number"
    ok = (
        math.isfinite(value)
        and (lo is None or (value > lo if lo_open else value >= lo))
        and (hi is None or value <= hi)
    )
    if not ok:
        raise WheelarmError(f"{option} {value:g}: must be {rule}{f' {unit}' if unit else ''}")
    return value


class Problems:
    """The argument errors of a command, collected so that all are reported at once.

    ``problems.check(check_range, "--n", 0, 1)`` runs a check and keeps its
    WheelarmError's line instead of raising; :meth:`raise_any` then raises one
    WheelarmError whose one line lists them all (``3 problems: A; B; C``), so a user
    fixes every argument in one go, not one per attempt.
    """

    def __init__(self) -> None:
        self.lines: list[str] = []

    def check(self, check: Callable[..., T], *args: Any, **kwargs: Any) -> T | None:
        """``check(*args, **kwargs)``, or None with its error line kept."""
        try:
            return check(*args, **kwargs)
        except WheelarmError as err:
            self.lines.append(str(err))
            return None

    def add(self, line: str) -> None:
        """Keep one problem, as its line."""
        self.lines.append(line)

    def raise_any(self) -> None:
        """Raise one WheelarmError listing every problem kept (none: return)."""
        if len(self.lines) == 1:
            raise WheelarmError(self.lines[0])
        if self.lines:
            raise WheelarmError(f"{len(self.lines)} problems: " + "; ".join(self.lines))


# ------------------------------------------------------------------ outputs


def writable_problem(directory: Path) -> str | None:
    """Why files cannot be made in the existing ``directory`` (None: they can)."""
    if os.access(directory, os.W_OK | os.X_OK):
        return None
    try:
        if os.statvfs(directory).f_flag & os.ST_RDONLY:
            return "read-only file system"
    except OSError:
        pass
    return "permission denied"


@dataclass(frozen=True)
class OutputPlan:
    """Files a command will write into ``directory``, checked by :func:`plan_outputs`."""

    directory: Path
    names: tuple[str, ...]
    #: The outermost directory the plan makes (None: ``directory`` exists already).
    made: Path | None
    #: Names that exist already (replaced: the plan was made with ``force``).
    replaced: frozenset[str]

    def path(self, name: str) -> Path:
        """``directory / name``; ``name`` must be one of the plan's."""
        if name not in self.names:
            raise ValueError(f"{name!r} is not one of the planned outputs {self.names}")
        return self.directory / name

    def discard(self) -> None:
        """Remove what the plan made: its new files, then its new directories if empty."""
        for name in self.names:
            if name not in self.replaced:
                (self.directory / name).unlink(missing_ok=True)
        if self.made is None:
            return
        d = self.directory
        while True:
            try:
                d.rmdir()
            except OSError:
                return  # not empty (someone else's files) or already gone
            if d == self.made:
                return
            d = d.parent

    @contextmanager
    def writing(self) -> Iterator[OutputPlan]:
        """Run the writes; on any failure :meth:`discard`, and name the path of an OSError."""
        try:
            yield self
        except BaseException as err:
            self.discard()
            if isinstance(err, OSError):
                raise WheelarmError(os_error_line(err, self.directory)) from None
            raise


def os_error_line(err: OSError, directory: Path) -> str:
    """``<path>: <reason>`` of an OSError; a temporary file is named by its directory."""
    where = err.filename
    if where is None or Path(str(where)).name.endswith(".tmp"):
        where = directory
    return f"{where}: {err.strerror or err}"


def plan_outputs(
    directory: Path | str,
    names: Sequence[str] = (),
    *,
    force: bool = False,
    option: str = "--out",
) -> OutputPlan:
    """Check that ``names`` can be written into ``directory``; see the module doc.

    Raises
    ------
    WheelarmError
        ``directory`` is a file or under one, is not writable, or a file of ``names``
        exists already and ``force`` is false (or is a directory).
    """
    d = Path(directory)
    if os.path.lexists(d) and not d.is_dir():
        raise WheelarmError(f"{option} {d}: exists and is not a directory")
    made = None
    existing = d
    while not os.path.lexists(existing):
        made = existing
        existing = existing.parent
    if not existing.is_dir():
        raise WheelarmError(f"{option} {d}: {existing} is not a directory")
    if why := writable_problem(existing):
        raise WheelarmError(f"{option} {d}: cannot write into {existing}: {why}")
    replaced = set()
    for name in names:
        p = d / name
        if not os.path.lexists(p):
            continue
        if p.is_dir() and not p.is_symlink():
            raise WheelarmError(f"{p}: exists and is a directory, not replacing it")
        if not force:
            raise WheelarmError(f"{p}: exists already (--force replaces it)")
        replaced.add(name)
    return OutputPlan(d, tuple(names), made, frozenset(replaced))


# ------------------------------------------------------------------ memory and disk


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def _cgroup_room() -> int | None:
    """Bytes left under this process's cgroup memory limit (v2, else v1); None: no limit."""
    for limit, usage in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        (
            "/sys/fs/cgroup/memory/memory.limit_in_bytes",
            "/sys/fs/cgroup/memory/memory.usage_in_bytes",
        ),
    ):
        try:
            lim = Path(limit).read_text().strip()
            used = int(Path(usage).read_text().strip())
        except (OSError, ValueError):
            continue
        if lim == "max" or not lim.isdigit() or int(lim) >= 1 << 60:
            return None
        return max(0, int(lim) - used)
    return None


def available_memory_bytes() -> int | None:
    """Memory this process can still allocate without swapping, or None if unknown."""
    found = [v for v in (_meminfo_available(), _cgroup_room()) if v is not None]
    return min(found) if found else None


def _size(n: float) -> str:
    for unit, f in (("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= f:
            return f"{n / f:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def check_memory(what: str, estimate_bytes: float) -> None:
    """Refuse (WheelarmError) if ``estimate_bytes`` exceeds the available memory."""
    avail = available_memory_bytes()
    if avail is not None and estimate_bytes > avail:
        raise WheelarmError(
            f"{what} needs about {_size(estimate_bytes)} of memory, "
            f"{_size(avail)} available; not started"
        )


def check_disk(what: str, directory: Path, estimate_bytes: float) -> None:
    """Refuse if ``estimate_bytes`` exceed the free space where ``directory`` would be."""
    d = Path(directory)
    while not d.exists():
        d = d.parent
    try:
        free = shutil.disk_usage(d).free
    except OSError:
        return
    if estimate_bytes > free:
        raise WheelarmError(
            f"{what} needs about {_size(estimate_bytes)} of disk in {d}, "
            f"{_size(free)} free; not started"
        )
