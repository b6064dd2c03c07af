"""The live server's rules (wheelarm_tools.live_rules, pure) and its one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wheelarm_control.errors import ParamError
from wheelarm_tools.live_rules import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    NEVER_WRITABLE,
    NOT_SET,
    STRING,
    LiveOptions,
    ParamTypeError,
    coerce_value,
    host_warning,
    split_param_key,
    write_refusal,
)

LIVE = Path(sys.prefix) / "lib" / "wheelarm_tools" / "live"


@pytest.mark.parametrize(
    "topic", ["motor_command", "/motor_command", "/effort_controller/commands", "/clock"]
)
@pytest.mark.parametrize("allow", [False, True])
def test_motor_commands_and_the_clock_are_never_writable(topic, allow):
    assert "never writable" in write_refusal(topic, allow)


def test_other_topics_are_writable_only_with_allow_publish():
    assert "--allow-publish" in write_refusal("/imu/data", False)
    assert write_refusal("/imu/data", True) == ""
    assert set(NEVER_WRITABLE) == {"/motor_command", "/effort_controller/commands", "/clock"}


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "localhost", "::1"])
def test_loopback_hosts_need_no_warning(host):
    assert host_warning(host) == ""


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "robot.example"])
def test_any_other_host_is_warned_about(host):
    assert "no authentication" in host_warning(host)


def test_defaults_are_loopback_no_publish_and_bounded():
    o = LiveOptions()
    assert o.host == "127.0.0.1" and o.allow_publish is False
    assert o.param_nodes == ("/controller", "/simulator")
    assert set(o.services) == {"/controller/start", "/controller/stop", "/controller/reset"}
    assert min(o.max_message_bytes, o.max_subscriptions, o.backlog) > 0


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("port", 70000, "--port"),
        ("max_message_bytes", 10, "--max-message-bytes"),
        ("max_subscriptions", 0, "--max-subscriptions"),
        ("backlog", 0, "--backlog"),
        ("call_timeout_s", float("nan"), "--call-timeout-s"),
        ("param_nodes", ("controller",), "--param-node"),
    ],
)
def test_out_of_range_options_are_refused_naming_the_option(field, value, match):
    with pytest.raises(ParamError, match=match):
        LiveOptions(**{field: value})


def test_parameter_names_map_to_the_longest_owning_node():
    nodes = ("/controller", "/simulator", "/r1/controller")
    assert split_param_key("/controller.k1", nodes) == ("/controller", "k1")
    assert split_param_key("/r1/controller.plant_scale.m1", nodes) == (
        "/r1/controller",
        "plant_scale.m1",
    )
    assert split_param_key("/other.k1", nodes) is None
    assert split_param_key("/controller.", nodes) is None


def test_values_take_the_declared_ros_type():
    assert coerce_value(3, DOUBLE) == 3.0 and isinstance(coerce_value(3, DOUBLE), float)
    assert coerce_value(4.0, INTEGER) == 4 and isinstance(coerce_value(4.0, INTEGER), int)
    assert coerce_value([1, 2.5], DOUBLE_ARRAY) == [1.0, 2.5]
    assert coerce_value(True, BOOL) is True
    assert coerce_value("x", STRING) == "x"
    assert coerce_value(7, NOT_SET) == 7  # the node decides
    for value, ros_type in ((True, DOUBLE), (2.5, INTEGER), ("1", DOUBLE), (1, BOOL), (1, STRING)):
        with pytest.raises(ParamTypeError):
            coerce_value(value, ros_type)


def test_the_executable_refuses_a_bad_option_in_one_line():
    out = subprocess.run(
        [str(LIVE), "--port", "70000"], capture_output=True, text=True, timeout=60, check=False
    )
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert lines == ["live: error: --port 70000: must be in [0, 65535]"], out.stderr


def test_clock_stamp_is_read_from_the_cdr_as_rclpy_serializes_it():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from wheelarm_tools.live_rules import clock_stamp_ns

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 345_000_000
    assert clock_stamp_ns(serialize_message(msg)) == 12_345_000_000
    big_endian = b"\x00\x00\x00\x00" + (12).to_bytes(4, "big") + (5).to_bytes(4, "big")
    assert clock_stamp_ns(big_endian) == 12_000_000_005
    assert clock_stamp_ns(b"\x00\x01") is None
