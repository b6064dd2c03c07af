"""Tests of wheelarm_control.stability: Section IV, Assumption 1 and Theorem 1."""

import math

import numpy as np
import pytest
import scipy.linalg

from wheelarm_control import model, smc, stability
from wheelarm_control.errors import ShapeError


@pytest.fixture(scope="module")
def sec(robot, ctrl) -> stability.SectionIV:
    """Section IV's quantities for the reference robot and the default controller."""
    return stability.section4(robot, ctrl)


def test_assumption1_holds_with_the_reference_robot(sec):
    margins = stability.assumption1_margins(sec)
    assert set(margins) == set(stability.ASSUMPTION1)
    assert all(m > 0 for m in margins.values()), margins
    assert stability.assumption1_holds(sec)


def test_printed_P_breaks_assumption1(robot, ctrl, sec):
    """Reading note (i): P = R^T diag(40, 1) R has p12 < 0, contrary to (24)."""
    printed = ctrl.replace(p_rotation_rad=-math.pi / 100)  # R^T diag R = R(-a) diag R(-a)^T
    printed_sec = stability.section4(robot, printed)
    assert printed_sec.p12 < 0
    assert printed_sec.p11 == pytest.approx(sec.p11)
    assert not stability.assumption1_holds(printed_sec)


def test_P_from_rotation(sec):
    R = np.array(
        [
            [math.cos(math.pi / 100), -math.sin(math.pi / 100)],
            [math.sin(math.pi / 100), math.cos(math.pi / 100)],
        ]
    )
    np.testing.assert_allclose(sec.P, R @ np.diag([40.0, 1.0]) @ R.T)
    np.testing.assert_allclose(np.linalg.eigvalsh(sec.P), [1.0, 40.0])


def test_gamma_is_min_eigenvalue(sec):
    """Eigenvalues of P^1/2 U^-1 P^1/2 = generalised eigenvalues of (P, U)."""
    U = np.diag([sec.U1, sec.U2])
    assert sec.gamma == pytest.approx(scipy.linalg.eigh(sec.P, U, eigvals_only=True)[0], rel=1e-10)
    # E lies inside the ellipsoid x^T U x < 1 of (43)
    phi = np.linspace(0, 2 * np.pi, 721)
    w, v = np.linalg.eigh(sec.P)
    pts = (v @ (np.sqrt(sec.gamma / w)[:, None] * np.array([np.cos(phi), np.sin(phi)]))).T
    np.testing.assert_allclose(stability.V(sec, pts[:, 0], pts[:, 1]), sec.gamma, rtol=1e-10)
    assert np.all(np.einsum("ni,ij,nj->n", pts, U, pts) <= 1.0 + 1e-12)


def test_F1_F2_bounds_lemma1(sec):
    th = np.linspace(-np.pi / 2, np.pi / 2, 2001)
    den = sec.d1 + sec.d2 * np.cos(th)
    F1 = (sec.a1 + sec.a2 * np.cos(th)) / den
    assert np.all(sec.F1_min - 1e-12 <= F1) and np.all(sec.F1_max + 1e-12 >= F1)
    assert np.all(sec.b1 / den >= sec.F2_min - 1e-12)


def test_vdot_negative_inside_E(sec):
    th, dth = np.meshgrid(np.linspace(-1.3, 1.3, 261), np.linspace(-8.0, 8.0, 321))
    inside = stability.in_E(sec, th, dth) & ((th != 0) | (dth != 0))
    assert inside.sum() > 1000  # the grid covers E well
    assert np.all(np.abs(th[inside]) <= np.pi / 2)
    assert np.all(stability.Vdot(sec, th[inside], dth[inside]) < 0.0)


def test_vdot_is_derivative_of_V_along_18(sec):
    rng = np.random.default_rng(0)
    th, dth = rng.uniform(-1.2, 1.2, 50), rng.uniform(-5, 5, 50)
    h = 1e-6
    dd = stability.reduced_dynamics(sec, th, dth)
    fd = stability.V(sec, th + h * dth, dth + h * dd) - stability.V(sec, th - h * dth, dth - h * dd)
    np.testing.assert_allclose(stability.Vdot(sec, th, dth), fd / (2 * h), rtol=1e-6, atol=1e-6)


def test_reduced_dynamics_match_the_full_model_on_the_surface(robot, ctrl, sec):
    """State with q3 = dq3 = 0 and s1 = 0; u keeps s on the surface (A + B u = 0)."""
    rng = np.random.default_rng(1)
    th = rng.uniform(-1.4, 1.4, 100)
    dth = rng.uniform(-4.0, 4.0, 100)
    q2 = rng.uniform(-3, 3, 100)
    dq2 = -ctrl.lambda1 * th - ctrl.lambda2 * dth
    zeros = np.zeros(100)
    x = np.column_stack([th, q2, zeros, dth, dq2, zeros])
    cmd = smc.smc_control(robot, ctrl, x)  # s = 0 so the reaching term vanishes
    np.testing.assert_allclose(cmd.terms.s, 0.0, atol=1e-12)
    ddq = model.forward_dynamics(robot, x[:, :3], x[:, 3:], cmd.u)
    np.testing.assert_allclose(ddq[:, 2], 0.0, atol=1e-9)  # q3 stays at 0
    # theta_g = q1 here, and ddtheta_g = ddq1 + dzeta dq3^2 + zeta ddq3 = ddq1
    np.testing.assert_allclose(
        stability.reduced_dynamics(sec, th, dth), ddq[:, 0], rtol=1e-9, atol=1e-9
    )
    # (17): ddq2 = -lambda1 dtheta_g - lambda2 ddtheta_g
    np.testing.assert_allclose(
        ddq[:, 1], -ctrl.lambda1 * dth - ctrl.lambda2 * ddq[:, 0], rtol=1e-9, atol=1e-9
    )


def test_boundary_crossing_at_minus_76_7_deg(robot, ctrl, sec):
    roots = stability.boundary_q3(robot, ctrl)
    deg = np.degrees(roots)
    assert np.any(np.abs(deg + 76.7) <= 0.1), deg
    assert deg.max() == pytest.approx(-76.7, abs=0.1)  # the crossing nearest 0 (Fig. 4)
    th0 = stability.initial_theta_g(robot, roots)
    np.testing.assert_allclose(stability.V(sec, th0, 0.0), sec.gamma, rtol=1e-9)
    # just above the crossing the start is outside E, just below inside
    q = np.radians([-76.6, -76.8])
    assert list(stability.in_E(sec, stability.initial_theta_g(robot, q), 0.0)) == [False, True]


def test_initial_theta_g_is_model_theta_g(robot):
    q3 = np.radians(np.linspace(-180, 0, 19))
    q = np.column_stack([np.full(19, np.pi / 2), np.zeros(19), q3])
    np.testing.assert_allclose(stability.initial_theta_g(robot, q3), model.theta_g(robot, q))


def test_shape_errors(sec):
    with pytest.raises(ShapeError, match="do not broadcast"):
        stability.V(sec, np.zeros(3), np.zeros(4))
    with pytest.raises(ShapeError, match="theta_g: not finite"):
        stability.in_E(sec, np.nan, 0.0)
