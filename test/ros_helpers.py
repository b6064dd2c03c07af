"""Helpers for the node tests: a scripted robot (sensors + /clock) and a service caller.

The scripted robot plays the simulator's part by hand: it publishes the three
sensors stamped with a time it chooses, then /clock at that time, and records the
controller's commands and states, so a test can drive the controller tick by tick
in sim time.
"""

from __future__ import annotations

import math
from typing import Any

from conftest import RosWorld
from wheelarm_control.conventions import (
    pitch_quaternion,
    set_stamp,
    stamp_ns,
    wheel_encoder_from_q2,
)

__all__ = ["PERIOD_NS", "ScriptedRobot", "call", "stamp_ns"]

PERIOD_NS = 10_000_000


def call(ros: RosWorld, node: Any, srv_type: Any, name: str, request: Any, timeout_s=10.0) -> Any:
    """Call a service through DDS, as the ros2 CLI would, spinning the test's executor."""
    client = node.create_client(srv_type, name)
    try:
        assert ros.spin_until(lambda: client.service_is_ready(), timeout_s), name
        future = client.call_async(request)
        assert ros.spin_until(future.done, timeout_s), name
        return future.result()
    finally:
        node.destroy_client(client)


class ScriptedRobot:
    """A plain node with the simulator's publishers and the controller's outputs recorded."""

    def __init__(self, ros: RosWorld, names=("wheel_left", "wheel_right", "arm_left", "arm_right")):
        import rclpy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu, JointState

        from wheelarm_control.ros.qos import CLOCK_PUB_QOS, COMMAND_QOS, SENSOR_PUB_QOS, STATE_QOS
        from wheelarm_msgs.msg import ControllerState, MotorCommand

        self.ros = ros
        self.node = ros.add(rclpy.create_node("scripted_robot", context=ros.context))
        self.imu_pub = self.node.create_publisher(Imu, "imu/data", SENSOR_PUB_QOS)
        self.gyro_pub = self.node.create_publisher(Imu, "gyro/data", SENSOR_PUB_QOS)
        self.joint_pub = self.node.create_publisher(JointState, "joint_states", SENSOR_PUB_QOS)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", CLOCK_PUB_QOS)
        self.commands: list[Any] = []
        self.states: list[Any] = []
        self.node.create_subscription(
            MotorCommand, "motor_command", self.commands.append, COMMAND_QOS
        )
        self.node.create_subscription(
            ControllerState, "controller/state", self.states.append, STATE_QOS
        )
        self.names = list(names)
        self.Imu, self.JointState, self.Clock = Imu, JointState, Clock

    # ----------------------------------------------------------- messages

    def imu(
        self, t_ns: int, q1: float, quat: tuple | None = None, rate: tuple | None = None
    ) -> None:
        m = self.Imu()
        set_stamp(m.header.stamp, t_ns)
        x, y, z, w = quat if quat is not None else pitch_quaternion(q1)
        m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = x, y, z, w
        if rate is not None:  # a combined IMU: its own angular velocity
            m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = rate
        self.imu_pub.publish(m)

    def gyro(self, t_ns: int, dq1: float) -> None:
        m = self.Imu()
        set_stamp(m.header.stamp, t_ns)
        m.orientation_covariance[0] = -1.0
        m.angular_velocity.y = dq1
        self.gyro_pub.publish(m)

    def joints(
        self, t_ns: int, wheel: float, arm: float, names=None, position=None, velocity=None
    ) -> None:
        m = self.JointState()
        set_stamp(m.header.stamp, t_ns)
        m.name = list(names) if names is not None else self.names
        m.position = position if position is not None else [wheel, wheel, arm, arm]
        if velocity is not None:
            m.velocity = list(velocity)
        self.joint_pub.publish(m)

    def clock(self, t_ns: int) -> None:
        m = self.Clock()
        set_stamp(m.clock, t_ns)
        self.clock_pub.publish(m)

    # ----------------------------------------------------------- driving

    def wait_connected(self, timeout_s: float = 10.0) -> None:
        """Until the controller subscribes to our topics and publishes its outputs."""
        pubs = (self.imu_pub, self.gyro_pub, self.joint_pub, self.clock_pub)
        assert self.ros.spin_until(
            lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout_s
        ), "controller did not subscribe"

    def tick(
        self,
        t_ns: int,
        q1: float = math.pi / 2,
        dq1: float = 0.0,
        q2: float = 0.0,
        q3: float = math.radians(-120.0),
        *,
        sensors: tuple[str, ...] = ("imu", "gyro", "joints"),
        timeout_s: float = 10.0,
    ) -> Any:
        """Publish the sensors at t_ns (model angles), then /clock; return the state of t_ns."""
        if "imu" in sensors:
            self.imu(t_ns, q1)
        if "gyro" in sensors:
            self.gyro(t_ns, dq1)
        if "joints" in sensors:
            self.joints(t_ns, wheel_encoder_from_q2(q2, q1), q3)
        return self.advance(t_ns, timeout_s)

    def advance(self, t_ns: int, timeout_s: float = 10.0) -> Any:
        """Publish /clock = t_ns and spin until the controller's state for t_ns arrives."""
        self.clock(t_ns)

        def got() -> bool:
            return any(stamp_ns(s.header.stamp) == t_ns for s in self.states[-3:])

        assert self.ros.spin_until(got, timeout_s), f"no controller/state at t = {t_ns} ns"
        return next(s for s in reversed(self.states) if stamp_ns(s.header.stamp) == t_ns)

    def last_command(self, t_ns: int) -> Any:
        assert self.ros.spin_until(
            lambda: any(stamp_ns(c.header.stamp) == t_ns for c in self.commands[-3:]), 5.0
        ), f"no motor_command at t = {t_ns} ns in 5 s"
        return next(c for c in reversed(self.commands) if stamp_ns(c.header.stamp) == t_ns)
