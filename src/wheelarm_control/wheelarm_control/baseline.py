"""A velocity-blind two-level transformation controller, the baseline of Fig. 7.

What it stands for
------------------
The paper compares its SMC with the earlier transformation methods of its refs.
[9]-[10] (Fig. 7: 867 deg and 642 deg of wheel travel against 246 deg). Those are
*two-level* methods: the body (the whole-body angle theta_g) and the arms are
brought to their targets first, and the vehicle velocity is not controlled "until
theta_g and q3 become close to 0"; only then does a velocity/position loop take
over. The paper's text does not print the laws of [9]-[10] (nor its reference
list), so this module implements the class they belong to, not either one:

* **Level 1** (``Mode.SMC``): the paper's own sliding-mode law (11) on the surfaces
  without the wheel-velocity term,

  .. math:: s_1' = \\lambda_1 \\theta_g + \\lambda_2 \\dot\\theta_g, \\qquad
            s_2 = \\lambda_3 q_3 + \\dot q_3,

  ``u = -B'^-1 (A' + K tanh(c s'))`` with ``A'_1 = A_1 - f_bar_2`` and
  ``B'_1 = B_1 - g_bar_2`` (Eq. (10) with the dq2 term of s1 removed), so that
  ``ds'/dt = -K tanh(c s')``: theta_g and q3 go to 0 and dq2 is free.
* **Level 2** (``Mode.LQR``): once ``|theta_g|`` and ``|q3|`` are below the same
  switch thresholds as the SMC (there is no ``|dq2|`` condition: the velocity is
  not watched before the body is up), the same LQR (27)-(28),
  ``u = -Klq (x - xr)``, ``xr = [0, q2(ts), 0, 0, 0, 0]``, latched.

Why it is a fair comparison
---------------------------
Everything but the one thing the paper claims is kept equal: the same model, the
same gains ``lambda1, lambda2, lambda3, K, c``, the same reaching law, the same
switch thresholds on theta_g and q3, the same LQR gain and reference, the same
current limits, sampling and faults (it takes the same :class:`ControllerConfig`).
The only difference is that dq2 enters neither the surface nor the switch, which
is exactly the difference the paper names ("the velocity of the robot cannot be
controlled until the robot body is lifted up"). [10] also regulates the position
(its q2 returns to 0 around t = 15 s); this baseline, like the SMC + LQR here,
holds q2(ts) instead.

The step has the signature and the output of :func:`wheelarm_control.supervisor.step`;
:func:`step_batch` makes the same decisions for N states at once (for simulation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import model
from .errors import ShapeError
from .supervisor import (
    ControllerConfig,
    Mode,
    StepOutput,
    SupervisorState,
    fault,
    lqr_batch,
    saturate_batch,
    screen_batch,
)

__all__ = [
    "BaselineBatchOutput",
    "BaselineBatchState",
    "BaselineTerms",
    "baseline_control",
    "baseline_terms",
    "initial_batch_state",
    "step",
    "step_batch",
]

Array = NDArray[np.float64]

_SMC = np.int8(Mode.SMC)
_LQR = np.int8(Mode.LQR)
_FAULT = np.int8(Mode.FAULT)

#: |det B'| below this fraction of its upright value is a fault (as DET_B_MIN_REL).
DET_B_MIN_REL = 1e-2


class BaselineTerms(NamedTuple):
    """The terms of ds'/dt = A' + B' u of the velocity-blind surfaces, for a batch.

    Attributes
    ----------
    s : ndarray (..., 2), rad/s
        [s1', s2] = [lambda1 theta_g + lambda2 dtheta_g, lambda3 q3 + dq3].
    A : ndarray (..., 2), rad/s^2
    B : ndarray (..., 2, 2), rad/(s^2 A)
    det_B : ndarray (...,), rad^2/(s^4 A^2)
    theta_g : ndarray (...,), rad
    dtheta_g : ndarray (...,), rad/s
    """

    s: Array
    A: Array
    B: Array
    det_B: Array
    theta_g: Array
    dtheta_g: Array


def baseline_terms(cfg: ControllerConfig, x: ArrayLike) -> BaselineTerms:
    """s', A', B' of the velocity-blind surfaces (Eq. (7), (10) without dq2).

    Parameters
    ----------
    cfg : ControllerConfig
        From :func:`wheelarm_control.supervisor.make_config` (robot and gains).
    x : array_like (..., 6)
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.

    Returns
    -------
    BaselineTerms
        ``ds'/dt = A' + B' u`` holds along the dynamics (2) for every u.
    """
    xa = model.check_array("x", x, 6)
    robot, ctrl = cfg.robot, cfg.ctrl
    q, dq = xa[..., :3], xa[..., 3:]
    fb = model.f_bar(robot, q, dq)
    gb = model.g_bar(robot, q)
    q3, dq3 = q[..., 2], dq[..., 2]
    z = model.zeta(robot, q3)
    dz = model.dzeta_dq3(robot, q3)
    th = model.theta_g(robot, q)
    dth = model.dtheta_g(robot, q, dq)
    l1, l2, l3 = ctrl.lambda1, ctrl.lambda2, ctrl.lambda3
    s = np.stack([l1 * th + l2 * dth, l3 * q3 + dq3], axis=-1)
    A = np.stack(
        [l1 * dth + l2 * (fb[..., 0] + dz * dq3**2 + z * fb[..., 2]), l3 * dq3 + fb[..., 2]],
        axis=-1,
    )
    B = np.stack([l2 * (gb[..., 0, :] + z[..., None] * gb[..., 2, :]), gb[..., 2, :]], axis=-2)
    det = B[..., 0, 0] * B[..., 1, 1] - B[..., 0, 1] * B[..., 1, 0]
    return BaselineTerms(s, A, B, det, th, dth)


def _det_min(cfg: ControllerConfig) -> float:
    """Fault threshold of |det B'|: DET_B_MIN_REL times its upright value."""
    return DET_B_MIN_REL * abs(float(baseline_terms(cfg, np.zeros(6)).det_B))


def baseline_control(
    cfg: ControllerConfig, x: ArrayLike, det_B_min: float = 0.0
) -> tuple[Array, BaselineTerms, NDArray[np.bool_]]:
    """Level 1: u = -B'^-1 (A' + K phi(s')), phi = sgn (c = 0) or tanh(c s').

    Parameters
    ----------
    cfg : ControllerConfig
    x : array_like (..., 6)
    det_B_min : float, rad^2/(s^4 A^2)
        Where |det B'| <= det_B_min no command is given (u = 0, valid False).

    Returns
    -------
    u : ndarray (..., 2), A
        Before saturation.
    terms : BaselineTerms
    valid : ndarray (...,), bool
    """
    terms = baseline_terms(cfg, x)
    ctrl = cfg.ctrl
    s = terms.s
    phi = np.sign(s) if ctrl.c == 0.0 else np.tanh(ctrl.c * s)
    rhs = terms.A + np.array([ctrl.k1, ctrl.k2]) * phi
    B, det = terms.B, terms.det_B
    valid = np.abs(det) > det_B_min
    safe = np.where(valid, det, 1.0)
    u = np.empty_like(rhs)
    u[..., 0] = -(B[..., 1, 1] * rhs[..., 0] - B[..., 0, 1] * rhs[..., 1]) / safe
    u[..., 1] = -(B[..., 0, 0] * rhs[..., 1] - B[..., 1, 0] * rhs[..., 0]) / safe
    return np.where(valid[..., None], u, 0.0), terms, valid


class BaselineBatchState(NamedTuple):
    """Baseline state of N runs (the fields of the supervisor's state, as arrays).

    Attributes
    ----------
    mode : ndarray (N,), int8
        SMC (= level 1), LQR (= level 2) or FAULT.
    q2_ref_rad : ndarray (N,), rad
    switch_time_s : ndarray (N,), s
    det_B_min : float
        Fault threshold of |det B'| (computed once by :func:`initial_batch_state`).
    """

    mode: NDArray[np.int8]
    q2_ref_rad: Array
    switch_time_s: Array
    det_B_min: float


class BaselineBatchOutput(NamedTuple):
    """Result of :func:`step_batch`: currents after saturation, flags, next state."""

    u: Array
    saturated: NDArray[np.bool_]
    state: BaselineBatchState


def initial_batch_state(cfg: ControllerConfig, n: int) -> BaselineBatchState:
    """N runs at activation: level 1, no switch, no fault.

    Parameters
    ----------
    cfg : ControllerConfig
    n : int

    Returns
    -------
    BaselineBatchState
    """
    nan = np.full(n, math.nan)
    return BaselineBatchState(np.full(n, _SMC, dtype=np.int8), nan, nan.copy(), _det_min(cfg))


def step_batch(
    cfg: ControllerConfig, state: BaselineBatchState, x: ArrayLike, t_s: float
) -> BaselineBatchOutput:
    """One control period of the baseline for N states (same rules as :func:`step`).

    Parameters
    ----------
    cfg : ControllerConfig
    state : BaselineBatchState
    x : array_like (N, 6)
        Non-finite rows and |q1| > q1_limit fault.
    t_s : float, s

    Returns
    -------
    BaselineBatchOutput
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[1] != 6:
        raise ShapeError(f"x: expected (N, 6), got {xa.shape}")
    ctrl = cfg.ctrl
    mode = state.mode.copy()
    q2_ref = state.q2_ref_rad.copy()
    ts = state.switch_time_s.copy()
    xs = screen_batch(ctrl, mode, xa)
    u = np.zeros((xa.shape[0], 2))
    lvl1 = np.flatnonzero(mode == _SMC)
    if lvl1.size:
        xi = xs[lvl1]
        ui, terms, valid = baseline_control(cfg, xi, state.det_B_min)
        up = (
            valid
            & (np.abs(terms.theta_g) < ctrl.switch_theta_g_rad)
            & (np.abs(xi[:, 2]) < ctrl.switch_q3_rad)
        )
        mode[lvl1[~valid]] = _FAULT
        ui[~valid] = 0.0
        sw = lvl1[up]
        mode[sw] = _LQR
        q2_ref[sw] = xs[sw, 1]
        ts[sw] = float(t_s)
        u[lvl1] = ui
    lqr = np.flatnonzero(mode == _LQR)
    if lqr.size:
        u[lqr] = lqr_batch(np.asarray(cfg.K_lq), xs[lqr], q2_ref[lqr])
    uc, sat = saturate_batch(np.array([ctrl.i_max_arm_a, ctrl.i_max_wheel_a]), u)
    return BaselineBatchOutput(uc, sat, BaselineBatchState(mode, q2_ref, ts, state.det_B_min))


def step(
    cfg: ControllerConfig, state: SupervisorState, x: Sequence[float], t_s: float
) -> StepOutput:
    """One control period of the baseline, as :func:`wheelarm_control.supervisor.step`.

    Parameters
    ----------
    cfg : ControllerConfig
        The same configuration as the SMC's (gains, thresholds, LQR, limits).
    state : SupervisorState
        From :func:`wheelarm_control.supervisor.initial_state` (SMC = level 1) or the
        previous ``out.state``.
    x : sequence of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    t_s : float, s

    Returns
    -------
    StepOutput
        ``s1`` is the velocity-blind s1'; ``det_B`` is det B' in level 1, NaN otherwise.
        Non-finite x, |q1| > q1_limit or |det B'| too small give a latched FAULT.

    Raises
    ------
    ShapeError
        If x does not hold 6 values.
    """
    if len(x) != 6:
        raise ShapeError(f"x: expected 6 values, got {len(x)}")
    nan = math.nan
    if state.mode == Mode.FAULT:
        return StepOutput((0.0, 0.0), False, nan, nan, nan, nan, nan, state)
    xf = tuple(float(v) for v in x)
    if not all(math.isfinite(v) for v in xf):
        new = fault(state, "non-finite state estimate")
        return StepOutput((0.0, 0.0), False, nan, nan, nan, nan, nan, new)
    ctrl = cfg.ctrl
    if abs(xf[0]) > ctrl.q1_limit_rad:
        new = fault(state, f"|q1| = {math.degrees(abs(xf[0])):.1f} deg exceeds q1_limit")
        return StepOutput((0.0, 0.0), False, nan, nan, nan, nan, nan, new)
    det_min = _det_min(cfg)
    u, terms, valid = baseline_control(cfg, np.array(xf), det_min)
    th, dth = float(terms.theta_g), float(terms.dtheta_g)
    s1, s2 = float(terms.s[0]), float(terms.s[1])
    det_B = nan
    if state.mode == Mode.SMC:
        if not bool(valid):
            new = fault(state, f"det B' = {float(terms.det_B):.3g}: B' near singular")
            return StepOutput((0.0, 0.0), False, th, dth, s1, s2, float(terms.det_B), new)
        if abs(th) < ctrl.switch_theta_g_rad and abs(xf[2]) < ctrl.switch_q3_rad:
            state = SupervisorState(Mode.LQR, xf[1], float(t_s), "")
        else:
            det_B = float(terms.det_B)
    if state.mode == Mode.LQR:
        e = np.array(xf)
        e[1] -= state.q2_ref_rad
        u = -(np.asarray(cfg.K_lq) @ e)
    elif state.mode != Mode.SMC:  # IDLE
        return StepOutput((0.0, 0.0), False, th, dth, s1, s2, nan, state)
    u1, u2 = float(u[0]), float(u[1])
    c1 = min(max(u1, -ctrl.i_max_arm_a), ctrl.i_max_arm_a)
    c2 = min(max(u2, -ctrl.i_max_wheel_a), ctrl.i_max_wheel_a)
    return StepOutput((c1, c2), c1 != u1 or c2 != u2, th, dth, s1, s2, det_B, state)
