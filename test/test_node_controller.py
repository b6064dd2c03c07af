"""The lifecycle controller node, driven tick by tick in sim time by a scripted robot.

Covers the lifecycle and its services, parameters (a params file, the node's
set_parameters service as `ros2 param set` uses it) and every safety case of the
issue: the bad input is published, then the node is in FAULT, commands zero current,
and is still alive (it keeps publishing and a ~/reset recovers it).
"""

from __future__ import annotations

import math

import pytest
import yaml
from ros_helpers import PERIOD_NS, ScriptedRobot, call, make_controller, stamp_ns

from conftest import CONFIG_DIR

FAULT, IDLE, SMC, LQR = 3, 0, 1, 2


@pytest.fixture
def rig(ros):
    """An active controller and a connected scripted robot, 3 good ticks done."""
    ctrl = make_controller(ros)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    for k in range(1, 4):
        st = robot.tick(k * PERIOD_NS)
    assert st.mode == SMC
    return ctrl, robot


def command_at(robot, t_ns, timeout_s=5.0):
    """The motor_command stamped t_ns, waited for with a message if it does not come."""
    robot.ros.wait_for(
        lambda: any(stamp_ns(c.header.stamp) == t_ns for c in robot.commands),
        timeout_s,
        lambda: (
            f"motor_command at t = {t_ns} ns (last ones at "
            f"{[stamp_ns(c.header.stamp) for c in robot.commands[-3:]]} ns)"
        ),
    )
    return robot.last_command(t_ns)


def assert_fault_zero_alive(ctrl, robot, t_ns, *, tick_sensors=True):
    """FAULT with a reason and zero current, and the node still ticking afterwards."""
    st = robot.tick(t_ns) if tick_sensors else robot.advance(t_ns)
    cmd = command_at(robot, t_ns)
    assert st.mode == FAULT and cmd.mode == FAULT
    assert st.fault_reason
    assert cmd.arm_current_a == 0.0 and cmd.wheel_current_a == 0.0
    assert st.arm_current_a == 0.0 and st.wheel_current_a == 0.0
    # latched: good data does not recover it ...
    st2 = robot.tick(t_ns + PERIOD_NS)
    assert st2.mode == FAULT and command_at(robot, t_ns + PERIOD_NS).wheel_current_a == 0.0
    assert ctrl.lifecycle_state() == "active"
    return st


def reset_recovers(ros, ctrl, robot, t_ns):
    from std_srvs.srv import Trigger

    res = call(ros, robot.node, Trigger, "/controller/reset", Trigger.Request())
    assert res.success
    robot.tick(t_ns)  # fresh data after the reset
    st = robot.tick(t_ns + PERIOD_NS)
    assert st.mode == SMC and st.fault_reason == ""


# ---------------------------------------------------------------- lifecycle


def test_commands_from_fresh_measurements_in_smc(rig):
    _ctrl, robot = rig
    st = robot.tick(4 * PERIOD_NS)
    cmd = command_at(robot, 4 * PERIOD_NS)
    assert st.mode == SMC and cmd.mode == SMC
    assert math.isfinite(st.s1) and math.isfinite(st.det_b) and st.det_b > 0
    assert (cmd.arm_current_a, cmd.wheel_current_a) == (st.arm_current_a, st.wheel_current_a)
    assert abs(cmd.arm_current_a) + abs(cmd.wheel_current_a) > 0.0
    # the estimate is the inverse of the conventions the robot published
    assert st.q_rad[0] == pytest.approx(math.pi / 2, abs=1e-12)
    assert st.q_rad[1] == pytest.approx(0.0, abs=1e-12)
    assert st.q_rad[2] == pytest.approx(math.radians(-120), abs=1e-12)


def test_idle_until_all_sensors_arrive(ros):
    make_controller(ros)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    st = robot.tick(PERIOD_NS, sensors=("imu", "gyro"))  # no joint_states yet
    assert st.mode == IDLE
    assert command_at(robot, PERIOD_NS).wheel_current_a == 0.0
    assert robot.tick(2 * PERIOD_NS).mode == SMC


