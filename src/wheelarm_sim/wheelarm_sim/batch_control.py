"""The supervisor of :mod:`wheelarm_control.supervisor`, vectorised over a batch of states.

:func:`wheelarm_control.supervisor.step` is the single-state tick of the robot; the
simulation and the sweep need the same decisions for N states at once. This module
makes them with the batched SMC (:func:`wheelarm_control.smc.smc_control`) and one
numpy expression per rule, in the same order as ``supervisor.step``:

1. FAULT is latched: zero current.
2. A non-finite state or ``|q1| > q1_limit`` gives FAULT.
3. IDLE: zero current.
4. SMC: ``|det B| <= det_B_min`` gives FAULT; otherwise, if the switch is enabled and
   ``|theta_g|``, ``|q3|``, ``|dq2|`` are below their thresholds, switch to LQR with
   ``q2_ref = q2``, ``ts = t`` and command the LQR at once; else the SMC law (11).
5. LQR: ``u = -Klq (x - xr)``, ``xr = [0, q2_ref, 0, 0, 0, 0]``.
6. Clip to the current limits and flag it.

A test checks it against ``supervisor.step`` state by state.

:class:`BatchController` puts a batched controller behind one interface for the
closed loops (:func:`wheelarm_sim.plant.simulate`, :func:`wheelarm_sim.robustness.closed_loop`);
:func:`make_controller` gives the supervisor (``"smc"``) or the velocity-blind baseline
(``"baseline"``, :func:`wheelarm_control.baseline.step_batch`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control import baseline, smc
from wheelarm_control.errors import ParamError
from wheelarm_control.model import ModelConstants, whole_body
from wheelarm_control.supervisor import (
    ControllerConfig,
    Mode,
    lqr_batch,
    saturate_batch,
    screen_batch,
)

__all__ = [
    "CONTROLLERS",
    "BatchConfig",
    "BatchController",
    "BatchOutput",
    "BatchState",
    "initial_state",
    "law",
    "make_controller",
    "prepare",
    "step",
    "surface",
    "theta_rows",
]

#: The controllers :func:`make_controller` builds: the paper's SMC + LQR, the baseline.
CONTROLLERS: tuple[str, ...] = ("smc", "baseline")

Array = NDArray[np.float64]

_SMC = np.int8(Mode.SMC)
_LQR = np.int8(Mode.LQR)
_FAULT = np.int8(Mode.FAULT)
_IDLE = np.int8(Mode.IDLE)


class BatchConfig(NamedTuple):
    """What the batched steps read, prepared once from a ControllerConfig."""

    cfg: ControllerConfig
    k: ModelConstants
    K_lq: Array  # (2, 6)
    i_max: Array  # (2,) A


class BatchState(NamedTuple):
    """Supervisor state of N runs.

    Attributes
    ----------
    mode : ndarray (N,), int8
        Mode values (IDLE=0, SMC=1, LQR=2, FAULT=3).
    q2_ref_rad : ndarray (N,), rad
        q2(ts); nan before the switch.
    switch_time_s : ndarray (N,), s
        ts; nan before the switch.
    """

    mode: NDArray[np.int8]
    q2_ref_rad: Array
    switch_time_s: Array


class BatchOutput(NamedTuple):
    """Result of :func:`step` for N states.

    Attributes
    ----------
    u : ndarray (N, 2), A
        Currents after saturation; 0 in FAULT and IDLE.
    saturated : ndarray (N,), bool
    state : BatchState
    """

    u: Array
    saturated: NDArray[np.bool_]
    state: BatchState


def prepare(cfg: ControllerConfig) -> BatchConfig:
    """Collect the constants of the batched steps (once per simulation).

    Parameters
    ----------
    cfg : ControllerConfig
        From :func:`wheelarm_control.supervisor.make_config`.

    Returns
    -------
    BatchConfig
    """
    return BatchConfig(
        cfg=cfg,
        k=cfg.consts,
        K_lq=np.asarray(cfg.K_lq, dtype=np.float64),
        i_max=np.array([cfg.ctrl.i_max_arm_a, cfg.ctrl.i_max_wheel_a]),
    )


def initial_state(n: int) -> BatchState:
    """N runs at activation: SMC, no switch, no fault."""
    nan = np.full(n, math.nan)
    return BatchState(np.full(n, _SMC, dtype=np.int8), nan, nan.copy())


def surface(bc: BatchConfig, q: Array, dq: Array) -> tuple[Array, Array, Array]:
    """theta_g, dtheta_g and s = [s1, s2] (Eq. 3-7) of time series, unchecked.

    Parameters
    ----------
    bc : BatchConfig
    q : ndarray (..., 3), rad
    dq : ndarray (..., 3), rad/s

    Returns
    -------
    theta_g : ndarray (...,), rad
    dtheta_g : ndarray (...,), rad/s
    s : ndarray (..., 2), rad/s
    """
    ctrl = bc.cfg.ctrl
    th, dth = whole_body(bc.k, q[..., 0], q[..., 2], dq[..., 0], dq[..., 2])
    s = np.empty((*th.shape, 2))
    s[..., 0] = ctrl.lambda1 * th + ctrl.lambda2 * dth + dq[..., 1]
    s[..., 1] = ctrl.lambda3 * q[..., 2] + dq[..., 2]
    return th, dth, s


def theta_rows(bc: BatchConfig, X: list[Array]) -> tuple[Array, Array]:
    """theta_g, dtheta_g of states given as rows [q1, q2, q3, dq1, dq2, dq3], unchecked."""
    return whole_body(bc.k, X[0], X[2], X[3], X[5])


def _lqr(bc: BatchConfig, x: Array, q2_ref: Array) -> Array:
    """u = -Klq (x - xr), (N, 2)."""
    return lqr_batch(bc.K_lq, x, q2_ref)


def _clip(bc: BatchConfig, u: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Saturate at the current limits; flag where it clipped."""
    return saturate_batch(bc.i_max, u)


