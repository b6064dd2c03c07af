"""The mode machine: level 1 (SMC), the latched switch to LQR, saturation and faults.

This is the one home of the modes, for the robot's tick and for every simulation.
One pure step per control period, for one state or for N::

    cfg = make_config(robot, ctrl)        # at configure time (LQR solve, checks)
    state = initial_state()               # at activation
    out = step(cfg, state, x, t_s)        # every tick; out.state is the next state

    bstate = initial_batch_state(n)       # the same rules for N runs at once
    bout = step_batch(cfg, bstate, X, t_s)

The level-1 law is pluggable (:mod:`wheelarm_control.laws`): the paper's SMC
(``level1_law: "smc"``, the default), the robust law (``"robust"``, with an observer
whose state z the mode machine carries: fresh at activation, dropped at the switch)
or the velocity-blind baseline (``law="baseline"``).

The modes (same values as ``wheelarm_msgs/MotorCommand.MODE_*``):

* SMC: the level-1 law (the sliding-mode law (11)) until ``|theta_g|``, ``|q3|`` and
  ``|dq2|`` are all below their thresholds (Section VI; a law may leave out the
  ``|dq2|`` test), then
* LQR: ``u = -Klq (x - xr)`` with ``xr = [0, q2(ts), 0, 0, 0, 0]``, latched;
* FAULT: zero current and a reason, latched until a new :func:`initial_state`;
* IDLE: zero current (not commanding).

A fault is a state, never an exception: a non-finite state, ``|q1|`` beyond its limit
or B near singular in SMC give FAULT; :func:`fault` records faults found outside
(stale sensors).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .controller_config import ControllerConfig
from .errors import ShapeError
from .params import ControllerParams

__all__ = [
    "BatchOutput",
    "BatchState",
    "Mode",
    "StepOutput",
    "SupervisorState",
    "fault",
    "initial_batch_state",
    "initial_state",
    "law_batch",
    "step",
    "step_batch",
]


class Mode(IntEnum):
    """Controller mode; the values are those of wheelarm_msgs MODE_*."""

    IDLE = 0
    SMC = 1
    LQR = 2
    FAULT = 3


@dataclass(frozen=True, slots=True)
class SupervisorState:
    """What the supervisor carries from one step to the next.

    Attributes
    ----------
    mode : Mode
    q2_ref_rad : float, rad
        q2(ts), the wheel angle held by the LQR; NaN before the switch.
    switch_time_s : float, s
        ts, the time of the SMC -> LQR switch; NaN before it.
    fault_reason : str
        Empty unless mode is FAULT.
    law_z : tuple of floats
        The state of a stateful level-1 law in SMC (its observer); ``()`` = fresh
        (at activation) and in every other mode and law.
    lqr_v : tuple of floats, rad/s
        In LQR with ``lqr_velocity_filter_tau_s > 0``: the low-passed (dq2, dq3) the LQR
        acts on, from the estimate at the switch; ``()`` otherwise.
    """

    mode: Mode
    q2_ref_rad: float = math.nan
    switch_time_s: float = math.nan
    fault_reason: str = ""
    law_z: tuple[float, ...] = ()
    lqr_v: tuple[float, ...] = ()


class StepOutput(NamedTuple):
    """The result of one :func:`step`.

    Attributes
    ----------
    u_a : tuple of 2 floats, A
        (arm, wheel) currents after saturation; zeros in FAULT and IDLE.
    saturated : bool
        True if a limit clipped the command.
    theta_g : float, rad
    dtheta_g : float, rad/s
    s1, s2 : float, rad/s
        Sliding variables of Eq. (7) (NaN in FAULT).
    det_B : float, rad^2/(s^4 A^2)
        det B in SMC; NaN in LQR, FAULT and IDLE.
    state : SupervisorState
        The state for the next step.
    """

    u_a: tuple[float, float]
    saturated: bool
    theta_g: float
    dtheta_g: float
    s1: float
    s2: float
    det_B: float
    state: SupervisorState


def initial_state() -> SupervisorState:
    """The state at activation: SMC, no switch yet, no fault.

    Returns
    -------
    SupervisorState
    """
    return SupervisorState(Mode.SMC)


def fault(state: SupervisorState, reason: str) -> SupervisorState:
    """Latch a fault found outside the supervisor (e.g. a stale sensor).

    Parameters
    ----------
    state : SupervisorState
    reason : str
        Why, e.g. ``"imu/data stale: 0.05 s old"``.

    Returns
    -------
    SupervisorState
        Mode FAULT; a state already in FAULT keeps its first reason.
    """
    if state.mode == Mode.FAULT:
        return state
    return SupervisorState(Mode.FAULT, state.q2_ref_rad, state.switch_time_s, reason)


_NAN = math.nan
_isfinite = math.isfinite
# Module constants: an IntEnum member lookup (Mode.SMC) costs ~0.1 us on Python 3.11.
_M_IDLE, _M_SMC, _M_LQR, _M_FAULT = Mode.IDLE, Mode.SMC, Mode.LQR, Mode.FAULT


def _lqr_filter_gain(ctrl: ControllerParams) -> float:
    """a of the LQR's velocity low-pass v += a (raw - v): backward Euler over one period."""
    period_s = 1.0 / ctrl.rate_hz
    return period_s / (ctrl.lqr_velocity_filter_tau_s + period_s)


