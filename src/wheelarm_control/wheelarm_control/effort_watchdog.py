"""Zero efforts when the effort commands stop: a watchdog beside a ros2_control manager.

``ros2 run wheelarm_control effort_watchdog --ros-args -p timeout_s:=0.1 -p rate_hz:=50``

ros2_control's ``effort_controllers/JointGroupEffortController`` (a forward command
controller) holds the last command it received for ever: if the controller that
publishes the commands dies, the robot keeps its last torque. This node subscribes to
the effort commands (``std_msgs/Float64MultiArray`` on ``effort_controller/commands``,
relative, so it remaps like the controller's), and when none has arrived for longer
than ``timeout_s`` it publishes zeros (as many values as the last command had) to the
same topic at ``rate_hz`` until commands resume. It logs when it engages (warning) and
disengages (info).

Timing is wall time (the steady clock), whatever ``use_sim_time`` says: it guards a
real robot. The zeros go out at the first check after the timeout, so within
``timeout_s + 1/rate_hz`` of the last command. Its own zeros carry the label of
:attr:`EffortWatchdog.tag` in ``layout.dim[0]`` (the JointGroupEffortController reads
only ``data``), so it never takes them for commands. It never engages before it has
seen a command.

Do not run it against the lockstep simulator: there every effort message advances the
simulated clock.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .effort import EFFORT_TOPIC
from .errors import ParamError
from .qos import COMMAND_QOS, no_events_pub, no_events_sub
from .spin import run_node

__all__ = ["DEFAULTS", "DESCRIPTIONS", "EffortWatchdog", "main"]

#: Parameters and their defaults.
DEFAULTS: dict[str, float] = {"timeout_s": 0.1, "rate_hz": 50.0}

#: ``ros2 param describe`` text of each parameter.
DESCRIPTIONS: dict[str, str] = {
    "timeout_s": "publish zeros when no effort command arrived for this long [s, wall], > 0",
    "rate_hz": "rate of the check and of the zeros while engaged [Hz], > 0",
}


def _positive(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParamError(f"effort_watchdog.{key} = {value!r}: must be a number")
    if not (math.isfinite(value) and value > 0):
        raise ParamError(f"effort_watchdog.{key} = {value!r}: must be finite and > 0")
    return float(value)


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
        If ``timeout_s`` or ``rate_hz`` is not a positive number.
    """

    def __init__(self, node_name: str = "effort_watchdog", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        for name, default in DEFAULTS.items():
            self.declare_parameter(
                name,
                default,
                ParameterDescriptor(
                    description=DESCRIPTIONS[name], read_only=True, dynamic_typing=True
                ),
            )
        self.timeout_s = _positive("timeout_s", self.get_parameter("timeout_s").value)
        self.rate_hz = _positive("rate_hz", self.get_parameter("rate_hz").value)
        #: The label of layout.dim[0] in this node's own zero messages.
        self.tag = f"zeros from {self.get_fully_qualified_name()}"
        self.engaged = False
        self.engagements = 0
        self.zeros_published = 0
        self.commands_received = 0
        self._last_rx: float | None = None  # time.monotonic() of the last command
        self._last: list[float] = []
        self._zero = Float64MultiArray()
        self._zero.layout.dim = [MultiArrayDimension(label=self.tag, size=0, stride=0)]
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
            self.commands_received += 1
            if self.engaged:
                self.engaged = False
                silent = now - (self._last_rx if self._last_rx is not None else now)
                self.get_logger().info(
                    f"effort commands resumed after {silent:.3f} s: zeros stopped"
                )
            if self._last_rx is None:  # it guards nothing before the first command
                self.get_logger().info(
                    f"armed: first effort command on {self.topic}; zeros after "
                    f"{self.timeout_s:g} s without one"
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
                last = ", ".join(f"{v:.4g}" for v in self._last)
                self.get_logger().warn(
                    f"no effort command on {self.topic} for {silent:.3f} s "
                    f"(last [{last}] N m): publishing zeros at {self.rate_hz:g} Hz"
                )
            self._publish_zeros()
        except Exception as err:
            self.get_logger().error(f"watchdog failed: {err!r}", throttle_duration_sec=1.0)

    def _publish_zeros(self) -> None:
        n = len(self._last)
        msg = self._zero
        if len(msg.data) != n:
            msg.data = [0.0] * n
            dim = msg.layout.dim[0]
            dim.size = dim.stride = n
        self._pub.publish(msg)
        self.zeros_published += 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_control effort_watchdog``.

    SIGINT and SIGTERM end it normally; a bad parameter exits with 1.
    """
    return run_node("effort_watchdog", argv, EffortWatchdog)


if __name__ == "__main__":
    sys.exit(main())
