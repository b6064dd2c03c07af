# ruff: noqa: N803, N806, N815 (the paper's symbols: w T, A, B)
"""The checkable assumptions of the robust law, as pure functions (configure logs them).

The argument is in ``docs/ROBUST_DESIGN.md`` ("The stability argument"); each figure it
states is computed here and ``test/test_robust_margins.py`` checks the document against
these functions. Per channel the observer of :class:`wheelarm_control.robust.RobustSmc`
(gains 2 w T, w^2 T at the period T) on a plant whose input matrix B' differs from the
model's B has, in an eigen-direction of Gamma = B' B^-1 with eigenvalue mu, the error
dynamics (e_s = s - s_hat, e_d = the estimate's error towards its fixed point)

    e_s[k+1] = (1 - 2 a - mu a^2) e_s[k] + mu T e_d[k]
    e_d[k+1] = e_d[k] - w^2 T e_s[k] + T w'[k],          a = w T,

so the characteristic polynomial z^2 - (2 - 2 a - mu a^2) z + (1 - 2 a) (mu = 1: the
plant's B is the model's). By Jury's test it is stable for 0 < mu < (4 - 4 a) / a^2
and a < 1; at mu = 1 that is a < 2 sqrt(2) - 2. In continuous time the same loop is
s^2 + 2 w s + mu w^2, and a disturbance whose rate is w' = delta leaves the steady
error e_d = 2 delta / (mu w).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ParamError
from .params import ControllerParams, RobotParams
from .smc import smc_terms

__all__ = [
    "ESO_WT_STABLE",
    "RobustMargins",
    "boundary_layer",
    "check_robust_design",
    "eso_mu_max",
    "eso_poles",
    "eso_radius",
    "eso_steady_error",
    "gamma_eigenvalues",
    "margin_lines",
    "robust_margins",
    "start_state",
    "u_eq",
]

Array = NDArray[np.float64]

#: Stability limit of w T of the discrete observer on its own model (mu = 1):
#: P(-1) = 4 - 4 a - a^2 > 0.
ESO_WT_STABLE = 2.0 * math.sqrt(2.0) - 2.0


def eso_poles(wT: float, mu: complex = 1.0) -> tuple[complex, complex]:
    """The two poles of the discrete observer's error dynamics (larger modulus first)."""
    a = wT
    tr = 2.0 - 2.0 * a - mu * a * a
    det = 1.0 - 2.0 * a
    root = cmath.sqrt(tr * tr - 4.0 * det)
    p = ((tr + root) / 2.0, (tr - root) / 2.0)
    return (p[0], p[1]) if abs(p[0]) >= abs(p[1]) else (p[1], p[0])


def eso_radius(wT: float, mu: complex = 1.0) -> float:
    """Largest pole modulus; the observer loop is stable when it is below 1."""
    return abs(eso_poles(wT, mu)[0])


def eso_mu_max(wT: float) -> float:
    """Largest real mu of Gamma = B' B^-1 with a stable observer loop (the smallest is 0)."""
    return (4.0 - 4.0 * wT) / (wT * wT)


def eso_steady_error(delta: float, w: float, mu: float = 1.0) -> float:
    """Steady |e_d| for |d'| = delta [rad/s^3]: 2 delta / (mu w) [rad/s^2]."""
    return 2.0 * delta / (mu * w)


def boundary_layer(e_bar: float, k: float, c: float, alpha: float = 1.0) -> float:
    """Half-width of the boundary layer |s| <= atanh(e_bar / (alpha k)) / c [rad/s].

    inf where alpha k <= e_bar: the reaching term no longer dominates the observer error.
    """
    r = e_bar / (alpha * k)
    return math.atanh(r) / c if r < 1.0 else math.inf


def start_state(q3_0_rad: float) -> tuple[float, ...]:
    """The transformation's start, lying on the floor: (pi/2, 0, q3(0), 0, 0, 0)."""
    return (math.pi / 2.0, 0.0, float(q3_0_rad), 0.0, 0.0, 0.0)


def u_eq(robot: RobotParams, ctrl: ControllerParams, x: Array | tuple[float, ...]) -> Array:
    """The equivalent command -B^-1 A of the model at x (6,) or (N, 6) [A], with d_hat = 0."""
    t = smc_terms(robot, ctrl, np.asarray(x, dtype=np.float64))
    return -np.linalg.solve(t.B, t.A[..., None])[..., 0]


