"""Sensor models (pure, no rclpy): off by default, seeded, each effect as specified."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelarm_control.errors import ParamError
from wheelarm_sim.sensors import SENSOR_KEYS, DelayLine, SensorModel, SensorParams, quantize


def test_all_off_by_default_is_identity_and_draws_nothing():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    m = SensorModel(SensorParams.off(), rng)
    assert m.imu_pitch(0.3) == 0.3 and m.gyro_rate(-1.5) == -1.5 and m.encoder(2.0) == 2.0
    assert not any(m.dropped() for _ in range(100))
    assert rng.bit_generator.state == state


def test_noise_is_seeded_and_has_the_given_std():
    p = SensorParams.from_mapping(
        {**SensorParams.off().to_mapping(), "imu_noise_std_rad": 0.01, "gyro_noise_std_rad_s": 0.1}
    )
    a = SensorModel(p, np.random.default_rng(42))
    b = SensorModel(p, np.random.default_rng(42))
    xa = np.array([a.imu_pitch(0.0) for _ in range(5000)])
    xb = np.array([b.imu_pitch(0.0) for _ in range(5000)])
    np.testing.assert_array_equal(xa, xb)
    assert xa.std() == pytest.approx(0.01, rel=0.05) and abs(xa.mean()) < 1e-3
    g = np.array([a.gyro_rate(1.0) for _ in range(5000)])
    assert g.std() == pytest.approx(0.1, rel=0.05)


def test_gyro_bias_is_added():
    p = SensorParams.from_mapping({**SensorParams.off().to_mapping(), "gyro_bias_rad_s": 0.02})
    assert SensorModel(p, np.random.default_rng()).gyro_rate(1.0) == pytest.approx(1.02)


def test_quantize_counts_whole_lines():
    res = 2 * math.pi / 1000
    assert quantize(0.0, 1000) == 0.0
    assert quantize(res * 3.7, 1000) == pytest.approx(3 * res)
    assert quantize(-res * 0.2, 1000) == pytest.approx(-res)
    assert quantize(1.234, 0) == 1.234
    x = np.linspace(-7, 7, 1001)
    err = np.array([v - quantize(v, 4096) for v in x])
    assert err.min() >= 0 and err.max() < 2 * math.pi / 4096


def test_drops_have_the_given_probability():
    p = SensorParams.from_mapping({**SensorParams.off().to_mapping(), "drop_probability": 0.25})
    m = SensorModel(p, np.random.default_rng(1))
    assert np.mean([m.dropped() for _ in range(20000)]) == pytest.approx(0.25, abs=0.02)


def test_delay_line_releases_after_the_latency_in_order():
    d: DelayLine[int] = DelayLine(20)
    for t in range(0, 100, 10):
        d.push(t, t)
    assert list(d.pop_due(25)) == [0]
    assert list(d.pop_due(50)) == [10, 20, 30]
    assert len(d) == 6
    assert list(DelayLine(0).pop_due(0)) == []
    z: DelayLine[str] = DelayLine(0)
    z.push(5, "a")
    assert list(z.pop_due(5)) == ["a"]
    with pytest.raises(ParamError, match="latency_ns"):
        DelayLine(-1)


@pytest.mark.parametrize(
    "key,value",
    [
        ("imu_noise_std_rad", -0.1),
        ("encoder_counts_per_rev", 1.5),
        ("drop_probability", 1.0),
        ("joint_latency_s", math.nan),
        ("gyro_bias_rad_s", "x"),
    ],
)
def test_from_mapping_rejects_bad_values(key, value):
    with pytest.raises(ParamError, match=key):
        SensorParams.from_mapping({**SensorParams.off().to_mapping(), key: value})


def test_from_mapping_rejects_unknown_and_missing_keys():
    with pytest.raises(ParamError, match="unknown"):
        SensorParams.from_mapping({**SensorParams.off().to_mapping(), "magic": 1})
    with pytest.raises(ParamError, match="missing"):
        SensorParams.from_mapping({k: 0 for k in SENSOR_KEYS[1:]})


class _ScriptedDraws:
    """A generator stand-in that hands SensorModel the chain's pre-drawn values."""

    def __init__(self, normals, uniforms):
        self.normals = list(normals)
        self.uniforms = list(uniforms)

    def standard_normal(self):
        return self.normals.pop(0)

    def random(self):
        return self.uniforms.pop(0)


def test_batch_chain_is_sensor_model_plus_estimate_on_the_same_draws():
    """BatchSensorChain == the simulator's SensorModel + the controller's estimate."""
    from wheelarm_control.conventions import (
        q2_from_wheel_encoders,
        q3_from_arm_encoders,
        wheel_encoder_from_q2,
    )
    from wheelarm_control.estimator import estimate, initial_estimator_state
    from wheelarm_sim.sensors import BatchSensorChain

    p = SensorParams(
        imu_noise_std_rad=0.01,
        gyro_noise_std_rad_s=0.02,
        gyro_bias_rad_s=0.005,
        encoder_counts_per_rev=4096,
        imu_latency_s=0.002,
        gyro_latency_s=0.001,
        joint_latency_s=0.003,
        drop_probability=0.2,
    )
    dt, sub, ticks, tau = 1e-3, 10, 300, 0.02
    steps = (ticks - 1) * sub
    t = np.arange(steps + 1) * dt
    # a smooth trajectory of the true state (the arm lifts, the body tips, wheels roll)
    X = np.stack(
        [
            0.5 * np.cos(t),
            2.0 * np.sin(0.7 * t),
            -2.0 + t / 3,
            -0.5 * np.sin(t),
            1.4 * np.cos(0.7 * t),
            np.full_like(t, 1 / 3),
        ],
        axis=-1,
    )
    chain = BatchSensorChain(p, [np.random.default_rng(7)], ticks, dt, tau)
    got = []
    for i in range(steps + 1):
        chain.observe(i, X[i][None])
        if i % sub == 0:
            got.append(chain.measure(i // sub, i * dt, i)[0])

    normals = [v for k in range(ticks) for v in (chain.imu[0, k] / 0.01, chain.gyro[0, k] / 0.02)]
    uniforms = [0.0 if dropped else 0.999 for dropped in chain.drops[0].ravel()]
    model = SensorModel(p, _ScriptedDraws(normals, uniforms))
    lat = [round(v / dt) for v in (p.imu_latency_s, p.gyro_latency_s, p.joint_latency_s)]
    est = initial_estimator_state()
    q1 = dq1 = wheel = arm = stamp = math.nan
    for k in range(ticks):
        i = k * sub
        xi, xg, xj = (X[max(i - n, 0)] for n in lat)
        q1_m = model.imu_pitch(xi[0])
        dq1_m = model.gyro_rate(xg[3])
        wheel_m = model.encoder(wheel_encoder_from_q2(xj[1], xj[0]))
        arm_m = model.encoder(xj[2])
        if not model.dropped():
            q1 = q1_m
        if not model.dropped():
            dq1 = dq1_m
        if not model.dropped():
            wheel, arm, stamp = wheel_m, arm_m, k * sub * dt - p.joint_latency_s
        q2 = q2_from_wheel_encoders(wheel, wheel, q1)
        x, est = estimate(est, q1, dq1, q2, q3_from_arm_encoders(arm, arm), stamp, tau)
        np.testing.assert_allclose(got[k], x, rtol=1e-12, atol=1e-12, err_msg=f"tick {k}")
    assert np.count_nonzero(chain.drops) > 0.1 * chain.drops.size  # the drops were exercised
