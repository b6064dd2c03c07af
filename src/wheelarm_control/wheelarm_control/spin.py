"""How the stack's node executables run: their own arguments, the executor, and a
spin loop that ends on SIGINT or SIGTERM without tearing the context down first.

Shared by ``controller`` and ``simulator`` (and usable by any other node of the
stack), so both shut down the same way: the node still gets to command zero
current after the signal.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.utilities import remove_ros_args

__all__ = [
    "EXECUTORS",
    "default_executor",
    "make_executor",
    "parse_node_args",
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
    make_node: Any,
    done: Any = None,
    on_done: Any = None,
) -> int:
    """The whole life of a node executable: init, spin until a signal, clean shutdown.

    ``make_node()`` builds the node (a ``ParamError`` there is one line on stderr and
    exit 1); with ``done(node)`` the spin also ends when it is true, and ``on_done(node)``
    runs then (not after a signal). Returns the exit code.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from .errors import ParamError

    args = parse_node_args(prog, argv)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        node = make_node()
        executor = make_executor(args.executor)
        executor.add_node(node)
        until = None if done is None else (lambda: done(node))
        if spin_until_signal(executor, done=until) is None and on_done is not None:
            on_done(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParamError as err:
        print(f"error: {err}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
