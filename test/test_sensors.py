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
