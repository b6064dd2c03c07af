"""State estimate from the sensors, as on the real robot (Section VI).

q1 comes from the orientation IMU and dq1 from the rate gyro; q2 and q3 are encoder
angles, and dq2, dq3 are their difference quotients, optionally passed through a
first-order low-pass filter with time constant tau_s.

The wheel encoder reads the wheel relative to the body, q2 - q1, and q2 adds the IMU's
q1, so with ``dq2_source="angle"`` (the paper's, the default) the IMU noise reaches the
difference quotient of q2 (0.1 deg over 10 ms is 10 deg/s). ``dq2_source="gyro"``
differences the encoder reading alone and adds the gyro's dq1 instead:
dq2 = d(q2 - q1)/dt + dq1. ``q1_tau_s > 0`` takes q1 (and so q2) from a complementary
filter of the IMU angle and the gyro rate, which keeps most of the IMU noise out of q1.

Non-finite inputs are passed through (the supervisor turns a non-finite estimate into
a fault); start again from :func:`initial_estimator_state` after a reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ParamError

__all__ = [
    "DQ2_SOURCES",
    "BatchEstimator",
    "EstimatorState",
    "estimate",
    "initial_estimator_state",
]

#: The dq2 estimates :func:`estimate` knows (the ``dq2_source`` parameter).
DQ2_SOURCES = ("angle", "gyro")


@dataclass(frozen=True, slots=True)
class EstimatorState:
    """What the estimator carries between samples.

    Attributes
    ----------
    t_s : float, s
        Time of the last sample; NaN before the first.
    q2_rad, q3_rad : float, rad
        Encoder angles of the last sample.
    dq2_rad_s, dq3_rad_s : float, rad/s
        Last (filtered) velocity estimates.
    wheel_rad : float, rad
        The wheel encoder reading q2 - q1 of the last sample (``dq2_source="gyro"``).
    dwheel_rad_s : float, rad/s
        Its last (filtered) difference quotient (``dq2_source="gyro"``).
    q1_rad : float, rad
        The last q1 estimate (the complementary filter's state, ``q1_tau_s > 0``).
    """

    t_s: float = math.nan
    q2_rad: float = math.nan
    q3_rad: float = math.nan
    dq2_rad_s: float = 0.0
    dq3_rad_s: float = 0.0
    wheel_rad: float = math.nan
    dwheel_rad_s: float = 0.0
    q1_rad: float = math.nan


def initial_estimator_state() -> EstimatorState:
    """The state before the first sample (velocities start at 0).

    Returns
    -------
    EstimatorState
    """
    return EstimatorState()


def estimate(
    prev: EstimatorState,
    q1: float,
    dq1: float,
    q2: float,
    q3: float,
    t_s: float,
    tau_s: float,
    dq2_source: str = "angle",
    q1_tau_s: float = 0.0,
) -> tuple[tuple[float, float, float, float, float, float], EstimatorState]:
    """Build x = [q1, q2, q3, dq1, dq2, dq3] from one set of sensor values.

    dq2 and dq3 are the difference quotients ``(q(t) - q(t_prev)) / (t - t_prev)``,
    then, if ``tau_s > 0``, filtered by ``v += dt / (tau_s + dt) (raw - v)`` (backward
    Euler of a first-order low-pass). The first sample gives zero velocities; a
    sample with ``t_s <= t_prev`` keeps the previous velocities and state.

    Parameters
    ----------
    prev : EstimatorState
        From :func:`initial_estimator_state` or the previous call.
    q1 : float, rad
        Body pitch (IMU orientation).
    dq1 : float, rad/s
        Body pitch rate (rate gyro).
    q2, q3 : float, rad
        Wheel and arm encoder angles (not wrapped).
    t_s : float, s
        Sample time.
    tau_s : float, s
        Filter time constant, >= 0; 0 means no filter.
    dq2_source : {"angle", "gyro"}
        dq2 from the difference quotient of q2, or of the wheel encoder reading
        q2 - q1 (filtered) plus dq1.
    q1_tau_s : float, s
        > 0: q1 from a complementary filter, ``q1 = b (q1_prev + dt dq1) + (1 - b) q1_imu``
        with ``b = q1_tau_s / (q1_tau_s + dt)`` (the gyro above 1/q1_tau_s, the IMU
        below), and q2 = wheel encoder + that q1; 0 = the IMU's q1 (the paper's).

    Returns
    -------
    x : tuple of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    state : EstimatorState
        For the next call.
    """
    if dq2_source != "angle" or q1_tau_s > 0.0:
        sample = (q1, dq1, q2, q3, t_s)
        return _estimate_ext(prev, sample, tau_s, dq2_source == "gyro", q1_tau_s)
    t_prev = prev.t_s
    # every field is kept (the wheel reading, its rate, q1), so that a run-time change
    # of dq2_source or q1_tau_s goes on from this state instead of from NaN
    if math.isnan(t_prev):
        new = EstimatorState(t_s, q2, q3, 0.0, 0.0, q2 - q1, -dq1, q1)
    elif not t_s > t_prev:
        return (q1, q2, q3, dq1, prev.dq2_rad_s, prev.dq3_rad_s), prev
    else:
        dt = t_s - t_prev
        v2 = (q2 - prev.q2_rad) / dt
        v3 = (q3 - prev.q3_rad) / dt
        if tau_s > 0.0:
            a = dt / (tau_s + dt)
            v2 = prev.dq2_rad_s + a * (v2 - prev.dq2_rad_s)
            v3 = prev.dq3_rad_s + a * (v3 - prev.dq3_rad_s)
        new = EstimatorState(t_s, q2, q3, v2, v3, q2 - q1, v2 - dq1, q1)
    return (q1, q2, q3, dq1, new.dq2_rad_s, new.dq3_rad_s), new


def _estimate_ext(
    prev: EstimatorState,
    sample: tuple[float, float, float, float, float],
    tau_s: float,
    gyro_dq2: bool,
    q1_tau_s: float,
) -> tuple[tuple[float, float, float, float, float, float], EstimatorState]:
    """:func:`estimate` with the options beyond the paper (the gyro dq2, the q1 filter).

    ``sample`` is (q1, dq1, q2, q3, t_s), as :func:`estimate` takes them.
    """
    q1, dq1, q2, q3, t_s = sample
    t_prev = prev.t_s
    wheel = q2 - q1  # what the wheel encoder read
    if math.isnan(t_prev):
        dq2_0 = dq1 if gyro_dq2 else 0.0
        new = EstimatorState(t_s, q2, q3, dq2_0, 0.0, wheel, dq2_0 - dq1, q1)
        return (q1, q2, q3, dq1, new.dq2_rad_s, 0.0), new
    if not t_s > t_prev:  # no new joint sample: nothing advances
        q1e = prev.q1_rad if q1_tau_s > 0.0 else q1
        dq2 = prev.dwheel_rad_s + dq1 if gyro_dq2 else prev.dq2_rad_s
        q2e = wheel + q1e if q1_tau_s > 0.0 else q2
        return (q1e, q2e, q3, dq1, dq2, prev.dq3_rad_s), prev
    dt = t_s - t_prev
    q1e = q1
    if q1_tau_s > 0.0:  # complementary filter: the gyro's rate, the IMU's angle below 1/tau
        b = q1_tau_s / (q1_tau_s + dt)
        q1e = b * (prev.q1_rad + dt * dq1) + (1.0 - b) * q1
    q2e = wheel + q1e if q1_tau_s > 0.0 else q2
    v3 = (q3 - prev.q3_rad) / dt
    vw = (wheel - prev.wheel_rad) / dt if gyro_dq2 else (q2e - prev.q2_rad) / dt
    v_prev = prev.dwheel_rad_s if gyro_dq2 else prev.dq2_rad_s
    if tau_s > 0.0:
        a = dt / (tau_s + dt)
        vw = v_prev + a * (vw - v_prev)
        v3 = prev.dq3_rad_s + a * (v3 - prev.dq3_rad_s)
    dq2 = vw + dq1 if gyro_dq2 else vw
    new = EstimatorState(t_s, q2e, q3, dq2, v3, wheel, vw if gyro_dq2 else vw - dq1, q1e)
    return (q1e, q2e, q3, dq1, dq2, v3), new


class BatchEstimator:
    """:func:`estimate` for N runs at once (the batched closed loop's controllers).

    The same rule on arrays: x = [q1, q2, q3, dq1, dq2, dq3] from the held samples,
    dq2, dq3 the difference quotients over the joint samples' times, filtered with
    ``tau_s``; ``dq2_source`` and ``q1_tau_s`` as :func:`estimate` takes them. A test
    checks it against :func:`estimate` run by run.

    Parameters
    ----------
    n : int
        Runs.
    tau_s : float, s
    dq2_source : {"angle", "gyro"}
    q1_tau_s : float, s

    Raises
    ------
    ParamError
        ``dq2_source`` not one of :data:`DQ2_SOURCES`.
    """

    def __init__(self, n: int, tau_s: float, dq2_source: str = "angle", q1_tau_s: float = 0.0):
        if dq2_source not in DQ2_SOURCES:
            raise ParamError(f"dq2_source = {dq2_source!r}: must be one of {DQ2_SOURCES}")
        self.tau_s = tau_s
        self.gyro_dq2 = dq2_source == "gyro"
        self.q1_tau_s = q1_tau_s
        self.q1f = np.full(n, math.nan)  # the complementary filter's q1 (q1_tau_s > 0)
        self.last_q23 = np.zeros((n, 2))  # q2, q3 of the last joint sample taken
        self.vel = np.zeros((n, 2))
        self.t_joint = np.full(n, math.nan)

    def estimate(
        self,
        q1: NDArray[np.float64],
        dq1: NDArray[np.float64],
        wheel: NDArray[np.float64],
        arm: NDArray[np.float64],
        new: NDArray[np.bool_],
        t_sample: float,
    ) -> NDArray[np.float64]:
        """The estimate x (N, 6) from the newest samples of each run.

        Parameters
        ----------
        q1, dq1 : (N,), rad, rad/s
            The IMU's pitch and the gyro's rate.
        wheel, arm : (N,), rad
            The wheel encoder reading (q2 - q1) and the arm angle q3.
        new : (N,) bool
            The joint sample is new this tick (else the last one is held).
        t_sample : float, s
            The stamp of a new joint sample.
        """
        q2_raw = wheel + q1  # the model's q2 from the IMU's q1
        first = new & np.isnan(self.t_joint)
        upd = new & ~first
        dt = t_sample - self.t_joint[upd]
        q1e, q2 = q1, q2_raw
        if self.q1_tau_s > 0.0:  # the complementary filter, row by row
            f = self.q1f
            f[first] = q1[first]
            b = self.q1_tau_s / (self.q1_tau_s + dt)
            f[upd] = b * (f[upd] + dt * dq1[upd]) + (1.0 - b) * q1[upd]
            q1e = f.copy()
            q2 = (q2_raw - q1) + q1e
        # what is differenced: q2 (the paper's) or the wheel encoder reading q2 - q1
        q23 = np.stack([q2_raw - q1 if self.gyro_dq2 else q2, arm], axis=-1)
        if np.any(upd):
            raw = (q23[upd] - self.last_q23[upd]) / dt[:, None]
            if self.tau_s > 0.0:
                a = (dt / (self.tau_s + dt))[:, None]
                raw = self.vel[upd] + a * (raw - self.vel[upd])
            self.vel[upd] = raw
        self.last_q23[new] = q23[new]
        self.t_joint[new] = t_sample
        dq2 = self.vel[:, 0] + dq1 if self.gyro_dq2 else self.vel[:, 0]
        return np.stack([q1e, q2, arm, dq1, dq2, self.vel[:, 1]], -1)
