"""Tests of wheelarm_control.model and model_lean against the equations' structure (oracles)."""

import numpy as np
import pytest

from wheelarm_control import model, model_lean
from wheelarm_control.errors import ShapeError


def random_states(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform([-np.pi / 2, -5.0, -np.pi], [np.pi / 2, 5.0, np.pi / 3], size=(n, 3))
    dq = rng.uniform(-3.0, 3.0, size=(n, 3))
    return q, dq


def potential_energy(robot, q: np.ndarray) -> np.ndarray:
    """g times the height of each COG above the rear axle, summed (from Fig. 3)."""
    p = robot
    h_body = p.m1 * p.l1 * np.cos(q[..., 0])
    h_arms = 2.0 * (p.m3 * p.l2 + p.m4 * p.L) * np.cos(q[..., 0] + q[..., 2])
    return p.g * (h_body + h_arms)


def test_M_symmetric_positive_definite(robot):
    q, _ = random_states(200)
    Mq = model.M(robot, q)
    assert Mq.shape == (200, 3, 3)
    np.testing.assert_array_equal(Mq, np.swapaxes(Mq, -1, -2))
    assert np.all(np.linalg.eigvalsh(Mq) > 0.0)


def test_C_is_christoffel_of_M(robot):
    """C = (dM/dt) dq - 1/2 d/dq (dq^T M dq), derivatives of M by central differences."""
    q, dq = random_states(50)
    h = 1e-6
    dM = np.empty((50, 3, 3, 3))  # dM[..., k, i, j] = d M_ij / d q_k
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        dM[:, k] = (model.M(robot, q + e) - model.M(robot, q - e)) / (2 * h)
    dM_dt = np.einsum("nkij,nk->nij", dM, dq)
    term1 = np.einsum("nij,nj->ni", dM_dt, dq)
    term2 = 0.5 * np.einsum("nkij,ni,nj->nk", dM, dq, dq)
    np.testing.assert_allclose(model.C(robot, q, dq), term1 - term2, atol=1e-7)


def test_G_is_gradient_of_potential(robot):
    q, _ = random_states(50)
    h = 1e-6
    grad = np.empty((50, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        grad[:, k] = (potential_energy(robot, q + e) - potential_energy(robot, q - e)) / (2 * h)
    np.testing.assert_allclose(model.G(robot, q), grad, atol=1e-7)


def test_E_eliminated_by_row_combination(robot):
    """Rows 1 + 2 x row 2 + row 3 of E vanish: the basis of Eq. (16)."""
    E = model.E(robot)
    np.testing.assert_allclose(E[0] + 2 * E[1] + E[2], 0.0, atol=1e-15)
    assert E[0, 0] == -2 * robot.n1 * robot.Kt1
    assert E[1, 1] == 2 * robot.n2 * robot.Kt2


def test_forward_dynamics_satisfies_eq1(robot):
    q, dq = random_states(40)
    u = np.random.default_rng(2).uniform(-5, 5, size=(40, 2))
    ddq = model.forward_dynamics(robot, q, dq, u)
    lhs = np.einsum("nij,nj->ni", model.M(robot, q), ddq) + model.C(robot, q, dq)
    lhs += model.G(robot, q)
    np.testing.assert_allclose(lhs, u @ model.E(robot).T, atol=1e-10)
    fg = model.f_bar(robot, q, dq) + np.einsum("nij,nj->ni", model.g_bar(robot, q), u)
    np.testing.assert_allclose(ddq, fg, atol=1e-10)


def test_batched_equals_loop_and_broadcasts(robot):
    q, dq = random_states(5)
    u = np.array([1.0, -2.0])
    batch = model.forward_dynamics(robot, q, dq, u)  # u broadcast over the batch
    for n in range(5):
        np.testing.assert_allclose(batch[n], model.forward_dynamics(robot, q[n], dq[n], u))
    grid = model.theta_g(robot, np.zeros((4, 7, 3)))
    assert grid.shape == (4, 7)


def test_zeta_is_dalpha_dq3_and_dzeta_by_finite_differences(robot):
    q3 = np.linspace(-np.pi, np.pi / 2, 101)
    h = 1e-6
    dalpha = (model.alpha(robot, q3 + h) - model.alpha(robot, q3 - h)) / (2 * h)
    np.testing.assert_allclose(model.zeta(robot, q3), dalpha, atol=1e-8)
    dzeta = (model.zeta(robot, q3 + h) - model.zeta(robot, q3 - h)) / (2 * h)
    np.testing.assert_allclose(model.dzeta_dq3(robot, q3), dzeta, atol=1e-8)


def test_theta_g_points_at_the_centre_of_gravity(robot):
    """theta_g is the angle from the vertical to the rear axle -> COG line (Fig. 3)."""
    q, dq = random_states(100)
    p = robot
    w_body, w_arm = p.m1 * p.l1, 2 * (p.m3 * p.l2 + p.m4 * p.L)
    x = w_body * np.sin(q[:, 0]) + w_arm * np.sin(q[:, 0] + q[:, 2])
    y = w_body * np.cos(q[:, 0]) + w_arm * np.cos(q[:, 0] + q[:, 2])
    np.testing.assert_allclose(model.theta_g(robot, q), np.arctan2(x, y), atol=1e-12)
    h = 1e-6
    rate = (model.theta_g(robot, q + h * dq) - model.theta_g(robot, q - h * dq)) / (2 * h)
    np.testing.assert_allclose(model.dtheta_g(robot, q, dq), rate, atol=1e-7)
    # theta_g = 0 and q3 = 0 together give q1 = 0; q3(0) = -120 deg gives 60 deg.
    assert model.theta_g(robot, [0.0, 0.0, 0.0]) == 0.0
    start = model.theta_g(robot, [np.pi / 2, 0.0, np.radians(-120.0)])
    assert np.degrees(start) == pytest.approx(60.0, abs=0.05)


def test_lean_path_equals_batched_path(robot):
    q, dq = random_states(300, seed=7)
    u = np.random.default_rng(8).uniform(-10, 10, size=(300, 2))
    k = model.model_constants(robot)
    fb = model.f_bar(robot, q, dq)
    gb = model.g_bar(robot, q)
    ddq = model.forward_dynamics(robot, q, dq, u)
    for n in range(300):
        lean = model_lean.fg_lean(k, q[n, 0], q[n, 2], dq[n, 0], dq[n, 2])
        np.testing.assert_allclose(lean[:3], fb[n], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lean[3:], gb[n].ravel(), rtol=1e-12, atol=1e-12)
        x = (*q[n], *dq[n])
        dx = model_lean.dynamics_lean(k, x, u[n, 0], u[n, 1])
        np.testing.assert_allclose(dx[:3], dq[n], rtol=0, atol=0)
        np.testing.assert_allclose(dx[3:], ddq[n], rtol=1e-12, atol=1e-12)


def _reference_accel(robot, q, dq, u, tau):
    """M^-1 (E u + [tau, 0, 0] - C - G) by a dense solve (the oracle)."""
    rhs = u @ model.E(robot).T - model.C(robot, q, dq) - model.G(robot, q)
    rhs[..., 0] += tau
    return np.linalg.solve(model.M(robot, q), rhs[..., None])[..., 0]


def test_kernel_matches_forward_dynamics(robot):
    """accel_rows and accel_lean with Q = E u are M^-1 (E u - C - G), Eq. (1)-(2)."""
    q, dq = random_states(300, seed=11)
    u = np.random.default_rng(12).uniform(-10, 10, size=(300, 2))
    k = model.model_constants(robot)
    ref = model.forward_dynamics(robot, q, dq, u)
    f = model_lean.generalised_forces(k, u[:, 0], u[:, 1])
    rows = np.stack(model_lean.accel_rows(k, q[:, 0], q[:, 2], dq[:, 0], dq[:, 2], *f), axis=-1)
    np.testing.assert_allclose(rows, ref, rtol=1e-12, atol=1e-12)
    for n in range(300):
        fn = model_lean.generalised_forces(k, float(u[n, 0]), float(u[n, 1]))
        lean = model_lean.accel_lean(k, q[n, 0], q[n, 2], dq[n, 0], dq[n, 2], *fn)
        assert all(isinstance(v, float) for v in lean)
        np.testing.assert_allclose(lean, ref[n], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lean, rows[n], rtol=1e-13, atol=1e-13)


def test_kernel_body_torque_is_a_generalised_force_on_q1(robot):
    q, dq = random_states(100, seed=13)
    u = np.random.default_rng(14).uniform(-5, 5, size=(100, 2))
    tau = np.random.default_rng(15).uniform(-20, 20, size=100)
    k = model.model_constants(robot)
    ref = _reference_accel(robot, q, dq, u, tau)
    f = model_lean.generalised_forces(k, u[:, 0], u[:, 1], tau)
    rows = np.stack(model_lean.accel_rows(k, q[:, 0], q[:, 2], dq[:, 0], dq[:, 2], *f), axis=-1)
    np.testing.assert_allclose(rows, ref, rtol=1e-12, atol=1e-12)
    for n in range(0, 100, 7):
        fn = model_lean.generalised_forces(k, u[n, 0], u[n, 1], tau[n])
        lean = model_lean.accel_lean(k, q[n, 0], q[n, 2], dq[n, 0], dq[n, 2], *fn)
        np.testing.assert_allclose(lean, ref[n], rtol=1e-12, atol=1e-12)


def test_kernel_with_per_run_constants(robot):
    """Constants stacked as arrays (one robot per run) give each run its own dynamics."""
    q, dq = random_states(4, seed=16)
    u = np.random.default_rng(17).uniform(-5, 5, size=(4, 2))
    robots = [robot.scaled({"m1": f, "Kt2": 2.0 - f}) for f in (0.8, 0.95, 1.1, 1.25)]
    ks = [model.model_constants(r) for r in robots]
    kk = model.ModelConstants(*(np.array(v) for v in zip(*ks, strict=True)))
    f = model_lean.generalised_forces(kk, u[:, 0], u[:, 1], 0.5)
    rows = np.stack(model_lean.accel_rows(kk, q[:, 0], q[:, 2], dq[:, 0], dq[:, 2], *f), axis=-1)
    for n, r in enumerate(robots):
        ref = _reference_accel(r, q[n], dq[n], u[n], 0.5)
        np.testing.assert_allclose(rows[n], ref, rtol=1e-12, atol=1e-12)


def test_fg_lean_is_the_kernel_split_into_drift_and_gain(robot):
    """f_bar = accel(Q = 0); g_bar u = accel(Q = E u) - accel(Q = 0)."""
    q, dq = random_states(100, seed=18)
    k = model.model_constants(robot)
    for n in range(100):
        args = (k, q[n, 0], q[n, 2], dq[n, 0], dq[n, 2])
        fg = model_lean.fg_lean(*args)
        np.testing.assert_allclose(fg[:3], model_lean.accel_lean(*args, 0.0, 0.0, 0.0), atol=1e-12)
        for j, u in enumerate(((1.0, 0.0), (0.0, 1.0))):
            acc = model_lean.forward_dynamics_lean(*args, *u)
            gain = np.subtract(acc, fg[:3])
            np.testing.assert_allclose(gain, fg[3 + j :: 2], rtol=1e-10, atol=1e-11)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda r: model.M(r, [0.0, 0.0]), r"q: expected \(\.\.\., 3\), got \(2,\)"),
        (lambda r: model.C(r, [0.0] * 3, [[0.0] * 4]), r"dq: expected \(\.\.\., 3\)"),
        (lambda r: model.forward_dynamics(r, [0.0] * 3, [0.0] * 3, [1.0]), r"u: expected"),
        (lambda r: model.G(r, [0.0, np.nan, 0.0]), "q: not finite"),
        (lambda r: model.zeta(r, np.inf), "q3: not finite"),
    ],
)
def test_shape_errors_name_the_argument(call, match, robot):
    with pytest.raises(ShapeError, match=match):
        call(robot)