def _lqr_u(cfg: ControllerConfig, x: tuple[float, ...], q2_ref: float) -> tuple[float, float]:
    """u = -Klq (x - xr), xr = [0, q2_ref, 0, 0, 0, 0]."""
    e = (x[0], x[1] - q2_ref, x[2], x[3], x[4], x[5])
    k0, k1 = cfg.K_rows
    u1 = -(k0[0] * e[0] + k0[1] * e[1] + k0[2] * e[2] + k0[3] * e[3] + k0[4] * e[4] + k0[5] * e[5])
    u2 = -(k1[0] * e[0] + k1[1] * e[1] + k1[2] * e[2] + k1[3] * e[3] + k1[4] * e[4] + k1[5] * e[5])
    return u1, u2


def step(
    cfg: ControllerConfig, state: SupervisorState, x: Sequence[float], t_s: float
) -> StepOutput:
    """One control period: the command for state estimate x at time t_s.

    Parameters
    ----------
    cfg : ControllerConfig
        From :func:`wheelarm_control.controller_config.make_config`.
    state : SupervisorState
        From :func:`initial_state` or the previous step's ``out.state``.
    x : sequence of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s (the estimate).
    t_s : float, s
        Time of this step (recorded as the switching time ts).

    Returns
    -------
    StepOutput
        Non-finite x, |q1| > q1_limit or, in SMC, |det B| < det_B_min give mode FAULT,
        zero current and a reason; FAULT is latched.

    Raises
    ------
    ShapeError
        If x does not hold 6 values.
    """
    if len(x) != 6:
        raise ShapeError(f"x: expected 6 values, got {len(x)}")
    mode = state.mode
    if mode == _M_FAULT:
        return StepOutput((0.0, 0.0), False, _NAN, _NAN, _NAN, _NAN, _NAN, state)
    xf = tuple(map(float, x))  # map: half the cost of a generator, at 100 Hz per run
    if not all(map(_isfinite, xf)):
        bad = next(i for i, v in enumerate(xf) if not math.isfinite(v))
        new = fault(state, f"non-finite state estimate: x[{bad}] = {xf[bad]}")
        return StepOutput((0.0, 0.0), False, _NAN, _NAN, _NAN, _NAN, _NAN, new)
    ctrl = cfg.ctrl
    if abs(xf[0]) > ctrl.q1_limit_rad:
        new = fault(
            state,
            f"|q1| = {math.degrees(abs(xf[0])):.1f} deg exceeds q1_limit "
            f"{math.degrees(ctrl.q1_limit_rad):.1f} deg",
        )
        return StepOutput((0.0, 0.0), False, _NAN, _NAN, _NAN, _NAN, _NAN, new)
    law = cfg.law
    det_B = _NAN
    # One function, not a helper per mode: this runs at 100 Hz in the node and per run
    # and step in the simulations, where a call and an enum lookup are each ~0.1 us.
    try:
        if mode == _M_IDLE:
            th, dth, s1, s2 = law.surface(xf)
            return StepOutput((0.0, 0.0), False, th, dth, s1, s2, _NAN, state)
        if mode == _M_SMC:
            if law.stateful:
                res, z = law.step_z(xf, state.law_z)
                state = SupervisorState(
                    state.mode, state.q2_ref_rad, state.switch_time_s, state.fault_reason, z
                )
            else:
                res = law.step(xf)
            th, dth, s1, s2 = res.theta_g, res.dtheta_g, res.s1, res.s2
            if res.reason:
                new = fault(state, res.reason)
                return StepOutput((0.0, 0.0), False, th, dth, s1, s2, res.det_B, new)
            if (
                (ctrl.switch_enabled or law.two_level)
                and abs(th) < ctrl.switch_theta_g_rad
                and abs(xf[2]) < ctrl.switch_q3_rad
                and (abs(xf[4]) < ctrl.switch_dq2_rad_s or not law.switch_on_dq2)
            ):
                lqr_v = (xf[4], xf[5]) if ctrl.lqr_velocity_filter_tau_s > 0.0 else ()
                state = SupervisorState(_M_LQR, xf[1], float(t_s), "", (), lqr_v)
                u1, u2 = _lqr_u(cfg, xf, xf[1])
            else:
                u1, u2 = res.u1, res.u2
                det_B = res.det_B
        else:  # LQR
            th, dth, s1, s2 = law.surface(xf)
            lqr_v: tuple[float, ...] = ()  # a filter switched off forgets its state
            xl = xf
            if ctrl.lqr_velocity_filter_tau_s > 0.0:  # the wheels' sensor noise out of u
                a = _lqr_filter_gain(ctrl)
                v2, v3 = state.lqr_v or (xf[4], xf[5])
                lqr_v = (v2 + a * (xf[4] - v2), v3 + a * (xf[5] - v3))
                xl = (*xf[:4], *lqr_v)
            u1, u2 = _lqr_u(cfg, xl, state.q2_ref_rad)
            z_next = state.law_z
            if cfg.K_z != (0.0, 0.0):  # integral action: z = int q3 dt from the switch
                z = state.law_z[0] if state.law_z else 0.0
                u1 -= cfg.K_z[0] * z
                u2 -= cfg.K_z[1] * z
                z_next = (z + xf[2] / ctrl.rate_hz,)
            if lqr_v or state.lqr_v or z_next:
                state = SupervisorState(
                    mode, state.q2_ref_rad, state.switch_time_s, "", z_next, lqr_v
                )
    except (ArithmeticError, ValueError) as err:  # overflow inside the law: never a NaN out
        new = fault(state, f"{mode.name}: arithmetic error in the control law: {err}")
        return StepOutput((0.0, 0.0), False, _NAN, _NAN, _NAN, _NAN, _NAN, new)
    if not (_isfinite(u1) and _isfinite(u2)):
        new = fault(state, f"{state.mode.name}: non-finite command u = ({u1}, {u2})")
        return StepOutput((0.0, 0.0), False, th, dth, s1, s2, det_B, new)
    i1 = ctrl.i_max_arm_a
    i2 = ctrl.i_max_wheel_a
    c1 = i1 if u1 > i1 else (-i1 if u1 < -i1 else u1)
    c2 = i2 if u2 > i2 else (-i2 if u2 < -i2 else u2)
    return StepOutput((c1, c2), c1 != u1 or c2 != u2, th, dth, s1, s2, det_B, state)


