"""The supervisor: SMC, the latched switch to LQR, current saturation and faults.

One pure step per control period::

    cfg = make_config(robot, ctrl)        # at configure time (LQR solve, checks)
    state = initial_state()               # at activation
    out = step(cfg, state, x, t_s)        # every tick; out.state is the next state

The modes (same values as ``wheelarm_msgs/MotorCommand.MODE_*``):

* SMC: the sliding-mode law (11) until ``|theta_g|``, ``|q3|`` and ``|dq2|`` are all
  below their thresholds (Section VI), then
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

from .errors import ShapeError
from .lqr import lqr_gain
from .model import ModelConstants, model_constants
from .params import ControllerParams, RobotParams
from .smc import SmcGains, check_proposition1, det_B_eq13, smc_gains, smc_lean

__all__ = [
    "ControllerConfig",
    "Mode",
    "StepOutput",
    "SupervisorState",
    "fault",
    "initial_state",
    "lqr_batch",
    "make_config",
    "saturate_batch",
    "screen_batch",
    "step",
]

#: Default threshold of |det B| relative to det B at the upright state.
DET_B_MIN_REL = 1e-2


class Mode(IntEnum):
    """Controller mode; the values are those of wheelarm_msgs MODE_*."""

    IDLE = 0
    SMC = 1
    LQR = 2
    FAULT = 3


@dataclass(frozen=True, slots=True, eq=False)
class ControllerConfig:
    """Everything the tick needs, computed once from the parameters by :func:`make_config`.

    Attributes
    ----------
    robot : RobotParams
    ctrl : ControllerParams
    K_lq : ndarray (2, 6), read-only
        LQR gain of Eq. (27)-(28) [A/rad, A s/rad].
    consts : ModelConstants
        Model constants for the lean path.
    gains : SmcGains
        SMC design parameters for the lean path.
    det_B_min : float, rad^2/(s^4 A^2)
        In SMC, |det B| below this is a fault (B near singular).
    proposition1_margin : float, kg m^2
        2 lambda2 M22 - M11 - M13 (> 0).
    """

    robot: RobotParams
    ctrl: ControllerParams
    K_lq: NDArray[np.float64]
    consts: ModelConstants
    gains: SmcGains
    det_B_min: float
    proposition1_margin: float
    _K_rows: tuple[tuple[float, ...], tuple[float, ...]]


def make_config(
    robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float = DET_B_MIN_REL
) -> ControllerConfig:
    """Check the design against the robot and precompute the gains (not for the tick).

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
    det_B_min_rel : float
        Fault threshold of |det B| as a fraction of det B at the upright state, in (0, 1).

    Returns
    -------
    ControllerConfig

    Raises
    ------
    ParamError
        If Proposition 1 fails for this robot (naming lambda2).
    """
    margin = check_proposition1(robot, ctrl)
    K = lqr_gain(robot, np.diag(ctrl.q_lq), np.diag(ctrl.r_lq))
    K.setflags(write=False)
    det_B_up = float(det_B_eq13(robot, ctrl.lambda2, np.zeros(3)))
    return ControllerConfig(
        robot=robot,
        ctrl=ctrl,
        K_lq=K,
        consts=model_constants(robot),
        gains=smc_gains(ctrl),
        det_B_min=det_B_min_rel * abs(det_B_up),
        proposition1_margin=margin,
        _K_rows=(tuple(float(v) for v in K[0]), tuple(float(v) for v in K[1])),
    )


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
    """

    mode: Mode
    q2_ref_rad: float = math.nan
    switch_time_s: float = math.nan
    fault_reason: str = ""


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


def _surface(k: ModelConstants, gains: SmcGains, x: tuple[float, ...]) -> tuple[float, ...]:
    """theta_g, dtheta_g, s1, s2 of one state (Eq. 3-7)."""
    b1 = k.beta1
    b2 = k.beta2
    cq3 = math.cos(x[2])
    sq3 = math.sin(x[2])
    z = (4.0 * b2 * b2 + 2.0 * b1 * b2 * cq3) / (b1 * b1 + 4.0 * b2 * b2 + 4.0 * b1 * b2 * cq3)
    th = x[0] + math.atan2(2.0 * b2 * sq3, b1 + 2.0 * b2 * cq3)
    dth = x[3] + z * x[5]
    return th, dth, gains.lambda1 * th + gains.lambda2 * dth + x[4], gains.lambda3 * x[2] + x[5]


