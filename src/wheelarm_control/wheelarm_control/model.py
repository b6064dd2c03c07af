"""Dynamics of the wheel-arm robot, Eq. (1)-(6) of Fukushima, Muro and Matsuno (2015).

Two paths compute the same equations:

* the batched numpy path (``M``, ``C``, ``G``, ``E``, ``f_bar``, ``g_bar``,
  ``forward_dynamics``, ``alpha``, ``theta_g``, ``dtheta_g``, ``zeta``, ``dzeta_dq3``):
  arrays whose last axis holds the components (``q (..., 3)``, ``dq (..., 3)``,
  ``u (..., 2)``, ``M (..., 3, 3)``), checked once at the entry;
* the lean single-state path (``model_constants``, ``fg_lean``,
  ``forward_dynamics_lean``, ``dynamics_lean``): plain floats, ``math.*`` and the
  closed-form 3x3 inverse, unchecked, for the 1 kHz plant and the 100 Hz control tick.

State ``x = [q1, q2, q3, dq1, dq2, dq3]``: body pitch from the vertical, wheel angle,
arm angle relative to the body [rad], and their rates [rad/s]. Input
``u = [u1, u2]``: arm and wheel motor currents [A].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ShapeError
from .params import RobotParams

__all__ = [
    "C",
    "E",
    "G",
    "M",
    "ModelConstants",
    "alpha",
    "check_array",
    "dtheta_g",
    "dynamics_lean",
    "dzeta_dq3",
    "f_bar",
    "fg_lean",
    "forward_dynamics",
    "forward_dynamics_lean",
    "g_bar",
    "model_constants",
    "theta_g",
    "zeta",
]

Array = NDArray[np.float64]


class ModelConstants(NamedTuple):
    """The constant combinations of the parameters that the lean path uses.

    Attributes
    ----------
    beta1, beta2 : float
        beta1 = m1 l1, beta2 = m3 l2 + m4 L [kg m].
    M11, M13, M22 : float
        Constant entries of M(q), Eq. (1) [kg m^2] (M33 = M31 = M13).
    r : float
        Wheel radius [m].
    g : float
        Gravity [m/s^2].
    E1, E2 : float
        E1 = 2 n1 Kt1, E2 = 2 n2 Kt2 [N m/A], Eq. (13).
    """

    beta1: float
    beta2: float
    M11: float
    M13: float
    M22: float
    r: float
    g: float
    E1: float
    E2: float


def model_constants(robot: RobotParams) -> ModelConstants:
    """Precompute the constant parts of the model (do it once, outside the loop).

    Parameters
    ----------
    robot : RobotParams

    Returns
    -------
    ModelConstants
    """
    p = robot
    M13 = 2.0 * p.m3 * p.l2**2 + 2.0 * p.J3 + 2.0 * p.m4 * p.L**2
    return ModelConstants(
        beta1=p.beta1,
        beta2=p.beta2,
        M11=p.m1 * p.l1**2 + p.J1 + M13,
        M13=M13,
        M22=(p.m1 + 2.0 * p.m3 + 2.0 * p.m4 + 2.0 * p.m2) * p.r**2 + 2.0 * p.J4 + 2.0 * p.J2,
        r=p.r,
        g=p.g,
        E1=2.0 * p.n1 * p.Kt1,
        E2=2.0 * p.n2 * p.Kt2,
    )


def check_array(name: str, value: ArrayLike, last: int | None) -> Array:
    """Return value as a finite float array whose last axis has length `last`.

    Parameters
    ----------
    name : str
        Argument name for the message.
    value : array_like
    last : int or None
        Required length of the last axis; None accepts any shape.

    Returns
    -------
    ndarray of float64

    Raises
    ------
    ShapeError
        "q: expected (..., 3), got (4,)", or "q: not finite".
    """
    a = np.asarray(value, dtype=np.float64)
    if last is not None and (a.ndim < 1 or a.shape[-1] != last):
        raise ShapeError(f"{name}: expected (..., {last}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"{name}: not finite")
    return a


# ----------------------------------------------------------------- batched path


def _M(k: ModelConstants, q: Array) -> Array:
    """M(q) unchecked, (..., 3, 3)."""
    q1, q3 = q[..., 0], q[..., 2]
    c13 = np.cos(q1 + q3)
    M12 = k.r * (k.beta1 * np.cos(q1) + 2.0 * k.beta2 * c13)
    M23 = 2.0 * k.beta2 * k.r * c13
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = k.M11
    out[..., 0, 1] = out[..., 1, 0] = M12
    out[..., 0, 2] = out[..., 2, 0] = k.M13
    out[..., 1, 1] = k.M22
    out[..., 1, 2] = out[..., 2, 1] = M23
    out[..., 2, 2] = k.M13
    return out


def _C(k: ModelConstants, q: Array, dq: Array) -> Array:
    """C(q, dq) unchecked, (..., 3)."""
    q1, q3 = q[..., 0], q[..., 2]
    dq1, dq3 = dq[..., 0], dq[..., 2]
    out = np.zeros(np.broadcast_shapes(q.shape, dq.shape))
    out[..., 1] = -k.r * (
        k.beta1 * dq1**2 * np.sin(q1) + 2.0 * k.beta2 * (dq1 + dq3) ** 2 * np.sin(q1 + q3)
    )
    return out


def _G(k: ModelConstants, q: Array) -> Array:
    """G(q) unchecked, (..., 3)."""
    s1 = np.sin(q[..., 0])
    s13 = np.sin(q[..., 0] + q[..., 2])
    out = np.zeros(q.shape)
    out[..., 0] = -k.beta1 * k.g * s1 - 2.0 * k.beta2 * k.g * s13
    out[..., 2] = -2.0 * k.beta2 * k.g * s13
    return out


def _E(k: ModelConstants) -> Array:
    """E unchecked, (3, 2)."""
    return np.array([[-k.E1, -k.E2], [0.0, k.E2], [k.E1, -k.E2]])


def M(robot: RobotParams, q: ArrayLike) -> Array:
    """Inertia matrix M(q), Eq. (1).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad
        Generalised coordinates [q1, q2, q3].

    Returns
    -------
    M : ndarray (..., 3, 3), kg m^2
        Symmetric positive definite.
    """
    return _M(model_constants(robot), check_array("q", q, 3))


def C(robot: RobotParams, q: ArrayLike, dq: ArrayLike) -> Array:
    """Coriolis and centrifugal terms C(q, dq), Eq. (1) (C1 = C3 = 0).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad
    dq : array_like (..., 3), rad/s

    Returns
    -------
    C : ndarray (..., 3), N m
    """
    return _C(model_constants(robot), check_array("q", q, 3), check_array("dq", dq, 3))


def G(robot: RobotParams, q: ArrayLike) -> Array:
    """Gravity terms G(q), Eq. (1) (G2 = 0).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad

    Returns
    -------
    G : ndarray (..., 3), N m
        The gradient of the potential energy g (beta1 cos q1 + 2 beta2 cos(q1 + q3)).
    """
    return _G(model_constants(robot), check_array("q", q, 3))


def E(robot: RobotParams) -> Array:
    """Input matrix E, Eq. (1), as printed in the paper.

    Parameters
    ----------
    robot : RobotParams

    Returns
    -------
    E : ndarray (3, 2), N m/A
        ``[[-E1, -E2], [0, E2], [E1, -E2]]`` with E1 = 2 n1 Kt1, E2 = 2 n2 Kt2.
    """
    return _E(model_constants(robot))


def _f_bar(k: ModelConstants, q: Array, dq: Array) -> Array:
    """f_bar unchecked, (..., 3)."""
    rhs = -_C(k, q, dq) - _G(k, q)
    Mq = _M(k, np.broadcast_to(q, rhs.shape))
    return np.linalg.solve(Mq, rhs[..., None])[..., 0]


def _g_bar(k: ModelConstants, q: Array) -> Array:
    """g_bar unchecked, (..., 3, 2)."""
    Mq = _M(k, q)
    return np.linalg.solve(Mq, np.broadcast_to(_E(k), (*q.shape[:-1], 3, 2)))


def f_bar(robot: RobotParams, q: ArrayLike, dq: ArrayLike) -> Array:
    """Drift of the accelerations, f_bar = M^-1 (-C - G), Eq. (2).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad
    dq : array_like (..., 3), rad/s

    Returns
    -------
    f_bar : ndarray (..., 3), rad/s^2
    """
    return _f_bar(model_constants(robot), check_array("q", q, 3), check_array("dq", dq, 3))


def g_bar(robot: RobotParams, q: ArrayLike) -> Array:
    """Input gain of the accelerations, g_bar = M^-1 E, Eq. (2).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad

    Returns
    -------
    g_bar : ndarray (..., 3, 2), rad/(s^2 A)
    """
    return _g_bar(model_constants(robot), check_array("q", q, 3))


def forward_dynamics(robot: RobotParams, q: ArrayLike, dq: ArrayLike, u: ArrayLike) -> Array:
    """Accelerations ddq = f_bar + g_bar u, Eq. (2).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad
    dq : array_like (..., 3), rad/s
    u : array_like (..., 2), A
        Arm and wheel motor currents [u1, u2].

    Returns
    -------
    ddq : ndarray (..., 3), rad/s^2
    """
    k = model_constants(robot)
    q = check_array("q", q, 3)
    dq = check_array("dq", dq, 3)
    u = check_array("u", u, 2)
    rhs = -_C(k, q, dq) - _G(k, q) + u @ _E(k).T
    Mq = _M(k, np.broadcast_to(q, rhs.shape))
    return np.linalg.solve(Mq, rhs[..., None])[..., 0]


def _alpha(k: ModelConstants, q3: Array) -> Array:
    """alpha(q3) unchecked."""
    return np.arctan2(2.0 * k.beta2 * np.sin(q3), k.beta1 + 2.0 * k.beta2 * np.cos(q3))


def _zeta(k: ModelConstants, q3: Array) -> Array:
    """zeta(q3) unchecked."""
    b1, b2 = k.beta1, k.beta2
    c = np.cos(q3)
    return (4.0 * b2 * b2 + 2.0 * b1 * b2 * c) / (b1 * b1 + 4.0 * b2 * b2 + 4.0 * b1 * b2 * c)


def _dzeta_dq3(k: ModelConstants, q3: Array) -> Array:
    """d zeta / d q3 unchecked."""
    b1, b2 = k.beta1, k.beta2
    D = b1 * b1 + 4.0 * b2 * b2 + 4.0 * b1 * b2 * np.cos(q3)
    return 2.0 * b1 * b2 * (4.0 * b2 * b2 - b1 * b1) * np.sin(q3) / (D * D)


def alpha(robot: RobotParams, q3: ArrayLike) -> Array:
    """Offset of the whole-body angle from the body pitch, Eq. (4).

    Parameters
    ----------
    robot : RobotParams
    q3 : array_like (...,), rad
        Arm angle.

    Returns
    -------
    alpha : ndarray (...,), rad
        atan2(2 beta2 sin q3, beta1 + 2 beta2 cos q3).
    """
    return _alpha(model_constants(robot), check_array("q3", q3, None))


def theta_g(robot: RobotParams, q: ArrayLike) -> Array:
    """Whole-body angle theta_g = q1 + alpha(q3), Eq. (3).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad

    Returns
    -------
    theta_g : ndarray (...,), rad
        Angle from the vertical to the line from the rear-wheel centre to the COG.
    """
    q = check_array("q", q, 3)
    return q[..., 0] + _alpha(model_constants(robot), q[..., 2])


def dtheta_g(robot: RobotParams, q: ArrayLike, dq: ArrayLike) -> Array:
    """Rate of the whole-body angle, dtheta_g = dq1 + zeta(q3) dq3, Eq. (5).

    Parameters
    ----------
    robot : RobotParams
    q : array_like (..., 3), rad
    dq : array_like (..., 3), rad/s

    Returns
    -------
    dtheta_g : ndarray (...,), rad/s
    """
    q = check_array("q", q, 3)
    dq = check_array("dq", dq, 3)
    return dq[..., 0] + _zeta(model_constants(robot), q[..., 2]) * dq[..., 2]


def zeta(robot: RobotParams, q3: ArrayLike) -> Array:
    """zeta(q3) = d alpha / d q3, Eq. (6).

    Parameters
    ----------
    robot : RobotParams
    q3 : array_like (...,), rad

    Returns
    -------
    zeta : ndarray (...,), -
    """
    return _zeta(model_constants(robot), check_array("q3", q3, None))


def dzeta_dq3(robot: RobotParams, q3: ArrayLike) -> Array:
    """Derivative of zeta, used in A of Eq. (10).

    Parameters
    ----------
    robot : RobotParams
    q3 : array_like (...,), rad

    Returns
    -------
    dzeta_dq3 : ndarray (...,), 1/rad
        2 beta1 beta2 (4 beta2^2 - beta1^2) sin q3 / (beta1^2 + 4 beta2^2 + 4 beta1 beta2 cos q3)^2.
    """
    return _dzeta_dq3(model_constants(robot), check_array("q3", q3, None))


# -------------------------------------------------------------------- lean path


def fg_lean(
    k: ModelConstants, q1: float, q3: float, dq1: float, dq3: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """f_bar and g_bar of one state with floats and the closed-form 3x3 inverse.

    Unchecked: the caller passes finite floats.

    Parameters
    ----------
    k : ModelConstants
        From :func:`model_constants`.
    q1, q3 : float, rad
    dq1, dq3 : float, rad/s
        (q2 and dq2 do not enter the dynamics.)

    Returns
    -------
    tuple of 9 floats
        ``(f1, f2, f3, g11, g12, g21, g22, g31, g32)``: f_bar [rad/s^2] and
        g_bar [rad/(s^2 A)] of Eq. (2).
    """
    s1 = math.sin(q1)
    s13 = math.sin(q1 + q3)
    c13 = math.cos(q1 + q3)
    b1 = k.beta1
    b2 = k.beta2
    r = k.r
    a = k.M11
    c = k.M13
    d = k.M22
    b = r * (b1 * math.cos(q1) + 2.0 * b2 * c13)  # M12
    e = 2.0 * b2 * r * c13  # M23
    # adjugate of the symmetric M = [[a, b, c], [b, d, e], [c, e, c]]
    A11 = d * c - e * e
    A12 = c * e - b * c
    A13 = b * e - c * d
    A22 = a * c - c * c
    A23 = b * c - a * e
    A33 = a * d - b * b
    inv_det = 1.0 / (a * A11 + b * A12 + c * A13)
    # right-hand side -C - G
    w = dq1 + dq3
    gs13 = 2.0 * b2 * k.g * s13
    r1 = b1 * k.g * s1 + gs13
    r2 = r * (b1 * dq1 * dq1 * s1 + 2.0 * b2 * w * w * s13)
    r3 = gs13
    f1 = (A11 * r1 + A12 * r2 + A13 * r3) * inv_det
    f2 = (A12 * r1 + A22 * r2 + A23 * r3) * inv_det
    f3 = (A13 * r1 + A23 * r2 + A33 * r3) * inv_det
    E1 = k.E1 * inv_det
    E2 = k.E2 * inv_det
    # M^-1 E with E = [[-E1, -E2], [0, E2], [E1, -E2]]
    g11 = (A13 - A11) * E1
    g21 = (A23 - A12) * E1
    g31 = (A33 - A13) * E1
    g12 = (A12 - A11 - A13) * E2
    g22 = (A22 - A12 - A23) * E2
    g32 = (A23 - A13 - A33) * E2
    return f1, f2, f3, g11, g12, g21, g22, g31, g32


def forward_dynamics_lean(
    k: ModelConstants, q1: float, q3: float, dq1: float, dq3: float, u1: float, u2: float
) -> tuple[float, float, float]:
    """Accelerations of one state, Eq. (2), with floats (unchecked).

    Parameters
    ----------
    k : ModelConstants
    q1, q3 : float, rad
    dq1, dq3 : float, rad/s
    u1, u2 : float, A
        Arm and wheel motor currents.

    Returns
    -------
    (ddq1, ddq2, ddq3) : tuple of float, rad/s^2
    """
    f1, f2, f3, g11, g12, g21, g22, g31, g32 = fg_lean(k, q1, q3, dq1, dq3)
    return f1 + g11 * u1 + g12 * u2, f2 + g21 * u1 + g22 * u2, f3 + g31 * u1 + g32 * u2


def dynamics_lean(
    k: ModelConstants, x: Sequence[float], u1: float, u2: float
) -> tuple[float, float, float, float, float, float]:
    """State derivative dx/dt of one state (for a single-state RK4), unchecked.

    Parameters
    ----------
    k : ModelConstants
    x : sequence of 6 floats
        [q1, q2, q3] rad and [dq1, dq2, dq3] rad/s.
    u1, u2 : float, A

    Returns
    -------
    dx : tuple of 6 floats
        [dq1, dq2, dq3] rad/s, [ddq1, ddq2, ddq3] rad/s^2.
    """
    dd1, dd2, dd3 = forward_dynamics_lean(k, x[0], x[2], x[3], x[5], u1, u2)
    return x[3], x[4], x[5], dd1, dd2, dd3