# ------------------------------------------------------------------ the batched form
#
# The same rules as :func:`step`, in the same order, for N states at once (the
# simulations); a test checks it against :func:`step` state by state.

_SMC = np.int8(Mode.SMC)
_LQR = np.int8(Mode.LQR)
_FAULT = np.int8(Mode.FAULT)


class BatchState(NamedTuple):
    """The supervisor state of N runs (the fields of :class:`SupervisorState` as arrays).

    Attributes
    ----------
    mode : ndarray (N,), int8
        Mode values (IDLE=0, SMC=1, LQR=2, FAULT=3).
    q2_ref_rad : ndarray (N,), rad
        q2(ts); NaN before the switch.
    switch_time_s : ndarray (N,), s
        ts; NaN before the switch.
    law_z : ndarray (N, law.state_size) or None
        The state of a stateful level-1 law (NaN rows = fresh; the LQR's integral in
        column 0); None = all fresh.
    lqr_v : ndarray (N, 2) or None, rad/s
        The LQR's low-passed (dq2, dq3) (``lqr_velocity_filter_tau_s > 0``; NaN rows
        before the switch); None = none yet.
    """

    mode: NDArray[np.int8]
    q2_ref_rad: NDArray[np.float64]
    switch_time_s: NDArray[np.float64]
    law_z: NDArray[np.float64] | None = None
    lqr_v: NDArray[np.float64] | None = None


