"""One control tick, pure: newest samples in, command and state out.

The controller node (:mod:`wheelarm_control.ros.node`) keeps only the ROS objects; its
subscriptions decode messages (:mod:`wheelarm_control.conventions`) into a
:class:`Samples`, and its timer calls :func:`tick` once per period. ``rerun`` (the
bag tool) and the tests call the same function on recorded or scripted samples::

    tc = tick_config(cfg)                      # at configure time
    state = initial_tick_state()               # at activation or reset
    out = tick(tc, samples, state, now_ns)     # every period; out.state is the next

What a tick does, in order (sensors -> state estimate -> control law -> command):

1. a refused input since activation (``samples.input_fault``) latches FAULT;
2. start-up: IDLE (zero current) until every sensor has been received once within
   the timeout; after that a sensor older than the timeout latches FAULT (stale);
3. plausibility: a sample beyond the physical bounds (:class:`InputLimits`) latches
   FAULT (a sensor fault), before the estimator sees it;
4. the estimator (:func:`wheelarm_control.estimator.estimate`) on the newest samples,
   and the same bounds on the estimated joint rates;
5. the mode machine (:func:`wheelarm_control.supervisor.step`);
6. the output guard: a command that is not finite, beyond the limits, or non-zero
   outside SMC and LQR latches FAULT with zero current. Nothing else reaches the wire.

Samples whose stamps are implausible never reach a tick (:func:`stamp_rule`, applied
by the node as it decodes): they are rejected and counted, and a sensor whose samples
are all rejected goes stale, so the estimate cannot freeze silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

from .controller_config import ControllerConfig
from .conventions import JOINT_SLOTS, q2_from_wheel_encoders, q3_from_arm_encoders
from .estimator import EstimatorState, estimate, initial_estimator_state
from .log_text import cut
from .supervisor import Mode, SupervisorState, fault, initial_state, step

if TYPE_CHECKING:
    from .params import ControllerParams

__all__ = [
    "SENSORS",
    "InputLimits",
    "Samples",
    "TickConfig",
    "TickOutput",
    "TickState",
    "gyro_step_rule",
    "initial_tick_state",
    "stamp_rule",
    "tick",
    "tick_config",
]

#: The sensor topics a tick waits for, in the order of the stale checks.
SENSORS: tuple[str, str, str] = ("imu/data", "gyro/data", "joint_states")

_NAN = math.nan


@dataclass(slots=True)
class Samples:
    """The newest decoded sensor values and when they arrived (latest-value slots).

    Attributes
    ----------
    q1_rad : float, rad
        Body pitch from ``imu/data``.
    imu_rx_ns : int or None, ns
        Receive time of that sample on the controller's clock; None = none yet.
    dq1_rad_s : float, rad/s
        Pitch rate from ``gyro/data``.
    gyro_rx_ns : int or None, ns
    joint_pos_rad : list of 4 floats, rad
        Encoder angles in the slots of :data:`wheelarm_control.conventions.JOINT_SLOTS`.
    joint_vel_rad_s : list of 4 floats, rad/s
        Encoder velocities in the same slots, when the message carries them.
    joint_has_vel : bool
        The last joint sample carried velocities.
    joint_stamp_ns : int, ns
        The sample time of those angles (the message stamp).
    joint_rx_ns : int or None, ns
    input_fault : str
        The first input refused since activation ('' if none); it latches FAULT.
    """

    q1_rad: float = _NAN
    imu_rx_ns: int | None = None
    dq1_rad_s: float = _NAN
    gyro_rx_ns: int | None = None
    joint_pos_rad: list[float] = field(default_factory=lambda: [_NAN] * 4)
    joint_vel_rad_s: list[float] = field(default_factory=lambda: [_NAN] * 4)
    joint_has_vel: bool = False
    joint_stamp_ns: int = 0
    joint_rx_ns: int | None = None
    input_fault: str = ""
    #: (time [ns], dq1 [rad/s]) of the last gyro sample (:func:`gyro_step_rule`)
    gyro_prev: tuple[int, float] | None = None
    last_stamp_ns: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SENSORS, 0))
    last_rejection: str = ""

    def refuse(self, reason: str) -> None:
        """Remember the first refused input (the next tick latches it), cut to a sane
        length (a message of 1e5 joint names must not make a 1 MB fault reason)."""
        if not self.input_fault:
            self.input_fault = cut(reason)

    def accept_stamp(self, topic: str, stamp_ns: int, rx_ns: int, future_tol_ns: int) -> bool:
        """Apply :func:`stamp_rule` to a sample of topic; count and remember a rejection."""
        reason = stamp_rule(stamp_ns, self.last_stamp_ns.get(topic), rx_ns, future_tol_ns)
        if reason:
            self.rejected[topic] += 1
            self.last_rejection = f"{topic}: {reason}"
            return False
        self.last_stamp_ns[topic] = stamp_ns
        return True


def stamp_rule(stamp_ns: int, last_ns: int | None, rx_ns: int, future_tol_ns: int) -> str:
    """Why a sample stamped stamp_ns, received at rx_ns, is implausible ('' if it is not).

    A stamp more than future_tol_ns after its receive time, or one not after the last
    accepted stamp of the same sensor, is rejected.
    """
    if stamp_ns > rx_ns + future_tol_ns:
        return f"stamp {(stamp_ns - rx_ns) * 1e-9:.3f} s in the future"
    if last_ns is not None and stamp_ns <= last_ns:
        return f"stamp {(last_ns - stamp_ns) * 1e-9:.3f} s behind the previous one"
    return ""


class InputLimits(NamedTuple):
    """Physical bounds of the inputs; a sample beyond one is a sensor fault.

    Built from the controller parameters by :meth:`from_params` (their ranges and
    defaults are in ``param_schema.CONTROLLER_SCHEMA``).

    Attributes
    ----------
    rate_rad_s : float
        |dq1| from the gyro (gyro_rate_limit_deg_s).
    arm_rad : float
        |arm encoder| (arm_angle_limit_deg).
    wheel_rad : float
        |wheel encoder| (wheel_angle_limit_turns).
    joint_rate_rad_s : float
        |estimated dq2|, |dq3| (joint_rate_limit_deg_s).
    stamp_future_s : float
        How far a stamp may be ahead of its receive time [s] (stamp_future_tol_s).
    rate_change_rad_s2 : float
        |change of dq1| over the time between two gyro samples
        (gyro_accel_limit_deg_s2; :func:`gyro_step_rule`).
    """

    rate_rad_s: float
    arm_rad: float
    wheel_rad: float
    joint_rate_rad_s: float
    stamp_future_s: float
    rate_change_rad_s2: float = math.inf

    @classmethod
    def from_params(cls, ctrl: ControllerParams) -> InputLimits:
        """The bounds the controller parameters set."""
        return cls(
            math.radians(ctrl.gyro_rate_limit_deg_s),
            math.radians(ctrl.arm_angle_limit_deg),
            2.0 * math.pi * ctrl.wheel_angle_limit_turns,
            math.radians(ctrl.joint_rate_limit_deg_s),
            ctrl.stamp_future_tol_s,
            math.radians(ctrl.gyro_accel_limit_deg_s2),
        )


def gyro_step_rule(
    prev: tuple[int, float] | None, t_ns: int, dq1: float, limit_rad_s2: float, min_dt_ns: int
) -> str:
    """Why a gyro sample changes too fast from the previous one ('' if it does not).

    Parameters
    ----------
    prev : (t_ns, dq1) or None
        The previous sample: its time [ns] (stamp, else receive time) and rate [rad/s].
    t_ns : int, ns
    dq1 : float, rad/s
    limit_rad_s2 : float, rad/s^2
        The bound of |d dq1 / dt| (:attr:`InputLimits.rate_change_rad_s2`).
    min_dt_ns : int, ns
        The time between two samples is taken as at least this (the control period):
        samples that arrive in a burst are not a fast change.

    A rate that swings by +-30 rad/s from sample to sample passes the magnitude bound
    but is no body's motion: the drives give the body some 200 rad/s^2 at most.
    """
    if prev is None:
        return ""
    t0, v0 = prev
    dt_s = max(t_ns - t0, min_dt_ns) * 1e-9
    change = abs(dq1 - v0)
    if change <= limit_rad_s2 * dt_s:
        return ""
    return (
        f"dq1 changed by {change:.4g} rad/s in {dt_s:.4g} s ({v0:.4g} -> {dq1:.4g}), faster "
        f"than {limit_rad_s2:.4g} rad/s^2"
    )


class TickConfig(NamedTuple):
    """What a tick reads besides the samples, from :func:`tick_config`."""

    cfg: ControllerConfig
    period_ns: int
    timeout_ns: int
    tau_s: float
    limits: InputLimits
    use_encoder_velocities: bool = False
    dq2_source: str = "angle"
    q1_tau_s: float = 0.0


def tick_config(cfg: ControllerConfig, use_encoder_velocities: bool = False) -> TickConfig:
    """The control period, the sensor timeout [ns], the filter constant and the bounds.

    With ``use_encoder_velocities`` dq2, dq3 come from the joint_states velocities when
    the message carries them (dq2 = wheel rate + dq1), else from difference quotients
    (dq2 as ``ctrl.dq2_source`` says, :func:`wheelarm_control.estimator.estimate`).
    """
    ctrl = cfg.ctrl
    period_ns = round(1e9 / ctrl.rate_hz)
    return TickConfig(
        cfg,
        period_ns,
        round(ctrl.sensor_timeout_periods * period_ns),
        ctrl.velocity_filter_tau_s,
        InputLimits.from_params(ctrl),
        use_encoder_velocities,
        ctrl.dq2_source,
        ctrl.q1_filter_tau_s,
    )


@dataclass(frozen=True, slots=True)
class TickState:
    """What a tick carries to the next one.

    Attributes
    ----------
    sup : SupervisorState
    est : EstimatorState
    running : bool
        Every sensor has been fresh once since activation (start-up is over).
    epoch_ns : int or None, ns
        The time of the first tick (t = 0 of the run); None before it.
    seen_rx : 3 ints or None, ns
        The receive times of the sensors' samples the last tick saw.
    missed : 3 ints
        Ticks in a row without a new sample, per sensor.
    x : tuple of 6 floats
        The last state estimate [rad, rad/s] (NaN before the first), which a tick that
        computes none reports.
    """

    sup: SupervisorState
    est: EstimatorState
    running: bool = False
    epoch_ns: int | None = None
    seen_rx: tuple[int | None, int | None, int | None] = (None, None, None)
    missed: tuple[int, int, int] = (0, 0, 0)
    x: tuple[float, ...] = (_NAN,) * 6


def initial_tick_state(epoch_ns: int | None = None) -> TickState:
    """The state at activation or reset: SMC, no estimate, start-up.

    ``epoch_ns`` fixes t = 0 of the run [ns]; None = the time of the first tick.
    """
    return TickState(initial_state(), initial_estimator_state(), False, epoch_ns)


class TickOutput(NamedTuple):
    """The result of one :func:`tick`.

    Attributes
    ----------
    mode : Mode
        IDLE during start-up, else the mode machine's.
    u_a : (float, float), A
        (arm, wheel) current; zeros unless the mode is SMC or LQR.
    x : tuple of 6 floats
        The state estimate [rad, rad/s] (the last one; NaN before the first).
    theta_g, dtheta_g, s1, s2, det_B : float
        As :class:`wheelarm_control.supervisor.StepOutput` (NaN when not computed).
    saturated : bool
    state : TickState
    """

    mode: Mode
    u_a: tuple[float, float]
    x: tuple[float, ...]
    theta_g: float
    dtheta_g: float
    s1: float
    s2: float
    det_B: float
    saturated: bool
    state: TickState

    @property
    def fault_reason(self) -> str:
        """Why the mode is FAULT ('' otherwise)."""
        return self.state.sup.fault_reason

    @property
    def switch_time_s(self) -> float:
        """The time of the SMC -> LQR switch [s]; NaN before it."""
        return self.state.sup.switch_time_s


def _stale(tc: TickConfig, samples: Samples, now_ns: int, missed: tuple[int, int, int]) -> str:
    """Why a sensor is stale ('' if none).

    Stale = older than the timeout AND no new sample for as many ticks: a controller
    that was itself held up by the scheduler (its tick late, the samples waiting in
    its queue) sees old receive times, but not that many ticks without a sample.
    """
    timeout = tc.timeout_ns
    ticks = -(-timeout // tc.period_ns)
    for topic, rx, n in zip(
        SENSORS, (samples.imu_rx_ns, samples.gyro_rx_ns, samples.joint_rx_ns), missed, strict=True
    ):
        age = now_ns - rx  # type: ignore[operator]
        if age > timeout and n >= ticks:
            why = ""
            if samples.rejected[topic]:
                why = f"; {samples.rejected[topic]} rejected, last: {samples.last_rejection}"
            return (
                f"{topic} stale: last received {age * 1e-9:.3f} s ago "
                f"(timeout {timeout * 1e-9:.3f} s{why})"
            )
    return ""


def _implausible(lim: InputLimits, samples: Samples) -> str:
    """Why a sample is beyond its physical bound ('' if none)."""
    if not abs(samples.dq1_rad_s) <= lim.rate_rad_s:
        return f"gyro/data: |dq1| = {samples.dq1_rad_s:.4g} rad/s beyond {lim.rate_rad_s:.4g}"
    p = samples.joint_pos_rad
    for i, bound in ((0, lim.wheel_rad), (1, lim.wheel_rad), (2, lim.arm_rad), (3, lim.arm_rad)):
        if not abs(p[i]) <= bound:
            return f"joint_states: |{JOINT_SLOTS[i]}| = {p[i]:.4g} rad beyond {bound:.4g}"
    return ""


def _guard(mode: Mode, u: tuple[float, float], i_max: tuple[float, float]) -> str:
    """The output guard: why the command may not go out ('' if it may)."""
    if mode not in (Mode.SMC, Mode.LQR):
        return "" if u == (0.0, 0.0) else f"non-zero command {u} in {mode.name}"
    for v, lim in zip(u, i_max, strict=True):
        if not abs(v) <= lim:
            return f"command {u} A not finite or beyond the limits {i_max} A"
    return ""


def tick(tc: TickConfig, samples: Samples, state: TickState, now_ns: int) -> TickOutput:
    """One control period at time now_ns [ns] (the controller's clock).

    Parameters
    ----------
    tc : TickConfig
    samples : Samples
        The newest samples (read only).
    state : TickState
        From :func:`initial_tick_state` or the previous ``out.state``.
    now_ns : int, ns

    Returns
    -------
    TickOutput
    """
    epoch = state.epoch_ns if state.epoch_ns is not None else now_ns
    sup = state.sup
    est = state.est
    running = state.running
    waiting = False
    rxs = (samples.imu_rx_ns, samples.gyro_rx_ns, samples.joint_rx_ns)
    missed = tuple(
        0 if rx != seen else n + 1
        for rx, seen, n in zip(rxs, state.seen_rx, state.missed, strict=True)
    )
    if sup.mode != Mode.FAULT:
        if samples.input_fault:
            sup = fault(sup, samples.input_fault)
        elif not running:
            timeout = tc.timeout_ns
            waiting = not all(
                rx is not None and now_ns - rx <= timeout
                for rx in (samples.imu_rx_ns, samples.gyro_rx_ns, samples.joint_rx_ns)
            )
            running = not waiting
        else:
            reason = _stale(tc, samples, now_ns, missed)
            if reason:
                sup = fault(sup, reason)
    x = state.x
    if sup.mode == Mode.FAULT or waiting:
        new = TickState(sup, est, running, epoch, rxs, missed, x)
        mode = Mode.IDLE if waiting else sup.mode
        return TickOutput(mode, (0.0, 0.0), x, _NAN, _NAN, _NAN, _NAN, _NAN, False, new)
    reason = _implausible(tc.limits, samples)
    if reason:
        new = TickState(fault(sup, reason), est, running, epoch, rxs, missed, x)
        return TickOutput(Mode.FAULT, (0.0, 0.0), x, _NAN, _NAN, _NAN, _NAN, _NAN, False, new)
    q1 = samples.q1_rad
    p = samples.joint_pos_rad
    x, est = estimate(
        est,
        q1,
        samples.dq1_rad_s,
        q2_from_wheel_encoders(p[0], p[1], q1),
        q3_from_arm_encoders(p[2], p[3]),
        (samples.joint_stamp_ns - epoch) * 1e-9,
        tc.tau_s,
        tc.dq2_source,
        tc.q1_tau_s,
    )
    if tc.use_encoder_velocities and samples.joint_has_vel:
        v = samples.joint_vel_rad_s
        x = (*x[:4], 0.5 * (v[0] + v[1]) + samples.dq1_rad_s, 0.5 * (v[2] + v[3]))
    rate = tc.limits.joint_rate_rad_s
    if not (abs(x[4]) <= rate and abs(x[5]) <= rate):
        reason = (
            f"joint_states: estimated |dq2|, |dq3| = {x[4]:.4g}, {x[5]:.4g} rad/s beyond {rate:.4g}"
        )
        new = TickState(fault(sup, reason), est, running, epoch, rxs, missed, x)
        return TickOutput(Mode.FAULT, (0.0, 0.0), x, _NAN, _NAN, _NAN, _NAN, _NAN, False, new)
    out = step(tc.cfg, sup, x, (now_ns - epoch) * 1e-9)
    sup = out.state
    ctrl = tc.cfg.ctrl
    reason = _guard(sup.mode, out.u_a, (ctrl.i_max_arm_a, ctrl.i_max_wheel_a))
    if reason:
        sup = fault(sup, f"output guard: {reason}")
    new = TickState(sup, est, running, epoch, rxs, missed, x)
    if sup.mode == Mode.FAULT:
        return TickOutput(sup.mode, (0.0, 0.0), x, _NAN, _NAN, _NAN, _NAN, _NAN, False, new)
    return TickOutput(
        sup.mode, out.u_a, x, out.theta_g, out.dtheta_g, out.s1, out.s2, out.det_B,
        out.saturated, new,
    )  # fmt: skip
