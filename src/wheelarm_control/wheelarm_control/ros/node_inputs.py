"""The controller node's sensor callbacks (sensor_msgs): decode, store, never raise.

:class:`SensorInputs` is the part of :class:`wheelarm_control.ros.node.ControllerNode` that
the ``imu/data``, ``gyro/data`` and ``joint_states`` subscriptions call. Each callback
passes its message and the receive time (node clock) to the pure decoding that the bag
tools use too (:func:`wheelarm_control.sensor_decoding.decode_sensor`), which fills the
latest-value slots (:class:`wheelarm_control.tick.Samples`) or gives the reason to
refuse it (``Samples.refuse``: the next tick faults).
"""

from __future__ import annotations

import time
from typing import Any

from sensor_msgs.msg import Imu, JointState

from ..sensor_decoding import decode_sensor

__all__ = ["SensorInputs"]


class SensorInputs:
    """Mixin of the controller node: its subscription callbacks.

    Uses the node's ``_samples`` (latest-value slots), ``_rt`` (the configuration in
    force), ``_joints`` (the JointMap of the configured names), ``_clock`` and
    ``_arrivals`` (messages per topic, running totals).
    """

    def _on_imu(self, msg: Imu) -> None:
        self._take("imu/data", msg)

    def _on_gyro(self, msg: Imu) -> None:
        self._take("gyro/data", msg)

    def _on_joints(self, msg: JointState) -> None:
        self._take("joint_states", msg)

    def _take(self, topic: str, msg: Any) -> None:
        """Decode msg (:func:`wheelarm_control.sensor_decoding.decode_sensor`) at the
        node clock's now; its refusal, or any exception, refuses the message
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
            rt = self._rt
            rx = self._clock.now().nanoseconds
            bad = decode_sensor(rt.sensors, rt.tick, self._joints, self._samples, topic, msg, rx)
        except Exception as err:
            bad = f"bad message: {err!r}"
        if bad:
            self._samples.refuse(f"{topic}: {bad}")
