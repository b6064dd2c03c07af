"""Observers of the one batched closed loop (:func:`wheelarm_sim.closed_loop.run`).

A simulation differs from another only in what it watches: an observer's ``on_step``
sees every plant step (after the controller's tick) and keeps what it needs. Re-exported
by :mod:`wheelarm_sim.closed_loop`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.floor import FLOOR_Q1_RAD, LIFT_OFF_RAD
from wheelarm_control.supervisor import BatchState

__all__ = ["Observer", "OutcomeStats", "Recorder", "with_progress"]

Array = NDArray[np.float64]


class Observer(Protocol):
    """What a closed loop calls once per plant step (after the controller's tick)."""

    def on_step(
        self,
        i: int,
        t_s: float,
        rows: Array,
        u: Array,
        saturated: NDArray[np.bool_],
        state: BatchState,
        tick: bool,
    ) -> None:
        """Step i at t_s: the true state as rows (6, N), the held command, the modes.

        The rows are the loop's own array: copy what is kept (the next step makes a new
        one, and a diverged run is parked at 0 in place).
        """
        ...


class Recorder:
    """Observer: the true state, command, mode and saturation flag every ``every`` steps."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.t: list[float] = []
        self.x: list[Array] = []
        self.u: list[Array] = []
        self.mode: list[NDArray[np.int8]] = []
        self.saturated: list[NDArray[np.bool_]] = []

    def on_step(self, i, t_s, rows, u, saturated, state, tick) -> None:
        if i % self.every == 0:
            self.t.append(t_s)
            self.x.append(rows.T.copy())
            self.u.append(u.copy())
            self.mode.append(state.mode.copy())
            self.saturated.append(saturated.copy())

    def series(
        self, name: str, n: int, tail: tuple[int, ...] = (), dtype: Any = np.float64
    ) -> np.ndarray:
        """One recorded quantity of n runs as (n, T, *tail) (run first)."""
        data = getattr(self, name)
        if not data:
            return np.empty((n, 0, *tail), dtype)
        return np.moveaxis(np.array(data, dtype=dtype), 0, 1)


class OutcomeStats:
    """Observer: clipped ticks, peak |command|, wheel travel and the fall of each run.

    ``fell_time_s`` is the first time the body, once lifted off the floor, is on it
    again (:mod:`wheelarm_control.floor`); NaN if it never fell. ``min_arm_clearance``
    is the least cos(q1 + q3) at the ticks: the front axle's height above its height
    on the floor, in arm lengths L; below 0 the front wheels went under the floor,
    which the plant does not stop (:mod:`wheelarm_control.floor`).
    """

    def __init__(self, q2_0: Array) -> None:
        n = q2_0.shape[0]
        self.q2_0 = q2_0.copy()
        self.clipped = np.zeros(n, dtype=np.int64)
        self.peak = np.zeros((n, 2))
        self.max_q2 = np.zeros(n)
        self.lifted = np.zeros(n, dtype=bool)
        self.fell_time_s = np.full(n, np.nan)
        self.min_arm_clearance = np.ones(n)

    def on_step(self, i, t_s, rows, u, saturated, state, tick) -> None:
        # the loop parks a non-finite run at 0 before its observers see it: all finite here
        np.maximum(self.max_q2, np.abs(rows[1] - self.q2_0), out=self.max_q2)
        q1 = np.abs(rows[0])
        self.lifted |= q1 < FLOOR_Q1_RAD - LIFT_OFF_RAD
        down = self.lifted & (q1 >= FLOOR_Q1_RAD - 1e-9) & np.isnan(self.fell_time_s)
        if down.any():
            self.fell_time_s[down] = t_s
        if tick:
            self.clipped += saturated
            self.peak = np.maximum(self.peak, np.abs(u))
            with np.errstate(invalid="ignore"):  # a non-finite row is parked, NaN ignored
                self.min_arm_clearance = np.fmin(self.min_arm_clearance, np.cos(rows[0] + rows[2]))


def with_progress(callback: Callable[[float], None], n_steps: int) -> Observer:
    """An observer that calls ``callback(fraction done)`` about 100 times."""
    every = max(1, n_steps // 100)

    class _Progress:
        def on_step(self, i, t_s, rows, u, saturated, state, tick) -> None:
            if i and i % every == 0:
                callback(i / n_steps)

    return _Progress()
