"""The controller node's services (rclpy, std_srvs/Trigger): ``~/start``, ``~/stop``, ``~/reset``.

:class:`TriggerServices` is the part of :class:`wheelarm_control.ros.node.ControllerNode`
that creates the three services and answers them. ``~/start`` configures and
activates as needed, or restarts the transformation when active; ``~/stop``
deactivates (zero current); ``~/reset`` clears a fault and restarts the estimator and
supervisor. No handler raises: a failure is ``success = False`` with the reason, and
every service of the node (the lifecycle and parameter services too) is guarded by
:func:`wheelarm_control.ros.node_guard.guard_services`: a request is always answered.
"""

from __future__ import annotations

from typing import Any

from rclpy.lifecycle import TransitionCallbackReturn
from std_srvs.srv import Trigger

from .node_guard import guard_services

__all__ = ["TriggerServices"]


class TriggerServices:
    """Mixin of the controller node (a ``LifecycleNode``): its Trigger services.

    Uses the node's ``lifecycle_state()``, ``_reset_run()`` and ``_state`` (the tick
    state: the supervisor's fault reason).
    """

    def _create_services(self) -> None:
        """Create ``~/start``, ``~/stop`` and ``~/reset``; guard every service of the node."""
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        guard_services(self)

    def _srv_start(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Configure and activate as needed; when active, restart the transformation."""
        try:
            label = self.lifecycle_state()
            if label == "unconfigured":
                if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                    response.success, response.message = False, "configure failed (see log)"
                    return response
                label = self.lifecycle_state()
            if label == "inactive":
                ok = self.trigger_activate() == TransitionCallbackReturn.SUCCESS
                response.success = ok
                response.message = "activated" if ok else "activate failed"
            elif label == "active":
                self._reset_run()
                response.success, response.message = True, "restarted"
            else:
                response.success, response.message = False, f"cannot start from {label}"
        except Exception as err:
            response.success, response.message = False, f"start failed: {err!r}"
        return response

    def _srv_stop(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Deactivate (one zero command, timer stopped)."""
        try:
            if self.lifecycle_state() != "active":
                response.success, response.message = False, "not active"
                return response
            ok = self.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
            response.success, response.message = ok, "deactivated" if ok else "deactivate failed"
        except Exception as err:
            response.success, response.message = False, f"stop failed: {err!r}"
        return response

    def _srv_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Clear a fault and restart the estimator and supervisor (fresh data required)."""
        try:
            label = self.lifecycle_state()
            if label == "finalized":
                response.success, response.message = False, "cannot reset: the node is finalized"
                return response
            reason = self._state.sup.fault_reason
            self._reset_run()
            response.success = True
            response.message = f"reset (cleared fault: {reason})" if reason else "reset"
            self.get_logger().info(
                f"{response.message}: the run starts again once every sensor is fresh"
            )
        except Exception as err:
            response.success, response.message = False, f"reset failed: {err!r}"
        return response
