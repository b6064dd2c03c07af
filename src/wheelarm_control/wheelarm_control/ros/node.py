"""The transformation controller as a managed (lifecycle) ROS 2 node.

``ros2 run wheelarm_control controller --ros-args --params-file config/controller.yaml``

The node is a thin adapter: subscription callbacks copy the fields they need and
the receive time into latest-value slots (:class:`wheelarm_control.tick.Samples`); a
timer on the node clock (ROS time, so ``use_sim_time`` works) runs the pure tick once
per control period, fills reused messages and publishes them.

The sensor conventions (frames, signs, what each field means) are those of
:mod:`wheelarm_control.conventions`; the tick is :func:`wheelarm_control.tick.tick`;
parameters and their validation are :mod:`wheelarm_control.node_params` (pure) and
:mod:`wheelarm_control.ros.node_param_callbacks` (declaration, the set-parameter callbacks);
the services are :mod:`wheelarm_control.ros.node_services`; the executable's run and exit
are :mod:`wheelarm_control.ros.controller_main`.

Safety: a sensor not received within ``sensor_timeout_periods`` control periods,
a NaN/Inf anywhere in an input, unknown/missing/duplicate joint names or
mismatched array lengths, a non-unit quaternion, |q1| > ``q1_limit_deg`` or a
near-singular B put the node in FAULT: zero current, the reason in
``controller/state`` and one ERROR line that names ``~/reset``, latched until
``~/reset`` or ``~/start`` (or a new activation). No exception escapes a callback.

What happens in a run is one log line per event (:class:`wheelarm_control.run_log.RunLog`):
SMC started, the switch to LQR, upright, FAULT (with its reason and how to clear it),
back to IDLE.

Services (std_srvs/Trigger): ``~/start`` configures and activates as needed, or
restarts the transformation when active; ``~/stop`` deactivates (zero current);
``~/reset`` clears a fault and restarts the estimator and supervisor.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import Imu, JointState

from wheelarm_control.period_watch import PeriodWatch, lost_after_s
from wheelarm_msgs.msg import ControllerState

from ..conventions import JointMap, set_stamp
from ..diagnostics import controller_status
from ..errors import ParamError
from ..flood import FloodGate
from ..log_text import cut
from ..node_params import Runtime, build_runtime, design_lines, one_line
from ..run_log import RunLog
from ..supervisor import Mode, SupervisorState, fault
from ..tick import SENSORS, Samples, TickOutput, initial_tick_state, tick
from .clock_watch import ClockWatch
from .command_out import CommandOut
from .controller_main import run
from .node_inputs import SensorInputs
from .node_param_callbacks import ParameterCallbacks
from .node_services import TriggerServices
from .qos import (
    DIAGNOSTICS_QOS,
    SENSOR_SUB_QOS,
    STATE_QOS,
    drop_builtin_event_handlers,
    no_events_pub,
    no_events_sub,
)
from .startup_watch import StartupWatch

__all__ = ["ControllerNode", "main"]

_LEVELS = {
    "OK": DiagnosticStatus.OK,
    "WARN": DiagnosticStatus.WARN,
    "ERROR": DiagnosticStatus.ERROR,
}

# ------------------------------------------------------------------ the node


class ControllerNode(ParameterCallbacks, SensorInputs, TriggerServices, LifecycleNode):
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
    zero current. The parameters (:class:`ParameterCallbacks`), the sensor callbacks
    (:class:`SensorInputs`) and the services (:class:`TriggerServices`) are mixins.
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
        self._add_parameter_callbacks()

        self._cmd_out: CommandOut | None = None  # motor_command or effort commands
        self._state_pub: Any = None
        self._diag_pub: Any = None
        self._subs: dict[str, Any] = {}  # sensor topic -> subscription
        self._timer: Any = None
        self._last_tick_ns: int | None = None  # the clock reading of the timer's last period
        self._clock = self.get_clock()
        drop_builtin_event_handlers(self)  # /parameter_events, /clock: fewer waitables per spin

        self._state_msg = ControllerState()
        self._diag_msg = DiagnosticArray()
        # one log line per event of a run (SMC started, LQR, upright, FAULT, IDLE)
        self._run_log = RunLog(f"{self.get_fully_qualified_name()}/reset")
        self._reset_run()

        self._create_services()
        # names a clock mismatch or a missing sensor in one WARN line (steady timer, 1 Hz)
        self._watch = StartupWatch(
            self,
            SENSORS,
            self._startup_phase,
            command_out=lambda: self._cmd_out,
            refuse=lambda reason: self._samples.refuse(reason),
        )

        # on use_sim_time: a /clock that stops while driving faults (steady timer)
        self._clock_watch = ClockWatch(self, self._driving_on_sim_time, self._clock_stopped)

        # a control step overdue while driving (a flood starves the executor) faults, from
        # a thread outside the executor; messages per input (running totals) name the flood
        self._arrivals = dict.fromkeys(SENSORS, 0)
        self._period_watch = PeriodWatch(
            self._period_lost,
            lambda: self._arrivals,
            on_held_up=lambda text: self.get_logger().warn(text),
        )
        self._period_watch.start()

        if (
            self.get_parameter("autostart").value is True
            and self.trigger_configure() == TransitionCallbackReturn.SUCCESS
        ):
            self.trigger_activate()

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
        self.start_failure = cut(f"{what} failed: {one_line(reason)}")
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
        self._subscribe_sensors()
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
        if (
            self._sim_time
            and result == TransitionCallbackReturn.SUCCESS
            and self._clock.now().nanoseconds > 0  # a /clock has come (0: none yet)
        ):
            # the first period is the clock's reading now: a lockstep simulator waits for
            # its command before it moves /clock on (the timer's first call is a period on)
            self._on_tick()
        return result

    def _activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """What activate does; raises on a failure (on_activate reports it)."""
        if self._rt is None:
            raise RuntimeError("not configured")
        self._reset_run()
        self._sim_time = bool(self.get_parameter("use_sim_time").value)  # fixed while active
        self._last_tick_ns = None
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
        self._log_line(self._run_log.idle(self._clock.now().nanoseconds * 1e-9, "deactivated"))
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
        with self._period_watch.lock:
            self._period_watch.disarm()
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def stop_period_watch(self) -> None:
        """Stop the period watch's thread (at exit, when the executor spins no more)."""
        self._period_watch.stop()

    def destroy_node(self) -> None:
        """Stop the period watch's thread, then destroy the node."""
        self._period_watch.stop()
        super().destroy_node()

    def _teardown(self) -> None:
        """Destroy what configure created (idempotent)."""
        self._stop_timer()
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs = {}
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

    def _subscribe_sensors(self) -> None:
        """The sensor subscriptions that are not open yet (configure; reset after a flood)."""
        sensors = (
            (Imu, "imu/data", self._on_imu),
            (JointState, "joint_states", self._on_joints),
            *(() if self._rt.sensors.rate_from_imu else ((Imu, "gyro/data", self._on_gyro),)),
        )
        for msg_type, topic, callback in sensors:
            if topic not in self._subs:
                self._subs[topic] = self.create_subscription(
                    msg_type, topic, callback, SENSOR_SUB_QOS, event_callbacks=no_events_sub()
                )

    def _close_flooded(self) -> None:
        """Close the subscriptions of flooding topics (not from their own callback)."""
        for topic in self._flooded & self._subs.keys():
            self.destroy_subscription(self._subs.pop(topic))
            self.get_logger().error(f"{topic} floods: subscription closed until ~/reset")

    def _driving_on_sim_time(self) -> bool:
        """Active on use_sim_time, every sensor in, and not in FAULT (ClockWatch)."""
        return (
            self._timer is not None
            and self._state.running
            and self._state.sup.mode != Mode.FAULT
            and bool(self.get_parameter("use_sim_time").value)
        )

    def _clock_stopped(self, reason: str) -> None:
        """ClockWatch: the tick will not run, so latch FAULT and send zero current here."""
        self._state = dataclasses.replace(self._state, sup=fault(self._state.sup, reason))
        self._last_fault_logged = reason
        self.get_logger().error(f"FAULT: {reason}")
        self.send_zero(Mode.FAULT)

    def _period_lost(self, reason: str, topic: str) -> None:
        """PeriodWatch (its thread, holding the tick's lock): latch FAULT, zero current.

        A flooding ``topic`` is then ignored, and its subscription closed by the next tick.
        """
        if self._timer is None or self._state.sup.mode == Mode.FAULT:
            return
        self._state = dataclasses.replace(self._state, sup=fault(self._state.sup, reason))
        if topic:
            self._flooded.add(topic)
        self.get_logger().error(f"FAULT: {reason}")
        self.get_logger().info(self._timer_state())
        self.send_zero(Mode.FAULT)

    def _timer_state(self) -> str:
        """The control timer against the clock: what a lost period is looked into with."""
        last = "none" if self._last_tick_ns is None else f"{self._last_tick_ns * 1e-9:.3f} s"
        left = self._timer.time_until_next_call()  # ns of the clock; None: canceled
        return (
            f"control timer: clock reads {self._clock.now().nanoseconds * 1e-9:.3f} s, last "
            f"step at {last}, next call "
            + ("never (canceled)" if left is None else f"in {left * 1e-6:.1f} ms of the clock")
            + f", {self.repeated_timer_calls} repeat(s) skipped"
        )

    def _reset_run(self) -> None:
        """Forget the measurements and restart the estimator and supervisor."""
        self._state = initial_tick_state()
        self._samples = Samples()
        self._flood_gates = {topic: FloodGate() for topic in SENSORS}
        self._flooded: set[str] = set()
        if self._rt is not None:
            self._subscribe_sensors()  # again, those a flood closed
        self._joints = JointMap(self._rt.joint_names if self._rt else ("",) * 4)
        # counters (diagnostics, controller/state)
        self._ticks = 0
        self._saturated_ticks = 0
        self.repeated_timer_calls = 0
        self._compute_max_s = 0.0
        self._run_log.reset()

    def _log_line(self, line: tuple[str, str]) -> None:
        """Log one line of the run log at its level (one call site per level: rclpy)."""
        level, text = line
        log = self.get_logger()
        if level == "error":
            log.error(text)
        elif level == "warn":
            log.warn(text)
        else:
            log.info(text)

    # ---------------------------------------------------------------- the tick

    def _on_tick(self) -> None:
        """Timer callback: one control period. Never raises."""
        with self._period_watch.lock:  # (the watch acts between steps, never within one)
            try:
                now_ns = self._clock.now().nanoseconds
                if now_ns == self._last_tick_ns and self._timer is not None:
                    self._repeated_call(now_ns)
                    return
                self._last_tick_ns = now_ns
                self._tick(now_ns)
            except Exception as err:
                st = self._state
                sup = fault(st.sup, f"internal error in the control step: {err!r}")
                self._state = dataclasses.replace(st, sup=sup)
                self.send_zero(Mode.FAULT)

    def _repeated_call(self, now_ns: int) -> None:
        """The timer called again at the clock reading of its last period: not a period.

        An executor can dispatch a due timer twice before /clock moves on: a CI run's
        lockstep controller ticked at t = 3.140 s, then not at 3.150 s but at 3.160 s, as
        after two rcl calls at 3.140 s (each moves the next call a period on). The
        simulator waited for 3.150 s until the clock watch faulted. The repeat makes no
        step and re-arms the timer for now + one period.
        """
        self._timer.reset()
        self.repeated_timer_calls += 1
        self.get_logger().info(
            f"control timer called twice at t = {now_ns * 1e-9:.3f} s (the executor's "
            "repeat): the repeat is skipped and the next period kept; " + self._timer_state(),
            throttle_duration_sec=10.0,
        )

    def _tick(self, now_ns: int) -> None:
        w0 = time.perf_counter()
        rt = self._rt
        if rt is None:
            return
        if self._flooded:
            self._close_flooded()
        out = tick(rt.tick, self._samples, self._state, now_ns)
        self._state = out.state
        self._ticks += 1
        if out.saturated:
            self._saturated_ticks += 1
        self._publish(out, now_ns, w0)
        period_s = rt.tick.period_ns * 1e-9
        clock_s = self._clock_watch.timeout_s if self._sim_time else None
        self._period_watch.stepped(
            out.mode in (Mode.SMC, Mode.LQR), period_s, lost_after_s(period_s, clock_s),
            out.mode.name, count=not self._sim_time,
        )  # fmt: skip
        sup = out.state.sup
        for line in self._run_log.tick(out.mode, now_ns * 1e-9, out.x, sup.fault_reason):
            self._log_line(line)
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
            rt, mode, sup, self._state.x, self._samples.joint_pos_rad,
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


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_control controller`` (:func:`controller_main.run`)."""
    return run(ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
