"""Tests of wheelarm_control.params: YAML in, validated frozen dataclasses out."""

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from wheelarm_control.errors import ParamError, WheelarmError
from wheelarm_control.params import (
    CONTROLLER_KEYS,
    NODE_ONLY_KEYS,
    ROBOT_KEYS,
    ControllerParams,
    RobotParams,
    load_controller_params,
    load_robot_params,
)

CONFIG = Path(__file__).resolve().parents[1] / "config"


def robot_mapping() -> dict:
    with open(CONFIG / "robot.yaml", encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def controller_mapping() -> dict:
    with open(CONFIG / "controller.yaml", encoding="utf-8") as fh:
        params = yaml.safe_load(fh)["/**"]["ros__parameters"]
    return {k: v for k, v in params.items() if k not in NODE_ONLY_KEYS}


def test_reference_robot_loads():
    robot = load_robot_params(CONFIG / "robot.yaml")
    assert robot.r == 0.2
    assert robot.beta1 == pytest.approx(robot.m1 * robot.l1)
    assert robot.beta2 == pytest.approx(robot.m3 * robot.l2 + robot.m4 * robot.L)
    assert robot.to_mapping() == {k: float(v) for k, v in robot_mapping().items()}
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.m1 = 1.0  # type: ignore[misc]


def test_controller_yaml_equals_defaults():
    assert load_controller_params(CONFIG / "controller.yaml") == ControllerParams.defaults()
    assert set(controller_mapping()) == set(CONTROLLER_KEYS)


def test_controller_deg_keys_become_rad(ctrl):
    assert ctrl.switch_theta_g_rad == pytest.approx(math.radians(10.0))
    assert ctrl.switch_dq2_rad_s == pytest.approx(math.radians(10.0))
    assert ctrl.q1_limit_rad == pytest.approx(math.radians(100.0))
    back = ControllerParams.from_mapping(ctrl.to_mapping())
    assert back == ctrl


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("m1", -1.0, r"robot\.m1 = -1\.0: must be > 0"),
        ("L", 0.0, r"robot\.L = 0\.0: must be > 0"),
        ("J3", "heavy", r"robot\.J3 = 'heavy': must be a number"),
        ("g", float("nan"), r"robot\.g = nan: must be finite"),
        ("r", True, r"robot\.r = True: must be a number"),
    ],
)
def test_robot_bad_values(key, value, match):
    values = robot_mapping()
    values[key] = value
    with pytest.raises(ParamError, match=match):
        RobotParams.from_mapping(values)


def test_robot_unknown_and_missing_keys():
    values = robot_mapping()
    values["m5"] = 1.0
    with pytest.raises(ParamError, match=r"unknown key.*m5"):
        RobotParams.from_mapping(values)
    values = robot_mapping()
    del values["Kt2"]
    with pytest.raises(ParamError, match=r"missing key.*Kt2"):
        RobotParams.from_mapping(values)
    assert len(ROBOT_KEYS) == 17


def test_robot_scaled(robot):
    heavier = robot.scaled({"m1": 1.1})
    assert heavier.m1 == pytest.approx(1.1 * robot.m1)
    assert heavier.m2 == robot.m2
    with pytest.raises(ParamError, match="m9"):
        robot.scaled({"m9": 2.0})
    with pytest.raises(ParamError, match="must be > 0"):
        robot.scaled({"m1": -1.0})


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("lambda2", 1.5, r"controller\.lambda2 = 1\.5: must be >= 2 \(Proposition 1\)"),
        ("lambda1", 0.0, r"controller\.lambda1 = 0\.0: must be > 0"),
        ("k1", -2.0, r"controller\.k1 = -2\.0: must be > 0"),
        ("k2", 0.0, r"controller\.k2"),
        ("c", -1.0, r"controller\.c = -1\.0: must be >= 0"),
        ("p_diag", [40.0], r"controller\.p_diag = \[40\.0\]: must have 2 elements"),
        ("p_diag", [40.0, -1.0], r"controller\.p_diag.*must be > 0"),
        ("q_lq", [5.0, 8.0, 3.0, 5.0, 1.0], r"controller\.q_lq.*must have 6 elements"),
        ("q_lq", [5.0, 8.0, 3.0, -5.0, 1.0, 1.0], r"controller\.q_lq.*must be >= 0"),
        ("r_lq", [20.0, 0.0], r"controller\.r_lq.*must be > 0"),
        ("r_lq", "20 10", r"controller\.r_lq.*list of 2 numbers"),
        ("i_max_arm_a", 0.0, r"controller\.i_max_arm_a = 0\.0: must be > 0"),
        ("switch_q3_deg", -10.0, r"controller\.switch_q3_deg"),
        ("switch_enabled", "yes", r"controller\.switch_enabled = 'yes': must be a bool"),
        ("velocity_filter_tau_s", -0.1, r"controller\.velocity_filter_tau_s.*>= 0"),
        ("q1_limit_deg", 200.0, r"controller\.q1_limit_deg = 200\.0: must be in \(0, 180\]"),
        ("rate_hz", "fast", r"controller\.rate_hz = 'fast': must be a number"),
    ],
)
def test_controller_bad_values(key, value, match):
    values = controller_mapping()
    values[key] = value
    with pytest.raises(ParamError, match=match):
        ControllerParams.from_mapping(values)


def test_controller_unknown_and_missing_keys():
    values = controller_mapping()
    values["lambda4"] = 1.0
    with pytest.raises(ParamError, match=r"unknown key.*lambda4"):
        ControllerParams.from_mapping(values)
    values = controller_mapping()
    del values["lambda2"]
    with pytest.raises(ParamError, match=r"missing key.*lambda2"):
        ControllerParams.from_mapping(values)
    with pytest.raises(ParamError, match="expected a mapping"):
        ControllerParams.from_mapping([1, 2])  # type: ignore[arg-type]


def test_replace_validates(ctrl):
    assert ctrl.replace(c=50.0).c == 50.0
    with pytest.raises(ParamError, match="lambda2"):
        ctrl.replace(lambda2=1.0)


def test_param_error_is_value_error():
    assert issubclass(ParamError, ValueError)
    assert issubclass(ParamError, WheelarmError)


def test_load_errors(tmp_path):
    with pytest.raises(ParamError, match="cannot read"):
        load_robot_params(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("m1: [1,\n", encoding="utf-8")
    with pytest.raises(ParamError, match="invalid YAML"):
        load_robot_params(bad)
    flat = tmp_path / "flat.yaml"
    flat.write_text(yaml.safe_dump(controller_mapping()), encoding="utf-8")
    assert load_controller_params(flat) == ControllerParams.defaults()
