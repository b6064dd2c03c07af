"""The transformation controller as a managed (lifecycle) ROS 2 node.

``ros2 run wheelarm_control controller --ros-args --params-file config/controller.yaml``

The node is a thin adapter: subscription callbacks copy the fields they need and
the receive time into latest-value slots (:class:`wheelarm_control.tick.Samples`); a
timer on the node clock (ROS time, so ``use_sim_time`` works) runs the pure tick once
per control period, fills reused messages and publishes them.

The sensor conventions (frames, signs, what each field means) are those of
:mod:`wheelarm_control.conventions`; the tick is :func:`wheelarm_control.tick.tick`;
parameters and their validation are :mod:`wheelarm_control.node_params`.

Safety: a sensor not received within ``sensor_timeout_periods`` control periods,
a NaN/Inf anywhere in an input, unknown/missing/duplicate joint names or
mismatched array lengths, a non-unit quaternion, |q1| > ``q1_limit_deg`` or a
near-singular B put the node in FAULT: zero current, the reason in
``controller/state`` and a throttled log, latched until ``~/reset`` or ``~/start``
(or a new activation). No exception escapes a callback.

Services (std_srvs/Trigger): ``~/start`` configures and activates as needed, or
restarts the transformation when active; ``~/stop`` deactivates (zero current);
``~/reset`` clears a fault and restarts the estimator and supervisor.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from wheelarm_msgs.msg import ControllerState

from .command_out import CommandOut
from .conventions import (
    JointMap,
    imu_nonfinite,
    pitch_from_quaternion,
    set_stamp,
    stamp_ns,
    unit_quaternion_error,
)
from .diagnostics import controller_status
from .errors import ParamError
from .node_params import (
    SCHEMA,
    Runtime,
    build_runtime,
    coerce_integers,
    design_lines,
    one_line,
    override_problem,
    params_file_warning,
    params_files,
    plain,
    unknown_parameter_warning,
)
from .param_schema import ParamSpec
from .qos import (
    DIAGNOSTICS_QOS,
    SENSOR_SUB_QOS,
    STATE_QOS,
    drop_builtin_event_handlers,
    no_events_pub,
    no_events_sub,
)
from .spin import make_executor, parse_node_args, spin_until_signal
from .startup_watch import StartupWatch
from .supervisor import Mode, SupervisorState, fault
from .tick import SENSORS, Samples, TickOutput, initial_tick_state, tick

__all__ = ["ControllerNode", "main"]

#: At exit, how long the last zero-current command may wait for its acknowledgements [s].
EXIT_ACK_TIMEOUT_S = 1.0

_LEVELS = {
    "OK": DiagnosticStatus.OK,
    "WARN": DiagnosticStatus.WARN,
    "ERROR": DiagnosticStatus.ERROR,
}

# ------------------------------------------------------------------ the node


def _descriptor(name: str, spec: ParamSpec) -> ParameterDescriptor:
    """The parameter's descriptor from its schema row (``ros2 param describe`` shows it)."""
    desc = ParameterDescriptor(
        name=name, description=spec.describe(), read_only=spec.read_only, dynamic_typing=False
    )
    if spec.lo is not None and spec.hi is not None:
        rng = spec.range_text()
        if spec.kind == "int":
            desc.integer_range = [
                IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)
            ]
        else:  # a double, or each element of a double array
            desc.floating_point_range = [
                FloatingPointRange(from_value=spec.lo, to_value=spec.hi, step=0.0)
            ]
        each = "each element " if spec.kind == "floats" else ""
        desc.additional_constraints = (
            f"{each}in {rng}; an integer is accepted and converted to a double"
            if spec.kind in ("float", "floats")
            else f"in {rng}"
        )
    return desc


