"""Every service request a node gets is answered, never fatal (rclpy).

rclpy lets an exception in a service callback escape the executor's spin: the
process dies (``[FATAL] Exception in 'services' callback``). Its own lifecycle
``change_state`` service raises on every transition the current state does not allow
(``Transition is not registered``), and its parameter services raise on a parameter
type they do not know. :func:`guard_services` wraps the callback of each service of a
node so that a request is always answered:

* ``change_state``: a transition the state machine does not allow from the current
  state is refused before rclpy sees it (``success = false``), with the reason in one
  WARN line naming the allowed transitions;
* any other exception in any service: the request is refused in the response's own
  terms (``success = false`` and ``message``, or a failed ``SetParametersResult`` per
  parameter with the reason), and one WARN line names it.

Log lines are cut to :data:`wheelarm_control.log_text.LOG_LINE_MAX` characters.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import SetParametersResult

from ..log_text import cut

__all__ = ["change_state_refusal", "guard_services", "refuse_response"]


def change_state_refusal(
    transition_id: int, label: str, state: str, allowed: list[tuple[int, str]]
) -> str:
    """Why a ``change_state`` request may not run ('' if it may).

    Parameters
    ----------
    transition_id : int
        ``request.transition.id`` (used when ``label`` is empty).
    label : str
        ``request.transition.label`` ('' = by id).
    state : str
        The current state's label.
    allowed : list of (id, label)
        The transitions the state machine allows from ``state``.
    """
    if label:
        ok = any(label == lb for _, lb in allowed)
    else:
        ok = any(transition_id == i for i, _ in allowed)
    if ok:
        return ""
    asked = f"transition {label!r}" if label else f"transition id {transition_id}"
    names = ", ".join(f"{lb} ({i})" for i, lb in allowed) or "none"
    return f"change_state refused: {asked} is not allowed from {state} (allowed: {names})"


def refuse_response(response: Any, request: Any, reason: str) -> Any:
    """Fill a service response with a refusal in its own terms; return it."""
    if hasattr(response, "success"):
        response.success = False
    if hasattr(response, "message"):
        response.message = reason
    if hasattr(response, "successful"):  # type_description_interfaces
        response.successful = False
    if hasattr(response, "failure_reason"):
        response.failure_reason = reason
    if hasattr(response, "results") and hasattr(request, "parameters"):  # SetParameters
        response.results = [
            SetParametersResult(successful=False, reason=reason) for _ in request.parameters
        ]
    elif hasattr(response, "result") and isinstance(response.result, SetParametersResult):
        response.result = SetParametersResult(successful=False, reason=reason)
    return response


def _guarded(node: Any, service: Any, callback: Callable[[Any, Any], Any]) -> Callable:
    name = service.srv_name
    response_type = service.srv_type.Response

    def guarded(request: Any, response: Any) -> Any:
        try:
            out = callback(request, response)
            if isinstance(out, response_type):
                return out
            reason = f"{name}: the handler gave no response ({type(out).__name__})"
        except Exception as err:
            reason = f"{name}: request refused: {type(err).__name__}: {err}"
        node.get_logger().warn(cut(" ".join(reason.split())))
        return refuse_response(response_type(), request, cut(reason))

    return guarded


def _change_state(node: Any, inner: Callable[[Any, Any], Any]) -> Callable:
    """The ``change_state`` callback with the transition checked against the state first."""

    def change_state(request: Any, response: Any) -> Any:
        sm = node._state_machine
        state = sm.current_state[1]
        allowed = [(t[0], t[1]) for t in sm.available_transitions]
        why = change_state_refusal(request.transition.id, request.transition.label, state, allowed)
        if why:
            node.get_logger().warn(cut(why))
            response.success = False
            return response
        return inner(request, response)

    return change_state


def guard_services(node: Any) -> None:
    """Wrap the callback of every service of ``node`` (created so far); idempotent."""
    for service in list(node.services):
        callback = service.callback
        if getattr(callback, "_wheelarm_guarded", False):
            continue
        if service.srv_type is ChangeState and hasattr(node, "_state_machine"):
            callback = _change_state(node, callback)
        guarded = _guarded(node, service, callback)
        guarded._wheelarm_guarded = True  # type: ignore[attr-defined]
        service.callback = guarded
