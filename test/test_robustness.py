"""Tests of wheelarm_control.outcome, .robustness: criterion, CI, mismatch, sensors, engines."""

import math

import numpy as np
import pytest

from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.outcome import (
    Outcome,
    SuccessCriterion,
    confidence_interval,
    evaluate,
    evaluate_trajectory,
)
from wheelarm_control.supervisor import Mode
from wheelarm_sim import plant
from wheelarm_sim.closed_loop import closed_loop, simulate
from wheelarm_sim.sensors import BatchSensorChain, SensorParams, quantize
from wheelarm_tools import robustness
from wheelarm_tools.robustness import StudySpec, run_study

CRIT = SuccessCriterion()
DEG = math.radians(1.0)


def _trajectory(final_x, T=50):
    """Hand-made trajectory that ends at final_x (N=1), no clipping."""
    x = np.linspace(np.array([math.pi / 2, 0, -2.0, 0, 0, 0]), np.asarray(final_x), T)
    return x[None, :, :3], x[None, :, 3:], np.zeros((1, T), dtype=bool)


# ------------------------------------------------------------------ the criterion


def test_upright_at_rest_succeeds():
    q, dq, sat = _trajectory([0.5 * DEG, 12.0, -0.5 * DEG, 0.5 * DEG, -0.5 * DEG, 0.5 * DEG])
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.SUCCESS


def test_still_moving_fails():
    q, dq, sat = _trajectory([0, 12.0, 0, 0, 2 * DEG, 0])
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.MOVING
    q, dq, sat = _trajectory([0, 12.0, 0, 0, 0, -2 * DEG])
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.MOVING


def test_not_upright_fails():
    q, dq, sat = _trajectory([2 * DEG, 0, 0, 0, 0, 0])
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.NOT_UPRIGHT
    q, dq, sat = _trajectory([0, 0, -1.5 * DEG, 0, 0, 0])
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.NOT_UPRIGHT


def test_over_current_fails_even_when_upright():
    q, dq, sat = _trajectory([0, 0, 0, 0, 0, 0])
    sat[0, 7] = True  # clipped once
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.OVERCURRENT
    lenient = SuccessCriterion(allow_clipping=True)
    assert evaluate_trajectory(q, dq, sat, lenient)[0] == Outcome.SUCCESS


def test_nan_fails_anywhere_in_the_run():
    q, dq, sat = _trajectory([0, 0, 0, 0, 0, 0])
    q[0, 20, 1] = math.nan  # diverged mid-run, final sample looks fine
    assert evaluate_trajectory(q, dq, sat, CRIT)[0] == Outcome.NONFINITE
    final = np.array([[0, 0, math.nan, 0, 0, 0]])
    assert evaluate(final, [0], [False], CRIT)[0] == Outcome.NONFINITE


def test_fault_fails_and_precedence():
    q, dq, sat = _trajectory([0, 0, 0, 0, 0, 0])
    mode = np.full((1, q.shape[1]), int(Mode.LQR))
    mode[0, -1] = int(Mode.FAULT)
    assert evaluate_trajectory(q, dq, sat, CRIT, mode)[0] == Outcome.FAULT
    # several rules fail: the first in Outcome order is reported
    out = evaluate([[0.5, 0, 0.5, 0, 1.0, 0]], [3], [False], CRIT)
    assert out[0] == Outcome.OVERCURRENT


def test_score_is_relative_error():
    s = CRIT.score(np.array([[0.5 * DEG, 99.0, 0, 0, 2 * DEG, 0], [math.nan] * 6]))
    assert s[0] == pytest.approx(2.0)
    assert s[1] == math.inf


# ------------------------------------------------------------------ the interval


def _wilson(k, n, z=1.959963984540054):
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return c - h, c + h


@pytest.mark.parametrize(("k", "n"), [(8, 10), (0, 20), (20, 20), (950, 1000), (1, 3)])
def test_wilson_interval_matches_closed_form(k, n):
    assert confidence_interval(k, n) == pytest.approx(_wilson(k, n), abs=1e-9)


def test_clopper_pearson_on_known_counts():
    # all successes / no success: the one-sided closed forms (alpha/2 = 0.025)
    lo, hi = confidence_interval(10, 10, method="exact")
    assert lo == pytest.approx(0.025 ** (1 / 10)) and hi == 1.0
    lo, hi = confidence_interval(0, 10, method="exact")
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10))
    lo, hi = confidence_interval(8, 10, method="exact")  # tabulated value
    assert (lo, hi) == pytest.approx((0.4439, 0.9748), abs=1e-4)


def test_interval_rejects_bad_counts():
    with pytest.raises(ParamError, match="k, n"):
        confidence_interval(11, 10)
    with pytest.raises(ParamError, match="method"):
        confidence_interval(1, 10, method="normal")


# ------------------------------------------------------------------ the closed loop


def test_closed_loop_without_effects_is_plant_simulate(cfg):
    x0 = plant.initial_state(np.radians([-120.0, -90.0]))
    ref = simulate(cfg, x0, 2.0)
    res = closed_loop(cfg, x0, 2.0)
    np.testing.assert_array_equal(res.final_x[:, :3], ref.q[:, -1])
    np.testing.assert_array_equal(res.final_x[:, 3:], ref.dq[:, -1])


