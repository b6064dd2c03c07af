"""Metrics of one transformation, pure functions of time series arrays.

Every function takes plain arrays (time ``t (T,)`` s, ``q (T, 3)`` rad, ``dq (T, 3)``
rad/s, ``u (T, 2)`` A, ``mode (T,)`` the supervisor's ``Mode`` values) and returns
numbers, so the same code serves a simulation (``wheelarm simulate``) and a recorded
bag (a report tool). Nothing here knows where the arrays came from.

The paper (Section VI) reports the largest wheel angle during the transformation,
246 deg = 0.86 m with r = 0.2 m, and the switch to LQR at t = 4.9 s.

**Upright** has one definition, here, for every tool (``wheelarm simulate``, the main
job's report, the simulator node's summary): :data:`UPRIGHT`, |q1| and |q3| within
0.5 deg and |dq2| within 0.5 deg/s; a run is **upright at t** (:func:`settle_time`)
when it is inside that band from t to its end. (The Monte Carlo's *success*,
``wheelarm_control.outcome.SuccessCriterion``, is another, named rule: 1 deg, 1 deg/s on
every rate, at the deadline, never clipped.)

**The verdict** (:func:`verdict`, :class:`Verdict`) is the one line a run ends with:
``upright at t``, or ``fell`` / ``fault`` / ``over-current`` / ``not upright`` at t
with the reason, and the exit code of the tools (:data:`EXIT_CODES`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ShapeError
from .supervisor import Mode

__all__ = [
    "EXIT_CODES",
    "EXIT_CODES_HELP",
    "MODE_FAULT",
    "MODE_LQR",
    "UPRIGHT",
    "TransformationMetrics",
    "UprightBand",
    "Verdict",
    "final_state",
    "max_wheel_angle",
    "peak_currents",
    "settle_time",
    "settling_time",
    "switch_time",
    "transformation_metrics",
    "verdict",
    "verdict_of",
]

Array = NDArray[np.float64]

#: Values of ``Mode.LQR`` and ``Mode.FAULT`` (wheelarm_control.supervisor, wheelarm_msgs).
MODE_LQR = int(Mode.LQR)
MODE_FAULT = int(Mode.FAULT)

_HALF_DEG = math.radians(0.5)


class UprightBand(NamedTuple):
    """The band of "upright and at rest": |q1|, |q3| <= angle_tol_rad, |dq2| <= rate_tol_rad_s."""

    angle_tol_rad: float = _HALF_DEG
    rate_tol_rad_s: float = _HALF_DEG

    def describe(self) -> str:
        """The band in words (degrees), for the tools' lines."""
        return (
            f"q1, q3 within {math.degrees(self.angle_tol_rad):g} deg, "
            f"dq2 within {math.degrees(self.rate_tol_rad_s):g} deg/s"
        )

    def contains(self, q1_rad: float, q3_rad: float, dq2_rad_s: float) -> bool:
        """Whether one state is inside the band."""
        a = self.angle_tol_rad
        return abs(q1_rad) <= a and abs(q3_rad) <= a and abs(dq2_rad_s) <= self.rate_tol_rad_s


#: The one definition of upright (0.5 deg, 0.5 deg/s: the issue's "upright and at rest").
UPRIGHT = UprightBand()

#: The exit code of each verdict (``wheelarm simulate``, the main job); 1 and 2 are the
#: tools' error and usage codes.
EXIT_CODES = {"upright": 0, "fell": 3, "fault": 4, "over-current": 5, "not upright": 6}

#: The exit codes in words, for the tools' --help.
EXIT_CODES_HELP = (
    "exit codes: 0 the robot ended upright; 1 error; 2 usage; 3 it fell (the body back on "
    "the floor); 4 fault (the controller stopped); 5 over-current (not upright, the "
    "current limits clipped the command); 6 not upright at the end"
)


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
        Time (relative to t0) from which the run is upright for good
        (:func:`settle_time`, :data:`UPRIGHT`) [s]; nan if the last sample is outside.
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


def settle_time(t: ArrayLike, q: ArrayLike, dq: ArrayLike, band: UprightBand = UPRIGHT) -> float:
    """When the run is upright for good: inside ``band`` from then to its last sample.

    Parameters
    ----------
    t : array_like (T,), s
    q : array_like (T, 3), rad
    dq : array_like (T, 3), rad/s
    band : UprightBand

    Returns
    -------
    float, s
        Relative to t[0]; nan if the last sample is outside the band (not upright).
    """
    ts = _series("t", t, None)
    qa = np.asarray(q, dtype=np.float64)
    dqa = np.asarray(dq, dtype=np.float64)
    if qa.shape != (ts.shape[0], 3) or dqa.shape != qa.shape:
        raise ShapeError(f"q, dq: expected ({ts.shape[0]}, 3) each, got {qa.shape}, {dqa.shape}")
    scaled = np.column_stack(
        [
            qa[:, 0] / band.angle_tol_rad,
            qa[:, 2] / band.angle_tol_rad,
            dqa[:, 1] / band.rate_tol_rad_s,
        ]
    )
    return settling_time(ts, np.nan_to_num(scaled, nan=np.inf), 1.0)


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
    band: UprightBand = UPRIGHT,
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
    band : UprightBand
        The upright band of the settling time (:func:`settle_time`; default
        :data:`UPRIGHT`, the one every tool uses).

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
    q1f, q3f, dq2f = final_state(qa, dqa)
    return TransformationMetrics(
        max_wheel_angle_rad=angle,
        max_travel_m=float(r_m) * angle,
        peak_arm_current_a=arm,
        peak_wheel_current_a=wheel,
        switch_time_s=switch_time(ts, mode),
        settle_time_s=settle_time(ts, qa, dqa, band),
        final_q1_rad=q1f,
        final_q3_rad=q3f,
        final_dq2_rad_s=dq2f,
    )


