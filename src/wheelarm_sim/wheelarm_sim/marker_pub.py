"""``robot_markers``: the robot of :mod:`wheelarm_sim.robot_markers` as one reused MarkerArray.

The simulator draws the true state (namespace ``true``); ``estimate_markers``
(:mod:`wheelarm_sim.estimate_markers`) draws the controller's estimate from
``controller/state`` (namespace ``estimate``, translucent) on the same topic. Foxglove's
3D panel (and RViz) show both in the fixed frame ``world``: no TF, no URDF.

Cost: the message is built once; a publish writes the stamps and poses in place, at
most :data:`MARKERS_RATE_HZ` of the stamps' time (sim time in lockstep), and the trail
grows by one point per centimetre travelled, bounded.
"""

from __future__ import annotations

import math
from typing import Any

from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from wheelarm_control.conventions import set_stamp
from wheelarm_control.params import RobotParams
from wheelarm_control.ros.qos import SENSOR_PUB_QOS, no_events_pub

from .robot_markers import FRAME_ID, RobotDrawing, Trail

__all__ = ["MARKERS_QOS", "MARKERS_RATE_HZ", "ROBOT_MARKERS_TOPIC", "MarkerPublisher"]

ROBOT_MARKERS_TOPIC = "robot_markers"
#: Drawing rate [Hz] of the stamps' clock: smooth to the eye, a few % of a 100 Hz loop.
MARKERS_RATE_HZ = 30.0
#: Reliable, keep last 10 (as the sensors: a recorder gets every drawing).
MARKERS_QOS = SENSOR_PUB_QOS


class MarkerPublisher:
    """Publishes the robot drawn for a state on ``robot_markers``, decimated.

    Parameters
    ----------
    node : rclpy Node
        Owns the publisher.
    robot : RobotParams
        The sizes (the robot file's r, l1, L).
    ns : str
        Marker namespace: ``true`` or ``estimate`` (Foxglove lists and toggles each).
    estimate : bool
        Draw in the estimate's translucent colour, without the floor.
    rate_hz : float
        At most this many drawings per second of the stamps' time (> 0).
    """

    def __init__(
        self,
        node: Any,
        robot: RobotParams,
        *,
        ns: str,
        estimate: bool = False,
        rate_hz: float = MARKERS_RATE_HZ,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be finite and > 0")
        self._drawing = RobotDrawing(robot, estimate=estimate)
        self._trail = Trail()
        self._period_ns = round(1e9 / rate_hz)
        self._next_ns: int | None = None
        self._last_ns = -1
        self.published = 0
        self._msg = MarkerArray()
        for i, part in enumerate(self._drawing.parts):
            m = Marker()
            m.header.frame_id = FRAME_ID
            m.ns = ns
            m.id = i
            m.type = part.shape
            m.action = Marker.ADD
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y, m.scale.z = part.scale
            c = m.color
            c.r, c.g, c.b, c.a = part.rgba
            self._msg.markers.append(m)
        self._markers: list[Any] = list(self._msg.markers)
        self._trail_points: list[Any] = self._markers[-1].points
        self._pub = node.create_publisher(
            MarkerArray, ROBOT_MARKERS_TOPIC, MARKERS_QOS, event_callbacks=no_events_pub()
        )

    @property
    def topic_name(self) -> str:
        """The resolved topic (``/robot_markers`` or in the node's namespace)."""
        return self._pub.topic_name

    def update(self, t_ns: int, q1: float, q2: float, q3: float) -> bool:
        """Draw the state of time ``t_ns`` [ns] if a drawing is due; True if published.

        A non-finite state (an estimate before its first measurements) is not drawn.
        Time going back (a new run) restarts the trail.
        """
        if t_ns < self._last_ns:
            self._next_ns = None
            self._trail.clear()
            self._trail_points.clear()
        self._last_ns = t_ns
        if self._next_ns is not None and t_ns < self._next_ns:
            return False
        if not (math.isfinite(q1) and math.isfinite(q2) and math.isfinite(q3)):
            return False
        nxt = (self._next_ns or t_ns) + self._period_ns
        self._next_ns = nxt if nxt > t_ns else t_ns + self._period_ns  # after a jump: resync
        self._fill(t_ns, q1, q2, q3)
        self._pub.publish(self._msg)
        self.published += 1
        return True

    def _fill(self, t_ns: int, q1: float, q2: float, q3: float) -> None:
        markers = self._markers
        for m, p in zip(markers, self._drawing.poses(q1, q2, q3), strict=False):
            set_stamp(m.header.stamp, t_ns)
            pos, o = m.pose.position, m.pose.orientation
            pos.x, pos.y, pos.z = p.x, p.y, p.z
            o.x, o.y, o.z, o.w = p.qx, p.qy, p.qz, p.qw
        trail = markers[-1]
        set_stamp(trail.header.stamp, t_ns)
        ax, _ = self._drawing.axle(q2)
        if self._trail.add(ax):
            x, y, z = self._trail.points[-1]
            self._trail_points.append(Point(x=x, y=y, z=z))
            if len(self._trail_points) > self._trail.max_points:
                del self._trail_points[0]
