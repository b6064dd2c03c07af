"""State estimate from the sensors, as on the real robot (Section VI).

q1 comes from the orientation IMU and dq1 from the rate gyro; q2 and q3 are encoder
angles, and dq2, dq3 are their difference quotients, optionally passed through a
first-order low-pass filter with time constant tau_s.

Non-finite inputs are passed through (the supervisor turns a non-finite estimate into
a fault); start again from :func:`initial_estimator_state` after a reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["EstimatorState", "estimate", "initial_estimator_state"]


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
    """

    t_s: float = math.nan
    q2_rad: float = math.nan
    q3_rad: float = math.nan
    dq2_rad_s: float = 0.0
    dq3_rad_s: float = 0.0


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

    Returns
    -------
    x : tuple of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    state : EstimatorState
        For the next call.
    """
    t_prev = prev.t_s
    if math.isnan(t_prev):
        new = EstimatorState(t_s, q2, q3, 0.0, 0.0)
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
        new = EstimatorState(t_s, q2, q3, v2, v3)
    return (q1, q2, q3, dq1, new.dq2_rad_s, new.dq3_rad_s), new