def law(bc: BatchConfig, state: BatchState, x: Array) -> tuple[Array, NDArray[np.bool_]]:
    """The control law of each state's current mode, no mode change (continuous control).

    Parameters
    ----------
    bc : BatchConfig
    state : BatchState
    x : ndarray (N, 6), finite

    Returns
    -------
    u : ndarray (N, 2), A
        SMC law (11) in SMC (0 where B is near singular), LQR in LQR, 0 otherwise.
    saturated : ndarray (N,), bool
    """
    cfg = bc.cfg
    mode = state.mode
    u = np.zeros((x.shape[0], 2))
    is_smc = mode == _SMC
    if np.any(is_smc):
        u[is_smc] = smc.smc_control(cfg.robot, cfg.ctrl, x[is_smc], cfg.det_B_min).u
    is_lqr = mode == _LQR
    if np.any(is_lqr):
        u[is_lqr] = _lqr(bc, x[is_lqr], state.q2_ref_rad[is_lqr])
    return _clip(bc, u)


def step(bc: BatchConfig, state: BatchState, x: Array, t_s: float) -> BatchOutput:
    """One control period for N states: modes, switch, command (see the module doc).

    Parameters
    ----------
    bc : BatchConfig
    state : BatchState
    x : ndarray (N, 6)
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s; non-finite rows fault.
    t_s : float, s

    Returns
    -------
    BatchOutput
    """
    cfg = bc.cfg
    ctrl = cfg.ctrl
    mode = state.mode.copy()
    q2_ref = state.q2_ref_rad.copy()
    ts = state.switch_time_s.copy()
    xs = screen_batch(ctrl, mode, x)

    u = np.zeros((x.shape[0], 2))
    is_smc = mode == _SMC
    if np.any(is_smc):
        xi = xs[is_smc]
        cmd = smc.smc_control(cfg.robot, ctrl, xi, cfg.det_B_min)
        th = whole_body(bc.k, xi[:, 0], xi[:, 2], xi[:, 3], xi[:, 5])[0]
        sw = (
            cmd.valid
            & ctrl.switch_enabled
            & (np.abs(th) < ctrl.switch_theta_g_rad)
            & (np.abs(xi[:, 2]) < ctrl.switch_q3_rad)
            & (np.abs(xi[:, 4]) < ctrl.switch_dq2_rad_s)
        )
        ui = cmd.u
        if np.any(sw):
            ui[sw] = _lqr(bc, xi[sw], xi[sw, 1])
        idx = np.flatnonzero(is_smc)
        u[idx] = ui
        mode[idx[~cmd.valid]] = _FAULT
        u[idx[~cmd.valid]] = 0.0
        swi = idx[sw]
        mode[swi] = _LQR
        q2_ref[swi] = xs[swi, 1]
        ts[swi] = float(t_s)
    is_lqr = (mode == _LQR) & (state.mode == _LQR)
    if np.any(is_lqr):
        u[is_lqr] = _lqr(bc, xs[is_lqr], q2_ref[is_lqr])
    uc, sat = _clip(bc, u)
    return BatchOutput(uc, sat, BatchState(mode, q2_ref, ts))


# ------------------------------------------------------------------ one interface


@dataclass(frozen=True, slots=True)
class BatchController:
    """A batched controller as the closed loops drive it (the supervisor, the baseline, ...).

    Attributes
    ----------
    name : str
    initial_state : callable(n) -> state
        The state of n runs at activation; it has ``mode`` (N,) int8 and
        ``switch_time_s`` (N,) arrays (as :class:`BatchState`).
    step : callable(state, x (N, 6), t_s) -> (u (N, 2), saturated (N,), state)
        One control period: modes, switch, command after saturation [A].
    law : callable(state, x (N, 6)) -> (u (N, 2), saturated (N,)), or None
        The law of each run's current mode without a mode change, for continuous
        control (``rate_hz=None``); None if the controller has none.
    """

    name: str
    initial_state: Callable[[int], Any]
    step: Callable[[Any, Array, float], tuple[Array, NDArray[np.bool_], Any]]
    law: Callable[[Any, Array], tuple[Array, NDArray[np.bool_]]] | None = None


def make_controller(cfg: ControllerConfig, kind: str = "smc") -> BatchController:
    """The batched supervisor (``"smc"``) or the baseline (``"baseline"``) of cfg.

    Parameters
    ----------
    cfg : ControllerConfig
    kind : {"smc", "baseline"}

    Returns
    -------
    BatchController

    Raises
    ------
    ParamError
        For another kind, naming it.
    """
    if kind == "smc":
        bc = prepare(cfg)

        def smc_step(state: Any, x: Array, t_s: float) -> tuple:
            out = step(bc, state, x, t_s)
            return out.u, out.saturated, out.state

        def smc_law(state: Any, x: Array) -> tuple[Array, NDArray[np.bool_]]:
            return law(bc, state, x)

        return BatchController("smc", initial_state, smc_step, smc_law)
    if kind == "baseline":

        def base_init(n: int) -> baseline.BaselineBatchState:
            return baseline.initial_batch_state(cfg, n)

        def base_step(state: Any, x: Array, t_s: float) -> tuple:
            out = baseline.step_batch(cfg, state, x, t_s)
            return out.u, out.saturated, out.state

        return BatchController("baseline", base_init, base_step)
    raise ParamError(f"controller = {kind!r}: must be one of {', '.join(CONTROLLERS)}")