def test_mismatch_reaches_the_plant_only(robot, ctrl, cfg):
    fat = robot.scaled({"m1": 1.1, "Kt2": 0.9})
    x0 = plant.initial_state(np.radians([-120.0]))
    res = closed_loop(cfg, x0, 2.0, plant_robots=[fat])
    # = the nominal controller driving the mismatched plant
    ref = simulate(cfg, x0, 2.0, plant=plant.PlantOptions(robot=fat))
    np.testing.assert_allclose(res.final_x[0, :3], ref.q[0, -1], atol=1e-12)
    # != a controller that knew the true robot
    knew = simulate(make_config(fat, ctrl), x0, 2.0)
    assert np.max(np.abs(res.final_x[0, :3] - knew.q[0, -1])) > 1e-3
    assert cfg.robot == robot


def test_study_builds_the_controller_from_the_nominal_robot(monkeypatch, robot, ctrl):
    seen = []
    real = robustness.make_config

    def spy(r, c):
        seen.append((r, c))
        return real(r, c)

    monkeypatch.setattr(robustness, "make_config", spy)
    spec = StudySpec(robot, ctrl, n_runs=3, mismatch=0.2, duration_s=0.5, sensors=None)
    res = run_study(spec, workers=1)
    assert seen == [(robot, ctrl)]
    assert np.all(np.abs(res.runs.factors - 1.0) <= 0.2)
    assert np.any(np.abs(res.runs.factors - 1.0) > 0.01)


def test_sensor_chain_noise_drops_and_quantisation():
    p = SensorParams(
        imu_noise_std_rad=0.01,
        gyro_noise_std_rad_s=0.02,
        gyro_bias_rad_s=0.005,
        encoder_counts_per_rev=1000,
        drop_probability=0.2,
    )
    n, ticks = 4, 2500
    rngs = [np.random.default_rng([1, i]) for i in range(n)]
    sens = BatchSensorChain(p, rngs, ticks, 1e-3, 0.0)
    x = np.tile([0.3, 1.23456, -0.5, 0.1, 0.0, 0.0], (n, 1))
    sens.observe(0, x)
    est = np.array([sens.measure(k, k * 0.01, 0) for k in range(ticks)])
    assert np.std(est[:, :, 0] - 0.3) == pytest.approx(0.01, rel=0.05)
    held = est[1:, :, 0] == est[:-1, :, 0]  # a dropped IMU message holds the last value
    assert np.mean(held) == pytest.approx(0.2, abs=0.02)
    assert np.mean(est[:, :, 3] - 0.1) == pytest.approx(0.005, abs=0.002)
    assert np.mean(sens.drops[:, 1:]) == pytest.approx(0.2, abs=0.01)
    # q2 = the wheel encoder (q2 - q1, quantised) plus the measured q1, as in the node
    assert np.all(est[:, :, 1] == quantize(1.23456 - 0.3, 1000) + est[:, :, 0])
    assert np.all(est[:, :, 2] == quantize(-0.5, 1000))
    assert np.all(est[:, :, 5] == 0.0)  # constant arm angle: zero difference quotient


# ------------------------------------------------------------------ the engines


@pytest.fixture(scope="module")
def small(robot, ctrl) -> StudySpec:
    return StudySpec(robot, ctrl, n_runs=6, mismatch=0.1, seed=3, duration_s=1.0)


def _same(a, b):
    for x, y in zip(a.runs, b.runs, strict=True):
        np.testing.assert_array_equal(x, y)


def test_small_study_is_independent_of_engine_and_split(small):
    inline = run_study(small, workers=1, chunk_size=6)
    procs = run_study(small, engine="process", workers=2, chunk_size=2)
    _same(inline, procs)
    dask = run_study(small, engine="dask", workers=2, chunk_size=3)
    _same(inline, dask)
    np.testing.assert_array_equal(inline.runs.index, np.arange(6))
    again = run_study(small, workers=1)
    _same(inline, again)
    other = run_study(StudySpec(**{**_fields(small), "seed": 4}), workers=1)
    assert not np.array_equal(other.runs.factors, inline.runs.factors)


def _fields(spec):
    return {f: getattr(spec, f) for f in spec.__dataclass_fields__}


def test_summary_has_stable_keys(robot, ctrl):
    res = run_study(StudySpec(robot, ctrl, n_runs=2, duration_s=0.5), workers=1)
    s = res.summary(worst=2)
    for key in ("runs", "successes", "success_rate", "ci95_wilson", "outcomes", "worst"):
        assert key in s
    assert s["runs"] == 2 and len(s["worst"]) == 2
    assert s["outcomes"]["moving"] + s["outcomes"]["not_upright"] >= 1  # 0.5 s is too short


def test_bad_spec_is_rejected(robot, ctrl):
    with pytest.raises(ParamError, match="mismatch"):
        StudySpec(robot, ctrl, mismatch=1.5)
    with pytest.raises(ParamError, match="engine"):
        run_study(StudySpec(robot, ctrl, n_runs=1, duration_s=0.1), engine="ray", workers=1)
