"""Linear state feedback near the upright target, Eq. (27)-(28).

The dynamics (2) are linearised analytically at the upright equilibrium x = 0 (which,
since q2 does not enter the dynamics, is also the linearisation at
xr = [0, q2(ts), 0, 0, 0, 0]), and the continuous-time LQR gain comes from
scipy's algebraic Riccati solver. Done once at configure time, never in the tick.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ShapeError
from .model import _E, _M, model_constants
from .params import RobotParams

__all__ = ["LqrResult", "linearize", "lqr", "lqr_gain"]

Array = NDArray[np.float64]


class LqrResult(NamedTuple):
    """Solution of the continuous LQR problem.

    Attributes
    ----------
    K : ndarray (m, n)
        Optimal gain, u = -K x.
    S : ndarray (n, n)
        Stabilising solution of A^T S + S A - S B R^-1 B^T S + Q = 0.
    E : ndarray (n,) complex
        Closed-loop eigenvalues, eig(A - B K).
    """

    K: Array
    S: Array
    E: NDArray[np.complex128]


def linearize(robot: RobotParams) -> tuple[Array, Array]:
    """Analytic linearisation of (2) at the upright equilibrium, Eq. (27)-(28).

    At x = 0 with u = 0 the accelerations vanish and C is quadratic in dq, so only
    the gravity gradient and the constant M(0)^-1 E remain:
    ``A_bar = [[0, I], [-M0^-1 dG/dq, 0]]``, ``B_bar = [[0], [M0^-1 E]]``.

    Parameters
    ----------
    robot : RobotParams

    Returns
    -------
    A_bar : ndarray (6, 6), 1/s and 1/s^2
    B_bar : ndarray (6, 2), rad/(s^2 A) in the last three rows
        For x = [q1, q2, q3, dq1, dq2, dq3], u = [u1, u2].
    """
    k = model_constants(robot)
    M0 = _M(k, np.zeros(3))
    b1g = k.beta1 * k.g
    b2g = 2.0 * k.beta2 * k.g
    dG_dq = np.array([[-(b1g + b2g), 0.0, -b2g], [0.0, 0.0, 0.0], [-b2g, 0.0, -b2g]])
    A_bar = np.zeros((6, 6))
    A_bar[:3, 3:] = np.eye(3)
    A_bar[3:, :3] = -np.linalg.solve(M0, dG_dq)
    B_bar = np.zeros((6, 2))
    B_bar[3:, :] = np.linalg.solve(M0, _E(k))
    return A_bar, B_bar


def _square(name: str, value: ArrayLike, n: int) -> Array:
    """Check that value is a finite symmetric (n, n) matrix."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (n, n):
        raise ShapeError(f"{name}: expected ({n}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"{name}: not finite")
    if not np.allclose(a, a.T):
        raise ShapeError(f"{name}: must be symmetric")
    return a


def lqr(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike) -> LqrResult:
    """Continuous-time LQR: minimise the integral of x^T Q x + u^T R u.

    .. math:: J = \\int_0^\\infty (x^T Q x + u^T R u)\\, dt, \\quad u = -K x,
              K = R^{-1} B^T S

    Parameters
    ----------
    A : array_like (n, n)
    B : array_like (n, m)
    Q : array_like (n, n)
        Symmetric, positive semidefinite.
    R : array_like (m, m)
        Symmetric, positive definite.

    Returns
    -------
    LqrResult
        ``K, S, E``.

    Raises
    ------
    ShapeError
        If a matrix has the wrong shape, is not finite or not symmetric.
    numpy.linalg.LinAlgError, ValueError
        The Riccati equation has no finite stabilising solution (scipy's errors; no
        warning is printed for a Q or R whose scale overflows inside it).

    See Also
    --------
    scipy.linalg.solve_continuous_are
    """
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ShapeError(f"A: expected (n, n), got {A.shape}")
    n = A.shape[0]
    B = np.asarray(B, dtype=np.float64)
    if B.ndim != 2 or B.shape[0] != n:
        raise ShapeError(f"B: expected ({n}, m), got {B.shape}")
    m = B.shape[1]
    Q = _square("Q", Q, n)
    R = _square("R", R, m)
    import scipy.linalg  # here: a process that never solves one (the simulator) skips 0.2 s

    # a finite but absurd Q or R (1e300) overflows inside scipy's balancing, which then
    # warns on a NaN cast before it fails: the failure is the answer, the warning noise
    with np.errstate(all="ignore"):
        S = scipy.linalg.solve_continuous_are(A, B, Q, R)
    if not np.all(np.isfinite(S)):
        raise np.linalg.LinAlgError("Failed to find a finite solution.")
    K = np.linalg.solve(R, B.T @ S)
    return LqrResult(K, S, np.linalg.eigvals(A - B @ K))


def lqr_gain(robot: RobotParams, Q: ArrayLike, R: ArrayLike) -> Array:
    """The gain Klq of u = -Klq (x - xr), Eq. (27)-(28).

    Parameters
    ----------
    robot : RobotParams
    Q : array_like (6, 6)
        Qlq, e.g. ``np.diag([5, 8, 3, 5, 1, 1])``.
    R : array_like (2, 2)
        Rlq, e.g. ``np.diag([20, 10])``.

    Returns
    -------
    K_lq : ndarray (2, 6), A/rad and A s/rad
    """
    A_bar, B_bar = linearize(robot)
    return lqr(A_bar, B_bar, Q, R).K
