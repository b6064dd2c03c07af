"""QoS profiles of wheelarm's topics, defined once and used at both ends.

The simulator (or a robot driver) publishes sensors RELIABLE so that a recorder
subscribing reliably captures every sample; the controller subscribes with
sensor-data QoS (best effort, keep last 5), which is compatible with a reliable
writer and never blocks on a slow reader. Commands and controller state are
reliable both ways: a lost command would stall a lockstep simulation.
"""

from __future__ import annotations

from typing import Any

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)


def _reliable(depth: int) -> QoSProfile:
    """Keep last ``depth``, reliable, volatile: every profile here but SENSOR_SUB_QOS."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


#: History of the publishers whose every message a bag must hold [samples]. A reliable
#: writer resends only what its history still holds, so a recorder that lags further loses
#: the rest: a lockstep run goes about 9x real time, where a depth of 10 (100 ms of a
#: 100 Hz stream) was 11 ms of wall time, and a loaded CI machine lost 11 samples in a
#: row of each sensor. 1000 is 10 s of a 100 Hz stream, about a second of wall time there.
RECORDED_HISTORY_DEPTH = 1000

#: Sensor publishers (imu/data, gyro/data, joint_states, sim/true_state, robot_markers).
SENSOR_PUB_QOS = _reliable(RECORDED_HISTORY_DEPTH)

#: Sensor subscriptions of the controller: best effort, keep last 5.
SENSOR_SUB_QOS = qos_profile_sensor_data

#: motor_command (and the effort command), subscriptions: the newest 10.
COMMAND_QOS = _reliable(10)

#: motor_command (and the effort command), the controller's publisher: the history a
#: recorder needs (a reliable writer serves the subscriptions' depth 10 too).
COMMAND_PUB_QOS = _reliable(RECORDED_HISTORY_DEPTH)

#: controller/state, both ends.
STATE_QOS = _reliable(RECORDED_HISTORY_DEPTH)

#: /clock publisher of the lockstep simulator. rclpy's TimeSource subscribes
#: best effort with depth 1, which a reliable writer serves.
CLOCK_PUB_QOS = _reliable(1)

#: /diagnostics (diagnostic_aggregator uses depth 10 reliable).
DIAGNOSTICS_QOS = _reliable(10)

__all__ = [
    "CLOCK_PUB_QOS",
    "COMMAND_PUB_QOS",
    "COMMAND_QOS",
    "DIAGNOSTICS_QOS",
    "RECORDED_HISTORY_DEPTH",
    "SENSOR_PUB_QOS",
    "SENSOR_SUB_QOS",
    "STATE_QOS",
    "drop_builtin_event_handlers",
    "no_events_pub",
    "no_events_sub",
]


def no_events_pub() -> PublisherEventCallbacks:
    """Publisher event callbacks without rclpy's defaults (fewer waitables per spin).

    rclpy attaches an incompatible-QoS and an incompatible-type handler to every
    publisher and subscription by default; each is one more waitable that the
    single-threaded executor rebuilds its wait set with on every spin. The profiles
    here are compatible by construction, so the hot topics go without them.
    """
    return PublisherEventCallbacks(use_default_callbacks=False)


def no_events_sub() -> SubscriptionEventCallbacks:
    """Subscription event callbacks without rclpy's defaults (see :func:`no_events_pub`)."""
    return SubscriptionEventCallbacks(use_default_callbacks=False)


def drop_builtin_event_handlers(node: Any) -> None:
    """Take rclpy's default event handlers of a node's built-in entities out of its wait set.

    ``/parameter_events`` (every node) and the TimeSource's ``/clock`` subscription
    (``use_sim_time``) are created with the default incompatible-QoS/-type handlers:
    four waitables that cost the single-threaded executor about 25 us per spin (they
    only log a QoS or type mismatch). The handlers are destroyed, leaving the entities
    as if created with :func:`no_events_pub` / :func:`no_events_sub`. Idempotent; call
    it after the node is constructed.
    """
    waiting = list(node.waitables)
    for entity in (*node.publishers, *node.subscriptions):
        handlers = entity.event_handlers
        if not handlers:
            continue
        for handler in handlers:
            if handler in waiting:
                node.remove_waitable(handler)
            handler.destroy()
        entity.event_handlers = []
