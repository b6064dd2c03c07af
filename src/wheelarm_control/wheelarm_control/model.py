"""Dynamics of the wheel-arm robot, Eq. (1)-(6) of Fukushima, Muro and Matsuno (2015).

Two paths compute the same equations:

* the batched numpy path (``M``, ``C``, ``G``, ``E``, ``f_bar``, ``g_bar``,
  ``forward_dynamics``, ``alpha``, ``theta_g``, ``dtheta_g``, ``zeta``, ``dzeta_dq3``):
  arrays whose last axis holds the components (``q (..., 3)``, ``dq (..., 3)``,
  ``u (..., 2)``, ``M (..., 3, 3)``), checked once at the entry;
* the closed-form acceleration kernel (``model_constants``, ``generalised_forces``,
  ``accel_lean``, ``accel_rows``): M q'' = Q - C - G solved by elimination, for
  generalised forces Q = E u + [tau, 0, 0] (tau: an external pitch torque on the body),
  unchecked, in two flavours with the same formulas: ``accel_lean`` on floats with
  ``math.*`` (the 1 kHz plant of the node, the 100 Hz tick) and ``accel_rows`` on numpy
  arrays, one array per component (the batched simulations; the constants may be
  arrays too, one value per run);
* the lean single-state wrappers (``fg_lean``, ``forward_dynamics_lean``,
  ``dynamics_lean``), built on the same elimination.

The elimination uses the structure of M(q), Eq. (1): M11, M13 = M31 = M33 and M22 are
constant and M12 - M23 = r beta1 cos q1, so subtracting row 3 from row 1 leaves
(M11 - M13) (q1'' + ...) and one scalar division per state remains.

State ``x = [q1, q2, q3, dq1, dq2, dq3]``: body pitch from the vertical, wheel angle,
arm angle relative to the body [rad], and their rates [rad/s]. Input
``u = [u1, u2]``: arm and wheel motor currents [A].

The functions of the batched path (the first item above) take their arguments by these
names, and document only what they return:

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

import math
from collections.abc import Sequence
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
    "accel_lean",
    "accel_rows",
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
    "generalised_forces",
    "model_constants",
    "theta_g",
    "whole_body",
    "zeta",
]

Array = NDArray[np.float64]


class ModelConstants(NamedTuple):
    """The constant combinations of the parameters that the lean path and the kernel use.

    The fields are floats from :func:`model_constants`; stacked as arrays (one value per
    run, e.g. ``wheelarm_sim.plant.plant_constants``) they serve :func:`accel_rows` for
    a batch of runs with different plant parameters.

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


# ------------------------------------------------ closed-form acceleration kernel


def _pivot_lean(
    k: ModelConstants, q1: float, q3: float
) -> tuple[float, float, float, float, float, float, float]:
    """What the lean elimination of one state needs besides the right-hand side (floats).

    Returns
    -------
    (s1, s13, bme, e, ec, bac, den) : tuple of float
        sin q1 and sin(q1 + q3) (for C and G); bme = M12 - M23 = r beta1 cos q1 and
        e = M23 = 2 beta2 r cos(q1 + q3); the multipliers ec = M23 / M13 and
        bac = bme / (M11 - M13) that eliminate q3'' and q1'' from row 2; the pivot
        den = M22 - ec e - bac bme, the coefficient of q2'' left in row 2.
    """
    s1 = math.sin(q1)
    q13 = q1 + q3
    bme = k.rb1 * math.cos(q1)
    e = k.e0 * math.cos(q13)
    ec = e * k.inv_M13
    bac = bme * k.inv_a_c
    return s1, math.sin(q13), bme, e, ec, bac, k.M22 - ec * e - bac * bme


def generalised_forces(
    k: ModelConstants, u1: Any, u2: Any, tau_body_nm: Any = 0.0
) -> tuple[Any, Any, Any]:
    """The generalised forces Q = E u + [tau, 0, 0] in the kernel's form, Eq. (1).

    Floats in, floats out; arrays in (or array constants), arrays out (elementwise).

    Parameters
    ----------
    k : ModelConstants
    u1, u2 : float or ndarray, A
        Arm and wheel motor currents, as applied (clip them beforehand).
    tau_body_nm : float or ndarray, N m
        External pitch torque on the body (a push), on the q1 row.

    Returns
    -------
    (p13, p2, p3) : floats or ndarrays, N m
        p13 = Q1 - Q3, p2 = Q2, p3 = Q3, the arguments of :func:`accel_lean` and
        :func:`accel_rows`. With E = [[-E1, -E2], [0, E2], [E1, -E2]]:
        p13 = tau - 2 E1 u1, p2 = E2 u2, p3 = E1 u1 - E2 u2.
    """
    e1u1 = k.E1 * u1
    e2u2 = k.E2 * u2
    return tau_body_nm - 2.0 * e1u1, e2u2, e1u1 - e2u2


