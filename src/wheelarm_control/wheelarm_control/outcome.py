"""When a run counts as a success, and how sure a success rate is.

**Success** (:class:`SuccessCriterion`, evaluated by :func:`evaluate` on the true
plant state): the body never fell back to the floor after lift-off
(:mod:`wheelarm_control.floor`: FELL); at the deadline ``|q1| < 1 deg``, ``|q3| < 1 deg`` and
``|dq1|, |dq2|, |dq3| < 1 deg/s``; the state stayed finite; no fault; and the
current limits were never exceeded, meaning the controller's command never had to
be clipped at ``i_max_arm_a`` / ``i_max_wheel_a`` (the plant's drives have the
same limits, so "clipped" and "plant saturation active" are the same event).
:func:`evaluate_trajectory` applies the same rules to recorded trajectories; the
first failing rule, in :class:`Outcome` order, is the run's outcome.

A success rate comes with a 95 % Wilson (or Clopper-Pearson) interval
(:func:`confidence_interval`, scipy.stats.binomtest).

Used by the Monte Carlo study (:mod:`wheelarm_tools.robustness`), the region of
attraction (:mod:`wheelarm_tools.roa`) and the comparison with the baseline
(:mod:`wheelarm_tools.compare`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ParamError
from .floor import fell_index
from .supervisor import Mode

__all__ = [
    "Outcome",
    "SuccessCriterion",
    "confidence_interval",
    "evaluate",
    "evaluate_trajectory",
]

Array = NDArray[np.float64]


class Outcome(IntEnum):
    """How a run ended; the first failing rule in this order is reported.

    FELL was added after the others (its value is 6, its place in the order second):
    with the plant's floor, a fall ends on the floor, where |q1| = 90 deg never reaches
    the controller's q1_limit (100 deg) fault.
    """

    SUCCESS = 0
    NONFINITE = 1
    FELL = 6
    FAULT = 2
    OVERCURRENT = 3
    NOT_UPRIGHT = 4
    MOVING = 5


@dataclass(frozen=True, slots=True)
class SuccessCriterion:
    """When a transformation counts as a success (true plant state at the deadline).

    Attributes
    ----------
    q1_tol_rad, q3_tol_rad : float, rad
        |q1| and |q3| must be below these (upright).
    rate_tol_rad_s : float, rad/s
        |dq1|, |dq2|, |dq3| must be below this (at rest).
    allow_clipping : bool
        If False (the study's rule), a run whose command was clipped at a current
        limit at any tick fails (OVERCURRENT).
    """

    q1_tol_rad: float = math.radians(1.0)
    q3_tol_rad: float = math.radians(1.0)
    rate_tol_rad_s: float = math.radians(1.0)
    allow_clipping: bool = False

    def score(self, final_x: Array) -> Array:
        """Largest final error relative to its tolerance (< 1 = within), (N,); inf if NaN."""
        x = np.asarray(final_x, dtype=np.float64)
        rel = np.stack(
            [
                np.abs(x[..., 0]) / self.q1_tol_rad,
                np.abs(x[..., 2]) / self.q3_tol_rad,
                np.abs(x[..., 3]) / self.rate_tol_rad_s,
                np.abs(x[..., 4]) / self.rate_tol_rad_s,
                np.abs(x[..., 5]) / self.rate_tol_rad_s,
            ],
            axis=-1,
        )
        return np.where(np.all(np.isfinite(x), axis=-1), np.max(rel, axis=-1), np.inf)


def evaluate(
    final_x: ArrayLike,
    clipped_ticks: ArrayLike,
    faulted: ArrayLike,
    crit: SuccessCriterion,
    nonfinite: ArrayLike | None = None,
    fell: ArrayLike | None = None,
) -> NDArray[np.int8]:
    """The outcome of each run from its final state and its history flags.

    Parameters
    ----------
    final_x : array_like (N, 6)
        True state at the deadline [rad, rad/s] (may hold NaN).
    clipped_ticks : array_like (N,), int
        Number of ticks at which the command was clipped at a current limit.
    faulted : array_like (N,), bool
        The controller ended in FAULT.
    crit : SuccessCriterion
    nonfinite : array_like (N,), bool, optional
        The state was non-finite at some time (default: only final_x is tested).
    fell : array_like (N,), bool, optional
        The body fell back to the floor after lift-off (default: none fell).

    Returns
    -------
    outcome : ndarray (N,), int8
        :class:`Outcome` values.
    """
    x = np.asarray(final_x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 6:
        raise ParamError(f"final_x: expected (N, 6), got {x.shape}")
    n = x.shape[0]
    bad = ~np.all(np.isfinite(x), axis=-1)
    if nonfinite is not None:
        bad |= np.asarray(nonfinite, dtype=bool).reshape(n)
    xs = np.where(bad[:, None], 0.0, x)
    upright = (np.abs(xs[:, 0]) < crit.q1_tol_rad) & (np.abs(xs[:, 2]) < crit.q3_tol_rad)
    at_rest = np.all(np.abs(xs[:, 3:]) < crit.rate_tol_rad_s, axis=-1)
    over = np.asarray(clipped_ticks).reshape(n) > 0
    if crit.allow_clipping:
        over = np.zeros(n, dtype=bool)
    out = np.full(n, Outcome.SUCCESS, dtype=np.int8)
    # assign in reverse precedence so that the first failing rule wins
    out[~at_rest] = Outcome.MOVING
    out[~upright] = Outcome.NOT_UPRIGHT
    out[over] = Outcome.OVERCURRENT
    out[np.asarray(faulted, dtype=bool).reshape(n)] = Outcome.FAULT
    if fell is not None:
        out[np.asarray(fell, dtype=bool).reshape(n)] = Outcome.FELL
    out[bad] = Outcome.NONFINITE
    return out


def evaluate_trajectory(
    q: ArrayLike,
    dq: ArrayLike,
    saturated: ArrayLike,
    crit: SuccessCriterion,
    mode: ArrayLike | None = None,
) -> NDArray[np.int8]:
    """The outcome of recorded trajectories (e.g. a :class:`wheelarm_sim.closed_loop.SimResult`).

    Parameters
    ----------
    q, dq : array_like (N, T, 3)
        True angles [rad] and rates [rad/s]; the last sample is the deadline.
    saturated : array_like (N, T), bool
        The command was clipped at a current limit at that sample.
    crit : SuccessCriterion
    mode : array_like (N, T), int, optional
        Controller mode; FAULT (3) at the last sample is a fault.

    A run whose body came back to the floor after lift-off (q1, :mod:`wheelarm_control.floor`)
    fell.

    Returns
    -------
    outcome : ndarray (N,), int8
    """
    qa = np.asarray(q, dtype=np.float64)
    dqa = np.asarray(dq, dtype=np.float64)
    if qa.ndim != 3 or qa.shape[-1] != 3 or dqa.shape != qa.shape:
        raise ParamError(f"q, dq: expected (N, T, 3) each, got {qa.shape} and {dqa.shape}")
    x = np.concatenate([qa, dqa], axis=-1)
    nonfinite = ~np.all(np.isfinite(x), axis=(1, 2))
    clipped = np.count_nonzero(np.asarray(saturated, dtype=bool), axis=1)
    faulted = (
        np.zeros(qa.shape[0], dtype=bool)
        if mode is None
        else np.asarray(mode)[:, -1] == int(Mode.FAULT)
    )
    fell = np.array([fell_index(run[:, 0]) is not None for run in qa], dtype=bool)
    return evaluate(x[:, -1], clipped, faulted, crit, nonfinite, fell)


def confidence_interval(
    k: int, n: int, level: float = 0.95, method: str = "wilson"
) -> tuple[float, float]:
    """Confidence interval of a success probability from k successes in n runs.

    Parameters
    ----------
    k, n : int
        0 <= k <= n, n >= 1.
    level : float
        Confidence level in (0, 1).
    method : {"wilson", "exact"}
        Wilson score interval, or Clopper-Pearson ("exact").

    Returns
    -------
    (low, high) : tuple of float
    """
    if not (isinstance(n, int | np.integer) and n >= 1 and 0 <= k <= n):
        raise ParamError(f"k, n = {k!r}, {n!r}: need integers 0 <= k <= n, n >= 1")
    if method not in ("wilson", "exact"):
        raise ParamError(f"method = {method!r}: must be 'wilson' or 'exact'")
    import scipy.stats  # here: 1.5 CPU-s to import, and only a study's summary needs it

    ci = scipy.stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method=method)
    return float(ci.low), float(ci.high)
