"""Topics the wheelarm stack publishes and consumes, and their ROS types (docs/CONTRACTS.md)."""

from __future__ import annotations

import importlib
from typing import Any, NamedTuple

from .errors import BagError


class TopicType(NamedTuple):
    """A topic name (relative or absolute) and its type, ``"pkg/msg/Name"``."""

    name: str
    msgtype: str


#: Everything the stack publishes or consumes (docs/CONTRACTS.md, "Topics").
DEFAULT_TOPICS: tuple[TopicType, ...] = (
    TopicType("imu/data", "sensor_msgs/msg/Imu"),
    TopicType("gyro/data", "sensor_msgs/msg/Imu"),
    TopicType("joint_states", "sensor_msgs/msg/JointState"),
    TopicType("motor_command", "wheelarm_msgs/msg/MotorCommand"),
    TopicType("controller/state", "wheelarm_msgs/msg/ControllerState"),
    TopicType("sim/true_state", "sensor_msgs/msg/JointState"),
    TopicType("/clock", "rosgraph_msgs/msg/Clock"),
    TopicType("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
)

#: For the eye only (no node consumes them): the robot in 3D, drawn by the simulator
#: from its true state and by estimate_markers from the controller's estimate.
VIEW_TOPICS: tuple[TopicType, ...] = (
    TopicType("robot_markers", "visualization_msgs/msg/MarkerArray"),
)

#: What the recorder records by default: the stack's topics and the view topics.
RECORDED_TOPICS: tuple[TopicType, ...] = DEFAULT_TOPICS + VIEW_TOPICS

#: The sensor stream the controller consumes (what a replay feeds it).
SENSOR_TOPICS: tuple[str, ...] = ("imu/data", "gyro/data", "joint_states")


def parse_topic(text: str) -> TopicType:
    """``"name:pkg/msg/Type"`` or a bare default topic name -> TopicType.

    Raises
    ------
    BagError
        A bare name that is not a default topic, or a malformed type.
    """
    name, sep, msgtype = text.partition(":")
    if not sep:
        for topic in RECORDED_TOPICS:
            if topic.name.lstrip("/") == name.lstrip("/"):
                return topic
        known = ", ".join(t.name for t in RECORDED_TOPICS)
        raise BagError(f"topic {name!r}: no default type; give 'name:pkg/msg/Type' ({known})")
    if len(msgtype.split("/")) != 3 or not name:
        raise BagError(f"topic {text!r}: expected 'name:pkg/msg/Type'")
    return TopicType(name, msgtype)


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``"pkg/msg/Name"`` (imported from ``pkg.msg``)."""
    package, kind, name = [*msgtype.split("/"), "", "", ""][:3]
    try:
        module = importlib.import_module(f"{package}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(
            f"{msgtype}: no such message class importable ({package}.{kind}.{name})"
        ) from None