def accel_lean(
    k: ModelConstants,
    q1: float,
    q3: float,
    dq1: float,
    dq3: float,
    p13: float,
    p2: float,
    p3: float,
) -> tuple[float, float, float]:
    """Accelerations q'' = M^-1 (Q - C - G) of one state, floats and ``math.*``, Eq. (1)-(2).

    Unchecked: the caller passes finite floats. :func:`accel_rows` is the same formula
    on arrays; both equal :func:`forward_dynamics` (with Q = E u) to about 1e-12.

    Parameters
    ----------
    k : ModelConstants
        From :func:`model_constants` (compute it once).
    q1, q3 : float, rad
    dq1, dq3 : float, rad/s
        (q2 and dq2 do not enter the dynamics.)
    p13, p2, p3 : float, N m
        Generalised forces Q1 - Q3, Q2, Q3, from :func:`generalised_forces`.

    Returns
    -------
    (ddq1, ddq2, ddq3) : tuple of float, rad/s^2
    """
    s1, s13, bme, e, ec, bac, den = _pivot_lean(k, q1, q3)
    w = dq1 + dq3
    # right-hand side Q - C - G, row 1 minus row 3 in place of row 1
    r13 = p13 + k.gb1 * s1
    r2 = p2 + k.rb1 * dq1 * dq1 * s1 + k.e0 * w * w * s13
    r3 = p3 + k.g2 * s13
    a2 = (r2 - ec * r3 - bac * r13) / den
    a1 = (r13 - bme * a2) * k.inv_a_c
    return a1, a2, (r3 - e * a2) * k.inv_M13 - a1


def accel_rows(
    k: ModelConstants,
    q1: Array,
    q3: Array,
    dq1: Array,
    dq3: Array,
    p13: Array | float,
    p2: Array | float,
    p3: Array | float,
) -> tuple[Array, Array, Array]:
    """Accelerations of a batch, one array per component: :func:`accel_lean` on arrays.

    Unchecked. The constants may be floats (one plant) or arrays broadcasting against
    the rows (one set of plant parameters per run).

    Parameters
    ----------
    k : ModelConstants
    q1, q3 : ndarray (...,), rad
    dq1, dq3 : ndarray (...,), rad/s
    p13, p2, p3 : float or ndarray (...,), N m
        From :func:`generalised_forces`.

    Returns
    -------
    (ddq1, ddq2, ddq3) : tuple of ndarray (...,), rad/s^2
    """
    s1 = np.sin(q1)
    q13 = q1 + q3
    s13 = np.sin(q13)
    bme = np.cos(q1)
    bme *= k.rb1
    e = np.cos(q13)
    e *= k.e0
    w = dq1 + dq3
    r13 = k.gb1 * s1
    r13 += p13
    s1 *= k.rb1
    s1 *= dq1
    s1 *= dq1
    w *= w
    w *= s13
    w *= k.e0
    r2 = s1 + w
    r2 += p2
    r3 = k.g2 * s13
    r3 += p3
    ec = e * k.inv_M13
    bac = bme * k.inv_a_c
    num = r2 - ec * r3
    num -= bac * r13
    den = k.M22 - ec * e
    den -= bac * bme
    a2 = num
    a2 /= den
    a1 = r13 - bme * a2
    a1 *= k.inv_a_c
    a3 = r3 - e * a2
    a3 *= k.inv_M13
    a3 -= a1
    return a1, a2, a3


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


# -------------------------------------------------------------------- lean path


def fg_lean(
    k: ModelConstants, q1: float, q3: float, dq1: float, dq3: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """f_bar and g_bar of one state with floats, by the kernel's elimination.

    Unchecked: the caller passes finite floats. The drift is :func:`accel_lean` with
    Q = 0; the gain columns are M^-1 E solved with the same elimination (sharing its
    sines, cosines and pivot, which keeps the 100 Hz tick cheap).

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
    s1, s13, bme, e, ec, bac, den = _pivot_lean(k, q1, q3)
    w = dq1 + dq3
    inv_den = 1.0 / den
    # drift: Q = 0 in accel_lean
    r13 = k.gb1 * s1
    r2 = k.rb1 * dq1 * dq1 * s1 + k.e0 * w * w * s13
    r3 = k.g2 * s13
    f2 = (r2 - ec * r3 - bac * r13) * inv_den
    f1 = (r13 - bme * f2) * k.inv_a_c
    f3 = (r3 - e * f2) * k.inv_M13 - f1
    # column 1 of E: (p13, p2, p3) = (-2 E1, 0, E1)
    E1 = k.E1
    g21 = (-ec * E1 + 2.0 * bac * E1) * inv_den
    g11 = (-2.0 * E1 - bme * g21) * k.inv_a_c
    g31 = (E1 - e * g21) * k.inv_M13 - g11
    # column 2 of E: (p13, p2, p3) = (0, E2, -E2)
    E2 = k.E2
    g22 = (E2 + ec * E2) * inv_den
    g12 = -bme * g22 * k.inv_a_c
    g32 = (-E2 - e * g22) * k.inv_M13 - g12
    return f1, f2, f3, g11, g12, g21, g22, g31, g32


def forward_dynamics_lean(
    k: ModelConstants, q1: float, q3: float, dq1: float, dq3: float, u1: float, u2: float
) -> tuple[float, float, float]:
    """Accelerations of one state, Eq. (2), with floats (unchecked).

    :func:`accel_lean` with Q = E u (:func:`generalised_forces`).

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
    return accel_lean(k, q1, q3, dq1, dq3, *generalised_forces(k, u1, u2))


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
