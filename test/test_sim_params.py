"""wheelarm_sim.sim_params: the simulator's parameter schema (pure, no rclpy)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from wheelarm_control.errors import ParamError
from wheelarm_control.params import ROBOT_KEYS, load_robot_params
from wheelarm_sim.sensors import SENSOR_KEYS
from wheelarm_sim.sim_params import DESCRIPTIONS, SIMULATOR_KEYS, SimulatorParams
from wheelarm_sim.sim_run import SimConfig, SimRun

CONFIG = Path(__file__).resolve().parents[1] / "config"


def flatten(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested parameters as ROS flattens them: {"plant_scale": {"m1": 1}} -> plant_scale.m1."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def yaml_values() -> dict[str, Any]:
    with open(CONFIG / "simulator.yaml", encoding="utf-8") as fh:
        return flatten(yaml.safe_load(fh)["/**"]["ros__parameters"])


def test_defaults_are_config_simulator_yaml():
    values = yaml_values()
    assert set(values) == set(SIMULATOR_KEYS)
    assert SimulatorParams.from_mapping(values) == SimulatorParams.defaults()
    defaults = SimulatorParams.defaults().to_mapping()
    assert defaults == values
    # the declared ROS parameter types are those of the file (int stays int, ...)
    assert {k: type(v) for k, v in defaults.items()} == {k: type(v) for k, v in values.items()}
    assert set(DESCRIPTIONS) == set(SIMULATOR_KEYS) and all(DESCRIPTIONS.values())


def test_to_mapping_round_trips():
    values = {
        **SimulatorParams.defaults().to_mapping(),
        "clock_mode": "realtime",
        "imu_rate_hz": 50.0,
        "seed": 7,
        "gyro_bias_rad_s": 0.01,
        "plant_scale.Kt1": 0.9,
        "arm_joints": ["a_l", "a_r"],
    }
    p = SimulatorParams.from_mapping(values)
    assert p.to_mapping() == values
    assert p.plant_scale_factors == {"Kt1": 0.9}
    assert SimulatorParams.from_mapping(p.to_mapping()) == p


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("clock_mode", "fast", "simulator.clock_mode = 'fast': must be lockstep or realtime"),
        ("physics_rate_hz", 0.0, "simulator.physics_rate_hz = 0.0: must be > 0"),
        ("physics_rate_hz", 3000.0, "simulator.physics_rate_hz = 3000.0: 1/rate must be whole"),
        ("imu_rate_hz", 300.0, "simulator.imu_rate_hz = 300.0: must divide physics_rate_hz"),
        ("controller_rate_hz", -100.0, "simulator.controller_rate_hz = -100.0: must be > 0"),
        ("command_timeout_action", "retry", "simulator.command_timeout_action = 'retry': must"),
        ("command_timeout_s", 0.0, "simulator.command_timeout_s = 0.0: must be > 0"),
        ("duration_s", -1.0, "simulator.duration_s = -1.0: must be >= 0"),
        ("initial_q3_deg", math.nan, "simulator.initial_q3_deg = nan: must be finite"),
        ("initial_q1_deg", "90", "simulator.initial_q1_deg = '90': must be a number"),
        ("wheel_joints", ["w"], "simulator.wheel_joints = ['w']: must be 2 non-empty names"),
        ("arm_joints", ["a", ""], "simulator.arm_joints = ['a', '']: must be 2 non-empty"),
        ("seed", -1, "simulator.seed = -1: must be an integer >= 0"),
        ("seed", 1.5, "simulator.seed = 1.5: must be an integer >= 0"),
        ("push_duration_s", -0.1, "simulator.push_duration_s = -0.1: must be >= 0"),
        ("plant_i_max_arm_a", -1.0, "simulator.plant_i_max_arm_a = -1.0: must be >= 0"),
        ("plant_scale.m1", -1.0, "simulator.plant_scale.m1 = -1.0: must be > 0"),
        ("frame_id", 3, "simulator.frame_id = 3: must be a string"),
        ("drop_probability", 1.0, "sensors.drop_probability = 1.0: must be in [0, 1)"),
        ("encoder_counts_per_rev", 2.5, "sensors.encoder_counts_per_rev = 2.5: must be"),
    ],
)
def test_a_bad_value_is_refused_naming_the_key(key, value, message):
    values = {**SimulatorParams.defaults().to_mapping(), key: value}
    with pytest.raises(ParamError, match=re.escape(message)):
        SimulatorParams.from_mapping(values)


def test_unknown_and_missing_keys_are_refused():
    values = SimulatorParams.defaults().to_mapping()
    with pytest.raises(ParamError, match=re.escape("simulator: unknown key(s) plant_scale.m5")):
        SimulatorParams.from_mapping({**values, "plant_scale.m5": 1.0})
    del values["seed"]
    with pytest.raises(ParamError, match=re.escape("simulator: missing key(s) seed")):
        SimulatorParams.from_mapping(values)
    assert set(SENSOR_KEYS) <= set(SIMULATOR_KEYS)
    assert {f"plant_scale.{k}" for k in ROBOT_KEYS} <= set(SIMULATOR_KEYS)


def test_sim_config_in_steps_and_nanoseconds():
    robot = load_robot_params(CONFIG / "robot.yaml")
    p = SimulatorParams.from_mapping(
        {
            **SimulatorParams.defaults().to_mapping(),
            "clock_mode": "lockstep",
            "imu_rate_hz": 50.0,
            "duration_s": 2.5,
            "push_start_s": 0.5,
            "push_duration_s": 0.1,
            "plant_i_max_wheel_a": 8.0,
            "plant_scale.m1": 1.2,
        }
    )
    cfg = SimConfig.from_params(p, robot)
    assert cfg.lockstep and cfg.timeout_zero and cfg.dt_ns == 1_000_000
    assert (cfg.steps_per_period, cfg.every_imu, cfg.every_gyro) == (10, 20, 10)
    assert cfg.period_s == pytest.approx(0.01)
    assert (cfg.duration_steps, cfg.push_start_step, cfg.push_end_step) == (2500, 500, 600)
    assert cfg.i_max_arm_a == math.inf and cfg.i_max_wheel_a == 8.0
    assert cfg.robot == robot.scaled({"m1": 1.2})
    assert cfg.x0 == (math.radians(90.0), 0.0, math.radians(-120.0), 0.0, 0.0, 0.0)
    assert cfg.joint_names == ("wheel_left", "wheel_right", "arm_left", "arm_right")


def test_sim_run_holds_the_plant_until_released_and_ends_at_the_duration():
    robot = load_robot_params(CONFIG / "robot.yaml")
    values = {**SimulatorParams.defaults().to_mapping(), "duration_s": 0.05}
    cfg = SimConfig.from_params(SimulatorParams.from_mapping(values), robot)
    got: dict[str, list] = {"imu": [], "gyro": [], "joints": [], "true": []}
    run = SimRun(
        cfg,
        0,
        on_imu=lambda *a: got["imu"].append(a),
        on_gyro=lambda *a: got["gyro"].append(a),
        on_joints=lambda *a: got["joints"].append(a),
        on_true=lambda *a: got["true"].append(a),
    )
    run.start()
    assert not run.advance_to(30) and run.x == cfg.x0 and not run.live  # held
    assert [t for t, _, _ in got["imu"]] == [0, 10_000_000, 20_000_000, 30_000_000]
    assert run.currents(100.0, math.nan) is None
    run.u = run.currents(1.0, -2.0)
    run.release()
    assert not run.advance_to(70) and run.plant_time_s == pytest.approx(0.04)
    assert run.advance_to(1000) and run.j == 80  # the duration ends the run early
    q1, q2, q3 = run.x[:3]
    # positions as encoders read them, and the joints' rates (the wheel's relative)
    assert got["joints"][-1] == (80_000_000, q2 - q1, q3, run.x[4] - run.x[3], run.x[5])
    assert got["imu"][-1][2] == run.x[3]  # a combined IMU's rate (no bias, no noise here)
    assert got["true"][-1] == (80_000_000, run.x)
    s = run.summary(0.5, periods=8)
    assert s["plant_time_s"] == 0.05 and s["periods"] == 8 and s["sim_s_per_wall_s"] == 0.1


def test_an_absurd_finite_command_never_gives_a_nan_state():
    """1e300 A is finite: the plant stops at its last finite state and says why."""
    robot = load_robot_params(CONFIG / "robot.yaml")
    cfg = SimConfig.from_params(SimulatorParams.defaults(), robot)
    got: list = []
    run = SimRun(
        cfg,
        0,
        on_imu=lambda *a: got.append(a),
        on_gyro=lambda *a: got.append(a),
        on_joints=lambda *a: got.append(a),
        on_true=lambda *a: got.append(a),
    )
    run.start()
    run.u = run.currents(1e300, -1e300)
    run.release()
    run.advance_to(500)
    assert run.diverged and "non-finite" in run.diverged
    assert all(math.isfinite(v) for v in run.x)
    values = [
        v for a in got for item in a[1:] for v in (item if isinstance(item, tuple) else [item])
    ]
    assert values and all(math.isfinite(v) for v in values)  # every message stays finite
    s = run.summary(1.0, periods=50)
    assert s["upright"] is False and s["diverged"] == run.diverged