class ControllerNode(LifecycleNode):
    """The lifecycle controller node.

    Parameters
    ----------
    node_name : str
    **kwargs
        Forwarded to ``LifecycleNode`` (``context``, ``parameter_overrides``, ``cli_args``...).

    Lifecycle: ``on_configure`` validates the parameters (FAILURE on a ParamError,
    logged), logs Proposition 1 and Assumption 1 margins and gamma, creates the
    publishers and subscriptions; ``on_activate`` resets the estimator and supervisor
    and starts the timer (no non-zero current before fresh measurements of all three
    sensors); ``on_deactivate`` publishes one zero command and stops the timer;
    ``on_cleanup``/``on_shutdown`` undo configure (safe twice); ``on_error`` commands
    zero current.
    """

    def __init__(
        self,
        node_name: str = "controller",
        *,
        global_args: Sequence[str] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        self._names: list[str] = []
        #: start-up values that could not be declared: name -> reason (configure refuses)
        self._bad_overrides: dict[str, str] = {}
        #: why the last configure or activate failed ('' if it did not)
        self.start_failure = ""
        self._declare_parameters()
        args = list(kwargs.get("cli_args") or ())
        if kwargs.get("use_global_arguments", True):
            args += list(global_args or ())
        self._warn_start_values(args)
        self._rt: Runtime | None = None
        self._pending: tuple[Runtime, dict[str, Any]] | None = None
        self.add_pre_set_parameters_callback(self._on_pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_post_set_parameters)

        self._cmd_out: CommandOut | None = None  # motor_command or effort commands
        self._state_pub: Any = None
        self._diag_pub: Any = None
        self._subs: list[Any] = []
        self._timer: Any = None
        self._clock = self.get_clock()
        drop_builtin_event_handlers(self)  # /parameter_events, /clock: fewer waitables per spin

        self._state_msg = ControllerState()
        self._diag_msg = DiagnosticArray()
        self._reset_run()

        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        # names a clock mismatch or a missing sensor in one WARN line (steady timer, 1 Hz)
        self._watch = StartupWatch(
            self,
            SENSORS,
            self._startup_phase,
            command_topic=lambda: self._cmd_out.publisher.topic_name if self._cmd_out else None,
            refuse=lambda reason: self._samples.refuse(reason),
        )

        if (
            self.get_parameter("autostart").value is True
            and self.trigger_configure() == TransitionCallbackReturn.SUCCESS
        ):
            self.trigger_activate()

    # ---------------------------------------------------------------- parameters

    def _declare_parameters(self) -> None:
        """Declare every parameter of the schema with its range in the descriptor.

        Numbers are statically typed doubles: an integer is converted (at start-up here,
        later by :meth:`_on_pre_set_parameters`), anything else of another type is
        refused. A start-up value that cannot be declared (wrong type, out of range) is
        not applied: the default is declared, the reason is kept, and configure fails
        with it until the parameter is set to a valid value.
        """
        overrides = self._parameter_overrides
        for name, spec in SCHEMA.items():
            if name in overrides:
                value = coerce_integers(name, plain(overrides[name].value))
                problem = override_problem(name, value)
                if problem:
                    self._bad_overrides[name] = problem
                    del overrides[name]
                else:
                    overrides[name] = Parameter(name, value=value)
            try:
                self.declare_parameter(name, spec.default, _descriptor(name, spec))
            except Exception as err:  # what the check above did not foresee
                self._bad_overrides[name] = f"controller.{name}: {one_line(str(err))}"
                overrides.pop(name, None)
                self.declare_parameter(name, spec.default, _descriptor(name, spec))
            self._names.append(name)

    def _warn_start_values(self, args: list[str]) -> None:
        """WARN about start-up values that go nowhere: unknown names, files for other nodes."""
        log = self.get_logger()
        declared = set(self._parameters)
        for name in sorted(set(self._parameter_overrides) - declared):
            log.warn(unknown_parameter_warning(name, declared))
        fqn = self.get_fully_qualified_name()
        for path in params_files(args):
            text = params_file_warning(path, fqn, declared)
            if text:
                log.warn(text)

    def _on_pre_set_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """An integer for a float parameter becomes the same double (``ros2 param set k1 3``)."""
        out = []
        for p in params:
            if p.name in SCHEMA and p.type_ in (
                Parameter.Type.INTEGER,
                Parameter.Type.INTEGER_ARRAY,
            ):
                value = coerce_integers(p.name, plain(p.value))
                p = Parameter(p.name, value=value) if value is not p.value else p
            out.append(p)
        return out

    def _values(self) -> dict[str, Any]:
        """Current values of the node's own parameters."""
        return {p.name: p.value for p in self.get_parameters(self._names)}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a batch laid over the current values; change nothing here."""
        try:
            values = self._values()
            for p in params:
                if p.name not in values:
                    continue  # use_sim_time and other Node parameters
                if p.type_ == Parameter.Type.NOT_SET:
                    raise ParamError(f"controller.{p.name}: cannot be unset")
                values[p.name] = p.value
            rt = build_runtime(values)
        except ParamError as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=f"invalid parameters: {err!r}")
        self._pending = (rt, values)
        return SetParametersResult(successful=True)

    def _on_post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply the validated candidate atomically (one assignment)."""
        for p in params:
            self._bad_overrides.pop(p.name, None)  # set to a valid value since
        pending, self._pending = self._pending, None
        if pending is None or self._rt is None:
            return  # unconfigured: configure reads the values
        rt = pending[0]
        if rt.joint_names != self._rt.joint_names:
            self._joints = JointMap(rt.joint_names)
        self._rt = rt
        changed = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters applied: {changed}")

    # ---------------------------------------------------------------- lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build and check the config; SUCCESS -> inactive, FAILURE -> unconfigured.

        Every failure (a rule, a start-up value that could not be applied, an LQR
        without solution, anything unforeseen) is one ERROR line ``configure failed:
        <reason>`` (also in :attr:`start_failure`), undoes what was made, and FAILURE:
        rclpy would turn an escaping exception into ERROR without a word.
        """
        try:
            if self._bad_overrides:
                raise ParamError(
                    "; ".join(self._bad_overrides.values()) + " (given at start-up, not applied)"
                )
            result = self._configure()
        except Exception as err:
            self._teardown()
            return self._start_failed("configure", err)
        self.start_failure = ""
        return result

    def _start_failed(self, what: str, err: Exception) -> TransitionCallbackReturn:
        """Log ``<what> failed: <reason>`` as one ERROR line; FAILURE."""
        reason = str(err) if isinstance(err, ParamError) else f"{type(err).__name__}: {err}"
        self.start_failure = f"{what} failed: {one_line(reason)}"
        self.get_logger().error(self.start_failure)
        return TransitionCallbackReturn.FAILURE

    def _configure(self) -> TransitionCallbackReturn:
        """What configure does; raises on a failure (on_configure reports it)."""
        rt = build_runtime(self._values())
        self._rt = rt
        self._log_design(rt)
        drop_builtin_event_handlers(self)  # a /clock subscription made since __init__
        self._cmd_out = CommandOut(self, rt.command_interface)
        self.get_logger().info(
            f"commands: {rt.command_interface} on {self._cmd_out.publisher.topic_name}"
            + (f", joints {list(rt.effort.joints)}" if rt.command_interface == "effort" else "")
        )
        self._state_pub = self.create_lifecycle_publisher(
            ControllerState, "controller/state", STATE_QOS, event_callbacks=no_events_pub()
        )
        self._diag_pub = self.create_lifecycle_publisher(
            DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS, event_callbacks=no_events_pub()
        )
        self._subs = [
            self.create_subscription(
                Imu, "imu/data", self._on_imu, SENSOR_SUB_QOS, event_callbacks=no_events_sub()
            ),
            self.create_subscription(
                JointState,
                "joint_states",
                self._on_joints,
                SENSOR_SUB_QOS,
                event_callbacks=no_events_sub(),
            ),
        ]
        if not rt.rate_from_imu:  # a separate rate gyro
            self._subs.append(
                self.create_subscription(
                    Imu, "gyro/data", self._on_gyro, SENSOR_SUB_QOS, event_callbacks=no_events_sub()
                )
            )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Reset the run and start the timer; SUCCESS -> active.

        A failure is one ERROR line ``activate failed: <reason>``, no timer, FAILURE
        (the node stays inactive).
        """
        try:
            result = self._activate(state)
        except Exception as err:
            self._stop_timer()
            return self._start_failed("activate", err)
        self.start_failure = ""
        return result

    def _activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """What activate does; raises on a failure (on_activate reports it)."""
        if self._rt is None:
            raise RuntimeError("not configured")
        self._reset_run()
        self._timer = self.create_timer(self._rt.tick.period_ns * 1e-9, self._on_tick)
        self.get_logger().info(
            f"active at {self._rt.cfg.ctrl.rate_hz:g} Hz on "
            + ("sim time (/clock)" if self.get_parameter("use_sim_time").value else "wall time")
            + f"; waiting for {', '.join(self._watch.sensor_names())} (zero current until "
            "each has arrived)"
        )
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish one zero command and stop the timer; SUCCESS -> inactive."""
        self._stop_timer()
        self.send_zero(Mode.IDLE)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Undo configure (safe twice); SUCCESS -> unconfigured."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero current, then undo configure (safe twice); SUCCESS -> finalized."""
        self._stop_timer()
        self.send_zero(Mode.IDLE)
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command zero current; SUCCESS -> unconfigured."""
        self._stop_timer()
        self.send_zero(Mode.FAULT)
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def _teardown(self) -> None:
        """Destroy what configure created (idempotent)."""
        self._stop_timer()
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        if self._cmd_out is not None:
            self._cmd_out.destroy()
            self._cmd_out = None
        for attr in ("_state_pub", "_diag_pub"):
            pub = getattr(self, attr)
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
                setattr(self, attr, None)
        self._rt = None

    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state ('unconfigured', 'inactive', 'active', ...)."""
        return self._state_machine.current_state[1]

    @property
    def supervisor_state(self) -> SupervisorState:
        """The supervisor state of the current run (mode, fault reason)."""
        return self._state.sup

    @property
    def runtime(self) -> Runtime | None:
        """The configuration in force (None when unconfigured)."""
        return self._rt

    def _log_design(self, rt: Runtime) -> None:
        """Log Proposition 1 and Assumption 1 margins and gamma (configure time only)."""
        log = self.get_logger()
        for ok, line in design_lines(rt):
            if ok:
                log.info(line)
            else:  # (rclpy refuses two severities at one call site)
                log.warn(line)

    # ---------------------------------------------------------------- run state

    def _startup_phase(self) -> tuple[str, tuple[bool, bool, bool]]:
        """For the start-up watch: off | waiting | running, and which sensors arrived."""
        sm = self._samples
        got = (sm.imu_rx_ns is not None, sm.gyro_rx_ns is not None, sm.joint_rx_ns is not None)
        if self.lifecycle_state() != "active":
            return "off", got
        return ("running" if self._state.running else "waiting"), got

    def _reset_run(self) -> None:
        """Forget the measurements and restart the estimator and supervisor."""
        self._state = initial_tick_state()
        self._samples = Samples()
        self._joints = JointMap(self._rt.joint_names if self._rt else ("",) * 4)
        self._x: tuple[float, ...] = (math.nan,) * 6
        # counters (diagnostics, controller/state)
        self._ticks = 0
        self._saturated_ticks = 0
        self._compute_max_s = 0.0
        self._last_fault_logged = ""

    # ---------------------------------------------------------------- subscriptions

    def _on_imu(self, msg: Imu) -> None:
        """Store q1 from the orientation (pitch about +y), with a combined IMU dq1 too."""
        sm = self._samples
        rt = self._rt
        try:
            bad = imu_nonfinite(msg)
            if bad:
                sm.refuse(f"imu/data: non-finite {bad}")
                return
            if rt.imu_frame_id and msg.header.frame_id != rt.imu_frame_id:
                sm.refuse(
                    f"imu/data: frame_id {msg.header.frame_id!r}, expected {rt.imu_frame_id!r}"
                )
                return
            o = msg.orientation
            bad = unit_quaternion_error(o.x, o.y, o.z, o.w)
            if bad:
                sm.refuse(f"imu/data: {bad}")
                return
            rx = self._clock.now().nanoseconds
            if not self._accept_stamp("imu/data", msg, rx):
                return
            mount = rt.imu_mount
            sm.q1_rad = pitch_from_quaternion(*mount.body_quaternion(o.x, o.y, o.z, o.w))
            sm.imu_rx_ns = rx
            if rt.rate_from_imu:
                w = msg.angular_velocity
                sm.dq1_rad_s = mount.body_rate_y(w.x, w.y, w.z)
                sm.gyro_rx_ns = rx
        except Exception as err:
            sm.refuse(f"imu/data: bad message: {err!r}")

    def _on_gyro(self, msg: Imu) -> None:
        """Store dq1 = angular_velocity.y and the receive time."""
        sm = self._samples
        try:
            bad = imu_nonfinite(msg)
            if bad:
                sm.refuse(f"gyro/data: non-finite {bad}")
                return
            rx = self._clock.now().nanoseconds
            if not self._accept_stamp("gyro/data", msg, rx):
                return
            sm.dq1_rad_s = msg.angular_velocity.y  # a rate gyro along base_link's axes
            sm.gyro_rx_ns = rx
        except Exception as err:
            sm.refuse(f"gyro/data: bad message: {err!r}")

    def _on_joints(self, msg: JointState) -> None:
        """Store the four encoder angles (by name), the stamp and the receive time."""
        sm = self._samples
        try:
            rx = self._clock.now().nanoseconds
            if not self._accept_stamp("joint_states", msg, rx):
                return
            bad = self._joints.decode(msg, sm.joint_pos_rad, sm.joint_vel_rad_s)
            if bad:
                sm.refuse(f"joint_states: {bad}")
                return
            sm.joint_has_vel = len(msg.velocity) > 0
            stamp = stamp_ns(msg.header.stamp)
            sm.joint_stamp_ns = stamp if stamp > 0 else rx
            sm.joint_rx_ns = rx
        except Exception as err:
            sm.refuse(f"joint_states: bad message: {err!r}")

    def _accept_stamp(self, topic: str, msg: Any, rx_ns: int) -> bool:
        """The stamp rules (tick.stamp_rule); an unset stamp (0) passes (received now)."""
        stamp = stamp_ns(msg.header.stamp)
        if stamp == 0:
            return True
        tol_ns = round(self._rt.tick.limits.stamp_future_s * 1e9) if self._rt else 0
        return self._samples.accept_stamp(topic, stamp, rx_ns, tol_ns)

    # ---------------------------------------------------------------- the tick

    def _on_tick(self) -> None:
        """Timer callback: one control period. Never raises."""
        try:
            self._tick()
        except Exception as err:
            st = self._state
            sup = fault(st.sup, f"internal error in the control step: {err!r}")
            self._state = dataclasses.replace(st, sup=sup)
            self.send_zero(Mode.FAULT)

    def _tick(self) -> None:
        w0 = time.perf_counter()
        now_ns = self._clock.now().nanoseconds
        rt = self._rt
        if rt is None:
            return
        out = tick(rt.tick, self._samples, self._state, now_ns, self._x)
        self._state = out.state
        self._x = out.x
        self._ticks += 1
        if out.saturated:
            self._saturated_ticks += 1
        self._publish(out, now_ns, w0)
        sup = out.state.sup
        if sup.mode == Mode.FAULT and sup.fault_reason != self._last_fault_logged:
            self._last_fault_logged = sup.fault_reason
            self.get_logger().error(f"FAULT: {sup.fault_reason}", throttle_duration_sec=1.0)
        if self._ticks % max(1, round(rt.cfg.ctrl.rate_hz)) == 0:
            self._publish_diagnostics(rt, out.mode, now_ns)

    def _publish(self, out: TickOutput, now_ns: int, w0: float) -> None:
        """Fill the reused command and state messages from a tick and publish them."""
        u1, u2 = out.u_a
        self._cmd_out.publish(now_ns, u1, u2, out.mode, self._rt.effort)

        st = self._state_msg
        set_stamp(st.header.stamp, now_ns)
        st.theta_g_rad = out.theta_g
        st.dtheta_g_rad_s = out.dtheta_g
        st.s1 = out.s1
        st.s2 = out.s2
        st.det_b = out.det_B
        st.saturated = out.saturated
        x = out.x
        st.mode = int(out.mode)
        st.q_rad[0], st.q_rad[1], st.q_rad[2] = x[0], x[1], x[2]
        st.dq_rad_s[0], st.dq_rad_s[1], st.dq_rad_s[2] = x[3], x[4], x[5]
        st.arm_current_a = u1
        st.wheel_current_a = u2
        st.switch_time_s = out.switch_time_s
        st.fault_reason = out.fault_reason
        compute = time.perf_counter() - w0
        st.compute_time_s = compute
        self._state_pub.publish(st)
        if compute > self._compute_max_s:
            self._compute_max_s = compute

    def send_zero(self, mode: Mode, wait_acked_s: float = 0.0) -> None:
        """Publish one zero-current command now (deactivate, error, shutdown, faults).

        With ``wait_acked_s`` > 0 (at process exit) wait up to that long [s, wall] until
        every reliable subscriber has acknowledged it, so it is not lost with the process.
        """
        out = self._cmd_out
        if out is None:
            return
        try:
            if not out.send_zero(self._clock.now().nanoseconds, mode, wait_acked_s):
                self.get_logger().warn("zero current not acknowledged by every subscriber")
        except Exception as err:
            self.get_logger().warn(f"could not send zero current: {err!r}")

    def _publish_diagnostics(self, rt: Runtime, mode: Mode, now_ns: int) -> None:
        """The ~1 Hz /diagnostics status (mode, counters, per-side joints, design)."""
        sup = self._state.sup
        level, message, values = controller_status(
            rt, mode, sup, self._x, self._samples.joint_pos_rad,
            self._ticks, self._saturated_ticks, self._compute_max_s, self._samples,
        )  # fmt: skip
        status = DiagnosticStatus()
        # the full name: /diagnostics is global, shared by the robots of a domain
        status.name = f"{self.get_fully_qualified_name()}: transformation controller"
        status.hardware_id = "wheelarm"
        status.level = _LEVELS[level]
        status.message = message
        values.update({f"graph: {k}": v for k, v in self._watch.holding.items()})
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        diag = self._diag_msg
        set_stamp(diag.header.stamp, now_ns)
        diag.status = [status]
        self._diag_pub.publish(diag)
        self._compute_max_s = 0.0

    # ---------------------------------------------------------------- services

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
            reason = self._state.sup.fault_reason
            self._reset_run()
            response.success = True
            response.message = f"reset (cleared fault: {reason})" if reason else "reset"
        except Exception as err:
            response.success, response.message = False, f"reset failed: {err!r}"
        return response


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_control controller``.

    ``argv`` is the whole command line (as ``sys.argv``), ROS arguments included.
    SIGINT and SIGTERM end it normally, after one zero-current command (exit status 0).

    A start-up failure ends it with exit status 1 and one line on stderr, no
    traceback: ROS arguments or a params file that rcl cannot parse
    (``controller: error: ...``), or, with ``autostart``, a configure or activate that
    fails (the node's ERROR line ``configure failed: <reason>``).
    """
    argv = list(sys.argv if argv is None else argv)
    try:
        args = parse_node_args("controller", argv)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # (argparse exits by itself on its own arguments)
        print(f"controller: error: {_rcl_message(err)}", file=sys.stderr)
        return 1
    node = None
    code = 0
    try:
        node = ControllerNode(global_args=argv)
        if node.start_failure and node.get_parameter("autostart").value is True:
            code = 1  # the ERROR line is out; nothing to run
        else:
            executor = make_executor(args.executor)
            executor.add_node(node)
            spin_until_signal(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:
        print(f"controller: error: {_rcl_message(err)}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.send_zero(Mode.IDLE, wait_acked_s=EXIT_ACK_TIMEOUT_S)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _rcl_message(err: Exception) -> str:
    """An rcl/rclpy error as one line, without rcl's C source locations."""
    text = re.sub(r",? at /\S+\.(c|cpp|h|hpp):\d+", "", str(err))
    return one_line(text) or type(err).__name__


if __name__ == "__main__":
    sys.exit(main())
