"""Tests of wheelarm_control.estimator: difference quotients and the velocity filter."""

import math

import numpy as np
import pytest

from wheelarm_control.estimator import EstimatorState, estimate, initial_estimator_state


def test_first_sample_has_zero_encoder_velocities():
    x, st = estimate(initial_estimator_state(), 0.1, 0.2, 1.0, -2.0, 0.0, 0.0)
    assert x == (0.1, 1.0, -2.0, 0.2, 0.0, 0.0)
    assert st.t_s == 0.0


def test_difference_quotients_are_exact_for_constant_rates():
    st = initial_estimator_state()
    for n in range(5):
        t = 0.01 * n
        x, st = estimate(st, 0.0, 0.0, 1.0 + 3.0 * t, -2.0 - 0.5 * t, t, 0.0)
    assert x[4] == pytest.approx(3.0, rel=1e-9)
    assert x[5] == pytest.approx(-0.5, rel=1e-9)


def test_filter_is_first_order_low_pass():
    tau, dt = 0.05, 0.01
    st = EstimatorState(0.0, 0.0, 0.0, 0.0, 0.0)
    a = dt / (tau + dt)
    expected = 0.0
    for n in range(1, 200):
        x, st = estimate(st, 0.0, 0.0, 2.0 * n * dt, 0.0, n * dt, tau)
        expected += a * (2.0 - expected)
        assert x[4] == pytest.approx(expected, rel=1e-9)
    assert x[4] == pytest.approx(2.0, rel=1e-6)  # settles on the true rate
    # after one time constant the step response is near 1 - 1/e
    st = EstimatorState(0.0, 0.0, 0.0, 0.0, 0.0)
    for n in range(1, 6):
        x, st = estimate(st, 0.0, 0.0, n * dt, 0.0, n * dt, tau)
    assert 0.5 < x[4] < 1.0 - math.exp(-1.0) + 0.1


def test_repeated_time_keeps_previous_estimate():
    st = EstimatorState(1.0, 0.5, 0.1, 2.0, -1.0)
    x, new = estimate(st, 0.0, 0.3, 0.9, 0.2, 1.0, 0.0)
    assert new is st
    assert x == (0.0, 0.9, 0.2, 0.3, 2.0, -1.0)


def test_non_finite_input_is_passed_through():
    st = EstimatorState(0.0, 0.0, 0.0, 0.0, 0.0)
    x, _ = estimate(st, math.nan, 0.0, 0.01, 0.0, 0.01, 0.0)
    assert math.isnan(x[0])


@pytest.mark.parametrize(
    ("dq2_source", "q1_tau_s"), [("angle", 0.0), ("gyro", 0.0), ("angle", 0.05), ("gyro", 0.05)]
)
@pytest.mark.parametrize("tau_s", [0.0, 0.02])
def test_the_batched_estimator_is_estimate_run_by_run(dq2_source, q1_tau_s, tau_s):
    """BatchEstimator (the batched closed loop's) == estimate on each run's samples,
    with held joint samples (no new one on some ticks)."""
    from wheelarm_control.estimator import BatchEstimator

    rng = np.random.default_rng(3)
    n, ticks, period = 4, 80, 0.01
    batch = BatchEstimator(n, tau_s, dq2_source, q1_tau_s)
    est = [initial_estimator_state() for _ in range(n)]
    stamp = [math.nan] * n
    wheel, arm = np.zeros(n), np.zeros(n)
    for k in range(ticks):
        q1 = 0.3 * np.sin(0.1 * k + np.arange(n)) + 0.01 * rng.standard_normal(n)
        dq1 = rng.standard_normal(n)
        new = rng.random(n) > 0.3 if k else np.ones(n, dtype=bool)
        wheel[new] = (0.05 * k + rng.standard_normal(n))[new]
        arm[new] = (-2.0 + 0.01 * k + 0.1 * rng.standard_normal(n))[new]
        t = k * period - 0.003
        got = batch.estimate(q1, dq1, wheel, arm, new, t)
        for i in range(n):
            if new[i]:
                stamp[i] = t
            x, est[i] = estimate(
                est[i],
                q1[i],
                dq1[i],
                wheel[i] + q1[i],
                arm[i],
                stamp[i],
                tau_s,
                dq2_source,
                q1_tau_s,
            )
            np.testing.assert_allclose(got[i], x, rtol=1e-12, atol=1e-12, err_msg=f"{k}, {i}")


def test_the_batched_estimator_refuses_an_unknown_dq2_source():
    from wheelarm_control.errors import ParamError
    from wheelarm_control.estimator import BatchEstimator

    with pytest.raises(ParamError, match="dq2_source"):
        BatchEstimator(1, 0.0, "imu")
