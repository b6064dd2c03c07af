"""Metrics on constructed time series with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelarm_control import metrics
from wheelarm_control.errors import ShapeError


def series(n: int = 101) -> tuple[np.ndarray, ...]:
    t = np.linspace(0.0, 1.0, n) + 5.0  # times need not start at 0
    q = np.zeros((n, 3))
    q[:, 1] = 2.0 + np.sin(math.pi * (t - 5.0))  # wheel: up by 1 rad at t = 5.5, back
    q[:, 0] = np.where(t < 5.595, 0.5, 0.001)
    q[:, 2] = np.where(t < 5.295, -0.2, 0.0)
    dq = np.zeros((n, 3))
    dq[:, 1] = np.where(t < 5.795, 0.3, -0.002)
    u = np.zeros((n, 2))
    u[10, 0] = -3.5
    u[20, 1] = 7.25
    u[30, 1] = -7.0
    mode = np.where(t < 5.425, 1, 2)
    return t, q, dq, u, mode


def test_each_metric() -> None:
    t, q, dq, u, mode = series()
    assert metrics.max_wheel_angle(q[:, 1]) == pytest.approx(1.0)
    assert metrics.peak_currents(u) == (3.5, 7.25)
    assert metrics.switch_time(t, mode) == pytest.approx(0.43)
    assert math.isnan(metrics.switch_time(t, np.ones_like(mode)))
    assert metrics.settling_time(t, q[:, 0], 0.01) == pytest.approx(0.6)
    assert metrics.settling_time(t, np.zeros(t.size), 0.01) == 0.0
    assert math.isnan(metrics.settling_time(t, np.ones(t.size), 0.5))
    assert metrics.final_state(q, dq) == (0.001, 0.0, -0.002)


def test_transformation_metrics_and_json() -> None:
    t, q, dq, u, mode = series()
    m = metrics.transformation_metrics(t, q, dq, u, mode, r_m=0.2)
    assert m.max_travel_m == pytest.approx(0.2)
    assert m.settle_time_s == pytest.approx(0.8)  # dq2 is the last to enter its band
    j = m.to_json()
    assert j["max_wheel_angle_deg"] == pytest.approx(math.degrees(1.0))
    assert j["switch_time_s"] == pytest.approx(0.43)
    assert j["final_dq2_deg_s"] == pytest.approx(math.degrees(-0.002))
    none = metrics.transformation_metrics(t, q, dq, u, np.ones_like(mode), r_m=0.2).to_json()
    assert none["switch_time_s"] is None


def test_shape_errors_name_the_argument() -> None:
    t, q, dq, u, mode = series()
    with pytest.raises(ShapeError, match="u: expected"):
        metrics.peak_currents(u[:, 0])
    with pytest.raises(ShapeError, match="q: expected 101 samples"):
        metrics.transformation_metrics(t, q[:-1], dq, u, mode, r_m=0.2)
    with pytest.raises(ShapeError, match="q2: not finite"):
        metrics.max_wheel_angle(np.array([0.0, np.nan]))
