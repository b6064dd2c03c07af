"""Zero efforts when the effort commands stop: a watchdog beside a ros2_control manager.

``ros2 run wheelarm_control effort_watchdog --ros-args -p timeout_s:=0.1 -p rate_hz:=50``

ros2_control's ``effort_controllers/JointGroupEffortController`` (a forward command
controller) holds the last command it received for ever: if the controller that
publishes the commands dies, the robot keeps its last torque. This node subscribes to
the effort commands (``std_msgs/Float64MultiArray`` on ``effort_controller/commands``,
relative, so it remaps like the controller's), and when no valid command has arrived
for longer than ``timeout_s`` it publishes ``joint_count`` zeros (the joints of the
JointGroupEffortController, whatever the last message held) to the same topic at
``rate_hz`` until valid commands resume. A message that is not a valid command counts
as none: the wrong number of values, a NaN or infinite one, or one beyond
``effort_limit_nm`` (a throttled warning names the first). It logs when it engages
(warning) and disengages (info).

Timing is wall time (the steady clock), whatever ``use_sim_time`` says: it guards a
real robot. The zeros go out at the first check after the timeout, so within
``timeout_s + 1/rate_hz`` of the last command. Its own zeros carry the label of
:attr:`EffortWatchdog.tag` in ``layout.dim[0]`` (the JointGroupEffortController reads
only ``data``), so it never takes them for commands. It never engages before it has
seen a message on the topic (a stream of invalid ones arms it too).

Every parameter has a range (:data:`SCHEMA`); a value outside it is refused at
start-up with the reason (exit 1).

Do not run it against the lockstep simulator: there every effort message advances the
simulated clock.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..effort import EFFORT_TOPIC
from ..log_text import values_text
from ..param_schema import ParamSpec, check_value
from .node_guard import guard_services
from .qos import COMMAND_QOS, no_events_pub, no_events_sub
from .spin import run_node

__all__ = ["DEFAULTS", "DESCRIPTIONS", "SCHEMA", "EffortWatchdog", "command_problem", "main"]

#: The parameters: default, meaning and range (as the controller's schema rows).
SCHEMA: dict[str, ParamSpec] = {
    "timeout_s": ParamSpec(
        0.1,
        "publish zeros when no valid effort command arrived for this long [s, wall]",
        0.005,
        10.0,
        hi_note="a watchdog that waits longer guards nothing",
    ),
    "rate_hz": ParamSpec(
        50.0,
        "rate of the check and of the zeros while engaged [Hz]",
        1.0,
        1000.0,
        hi_note="a faster loop only busies the machine",
    ),
    "joint_count": ParamSpec(
        4,
        "the number of joints of the JointGroupEffortController: a valid command has that "
        "many values, the zeros too",
        1,
        64,
    ),
    "effort_limit_nm": ParamSpec(
        100.0,
        "a command with a value beyond this [N m] is no valid command (the rated arm "
        "drive gives n1 Kt1 20 A = 91 N m)",
        0.0,
        1e5,
        lo_open=True,
    ),
}

#: Parameters and their defaults.
DEFAULTS: dict[str, float] = {k: spec.default for k, spec in SCHEMA.items()}

#: ``ros2 param describe`` text of each parameter.
DESCRIPTIONS: dict[str, str] = {k: spec.describe() for k, spec in SCHEMA.items()}


def command_problem(values: Sequence[float], joint_count: int, limit_nm: float) -> str:
    """Why a message is no valid effort command ('' if it is one)."""
    if len(values) != joint_count:
        return f"{len(values)} values, not {joint_count}"
    for i, v in enumerate(values):
        if not abs(v) <= limit_nm:  # NaN fails too
            return f"value {i} = {v:.4g} N m not finite or beyond {limit_nm:g}"
    return ""


class EffortWatchdog(Node):
    """The effort command watchdog (a plain node).

    Parameters
    ----------
    node_name : str
    **kwargs
        Forwarded to ``Node`` (``context``, ``parameter_overrides``, ``cli_args``...).

    Raises
    ------
    ParamError
        If a parameter is outside its range (:data:`SCHEMA`).
    """

    def __init__(self, node_name: str = "effort_watchdog", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        for name, spec in SCHEMA.items():
            self.declare_parameter(
                name,
                spec.default,
                ParameterDescriptor(
                    description=DESCRIPTIONS[name], read_only=True, dynamic_typing=True
                ),
            )
        value = {
            name: check_value("effort_watchdog", name, spec, self.get_parameter(name).value)
            for name, spec in SCHEMA.items()
        }
        self.timeout_s = float(value["timeout_s"])
        self.rate_hz = float(value["rate_hz"])
        self.joint_count = int(value["joint_count"])
        self.effort_limit_nm = float(value["effort_limit_nm"])
        self.invalid_commands = 0
        #: The label of layout.dim[0] in this node's own zero messages.
        self.tag = f"zeros from {self.get_fully_qualified_name()}"
        self.engaged = False
        self.engagements = 0
        self.zeros_published = 0
        self.commands_received = 0
        self._last_rx: float | None = None  # time.monotonic() of the last command
        self._last: list[float] = []
        self._armed = False  # a message has been seen on the topic
        n = self.joint_count
        self._zero = Float64MultiArray()
        self._zero.layout.dim = [MultiArrayDimension(label=self.tag, size=n, stride=n)]
        self._zero.data = [0.0] * n
        self._pub = self.create_publisher(
            Float64MultiArray, EFFORT_TOPIC, COMMAND_QOS, event_callbacks=no_events_pub()
        )
        self._sub = self.create_subscription(
            Float64MultiArray,
            EFFORT_TOPIC,
            self._on_command,
            COMMAND_QOS,
            event_callbacks=no_events_sub(),
        )
        guard_services(self)  # every request answered, never fatal
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(1.0 / self.rate_hz, self._on_timer, clock=steady)
        self.get_logger().info(
            f"watching {self._sub.topic_name}: zeros after {self.timeout_s:g} s without a "
            f"command, at {self.rate_hz:g} Hz"
        )

    @property
    def topic(self) -> str:
        """The resolved effort command topic."""
        return self._sub.topic_name

    def _own(self, msg: Float64MultiArray) -> bool:
        dim = msg.layout.dim
        return len(dim) > 0 and dim[0].label == self.tag

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            if self._own(msg):
                return
            now = time.monotonic()
            if not self._armed:  # it guards nothing before someone commands
                self._armed = True
                self._last_rx = now
                self.get_logger().info(
                    f"armed: first message on {self.topic}; zeros after "
                    f"{self.timeout_s:g} s without a valid command"
                )
            problem = command_problem(msg.data, self.joint_count, self.effort_limit_nm)
            if problem:  # counts as no command
                self.invalid_commands += 1
                self.get_logger().warn(
                    f"not a valid effort command on {self.topic}: {problem} "
                    f"{values_text(msg.data)} ({self.invalid_commands} so far)",
                    throttle_duration_sec=1.0,
                )
                return
            self.commands_received += 1
            if self.engaged:
                self.engaged = False
                silent = now - (self._last_rx if self._last_rx is not None else now)
                self.get_logger().info(
                    f"effort commands resumed after {silent:.3f} s: zeros stopped"
                )
            self._last_rx = now
            self._last = list(msg.data)
        except Exception as err:
            self.get_logger().error(f"command handling failed: {err!r}", throttle_duration_sec=1.0)

    def _on_timer(self) -> None:
        try:
            if self._last_rx is None:
                return
            silent = time.monotonic() - self._last_rx
            if silent <= self.timeout_s:
                return
            if not self.engaged:
                self.engaged = True
                self.engagements += 1
                self.get_logger().warn(
                    f"no valid effort command on {self.topic} for {silent:.3f} s "
                    f"(last valid {values_text(self._last)} N m): publishing zeros "
                    f"({self.joint_count} values) at {self.rate_hz:g} Hz"
                )
            self._publish_zeros()
        except Exception as err:
            self.get_logger().error(f"watchdog failed: {err!r}", throttle_duration_sec=1.0)

    def _publish_zeros(self) -> None:
        self._pub.publish(self._zero)  # always joint_count zeros
        self.zeros_published += 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_control effort_watchdog``.

    SIGINT and SIGTERM end it normally; a bad parameter exits with 1.
    """
    return run_node("effort_watchdog", argv, EffortWatchdog)


if __name__ == "__main__":
    sys.exit(main())