def test_lifecycle_transitions_and_zero_on_deactivate(ros):
    from rclpy.lifecycle import TransitionCallbackReturn

    ctrl = make_controller(ros, autostart=False)
    assert ctrl.lifecycle_state() == "unconfigured"
    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert ctrl.lifecycle_state() == "inactive"
    assert ctrl.runtime is not None and ctrl.runtime.cfg.K_lq.shape == (2, 6)
    assert ctrl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    robot.tick(PERIOD_NS)
    assert robot.tick(2 * PERIOD_NS).mode == SMC
    command_at(robot, 2 * PERIOD_NS)  # the last tick's command is in before counting
    n = len(robot.commands)
    assert ctrl.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    ros.wait_for(lambda: len(robot.commands) > n, 10.0, "the zero command of deactivate")
    zero = robot.commands[-1]
    assert (zero.arm_current_a, zero.wheel_current_a, zero.mode) == (0.0, 0.0, IDLE)
    # inactive: the clock advances but no command flows
    robot.clock(3 * PERIOD_NS)
    ros.wait_for(
        lambda: ctrl.get_clock().now().nanoseconds >= 3 * PERIOD_NS,
        10.0,
        "the inactive controller's clock to reach t = 3 periods",
    )
    ros.spin_for(0.3)  # a bounded window on purpose: nothing may arrive within it
    assert len(robot.commands) == n + 1
    assert ctrl.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
    assert ctrl.lifecycle_state() == "unconfigured" and ctrl.runtime is None
    assert ctrl.trigger_shutdown() == TransitionCallbackReturn.SUCCESS


def test_start_stop_reset_services(ros):
    from std_srvs.srv import Trigger

    ctrl = make_controller(ros, autostart=False)
    robot = ScriptedRobot(ros)
    start = call(ros, robot.node, Trigger, "/controller/start", Trigger.Request())
    assert start.success and ctrl.lifecycle_state() == "active"
    robot.wait_connected()
    robot.tick(PERIOD_NS)
    assert robot.tick(2 * PERIOD_NS).mode == SMC
    command_at(robot, 2 * PERIOD_NS)  # the last tick's command is in before counting
    n = len(robot.commands)
    stop = call(ros, robot.node, Trigger, "/controller/stop", Trigger.Request())
    assert stop.success and ctrl.lifecycle_state() == "inactive"
    # the service reply and the zero command travel on different topics: either may be first
    ros.wait_for(lambda: len(robot.commands) > n, 10.0, "the zero command of ~/stop")
    assert robot.commands[-1].wheel_current_a == 0.0
    assert not call(ros, robot.node, Trigger, "/controller/stop", Trigger.Request()).success
    assert call(ros, robot.node, Trigger, "/controller/start", Trigger.Request()).success
    assert ctrl.lifecycle_state() == "active"
    robot.tick(3 * PERIOD_NS)
    assert robot.tick(4 * PERIOD_NS).mode == SMC


def test_configure_fails_on_invalid_parameters_and_node_stays(ros):
    from rclpy.lifecycle import TransitionCallbackReturn

    ctrl = make_controller(ros, autostart=True, params={"lambda2": 1.5})
    assert ctrl.lifecycle_state() == "unconfigured"
    assert ctrl.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert ctrl.lifecycle_state() == "unconfigured"


def test_diagnostics_about_once_per_second(rig, ros):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from wheelarm_control.ros.qos import DIAGNOSTICS_QOS

    _ctrl, robot = rig
    diags: list = []
    robot.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, DIAGNOSTICS_QOS)
    for k in range(4, 105):  # 1 s of sim time at 100 Hz
        robot.tick(k * PERIOD_NS)
    ros.wait_for(lambda: len(diags) >= 1, 10.0, "/diagnostics after 1 s of sim time")
    assert len(diags) == 1
    (status,) = diags[0].status
    assert status.level == DiagnosticStatus.OK
    keys = {kv.key for kv in status.values}
    assert {"mode", "ticks", "wheel_left_minus_right_rad", "gamma"} <= keys


# ---------------------------------------------------------------- parameters


