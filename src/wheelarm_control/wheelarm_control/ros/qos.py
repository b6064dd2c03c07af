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


#: Sensor publishers (imu/data, gyro/data, joint_states, sim/true_state).
SENSOR_PUB_QOS = _reliable(10)

#: Sensor subscriptions of the controller: best effort, keep last 5.
SENSOR_SUB_QOS = qos_profile_sensor_data

#: motor_command, both ends.
COMMAND_QOS = _reliable(10)

#: controller/state, both ends.
STATE_QOS = COMMAND_QOS

#: /clock publisher of the lockstep simulator. rclpy's TimeSource subscribes
#: best effort with depth 1, which a reliable writer serves.
CLOCK_PUB_QOS = _reliable(1)

#: /diagnostics (diagnostic_aggregator uses depth 10 reliable).
DIAGNOSTICS_QOS = _reliable(10)

__all__ = [
    "CLOCK_PUB_QOS",
    "COMMAND_QOS",
    "DIAGNOSTICS_QOS",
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
