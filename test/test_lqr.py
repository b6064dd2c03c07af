"""Tests of wheelarm_control.lqr: linearisation and the LQR gain of Eq. (27)-(28)."""

import numpy as np
import pytest

from wheelarm_control import lqr, model
from wheelarm_control.errors import ShapeError

Q_LQ = np.diag([5.0, 8.0, 3.0, 5.0, 1.0, 1.0])
R_LQ = np.diag([20.0, 10.0])


def rhs(robot, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.concatenate([x[3:], model.forward_dynamics(robot, x[:3], x[3:], u)])


def test_linearization_matches_finite_differences(robot):
    A_bar, B_bar = lqr.linearize(robot)
    h = 1e-6
    A_fd = np.empty((6, 6))
    B_fd = np.empty((6, 2))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        A_fd[:, j] = (rhs(robot, e, np.zeros(2)) - rhs(robot, -e, np.zeros(2))) / (2 * h)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        B_fd[:, j] = (rhs(robot, np.zeros(6), e) - rhs(robot, np.zeros(6), -e)) / (2 * h)
    np.testing.assert_allclose(A_bar, A_fd, atol=1e-7)
    np.testing.assert_allclose(B_bar, B_fd, atol=1e-7)
    # q2 does not enter: the linearisation at xr = [0, q2(ts), 0, ...] is the same
    xr = np.array([0.0, 3.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rhs(robot, xr, np.zeros(2)), 0.0, atol=1e-15)


def test_lqr_closed_loop_stable_and_riccati_residual_small(robot):
    A_bar, B_bar = lqr.linearize(robot)
    res = lqr.lqr(A_bar, B_bar, Q_LQ, R_LQ)
    assert res.K.shape == (2, 6)
    S = res.S
    residual = A_bar.T @ S + S @ A_bar - S @ B_bar @ np.linalg.solve(R_LQ, B_bar.T @ S) + Q_LQ
    assert np.max(np.abs(residual)) < 1e-8 * max(1.0, np.max(np.abs(S)))
    np.testing.assert_allclose(S, S.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(S) > 0)
    closed = np.linalg.eigvals(A_bar - B_bar @ res.K)
    assert np.all(closed.real < 0)
    np.testing.assert_allclose(np.sort_complex(closed), np.sort_complex(res.E))
    np.testing.assert_allclose(lqr.lqr_gain(robot, Q_LQ, R_LQ), res.K)


def test_scalar_lqr_closed_form():
    """dx = a x + b u, cost q x^2 + r u^2: K = (a + sqrt(a^2 + b^2 q / r)) / b."""
    a, b, q, r = 1.5, 2.0, 3.0, 0.5
    res = lqr.lqr([[a]], [[b]], [[q]], [[r]])
    assert res.K[0, 0] == pytest.approx((a + np.sqrt(a * a + b * b * q / r)) / b)


def test_lqr_shape_errors(robot):
    A_bar, B_bar = lqr.linearize(robot)
    with pytest.raises(ShapeError, match=r"Q: expected \(6, 6\), got \(5, 5\)"):
        lqr.lqr(A_bar, B_bar, np.eye(5), R_LQ)
    with pytest.raises(ShapeError, match="R: must be symmetric"):
        lqr.lqr(A_bar, B_bar, Q_LQ, [[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ShapeError, match=r"B: expected \(6, m\)"):
        lqr.lqr(A_bar, B_bar[:3], Q_LQ, R_LQ)


@pytest.mark.parametrize("q_scale", [1e300, 1e155, 1e100])
def test_an_absurd_but_finite_weight_fails_with_no_warning(robot, q_scale):
    """Q = 1e100 I and more overflows inside scipy's balancing, which warned on a NaN cast
    ("invalid value encountered in cast", a stray line on a node's stderr) before it
    failed: the failure is the whole answer (node_params makes it a ParamError)."""
    import warnings

    A, B = lqr.linearize(robot)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises((np.linalg.LinAlgError, ValueError)):
            lqr.lqr(A, B, q_scale * np.eye(6), np.eye(2))