def _set(ros, robot, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    req = SetParameters.Request()
    req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    res = call(ros, robot.node, SetParameters, "/controller/set_parameters", req)
    return res.results


def test_set_parameters_service_accepts_and_applies(rig, ros):
    ctrl, robot = rig
    cfg0 = ctrl.runtime.cfg
    (res,) = _set(ros, robot, lambda1=5.0)
    assert res.successful, res.reason
    assert ctrl.runtime.cfg.ctrl.lambda1 == 5.0
    assert ctrl.runtime.cfg is not cfg0
    # an integer is accepted for a number, as `ros2 param set controller k1 3` sends it
    (res,) = _set(ros, robot, k1=3)
    assert res.successful, res.reason
    assert ctrl.runtime.cfg.ctrl.k1 == 3.0
    assert robot.tick(4 * PERIOD_NS).mode == SMC


def test_set_parameters_service_rejects_and_keeps_old(rig, ros):
    ctrl, robot = rig
    rt0 = ctrl.runtime
    for bad in (
        {"lambda2": 1.5},  # breaks Proposition 1
        {"k1": -1.0},  # negative gain
        {"p_diag": [40.0]},  # wrong size
        {"q_lq": [5.0, 8.0, 3.0, 5.0, 1.0]},  # wrong size
        {"r_lq": [0.0, 10.0]},  # not positive definite
        {"wheel_joints": ["wheel_left"]},  # wrong size
        {"rate_hz": 50.0},  # read-only
        {"lambda1": "fast"},  # wrong type
    ):
        (res,) = _set(ros, robot, **bad)
        assert not res.successful, bad
        assert res.reason, bad
        assert ctrl.runtime is rt0, bad
    (res,) = _set(ros, robot, lambda2=1.5)
    assert "lambda2" in res.reason
    assert ctrl.get_parameter("lambda2").value == 2.0
    assert robot.tick(4 * PERIOD_NS).mode == SMC


def test_describe_shows_every_range(rig, ros):
    """What `ros2 param describe /controller <name>` prints: type, range, description."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters

    from wheelarm_control.node_params import SCHEMA

    _ctrl, robot = rig
    req = DescribeParameters.Request(names=list(SCHEMA))
    res = call(ros, robot.node, DescribeParameters, "/controller/describe_parameters", req)
    assert len(res.descriptors) == len(SCHEMA)
    for desc in res.descriptors:
        spec = SCHEMA[desc.name]
        assert desc.description == spec.describe()
        assert desc.read_only == spec.read_only
        assert not desc.dynamic_typing, desc.name  # statically typed
        if spec.kind in ("float", "floats"):
            want = ParameterType.PARAMETER_DOUBLE
            if spec.kind == "floats":
                want = ParameterType.PARAMETER_DOUBLE_ARRAY
            assert desc.type == want, desc.name
            (rng,) = desc.floating_point_range
            assert (rng.from_value, rng.to_value) == (spec.lo, spec.hi), desc.name
            assert spec.range_text() in desc.additional_constraints
        else:
            assert not desc.floating_point_range and not desc.integer_range, desc.name
    by_name = {d.name: d for d in res.descriptors}
    (lam2,) = by_name["lambda2"].floating_point_range
    assert (lam2.from_value, lam2.to_value) == (2.0, 1000.0)
    assert "Proposition 1" in by_name["lambda2"].description


def test_an_integer_for_a_double_is_converted(rig, ros):
    """`ros2 param set /controller lambda2 3` sends an INTEGER: it becomes the double 3.0."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    ctrl, robot = rig
    req = SetParameters.Request()
    req.parameters = [
        ParameterMsg(
            name="lambda2",
            value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=3),
        ),
        ParameterMsg(
            name="q_lq",
            value=ParameterValue(
                type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=[50, 8, 3, 5, 1, 1]
            ),
        ),
    ]
    res = call(ros, robot.node, SetParameters, "/controller/set_parameters", req)
    assert all(r.successful for r in res.results), [r.reason for r in res.results]
    got = ctrl.get_parameter("lambda2")
    assert got.type_ == Parameter.Type.DOUBLE and got.value == 3.0
    q = ctrl.get_parameter("q_lq")
    assert q.type_ == Parameter.Type.DOUBLE_ARRAY and list(q.value) == [50.0, 8, 3, 5, 1, 1]
    assert ctrl.runtime.cfg.ctrl.lambda2 == 3.0 and ctrl.runtime.cfg.ctrl.q_lq[0] == 50.0
    # an integer outside the range is refused like the double, and a bool or a string
    # is no number
    for bad in ({"lambda2": 1}, {"lambda2": True}, {"lambda2": "3"}, {"i_max_wheel_a": 25}):
        (r,) = _set(ros, robot, **bad)
        assert not r.successful, bad
    assert ctrl.get_parameter("lambda2").value == 3.0
    assert robot.tick(4 * PERIOD_NS).mode == SMC


