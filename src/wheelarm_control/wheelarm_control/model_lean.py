"""The closed-form elimination of Eq. (1)-(2) (unchecked): the lean single-state path
and its array twin.

M q'' = Q - C - G is solved by elimination, for generalised forces
Q = E u + [tau, 0, 0] (tau: an external pitch torque on the body), unchecked, in two
flavours with the same formulas:

* on floats with ``math.*`` (the 1 kHz plant of the node, the 100 Hz tick):
  ``accel_lean`` and the lean single-state wrappers ``fg_lean``,
  ``forward_dynamics_lean``, ``dynamics_lean``;
* on numpy arrays, one array per component: ``accel_rows`` (the batched simulations;
  the constants may be arrays too, one value per run).

``generalised_forces`` gives Q in the kernel's form for either. The constants ``k``
are :func:`wheelarm_control.model.model_constants` (compute them once); every result
equals the checked batched path of :mod:`wheelarm_control.model`
(``forward_dynamics``, ``f_bar``, ``g_bar``) to about 1e-12.

The elimination uses the structure of M(q), Eq. (1): M11, M13 = M31 = M33 and M22 are
constant and M12 - M23 = r beta1 cos q1, so subtracting row 3 from row 1 leaves
(M11 - M13) (q1'' + ...) and one scalar division per state remains.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .model import ModelConstants

__all__ = [
    "accel_lean",
    "accel_rows",
    "dynamics_lean",
    "fg_lean",
    "forward_dynamics_lean",
    "generalised_forces",
]

Array = NDArray[np.float64]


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
    on arrays; both equal :func:`~wheelarm_control.model.forward_dynamics` (with Q = E u)
    to about 1e-12.

    Parameters
    ----------
    k : ModelConstants
        From :func:`~wheelarm_control.model.model_constants` (compute it once).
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
        From :func:`~wheelarm_control.model.model_constants`.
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
