"""Sensor decoding, pure: one message in, the latest-value slots updated or a refusal out.

The controller node's subscriptions (:mod:`wheelarm_control.ros.node_inputs`) and the
bag tools (``wheelarm_bag.series``, ``wheelarm_bag.rerun``) call the same
:func:`decode_sensor`, so a re-run of a bag decodes every robot setup the node
accepts: one combined IMU (``rate_from_imu``), an IMU mounted turned
(``imu_mount_rpy_deg``), broadcaster-shaped ``joint_states`` (every joint, any
order) and encoder velocities (``use_encoder_velocities``).

Each message is checked (non-finite values, the IMU frame, a unit quaternion, joint
names and lengths, the stamp rules of :func:`wheelarm_control.tick.stamp_rule` and
:func:`wheelarm_control.tick.gyro_step_rule`) and either its fields, in the model's
variables, and the receive time go into a :class:`wheelarm_control.tick.Samples`, or
the reason it is refused is returned (the caller refuses it: the next tick faults).
A sample whose stamp is implausible is counted and dropped, not refused.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from .conventions import (
    ImuMount,
    JointMap,
    imu_nonfinite,
    pitch_from_quaternion,
    stamp_ns,
    unit_quaternion_error,
)
from .tick import Samples, TickConfig, gyro_step_rule

__all__ = ["SensorSetup", "decode_sensor"]


class SensorSetup(NamedTuple):
    """How the robot's sensors are set up (the node parameters that decoding reads).

    Built from the node's parameter values by
    :func:`wheelarm_control.node_params.sensor_setup`.

    Attributes
    ----------
    joint_names : 4 str
        wheel left, wheel right, arm left, arm right, as named in ``joint_states``.
    imu_mount : ImuMount
        The IMU's mounting rotation in base_link (``imu_mount_rpy_deg``).
    rate_from_imu : bool
        dq1 from imu/data's angular velocity (one combined IMU); gyro/data is not read.
    imu_frame_id : str
        The frame imu/data must carry ('' = any).
    use_encoder_velocities : bool
        dq2, dq3 from the joint_states velocities when present (read by the tick).
    """

    joint_names: tuple[str, str, str, str]
    imu_mount: ImuMount
    rate_from_imu: bool
    imu_frame_id: str
    use_encoder_velocities: bool = False

    def topics(self) -> tuple[str, ...]:
        """The sensor topics this setup reads (no gyro/data with a combined IMU)."""
        if self.rate_from_imu:
            return ("imu/data", "joint_states")
        return ("imu/data", "gyro/data", "joint_states")


def decode_sensor(
    setup: SensorSetup,
    tc: TickConfig,
    joints: JointMap,
    samples: Samples,
    topic: str,
    msg: Any,
    rx_ns: int,
) -> str:
    """Decode one sensor message into ``samples``; '' or the reason it is refused.

    Parameters
    ----------
    setup : SensorSetup
    tc : TickConfig
        The bounds (stamp tolerance, rate of change of dq1) and the control period.
    joints : JointMap
        Of ``setup.joint_names`` (it caches the name order of the last message).
    samples : Samples
        The slots so far; updated in place when the message is accepted.
    topic : str
        ``imu/data``, ``gyro/data`` or ``joint_states`` (no leading '/'); gyro/data
        with ``setup.rate_from_imu`` is ignored, as the node does not subscribe to it.
    msg : sensor_msgs/Imu or sensor_msgs/JointState (or any object of their fields)
    rx_ns : int, ns
        When the message was received (the controller's clock).
    """
    if topic == "imu/data":
        return _imu(setup, tc, samples, msg, rx_ns)
    if topic == "gyro/data":
        return "" if setup.rate_from_imu else _gyro(tc, samples, msg, rx_ns)
    if topic == "joint_states":
        return _joints(tc, joints, samples, msg, rx_ns)
    raise ValueError(f"{topic!r} is not a sensor topic")


def _imu(setup: SensorSetup, tc: TickConfig, sm: Samples, msg: Any, rx: int) -> str:
    """q1 from the orientation (pitch about +y), with a combined IMU dq1 too."""
    bad = imu_nonfinite(msg)
    if bad:
        return f"non-finite {bad}"
    if setup.imu_frame_id and msg.header.frame_id != setup.imu_frame_id:
        return f"frame_id {msg.header.frame_id!r}, expected {setup.imu_frame_id!r}"
    o = msg.orientation
    bad = unit_quaternion_error(o.x, o.y, o.z, o.w)
    if bad:
        return bad
    if not _accept_stamp(tc, sm, "imu/data", msg, rx):
        return ""
    mount = setup.imu_mount
    sm.q1_rad = pitch_from_quaternion(*mount.body_quaternion(o.x, o.y, o.z, o.w))
    sm.imu_rx_ns = rx
    if setup.rate_from_imu:
        w = msg.angular_velocity
        dq1 = mount.body_rate_y(w.x, w.y, w.z)
        bad = _gyro_step(tc, sm, msg, rx, dq1)
        sm.dq1_rad_s = dq1
        sm.gyro_rx_ns = rx
        return bad
    return ""


def _gyro(tc: TickConfig, sm: Samples, msg: Any, rx: int) -> str:
    """dq1 = angular_velocity.y (a rate gyro along base_link's axes) and the receive time."""
    bad = imu_nonfinite(msg)
    if bad:
        return f"non-finite {bad}"
    if not _accept_stamp(tc, sm, "gyro/data", msg, rx):
        return ""
    dq1 = msg.angular_velocity.y
    bad = _gyro_step(tc, sm, msg, rx, dq1)
    sm.dq1_rad_s = dq1
    sm.gyro_rx_ns = rx
    return bad


def _gyro_step(tc: TickConfig, sm: Samples, msg: Any, rx: int, dq1: float) -> str:
    """The rate-of-change rule (tick.gyro_step_rule) on a new gyro sample; remember it."""
    stamp = stamp_ns(msg.header.stamp)
    t_ns = stamp if stamp > 0 else rx
    bad = gyro_step_rule(sm.gyro_prev, t_ns, dq1, tc.limits.rate_change_rad_s2, tc.period_ns)
    sm.gyro_prev = (t_ns, dq1)
    return f"implausible rate: {bad}" if bad else ""


def _joints(tc: TickConfig, joints: JointMap, sm: Samples, msg: Any, rx: int) -> str:
    """The four encoder angles (by name, velocities too if present), the stamp, rx."""
    if not _accept_stamp(tc, sm, "joint_states", msg, rx):
        return ""
    bad = joints.decode(msg, sm.joint_pos_rad, sm.joint_vel_rad_s)
    if bad:
        return bad
    sm.joint_has_vel = len(msg.velocity) > 0
    stamp = stamp_ns(msg.header.stamp)
    sm.joint_stamp_ns = stamp if stamp > 0 else rx
    sm.joint_rx_ns = rx
    return ""


def _accept_stamp(tc: TickConfig, sm: Samples, topic: str, msg: Any, rx: int) -> bool:
    """The stamp rules (tick.stamp_rule); an unset stamp (0) passes (received now)."""
    stamp = stamp_ns(msg.header.stamp)
    if stamp == 0:
        return True
    return sm.accept_stamp(topic, stamp, rx, round(tc.limits.stamp_future_s * 1e9))
