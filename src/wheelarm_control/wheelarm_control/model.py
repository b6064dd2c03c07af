"""Dynamics of the wheel-arm robot, Eq. (1)-(6) of Fukushima, Muro and Matsuno (2015).

This module holds the batched numpy path (``M``, ``C``, ``G``, ``E``, ``f_bar``,
``g_bar``, ``forward_dynamics``, ``alpha``, ``theta_g``, ``dtheta_g``, ``zeta``,
``dzeta_dq3``): arrays whose last axis holds the components (``q (..., 3)``,
``dq (..., 3)``, ``u (..., 2)``, ``M (..., 3, 3)``), checked once at the entry; and
the constants of the model (``ModelConstants``, ``model_constants``) with
``whole_body`` (theta_g and dtheta_g, unchecked). The same equations solved in closed
form, unchecked, on floats (the lean single-state path) and on arrays one per
component, are in :mod:`wheelarm_control.model_lean`.

State ``x = [q1, q2, q3, dq1, dq2, dq3]``: body pitch from the vertical, wheel angle,
arm angle relative to the body [rad], and their rates [rad/s]. Input
``u = [u1, u2]``: arm and wheel motor currents [A].

The functions of the batched path take their arguments by these names, and document
only what they return:

robot : RobotParams
    The robot; the functions compute :func:`model_constants` of it.
q : array_like (..., 3), rad
    Generalised coordinates [q1, q2, q3].
dq : array_like (..., 3), rad/s
    Their rates [dq1, dq2, dq3]; the leading axes of q, dq and u broadcast.
u : array_like (..., 2), A
    Arm and wheel motor currents [u1, u2].
q3 : array_like (...,), rad
    The arm angle alone.
"""

from __future__ import annotations

from typing import Any, NamedTuple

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
    "dzeta_dq3",
    "f_bar",
    "forward_dynamics",
    "g_bar",
    "model_constants",
    "theta_g",
    "whole_body",
    "zeta",
]

Array = NDArray[np.float64]


class ModelConstants(NamedTuple):
    """The constant combinations of the parameters that the lean path and the kernel use.

    The fields are floats from :func:`model_constants`; stacked as arrays (one value per
    run, e.g. ``wheelarm_sim.plant.plant_constants``) they serve
    :func:`wheelarm_control.model_lean.accel_rows` for a batch of runs with different
    plant parameters.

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
    inv_a_c : float
        1 / (M11 - M13) [1/(kg m^2)] (kernel).
    inv_M13 : float
        1 / M13 [1/(kg m^2)] (kernel).
    rb1 : float
        r beta1 [kg m^2]: M12 - M23 = rb1 cos q1, and C2 (kernel).
    e0 : float
        2 beta2 r [kg m^2]: M23 = e0 cos(q1 + q3), and C2 (kernel).
    gb1, g2 : float
        beta1 g, 2 beta2 g [N m]: the gravity terms G (kernel).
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
    inv_a_c: float
    inv_M13: float
    rb1: float
    e0: float
    gb1: float
    g2: float


def model_constants(robot: RobotParams) -> ModelConstants:
    """Precompute the constant parts of the model of ``robot`` (once, outside the loop)."""
    p = robot
    M13 = 2.0 * p.m3 * p.l2**2 + 2.0 * p.J3 + 2.0 * p.m4 * p.L**2
    M11 = p.m1 * p.l1**2 + p.J1 + M13
    beta1, beta2 = p.beta1, p.beta2
    return ModelConstants(
        beta1=beta1,
        beta2=beta2,
        M11=M11,
        M13=M13,
        M22=(p.m1 + 2.0 * p.m3 + 2.0 * p.m4 + 2.0 * p.m2) * p.r**2 + 2.0 * p.J4 + 2.0 * p.J2,
        r=p.r,
        g=p.g,
        E1=2.0 * p.n1 * p.Kt1,
        E2=2.0 * p.n2 * p.Kt2,
        inv_a_c=1.0 / (M11 - M13),
        inv_M13=1.0 / M13,
        rb1=p.r * beta1,
        e0=2.0 * beta2 * p.r,
        gb1=beta1 * p.g,
        g2=2.0 * beta2 * p.g,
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

    Returns
    -------
    M : ndarray (..., 3, 3), kg m^2
        Symmetric positive definite.
    """
    return _M(model_constants(robot), check_array("q", q, 3))


