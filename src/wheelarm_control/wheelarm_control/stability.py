"""Stability on the sliding surface, Section IV and Theorem 1.

On s1 = 0, q3 = 0 the whole-body angle obeys the reduced dynamics (18)
``ddtheta_g = -F1 dtheta_g - F2 sin theta_g``. With ``V = x^T P x``,
``x = [theta_g, dtheta_g]``, Theorem 1 gives V' < 0 in ``E = {V <= gamma}`` under
Assumption 1 (23)-(26). This module computes every quantity of that argument, the
margins of the inequalities, gamma, membership of E, and the q3(0) at which the
initial state of the transformation lies on the boundary of E (Fig. 4).

P is built as ``P = R diag(p_diag) R^T`` with R the rotation by p_rotation_rad (see
the reading notes of MODEL.md: the printed ``R^T diag R`` contradicts (24)).

The functions of ``x`` (:func:`V`, :func:`in_E`, :func:`reduced_dynamics`,
:func:`Vdot`) take the same arguments, and document only what they return:

sec : SectionIV
    From :func:`section4`.
theta_g : array_like (...,), rad
dtheta_g : array_like (...,), rad/s
    Broadcast against each other; the result has the broadcast shape.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ShapeError
from .model import _alpha, check_array, model_constants
from .params import ControllerParams, RobotParams

__all__ = [
    "ASSUMPTION1",
    "SectionIV",
    "V",
    "Vdot",
    "assumption1_holds",
    "assumption1_margins",
    "boundary_q3",
    "in_E",
    "initial_theta_g",
    "lyapunov_P",
    "reduced_dynamics",
    "section4",
]

Array = NDArray[np.float64]

#: Names of the Assumption 1 inequalities (keys of :func:`assumption1_margins`).
ASSUMPTION1: dict[str, str] = {
    "d1": "(23) d1 > 0",
    "d2": "(23) d2 > 0",
    "h2_min": "(23) h2_ > 0",
    "h1_min": "(23) h1_ > 0",
    "p12": "(24) p12 > 0",
    "p11_minus_p12_F1_max": "(24) p11 - p12 F1bar > 0",
    "eq25": "(25) p22 (2/pi F2_ - h1bar) + sqrt(h2_) > 0",
    "eq26": "(26) S (d1 + d2) - b1 > 0",
}


class SectionIV(NamedTuple):
    """The quantities of Section IV for one robot and design.

    Attributes
    ----------
    a1, a2 : float
        a1 = 2 M22 lambda1, a2 = (beta1 + 4 beta2) r lambda1, Eq. (20).
    b1, b2 : float
        b1 = (beta1 + 4 beta2) g, b2 = 2 (beta1 + 2 beta2) r.
    d1, d2 : float
        d1 = 2 M22 lambda2 - M11 - M31, d2 = ((beta1 + 4 beta2) lambda2 - 2 (beta1 + 2 beta2)) r.
    F1_max, F1_min : float, 1/s
        Bounds of F1 over |theta_g| <= pi/2 (F1bar, F1_).
    F2_min : float, 1/s^2
        F2_ = b1 / (d1 + d2).
    p11, p12, p22 : float
        Entries of P.
    h1_max, h1_min, h2_min : float
        h1bar, h1_, h2_.
    S : float
        sqrt(h2_) / p22 + h1_ (NaN if h2_ < 0).
    U1, U2 : float
        U1 = S d2 / (2 (S (d1 + d2) - b1)), U2 = b2 / (S (d1 + d2) - b1).
    gamma : float
        Minimum eigenvalue of P^1/2 U^-1 P^1/2 (NaN if U is not positive definite).
    P : ndarray (2, 2)
        The Lyapunov matrix.
    """

    a1: float
    a2: float
    b1: float
    b2: float
    d1: float
    d2: float
    F1_max: float
    F1_min: float
    F2_min: float
    p11: float
    p12: float
    p22: float
    h1_max: float
    h1_min: float
    h2_min: float
    S: float
    U1: float
    U2: float
    gamma: float
    P: Array


def lyapunov_P(p_diag: tuple[float, float], p_rotation_rad: float) -> Array:
    """P = R diag(p_diag) R^T, R the rotation by p_rotation_rad (Section V).

    Parameters
    ----------
    p_diag : (float, float)
        Eigenvalues of P, > 0.
    p_rotation_rad : float, rad

    Returns
    -------
    P : ndarray (2, 2)
        Symmetric positive definite.
    """
    c, s = math.cos(p_rotation_rad), math.sin(p_rotation_rad)
    R = np.array([[c, -s], [s, c]])
    return R @ np.diag(p_diag) @ R.T


def _sym_sqrt(P: Array) -> Array:
    """Square root of a symmetric positive semidefinite matrix."""
    w, v = np.linalg.eigh(P)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def section4(robot: RobotParams, ctrl: ControllerParams) -> SectionIV:
    """Every quantity of Section IV and gamma of Theorem 1.

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
        Uses lambda1, lambda2, p_diag and p_rotation_rad.

    Returns
    -------
    SectionIV
    """
    k = model_constants(robot)
    b1_, b2_, r = k.beta1, k.beta2, k.r
    l1, l2 = ctrl.lambda1, ctrl.lambda2
    a1 = 2.0 * k.M22 * l1
    a2 = (b1_ + 4.0 * b2_) * r * l1
    b1 = (b1_ + 4.0 * b2_) * k.g
    b2 = 2.0 * (b1_ + 2.0 * b2_) * r
    d1 = 2.0 * k.M22 * l2 - k.M11 - k.M13
    d2 = ((b1_ + 4.0 * b2_) * l2 - 2.0 * (b1_ + 2.0 * b2_)) * r
    F1_ends = ((a1 + a2) / (d1 + d2), a1 / d1)
    F1_max, F1_min = max(F1_ends), min(F1_ends)
    F2_min = b1 / (d1 + d2)
    P = lyapunov_P(ctrl.p_diag, ctrl.p_rotation_rad)
    p11, p12, p22 = float(P[0, 0]), float(P[0, 1]), float(P[1, 1])
    h1_max = ((p12 * F1_max + p11) * p22 - 2.0 * p12 * p12) / (p22 * p22)
    h1_min = ((p12 * F1_min + p11) * p22 - 2.0 * p12 * p12) / (p22 * p22)
    h2_min = p22 * p22 * h1_min * h1_min - (p11 - p12 * F1_min) ** 2
    S = math.sqrt(h2_min) / p22 + h1_min if h2_min >= 0.0 else math.nan
    den = S * (d1 + d2) - b1
    U1 = S * d2 / (2.0 * den)
    U2 = b2 / den
    if U1 > 0.0 and U2 > 0.0:
        Ph = _sym_sqrt(P)
        gamma = float(np.linalg.eigvalsh(Ph @ np.diag([1.0 / U1, 1.0 / U2]) @ Ph)[0])
    else:
        gamma = math.nan
    return SectionIV(
        a1, a2, b1, b2, d1, d2, F1_max, F1_min, F2_min, p11, p12, p22,
        h1_max, h1_min, h2_min, S, U1, U2, gamma, P,
    )  # fmt: skip


def assumption1_margins(sec: SectionIV) -> dict[str, float]:
    """The left-hand side of each inequality of Assumption 1, (23)-(26).

    Parameters
    ----------
    sec : SectionIV

    Returns
    -------
    dict[str, float]
        Keys of :data:`ASSUMPTION1`; each inequality holds iff its margin is > 0
        (NaN if it cannot be evaluated, e.g. sqrt of a negative h2_).
    """
    sqrt_h2 = math.sqrt(sec.h2_min) if sec.h2_min >= 0.0 else math.nan
    return {
        "d1": sec.d1,
        "d2": sec.d2,
        "h2_min": sec.h2_min,
        "h1_min": sec.h1_min,
        "p12": sec.p12,
        "p11_minus_p12_F1_max": sec.p11 - sec.p12 * sec.F1_max,
        "eq25": sec.p22 * (2.0 / math.pi * sec.F2_min - sec.h1_max) + sqrt_h2,
        "eq26": sec.S * (sec.d1 + sec.d2) - sec.b1,
    }


def assumption1_holds(sec: SectionIV) -> bool:
    """Whether every inequality of Assumption 1 holds (all margins > 0)."""
    return all(m > 0.0 for m in assumption1_margins(sec).values())


def _x_theta(theta_g: ArrayLike, dtheta_g: ArrayLike) -> tuple[Array, Array]:
    """Checked, broadcast theta_g and dtheta_g."""
    th = check_array("theta_g", theta_g, None)
    dth = check_array("dtheta_g", dtheta_g, None)
    try:
        return np.broadcast_arrays(th, dth)  # type: ignore[return-value]
    except ValueError:
        raise ShapeError(
            f"theta_g, dtheta_g: shapes {th.shape} and {dth.shape} do not broadcast"
        ) from None


def V(sec: SectionIV, theta_g: ArrayLike, dtheta_g: ArrayLike) -> Array:
    """Lyapunov function V = x^T P x, x = [theta_g, dtheta_g], Eq. (22).

    Returns
    -------
    V : ndarray (...,)
    """
    th, dth = _x_theta(theta_g, dtheta_g)
    return sec.p11 * th * th + 2.0 * sec.p12 * th * dth + sec.p22 * dth * dth


def in_E(sec: SectionIV, theta_g: ArrayLike, dtheta_g: ArrayLike) -> NDArray[np.bool_]:
    """Membership of the region E = {V <= gamma}, Eq. (21).

    Returns
    -------
    ndarray (...,) of bool
    """
    return V(sec, theta_g, dtheta_g) <= sec.gamma


def reduced_dynamics(sec: SectionIV, theta_g: ArrayLike, dtheta_g: ArrayLike) -> Array:
    """Whole-body angular acceleration on s1 = 0, q3 = 0, Eq. (18)-(19).

    Returns
    -------
    ddtheta_g : ndarray (...,), rad/s^2
        -F1 dtheta_g - F2 sin theta_g.
    """
    th, dth = _x_theta(theta_g, dtheta_g)
    den = sec.d1 + sec.d2 * np.cos(th)
    F1 = (sec.a1 + sec.a2 * np.cos(th)) / den
    F2 = (sec.b1 + sec.b2 * dth * dth) / den
    return -F1 * dth - F2 * np.sin(th)


def Vdot(sec: SectionIV, theta_g: ArrayLike, dtheta_g: ArrayLike) -> Array:
    """dV/dt along the reduced dynamics (18), Eq. (33).

    Returns
    -------
    Vdot : ndarray (...,), 1/s
    """
    th, dth = _x_theta(theta_g, dtheta_g)
    dd = reduced_dynamics(sec, th, dth)
    return 2.0 * (sec.p11 * th * dth + sec.p12 * (dth * dth + th * dd) + sec.p22 * dth * dd)


def initial_theta_g(robot: RobotParams, q3_0: ArrayLike) -> Array:
    """theta_g of the initial state (pi/2, 0, q3(0), dq = 0); its dtheta_g is 0.

    Parameters
    ----------
    robot : RobotParams
    q3_0 : array_like (...,), rad

    Returns
    -------
    theta_g : ndarray (...,), rad
    """
    return math.pi / 2 + _alpha(model_constants(robot), check_array("q3_0", q3_0, None))


def boundary_q3(
    robot: RobotParams,
    ctrl: ControllerParams,
    lo_rad: float = -math.pi,
    hi_rad: float = 0.0,
    step_rad: float = math.radians(0.1),
) -> Array:
    """The q3(0) in [lo, hi] where the initial state crosses the boundary of E (Fig. 4).

    The initial state (pi/2, 0, q3(0), dq = 0) has x_theta = (pi/2 + alpha(q3(0)), 0),
    so ``V - gamma = p11 theta_g^2 - gamma``. Sign changes on a grid of step_rad are
    refined with Brent's method.

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
    lo_rad, hi_rad : float, rad
        The interval of q3(0) (default [-180 deg, 0 deg]).
    step_rad : float, rad
        Grid spacing for bracketing (default 0.1 deg).

    Returns
    -------
    q3_0 : ndarray (n,), rad
        Increasing; empty if the boundary is not crossed (or gamma is undefined).
    """
    import scipy.optimize  # here: 0.5 s of every node's start, which never calls this

    sec = section4(robot, ctrl)
    if not math.isfinite(sec.gamma):
        return np.empty(0)
    k = model_constants(robot)

    def h(q3: float) -> float:
        th = math.pi / 2 + float(_alpha(k, np.float64(q3)))
        return sec.p11 * th * th - sec.gamma

    n = max(1, math.ceil((hi_rad - lo_rad) / step_rad))
    grid = np.linspace(lo_rad, hi_rad, n + 1)
    th = math.pi / 2 + _alpha(k, grid)
    vals = sec.p11 * th * th - sec.gamma
    roots: list[float] = []
    for i in range(n):
        if vals[i] == 0.0:
            roots.append(float(grid[i]))
        elif vals[i] * vals[i + 1] < 0.0:
            roots.append(scipy.optimize.brentq(h, grid[i], grid[i + 1], xtol=1e-12))
    if vals[n] == 0.0:
        roots.append(float(grid[n]))
    return np.array(roots)