def test_values_outside_the_range_are_refused(rig, ros):
    ctrl, robot = rig
    rt0 = ctrl.runtime
    for bad in (
        {"k1": 1e300},  # the commands reached 1e298 A
        {"i_max_wheel_a": 1e300},
        {"i_max_arm_a": 20.5},  # above the drive's rating
        {"sensor_timeout_periods": 1e9},  # the watchdog off
        {"sensor_timeout_periods": 0.5},  # below one period
        {"c": -1.0},
        {"q_lq": [1e9, 8.0, 3.0, 5.0, 1.0, 1.0]},
        {"q_lq": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]},  # no stabilising Riccati solution
        {"r_lq": [1e-9, 10.0]},
        {"p_rotation_rad": 4.0},
        {"velocity_filter_tau_s": 100.0},
    ):
        (res,) = _set(ros, robot, **bad)
        assert not res.successful, bad
        (name,) = bad
        assert name in res.reason, (bad, res.reason)
        assert ctrl.runtime is rt0, bad
    (res,) = _set(ros, robot, q_lq=[1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert "Riccati" in res.reason
    assert robot.tick(4 * PERIOD_NS).mode == SMC


def test_qlq_change_recomputes_lqr_gain(rig, ros):
    ctrl, robot = rig
    k0 = ctrl.runtime.cfg.K_lq.copy()
    (res,) = _set(ros, robot, q_lq=[50.0, 8.0, 3.0, 5.0, 1.0, 1.0])
    assert res.successful, res.reason
    assert not (ctrl.runtime.cfg.K_lq == k0).all()
    (res,) = _set(ros, robot, r_lq=[20.0, 10.0])  # same values: same gain
    assert res.successful


def test_params_file_gives_the_node_its_values(ros):
    data = yaml.safe_load((CONFIG_DIR / "controller.yaml").read_text())
    ctrl = ros.add(_from_params_file(ros, CONFIG_DIR / "controller.yaml"))
    for key, value in data["/**"]["ros__parameters"].items():
        got = ctrl.get_parameter(key).value
        assert (list(got) if isinstance(value, list) else got) == value, key
    assert ctrl.lifecycle_state() == "active"  # autostart: true in the file


def test_changed_params_file_changes_the_node(ros, tmp_path):
    data = yaml.safe_load((CONFIG_DIR / "controller.yaml").read_text())
    data["/**"]["ros__parameters"].update(lambda1=5.5, switch_q3_deg=7.0, k2=3, autostart=False)
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump(data))
    ctrl = ros.add(_from_params_file(ros, path))
    assert ctrl.lifecycle_state() == "unconfigured"
    assert ctrl.get_parameter("lambda1").value == 5.5
    from rclpy.lifecycle import TransitionCallbackReturn

    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert ctrl.runtime.cfg.ctrl.switch_q3_rad == pytest.approx(math.radians(7.0))
    assert ctrl.runtime.cfg.ctrl.k2 == 3.0


def _from_params_file(ros, path):
    from wheelarm_control.ros.node import ControllerNode

    # as `ros2 run wheelarm_control controller --ros-args --params-file <path>`
    return ControllerNode(context=ros.context, cli_args=["--ros-args", "--params-file", str(path)])


# ---------------------------------------------------------------- safety


def test_stale_sensor_faults(rig, ros):
    ctrl, robot = rig
    t = 3 * PERIOD_NS
    from wheelarm_control.params import ControllerParams

    timeout = round(ControllerParams.defaults().sensor_timeout_periods)
    for k in range(timeout + 1):  # no imu/data for one period more than the timeout
        t += PERIOD_NS
        st = robot.tick(t, sensors=("gyro", "joints"))
        if k < timeout - 1:
            assert st.mode == SMC, (k, st.fault_reason)  # not before the timeout
    assert st.mode == FAULT and "imu/data" in st.fault_reason
    assert_fault_zero_alive(ctrl, robot, t + PERIOD_NS)
    reset_recovers(ros, ctrl, robot, t + 3 * PERIOD_NS)


@pytest.mark.parametrize(
    "publish",
    [
        lambda r, t: r.imu(t, math.nan),
        lambda r, t: r.imu(t, 0.0, quat=(0.0, math.inf, 0.0, 1.0)),
        lambda r, t: r.gyro(t, math.nan),
        lambda r, t: r.gyro(t, -math.inf),
        lambda r, t: r.joints(t, math.nan, 0.0),
        lambda r, t: r.joints(t, 0.0, 0.0, position=[0.0, 0.0, math.inf, 0.0]),
    ],
    ids=["imu-nan", "imu-inf", "gyro-nan", "gyro-inf", "joint-nan", "joint-inf"],
)
def test_non_finite_input_faults(rig, ros, publish):
    ctrl, robot = rig
    t = 4 * PERIOD_NS
    publish(robot, t)
    st = robot.advance(t)
    assert st.mode == FAULT
    assert_fault_zero_alive(ctrl, robot, t + PERIOD_NS)
    reset_recovers(ros, ctrl, robot, t + 3 * PERIOD_NS)


@pytest.mark.parametrize(
    "names,position",
    [
        (["wheel_left", "wheel_right", "arm_left", "caster"], [0.0, 0.0, 0.0, 0.0]),
        (["wheel_left", "wheel_right", "arm_left"], [0.0, 0.0, 0.0]),
        (["wheel_left", "wheel_right", "arm_left", "arm_left"], [0.0, 0.0, 0.0, 0.0]),
        (["wheel_left", "wheel_right", "arm_left", "arm_right"], [0.0, 0.0, 0.0]),
    ],
    ids=["unknown", "missing", "duplicate", "length-mismatch"],
)
def test_bad_joint_states_fault(rig, ros, names, position):
    ctrl, robot = rig
    t = 4 * PERIOD_NS
    robot.joints(t, 0.0, 0.0, names=names, position=position)
    st = robot.advance(t)
    assert st.mode == FAULT and "joint_states" in st.fault_reason
    assert_fault_zero_alive(ctrl, robot, t + PERIOD_NS)


def test_non_unit_quaternion_faults(rig, ros):
    ctrl, robot = rig
    t = 4 * PERIOD_NS
    robot.imu(t, 0.0, quat=(0.0, 0.5, 0.0, 0.5))
    st = robot.advance(t)
    assert st.mode == FAULT and "quaternion" in st.fault_reason
    assert_fault_zero_alive(ctrl, robot, t + PERIOD_NS)


def test_q1_out_of_range_faults(rig, ros):
    ctrl, robot = rig
    t = 4 * PERIOD_NS
    st = robot.tick(t, q1=math.radians(101.0))
    assert st.mode == FAULT
    assert_fault_zero_alive(ctrl, robot, t + PERIOD_NS)
    reset_recovers(ros, ctrl, robot, t + 3 * PERIOD_NS)


def test_plausibility_bound_set_at_run_time(rig, ros):
    """`ros2 param set /controller gyro_rate_limit_deg_s 50`: a 1 rad/s gyro then faults."""
    ctrl, robot = rig
    t = 4 * PERIOD_NS
    assert robot.tick(t, dq1=1.0).mode == SMC  # 57 deg/s, inside the default 2000
    (res,) = _set(ros, robot, gyro_rate_limit_deg_s=50)
    assert res.successful, res.reason
    assert ctrl.runtime.tick.limits.rate_rad_s == pytest.approx(math.radians(50.0))
    st = robot.tick(t + PERIOD_NS, dq1=1.0)
    assert st.mode == FAULT and "gyro/data" in st.fault_reason
    assert_fault_zero_alive(ctrl, robot, t + 2 * PERIOD_NS)
    (res,) = _set(ros, robot, arm_angle_limit_deg=90.0)  # inside the arm's working range
    assert not res.successful and "arm_angle_limit_deg" in res.reason


def test_singular_B_faults(ros, tmp_path):
    # A robot with a heavier body: Proposition 1 still holds at the start, but
    # det B of Eq. (13) crosses zero at q1 = 0, q3 = 94.51 deg.
    robot_yaml = yaml.safe_load((CONFIG_DIR / "robot.yaml").read_text())
    robot_yaml["J1"] = robot_yaml["J1"] + 1.9
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(robot_yaml))
    ctrl = make_controller(ros, params={"robot_params_file": str(path)})
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    robot.tick(PERIOD_NS)
    assert robot.tick(2 * PERIOD_NS).mode == SMC
    # walk the arm there at a plausible rate (< 20 turns/s, the input bound)
    start, end = math.radians(-120.0), math.radians(94.51)
    steps = 4
    for k in range(1, steps):
        robot.tick((2 + k) * PERIOD_NS, q1=0.0, q3=start + (end - start) * k / steps)
    st = robot.tick((2 + steps) * PERIOD_NS, q1=0.0, q3=end)
    assert st.mode == FAULT and "B" in st.fault_reason
    assert_fault_zero_alive(ctrl, robot, (3 + steps) * PERIOD_NS)


def test_exception_in_callback_does_not_escape(rig, ros):
    ctrl, robot = rig
    # a malformed message type on a topic is impossible over DDS; break the runtime instead
    ctrl._joints.slot = None  # joint mapping now raises inside the callback
    ctrl._joints._seen = None
    t = 4 * PERIOD_NS
    st = robot.tick(t)
    assert st.mode == FAULT
    assert ctrl.lifecycle_state() == "active"
