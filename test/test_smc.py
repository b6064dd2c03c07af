"""Tests of wheelarm_control.smc against the structure of Eq. (7)-(13)."""

import numpy as np
import pytest

from wheelarm_control import model, smc
from wheelarm_control.errors import ParamError, ShapeError
from wheelarm_control.params import ControllerParams


def random_x(n: int, seed: int = 3) -> np.ndarray:
    """States with |q1| <= pi/2 and |q1 + q3| <= pi/2 (where Proposition 1 speaks)."""
    rng = np.random.default_rng(seed)
    q1 = rng.uniform(-np.pi / 2, np.pi / 2, n)
    q13 = rng.uniform(-np.pi / 2, np.pi / 2, n)
    q2 = rng.uniform(-10, 10, n)
    dq = rng.uniform(-3, 3, (n, 3))
    return np.column_stack([q1, q2, q13 - q1, dq])


def xdot(robot, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    ddq = model.forward_dynamics(robot, x[..., :3], x[..., 3:], u)
    return np.concatenate([x[..., 3:], ddq], axis=-1)


def sdot_fd(robot, ctrl: ControllerParams, x: np.ndarray, u: np.ndarray, h: float = 1e-6):
    """ds/dt along the true dynamics: central difference of s(x) along dx/dt."""
    v = xdot(robot, x, u)
    s_plus = smc.sliding_variables(robot, ctrl, x + h * v)
    s_minus = smc.sliding_variables(robot, ctrl, x - h * v)
    return (s_plus - s_minus) / (2 * h)


def test_sdot_equals_A_plus_Bu_for_arbitrary_u(robot, ctrl):
    x = random_x(60)
    u = np.random.default_rng(4).uniform(-10, 10, (60, 2))
    terms = smc.smc_terms(robot, ctrl, x)
    predicted = terms.A + np.einsum("nij,nj->ni", terms.B, u)
    np.testing.assert_allclose(sdot_fd(robot, ctrl, x, u), predicted, rtol=1e-6, atol=1e-6)


def test_eq13_equals_numpy_determinant(robot, ctrl):
    x = random_x(200)
    for lambda2 in (2.0, 3.5):
        tuned = ctrl.replace(lambda2=lambda2)
        terms = smc.smc_terms(robot, tuned, x)
        np.testing.assert_allclose(terms.det_B, np.linalg.det(terms.B), rtol=1e-10)
    # also outside the region of Proposition 1 (13) is an identity
    q = np.random.default_rng(5).uniform(-np.pi, np.pi, (100, 3))
    B = smc.smc_terms(robot, ctrl, np.concatenate([q, np.zeros((100, 3))], -1)).B
    np.testing.assert_allclose(smc.det_B_eq13(robot, 2.0, q), np.linalg.det(B), rtol=1e-10)


def test_det_B_positive_where_proposition1_applies(robot, ctrl):
    assert smc.check_proposition1(robot, ctrl) > 0
    assert np.all(smc.smc_terms(robot, ctrl, random_x(500)).det_B > 0)


@pytest.mark.parametrize("c", [0.0, 1.0, 50.0])
def test_control_law_gives_reaching_law(c, robot, ctrl):
    """With u of (11), ds/dt = -K tanh(c s) (or -K sgn(s) for c = 0), Eq. (12)."""
    tuned = ctrl.replace(c=c)
    x = random_x(40)
    cmd = smc.smc_control(robot, tuned, x)
    assert np.all(cmd.valid)
    K = np.array([tuned.k1, tuned.k2])
    s = cmd.terms.s
    expected = -K * (np.sign(s) if c == 0.0 else np.tanh(c * s))
    np.testing.assert_allclose(sdot_fd(robot, tuned, x, cmd.u), expected, rtol=1e-5, atol=1e-5)


def test_lean_equals_batched(robot, ctrl):
    k = model.model_constants(robot)
    for c in (0.0, 1.0):
        tuned = ctrl.replace(c=c)
        gains = smc.smc_gains(tuned)
        x = random_x(200, seed=11)
        cmd = smc.smc_control(robot, tuned, x)
        th = model.theta_g(robot, x[:, :3])
        dth = model.dtheta_g(robot, x[:, :3], x[:, 3:])
        for n in range(200):
            lean = smc.smc_lean(k, gains, tuple(float(v) for v in x[n]), 0.0)
            assert lean.reason == ""
            np.testing.assert_allclose([lean.u1, lean.u2], cmd.u[n], rtol=1e-11, atol=1e-12)
            np.testing.assert_allclose([lean.s1, lean.s2], cmd.terms.s[n], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(lean.det_B, cmd.terms.det_B[n], rtol=1e-11)
            np.testing.assert_allclose([lean.theta_g, lean.dtheta_g], [th[n], dth[n]], atol=1e-12)


def test_near_singular_B_gives_no_command_and_a_reason(robot, ctrl):
    x = random_x(5)
    cmd = smc.smc_control(robot, ctrl, x, det_B_min=1e6)
    assert not np.any(cmd.valid)
    np.testing.assert_array_equal(cmd.u, 0.0)
    k = model.model_constants(robot)
    lean = smc.smc_lean(k, smc.smc_gains(ctrl), tuple(x[0]), 1e6)
    assert (lean.u1, lean.u2) == (0.0, 0.0)
    assert "near singular" in lean.reason


def test_proposition1_failure_names_lambda2(robot, ctrl):
    heavy_body = robot.scaled({"J1": 20.0})
    assert smc.proposition1_margin(heavy_body, 2.0) < 0
    with pytest.raises(ParamError, match=r"controller\.lambda2 = 2\.0.*Proposition 1"):
        smc.check_proposition1(heavy_body, ctrl)


def test_shape_errors(robot, ctrl):
    with pytest.raises(ShapeError, match=r"x: expected \(\.\.\., 6\), got \(3,\)"):
        smc.smc_terms(robot, ctrl, [0.0, 0.0, 0.0])
    with pytest.raises(ShapeError, match="x: not finite"):
        smc.smc_control(robot, ctrl, [0.0, 0.0, np.nan, 0.0, 0.0, 0.0])
