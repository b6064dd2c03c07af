"""The ``controller`` executable's entry: arguments, the spin, the exit (rclpy).

``ros2 run wheelarm_control controller`` runs :func:`wheelarm_control.ros.node.main`,
which is :func:`run` with :class:`wheelarm_control.ros.node.ControllerNode` (this module
does not import the node: it is handed the class).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from ..supervisor import Mode
from .spin import rcl_message, run_node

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
    return run_node(
        "controller",
        argv,
        lambda: make_node(global_args=argv),
        refuse_start=lambda node: (
            bool(node.start_failure) and node.get_parameter("autostart").value is True
        ),
        on_exit=_on_exit,
        errors=(Exception,),
    )


def _on_exit(node: Any) -> None:
    """The last zero command, acknowledged; the spin has ended, so no step is watched for."""
    node.stop_period_watch()
    node.send_zero(Mode.IDLE, wait_acked_s=EXIT_ACK_TIMEOUT_S)
