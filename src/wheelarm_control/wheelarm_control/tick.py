"""One control tick, pure: newest samples in, command and state out.

The controller node (:mod:`wheelarm_control.node`) keeps only the ROS objects; its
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
3. the estimator (:func:`wheelarm_control.estimator.estimate`) on the newest samples;
4. the mode machine (:func:`wheelarm_control.supervisor.step`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from .conventions import q2_from_wheel_encoders, q3_from_arm_encoders
from .estimator import EstimatorState, estimate, initial_estimator_state
from .supervisor import ControllerConfig, Mode, SupervisorState, fault, initial_state, step

__all__ = [
    "SENSORS",
    "Samples",
    "TickConfig",
    "TickOutput",
    "TickState",
    "initial_tick_state",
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
    joint_stamp_ns: int = 0
    joint_rx_ns: int | None = None
    input_fault: str = ""

    def refuse(self, reason: str) -> None:
        """Remember the first refused input (the next tick latches it)."""
        if not self.input_fault:
            self.input_fault = reason


class TickConfig(NamedTuple):
    """What a tick reads besides the samples, from :func:`tick_config`."""

    cfg: ControllerConfig
    period_ns: int
    timeout_ns: int
    tau_s: float


def tick_config(cfg: ControllerConfig) -> TickConfig:
    """The control period, the sensor timeout [ns] and the filter constant of cfg."""
    ctrl = cfg.ctrl
    period_ns = round(1e9 / ctrl.rate_hz)
    return TickConfig(
        cfg, period_ns, round(ctrl.sensor_timeout_periods * period_ns), ctrl.velocity_filter_tau_s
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
    """

    sup: SupervisorState
    est: EstimatorState
    running: bool = False
    epoch_ns: int | None = None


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


def _stale(tc: TickConfig, samples: Samples, now_ns: int) -> str:
    """Why a sensor is stale ('' if none)."""
    timeout = tc.timeout_ns
    for topic, rx in zip(
        SENSORS, (samples.imu_rx_ns, samples.gyro_rx_ns, samples.joint_rx_ns), strict=True
    ):
        age = now_ns - rx  # type: ignore[operator]
        if age > timeout:
            return (
                f"{topic} stale: last received {age * 1e-9:.3f} s ago "
                f"(timeout {timeout * 1e-9:.3f} s)"
            )
    return ""


def tick(
    tc: TickConfig, samples: Samples, state: TickState, now_ns: int, x_prev: tuple = ()
) -> TickOutput:
    """One control period at time now_ns [ns] (the controller's clock).

    Parameters
    ----------
    tc : TickConfig
    samples : Samples
        The newest samples (read only).
    state : TickState
        From :func:`initial_tick_state` or the previous ``out.state``.
    now_ns : int, ns
    x_prev : tuple of 6 floats
        The estimate to report when this tick computes none (the last one).

    Returns
    -------
    TickOutput
    """
    epoch = state.epoch_ns if state.epoch_ns is not None else now_ns
    sup = state.sup
    est = state.est
    running = state.running
    waiting = False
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
            reason = _stale(tc, samples, now_ns)
            if reason:
                sup = fault(sup, reason)
    x = x_prev or (_NAN,) * 6
    if sup.mode == Mode.FAULT or waiting:
        new = TickState(sup, est, running, epoch)
        mode = Mode.IDLE if waiting else sup.mode
        return TickOutput(mode, (0.0, 0.0), x, _NAN, _NAN, _NAN, _NAN, _NAN, False, new)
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
    )
    out = step(tc.cfg, sup, x, (now_ns - epoch) * 1e-9)
    sup = out.state
    new = TickState(sup, est, running, epoch)
    if sup.mode == Mode.FAULT:
        return TickOutput(sup.mode, (0.0, 0.0), x, _NAN, _NAN, _NAN, _NAN, _NAN, False, new)
    return TickOutput(
        sup.mode, out.u_a, x, out.theta_g, out.dtheta_g, out.s1, out.s2, out.det_B,
        out.saturated, new,
    )  # fmt: skip
