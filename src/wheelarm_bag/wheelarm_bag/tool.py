"""What the bag tools (recorder, player, recover) share at their command-line boundary.

A user error is one line on stderr (``<tool>: error: <what is wrong>``) and a non-zero
exit, never a traceback: argparse's usage block is replaced by one line, a
``WheelarmError`` (``BagError``, ``ParamError``, ...) is printed as it is, an ``OSError``
that reached the top as its path and reason, and anything unexpected is reported as an
internal error in one line too (``WHEELARM_DEBUG=1`` re-raises it, with its traceback).
The wheelarm_tools commands (``wheelarm``, ``report``, ``demo``) use the same helpers.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import NoReturn

from wheelarm_control.errors import WheelarmError

#: Exit codes: 0 done, 1 error (nothing done, or stopped by it), 2 usage error;
#: ``recover`` also exits with DATA_LOST when it repaired a bag that had lost data.
EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_DATA_LOST = 3


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``prog: error: ...``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def parse_args(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace | int:
    """``parser.parse_args(argv)``, or the exit code of a usage error or of ``--help``.

    argparse ends the process (SystemExit) there; a tool's ``main(argv)`` returns the code
    instead and only its executable exits, so a test can call main in its own process.
    """
    try:
        return parser.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE


@contextmanager
def held_stderr() -> Iterator[None]:
    """Hold back what C code (rcl's logging) writes to stderr during the block.

    If the block raises, what was held is dropped: the error is reported in one line,
    and rcl's own ``[WARN]`` lines about the same bad argument would make it several.
    Otherwise it is passed on to stderr unchanged.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                if text := held.read():
                    sys.stderr.write(text.decode("utf-8", errors="replace"))


def fail(prog: str, message: str, code: int = EXIT_ERROR) -> int:
    """Print ``prog: error: message`` as one line on stderr; return ``code``."""
    one_line = " ".join(str(message).split())
    print(f"{prog}: error: {one_line}", file=sys.stderr)
    return code


def run(prog: str, body: Callable[[], int]) -> int:
    """Call ``body()``; turn a WheelarmError, an OSError or anything else into one stderr line."""
    try:
        return body()
    except WheelarmError as err:
        return fail(prog, str(err))
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        return fail(prog, f"{where}{err.strerror or err}")
    except Stopped as err:
        if err.signum == signal.SIGINT:
            return fail(prog, "interrupted", 128 + err.signum)
        return fail(prog, f"stopped by {signal.Signals(err.signum).name}", 128 + err.signum)
    except KeyboardInterrupt:
        return fail(prog, "interrupted", 130)
    except Exception as err:
        if os.environ.get("WHEELARM_DEBUG"):
            raise
        return fail(
            prog, f"internal error: {type(err).__name__}: {err} (WHEELARM_DEBUG=1 shows more)"
        )


class Stopped(KeyboardInterrupt):
    """A stop signal (SIGINT or SIGTERM) in the main thread; ``run`` exits 128 + signum."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextmanager
def stop_signals_raise() -> Iterator[None]:
    """Inside the block, SIGINT and SIGTERM raise :class:`Stopped` in the main thread, so
    ``with`` blocks (a process pool, a dask cluster) close on the way out; the default
    SIGTERM would end the process at once and leave its workers running. The previous
    handlers come back after it; outside the main thread nothing is changed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_signal(signum: int, _frame: object) -> None:
        raise Stopped(signum)

    saved = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def ros_tool_main(
    prog: str,
    argv: list[str] | None,
    build_parser: Callable[[], argparse.ArgumentParser],
    body: Callable[[argparse.Namespace, list[str]], int],
) -> int:
    """A ROS tool's entry: its own arguments parsed apart from ``--ros-args``, then
    ``body(args, whole command line)`` under :func:`run` (one line per error)."""
    import rclpy

    args_all = sys.argv if argv is None else [prog, *argv]
    try:
        with held_stderr():
            own_args = rclpy.utilities.remove_ros_args(args_all)[1:]
    except Exception as err:  # rclpy's RCLInvalidROSArgsError
        return fail(prog, f"--ros-args: {err}", EXIT_USAGE)
    args = parse_args(build_parser(), own_args)
    if isinstance(args, int):
        return args
    return run(prog, lambda: body(args, args_all))


def stop_on_signals() -> dict[str, int]:
    """SIGINT and SIGTERM set ``stop["signal"]`` (the tool then closes cleanly)."""
    stop = {"signal": 0}

    def on_signal(signum: int, _frame: object) -> None:
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop


class Interrupts:
    """SIGINT and SIGTERM as Ctrl-C (KeyboardInterrupt), held back inside :meth:`held`.

    A stop signal that comes while a child process is being started would otherwise
    leave ``Popen`` before its caller has the child, which then outlives the tool.
    """

    def __init__(self) -> None:
        self._depth = 0
        self._pending = False

    def install(self) -> None:
        """Handle SIGINT and SIGTERM (main thread only; else ``ValueError``)."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, _signum: int, _frame: object) -> None:
        if self._depth:
            self._pending = True
            return
        raise KeyboardInterrupt

    @contextmanager
    def held(self) -> Iterator[None]:
        """A stop signal during the block is raised at its end."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if not self._depth and self._pending:
                self._pending = False
                raise KeyboardInterrupt
