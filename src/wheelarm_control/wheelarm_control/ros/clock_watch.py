"""A time source that goes away is a fault: /clock stopped while the controller drives.

On ``use_sim_time`` the control timer runs on ``/clock``. When its publisher (a lockstep
or real-time simulator, a player with ``--clock``) dies or hangs, ROS time stops, the
timer stops, and so does every timeout that runs on it: without this watch the last
command would stay on the wire. :class:`ClockWatch` looks on a steady (wall) timer; once
ROS time has stood still for :data:`CLOCK_TIMEOUT_S` while the controller drives, it
calls ``on_stop`` once with the reason (the node latches FAULT and sends zero current).

The timeout is longer than the sensor timeout on purpose: a simulator that the machine
starves for a few hundred milliseconds only pauses the world (its controller waits with
it); a clock that is gone for seconds is a dead or hung time source.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock, ClockType

__all__ = ["CHECK_PERIOD_S", "CLOCK_TIMEOUT_S", "ClockWatch", "clock_stopped"]

#: How long ROS time may stand still while driving on use_sim_time [s, wall]. 1 s faulted
#: a lockstep demo on a loaded 2-core CI machine (a simulator stopped for 1.4 s gives it):
#: a starved simulator only pauses the world, and 3 s is the startup watch's silence too.
CLOCK_TIMEOUT_S = 3.0
#: How often the watch looks [s, wall].
CHECK_PERIOD_S = 0.05
#: A gap between two looks longer than this means the process was paused [s, wall].
PAUSED_S = 0.25


def clock_stopped(still_s: float, clock: str, publishers: int, timeout_s: float) -> str:
    """The fault reason when ROS time has stood still too long while driving, else ''."""
    if still_s < timeout_s:
        return ""
    return (
        f"clock stopped: ROS time has not advanced for {still_s:.2f} s (wall) while driving "
        f"on use_sim_time ({clock} has {publishers} publisher(s), which the graph may still "
        "list after its node died): the simulator or player publishing it has stopped; "
        "zero current until ~/reset"
    )


class ClockWatch:
    """A steady timer on ``node``: ``on_stop(reason)`` once when /clock stops while driving.

    ``driving()`` tells whether the controller commands the drives now (active, on
    use_sim_time, every sensor in, not in FAULT); the watch re-arms when it is not.
    """

    def __init__(
        self,
        node: Any,
        driving: Callable[[], bool],
        on_stop: Callable[[str], None],
        timeout_s: float = CLOCK_TIMEOUT_S,
    ) -> None:
        self._node = node
        self._driving = driving
        self._on_stop = on_stop
        self._timeout_s = timeout_s
        self._ros_ns: int | None = None
        self._moved = self._checked = time.monotonic()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(CHECK_PERIOD_S, self._on_timer, clock=steady)

    @property
    def timeout_s(self) -> float:
        """How long ROS time may stand still while driving [s, wall] (inf: never faults)."""
        return self._timeout_s

    def _on_timer(self) -> None:
        try:
            self.check()
        except Exception as err:  # a watch must never take the node down
            self._node.get_logger().warn(f"clock watch failed: {err!r}", once=True)

    def check(self) -> str:
        """Look now; return the reason given to on_stop ('' if none)."""
        now = time.monotonic()
        # this process itself was held up (the machine paused it): the /clock messages
        # may be waiting in its queue, so start over rather than blame the clock
        held_up = now - self._checked > PAUSED_S
        self._checked = now
        ros_ns = self._node.get_clock().now().nanoseconds
        if ros_ns != self._ros_ns or held_up or not self._driving():
            self._ros_ns, self._moved = ros_ns, now
            return ""
        clock = self._node.resolve_topic_name("/clock")
        reason = clock_stopped(
            now - self._moved, clock, self._node.count_publishers(clock), self._timeout_s
        )
        if reason:
            self._moved = now  # once per stop: the driving() check re-arms after the fault
            self._on_stop(reason)
        return reason
