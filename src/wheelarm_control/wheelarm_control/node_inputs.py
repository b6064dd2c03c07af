"""The controller node's sensor callbacks (sensor_msgs): check, store, never raise.

:class:`SensorInputs` is the part of :class:`wheelarm_control.node.ControllerNode` that
the ``imu/data``, ``gyro/data`` and ``joint_states`` subscriptions call. Each callback
checks its message (non-finite values, the IMU frame, a unit quaternion, joint names and
lengths, the stamp rules) and either copies the fields it needs and the receive time
(node clock) into the latest-value slots (:class:`wheelarm_control.tick.Samples`) or
refuses it (``Samples.refuse``: the next tick faults). The conventions are those of
:mod:`wheelarm_control.conventions`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from sensor_msgs.msg import Imu, JointState

from .conventions import imu_nonfinite, pitch_from_quaternion, stamp_ns, unit_quaternion_error
from .tick import gyro_step_rule

__all__ = ["SensorInputs"]


class SensorInputs:
    """Mixin of the controller node: its subscription callbacks.

    Uses the node's ``_samples`` (latest-value slots), ``_rt`` (the configuration in
    force), ``_joints`` (the JointMap of the configured names), ``_clock`` and
    ``_arrivals`` (messages per topic, running totals).
    """

    def _on_imu(self, msg: Imu) -> None:
        self._take("imu/data", self._store_imu, msg)

    def _on_gyro(self, msg: Imu) -> None:
        self._take("gyro/data", self._store_gyro, msg)

    def _on_joints(self, msg: JointState) -> None:
        self._take("joint_states", self._store_joints, msg)

    def _take(self, topic: str, store: Callable[[str, Any], str], msg: Any) -> None:
        """Call ``store(topic, msg)``; its refusal, or any exception, refuses the message
        (never raises). A flooding topic is refused first, and then ignored until the
        tick has closed its subscription (:meth:`_close_flooded`)."""
        self._arrivals[topic] += 1  # (the period watch names a flood by them)
        if topic in self._flooded:
            return
        try:
            flood = self._flood_gates[topic].arrive(time.monotonic())
            if flood:
                self._flooded.add(topic)
                self._samples.refuse(f"{topic}: {flood}; its subscription is closed until ~/reset")
                return
            bad = store(topic, msg)
        except Exception as err:
            bad = f"bad message: {err!r}"
        if bad:
            self._samples.refuse(f"{topic}: {bad}")

    def _store_imu(self, topic: str, msg: Imu) -> str:
        """Store q1 from the orientation (pitch about +y), with a combined IMU dq1 too."""
        sm = self._samples
        rt = self._rt
        bad = imu_nonfinite(msg)
        if bad:
            return f"non-finite {bad}"
        if rt.imu_frame_id and msg.header.frame_id != rt.imu_frame_id:
            return f"frame_id {msg.header.frame_id!r}, expected {rt.imu_frame_id!r}"
        o = msg.orientation
        bad = unit_quaternion_error(o.x, o.y, o.z, o.w)
        if bad:
            return bad
        rx = self._clock.now().nanoseconds
        if not self._accept_stamp(topic, msg, rx):
            return ""
        mount = rt.imu_mount
        sm.q1_rad = pitch_from_quaternion(*mount.body_quaternion(o.x, o.y, o.z, o.w))
        sm.imu_rx_ns = rx
        if rt.rate_from_imu:
            w = msg.angular_velocity
            dq1 = mount.body_rate_y(w.x, w.y, w.z)
            bad = self._gyro_step(msg, rx, dq1)
            sm.dq1_rad_s = dq1
            sm.gyro_rx_ns = rx
            return bad
        return ""

    def _store_gyro(self, topic: str, msg: Imu) -> str:
        """Store dq1 = angular_velocity.y and the receive time."""
        sm = self._samples
        bad = imu_nonfinite(msg)
        if bad:
            return f"non-finite {bad}"
        rx = self._clock.now().nanoseconds
        if not self._accept_stamp(topic, msg, rx):
            return ""
        dq1 = msg.angular_velocity.y  # a rate gyro along base_link's axes
        bad = self._gyro_step(msg, rx, dq1)
        sm.dq1_rad_s = dq1
        sm.gyro_rx_ns = rx
        return bad

    def _gyro_step(self, msg: Imu, rx_ns: int, dq1: float) -> str:
        """The rate-of-change rule (tick.gyro_step_rule) on a new gyro sample; remember it."""
        sm = self._samples
        stamp = stamp_ns(msg.header.stamp)
        t_ns = stamp if stamp > 0 else rx_ns
        tc = self._rt.tick
        bad = gyro_step_rule(sm.gyro_prev, t_ns, dq1, tc.limits.rate_change_rad_s2, tc.period_ns)
        sm.gyro_prev = (t_ns, dq1)
        return f"implausible rate: {bad}" if bad else ""

    def _store_joints(self, topic: str, msg: JointState) -> str:
        """Store the four encoder angles (by name), the stamp and the receive time."""
        sm = self._samples
        rx = self._clock.now().nanoseconds
        if not self._accept_stamp(topic, msg, rx):
            return ""
        bad = self._joints.decode(msg, sm.joint_pos_rad, sm.joint_vel_rad_s)
        if bad:
            return bad
        sm.joint_has_vel = len(msg.velocity) > 0
        stamp = stamp_ns(msg.header.stamp)
        sm.joint_stamp_ns = stamp if stamp > 0 else rx
        sm.joint_rx_ns = rx
        return ""

    def _accept_stamp(self, topic: str, msg: Any, rx_ns: int) -> bool:
        """The stamp rules (tick.stamp_rule); an unset stamp (0) passes (received now)."""
        stamp = stamp_ns(msg.header.stamp)
        if stamp == 0:
            return True
        tol_ns = round(self._rt.tick.limits.stamp_future_s * 1e9) if self._rt else 0
        return self._samples.accept_stamp(topic, stamp, rx_ns, tol_ns)
