"""The controller's command output: ``motor_command`` or ros2_control joint efforts.

One :class:`CommandOut` per configured controller node owns the command publisher
and its reused message, chosen by the ``command_interface`` parameter:

* ``motor_command``: ``wheelarm_msgs/MotorCommand`` on ``motor_command`` (stamped, two
  currents [A] and the mode);
* ``effort``: ``std_msgs/Float64MultiArray`` on ``effort_controller/commands`` (four
  joint efforts [N m] in ``command_joints`` order, what
  ``effort_controllers/JointGroupEffortController`` reads); no ``motor_command``
  publisher exists then. The conversion is :class:`wheelarm_control.effort.EffortMap`.

Both publishers are plain (not lifecycle) publishers, so the zero command of
deactivate, FAULT and shutdown always goes out.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from rclpy.duration import Duration
from std_msgs.msg import Float64MultiArray

from wheelarm_msgs.msg import MotorCommand

from ..conventions import set_stamp
from ..effort import EFFORT_TOPIC, EffortMap
from .qos import COMMAND_PUB_QOS, no_events_pub

__all__ = ["RECENT", "CommandOut"]

#: How many of its last effort commands a CommandOut keeps (2.56 s at 100 Hz: any
#: delivery back to this node comes far sooner).
RECENT = 256


class CommandOut:
    """The command publisher of a controller node and the message filling.

    Parameters
    ----------
    node : rclpy.node.Node
        Creates (and at :meth:`destroy`, destroys) the publisher.
    interface : str
        ``motor_command`` or ``effort`` (validated beforehand).

    Attributes
    ----------
    recent : deque of tuples
        The last :data:`RECENT` effort commands this node sent (effort only) and not
        yet seen back (:meth:`claim`): the start-up watch tells its own commands from
        another commander's by them.
    """

    __slots__ = ("_efforts", "_msg", "_node", "_pub", "interface", "recent", "topic")

    def __init__(self, node: Any, interface: str) -> None:
        self._node = node
        self.interface = interface
        self.recent: deque[tuple[float, ...]] = deque(maxlen=RECENT)
        if interface == "effort":
            self._msg: Any = Float64MultiArray()
            self._msg.data = [0.0, 0.0, 0.0, 0.0]
            self._efforts = [0.0, 0.0, 0.0, 0.0]
            msg_type, self.topic = Float64MultiArray, EFFORT_TOPIC
        else:
            self._msg = MotorCommand()
            self._efforts = []
            msg_type, self.topic = MotorCommand, "motor_command"
        self._pub: Any = node.create_publisher(
            msg_type, self.topic, COMMAND_PUB_QOS, event_callbacks=no_events_pub()
        )

    @property
    def publisher(self) -> Any:
        """The rclpy publisher (None after :meth:`destroy`)."""
        return self._pub

    def publish(self, now_ns: int, u1_a: float, u2_a: float, mode: int, emap: EffortMap) -> None:
        """Publish one command: arm and wheel currents [A] (as efforts on ``effort``)."""
        pub = self._pub
        if pub is None:
            return
        msg = self._msg
        if self._efforts:
            efforts = emap.efforts(u1_a, u2_a, self._efforts)
            if any(efforts):  # (zeros are nobody's command: the watch lets them be)
                self.recent.append(tuple(efforts))  # before it can come back
            msg.data = efforts
        else:
            set_stamp(msg.header.stamp, now_ns)
            msg.arm_current_a = u1_a
            msg.wheel_current_a = u2_a
            msg.mode = int(mode)
        pub.publish(msg)

    def claim(self, values: tuple[float, ...]) -> bool:
        """Whether ``values`` is an effort command this node sent and not claimed yet.

        Each command sent is claimed once: a second copy (another controller that
        computed the same efforts from the same sensors) is not this node's.
        """
        try:
            self.recent.remove(values)
        except ValueError:
            return False
        return True

    def send_zero(self, now_ns: int, mode: int, wait_acked_s: float = 0.0) -> bool:
        """Publish one zero command; with ``wait_acked_s`` > 0 wait for the acknowledgements.

        Returns False if the wait ran out (a reliable subscriber did not acknowledge).
        """
        pub = self._pub
        if pub is None:
            return True
        msg = self._msg
        if self._efforts:
            zeros = self._efforts
            for i in range(4):
                zeros[i] = 0.0
            msg.data = zeros
        else:
            set_stamp(msg.header.stamp, now_ns)
            msg.arm_current_a = 0.0
            msg.wheel_current_a = 0.0
            msg.mode = int(mode)
        pub.publish(msg)
        if wait_acked_s > 0.0:
            return bool(pub.wait_for_all_acked(Duration(seconds=wait_acked_s)))
        return True

    def destroy(self) -> None:
        """Destroy the publisher (idempotent)."""
        if self._pub is not None:
            self._node.destroy_publisher(self._pub)
            self._pub = None
