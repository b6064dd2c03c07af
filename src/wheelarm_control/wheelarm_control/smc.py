"""Sliding-mode transformation controller, Eq. (7)-(13).

Sliding variables (7), their dynamics ds/dt = A + B u (10), the control law (11)
``u = -B^-1 (A + K phi(s))`` with ``phi = sgn`` (``c = 0``) or ``tanh(c s)``, and the
determinant of B in closed form (13) with the Proposition 1 check.

A batched numpy path (``sliding_variables``, ``smc_terms``, ``smc_control``) and a
lean single-state path (``smc_lean``) compute the same law; the lean one is what the
100 Hz tick calls. These arguments mean the same wherever they appear below (the
functions' own docstrings add the others):

robot : RobotParams
    The controller's model of the robot.
ctrl : ControllerParams
    The design: lambda1, lambda2, lambda3 of Eq. (7), k1, k2 and c of Eq. (11).
x : array_like (..., 6)
    States of the batched path, [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ParamError
from .model import (
    _M,
    ModelConstants,
    _dzeta_dq3,
    _f_bar,
    _g_bar,
    _zeta,
    check_array,
    model_constants,
    whole_body,
)
from .model_lean import fg_lean
from .params import ControllerParams, RobotParams

__all__ = [
    "SlidingLean",
    "SmcCommand",
    "SmcGains",
    "SmcLean",
    "SmcTerms",
    "check_proposition1",
    "det_B_eq13",
    "proposition1_margin",
    "reaching_term",
    "sliding_lean",
    "sliding_variables",
    "smc_control",
    "smc_gains",
    "smc_lean",
    "smc_terms",
]

Array = NDArray[np.float64]


class SmcTerms(NamedTuple):
    """The terms of ds/dt = A + B u, Eq. (10), for a batch of states.

    Attributes
    ----------
    s : ndarray (..., 2), rad/s
        [s1, s2] of Eq. (7).
    A : ndarray (..., 2), rad/s^2
    B : ndarray (..., 2, 2), rad/(s^2 A)
    det_B : ndarray (...,), rad^2/(s^4 A^2)
        det B by the closed form (13).
    """

    s: Array
    A: Array
    B: Array
    det_B: Array


class SmcCommand(NamedTuple):
    """The output of :func:`smc_control`.

    Attributes
    ----------
    u : ndarray (..., 2), A
        Arm and wheel currents of Eq. (11); 0 where ``valid`` is False.
    terms : SmcTerms
    valid : ndarray (...,) of bool
        False where |det B| < det_B_min: no command there (B near singular).
    """

    u: Array
    terms: SmcTerms
    valid: NDArray[np.bool_]


class SmcGains(NamedTuple):
    """The SMC design parameters of a ControllerParams as floats, for the lean path.

    Attributes
    ----------
    lambda1 : float, 1/s
    lambda2 : float
    lambda3 : float, 1/s
        The sliding surfaces' weights of Eq. (7).
    k1, k2 : float, rad/s^2
        The reaching gains K of Eq. (11).
    c : float, s/rad
        The slope of tanh(c s) in place of sgn(s) in Eq. (11); 0 = sgn.
    """

    lambda1: float
    lambda2: float
    lambda3: float
    k1: float
    k2: float
    c: float


class SmcLean(NamedTuple):
    """The output of :func:`smc_lean` for one state (all floats).

    Attributes
    ----------
    u1, u2 : float, A
        Currents of Eq. (11); 0.0 when ``reason`` is not empty.
    s1, s2 : float, rad/s
    theta_g : float, rad
    dtheta_g : float, rad/s
    det_B : float, rad^2/(s^4 A^2)
    reason : str
        Empty, or why no command was given (B near singular).
    """

    u1: float
    u2: float
    s1: float
    s2: float
    theta_g: float
    dtheta_g: float
    det_B: float
    reason: str


def smc_gains(ctrl: ControllerParams) -> SmcGains:
    """The SMC design parameters of ``ctrl`` as floats, for :func:`smc_lean`."""
    return SmcGains(ctrl.lambda1, ctrl.lambda2, ctrl.lambda3, ctrl.k1, ctrl.k2, ctrl.c)


def proposition1_margin(robot: RobotParams, lambda2: float) -> float:
    """Margin of Proposition 1's inertia condition, 2 lambda2 M22 - M11 - M13.

    Parameters
    ----------
    robot : RobotParams
    lambda2 : float
        Sliding surface weight of Eq. (7) (Proposition 1 also needs lambda2 >= 2).

    Returns
    -------
    margin : float, kg m^2
        > 0 when the condition holds.
    """
    k = model_constants(robot)
    return 2.0 * lambda2 * k.M22 - k.M11 - k.M13


def check_proposition1(robot: RobotParams, ctrl: ControllerParams) -> float:
    """Check Proposition 1 (B nonsingular) and return its margin.

    Returns
    -------
    margin : float, kg m^2
        2 lambda2 M22 - M11 - M13.

    Raises
    ------
    ParamError
        If lambda2 < 2 or the margin is not positive, naming lambda2 and both values.
    """
    if ctrl.lambda2 < 2.0:
        raise ParamError(f"controller.lambda2 = {ctrl.lambda2!r}: must be >= 2 (Proposition 1)")
    margin = proposition1_margin(robot, ctrl.lambda2)
    if not margin > 0.0:
        raise ParamError(
            f"controller.lambda2 = {ctrl.lambda2!r}: 2 lambda2 M22 - M11 - M13 = {margin:.6g} "
            "must be > 0 with this robot (Proposition 1)"
        )
    return margin


def reaching_term(ctrl: ControllerParams, s: ArrayLike) -> Array:
    """K phi(s) of Eq. (11): K sgn(s) if c = 0, else K tanh(c s).

    Parameters
    ----------
    ctrl : ControllerParams
        Supplies k1, k2 [rad/s^2] and c [s/rad].
    s : array_like (..., 2), rad/s

    Returns
    -------
    ndarray (..., 2), rad/s^2
    """
    s = check_array("s", s, 2)
    K = np.array([ctrl.k1, ctrl.k2])
    phi = np.sign(s) if ctrl.c == 0.0 else np.tanh(ctrl.c * s)
    return K * phi


def _split_x(x: Array) -> tuple[Array, Array]:
    """q, dq views of x (..., 6)."""
    return x[..., :3], x[..., 3:]


def _sliding(k: ModelConstants, ctrl: ControllerParams, x: Array) -> Array:
    """s (..., 2) of Eq. (7), unchecked."""
    q, dq = _split_x(x)
    th, dth = whole_body(k, q[..., 0], q[..., 2], dq[..., 0], dq[..., 2])
    s = np.empty((*x.shape[:-1], 2))
    s[..., 0] = ctrl.lambda1 * th + ctrl.lambda2 * dth + dq[..., 1]
    s[..., 1] = ctrl.lambda3 * q[..., 2] + dq[..., 2]
    return s


def sliding_variables(robot: RobotParams, ctrl: ControllerParams, x: ArrayLike) -> Array:
    """Sliding variables s = [s1, s2], Eq. (7).

    Returns
    -------
    s : ndarray (..., 2), rad/s
        s1 = lambda1 theta_g + lambda2 dtheta_g + dq2, s2 = lambda3 q3 + dq3.
    """
    return _sliding(model_constants(robot), ctrl, check_array("x", x, 6))


def _det_B_eq13(k: ModelConstants, lambda2: float, q: Array) -> Array:
    """det B by (13), unchecked."""
    Mq = _M(k, q)
    M12 = Mq[..., 0, 1]
    M23 = Mq[..., 1, 2]
    num = 2.0 * lambda2 * k.M22 - k.M11 - k.M13 + lambda2 * M23 + (lambda2 - 2.0) * M12
    return k.E1 * k.E2 * num / np.linalg.det(Mq)


def det_B_eq13(robot: RobotParams, lambda2: float, q: ArrayLike) -> Array:
    """Determinant of B in closed form, Eq. (13).

    Parameters
    ----------
    robot : RobotParams
    lambda2 : float
    q : array_like (..., 3), rad

    Returns
    -------
    det_B : ndarray (...,), rad^2/(s^4 A^2)
        E1 E2 (2 lambda2 M22 - M11 - M13 + lambda2 M23 + (lambda2 - 2) M12) / det M.
    """
    return _det_B_eq13(model_constants(robot), lambda2, check_array("q", q, 3))


def _terms(k: ModelConstants, ctrl: ControllerParams, x: Array) -> SmcTerms:
    """SmcTerms unchecked."""
    q, dq = _split_x(x)
    fb = _f_bar(k, q, dq)
    gb = _g_bar(k, q)
    q3 = q[..., 2]
    dq3 = dq[..., 2]
    z = _zeta(k, q3)
    dth = dq[..., 0] + z * dq3
    l1, l2 = ctrl.lambda1, ctrl.lambda2
    A = np.empty((*x.shape[:-1], 2))
    A[..., 0] = l1 * dth + l2 * (fb[..., 0] + _dzeta_dq3(k, q3) * dq3**2 + z * fb[..., 2])
    A[..., 0] += fb[..., 1]
    A[..., 1] = ctrl.lambda3 * dq3 + fb[..., 2]
    B = np.empty((*x.shape[:-1], 2, 2))
    B[..., 0, :] = l2 * (gb[..., 0, :] + z[..., None] * gb[..., 2, :]) + gb[..., 1, :]
    B[..., 1, :] = gb[..., 2, :]
    return SmcTerms(_sliding(k, ctrl, x), A, B, _det_B_eq13(k, l2, q))


def smc_terms(robot: RobotParams, ctrl: ControllerParams, x: ArrayLike) -> SmcTerms:
    """s, A, B and det B of Eq. (7), (10) and (13).

    Returns
    -------
    SmcTerms
        ``ds/dt = A + B u`` holds along the dynamics (2) for every input u.
    """
    return _terms(model_constants(robot), ctrl, check_array("x", x, 6))


def smc_control(
    robot: RobotParams, ctrl: ControllerParams, x: ArrayLike, det_B_min: float = 0.0
) -> SmcCommand:
    """The sliding-mode control law, Eq. (11): u = -B^-1 (A + K phi(s)).

    With it, ds/dt = -K phi(s), Eq. (12), where phi = sgn if c = 0, else tanh(c s).

    Parameters
    ----------
    det_B_min : float, rad^2/(s^4 A^2)
        Where |det B| < det_B_min (or det B = 0) no command is given (u = 0, valid False).

    Returns
    -------
    SmcCommand
    """
    k = model_constants(robot)
    terms = _terms(k, ctrl, check_array("x", x, 6))
    B = terms.B
    det = B[..., 0, 0] * B[..., 1, 1] - B[..., 0, 1] * B[..., 1, 0]
    valid = np.abs(det) > det_B_min
    rhs = terms.A + reaching_term(ctrl, terms.s)
    safe = np.where(valid, det, 1.0)
    u = np.empty_like(rhs)
    u[..., 0] = -(B[..., 1, 1] * rhs[..., 0] - B[..., 0, 1] * rhs[..., 1]) / safe
    u[..., 1] = -(B[..., 0, 0] * rhs[..., 1] - B[..., 1, 0] * rhs[..., 0]) / safe
    u = np.where(valid[..., None], u, 0.0)
    return SmcCommand(u, terms, valid)


class SlidingLean(NamedTuple):
    """s, theta_g, A and B of Eq. (7), (10) for one state (floats), from :func:`sliding_lean`.

    ``ds/dt = A + B u`` with ``A = (A1, A2)`` [rad/s^2] and ``B = [[B11, B12], [B21, B22]]``
    [rad/(s^2 A)]; ``det`` = det B.
    """

    s1: float
    s2: float
    theta_g: float
    dtheta_g: float
    A1: float
    A2: float
    B11: float
    B12: float
    B21: float
    B22: float
    det: float


def sliding_lean(
    k: ModelConstants, l1: float, l2: float, l3: float, x: Sequence[float]
) -> SlidingLean:
    """The terms of Eq. (7), (10) for one state with floats (unchecked, for the tick).

    Parameters
    ----------
    k : ModelConstants
    l1, l2, l3 : float
        lambda1 [1/s], lambda2 [-], lambda3 [1/s] of Eq. (7).
    x : sequence of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    """
    q1, _, q3, dq1, dq2, dq3 = x
    f1, f2, f3, g11, g12, g21, g22, g31, g32 = fg_lean(k, q1, q3, dq1, dq3)
    b1 = k.beta1
    b2 = k.beta2
    cq3 = math.cos(q3)
    sq3 = math.sin(q3)
    D = b1 * b1 + 4.0 * b2 * b2 + 4.0 * b1 * b2 * cq3
    z = (4.0 * b2 * b2 + 2.0 * b1 * b2 * cq3) / D
    dz = 2.0 * b1 * b2 * (4.0 * b2 * b2 - b1 * b1) * sq3 / (D * D)
    th = q1 + math.atan2(2.0 * b2 * sq3, b1 + 2.0 * b2 * cq3)
    dth = dq1 + z * dq3
    s1 = l1 * th + l2 * dth + dq2
    s2 = l3 * q3 + dq3
    A1 = l1 * dth + l2 * (f1 + dz * dq3 * dq3 + z * f3) + f2
    A2 = l3 * dq3 + f3
    B11 = l2 * (g11 + z * g31) + g21
    B12 = l2 * (g12 + z * g32) + g22
    det = B11 * g32 - B12 * g31
    return SlidingLean(s1, s2, th, dth, A1, A2, B11, B12, g31, g32, det)


def smc_lean(k: ModelConstants, gains: SmcGains, x: Sequence[float], det_B_min: float) -> SmcLean:
    """The control law (11) for one state with floats (unchecked, for the 100 Hz tick).

    Same equations as :func:`smc_control`; the caller passes six finite floats.

    Parameters
    ----------
    k : ModelConstants
        From :func:`wheelarm_control.model.model_constants`.
    gains : SmcGains
        From :func:`smc_gains`.
    x : sequence of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    det_B_min : float, rad^2/(s^4 A^2)
        Below this |det B| no command is given and ``reason`` says why.

    Returns
    -------
    SmcLean
    """
    l1, l2, l3, k1, k2, c = gains  # SmcGains: lambda1, lambda2, lambda3, k1, k2, c
    s1, s2, th, dth, A1, A2, B11, B12, g31, g32, det = sliding_lean(k, l1, l2, l3, x)
    if not abs(det) > det_B_min:
        reason = f"det B = {det:.3g} below {det_B_min:.3g}: B near singular, no SMC command"
        return SmcLean(0.0, 0.0, s1, s2, th, dth, det, reason)
    if c == 0.0:
        r1 = A1 + k1 * ((s1 > 0.0) - (s1 < 0.0))
        r2 = A2 + k2 * ((s2 > 0.0) - (s2 < 0.0))
    else:
        r1 = A1 + k1 * math.tanh(c * s1)
        r2 = A2 + k2 * math.tanh(c * s2)
    u1 = -(g32 * r1 - B12 * r2) / det
    u2 = -(B11 * r2 - g31 * r1) / det
    return SmcLean(u1, u2, s1, s2, th, dth, det, "")
