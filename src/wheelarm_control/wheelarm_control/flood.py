"""A sensor topic that floods the controller: detected per topic, before any decoding.

A single-threaded executor runs every callback in turn; tens of thousands of valid
messages a second leave no time for the control timer, and the loop starves in silence.
:class:`FloodGate` counts one topic's arrivals in fixed windows of wall time; above
:data:`FLOOD_MAX_RATE_HZ` the node faults with "flood" in the reason, zero current, and
closes that subscription until ``~/reset`` so the executor gets its time back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["FLOOD_MAX_RATE_HZ", "FLOOD_WINDOW_S", "FloodGate"]

#: The most messages a second one sensor topic may bring [1/s]: twice a 1 kHz IMU, twenty
#: times the simulator's 100 Hz. (The subscriptions keep the last 5 samples, so a burst
#: after a stall adds at most 5 to a window.)
FLOOD_MAX_RATE_HZ = 2000.0
#: The counting window [s, wall]: short enough to catch a flood within ten periods.
FLOOD_WINDOW_S = 0.1


@dataclass(slots=True)
class FloodGate:
    """Arrivals of one topic in the current window; :meth:`arrive` says when it floods."""

    max_rate_hz: float = FLOOD_MAX_RATE_HZ
    window_s: float = FLOOD_WINDOW_S
    window_start_s: float = -math.inf
    count: int = 0

    def arrive(self, now_s: float) -> str:
        """Count one message received at ``now_s`` [s, monotonic]; the reason if it floods."""
        if now_s - self.window_start_s >= self.window_s:
            self.window_start_s, self.count = now_s, 0
        self.count += 1
        limit = self.max_rate_hz * self.window_s
        if self.count <= limit:
            return ""
        return (
            f"flood: more than {limit:.0f} messages in {self.window_s:g} s "
            f"(the limit is {self.max_rate_hz:g}/s)"
        )