class BatchOutput(NamedTuple):
    """Result of :func:`step_batch`: currents after saturation [A] (N, 2), flags, next state."""

    u: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    state: BatchState


def initial_batch_state(n: int) -> BatchState:
    """N runs at activation: SMC, no switch, no fault.

    Parameters
    ----------
    n : int

    Returns
    -------
    BatchState
    """
    nan = np.full(n, math.nan)
    return BatchState(np.full(n, _SMC, dtype=np.int8), nan, nan.copy(), None)


def _lqr_batch(cfg: ControllerConfig, x: NDArray[np.float64], q2_ref: NDArray[np.float64]):
    """u = -Klq (x - xr), xr = [0, q2_ref, 0, 0, 0, 0], for N states."""
    e = x.copy()
    e[:, 1] -= q2_ref
    return -(e @ cfg.K_lq.T)


def _clip_batch(cfg: ControllerConfig, u: NDArray[np.float64]):
    c = np.clip(u, -cfg.i_max, cfg.i_max)
    return c, np.any(c != u, axis=-1)


def step_batch(
    cfg: ControllerConfig, state: BatchState, x: NDArray[np.float64], t_s: float
) -> BatchOutput:
    """One control period for N states, with the rules of :func:`step`.

    Parameters
    ----------
    cfg : ControllerConfig
    state : BatchState
    x : ndarray (N, 6)
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s; non-finite rows fault.
    t_s : float, s

    Returns
    -------
    BatchOutput
        Zero current in FAULT and IDLE.

    Raises
    ------
    ShapeError
        If x is not (N, 6).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 6:
        raise ShapeError(f"x: expected (N, 6), got {x.shape}")
    ctrl = cfg.ctrl
    law = cfg.law
    mode = state.mode.copy()
    q2_ref = state.q2_ref_rad.copy()
    ts = state.switch_time_s.copy()
    finite = np.all(np.isfinite(x), axis=-1)
    xs = np.where(finite[:, None], x, 0.0)  # safe to evaluate; those rows fault
    bad = (mode != _FAULT) & (~finite | (np.abs(xs[:, 0]) > ctrl.q1_limit_rad))
    mode[bad] = _FAULT

    u = np.zeros((x.shape[0], 2))
    law_z = state.law_z
    lqr_v = None  # the LQR's velocity low-pass; one switched off forgets its state
    if ctrl.lqr_velocity_filter_tau_s > 0.0:
        fresh_v = state.lqr_v is None
        lqr_v = np.full((x.shape[0], 2), math.nan) if fresh_v else state.lqr_v.copy()
    lvl1 = np.flatnonzero(mode == _SMC)
    if lvl1.size:
        xi = xs[lvl1]
        if law.stateful:
            fresh = law_z is None
            law_z = np.full((x.shape[0], law.state_size), math.nan) if fresh else law_z.copy()
            ui, th, valid, law_z[lvl1] = law.step_batch_z(xi, law_z[lvl1])
        else:
            ui, th, valid = law.step_batch(xi)
        sw = (
            valid
            & (ctrl.switch_enabled or law.two_level)
            & (np.abs(th) < ctrl.switch_theta_g_rad)
            & (np.abs(xi[:, 2]) < ctrl.switch_q3_rad)
        )
        if law.switch_on_dq2:
            sw &= np.abs(xi[:, 4]) < ctrl.switch_dq2_rad_s
        ui = np.where(valid[:, None], ui, 0.0)
        if np.any(sw):  # a run that switches now is commanded by the LQR at once
            ui[sw] = _lqr_batch(cfg, xi[sw], xi[sw, 1])
        u[lvl1] = ui
        mode[lvl1[~valid]] = _FAULT
        swi = lvl1[sw]
        if law_z is not None:
            law_z[swi] = math.nan  # the observer's state is not carried into the LQR
        mode[swi] = _LQR
        q2_ref[swi] = xs[swi, 1]
        ts[swi] = float(t_s)
        if lqr_v is not None:  # the low-pass starts from the estimate at the switch
            lqr_v[swi] = xs[swi, 4:6]
    lqr = np.flatnonzero((mode == _LQR) & (state.mode == _LQR))
    if lqr.size:
        xl = xs[lqr]
        if lqr_v is not None:
            prev = np.where(np.isnan(lqr_v[lqr]), xl[:, 4:6], lqr_v[lqr])
            v = prev + _lqr_filter_gain(ctrl) * (xl[:, 4:6] - prev)
            lqr_v[lqr] = v
            xl = xl.copy()
            xl[:, 4:6] = v
        u[lqr] = _lqr_batch(cfg, xl, q2_ref[lqr])
        if cfg.K_z != (0.0, 0.0):  # integral action (z in law_z[:, 0]; NaN = 0)
            law_z = np.full((x.shape[0], 1), math.nan) if law_z is None else law_z.copy()
            z = np.nan_to_num(law_z[lqr, 0])
            u[lqr] -= z[:, None] * np.asarray(cfg.K_z)
            law_z[lqr, 0] = z + xs[lqr, 2] / ctrl.rate_hz
    bad = ~np.all(np.isfinite(u), axis=-1)  # overflow in a law: FAULT, never NaN out
    if np.any(bad):
        mode[bad] = _FAULT
        u[bad] = 0.0
    uc, sat = _clip_batch(cfg, u)
    return BatchOutput(uc, sat, BatchState(mode, q2_ref, ts, law_z, lqr_v))


def law_batch(
    cfg: ControllerConfig, state: BatchState, x: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The law of each run's current mode with no mode change (continuous control).

    Parameters
    ----------
    cfg : ControllerConfig
    state : BatchState
    x : ndarray (N, 6), finite

    Returns
    -------
    u : ndarray (N, 2), A
        Level 1 in SMC (0 where it cannot command), LQR in LQR, 0 otherwise; clipped.
    saturated : ndarray (N,), bool
    """
    mode = state.mode
    u = np.zeros((x.shape[0], 2))
    is_smc = mode == _SMC
    if np.any(is_smc):
        ui, _, valid = cfg.law.step_batch(x[is_smc])
        u[is_smc] = np.where(valid[:, None], ui, 0.0)
    is_lqr = mode == _LQR
    if np.any(is_lqr):
        u[is_lqr] = _lqr_batch(cfg, x[is_lqr], state.q2_ref_rad[is_lqr])
    return _clip_batch(cfg, u)
