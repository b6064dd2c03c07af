"""How the stack's node executables run: their own arguments, the executor, and a
spin loop that ends on SIGINT or SIGTERM without tearing the context down first.

Shared by ``controller`` and ``simulator`` (and usable by any other node of the
stack), so both shut down the same way: the node still gets to command zero
current after the signal.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
from collections.abc import Callable
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.utilities import remove_ros_args

__all__ = [
    "EXECUTORS",
    "default_executor",
    "make_executor",
    "parse_node_args",
    "rcl_message",
    "run_node",
    "spin_until_signal",
]

#: The executors a node executable can run on, both single-threaded (no locks needed).
EXECUTORS = ("events", "single")


def default_executor() -> str:
    """``$WHEELARM_EXECUTOR`` if set, else ``events``.

    rclpy's EventsExecutor (experimental in Jazzy) costs far less per callback than the
    SingleThreadedExecutor, which rebuilds its wait set on every pass: the two-process
    lockstep loop runs at about 20x real time on it against about 14x. The whole test
    suite runs on it; ``single`` stays available.
    """
    kind = os.environ.get("WHEELARM_EXECUTOR", "events")
    if kind not in EXECUTORS:
        raise ValueError(f"WHEELARM_EXECUTOR = {kind!r}: must be one of {EXECUTORS}")
    return kind


def parse_node_args(prog: str, argv: list[str] | None) -> argparse.Namespace:
    """Parse the non-ROS arguments of a node executable (``--executor``)."""
    parser = argparse.ArgumentParser(prog=prog, description="(ROS arguments go after --ros-args)")
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default=default_executor(),
        help="events: rclpy's EventsExecutor (experimental in Jazzy; one thread, far less "
        "overhead per callback: about 1.5x the lockstep speed); single: rclpy's "
        "SingleThreadedExecutor. Default: $WHEELARM_EXECUTOR, else events.",
    )
    return parser.parse_args(remove_ros_args(sys.argv if argv is None else argv)[1:])


def make_executor(kind: str, context: Any = None) -> Any:
    """A single-threaded executor: ``single`` (SingleThreadedExecutor) or ``events``."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_signal(executor: Any, done: Any = None) -> str | None:
    """Spin until SIGINT/SIGTERM or ``done()`` is true; return the signal's name or None.

    rclpy must be initialised with ``SignalHandlerOptions.NO``: the context then stays
    valid after the signal, so the caller can still command zero current before it
    shuts down. ``spin_once`` with a timeout keeps the Python handlers responsive
    (and avoids the experimental EventsExecutor's ``spin()``).
    """
    requested: list[int] = []

    def handler(signum: int, frame: Any) -> None:
        requested.append(signum)

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not requested and (done is None or not done()):
            executor.spin_once(timeout_sec=0.1)
    finally:
        for sig, prev in old.items():
            signal.signal(sig, prev)
    return signal.Signals(requested[0]).name if requested else None


def run_node(
    prog: str,
    argv: list[str] | None,
    make_node: Callable[[], Any],
    done: Callable[[Any], bool] | None = None,
    on_done: Callable[[Any], None] | None = None,
    *,
    refuse_start: Callable[[Any], bool] | None = None,
    on_exit: Callable[[Any], None] | None = None,
    errors: tuple[type[BaseException], ...] = (),
) -> int:
    """The whole life of a node executable: init, spin until a signal, clean shutdown.

    ``make_node()`` builds the node. With ``done(node)`` the spin also ends when it is
    true, and ``on_done(node)`` runs then (not after a signal). ``refuse_start(node)``
    true ends it at once with exit 1 (the node has logged why); ``on_exit(node)`` runs
    before the node is destroyed, after a signal too.

    A start-up failure is one line on stderr (``<prog>: error: ...``) and exit 1, no
    traceback: ROS arguments or a params file that rcl cannot parse, a
    :class:`~wheelarm_control.errors.ParamError`, or any of ``errors``. Returns the exit
    code.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from ..errors import ParamError

    argv = list(sys.argv if argv is None else argv)
    try:
        args = parse_node_args(prog, argv)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # (argparse exits by itself on its own arguments)
        print(f"{prog}: error: {rcl_message(err)}", file=sys.stderr)
        return 1
    node = None
    code = 0
    try:
        node = make_node()
        if refuse_start is not None and refuse_start(node):
            code = 1
        else:
            executor = make_executor(args.executor)
            executor.add_node(node)
            until = None if done is None else (lambda: done(node))
            if spin_until_signal(executor, done=until) is None and on_done is not None:
                on_done(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParamError, *errors) as err:
        print(f"{prog}: error: {rcl_message(err)}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def rcl_message(err: BaseException) -> str:
    """An rcl/rclpy error as one line, without rcl's C source locations."""
    text = re.sub(r",? at /\S+\.(c|cpp|h|hpp):\d+", "", str(err))
    return (
        "; ".join(part.strip() for part in text.splitlines() if part.strip()) or type(err).__name__
    )
