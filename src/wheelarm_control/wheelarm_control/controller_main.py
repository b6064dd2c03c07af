"""The ``controller`` executable's entry: arguments, the spin, the exit (rclpy).

``ros2 run wheelarm_control controller`` runs :func:`wheelarm_control.node.main`,
which is :func:`run` with :class:`wheelarm_control.node.ControllerNode` (this module
does not import the node: it is handed the class).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from .node_params import one_line
from .spin import make_executor, parse_node_args, spin_until_signal
from .supervisor import Mode

__all__ = ["EXIT_ACK_TIMEOUT_S", "rcl_message", "run"]

#: At exit, how long the last zero-current command may wait for its acknowledgements [s].
EXIT_ACK_TIMEOUT_S = 1.0


def run(make_node: Callable[..., Any], argv: list[str] | None = None) -> int:
    """Run the controller node ``make_node(global_args=argv)`` until a signal; the exit status.

    ``argv`` is the whole command line (as ``sys.argv``), ROS arguments included.
    SIGINT and SIGTERM end it normally, after one zero-current command (exit status 0).

    A start-up failure ends it with exit status 1 and one line on stderr, no
    traceback: ROS arguments or a params file that rcl cannot parse
    (``controller: error: ...``), or, with ``autostart``, a configure or activate that
    fails (the node's ERROR line ``configure failed: <reason>``).
    """
    argv = list(sys.argv if argv is None else argv)
    try:
        args = parse_node_args("controller", argv)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # (argparse exits by itself on its own arguments)
        print(f"controller: error: {rcl_message(err)}", file=sys.stderr)
        return 1
    node = None
    code = 0
    try:
        node = make_node(global_args=argv)
        if node.start_failure and node.get_parameter("autostart").value is True:
            code = 1  # the ERROR line is out; nothing to run
        else:
            executor = make_executor(args.executor)
            executor.add_node(node)
            spin_until_signal(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:
        print(f"controller: error: {rcl_message(err)}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.send_zero(Mode.IDLE, wait_acked_s=EXIT_ACK_TIMEOUT_S)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def rcl_message(err: Exception) -> str:
    """An rcl/rclpy error as one line, without rcl's C source locations."""
    text = re.sub(r",? at /\S+\.(c|cpp|h|hpp):\d+", "", str(err))
    return one_line(text) or type(err).__name__