# ------------------------------------------------------------------ the verdict


class Verdict(NamedTuple):
    """How a run ended, in one line (:func:`verdict`).

    Attributes
    ----------
    outcome : str
        ``"upright"``, ``"fell"``, ``"fault"``, ``"over-current"`` or ``"not upright"``
        (the keys of :data:`EXIT_CODES`).
    t_s : float, s
        When: upright from, the fall, the fault; the end of the run otherwise.
    reason : str
        Why, in words ('' for none).
    """

    outcome: str
    t_s: float
    reason: str = ""

    @property
    def exit_code(self) -> int:
        """The tools' exit code of this verdict (:data:`EXIT_CODES`)."""
        return EXIT_CODES[self.outcome]

    @property
    def upright(self) -> bool:
        return self.outcome == "upright"

    def line(self) -> str:
        """``verdict: <outcome> at <t> s[: <reason>]``, the last line a tool prints."""
        return f"verdict: {self.outcome} at {self.t_s:.2f} s" + (
            f": {self.reason}" if self.reason else ""
        )

    def to_json(self) -> dict[str, object]:
        return {
            "outcome": self.outcome,
            "t_s": self.t_s,
            "reason": self.reason,
            "exit_code": self.exit_code,
            "line": self.line(),
        }


def verdict(
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    *,
    fault_time_s: float = math.nan,
    fault_reason: str = "",
    clipped: int = 0,
    band: UprightBand = UPRIGHT,
) -> Verdict:
    """The verdict of a run from its true state and what the controller reported.

    The first of a fall (the body back on the floor after lift-off,
    :func:`wheelarm_control.floor.fell_index`) and a fault is the verdict, naming the
    other if it followed; else upright at :func:`settle_time`; else over-current if the
    command was clipped, else not upright, at the end.

    Parameters
    ----------
    t : array_like (T,), s
    q : array_like (T, 3), rad
    dq : array_like (T, 3), rad/s
        The plant's true state (the body's q1 against the floor); a non-finite sample is
        a fault (the plant diverged).
    fault_time_s : float, s
        When the controller faulted, relative to t[0]; nan if it never did.
    fault_reason : str
        The controller's reason for the fault.
    clipped : int
        Control periods whose command was clipped at a current limit.
    band : UprightBand

    Returns
    -------
    Verdict
    """
    from .floor import fell_index

    ts = _series("t", t, None)
    qa = np.asarray(q, dtype=np.float64)
    dqa = np.asarray(dq, dtype=np.float64)
    _same_length(ts, q=qa, dq=dqa)
    rel = ts - ts[0]
    bad = np.flatnonzero(~(np.all(np.isfinite(qa), axis=1) & np.all(np.isfinite(dqa), axis=1)))
    if bad.size and not fault_time_s <= rel[bad[0]]:
        fault_time_s = float(rel[bad[0]])
        fault_reason = "the plant's state became non-finite (it diverged)"
    k = fell_index(qa[:, 0])
    return verdict_of(
        fell_s=math.nan if k is None else float(rel[k]),
        fault_s=fault_time_s,
        fault_reason=fault_reason,
        settled_s=settle_time(ts, qa, dqa, band),
        end_s=float(rel[-1]),
        final=(float(qa[-1, 0]), float(qa[-1, 2]), float(dqa[-1, 1])),
        clipped=clipped,
        band=band,
    )


def verdict_of(
    *,
    fell_s: float,
    fault_s: float,
    fault_reason: str,
    settled_s: float,
    end_s: float,
    final: tuple[float, float, float],
    clipped: int = 0,
    band: UprightBand = UPRIGHT,
) -> Verdict:
    """The rules of :func:`verdict` on what a run found out (for a tool that streams).

    Parameters
    ----------
    fell_s, fault_s : float, s
        When the body fell back to the floor / the controller faulted; nan if never.
    fault_reason : str
    settled_s : float, s
        Upright from then to the end (:func:`settle_time`); nan if not upright at the end.
    end_s : float, s
        The run's length.
    final : (q1, q3, dq2), rad and rad/s
        The state at the end.
    clipped : int
        Control periods whose command was clipped at a current limit.
    band : UprightBand
    """
    on_floor = "the body is back on the floor (|q1| = 90 deg) after lift-off"
    fell = math.isfinite(fell_s)
    if fell and not fault_s < fell_s:
        after = f"; then FAULT at {fault_s:.2f} s: {fault_reason}" if math.isfinite(fault_s) else ""
        return Verdict("fell", fell_s, on_floor + after)
    if math.isfinite(fault_s):
        after = f"; then the body fell to the floor at {fell_s:.2f} s" if fell else ""
        return Verdict("fault", fault_s, (fault_reason or "the controller faulted") + after)
    if math.isfinite(settled_s):
        return Verdict(
            "upright", settled_s, f"{band.describe()} from then to the end ({end_s:.2f} s)"
        )
    q1f, q3f, dq2f = (math.degrees(v) for v in final)
    state = f"q1 {q1f:.2f} deg, q3 {q3f:.2f} deg, dq2 {dq2f:.2f} deg/s at the end"
    if clipped > 0:
        return Verdict(
            "over-current",
            end_s,
            f"not upright ({state}); the current limits clipped the command in {clipped} "
            "control periods",
        )
    return Verdict("not upright", end_s, f"{state}, outside the band ({band.describe()})")
