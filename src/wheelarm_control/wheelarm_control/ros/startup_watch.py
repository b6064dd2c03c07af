"""Why a controller idles or must not drive: the clock, the sensors, the graph.

Also the graph: a second commander on the controller's command topic (another
controller, or anything else that commands the drives) makes this controller refuse
to drive — the tick latches FAULT, zero current, naming the other node and this one —
and a second ``/clock`` source is named (two simulators, or a player with ``--clock``
beside one). Commanders are told apart by their publishers' GIDs, not by their names:
a second node of this controller's own name, or one named ``effort_watchdog``, is a
commander like any other. On ``motor_command`` every other publisher is one. On the
effort topic a co-publisher is judged by what it publishes: zeros only (the effort
watchdog, an idle controller) are harmless; a non-zero effort that this controller did
not send (:meth:`CommandOut.claim`: each of its commands once) makes it a commander.
The content is watched only while the graph shows a co-publisher (a subscription made
and dropped by the watch).

A controller on wall time beside a lockstep simulator, or one on ``use_sim_time`` with
nothing publishing ``/clock``, leaves the robot lying still without any error: the
first never produces a command the simulator takes (wrong time base), the second never
ticks. A sensor topic that is not connected (a namespace or remap mismatch) keeps the
controller in IDLE. :class:`StartupWatch` checks these once a second on a steady
(wall) timer, whatever ROS time does, and names each in one WARN line when it starts
to hold; a condition that clears and comes back is named again.

The checks themselves are pure functions (:func:`clock_mismatch`,
:func:`missing_sensors`), so they can be tested without ROS.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from .qos import CLOCK_PUB_QOS

__all__ = [
    "CHECK_PERIOD_S",
    "FOREIGN_HOLD_S",
    "SILENCE_S",
    "UNKNOWN_NODE_NAME",
    "WALL_CLOCK_TOLERANCE_S",
    "StartupWatch",
    "all_zero",
    "clock_mismatch",
    "clock_sources",
    "co_publishers",
    "gid_text",
    "missing_sensors",
    "other_commanders",
    "paced_clock_hint",
]

#: The name the ROS graph gives a publisher whose node it has not discovered yet (rmw's
#: placeholder): not judged until the next check names it.
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"

#: A /clock this close to the wall clock [s] follows it (a real-time simulator's, which
#: starts at the wall time and falls behind only by the time the machine starved it).
WALL_CLOCK_TOLERANCE_S = 3600.0

#: How often the watch looks [s, wall].
CHECK_PERIOD_S = 1.0
#: How long ROS time may stand still under use_sim_time, or a sensor stay missing
#: after activation, before it is named [s, wall].
SILENCE_S = 3.0
#: How long after another publisher's last non-zero effort it still counts as a
#: commander [s, wall] (so that a ~/reset recovers once it has gone quiet).
FOREIGN_HOLD_S = 2.0 * CHECK_PERIOD_S


def clock_mismatch(
    use_sim_time: bool,
    clock_publishers: int,
    clock_still_s: float,
    silence_s: float = SILENCE_S,
    clock: str = "/clock",
    clock_offset_s: float | None = math.inf,
) -> str:
    """The clock mismatch to name (one line), or '' if there is none.

    Parameters
    ----------
    use_sim_time : bool
        The node's ``use_sim_time``.
    clock_publishers : int
        How many publishers ``/clock`` has.
    clock_still_s : float
        For how long [s, wall] the node's ROS time has not advanced.
    silence_s : float
        How long ROS time may stand still under use_sim_time [s].
    clock : str
        The clock topic as the node resolves it (``/clock`` unless remapped).
    clock_offset_s : float or None
        The newest ``/clock`` value minus the wall clock [s]; None while none has
        arrived. A clock within :data:`WALL_CLOCK_TOLERANCE_S` of the wall clock (a
        real-time simulator) suits a wall-time controller too.
    """
    if not use_sim_time and clock_publishers > 0:
        if clock_offset_s is None or abs(clock_offset_s) <= WALL_CLOCK_TOLERANCE_S:
            return ""
        return (
            f"clock mismatch: use_sim_time is false (wall time) but {clock} has "
            f"{clock_publishers} publisher(s), e.g. a lockstep simulator, which takes only "
            "commands stamped in its own time and so never advances: run the controller "
            "with -p use_sim_time:=true, or the simulator with -p clock_mode:=realtime"
        )
    if use_sim_time and clock_still_s >= silence_s:
        return (
            f"clock mismatch: use_sim_time is true but ROS time has not advanced for "
            f"{clock_still_s:.0f} s ({clock} has {clock_publishers} publisher(s)), so the "
            "control timer does not run: no lockstep simulator, or it has stopped; start the "
            "simulator with -p clock_mode:=lockstep (or a player with --clock), or run the "
            "controller with -p use_sim_time:=false"
        )
    return ""


def paced_clock_hint(clock: str) -> str:
    """The INFO line for a wall-time controller beside a /clock that follows the wall."""
    return (
        f"{clock} follows the wall clock (a real-time simulator): this controller runs on "
        "wall time, so a stalled simulator faults it as stalled drivers would on a robot; "
        "run it with -p use_sim_time:=true to have it wait for the simulator instead"
    )


def gid_text(gid: Sequence[int]) -> str:
    """A publisher's GID as hex (its trailing zero bytes left out)."""
    raw = bytes(gid).rstrip(b"\0")
    return raw.hex() or "0"


def co_publishers(publishers: Sequence[tuple[str, str]], me: str) -> list[tuple[str, str]]:
    """The publishers of a command topic beside this node's own one.

    ``publishers`` are (fully qualified node name, GID text) per publisher, ``me`` this
    node's name. A second publisher of ``me`` is another node of the same name (which
    of them is this one cannot be told: one is left out). A publisher the graph cannot
    name yet (:data:`UNKNOWN_NODE_NAME`) waits for the next check.
    """
    known = [p for p in publishers if p[0].rsplit("/", 1)[-1] != UNKNOWN_NODE_NAME]
    mine = sorted(p for p in known if p[0] == me)
    return sorted(p for p in known if p[0] != me) + mine[1:]


def other_commanders(topic: str, others: Sequence[tuple[str, str]], me: str, what: str = "") -> str:
    """Another commander on ``topic``: the line to log and fault with, or ''.

    ``others`` are the co-publishers (:func:`co_publishers`), ``what`` what they did
    (e.g. ``" (non-zero efforts)"``). Both this node and the others are named.
    """
    if not others:
        return ""
    names = ", ".join(
        f"{node} (a second node of this controller's name, publisher {gid})"
        if node == me
        else f"{node} (publisher {gid})"
        for node, gid in others
    )
    return (
        f"another commander on {topic}{what}: {names}; this controller {me} does not drive "
        "(zero current) while it is not the only one: stop the other, or put each robot "
        "in its own namespace, then ~/reset"
    )


def all_zero(values: Sequence[float]) -> bool:
    """Whether every value is 0 (NaN is not; an empty command is)."""
    return all(v == 0.0 for v in values)


def clock_sources(topic: str, publishers: Sequence[str]) -> str:
    """More than one ``/clock`` source: the line naming them, or ''."""
    names = sorted(set(publishers))
    if len(publishers) <= 1:
        return ""
    return (
        f"{len(publishers)} sources on {topic} ({', '.join(names)}): sim time jumps between "
        "them; run one simulator (or player --clock) per domain, or remap /clock per robot"
    )


def missing_sensors(received: Sequence[tuple[str, bool, int]]) -> str:
    """The sensors still waited for, or '' if every one has arrived.

    ``received`` holds (resolved topic name, received once, publisher count) per sensor.
    """
    missing = [f"{name} ({n} publisher(s))" for name, got, n in received if not got]
    if not missing:
        return ""
    return (
        f"still waiting for {', '.join(missing)}: the command stays zero until every "
        "sensor has arrived once; check the topic names, the namespace and the remaps"
    )