def C(robot: RobotParams, q: ArrayLike, dq: ArrayLike) -> Array:
    """Coriolis and centrifugal terms C(q, dq), Eq. (1) (C1 = C3 = 0).

    Returns
    -------
    C : ndarray (..., 3), N m
    """
    return _C(model_constants(robot), check_array("q", q, 3), check_array("dq", dq, 3))


def G(robot: RobotParams, q: ArrayLike) -> Array:
    """Gravity terms G(q), Eq. (1) (G2 = 0).

    Returns
    -------
    G : ndarray (..., 3), N m
        The gradient of the potential energy g (beta1 cos q1 + 2 beta2 cos(q1 + q3)).
    """
    return _G(model_constants(robot), check_array("q", q, 3))


def E(robot: RobotParams) -> Array:
    """Input matrix E, Eq. (1), as printed in the paper.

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

    Returns
    -------
    f_bar : ndarray (..., 3), rad/s^2
    """
    return _f_bar(model_constants(robot), check_array("q", q, 3), check_array("dq", dq, 3))


def g_bar(robot: RobotParams, q: ArrayLike) -> Array:
    """Input gain of the accelerations, g_bar = M^-1 E, Eq. (2).

    Returns
    -------
    g_bar : ndarray (..., 3, 2), rad/(s^2 A)
    """
    return _g_bar(model_constants(robot), check_array("q", q, 3))


def forward_dynamics(robot: RobotParams, q: ArrayLike, dq: ArrayLike, u: ArrayLike) -> Array:
    """Accelerations ddq = f_bar + g_bar u, Eq. (2).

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

    Returns
    -------
    alpha : ndarray (...,), rad
        atan2(2 beta2 sin q3, beta1 + 2 beta2 cos q3).
    """
    return _alpha(model_constants(robot), check_array("q3", q3, None))


def theta_g(robot: RobotParams, q: ArrayLike) -> Array:
    """Whole-body angle theta_g = q1 + alpha(q3), Eq. (3).

    Returns
    -------
    theta_g : ndarray (...,), rad
        Angle from the vertical to the line from the rear-wheel centre to the COG.
    """
    q = check_array("q", q, 3)
    return q[..., 0] + _alpha(model_constants(robot), q[..., 2])


def dtheta_g(robot: RobotParams, q: ArrayLike, dq: ArrayLike) -> Array:
    """Rate of the whole-body angle, dtheta_g = dq1 + zeta(q3) dq3, Eq. (5).

    Returns
    -------
    dtheta_g : ndarray (...,), rad/s
    """
    q = check_array("q", q, 3)
    dq = check_array("dq", dq, 3)
    return dq[..., 0] + _zeta(model_constants(robot), q[..., 2]) * dq[..., 2]


def zeta(robot: RobotParams, q3: ArrayLike) -> Array:
    """zeta(q3) = d alpha / d q3, Eq. (6).

    Returns
    -------
    zeta : ndarray (...,), -
    """
    return _zeta(model_constants(robot), check_array("q3", q3, None))


def dzeta_dq3(robot: RobotParams, q3: ArrayLike) -> Array:
    """Derivative of zeta, used in A of Eq. (10).

    Returns
    -------
    dzeta_dq3 : ndarray (...,), 1/rad
        2 beta1 beta2 (4 beta2^2 - beta1^2) sin q3 / (beta1^2 + 4 beta2^2 + 4 beta1 beta2 cos q3)^2.
    """
    return _dzeta_dq3(model_constants(robot), check_array("q3", q3, None))


def whole_body(k: ModelConstants, q1: Any, q3: Any, dq1: Any, dq3: Any) -> tuple[Any, Any]:
    """theta_g and dtheta_g, Eq. (3)-(5), unchecked (arrays, one per component).

    Parameters
    ----------
    k : ModelConstants
    q1, q3 : ndarray (...,), rad
    dq1, dq3 : ndarray (...,), rad/s

    Returns
    -------
    theta_g : ndarray (...,), rad
    dtheta_g : ndarray (...,), rad/s
    """
    return q1 + _alpha(k, q3), dq1 + _zeta(k, q3) * dq3
