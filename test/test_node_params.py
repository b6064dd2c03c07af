"""The controller's parameter schema as the node sees it, and its start-up checks.

First without ROS: the node's own rows (node_params.NODE_SCHEMA) and the math rows
(param_schema.CONTROLLER_SCHEMA) are the one home of every default, description and range;
build_runtime turns every start-up failure into a ParamError with a one-line reason; the
helpers that warn about params files and unknown names follow rcl's matching rules.

Then through a node (the ``ros`` fixture) and the executable (a subprocess): every
configure or activate failure is one ERROR line and an unconfigured node, the
executable exits 1 with that line, and a params file or a name that gives this node
nothing is a WARN line naming it.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import CONFIG_DIR
from wheelarm_control.errors import ParamError
from wheelarm_control.node_params import (
    DESCRIPTIONS,
    NODE_DEFAULTS,
    NODE_SCHEMA,
    READ_ONLY,
    SCHEMA,
    all_defaults,
    build_runtime,
    coerce_integers,
    node_key_matches,
    override_problem,
    params_file_warning,
    params_files,
    unknown_parameter_warning,
)
from wheelarm_control.param_schema import CONTROLLER_SCHEMA, I_RATED_WHEEL_A
from wheelarm_control.params import NODE_ONLY_KEYS

NUMERIC = [k for k, s in SCHEMA.items() if s.kind in ("float", "int", "floats")]


def test_one_schema_for_defaults_descriptions_and_read_only():
    assert set(NODE_SCHEMA) == set(NODE_ONLY_KEYS)
    assert list(SCHEMA) == list(all_defaults())
    assert {k: s.default for k, s in NODE_SCHEMA.items()} == NODE_DEFAULTS
    assert all_defaults() == {k: s.default for k, s in SCHEMA.items()}
    assert {k: s.describe() for k, s in SCHEMA.items()} == DESCRIPTIONS
    assert {k for k, s in SCHEMA.items() if s.read_only} == READ_ONLY
    assert "rate_hz" in READ_ONLY and "lambda2" not in READ_ONLY
    assert all(DESCRIPTIONS.values())


@pytest.mark.parametrize("key", NUMERIC)
def test_every_number_has_a_finite_range_that_holds_its_default(key):
    spec = SCHEMA[key]
    assert spec.lo is not None and spec.hi is not None, key
    assert math.isfinite(spec.lo) and math.isfinite(spec.hi) and spec.lo < spec.hi
    values = spec.default if spec.kind == "floats" else [spec.default]
    assert all(spec.refusal(v) == "" for v in values)
    # the description shows the range, as `ros2 param describe` does
    assert spec.range_text() in DESCRIPTIONS[key]


def test_config_file_defaults_equal_the_schema():
    data = yaml.safe_load((CONFIG_DIR / "controller.yaml").read_text())
    ((_, section),) = data.items()
    params = section["ros__parameters"]
    for key, spec in SCHEMA.items():
        if key in params:
            got = params[key]
            want = spec.default
            assert (pytest.approx(want) if spec.kind != "names" else want) == got, key


# ---------------------------------------------------------------- build_runtime


def values(**changes):
    out = all_defaults()
    out.update(changes)
    return out


def test_defaults_build():
    rt = build_runtime(values())
    assert rt.cfg.K_lq.shape == (2, 6)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        # no stabilising solution of the Riccati equation: q2 (the wheel angle) unweighted
        ({"q_lq": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]}, r"q_lq = .*r_lq = .*Riccati.*no stabilising"),
        ({"i_max_wheel_a": 25.0}, r"i_max_wheel_a = 25\.0: must be <= 20 \(the wheel drive"),
        ({"i_max_arm_a": 1e300}, r"i_max_arm_a = 1e\+300: must be <= 20"),
        ({"k1": 1e300}, r"k1 = 1e\+300: must be <= 1000; range \(0, 1000\]"),
        ({"rate_hz": 1e-12}, r"rate_hz = 1e-12: must be >= 10"),
        ({"sensor_timeout_periods": 1e9}, r"sensor_timeout_periods = 1000000000\.0: must be <= 50"),
        ({"switch_enabled": "yes"}, r"switch_enabled = 'yes': must be a bool"),
        ({"autostart": 1}, r"autostart = 1: must be a bool"),
    ],
)
def test_build_runtime_refuses_with_the_reason(changes, match):
    with pytest.raises(ParamError, match=match) as info:
        build_runtime(values(**changes))
    assert "\n" not in str(info.value)


def test_build_runtime_robot_yaml_syntax_error_is_one_line(tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("m1: [1,\n", encoding="utf-8")
    with pytest.raises(ParamError, match=r"robot\.yaml: invalid YAML at line 2") as info:
        build_runtime(values(robot_params_file=str(bad)))
    assert "\n" not in str(info.value)


def test_drive_rating_bounds_the_node_not_the_ideal_studies(ctrl):
    # the Section V studies lift the limits on ControllerParams (ideal drives) ...
    ideal = ctrl.replace(i_max_arm_a=1e6, i_max_wheel_a=1e6)
    assert ideal.i_max_wheel_a == 1e6
    # ... the node, which commands real drives, refuses them
    with pytest.raises(ParamError, match="i_max_arm_a"):
        build_runtime(values(i_max_arm_a=1e6))
    assert build_runtime(values(i_max_wheel_a=I_RATED_WHEEL_A)).cfg.ctrl.i_max_wheel_a == 20.0


# ---------------------------------------------------------------- integers and start-up values


@pytest.mark.parametrize(
    ("name", "value", "want"),
    [
        ("lambda2", 2, 2.0),
        ("q_lq", [5, 8, 3, 5, 1, 1], [5.0, 8.0, 3.0, 5.0, 1.0, 1.0]),
        ("lambda2", True, True),  # a bool is no number
        ("lambda2", "2", "2"),
        ("autostart", 1, 1),  # not a float parameter
        ("wheel_joints", [1, 2], [1, 2]),
        ("no_such_parameter", 2, 2),
    ],
)
def test_coerce_integers(name, value, want):
    got = coerce_integers(name, value)
    assert got == want and type(got) is type(want)
    if isinstance(want, list):
        assert all(type(a) is type(b) for a, b in zip(got, want, strict=True))


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("switch_enabled", "yes", r"switch_enabled = 'yes': must be a bool"),
        ("lambda2", 1.5, r"must be >= 2 \(Proposition 1\)"),
        ("rate_hz", 1e-12, r"rate_hz = 1e-12: must be >= 10"),
        ("lambda1", "fast", r"must be a number"),
        ("q_lq", ["a", "b"], r"q_lq = .*must be a list of 6 numbers"),
        ("q_lq", [], r"must be a list of 6 numbers"),
        ("wheel_joints", [1.0, 2.0], r"must be a list of 2 names"),
        ("robot_params_file", 3, r"must be a string"),
    ],
)
def test_override_problem_names_what_cannot_be_declared(name, value, match):
    import re

    assert re.search(match, override_problem(name, value))


def test_override_problem_leaves_other_rules_to_configure():
    assert override_problem("lambda2", 3.0) == ""
    assert override_problem("q_lq", [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0]) == ""  # build_runtime's
    assert override_problem("command_joints", ["a"]) == ""  # checked where it is used


# ---------------------------------------------------------------- params files


def test_params_files_from_the_ros_arguments():
    args = [
        "controller",
        "--executor",
        "single",
        "--ros-args",
        "--params-file",
        "a.yaml",
        "-p",
        "k1:=3",
        "--params-file",
        "b.yaml",
        "--",
        "--params-file",
        "not-ros.yaml",
        "--ros-args",
        "--params-file",
        "c.yaml",
    ]
    assert params_files(args) == ["a.yaml", "b.yaml", "c.yaml"]
    assert params_files(None) == []
    assert params_files(["--ros-args", "--params-file"]) == []


# (key, fqn, applies): what rclpy itself does with these keys (checked by hand against
# Node._parameter_overrides and in test_node_controller.py through a real node)
_MATCHES = [
    ("controller", "/controller", True),
    ("/controller", "/controller", True),
    ("/**", "/controller", True),
    ("/*", "/controller", True),
    ("**", "/controller", True),
    ("/**/controller", "/controller", True),
    ("controler", "/controller", False),
    ("ns/controller", "/controller", False),
    ("/*/controller", "/controller", False),
    ("controller", "/ns/controller", False),
    ("/*", "/ns/controller", False),
    ("/**", "/ns/controller", True),
    ("ns/controller", "/ns/controller", True),
    ("/ns/*", "/ns/controller", True),
    ("/ns/**", "/ns/controller", True),
    ("/*/controller", "/ns/controller", True),
    ("/ns/**/controller", "/ns/controller", True),
    ("/x/controller", "/ns/controller", False),
    ("/**/controller", "/a/ns/controller", True),
    ("/ns/controller", "/a/ns/controller", False),
]


@pytest.mark.parametrize(("key", "fqn", "applies"), _MATCHES)
def test_node_key_matches_as_rcl(key, fqn, applies):
    assert node_key_matches(key, fqn) is applies


def _write(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    return str(path)


DECLARED = set(SCHEMA) | {"use_sim_time"}


def test_params_file_warning(tmp_path):
    ok = _write(tmp_path, "ok.yaml", {"controller": {"ros__parameters": {"k1": 3.0}}})
    assert params_file_warning(ok, "/controller", DECLARED) == ""
    assert params_file_warning(str(CONFIG_DIR / "controller.yaml"), "/controller", DECLARED) == ""
    nested = _write(
        tmp_path, "nested.yaml", "ns:\n  controller:\n    ros__parameters:\n      k1: 3\n"
    )
    assert params_file_warning(nested, "/ns/controller", DECLARED) == ""

    misspelt = _write(tmp_path, "m.yaml", {"controler": {"ros__parameters": {"k1": 3.0}}})
    text = params_file_warning(misspelt, "/controller", DECLARED)
    assert "no section for this node /controller" in text and "'controler'" in text
    assert misspelt in text
    other_ns = params_file_warning(ok, "/robot1/controller", DECLARED)
    assert "no section for this node /robot1/controller" in other_ns

    foreign = _write(tmp_path, "sim.yaml", {"/**": {"ros__parameters": {"duration_s": 3.0}}})
    text = params_file_warning(foreign, "/controller", DECLARED)
    assert "name no parameter of this node" in text and "'/**'" in text

    empty = _write(tmp_path, "empty.yaml", "")
    assert "no section" in params_file_warning(empty, "/controller", DECLARED)
    assert params_file_warning(str(tmp_path / "absent.yaml"), "/controller", DECLARED) == ""


def test_unknown_parameter_warning_suggests_the_name():
    text = unknown_parameter_warning("lamda2", DECLARED)
    assert "'lamda2' is not a parameter of this node" in text
    assert "did you mean 'lambda2'" in text
    assert "did you mean" not in unknown_parameter_warning("duration_s", DECLARED)


def test_math_rows_are_the_params_schema():
    assert all(SCHEMA[k] is CONTROLLER_SCHEMA[k] for k in CONTROLLER_SCHEMA)


# ================================================================ through a node (rclpy)

ERROR_LINE = "[ERROR]"


def _node(ros, *, params=None, cli_args=None, **kwargs):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    overrides = [Parameter("use_sim_time", value=True)]
    overrides += [Parameter(k, value=v) for k, v in (params or {}).items()]
    node = ControllerNode(
        context=ros.context, parameter_overrides=overrides, cli_args=cli_args, **kwargs
    )
    return ros.add(node)


def _lines(err: str, level: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith(level)]


def _bad_robot_yaml(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("m1: [1,\n", encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(
    ("params", "reason"),
    [
        # LQR weights whose Riccati equation has no stabilising solution
        (
            {"q_lq": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
            "q_lq = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], r_lq = [20.0, 10.0]: the LQR Riccati",
        ),
        # a rate whose period overflows the timer: refused by its range first
        ({"rate_hz": 1e-12}, "controller.rate_hz = 1e-12: must be >= 10"),
        # a YAML syntax error in the robot file
        ({"robot_params_file": _bad_robot_yaml}, "invalid YAML at line 2, column 1"),
        # a wrong type (the node declares a bool)
        ({"switch_enabled": "yes"}, "controller.switch_enabled = 'yes': must be a bool"),
        ({"lambda2": 1.5}, "controller.lambda2 = 1.5: must be >= 2 (Proposition 1)"),
        ({"i_max_wheel_a": 1e300}, "controller.i_max_wheel_a = 1e+300: must be <= 20"),
        ({"k1": 1e300}, "controller.k1 = 1e+300: must be <= 1000"),
        ({"sensor_timeout_periods": 1e9}, "controller.sensor_timeout_periods = 1000000000.0"),
        ({"lambda1": 0.0}, "controller.lambda1 = 0.0: must be > 0"),  # inside rclpy's [0, 1000]
    ],
    ids=[
        "lqr-no-solution",
        "rate-overflow",
        "robot-yaml-syntax",
        "wrong-type",
        "proposition-1",
        "current-limit",
        "huge-gain",
        "watchdog-off",
        "open-bound",
    ],
)
def test_every_start_up_failure_is_one_error_line(ros, capfd, tmp_path, params, reason):
    from rclpy.lifecycle import TransitionCallbackReturn

    params = {k: (v(tmp_path) if callable(v) else v) for k, v in params.items()}
    ctrl = _node(ros, params={"autostart": True, **params})  # autostart configures
    err = capfd.readouterr().err
    errors = _lines(err, ERROR_LINE)
    assert len(errors) == 1, err
    assert "configure failed: " in errors[0] and reason in errors[0], errors[0]
    assert "Traceback" not in err
    assert ctrl.lifecycle_state() == "unconfigured" and ctrl.runtime is None
    assert ctrl.start_failure.startswith("configure failed: ") and reason in ctrl.start_failure
    # the same again on a second try (a lifecycle manager, ~/start)
    assert ctrl.trigger_configure() == TransitionCallbackReturn.FAILURE
    again = capfd.readouterr().err
    assert len(_lines(again, ERROR_LINE)) == 1 and reason in again
    assert ctrl.lifecycle_state() == "unconfigured"


def test_a_refused_start_value_keeps_the_default_until_set(ros, capfd):
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    ctrl = _node(ros, params={"autostart": False, "switch_enabled": "yes", "k2": 3})
    assert ctrl.get_parameter("switch_enabled").value is True  # the default
    assert ctrl.get_parameter("k2").value == 3.0  # an integer: taken as the double
    assert ctrl.get_parameter("k2").type_ == Parameter.Type.DOUBLE
    assert ctrl.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert "switch_enabled = 'yes'" in ctrl.start_failure
    (res,) = ctrl.set_parameters([Parameter("switch_enabled", value=False)])
    assert res.successful, res.reason
    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert ctrl.start_failure == "" and ctrl.runtime.cfg.ctrl.switch_enabled is False
    capfd.readouterr()


def test_an_unforeseen_exception_in_configure_is_one_error_line(ros, capfd, monkeypatch):
    from rclpy.lifecycle import TransitionCallbackReturn

    import wheelarm_control.ros.node as node_mod

    ctrl = _node(ros, params={"autostart": False})

    def boom(values):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(node_mod, "build_runtime", boom)
    assert ctrl.trigger_configure() == TransitionCallbackReturn.FAILURE
    err = capfd.readouterr().err
    (line,) = _lines(err, ERROR_LINE)
    assert line.endswith("configure failed: RuntimeError: boom; second line")
    assert ctrl.lifecycle_state() == "unconfigured"


def test_an_activate_failure_is_one_error_line(ros, capfd, monkeypatch):
    from rclpy.lifecycle import TransitionCallbackReturn

    ctrl = _node(ros, params={"autostart": False})
    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    capfd.readouterr()

    def overflow(*args, **kwargs):
        raise OverflowError("timer period out of range")

    monkeypatch.setattr(ctrl, "create_timer", overflow)
    assert ctrl.trigger_activate() == TransitionCallbackReturn.FAILURE
    err = capfd.readouterr().err
    (line,) = _lines(err, ERROR_LINE)
    assert line.endswith("activate failed: OverflowError: timer period out of range")
    assert ctrl.lifecycle_state() == "inactive" and ctrl._timer is None
    monkeypatch.undo()
    assert ctrl.trigger_activate() == TransitionCallbackReturn.SUCCESS


def _params_file(tmp_path, data, name="controller.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return ["--ros-args", "--params-file", str(path)]


def test_params_file_for_another_node_name_warns(ros, capfd, tmp_path):
    args = _params_file(tmp_path, {"controler": {"ros__parameters": {"lambda1": 3.0}}})
    ctrl = _node(ros, params={"autostart": False}, cli_args=args)
    (line,) = _lines(capfd.readouterr().err, "[WARN]")
    assert "no section for this node /controller" in line and "'controler'" in line
    assert ctrl.get_parameter("lambda1").value == 4.0


def test_params_file_for_another_namespace_warns(ros, capfd, tmp_path):
    args = _params_file(tmp_path, {"controller": {"ros__parameters": {"lambda1": 3.0}}})
    _node(ros, params={"autostart": False}, cli_args=args, namespace="robot1")
    (line,) = _lines(capfd.readouterr().err, "[WARN]")
    assert "no section for this node /robot1/controller" in line


def test_params_file_unknown_key_warns_with_the_name(ros, capfd, tmp_path):
    data = {"/**": {"ros__parameters": {"lamda2": 3.0, "k2": 3}}}
    ctrl = _node(ros, params={"autostart": False}, cli_args=_params_file(tmp_path, data))
    (line,) = _lines(capfd.readouterr().err, "[WARN]")
    assert "'lamda2' is not a parameter of this node" in line and "'lambda2'" in line
    assert ctrl.get_parameter("k2").value == 3.0  # the known key still applies


def test_params_file_with_nothing_for_this_node_warns(ros, capfd, tmp_path):
    data = {"/**": {"ros__parameters": {"duration_s": 3.0}}}  # a simulator's file
    _node(ros, params={"autostart": False}, cli_args=_params_file(tmp_path, data))
    warns = _lines(capfd.readouterr().err, "[WARN]")
    assert any("'duration_s' is not a parameter" in w for w in warns)
    assert any("name no parameter of this node" in w for w in warns)


def test_the_config_file_gives_no_warning(ros, capfd):
    args = ["--ros-args", "--params-file", str(CONFIG_DIR / "controller.yaml")]
    _node(ros, params={"autostart": False}, cli_args=args)
    assert _lines(capfd.readouterr().err, "[WARN]") == []


@pytest.mark.parametrize(("key", "fqn", "applies"), _MATCHES)
def test_node_key_matches_agrees_with_rclpy(ros, tmp_path, key, fqn, applies):
    import rclpy

    namespace, name = fqn.rsplit("/", 1)
    args = _params_file(tmp_path, {key: {"ros__parameters": {"probe": 1}}})
    node = rclpy.create_node(name, namespace=namespace or "/", context=ros.context, cli_args=args)
    try:
        assert ("probe" in node._parameter_overrides) is applies
    finally:
        node.destroy_node()


# ---------------------------------------------------------------- the executable

CONTROLLER_EXE = Path(sys.prefix) / "lib" / "wheelarm_control" / "controller"


def _run_controller(ros_env, tmp_path, ros_args, timeout_s=60.0):
    from conftest import next_domain_id

    return subprocess.run(
        [str(CONTROLLER_EXE), "--ros-args", *ros_args],
        env=ros_env(next_domain_id()),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )


@pytest.mark.parametrize(
    ("content", "line_start", "reason"),
    [
        (
            'controller:\n  ros__parameters:\n    switch_enabled: "yes"\n',
            "[ERROR]",
            "configure failed: controller.switch_enabled = 'yes': must be a bool",
        ),
        (
            "controller:\n  ros__parameters:\n    q_lq: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
            "[ERROR]",
            "configure failed: controller.q_lq = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
        ),
        (
            "controller:\n  ros__parameters:\n    lambda1: [1,\n",
            "controller: error: ",
            "Couldn't parse params file",
        ),
    ],
    ids=["wrong-type", "lqr-no-solution", "params-yaml-syntax"],
)
def test_the_executable_exits_nonzero_with_one_line(ros_env, tmp_path, content, line_start, reason):
    path = tmp_path / "bad.yaml"
    path.write_text(content, encoding="utf-8")
    proc = _run_controller(ros_env, tmp_path, ["--params-file", str(path)])
    assert proc.returncode == 1, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(line_start) and reason in lines[0], lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout
