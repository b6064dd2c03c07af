"""``ros2 run wheelarm_sim estimate_markers``: the robot as the controller believes it is.

Subscribes to ``controller/state`` (wheelarm_msgs/ControllerState: the estimate
``q_rad``) and draws it on ``robot_markers`` in the namespace ``estimate``, translucent,
beside the simulator's true state (namespace ``true``): what the controller believes,
beside what is. A small node of its own, so the controller's loop is untouched.

Parameters: ``robot_params_file`` (the robot YAML that sizes the drawing; empty =
config/robot.yaml of wheelarm_control). The drawing is stamped with the state's stamp,
so it follows sim time in lockstep with no ``use_sim_time`` needed.
"""

from __future__ import annotations

import sys
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from wheelarm_control import share
from wheelarm_control.conventions import stamp_ns
from wheelarm_control.errors import WheelarmError
from wheelarm_control.params import load_robot_params
from wheelarm_control.ros.qos import STATE_QOS, drop_builtin_event_handlers, no_events_sub
from wheelarm_control.ros.spin import run_node
from wheelarm_msgs.msg import ControllerState

from .marker_pub import MarkerPublisher
from .robot_markers import ESTIMATE_MATCHED_LINE

__all__ = ["EstimateMarkersNode", "main"]


#: How often the node looks whether the controller's state publisher is matched [s].
MATCH_POLL_S = 0.05


class EstimateMarkersNode(Node):
    """Draws ``controller/state``'s estimate on ``robot_markers`` (namespace ``estimate``).

    Raises
    ------
    ParamError
        The robot file cannot be read or breaks a rule.
    """

    def __init__(self, node_name: str = "estimate_markers", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter(
            "robot_params_file",
            "",
            ParameterDescriptor(
                description="robot YAML that sizes the drawing; empty = config/robot.yaml "
                "of wheelarm_control",
                read_only=True,
            ),
        )
        path = self.get_parameter("robot_params_file").value or str(share.config_file("robot.yaml"))
        self._markers = MarkerPublisher(self, load_robot_params(path), ns="estimate", estimate=True)
        self._sub = self.create_subscription(
            ControllerState,
            "controller/state",
            self._on_state,
            STATE_QOS,
            event_callbacks=no_events_sub(),
        )
        drop_builtin_event_handlers(self)
        self.get_logger().info(
            f"drawing {self._sub.topic_name}'s estimate on {self._markers.topic_name} "
            "(namespace estimate)"
        )
        # said once the controller's publisher is matched: the main job waits for it, since a
        # lockstep run is far along before a late match (the trail would miss the start)
        self._match_timer = self.create_timer(MATCH_POLL_S, self._check_matched)

    def _check_matched(self) -> None:
        n = self._sub.get_publisher_count()
        if n > 0:
            self.get_logger().info(f"{ESTIMATE_MATCHED_LINE} ({n} publisher(s))")
            self.destroy_timer(self._match_timer)

    def _on_state(self, msg: ControllerState) -> None:
        try:
            q = msg.q_rad
            self._markers.update(stamp_ns(msg.header.stamp), float(q[0]), float(q[1]), float(q[2]))
        except Exception as err:  # a drawing never takes the node down
            self.get_logger().error(f"drawing failed: {err!r}", throttle_duration_sec=1.0)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_sim estimate_markers``."""
    return run_node("estimate_markers", argv, EstimateMarkersNode, errors=(WheelarmError,))


if __name__ == "__main__":
    sys.exit(main())
