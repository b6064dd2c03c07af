"""The rules of the live Foxglove server (pure: no rclpy, no foxglove import).

What :mod:`wheelarm_tools.live` decides before it touches ROS or a client: the bounds,
which topics a client may never write, how a Foxglove parameter name maps to a node and
a ROS parameter, how a value from the panel is given the ROS type the node declared
(``ros2 param set`` semantics: a double parameter takes ``3`` as ``3.0``), and when a
host is worth a warning.
"""

from __future__ import annotations

import ipaddress
import math
import struct
from dataclasses import dataclass
from typing import Any

from wheelarm_control.effort import EFFORT_TOPIC
from wheelarm_control.errors import ParamError

__all__ = [
    "NEVER_WRITABLE",
    "LiveOptions",
    "ParamTypeError",
    "clock_stamp_ns",
    "coerce_value",
    "host_warning",
    "param_key",
    "split_param_key",
    "write_refusal",
]

#: Topics no client may publish to, whatever the options: the motor commands (currents
#: and efforts) and the lockstep clock (a second /clock source breaks the loop).
NEVER_WRITABLE: tuple[str, ...] = ("/motor_command", "/" + EFFORT_TOPIC, "/clock")

# rcl_interfaces/msg/ParameterType values (the wire types of ROS parameters)
NOT_SET, BOOL, INTEGER, DOUBLE, STRING = 0, 1, 2, 3, 4
BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 5, 6, 7, 8, 9


@dataclass(frozen=True, slots=True)
class LiveOptions:
    """What the server is allowed to do, and its bounds (all checked at construction).

    Attributes
    ----------
    host : str
        Address to listen on; 127.0.0.1 unless the user says otherwise.
    port : int
        TCP port, 0..65535 (0: any free port).
    allow_publish : bool
        Clients may advertise and publish (never on :data:`NEVER_WRITABLE`).
    use_sim_time : bool
        Stamp messages and the server's time with ROS time from ``/clock``.
    param_nodes : tuple of str
        Fully qualified nodes whose parameters the Parameters panel shows.
    services : tuple of str
        std_srvs/Trigger services a client may call.
    max_message_bytes : int
        A ROS message or client message larger than this is dropped (counted) [B].
    max_subscriptions : int
        ROS topics subscribed at once for clients (beyond: refused with a status).
    max_channels : int
        Topics advertised at most (the graph's first ones, by name).
    backlog : int
        Messages queued per client; the oldest is dropped when a client is slow.
    call_timeout_s : float
        Wait for a node's parameter or service answer [s].
    """

    host: str = "127.0.0.1"
    port: int = 8765
    allow_publish: bool = False
    use_sim_time: bool = False
    param_nodes: tuple[str, ...] = ("/controller", "/simulator")
    services: tuple[str, ...] = ("/controller/start", "/controller/stop", "/controller/reset")
    max_message_bytes: int = 4 * 1024 * 1024
    max_subscriptions: int = 64
    max_channels: int = 256
    backlog: int = 256
    call_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ParamError(f"--port {self.port}: must be in [0, 65535]")
        for name, low in (
            ("max_message_bytes", 1024),
            ("max_subscriptions", 1),
            ("max_channels", 1),
            ("backlog", 1),
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= low):
                raise ParamError(
                    f"--{name.replace('_', '-')} {value!r}: must be an integer >= {low}"
                )
        if not (math.isfinite(self.call_timeout_s) and self.call_timeout_s > 0):
            raise ParamError(f"--call-timeout-s {self.call_timeout_s!r}: must be > 0")
        for node in self.param_nodes:
            if not node.startswith("/") or "." in node:
                raise ParamError(
                    f"--param-node {node!r}: a fully qualified node name ('/controller')"
                )
        if not self.host:
            raise ParamError("--host '': give an address (127.0.0.1 by default)")


def host_warning(host: str) -> str:
    """'' for a loopback address; else the warning the server logs for ``host``."""
    if host == "localhost":
        return ""
    try:
        if ipaddress.ip_address(host).is_loopback:
            return ""
    except ValueError:
        pass
    return (
        f"listening on {host}, not only this machine: anyone who reaches it can read every "
        "topic and set the controller's parameters (there is no authentication)"
    )


def write_refusal(topic: str, allow_publish: bool) -> str:
    """Why a client may not publish on ``topic`` ('' if it may)."""
    name = "/" + topic.lstrip("/")
    if name in NEVER_WRITABLE:
        return f"{name}: never writable from a client (motor commands and the clock)"
    if not allow_publish:
        return f"{name}: clients cannot publish (start live with --allow-publish)"
    return ""


def param_key(node: str, name: str) -> str:
    """The Foxglove name of a node's parameter: ``/controller.k1``."""
    return f"{node}.{name}"


def split_param_key(key: str, nodes: tuple[str, ...]) -> tuple[str, str] | None:
    """``/controller.k1`` -> ``("/controller", "k1")``; None if no node of ``nodes`` owns it.

    The longest matching node wins (``/a/b.x`` belongs to ``/a/b``, not ``/a``).
    """
    for node in sorted(nodes, key=len, reverse=True):
        if key.startswith(node + ".") and len(key) > len(node) + 1:
            return node, key[len(node) + 1 :]
    return None


class ParamTypeError(ValueError):
    """A value from a client that the parameter's declared ROS type cannot take."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _one(v: Any, ros_type: int) -> Any:
    if ros_type in (BOOL, BOOL_ARRAY):
        if isinstance(v, bool):
            return v
        raise ParamTypeError(f"{v!r}: expected true or false")
    if ros_type in (INTEGER, INTEGER_ARRAY):
        if _is_int(v):
            return v
        if isinstance(v, float) and v.is_integer():
            return int(v)
        raise ParamTypeError(f"{v!r}: expected an integer")
    if ros_type in (DOUBLE, DOUBLE_ARRAY):
        if _is_int(v) or isinstance(v, float):
            return float(v)
        raise ParamTypeError(f"{v!r}: expected a number")
    if ros_type in (STRING, STRING_ARRAY):
        if isinstance(v, str):
            return v
        raise ParamTypeError(f"{v!r}: expected a string")
    raise ParamTypeError(f"{v!r}: parameter type {ros_type} cannot be set from a client")


def coerce_value(value: Any, ros_type: int) -> Any:
    """``value`` (a JSON value from the Parameters panel) as the ROS type ``ros_type``.

    A parameter not set yet (``NOT_SET``) takes the value as it is (the node decides). A
    double takes an integer; an integer a whole float. Raises :class:`ParamTypeError`
    with the reason otherwise (the value is then not sent; the old one stays).
    """
    if ros_type == NOT_SET:
        return value
    if ros_type == BYTE_ARRAY:
        if isinstance(value, bytes | bytearray):
            return bytes(value)
        raise ParamTypeError(f"{value!r}: expected bytes")
    if ros_type in (BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY):
        if not isinstance(value, list | tuple):
            raise ParamTypeError(f"{value!r}: expected an array")
        return [_one(v, ros_type) for v in value]
    return _one(value, ros_type)


def clock_stamp_ns(cdr: bytes) -> int | None:
    """The time [ns] of a serialized rosgraph_msgs/Clock (CDR: a 4-byte encapsulation
    header, then int32 sec and uint32 nanosec); None if it is not one.

    Read directly so that sim time needs neither deserialising nor rclpy's TimeSource.
    """
    if len(cdr) < 12 or cdr[0] != 0 or cdr[1] not in (0, 1):
        return None
    sec, nanosec = struct.unpack_from("<iI" if cdr[1] == 1 else ">iI", cdr, 4)
    return sec * 1_000_000_000 + nanosec