def _lqr_u(cfg: ControllerConfig, x: tuple[float, ...], q2_ref: float) -> tuple[float, float]:
    """u = -Klq (x - xr), xr = [0, q2_ref, 0, 0, 0, 0]."""
    e = (x[0], x[1] - q2_ref, x[2], x[3], x[4], x[5])
    k0, k1 = cfg._K_rows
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
        From :func:`make_config`.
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
    if mode == Mode.FAULT:
        return StepOutput((0.0, 0.0), False, _NAN, _NAN, _NAN, _NAN, _NAN, state)
    xf = tuple(float(v) for v in x)
    if not all(math.isfinite(v) for v in xf):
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
    if mode == Mode.IDLE:
        th, dth, s1, s2 = _surface(cfg.consts, cfg.gains, xf)
        return StepOutput((0.0, 0.0), False, th, dth, s1, s2, _NAN, state)

    det_B = _NAN
    if mode == Mode.SMC:
        res = smc_lean(cfg.consts, cfg.gains, xf, cfg.det_B_min)
        if res.reason:
            new = fault(state, res.reason)
            return StepOutput(
                (0.0, 0.0), False, res.theta_g, res.dtheta_g, res.s1, res.s2, res.det_B, new
            )
        th, dth, s1, s2 = res.theta_g, res.dtheta_g, res.s1, res.s2
        if (
            ctrl.switch_enabled
            and abs(th) < ctrl.switch_theta_g_rad
            and abs(xf[2]) < ctrl.switch_q3_rad
            and abs(xf[4]) < ctrl.switch_dq2_rad_s
        ):
            state = SupervisorState(Mode.LQR, xf[1], float(t_s), "")
            u1, u2 = _lqr_u(cfg, xf, xf[1])
        else:
            u1, u2 = res.u1, res.u2
            det_B = res.det_B
    else:  # Mode.LQR
        th, dth, s1, s2 = _surface(cfg.consts, cfg.gains, xf)
        u1, u2 = _lqr_u(cfg, xf, state.q2_ref_rad)

    i1 = ctrl.i_max_arm_a
    i2 = ctrl.i_max_wheel_a
    c1 = i1 if u1 > i1 else (-i1 if u1 < -i1 else u1)
    c2 = i2 if u2 > i2 else (-i2 if u2 < -i2 else u2)
    saturated = c1 != u1 or c2 != u2
    return StepOutput((c1, c2), saturated, th, dth, s1, s2, det_B, state)


# ------------------------------------------------------------------ batched rules
#
# The rules of :func:`step` that every batched controller shares
# (wheelarm_sim.batch_control.step, wheelarm_control.baseline.step_batch); tests check
# each batched step against its single-state twin.


def screen_batch(
    ctrl: ControllerParams, mode: NDArray[np.int8], x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Fault rule of :func:`step` for N states: non-finite or |q1| > q1_limit -> FAULT.

    Parameters
    ----------
    ctrl : ControllerParams
    mode : ndarray (N,), int8
        Modes, updated in place (FAULT where the rule fires).
    x : ndarray (N, 6)

    Returns
    -------
    xs : ndarray (N, 6)
        x with non-finite rows set to 0 (safe to evaluate; they are in FAULT).
    """
    finite = np.all(np.isfinite(x), axis=-1)
    xs = np.where(finite[:, None], x, 0.0)
    bad = (mode != Mode.FAULT) & (~finite | (np.abs(xs[:, 0]) > ctrl.q1_limit_rad))
    mode[bad] = Mode.FAULT
    return xs


def lqr_batch(
    K_lq: NDArray[np.float64], x: NDArray[np.float64], q2_ref: NDArray[np.float64]
) -> NDArray[np.float64]:
    """u = -Klq (x - xr), xr = [0, q2_ref, 0, 0, 0, 0], Eq. (27)-(28), for N states.

    Parameters
    ----------
    K_lq : ndarray (2, 6)
    x : ndarray (N, 6)
    q2_ref : ndarray (N,), rad

    Returns
    -------
    u : ndarray (N, 2), A
    """
    e = x.copy()
    e[:, 1] -= q2_ref
    return -(e @ K_lq.T)


def saturate_batch(
    i_max: NDArray[np.float64], u: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Clip N commands at the current limits and flag where it clipped.

    Parameters
    ----------
    i_max : ndarray (2,), A
        (arm, wheel) limits, e.g. ``[ctrl.i_max_arm_a, ctrl.i_max_wheel_a]``.
    u : ndarray (N, 2), A

    Returns
    -------
    u : ndarray (N, 2), A
    saturated : ndarray (N,), bool
    """
    c = np.clip(u, -i_max, i_max)
    return c, np.any(c != u, axis=-1)