def gamma_eigenvalues(
    model: RobotParams, plant: RobotParams, ctrl: ControllerParams, x: tuple[float, ...]
) -> NDArray[np.complex128]:
    """Eigenvalues mu of Gamma = B'(x) B(x)^-1: the plant's input matrix over the model's."""
    b = smc_terms(model, ctrl, np.asarray(x, dtype=np.float64)).B
    bp = smc_terms(plant, ctrl, np.asarray(x, dtype=np.float64)).B
    return np.linalg.eigvals(bp @ np.linalg.inv(b)).astype(np.complex128)


@dataclass(frozen=True, slots=True)
class RobustMargins:
    """The checkable margins of a robust design (:func:`robust_margins`).

    Attributes
    ----------
    wT : float
        Observer bandwidth times control period.
    wT_limit : float
        :data:`ESO_WT_STABLE`.
    poles : (complex, complex)
        Of the observer on its own model (mu = 1).
    radius : float
        Their largest modulus (< 1: stable).
    mu_max : float
        Largest real eigenvalue of B' B^-1 with a stable loop.
    q3_0_deg : float
        The start state checked.
    u_eq_a : (float, float)
        -B^-1 A there [A].
    i_max_a : (float, float)
        The current limits [A].
    """

    wT: float
    wT_limit: float
    poles: tuple[complex, complex]
    radius: float
    mu_max: float
    q3_0_deg: float
    u_eq_a: tuple[float, float]
    i_max_a: tuple[float, float]

    @property
    def u_eq_inside(self) -> bool:
        """The equivalent command at the start is inside the current limits."""
        return all(abs(u) <= i for u, i in zip(self.u_eq_a, self.i_max_a, strict=True))


def robust_margins(
    robot: RobotParams, ctrl: ControllerParams, q3_0_rad: float = math.radians(-120.0)
) -> RobustMargins:
    """The margins of the design ``ctrl`` on its model ``robot`` (pure; configure logs them)."""
    wT = ctrl.eso_bandwidth_rad_s / ctrl.rate_hz
    poles = eso_poles(wT)
    ue = u_eq(robot, ctrl, start_state(q3_0_rad))
    return RobustMargins(
        wT=wT,
        wT_limit=ESO_WT_STABLE,
        poles=poles,
        radius=abs(poles[0]),
        mu_max=eso_mu_max(wT) if wT > 0.0 else math.inf,
        q3_0_deg=math.degrees(q3_0_rad),
        u_eq_a=(float(ue[0]), float(ue[1])),
        i_max_a=(ctrl.i_max_arm_a, ctrl.i_max_wheel_a),
    )


def check_robust_design(m: RobustMargins) -> None:
    """Refuse only a design that is certainly unstable: an observer pole on or outside 1.

    Raises
    ------
    ParamError
        Naming w T, the pole radius and the limit.
    """
    if m.wT > 0.0 and not m.radius < 1.0:
        raise ParamError(
            f"eso_bandwidth_rad_s: w T = {m.wT:.4g} gives the observer a pole of modulus "
            f"{m.radius:.4g} >= 1 (unstable; stable for w T < {ESO_WT_STABLE:.4f})"
        )


def margin_lines(m: RobustMargins) -> list[tuple[bool, str]]:
    """What configure logs of the robust law (False = a warning)."""
    if m.wT == 0.0:
        return [(True, "robust law: observer off (eso_bandwidth_rad_s = 0)")]
    p1, p2 = m.poles
    fmt = (lambda p: f"{p.real:.3f}") if p1.imag == 0.0 else (lambda p: f"{p:.3f}")
    return [
        (
            True,
            f"robust law: observer w T = {m.wT:.4g} (stable below {m.wT_limit:.4f}), poles "
            f"{fmt(p1)}, {fmt(p2)}, radius {m.radius:.4f}; loop stable for eigenvalues of "
            f"B' B^-1 in (0, {m.mu_max:.3g})",
        ),
        (
            m.u_eq_inside,
            f"robust law: u_eq = -B^-1 A at q3(0) = {m.q3_0_deg:g} deg is "
            f"({m.u_eq_a[0]:.3g}, {m.u_eq_a[1]:.3g}) A, "
            + ("inside" if m.u_eq_inside else "BEYOND")
            + f" the limits ({m.i_max_a[0]:g}, {m.i_max_a[1]:g}) A"
            + ("" if m.u_eq_inside else ": there the reaching guarantee does not hold"),
        ),
    ]
