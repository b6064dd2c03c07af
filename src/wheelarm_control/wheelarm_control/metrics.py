"""Metrics of one transformation, pure functions of time series arrays.

Every function takes plain arrays (time ``t (T,)`` s, ``q (T, 3)`` rad, ``dq (T, 3)``
rad/s, ``u (T, 2)`` A, ``mode (T,)`` the supervisor's ``Mode`` values) and returns
numbers, so the same code serves a simulation (``wheelarm simulate``) and a recorded
bag (a report tool). Nothing here knows where the arrays came from.

The paper (Section VI) reports the largest wheel angle during the transformation,
246 deg = 0.86 m with r = 0.2 m, and the switch to LQR at t = 4.9 s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ShapeError

__all__ = [
    "MODE_LQR",
    "TransformationMetrics",
    "final_state",
    "max_wheel_angle",
    "peak_currents",
    "settling_time",
    "switch_time",
    "transformation_metrics",
]

Array = NDArray[np.float64]

#: Value of ``Mode.LQR`` in wheelarm_control.supervisor and wheelarm_msgs.
MODE_LQR = 2

_HALF_DEG = math.radians(0.5)


class TransformationMetrics(NamedTuple):
    """The metrics of one transformation (SI units, radians).

    Attributes
    ----------
    max_wheel_angle_rad : float
        max |q2(t) - q2(t0)| [rad].
    max_travel_m : float
        r * max_wheel_angle_rad [m], the largest distance the rear wheels rolled away.
    peak_arm_current_a, peak_wheel_current_a : float
        max |u1|, max |u2| [A].
    switch_time_s : float
        Time of the first sample in LQR mode, relative to t0 [s]; nan if none.
    settle_time_s : float
        Time (relative to t0) after which |q1|, |q3| <= angle_tol_rad and
        |dq2| <= rate_tol_rad_s for good [s]; nan if the last sample is outside.
    final_q1_rad, final_q3_rad : float
        q1 and q3 at the last sample [rad].
    final_dq2_rad_s : float
        dq2 at the last sample [rad/s].
    """

    max_wheel_angle_rad: float
    max_travel_m: float
    peak_arm_current_a: float
    peak_wheel_current_a: float
    switch_time_s: float
    settle_time_s: float
    final_q1_rad: float
    final_q3_rad: float
    final_dq2_rad_s: float

    def to_json(self) -> dict[str, float | None]:
        """Return the JSON form of ``wheelarm simulate --json`` (degrees; nan -> None)."""

        def num(v: float) -> float | None:
            return None if math.isnan(v) else float(v)

        return {
            "max_wheel_angle_deg": math.degrees(self.max_wheel_angle_rad),
            "max_travel_m": self.max_travel_m,
            "peak_arm_current_a": self.peak_arm_current_a,
            "peak_wheel_current_a": self.peak_wheel_current_a,
            "switch_time_s": num(self.switch_time_s),
            "final_q1_deg": math.degrees(self.final_q1_rad),
            "final_q3_deg": math.degrees(self.final_q3_rad),
            "final_dq2_deg_s": math.degrees(self.final_dq2_rad_s),
        }


def _series(name: str, value: ArrayLike, last: int | None) -> Array:
    """Return a finite float array (T,) or (T, last), naming the argument on a bad shape."""
    a = np.asarray(value, dtype=np.float64)
    want = (1,) if last is None else (2,)
    if a.ndim != want[0] or a.shape[0] == 0 or (last is not None and a.shape[1] != last):
        shape = "(T,)" if last is None else f"(T, {last})"
        raise ShapeError(f"{name}: expected {shape} with T >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"{name}: not finite")
    return a


def _same_length(t: Array, **others: Array) -> None:
    """Raise ShapeError unless every array has len(t) samples."""
    for name, a in others.items():
        if a.shape[0] != t.shape[0]:
            raise ShapeError(f"{name}: expected {t.shape[0]} samples (as t), got {a.shape[0]}")


def max_wheel_angle(q2: ArrayLike) -> float:
    """Largest wheel rotation from the start, max |q2(t) - q2(t0)|.

    Parameters
    ----------
    q2 : array_like (T,), rad

    Returns
    -------
    float, rad
    """
    a = _series("q2", q2, None)
    return float(np.max(np.abs(a - a[0])))


def peak_currents(u: ArrayLike) -> tuple[float, float]:
    """Peak arm and wheel currents, max |u1| and max |u2|.

    Parameters
    ----------
    u : array_like (T, 2), A

    Returns
    -------
    (arm, wheel) : tuple of float, A
    """
    a = _series("u", u, 2)
    peak = np.max(np.abs(a), axis=0)
    return float(peak[0]), float(peak[1])


def switch_time(t: ArrayLike, mode: ArrayLike, target: int = MODE_LQR) -> float:
    """Time of the first sample whose mode equals `target` (LQR), relative to t[0].

    Parameters
    ----------
    t : array_like (T,), s
    mode : array_like (T,), int
        Supervisor modes (IDLE=0, SMC=1, LQR=2, FAULT=3).
    target : int
        The mode to look for.

    Returns
    -------
    float, s
        nan if no sample is in `target`.
    """
    ts = _series("t", t, None)
    m = np.asarray(mode)
    _same_length(ts, mode=m)
    hits = np.flatnonzero(m == target)
    return float(ts[hits[0]] - ts[0]) if hits.size else math.nan


def settling_time(t: ArrayLike, y: ArrayLike, tol: float) -> float:
    """Time after which |y| <= tol at every later sample, relative to t[0].

    Parameters
    ----------
    t : array_like (T,), s
    y : array_like (T,) or (T, k)
        With k columns, every column must be inside the band.
    tol : float
        Half-width of the band, same unit as y, >= 0.

    Returns
    -------
    float, s
        The time of the first sample of the final run inside the band; 0 if y never
        leaves it, nan if the last sample is outside it.
    """
    ts = _series("t", t, None)
    ya = np.asarray(y, dtype=np.float64)
    if ya.ndim not in (1, 2) or ya.shape[0] != ts.shape[0]:
        raise ShapeError(f"y: expected ({ts.shape[0]},) or ({ts.shape[0]}, k), got {ya.shape}")
    if not tol >= 0.0:
        raise ShapeError(f"tol = {tol!r}: must be >= 0")
    inside = np.abs(ya) <= tol
    if ya.ndim == 2:
        inside = np.all(inside, axis=1)
    if not inside[-1]:
        return math.nan
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else outside[-1] + 1
    return float(ts[first] - ts[0])


def final_state(q: ArrayLike, dq: ArrayLike) -> tuple[float, float, float]:
    """q1, q3 and dq2 at the last sample.

    Parameters
    ----------
    q : array_like (T, 3), rad
    dq : array_like (T, 3), rad/s

    Returns
    -------
    (q1, q3, dq2) : tuple of float, rad and rad/s
    """
    qa = _series("q", q, 3)
    dqa = _series("dq", dq, 3)
    return float(qa[-1, 0]), float(qa[-1, 2]), float(dqa[-1, 1])


def transformation_metrics(
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    u: ArrayLike,
    mode: ArrayLike,
    *,
    r_m: float,
    angle_tol_rad: float = _HALF_DEG,
    rate_tol_rad_s: float = _HALF_DEG,
) -> TransformationMetrics:
    """All metrics of one transformation from its time series.

    Parameters
    ----------
    t : array_like (T,), s
    q : array_like (T, 3), rad
    dq : array_like (T, 3), rad/s
    u : array_like (T, 2), A
    mode : array_like (T,), int
    r_m : float
        Wheel radius [m], for the travel.
    angle_tol_rad, rate_tol_rad_s : float
        Bands of |q1|, |q3| [rad] and |dq2| [rad/s] for the settling time (0.5 deg,
        0.5 deg/s: the issue's "upright and at rest").

    Returns
    -------
    TransformationMetrics
    """
    ts = _series("t", t, None)
    qa = _series("q", q, 3)
    dqa = _series("dq", dq, 3)
    ua = _series("u", u, 2)
    _same_length(ts, q=qa, dq=dqa, u=ua, mode=np.asarray(mode))
    angle = max_wheel_angle(qa[:, 1])
    arm, wheel = peak_currents(ua)
    band = np.column_stack(
        [qa[:, 0] / angle_tol_rad, qa[:, 2] / angle_tol_rad, dqa[:, 1] / rate_tol_rad_s]
    )
    q1f, q3f, dq2f = final_state(qa, dqa)
    return TransformationMetrics(
        max_wheel_angle_rad=angle,
        max_travel_m=float(r_m) * angle,
        peak_arm_current_a=arm,
        peak_wheel_current_a=wheel,
        switch_time_s=switch_time(ts, mode),
        settle_time_s=settling_time(ts, band, 1.0),
        final_q1_rad=q1f,
        final_q3_rad=q3f,
        final_dq2_rad_s=dq2f,
    )
