"""Tests of wheelarm_control.estimator: difference quotients and the velocity filter."""

import math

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
