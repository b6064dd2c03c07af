"""``ros2 run wheelarm_tools live``: a Foxglove WebSocket server for the running stack.

Built on foxglove-sdk (pip ``foxglove-sdk``; imported only here). Open Foxglove,
"Open connection", "Foxglove WebSocket", and give the address it prints
(``ws://127.0.0.1:8765``).

* **Topics.** Every topic of the ROS graph (polled once a second) is advertised as a
  channel with message encoding ``cdr`` and its ``ros2msg`` schema: the ``.msg`` text
  with its dependencies concatenated the way bags carry it (rosbags' typestore, the
  stack's own messages from their installed ``.msg`` files). A topic is subscribed in
  ROS only while a client subscribes to it, with ``raw=True``: the CDR bytes go to the
  client as they came, never decoded. The subscription is best effort, keep last 10,
  so a reliable publisher never waits for this server; each client has a queue of
  ``--backlog`` messages whose oldest is dropped when the client is slow (foxglove-sdk's
  ``message_backlog_size``), so a stalled client never slows ROS.
* **Parameters.** The Parameters panel lists the parameters of ``--param-node``
  (``/controller`` and ``/simulator``), named ``/controller.k1``. A set goes to the
  node's own ``set_parameters`` service, as ``ros2 param set`` does, so the node's
  validation decides; a refused set keeps the old value (the panel is sent the value
  read back) and the reason goes to the client as an error status.
* **Time.** With ``--use-sim-time`` (lockstep) messages are stamped with ROS time from
  ``/clock`` and the server's time (the Time capability) is sim time.
* **Services.** The controller's ``~/start``, ``~/stop`` and ``~/reset``
  (std_srvs/Trigger), callable from the Service Call panel once they are in the graph.
* **Safe by default.** 127.0.0.1 only unless ``--host`` (then a warning); clients cannot
  publish unless ``--allow-publish``, and never on ``motor_command``, the effort topic or
  ``/clock``; messages over ``--max-message-bytes`` are dropped and counted; at most
  ``--max-subscriptions`` topics subscribed and ``--max-channels`` advertised.

Threads: the ROS side runs on this process's executor; foxglove-sdk calls the listener
from its own threads, which only queue work for the executor (taken every 20 ms by a
steady timer) or wait, with ``--call-timeout-s``, for a node's answer.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wheelarm_bag.errors import BagError
from wheelarm_bag.tool import OneLineParser
from wheelarm_bag.topics import message_class
from wheelarm_bag.typestore import make_typestore, msgdef_and_hash, register_package
from wheelarm_control.errors import ParamError, WheelarmError
from wheelarm_control.files import write_text_atomic

from .live_rules import (
    DOUBLE,
    DOUBLE_ARRAY,
    LiveOptions,
    ParamTypeError,
    clock_stamp_ns,
    coerce_value,
    host_warning,
    param_key,
    split_param_key,
    write_refusal,
)

__all__ = ["LiveServer", "build_parser", "main"]

PROG = "live"
#: The graph is looked at this often [s] (new topics, services, nodes).
GRAPH_PERIOD_S = 1.0
#: Work from foxglove-sdk's threads (subscribe, advertise) is taken this often [s].
WORK_PERIOD_S = 0.02
#: The server's time is sent at most this often [s of wall time].
TIME_PERIOD_S = 0.02
TRIGGER_RESPONSE = b"bool success\nstring message\n"
#: In place of a ROS subscription: /clock is forwarded by the Time subscription.
_SHARED = "shared"


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError:
        raise WheelarmError(
            "foxglove-sdk is not installed (pip install foxglove-sdk==0.30.3, or on the apt "
            "path the rosdep source of docs/FOXGLOVE.md)"
        ) from None
    return foxglove


class LiveServer:
    """The ROS node's side of the server: graph, raw subscriptions, parameters, services.

    Parameters
    ----------
    node : rclpy Node
        Spun by the caller's executor (one thread).
    options : LiveOptions

    The foxglove server is started by :meth:`start`; :meth:`stop` ends it.
    """

    def __init__(self, node: Any, options: LiveOptions) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = node
        self.options = options
        self.fg = _foxglove()
        self._ctx = self.fg.Context()
        self._qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT
        )
        self._ts = make_typestore()
        self._channels: dict[str, Any] = {}  # topic -> foxglove Channel
        self._types: dict[str, str] = {}  # topic -> ROS type
        self._skipped: dict[str, str] = {}  # topic -> why it is not advertised
        self._subs: dict[str, Any] = {}  # topic -> raw subscription
        self._sub_clients: dict[str, set[tuple[int, int]]] = {}  # topic -> (client, channel)
        self._pubs: dict[tuple[int, int], Any] = {}  # (client, client channel) -> publisher
        self._services: set[str] = set()
        self._param_clients: dict[str, Any] = {}
        self._absent_said: set[str] = set()  # param nodes said to be absent
        self._work: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        # (rclpy's EventsExecutor has no guard conditions: a steady timer takes the work)
        from rclpy.clock import Clock, ClockType

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._work_timer = node.create_timer(WORK_PERIOD_S, self._drain, clock=self._steady)
        self.dropped_large = 0
        self.refused_subscriptions = 0
        self._last_time_wall = 0.0
        self.server: Any = None
        self._sim_ns = 0  # the latest /clock [ns] (--use-sim-time)
        self._clock_channel: Any = None  # /clock's channel while a client subscribes to it
        self._graph_timer: Any = None
        #: where :meth:`write_status` writes (None: nowhere)
        self.status_file: Path | None = None

    def write_status(self) -> None:
        """The address and the subscriptions, as JSON in :attr:`status_file` (if set)."""
        if self.status_file is None or self.server is None:
            return
        status = {
            "address": self.address(),
            "subscribed_topics": sorted(self._subs),
            "client_subscriptions": sum(len(c) for c in self._sub_clients.values()),
            "dropped_large": self.dropped_large,
            "refused_subscriptions": self.refused_subscriptions,
        }
        write_text_atomic(self.status_file, json.dumps(status) + "\n")

    # ---------------------------------------------------------------- life

    def start(self) -> Any:
        """Start the WebSocket server; return it (``.port``)."""
        from foxglove.websocket import Capability

        o = self.options
        caps = [Capability.Parameters, Capability.Services]
        if o.use_sim_time:
            caps.append(Capability.Time)
        if o.allow_publish:
            caps.append(Capability.ClientPublish)
        self.server = self.fg.start_server(
            name="wheelarm live",
            host=o.host,
            port=o.port,
            capabilities=caps,
            server_listener=_Listener(self),
            supported_encodings=["cdr"],
            context=self._ctx,
            message_backlog_size=o.backlog,
        )
        if o.use_sim_time:  # one raw subscription: sim time, the Time capability, /clock
            from rosgraph_msgs.msg import Clock as ClockMsg

            self._clock_sub = self.node.create_subscription(
                ClockMsg, "/clock", self._on_clock, self._qos, raw=True
            )
        self.sync_graph()
        self._graph_timer = self.node.create_timer(
            GRAPH_PERIOD_S, self.sync_graph, clock=self._steady
        )
        return self.server

    def stop(self) -> None:
        """Stop the server (clients are disconnected); the node stays to the caller."""
        if self.server is not None:
            self.server.stop()
            self.server = None

    def address(self) -> str:
        """``ws://host:port`` of the running server."""
        host = self.options.host
        host = f"[{host}]" if ":" in host else host
        return f"ws://{host}:{self.server.port}"

    # ---------------------------------------------------------------- the ROS thread

    def call_soon(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the executor's thread (from any thread)."""
        self._work.put(fn)

    def _drain(self) -> None:
        while True:
            try:
                fn = self._work.get_nowait()
            except queue.Empty:
                return
            try:
                fn()
            except Exception as err:  # one bad request never stops the server
                self.node.get_logger().error(f"live: {err!r}", throttle_duration_sec=1.0)

    def sync_graph(self) -> None:
        """Advertise new topics, withdraw gone ones; add or remove the Trigger services."""
        try:
            self._sync_topics()
            self._sync_services()
            self.write_status()  # the counters, once a second
        except Exception as err:
            self.node.get_logger().error(f"live: graph: {err!r}", throttle_duration_sec=5.0)

    def _sync_topics(self) -> None:
        graph = {
            name: types[0]
            for name, types in sorted(self.node.get_topic_names_and_types())
            if len(types) == 1
        }
        for topic in [t for t in self._channels if graph.get(t) != self._types[t]]:
            # one line each: a client that subscribed just before sees its channel go
            now = graph.get(topic)
            self.node.get_logger().info(
                f"live: {topic} withdrawn: "
                + ("not in the ROS graph" if now is None else f"its type is now {now}")
            )
            self._withdraw(topic)
        for topic, msgtype in graph.items():
            if topic in self._channels or topic in self._skipped:
                continue
            if len(self._channels) >= self.options.max_channels:
                self._skip(topic, f"over --max-channels {self.options.max_channels}")
                continue
            try:
                schema = self._schema(msgtype)
                message_class(msgtype)  # a raw subscription needs the type support
            except (WheelarmError, BagError) as err:
                self._skip(topic, str(err))
                continue
            self._channels[topic] = self.fg.Channel(
                topic,
                schema=self.fg.Schema(name=msgtype, encoding="ros2msg", data=schema.encode()),
                message_encoding="cdr",
                context=self._ctx,
            )
            self._types[topic] = msgtype

    def _skip(self, topic: str, why: str) -> None:
        self._skipped[topic] = why
        self.node.get_logger().warn(f"live: {topic} not advertised: {why}")

    def _schema(self, msgtype: str) -> str:
        """The ros2msg text of ``msgtype`` with its dependencies (BagError if unknown)."""
        if msgtype not in self._ts.fielddefs:
            parts = msgtype.split("/")
            if len(parts) != 3 or parts[1] != "msg":
                raise BagError(f"{msgtype}: not a message type")
            register_package(self._ts, parts[0])
        return msgdef_and_hash(self._ts, msgtype)[0]

    def _withdraw(self, topic: str) -> None:
        self._unsubscribe_ros(topic)
        self._sub_clients.pop(topic, None)
        self._channels.pop(topic).close()
        self._types.pop(topic, None)

    def _sync_services(self) -> None:
        from foxglove import MessageSchema, Schema, Service, ServiceSchema

        names = {n for n, types in self.node.get_service_names_and_types() if types}
        want = {s for s in self.options.services if s in names}
        gone = self._services - want
        if gone:
            self.server.remove_services(sorted(gone))
        new = sorted(want - self._services)
        if new:

            def schema(name: str, text: bytes) -> MessageSchema:
                return MessageSchema(
                    encoding="cdr", schema=Schema(name=name, encoding="ros2msg", data=text)
                )

            trigger = ServiceSchema(
                name="std_srvs/srv/Trigger",
                request=schema("std_srvs/srv/Trigger_Request", b""),
                response=schema("std_srvs/srv/Trigger_Response", TRIGGER_RESPONSE),
            )
            self.server.add_services(
                [Service(n, schema=trigger, handler=self._trigger_handler(n)) for n in new]
            )
        self._services = want

    # ---------------------------------------------------------------- data

    def subscribe(self, client_id: int, channel_id: int, topic: str) -> None:
        """A client subscribed to ``topic`` (runs on the ROS thread)."""
        if topic not in self._channels:
            return
        clients = self._sub_clients.setdefault(topic, set())
        clients.add((client_id, channel_id))
        if topic in self._subs:
            return
        if len(self._subs) >= self.options.max_subscriptions:
            self.refused_subscriptions += 1
            clients.discard((client_id, channel_id))
            self._status(
                f"{topic}: not subscribed, {len(self._subs)} topics are (--max-subscriptions)",
                "Warning",
            )
            return
        channel = self._channels[topic]
        if topic == "/clock" and self.options.use_sim_time:
            self._clock_channel = channel  # forwarded by _on_clock's own subscription
            self._subs[topic] = _SHARED
            self.write_status()
            return
        limit = self.options.max_message_bytes
        now = self._now_ns

        def forward(data: bytes) -> None:
            if len(data) > limit:
                self.dropped_large += 1
                return
            channel.log(data, log_time=now())

        self._subs[topic] = self.node.create_subscription(
            message_class(self._types[topic]), topic, forward, self._qos, raw=True
        )
        self.write_status()

    def unsubscribe(self, client_id: int, channel_id: int, topic: str) -> None:
        """A client unsubscribed (or left); the last one closes the ROS subscription."""
        clients = self._sub_clients.get(topic)
        if clients is None:
            return
        clients.discard((client_id, channel_id))
        if not clients:
            self._unsubscribe_ros(topic)
        self.write_status()

    def _unsubscribe_ros(self, topic: str) -> None:
        sub = self._subs.pop(topic, None)
        if sub is _SHARED:
            self._clock_channel = None
        elif sub is not None:
            self.node.destroy_subscription(sub)

    def _now_ns(self) -> int:
        """The log time of a message [ns]: sim time (--use-sim-time), else wall time."""
        return self._sim_ns if self.options.use_sim_time else time.time_ns()

    def _on_clock(self, data: bytes) -> None:
        """/clock (raw): sim time; forwarded to subscribed clients; the server's time."""
        stamp = clock_stamp_ns(data)
        if stamp is None:
            return
        self._sim_ns = stamp
        channel = self._clock_channel
        if channel is not None:
            channel.log(data, log_time=stamp)
        now = time.monotonic()
        if now - self._last_time_wall >= TIME_PERIOD_S and self.server is not None:
            self._last_time_wall = now
            self.server.broadcast_time(stamp)

    def advertise(self, client_id: int, channel_id: int, topic: str, schema_name: str) -> None:
        """A client advertised a channel: a publisher, if the rules allow it."""
        why = write_refusal(topic, self.options.allow_publish)
        if not why:
            try:
                cls = message_class(schema_name)
            except BagError as err:
                why = str(err)
        if why:
            self._status(f"publish refused: {why}", "Error")
            return
        self._pubs[(client_id, channel_id)] = self.node.create_publisher(cls, topic, 10)

    def unadvertise(self, client_id: int, channel_id: int) -> None:
        pub = self._pubs.pop((client_id, channel_id), None)
        if pub is not None:
            self.node.destroy_publisher(pub)

    def client_message(self, client_id: int, channel_id: int, data: bytes) -> None:
        """A client's message on an advertised channel: published raw (from any thread)."""
        pub = self._pubs.get((client_id, channel_id))
        if pub is None:
            return
        if len(data) > self.options.max_message_bytes:
            self.dropped_large += 1
            return
        pub.publish(data)

    def _status(self, text: str, level: str) -> None:
        if self.server is not None:
            self.server.publish_status(text, getattr(self.fg.StatusLevel, level))
        log = self.node.get_logger()
        (log.error if level == "Error" else log.warn)(f"live: {text}")

    # ---------------------------------------------------------------- parameters

    def _param_client(self, node_name: str) -> Any:
        """The parameter client of ``node_name`` (made on first use; thread-safe enough:
        made once, under the GIL, then only read)."""
        client = self._param_clients.get(node_name)
        if client is None:
            from rclpy.parameter_client import AsyncParameterClient

            done = threading.Event()
            made: list[Any] = []

            def make() -> None:
                made.append(AsyncParameterClient(self.node, node_name))
                done.set()

            self.call_soon(make)
            if not done.wait(self.options.call_timeout_s):
                raise TimeoutError(f"{node_name}: parameter client not made")
            client = self._param_clients.setdefault(node_name, made[0])
            # a new client has not discovered the node's services yet: give it a moment
            client.wait_for_services(timeout_sec=min(2.0, self.options.call_timeout_s))
        return client

    def _wait(self, future: Any, what: str) -> Any:
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(self.options.call_timeout_s):
            future.cancel()
            raise TimeoutError(f"{what}: no answer within {self.options.call_timeout_s:g} s")
        return future.result()

    def _node_ready(self, node_name: str, wait: bool = False) -> bool:
        """The node's parameter services are there; with ``wait``, waited for up to
        ``call_timeout_s`` (under load the graph can lag a node that answered a moment ago)."""
        client = self._param_client(node_name)
        if client.services_are_ready():
            return True
        return wait and client.wait_for_services(timeout_sec=self.options.call_timeout_s)

    def get_parameters(self, keys: list[str]) -> list[Any]:
        """Foxglove parameters for ``keys`` (all of every ``--param-node`` when empty)."""
        wanted: dict[str, list[str]] = {}
        nodes = self.options.param_nodes
        if not keys:
            for node_name in nodes:
                if not self._node_ready(node_name):
                    if node_name not in self._absent_said:  # said once, not at every refresh
                        self._absent_said.add(node_name)
                        self._status(f"parameters: {node_name} is not running", "Warning")
                    continue
                listed = self._wait(
                    self._param_client(node_name).list_parameters(), f"{node_name} list"
                )
                wanted[node_name] = sorted(listed.result.names)
        else:
            for key in keys:
                owner = split_param_key(key, nodes)
                if owner is not None:
                    wanted.setdefault(owner[0], []).append(owner[1])
        out = []
        for node_name, names in wanted.items():
            out += [p for p, _ in self._read(node_name, names)]
        return out

    def _read(self, node_name: str, names: list[str]) -> list[tuple[Any, int]]:
        """(foxglove Parameter, ROS type) of each of ``names`` that the node has."""
        from rclpy.parameter import parameter_value_to_python

        if not names:
            return []
        if not self._node_ready(node_name, wait=True):  # said by the caller's guard
            raise TimeoutError(
                f"{node_name}: no parameter services within {self.options.call_timeout_s:g} s"
            )
        got = self._wait(self._param_client(node_name).get_parameters(names), f"{node_name} get")
        out = []
        for name, value in zip(names, got.values, strict=False):
            if value.type == 0:
                continue
            out.append(
                (
                    self._fg_param(node_name, name, parameter_value_to_python(value), value.type),
                    value.type,
                )
            )
        return out

    def _fg_param(self, node_name: str, name: str, value: Any, ros_type: int) -> Any:
        ptype = None
        if ros_type == DOUBLE:
            ptype = self.fg.ParameterType.Float64
        elif ros_type == DOUBLE_ARRAY:
            ptype = self.fg.ParameterType.Float64Array
        if isinstance(value, list | tuple) or hasattr(value, "tolist"):
            value = list(value)
        return self.fg.Parameter(param_key(node_name, name), value=value, type=ptype)

    def set_parameters(self, params: list[Any]) -> list[Any]:
        """Set through each node's set_parameters service; return the values read back.

        A set the node refuses (or a value its type cannot take) keeps the old value, and
        its reason is sent to the clients as an error status.
        """
        from rclpy.parameter import Parameter

        by_node: dict[str, list[tuple[str, Any]]] = {}
        for p in params:
            owner = split_param_key(p.name, self.options.param_nodes)
            if owner is None:
                self._status(
                    f"{p.name}: no such parameter (not of {self.options.param_nodes})", "Error"
                )
                continue
            by_node.setdefault(owner[0], []).append((owner[1], p.get_value()))
        out = []
        for node_name, items in by_node.items():
            names = [n for n, _ in items]
            types = {p.name: t for p, t in self._read(node_name, names)}
            request = []
            for name, value in items:
                try:
                    v = coerce_value(value, types.get(param_key(node_name, name), 0))
                except ParamTypeError as err:
                    self._status(f"{param_key(node_name, name)} refused: {err}", "Error")
                    continue
                request.append(Parameter(name, value=v))
            if request:
                result = self._wait(
                    self._param_client(node_name).set_parameters(request), f"{node_name} set"
                )
                for p, r in zip(request, result.results, strict=False):
                    if not r.successful:
                        self._status(
                            f"{param_key(node_name, p.name)} = {p.value!r} refused: {r.reason}",
                            "Error",
                        )
            out += [p for p, _ in self._read(node_name, names)]
        return out

    def _trigger_handler(self, service: str) -> Callable[[Any], bytes]:
        """A Foxglove service handler calling the ROS Trigger service ``service``."""
        from rclpy.serialization import serialize_message
        from std_srvs.srv import Trigger

        holder: list[Any] = []

        def handler(request: Any) -> bytes:
            if not holder:
                done = threading.Event()

                def make() -> None:
                    holder.append(self.node.create_client(Trigger, service))
                    done.set()

                self.call_soon(make)
                if not done.wait(self.options.call_timeout_s):
                    raise TimeoutError(f"{service}: client not made")
            client = holder[0]
            if not client.wait_for_service(timeout_sec=self.options.call_timeout_s):
                raise RuntimeError(f"{service}: service not available")
            response = self._wait(client.call_async(Trigger.Request()), service)
            return serialize_message(response)

        return handler


class _Listener:
    """foxglove-sdk's ServerListener: hands each event to the LiveServer."""

    def __init__(self, live: LiveServer) -> None:
        self.live = live

    def on_subscribe(self, client: Any, channel: Any) -> None:
        cid, chid, topic = client.id, channel.id, channel.topic
        self.live.call_soon(lambda: self.live.subscribe(cid, chid, topic))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        cid, chid, topic = client.id, channel.id, channel.topic
        self.live.call_soon(lambda: self.live.unsubscribe(cid, chid, topic))

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        cid, chid, topic, schema = client.id, channel.id, channel.topic, channel.schema_name
        self.live.call_soon(lambda: self.live.advertise(cid, chid, topic, schema))

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        cid = client.id
        self.live.call_soon(lambda: self.live.unadvertise(cid, client_channel_id))

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        self.live.client_message(client.id, client_channel_id, data)

    def on_get_parameters(
        self, client: Any, param_names: list[str], request_id: str | None = None
    ) -> list[Any]:
        return self._guard(lambda: self.live.get_parameters(list(param_names)))

    def on_set_parameters(
        self, client: Any, parameters: list[Any], request_id: str | None = None
    ) -> list[Any]:
        return self._guard(lambda: self.live.set_parameters(list(parameters)))

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        return None

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        return None

    def _guard(self, fn: Callable[[], list[Any]]) -> list[Any]:
        try:
            return fn()
        except Exception as err:  # a timeout or a vanished node: said, never raised
            self.live._status(f"parameters: {err}", "Error")
            return []


def build_parser() -> OneLineParser:
    d = LiveOptions()
    p = OneLineParser(
        prog=PROG,
        description="A Foxglove WebSocket server for the running stack: every topic as raw "
        "CDR with its ros2msg schema, the controller's and simulator's parameters, the "
        "controller's start/stop/reset. Ctrl-C stops it.",
    )
    p.add_argument("--host", default=d.host, help="address to listen on (default 127.0.0.1 only)")
    p.add_argument("--port", type=int, default=d.port, help="TCP port (0: any free one)")
    p.add_argument(
        "--allow-publish",
        action="store_true",
        help="let clients publish (never on motor_command, the effort topic or /clock)",
    )
    p.add_argument("--use-sim-time", action="store_true", help="stamp with /clock time (lockstep)")
    p.add_argument(
        "--param-node",
        action="append",
        default=None,
        help=f"node whose parameters are shown (repeatable; default {' '.join(d.param_nodes)})",
    )
    p.add_argument("--max-message-bytes", type=int, default=d.max_message_bytes)
    p.add_argument("--max-subscriptions", type=int, default=d.max_subscriptions)
    p.add_argument("--max-channels", type=int, default=d.max_channels)
    p.add_argument("--backlog", type=int, default=d.backlog, help="messages queued per client")
    p.add_argument("--call-timeout-s", type=float, default=d.call_timeout_s)
    p.add_argument(
        "--executor",
        choices=("events", "single"),
        default=None,
        help="rclpy executor, as the nodes' (default: $WHEELARM_EXECUTOR, else events)",
    )
    p.add_argument(
        "--status-file",
        default=None,
        help="JSON written once serving and at each (un)subscribe: the address and how many "
        "topics clients subscribe to (for scripts: the main job's --live)",
    )
    return p


def options_from(args: argparse.Namespace) -> LiveOptions:
    return LiveOptions(
        host=args.host,
        port=args.port,
        allow_publish=args.allow_publish,
        use_sim_time=args.use_sim_time,
        param_nodes=tuple(args.param_node) if args.param_node else LiveOptions().param_nodes,
        max_message_bytes=args.max_message_bytes,
        max_subscriptions=args.max_subscriptions,
        max_channels=args.max_channels,
        backlog=args.backlog,
        call_timeout_s=args.call_timeout_s,
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_tools live``: serve until SIGINT/SIGTERM."""
    from rclpy.utilities import remove_ros_args

    from wheelarm_bag.tool import run

    raw = list(sys.argv if argv is None else argv)
    args = build_parser().parse_args(remove_ros_args(raw)[1:])
    return run(PROG, lambda: _serve(args, raw))


def _serve(args: argparse.Namespace, raw: list[str]) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from wheelarm_control.ros.spin import (
        default_executor,
        make_executor,
        rcl_message,
        spin_until_signal,
    )

    options = options_from(args)
    _foxglove()  # before ROS starts: a missing SDK is one line
    try:
        rclpy.init(args=raw, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:
        raise ParamError(rcl_message(err)) from None
    node = None
    live = None
    try:
        # (no use_sim_time: the raw /clock subscription gives sim time, without a TimeSource)
        node = rclpy.create_node("wheelarm_live")
        warning = host_warning(options.host)
        if warning:
            node.get_logger().warn(warning)
        live = LiveServer(node, options)
        try:
            live.start()
        except RuntimeError as err:  # the port in use, an address not of this machine
            raise WheelarmError(f"cannot listen on {options.host}:{options.port}: {err}") from None
        line = (
            f"live: Foxglove WebSocket server on {live.address()} (Foxglove: Open connection, "
            "Foxglove WebSocket); Ctrl-C stops it"
        )
        print(line, flush=True)
        if args.status_file:
            live.status_file = Path(args.status_file)
            live.write_status()
        executor = make_executor(args.executor or default_executor())
        executor.add_node(node)
        spin_until_signal(executor)
        executor.shutdown(timeout_sec=1.0)
    finally:
        if live is not None:
            live.stop()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
