"""Tests of wheelarm_control.params and param_schema: YAML in, validated frozen dataclasses out."""

import dataclasses
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from wheelarm_control.errors import ParamError, WheelarmError
from wheelarm_control.param_schema import (
    CONTROLLER_KEYS,
    CONTROLLER_SCHEMA,
    I_RATED_ARM_A,
    MAX_SENSOR_TIMEOUT_S,
    check_drive_limits,
)
from wheelarm_control.params import (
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
        ("r_lq", [20.0, 0.0], r"controller\.r_lq.*element 1 = 0: must be >= 0\.001 \(Rlq pos"),
        ("r_lq", "20 10", r"controller\.r_lq.*list of 2 numbers"),
        ("i_max_arm_a", 0.0, r"controller\.i_max_arm_a = 0\.0: must be > 0"),
        ("switch_q3_deg", -10.0, r"controller\.switch_q3_deg"),
        ("switch_enabled", "yes", r"controller\.switch_enabled = 'yes': must be a bool"),
        ("velocity_filter_tau_s", -0.1, r"controller\.velocity_filter_tau_s.*>= 0"),
        (
            "q1_limit_deg",
            200.0,
            r"controller\.q1_limit_deg = 200\.0: must be <= 180; range \(0, 180\]",
        ),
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
    with pytest.raises(ParamError, match="invalid YAML at line 2, column 1") as info:
        load_robot_params(bad)
    assert "\n" not in str(info.value)  # one line in a log
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("just some words\n", encoding="utf-8")
    with pytest.raises(ParamError, match=r"garbage\.yaml: expected a mapping of robot parameters"):
        load_robot_params(garbage)
    flat = tmp_path / "flat.yaml"
    flat.write_text(yaml.safe_dump(controller_mapping()), encoding="utf-8")
    assert load_controller_params(flat) == ControllerParams.defaults()


# ---------------------------------------------------------------- the schema's ranges

_NUMERIC = [k for k, s in CONTROLLER_SCHEMA.items() if s.kind in ("float", "floats")]


def _with(key, number):
    """The YAML form with key (or its first element) set to number."""
    values = controller_mapping()
    if CONTROLLER_SCHEMA[key].kind == "floats":
        values[key] = [number, *list(values[key])[1:]]
    else:
        values[key] = number
    return values


def _outside(spec):
    """A number just below and one just above the range (the open ends themselves)."""
    below = spec.lo if spec.lo_open else spec.lo - max(1e-6, abs(spec.lo) * 1e-6)
    above = spec.hi if spec.hi_open else spec.hi + max(1e-6, abs(spec.hi) * 1e-6)
    return below, above


def _inside(spec):
    """The closed ends, or a number just inside an open one."""
    lo = spec.lo + max(1e-9, abs(spec.lo) * 1e-9) if spec.lo_open else spec.lo
    hi = spec.hi - max(1e-9, abs(spec.hi) * 1e-9) if spec.hi_open else spec.hi
    return lo, hi


@pytest.mark.parametrize("key", _NUMERIC)
def test_every_number_is_refused_outside_its_range(key):
    spec = CONTROLLER_SCHEMA[key]
    below, above = _outside(spec)
    with pytest.raises(ParamError, match=rf"controller\.{key} = .*must be >=? .*; range") as lo:
        ControllerParams.from_mapping(_with(key, below))
    assert spec.range_text() in str(lo.value)
    if spec.drive_bound:  # the drive rating: the node's check, not the ideal studies'
        ControllerParams.from_mapping(_with(key, above))
        with pytest.raises(ParamError, match=rf"controller\.{key} = .*must be <= .*rated"):
            check_drive_limits(ControllerParams.from_mapping(_with(key, above)))
    else:
        with pytest.raises(ParamError, match=rf"controller\.{key} = .*must be <=? .*; range"):
            ControllerParams.from_mapping(_with(key, above))
    for edge in (math.inf, -math.inf, math.nan):
        with pytest.raises(ParamError, match=rf"controller\.{key}"):
            ControllerParams.from_mapping(_with(key, edge))


@pytest.mark.parametrize("key", [k for k in _NUMERIC if k not in ("rate_hz",)])
def test_every_number_is_accepted_at_its_ends(key):
    spec = CONTROLLER_SCHEMA[key]
    for number in _inside(spec):
        values = _with(key, number)
        if key == "sensor_timeout_periods":
            values["rate_hz"] = 1000.0  # 50 periods = 50 ms
        ctrl = ControllerParams.from_mapping(values)
        check_drive_limits(ctrl)


def test_rate_ends_and_the_timeout_rule():
    values = _with("rate_hz", 10.0)
    values["sensor_timeout_periods"] = 3.0
    assert ControllerParams.from_mapping(values).rate_hz == 10.0
    assert ControllerParams.from_mapping(_with("rate_hz", 1000.0)).rate_hz == 1000.0
    # 3 periods at 10 Hz are 0.3 s: fine; 6 periods are 0.6 s: the watchdog is too slow
    values["sensor_timeout_periods"] = 6.0
    with pytest.raises(
        ParamError, match=r"sensor_timeout_periods = 6\.0: must be <= 5 at rate_hz = 10"
    ):
        ControllerParams.from_mapping(values)
    values["sensor_timeout_periods"] = 5.0
    assert ControllerParams.from_mapping(values).sensor_timeout_periods == 5.0


def test_integers_are_taken_for_floats():
    values = controller_mapping()
    values.update(lambda2=3, k1=2, rate_hz=100, q_lq=[5, 8, 3, 5, 1, 1], i_max_wheel_a=12)
    ctrl = ControllerParams.from_mapping(values)
    assert ctrl.lambda2 == 3.0 and isinstance(ctrl.lambda2, float)
    assert ctrl.q_lq == (5.0, 8.0, 3.0, 5.0, 1.0, 1.0)
    assert all(isinstance(v, float) for v in ctrl.q_lq)
    with pytest.raises(ParamError, match="must be a number"):
        ControllerParams.from_mapping({**values, "lambda2": True})


def test_drive_limits(ctrl):
    check_drive_limits(ctrl)
    check_drive_limits(ctrl.replace(i_max_arm_a=I_RATED_ARM_A))
    with pytest.raises(ParamError, match=r"i_max_arm_a = 20\.5: must be <= 20 \(the arm drive"):
        check_drive_limits(ctrl.replace(i_max_arm_a=20.5))


_FINITE_OR_NOT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-2e4, max_value=2e4),
    st.integers(min_value=-(10**6), max_value=10**6),
)


@settings(max_examples=400, deadline=None)
@given(key=st.sampled_from(_NUMERIC), number=_FINITE_OR_NOT)
def test_property_accepted_exactly_inside_the_range(key, number):
    """from_mapping accepts a number iff it is finite and inside the row's range (the
    timeout also within MAX_SENSOR_TIMEOUT_S); a refusal names the key."""
    spec = CONTROLLER_SCHEMA[key]
    values = _with(key, number)
    x = float(number)
    inside = math.isfinite(x) and (
        spec.refusal(x) == "" or (spec.drive_bound and spec.refusal(min(x, spec.hi)) == "")
    )
    if key in ("sensor_timeout_periods", "rate_hz") and inside:
        inside = values["sensor_timeout_periods"] / values["rate_hz"] <= MAX_SENSOR_TIMEOUT_S
    try:
        ctrl = ControllerParams.from_mapping(values)
    except ParamError as err:
        assert not inside, (key, number, str(err))
        assert f"controller.{key}" in str(err) or "sensor_timeout_periods" in str(err)
    else:
        assert inside, (key, number)
        assert ctrl.to_mapping()[key] == pytest.approx(values[key])
