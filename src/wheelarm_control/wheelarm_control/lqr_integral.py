# ruff: noqa: N803, N806 (the paper's symbols: A, B, Q, R, K)
"""Integral action on the arm angle in the LQR phase: a constant body torque without the arm's lean.

A constant pitch torque tau on the body (a slope, an offset load) has, at rest, to be held
by gravity: the model's static rows give beta1 g sin q1 + 4 beta2 g sin(q1 + q3) = -tau
(with the wheel current 0, the arm's holding current from the q3 row). The plain LQR
u = -Klq (x - xr) settles where its own gains put q1 and q3 on that line (the shipped
robust design: q1 = 1.03 deg, q3 = -3.70 deg at 1 N m, outside the study's 1 deg). With
the integral z = int q3 dt in the LQR's state (the augmented design
x_a = [x, z], A_a = [[A, 0], [e3^T, 0]], B_a = [[B], [0]], Q_a = diag(Q, q_i)), the
equilibrium needs q3 = 0: the arm comes back in line and the body takes the least lean the
torque demands with it, |q1| = asin(|tau| / ((beta1 + 4 beta2) g)) (0.83 deg per N m on the
reference robot). A lean is physically unavoidable at rest: no controller holds q1 = q3 = 0
against a constant tau without the wheels accelerating.

``lqr_q3_integral_weight = 0`` (the default) is the plain LQR, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .lqr import linearize, lqr, lqr_gain
from .model import model_constants
from .params import RobotParams

__all__ = ["lean_per_torque_rad", "lqr_integral_gain"]

Array = NDArray[np.float64]


def lqr_integral_gain(
    robot: RobotParams, Q: ArrayLike, R: ArrayLike, q_i: float
) -> tuple[Array, Array]:
    """K_x (2, 6) and K_z (2,) of u = -K_x (x - xr) - K_z z, z' = q3 (q_i = 0: K_z = 0).

    Raises
    ------
    numpy.linalg.LinAlgError, ValueError
        As :func:`wheelarm_control.lqr.lqr` when the Riccati equation has no solution.
    """
    if q_i == 0.0:
        return lqr_gain(robot, Q, R), np.zeros(2)
    A, B = linearize(robot)
    Aa = np.zeros((7, 7))
    Aa[:6, :6] = A
    Aa[6, 2] = 1.0
    Ba = np.zeros((7, 2))
    Ba[:6] = B
    Qa = np.zeros((7, 7))
    Qa[:6, :6] = np.asarray(Q, dtype=np.float64)
    Qa[6, 6] = q_i
    K = lqr(Aa, Ba, Qa, R).K
    return K[:, :6].copy(), K[:, 6].copy()


def lean_per_torque_rad(robot: RobotParams, tau_nm: float) -> float:
    """The body's lean at rest with the arm in line (q3 = 0) under a body torque tau [rad]."""
    k = model_constants(robot)
    return -math.asin(tau_nm / ((k.beta1 + 4.0 * k.beta2) * k.g))