class StartupWatch:
    """A steady timer on ``node`` that names a clock mismatch or missing sensors once.

    Parameters
    ----------
    node : rclpy Node (the controller)
    sensors : sequence of str
        The sensor topics (relative names, resolved against the node).
    command_out : callable
        Returns the node's :class:`~wheelarm_control.ros.command_out.CommandOut` (None
        when unconfigured): its interface, publisher and recent commands.
    refuse : callable
        Called with the line when another commander is found (the tick faults).
    sample_state : callable
        Returns (phase, which sensors have arrived: a sequence of bool in ``sensors``
        order); phase is ``"off"`` (not active), ``"waiting"`` (active, in start-up:
        not every sensor fresh yet) or ``"running"``.
    silence_s : float

    Besides the WARN lines, the first check that finds the run going (every sensor in)
    logs one INFO line, so the log tells when the transformation really started.
    """

    def __init__(
        self,
        node: Any,
        sensors: Sequence[str],
        sample_state: Callable[[], tuple[bool, Sequence[bool]]],
        silence_s: float = SILENCE_S,
        command_out: Callable[[], Any] = lambda: None,
        refuse: Callable[[str], None] = lambda reason: None,
    ) -> None:
        self._node = node
        self._sensors = tuple(sensors)
        self._sample_state = sample_state
        self._silence_s = silence_s
        self._command_out = command_out
        self._refuse = refuse
        self._probe: Any = None  # the effort topic's content watch (while co-publishers exist)
        self._others: list[tuple[str, str]] = []
        self._foreign_at = -float("inf")  # time.monotonic() of the last foreign non-zero
        self._ros_ns: int | None = None
        self._ros_moved = time.monotonic()
        self._waiting_since: float | None = None
        self._phase = "off"
        self._named: dict[str, str] = {}  # condition -> the line logged while it holds
        # wall-time controller: a sample of /clock tells a lockstep from a real-time one
        self._clock_sub: Any = None
        self._clock_offset_s: float | None = None
        self._hinted = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(CHECK_PERIOD_S, self._on_timer, clock=steady)

    def sensor_names(self) -> list[str]:
        """The sensor topics as the node resolves them (namespace and remaps applied)."""
        return [self._node.resolve_topic_name(t) for t in self._sensors]

    def _on_timer(self) -> None:
        try:
            self.check()
        except Exception as err:  # a diagnostic aid must never take the node down
            self._node.get_logger().warn(f"start-up watch failed: {err!r}", once=True)

    def check(self) -> dict[str, str]:
        """Run the checks now; log what newly holds; return what holds (condition -> line)."""
        node = self._node
        now = time.monotonic()
        ros_ns = node.get_clock().now().nanoseconds
        if ros_ns != self._ros_ns:
            self._ros_ns, self._ros_moved = ros_ns, now
        use_sim_time = bool(node.get_parameter("use_sim_time").value)
        holds: dict[str, str] = {}
        clock = node.resolve_topic_name("/clock")  # as remapped (-r /clock:=/r1/clock)
        clock_publishers = node.count_publishers(clock)
        if not use_sim_time and clock_publishers > 0 and self._clock_sub is None:
            self._watch_clock(clock)
        line = clock_mismatch(
            use_sim_time,
            clock_publishers,
            now - self._ros_moved,
            self._silence_s,
            clock,
            self._clock_offset_s,
        )
        if line:
            holds[f"clock, use_sim_time={use_sim_time}"] = line
        elif not use_sim_time and self._clock_offset_s is not None and not self._hinted:
            self._hinted = True
            node.get_logger().info(paced_clock_hint(clock))
        line = clock_sources(clock, _publisher_names(node, clock))
        if line:
            holds["clock sources"] = line
        line = self._check_commanders(now)
        if line:
            holds["commanders"] = line
            self._refuse(line)  # latched by the next tick: FAULT, zero current
        phase, got = self._sample_state()
        if phase == "running" and self._phase != "running":
            node.get_logger().info(
                f"every sensor received ({', '.join(self.sensor_names())}): running"
            )
        self._phase = phase
        if phase != "waiting":
            self._waiting_since = None
        else:
            if self._waiting_since is None:
                self._waiting_since = now
            if now - self._waiting_since >= self._silence_s:
                names = self.sensor_names()
                line = missing_sensors(
                    [(n, g, node.count_publishers(n)) for n, g in zip(names, got, strict=True)]
                )
                if line:
                    holds["sensors"] = line
        for key, text in holds.items():
            if key not in self._named:
                node.get_logger().warn(text)
        self._named = holds
        return holds

    def _watch_clock(self, clock: str) -> None:
        """Subscribe to /clock (the node does not, on wall time) to read its offset."""

        def on_clock(msg: Any) -> None:
            t_s = msg.clock.sec + msg.clock.nanosec * 1e-9
            self._clock_offset_s = t_s - time.time()

        self._clock_sub = self._node.create_subscription(ClockMsg, clock, on_clock, CLOCK_PUB_QOS)

    def _check_commanders(self, now: float) -> str:
        """Another commander on the command topic: the line, or ''."""
        out = self._command_out()
        pub = out.publisher if out is not None else None
        if pub is None:
            self._set_probe(None)
            return ""
        node = self._node
        topic = pub.topic_name
        me = node.get_fully_qualified_name()
        self._others = others = co_publishers(_publisher_endpoints(node, topic), me)
        if out.interface != "effort":  # motor_command: no other publisher may exist
            return other_commanders(topic, others, me)
        self._set_probe(topic if others else None)
        if others and now - self._foreign_at <= FOREIGN_HOLD_S:
            return other_commanders(topic, others, me, " (non-zero efforts not from this node)")
        return ""

    def _set_probe(self, topic: str | None) -> None:
        """Watch what the effort topic carries (topic), or stop watching (None)."""
        node = self._node
        if self._probe is not None and (topic is None or self._probe.topic_name != topic):
            node.destroy_subscription(self._probe)
            self._probe = None
        if topic is not None and self._probe is None:
            from std_msgs.msg import Float64MultiArray

            from .qos import COMMAND_QOS, no_events_sub

            self._probe = node.create_subscription(
                Float64MultiArray, topic, self._on_effort, COMMAND_QOS,
                event_callbacks=no_events_sub(),
            )  # fmt: skip

    def _on_effort(self, msg: Any) -> None:
        """An effort command seen on the topic: a non-zero one not ours refuses at once."""
        try:
            data = msg.data
            if all_zero(data):
                return
            out = self._command_out()
            if out is not None and out.claim(tuple(data)):
                return  # this node's own command, seen back
            self._foreign_at = time.monotonic()
            if out is not None and out.publisher is not None:
                node = self._node
                self._refuse(
                    other_commanders(
                        out.publisher.topic_name,
                        self._others or [("an unnamed node", "?")],
                        node.get_fully_qualified_name(),
                        " (non-zero efforts not from this node)",
                    )
                )
        except Exception as err:  # a diagnostic aid must never take the node down
            self._node.get_logger().warn(f"command watch failed: {err!r}", once=True)

    @property
    def holding(self) -> dict[str, str]:
        """What the last check found (condition -> line), for the diagnostics."""
        return dict(self._named)


def _publisher_endpoints(node: Any, topic: str) -> list[tuple[str, str]]:
    """(fully qualified node name, GID text) of each of a topic's publishers."""
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        ns = info.node_namespace.rstrip("/")
        out.append((f"{ns}/{info.node_name}", gid_text(info.endpoint_gid)))
    return out


def _publisher_names(node: Any, topic: str) -> list[str]:
    """Fully qualified node names of a topic's publishers (one per publisher)."""
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        ns = info.node_namespace.rstrip("/")
        out.append(f"{ns}/{info.node_name}")
    return out
