# ruff: noqa: N806 (the paper's symbols: w T, A, B)
"""The lumped model error d of the sliding dynamics along a simulated run (measurement).

On the plant, between two control ticks k and k+1 (period T, command u_k held),

    d_k = (s_k+1 - s_k) / T - A(x_k) - B(x_k) u_k

with s, A, B of the controller's model (Eq. (7), (10)): what the robust law's observer
estimates (``docs/ROBUST_DESIGN.md``). :class:`LumpedRecorder` keeps, at each tick, the
true state, the held command, the mode and the observer's state, so d, its rate and the
observer's error can be computed after the run (:func:`lumped_error`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.controller_config import ControllerConfig
from wheelarm_control.smc import _terms

__all__ = ["LumpedRecorder", "LumpedSeries", "lumped_error"]

Array = NDArray[np.float64]


class LumpedRecorder:
    """Observer of :func:`wheelarm_sim.closed_loop.run`: x, u, mode and law_z at each tick."""

    def __init__(self) -> None:
        self.x: list[Array] = []
        self.u: list[Array] = []
        self.mode: list[NDArray[np.int8]] = []
        self.z: list[Array] = []

    def on_step(self, i, t_s, rows, u, saturated, state, tick) -> None:
        if tick:
            n = u.shape[0]
            self.x.append(np.stack(rows, axis=-1))
            self.u.append(u.copy())
            self.mode.append(state.mode.copy())
            z = state.law_z
            self.z.append(np.full((n, 4), np.nan) if z is None else z.copy())


class LumpedSeries(NamedTuple):
    """Per run and tick (N, K, 2) [rad/s^2]: d, the estimate d_hat used at that tick, and
    in_smc (N, K) (the law commanded over the whole interval)."""

    d: Array
    d_hat: Array
    in_smc: NDArray[np.bool_]


def lumped_error(cfg: ControllerConfig, rec: LumpedRecorder) -> LumpedSeries:
    """d_k and d_hat_k of the recorded ticks (the last tick has no successor: dropped)."""
    x = np.moveaxis(np.array(rec.x), 0, 1)  # (N, K+1, 6)
    u = np.moveaxis(np.array(rec.u), 0, 1)
    mode = np.moveaxis(np.array(rec.mode), 0, 1)
    z = np.moveaxis(np.array(rec.z), 0, 1)
    T = 1.0 / cfg.ctrl.rate_hz
    n, k1, _ = x.shape
    t = _terms(cfg.consts, cfg.ctrl, x.reshape(-1, 6))
    s = t.s.reshape(n, k1, 2)
    A = t.A.reshape(n, k1, 2)
    B = t.B.reshape(n, k1, 2, 2)
    bu = np.einsum("nkij,nkj->nki", B, u)
    d = (s[:, 1:] - s[:, :-1]) / T - A[:, :-1] - bu[:, :-1]
    smc = (mode[:, :-1] == 1) & (mode[:, 1:] == 1)
    return LumpedSeries(d, z[:, :-1, 2:], smc)
