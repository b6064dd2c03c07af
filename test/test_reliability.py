"""Issue 20: no request kills a node, no second commander hides, no damage goes unseen.

Every service of the controller is called with every invalid request in the state
where it is invalid (and the node must answer and go on); two controllers, whatever
their names, cannot both drive; the effort watchdog judges what commands hold; and a
property test drives random lifecycle requests, parameter sets and sensor streams at
an in-process controller and checks every command on the wire.
"""

from __future__ import annotations

import math
import time

import pytest
from ros_helpers import PERIOD_NS, ScriptedRobot, make_controller

FAULT, IDLE, SMC, LQR = 3, 0, 1, 2

# every transition id lifecycle_msgs knows, and a few it does not
TRANSITION_IDS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 20, 21, 22, 30, 31, 32, 40, 41, 42,
                  50, 51, 52, 60, 61, 62, 97, 98, 99, 200, 255)  # fmt: skip


class Caller:
    """Calls services of one node over DDS with one client per service (kept)."""

    def __init__(self, ros, node_name: str = "/controller") -> None:
        import rclpy

        self.ros = ros
        self.prefix = node_name
        self.node = ros.add(rclpy.create_node("caller", context=ros.context))
        self.clients: dict[str, object] = {}

    def __call__(self, srv_type, name: str, request, timeout_s: float = 10.0):
        full = f"{self.prefix}/{name}"
        client = self.clients.get(full)
        if client is None:
            client = self.clients[full] = self.node.create_client(srv_type, full)
        self.ros.wait_for(client.service_is_ready, timeout_s, f"service {full}")
        future = client.call_async(request)
        self.ros.wait_for(future.done, timeout_s, f"an answer from {full}")
        return future.result()


def _state(caller) -> str:
    from lifecycle_msgs.srv import GetState

    return caller(GetState, "get_state", GetState.Request()).current_state.label


def _change(caller, transition_id: int = 0, label: str = "") -> bool:
    from lifecycle_msgs.srv import ChangeState

    req = ChangeState.Request()
    req.transition.id = transition_id
    req.transition.label = label
    return caller(ChangeState, "change_state", req).success


def _bring_to(ctrl, caller, state: str) -> None:
    path = {
        "unconfigured": [],
        "inactive": [1],
        "active": [1, 3],
        "finalized": [5],
    }[state]
    for tid in path:
        assert _change(caller, tid), (state, tid)
    assert ctrl.lifecycle_state() == state


@pytest.mark.parametrize("state", ["unconfigured", "inactive", "active", "finalized"])
def test_a_refused_lifecycle_transition_leaves_the_node_running(ros, state, capfd):
    """CRITICAL: `ros2 service call /controller/change_state ... {id: 1}` while active
    killed the process (Transition is not registered). Every transition the state does
    not allow is refused with the reason, the state unchanged, the node answering."""
    ctrl = make_controller(ros, autostart=False)
    caller = Caller(ros)
    _bring_to(ctrl, caller, state)
    allowed = {t[0] for t in ctrl._state_machine.available_transitions}
    refused = [t for t in TRANSITION_IDS if t not in allowed]
    assert len(refused) >= 25
    for tid in refused:
        assert _change(caller, tid) is False, tid
        assert _state(caller) == state, tid
    for label in ("bogus", "configure" if state != "unconfigured" else "activate"):
        assert _change(caller, 0, label) is False
    assert ctrl.lifecycle_state() == state
    err = capfd.readouterr().err
    assert "is not allowed from " + state in err
    assert "Traceback" not in err
    # and a transition that is allowed still works
    if state == "active":
        assert _change(caller, 4) and _state(caller) == "inactive"


def _bad_parameter_values():
    """ParameterValue messages of every kind: unknown type, unset, wrong types, NaN."""
    from rcl_interfaces.msg import ParameterType, ParameterValue

    out = [ParameterValue(type=99), ParameterValue(type=ParameterType.PARAMETER_NOT_SET)]
    out.append(ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=math.nan))
    out.append(ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1e308))
    out.append(ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-math.inf))
    out.append(ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="x" * 10_000))
    out.append(ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))
    out.append(ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=-(2**63)))
    out.append(ParameterValue(type=ParameterType.PARAMETER_BYTE_ARRAY, byte_array_value=[b"a"]))
    out.append(
        ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[math.nan])
    )
    out.append(ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY, string_array_value=[]))
    return out


@pytest.mark.parametrize("state", ["unconfigured", "active", "finalized"])
def test_every_service_answers_every_invalid_request(ros, state, capfd):
    """Each service of the node, each invalid request, in the state where it is invalid:
    an answer (a refusal), and the node goes on."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import (
        DescribeParameters,
        GetParameters,
        GetParameterTypes,
        ListParameters,
        SetParameters,
        SetParametersAtomically,
    )
    from std_srvs.srv import Trigger
    from type_description_interfaces.srv import GetTypeDescription

    ctrl = make_controller(ros, autostart=False)
    caller = Caller(ros)
    _bring_to(ctrl, caller, state)
    names = ["", "no_such", "k1.", "/k1", "k1" * 500, "use_sim_time"]
    for srv, name in (
        (DescribeParameters, "describe_parameters"),
        (GetParameters, "get_parameters"),
        (GetParameterTypes, "get_parameter_types"),
    ):
        assert caller(srv, name, srv.Request(names=names)) is not None
    assert caller(ListParameters, "list_parameters", ListParameters.Request(
        prefixes=["", "..", "x" * 1000], depth=2**64 - 1)) is not None  # fmt: skip
    declared = sorted(ctrl._parameters)
    for key in ["k1", "rate_hz", "command_interface", "command_joints", "no_such", ""]:
        for value in _bad_parameter_values():
            p = ParameterMsg(name=key, value=value)
            res = caller(SetParameters, "set_parameters", SetParameters.Request(parameters=[p]))
            # (unsetting a parameter that does not exist may be a no-op to rclpy)
            noop = value.type == 0 and key not in declared
            assert len(res.results) == 1, (key, value)
            assert noop or not res.results[0].successful, (key, value)
            res = caller(
                SetParametersAtomically,
                "set_parameters_atomically",
                SetParametersAtomically.Request(parameters=[p, p]),
            )
            assert noop or not res.result.successful, (key, value)
    assert sorted(ctrl._parameters) == declared
    gtd = GetTypeDescription.Request(type_name="no/msg/Such", type_hash="RIHS01_00")
    assert not caller(GetTypeDescription, "get_type_description", gtd).successful
    # the Trigger services where they are refused
    refused = {"unconfigured": ["stop"], "active": [], "finalized": ["start", "stop", "reset"]}
    for name in refused[state]:
        res = caller(Trigger, name, Trigger.Request())
        assert res.success is False and res.message, name
    assert _state(caller) == state
    assert ctrl.get_parameter("k1").value == 2.0
    err = capfd.readouterr().err
    assert "Traceback" not in err
    if state == "unconfigured":  # the node still configures and runs
        assert caller(Trigger, "start", Trigger.Request()).success
        assert ctrl.lifecycle_state() == "active"


def test_reset_is_refused_when_finalized(ros):
    from std_srvs.srv import Trigger

    ctrl = make_controller(ros)
    caller = Caller(ros)
    assert ctrl.lifecycle_state() == "active"
    assert caller(Trigger, "reset", Trigger.Request()).success
    assert _change(caller, 7) and ctrl.lifecycle_state() == "finalized"
    res = caller(Trigger, "reset", Trigger.Request())
    assert res.success is False and "finalized" in res.message


# ------------------------------------------------------------------ one commander


def _controller(ros, name: str = "controller", **params):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    overrides = [Parameter("use_sim_time", value=True)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(ControllerNode(name, context=ros.context, parameter_overrides=overrides))


def _tick_until(robot, t: int, done, timeout_s: float = 8.0) -> int:
    """Tick the scripted robot (one period each) until done() or timeout_s (wall)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not done():
        t += PERIOD_NS
        robot.tick(t)
    return t


def _faulted(ctrl) -> bool:
    return ctrl.supervisor_state.mode == FAULT


def _assert_names_both(ctrl, other: str, me: str = "/controller") -> None:
    reason = ctrl.supervisor_state.fault_reason
    assert _faulted(ctrl), reason
    assert "another commander" in reason and other in reason, reason
    assert f"this controller {me} does not drive" in reason


@pytest.mark.parametrize("interface", ["motor_command", "effort"])
def test_two_controllers_of_one_name_are_found_and_named(ros, interface):
    """MAJOR 1: two controllers named /controller drove motor_command interleaved, with
    no warning (the check skipped publishers of its own name).

    On motor_command both fault (each sees a second publisher). On the effort topic
    the first to see the other's non-zero efforts faults, and its zeros leave the
    other the only commander: one of them drives, never both.
    """
    a = _controller(ros, command_interface=interface)
    b = _controller(ros, command_interface=interface)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    if interface == "motor_command":
        _tick_until(robot, 0, lambda: _faulted(a) and _faulted(b))
        faulted = [a, b]
    else:
        _tick_until(robot, 0, lambda: _faulted(a) or _faulted(b))
        faulted = [c for c in (a, b) if _faulted(c)]
    assert faulted
    for ctrl in faulted:
        _assert_names_both(ctrl, "a second node of this controller's name")


@pytest.mark.parametrize("interface", ["motor_command", "effort"])
def test_a_controller_named_effort_watchdog_is_a_commander(ros, interface):
    """MAJOR 1: a controller renamed effort_watchdog passed the check (by its name) and
    the wire alternated its commands and the first controller's."""
    ctrl = _controller(ros, command_interface=interface)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    t = _tick_until(robot, 0, lambda: ctrl.supervisor_state.mode == SMC)
    rogue = _controller(ros, "effort_watchdog", command_interface=interface)
    if interface == "motor_command":  # the first controller faults (so does the newcomer)
        _tick_until(robot, t, lambda: _faulted(ctrl) and _faulted(rogue))
        _assert_names_both(ctrl, "/effort_watchdog (publisher ")
        _assert_names_both(rogue, "/controller (publisher ", "/effort_watchdog")
    else:  # the newcomer drives too (the same sensors): one of them faults, naming both
        _tick_until(robot, t, lambda: _faulted(ctrl) or _faulted(rogue))
        if _faulted(ctrl):
            _assert_names_both(ctrl, "/effort_watchdog (publisher ")
        else:
            _assert_names_both(rogue, "/controller (publisher ", "/effort_watchdog")


def test_the_effort_watchdogs_zeros_do_not_fault_the_controller(ros):
    """The watchdog is a co-publisher that sends zeros only: the controller drives on."""
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.effort_watchdog import EffortWatchdog

    ctrl = _controller(ros, "ctl", command_interface="effort")
    # the pause below stops /clock for 2.5 s, which the clock watch faults (its own test is
    # test_clock_watch.py); here only the commander rule is under test
    ctrl._clock_watch._timeout_s = float("inf")
    dog = ros.add(
        EffortWatchdog("guard", context=ros.context,
                       parameter_overrides=[Parameter("timeout_s", value=0.05)])
    )  # fmt: skip
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    t = _tick_until(robot, 0, lambda: dog.commands_received > 0)
    # the controller pauses (no /clock): the watchdog engages and publishes zeros for 2.5 s
    ros.wait_for(lambda: dog.zeros_published > 20, 10.0, "the watchdog's zeros")
    ros.spin_for(2.5)  # two checks of the graph, the content watched
    assert "commanders" not in ctrl._watch.check()
    for _ in range(5):
        t += PERIOD_NS
        st = robot.tick(t)
    assert st.mode == SMC and not _faulted(ctrl), ctrl.supervisor_state.fault_reason


def test_co_publishers_are_told_by_gid_not_by_name():
    from wheelarm_control.ros.startup_watch import co_publishers, other_commanders

    me = "/controller"
    assert co_publishers([(me, "aa")], me) == []
    # two publishers of this node's name: one of them is another node
    two = co_publishers([(me, "aa"), (me, "bb")], me)
    assert len(two) == 1 and two[0][0] == me
    assert "a second node of this controller's name" in other_commanders("/t", two, me)
    assert co_publishers([(me, "aa"), ("/effort_watchdog", "cc")], me) == [
        ("/effort_watchdog", "cc")
    ]
    unknown = "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"
    assert co_publishers([(me, "aa"), (unknown, "dd")], me) == []
    assert other_commanders("/t", [], me) == ""


# ------------------------------------------------------------------ the effort watchdog


def _dog(ros, **params):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.effort_watchdog import EffortWatchdog

    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(EffortWatchdog(context=ros.context, parameter_overrides=overrides))


def _commander(ros):
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from wheelarm_control.ros.qos import COMMAND_QOS

    node = ros.add(rclpy.create_node("commander", context=ros.context))
    pub = node.create_publisher(Float64MultiArray, "effort_controller/commands", COMMAND_QOS)
    got: list = []
    node.create_subscription(
        Float64MultiArray, "effort_controller/commands", got.append, COMMAND_QOS
    )
    return pub, got


def _stream(ros, pub, data, seconds: float) -> None:
    from std_msgs.msg import Float64MultiArray

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        pub.publish(Float64MultiArray(data=list(data)))
        ros.spin_for(0.01)


def _zeros(got, tag):
    return [list(m.data) for m in got if m.layout.dim and m.layout.dim[0].label == tag]


@pytest.mark.parametrize("last", [[], [0.5, -0.5], [0.1] * 7])
def test_watchdog_zeros_have_the_joint_count_whatever_the_last_command(ros, last):
    """MAJOR 5: after an empty or 2-value command its zeros were [] or [0, 0], which a
    4-joint JointGroupEffortController rejects."""
    dog = _dog(ros, timeout_s=0.05)
    pub, got = _commander(ros)
    ros.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0, "the watchdog")
    _stream(ros, pub, [0.2, 0.2, -0.1, -0.1], 0.2)
    _stream(ros, pub, last, 0.05)
    ros.wait_for(lambda: len(_zeros(got, dog.tag)) >= 3, 5.0, "the watchdog's zeros")
    assert all(z == [0.0] * 4 for z in _zeros(got, dog.tag))


@pytest.mark.parametrize(
    "bad",
    [[math.nan] * 4, [0.1, math.inf, 0.1, 0.1], [1e6, 0.0, 0.0, 0.0], [0.1, 0.1], []],
    ids=["nan", "inf", "over-limit", "2 values", "empty"],
)
def test_a_stream_of_invalid_commands_counts_as_none(ros, bad, capfd):
    """MAJOR 5: a stream of NaN efforts kept the watchdog from ever engaging."""
    dog = _dog(ros, timeout_s=0.05)
    pub, got = _commander(ros)
    ros.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0, "the watchdog")
    _stream(ros, pub, bad, 0.6)  # a steady stream, never a valid command
    assert dog.engaged and dog.invalid_commands > 10 and dog.commands_received == 0
    assert _zeros(got, dog.tag) and all(z == [0.0] * 4 for z in _zeros(got, dog.tag))
    assert "not a valid effort command" in capfd.readouterr().err


@pytest.mark.parametrize(
    ("key", "value"),
    [("rate_hz", 1e308), ("rate_hz", 0.01), ("timeout_s", 1e308), ("timeout_s", 0.0),
     ("joint_count", 0), ("joint_count", 4.0), ("effort_limit_nm", math.nan)],
)  # fmt: skip
def test_watchdog_parameters_have_ranges(ros, key, value):
    """MINOR: rate_hz = 1e308 (a busy loop) or timeout_s = 1e308 (never engaging)."""
    from wheelarm_control.errors import ParamError

    with pytest.raises(ParamError, match=rf"effort_watchdog\.{key} = "):
        _dog(ros, **{key: value})


def test_watchdog_log_lines_are_cut(ros, capfd):
    dog = _dog(ros, timeout_s=0.05)
    pub, _got = _commander(ros)
    ros.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0, "the watchdog")
    _stream(ros, pub, [0.5] * 100_000, 0.3)
    assert dog.invalid_commands > 0
    err = capfd.readouterr().err
    assert "not a valid effort command" in err
    assert max(len(line) for line in err.splitlines()) < 1000


# ------------------------------------------------------------------ bounds and small ones


@pytest.mark.parametrize(
    ("key", "value"),
    [("initial_q1_deg", 1e308), ("initial_q3_deg", -1e308), ("initial_q1_deg", 181.0),
     ("push_torque_nm", 1e308), ("push_torque_nm", -1001.0)],
)  # fmt: skip
def test_simulator_initial_angles_and_push_have_ranges(key, value):
    from wheelarm_control.errors import ParamError
    from wheelarm_sim.sim_params import SimulatorParams

    values = SimulatorParams.defaults().to_mapping()
    with pytest.raises(ParamError, match=rf"simulator\.{key} = .*: must be in \["):
        SimulatorParams.from_mapping({**values, key: value})
    assert SimulatorParams.from_mapping({**values, key: math.copysign(180.0, value)})


@pytest.mark.parametrize("interface", ["motor_command", "effort"])
@pytest.mark.parametrize(
    "joints",
    [["wheel_left", "wheel_right", "arm_left"], ["arm_left"] * 4, [], ["a", "b", "c", "d", "e"]],
)
def test_command_joints_are_four_distinct_names_on_either_interface(interface, joints):
    from wheelarm_control.errors import ParamError
    from wheelarm_control.node_params import all_defaults, build_runtime
    from wheelarm_sim.sim_params import SimulatorParams

    values = {**all_defaults(), "command_interface": interface, "command_joints": joints}
    with pytest.raises(ParamError, match=r"controller\.command_joints = "):
        build_runtime(values)
    sim = {**SimulatorParams.defaults().to_mapping(), "command_interface": interface}
    with pytest.raises(ParamError, match=r"simulator\.command_joints = "):
        SimulatorParams.from_mapping({**sim, "command_joints": joints})


def _robot_file(tmp_path, **changes) -> str:
    import yaml

    from conftest import CONFIG_DIR

    data = yaml.safe_load((CONFIG_DIR / "robot.yaml").read_text())
    data.update(changes)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize(
    "changes", [{"Kt1": 1e-300}, {"Kt1": 1e-150, "Kt2": 1e-150}, {"n2": 1e-12}]
)
def test_drive_constants_that_make_B_singular_are_refused_at_configure(tmp_path, changes):
    """MINOR: a robot with Kt1 = 1e-300 passed configure."""
    from wheelarm_control.errors import ParamError
    from wheelarm_control.node_params import all_defaults, build_runtime

    values = {**all_defaults(), "robot_params_file": _robot_file(tmp_path, **changes)}
    with pytest.raises(ParamError, match=r"drive constants .* make B of Eq\. \(10\) singular"):
        build_runtime(values)


def test_configure_refuses_a_singular_B_and_the_node_stays(ros, tmp_path):
    from rclpy.lifecycle import TransitionCallbackReturn

    ctrl = make_controller(
        ros, autostart=False, params={"robot_params_file": _robot_file(tmp_path, Kt1=1e-300)}
    )
    assert ctrl.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert "singular" in ctrl.start_failure and ctrl.lifecycle_state() == "unconfigured"


def test_the_simulator_given_a_binary_robot_file_is_one_line(ros_env, tmp_path):
    """MAJOR 8: a 39-line traceback."""
    import subprocess
    import sys

    from conftest import next_domain_id

    path = tmp_path / "robot.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    exe = f"{sys.prefix}/lib/wheelarm_sim/simulator"
    proc = subprocess.run(
        [exe, "--ros-args", "-p", f"robot_params_file:={path}"],
        env=ros_env(next_domain_id()), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert len(lines) == 1 and "not a text (UTF-8 YAML) file" in lines[0], proc.stderr


def test_stability_json_with_an_absurd_inertia_is_valid_json(tmp_path, capsys):
    """MAJOR 8: `wheelarm stability --json` failed on JSON `inf`."""
    import json

    from wheelarm_tools.cli import main

    robot = _robot_file(tmp_path, J1=1e300)
    assert main(["stability", "--json", "--robot", robot]) == 0
    out = json.loads(capsys.readouterr().out)  # strict: no NaN, no Infinity
    assert out["gamma"] is None
    assert out["proposition1_margin"] == pytest.approx(-1e300, rel=1e-6)


@pytest.mark.parametrize("source", ["gyro", "angle"])
def test_a_run_time_change_of_dq2_source_goes_on_without_a_fault(rig, ros, source):
    """MINOR: a change of dq2_source faulted on the next tick (the estimator state did
    not carry the other source's values)."""
    from rclpy.parameter import Parameter

    ctrl, robot = rig
    t = 4 * PERIOD_NS
    if source == "angle":  # start from gyro, switch back
        assert ctrl.set_parameters([Parameter("dq2_source", value="gyro")])[0].successful
        robot.tick(t)
        t += PERIOD_NS
    assert robot.tick(t).mode == SMC
    result = ctrl.set_parameters([Parameter("dq2_source", value=source)])[0]
    assert result.successful, result.reason
    for _ in range(3):
        t += PERIOD_NS
        st = robot.tick(t)
        assert st.mode == SMC and st.fault_reason == "", st.fault_reason
        assert all(math.isfinite(v) for v in st.dq_rad_s)


@pytest.fixture
def rig(ros):
    ctrl = make_controller(ros)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    for k in range(1, 4):
        st = robot.tick(k * PERIOD_NS)
    assert st.mode == SMC
    return ctrl, robot


def test_the_estimator_switches_sources_without_nan():
    from wheelarm_control.estimator import estimate, initial_estimator_state

    st = initial_estimator_state()
    settings = [("angle", 0.0), ("gyro", 0.0), ("angle", 0.05), ("gyro", 0.05), ("angle", 0.0)]
    for k in range(40):
        source, q1_tau = settings[k // 8]
        x, st = estimate(st, 1.0 + 0.01 * k, 0.5, 0.02 * k, -2.0, 0.01 * k, 0.0, source, q1_tau)
        assert all(math.isfinite(v) for v in x), (k, source, q1_tau, x)
        assert abs(x[4]) < 10.0  # no jump from a NaN or a stale state


def test_a_gyro_that_swings_every_sample_is_a_sensor_fault(rig):
    """MINOR: a gyro alternating +-30 rad/s every sample was not flagged (only |dq1|)."""
    ctrl, robot = rig
    t = 4 * PERIOD_NS
    st = None
    for k in range(4):
        t += PERIOD_NS
        st = robot.tick(t, dq1=30.0 if k % 2 else -30.0)
        if st.mode == FAULT:
            break
    assert st.mode == FAULT and "gyro/data" in st.fault_reason
    assert "changed by 60 rad/s" in st.fault_reason
    assert abs(30.0) < math.radians(ctrl.runtime.cfg.ctrl.gyro_rate_limit_deg_s)


def test_a_gyro_step_rule():
    from wheelarm_control.tick import gyro_step_rule

    limit = math.radians(1e5)  # 1745 rad/s^2
    assert gyro_step_rule(None, 0, 30.0, limit, PERIOD_NS) == ""
    assert gyro_step_rule((0, 1.0), PERIOD_NS, 10.0, limit, PERIOD_NS) == ""  # 900 rad/s^2
    assert "changed by" in gyro_step_rule((0, -30.0), PERIOD_NS, 30.0, limit, PERIOD_NS)
    # a burst (two samples 0.1 ms apart) is judged over one control period
    assert gyro_step_rule((0, 1.0), 100_000, 10.0, limit, PERIOD_NS) == ""


def test_a_huge_joint_states_message_gives_a_short_fault_reason(rig, ros):
    """One log line / fault reason of a sane length whatever the message held."""
    from wheelarm_control.log_text import LOG_LINE_MAX

    _ctrl, robot = rig
    t = 4 * PERIOD_NS
    names = [f"joint_{i}" for i in range(100_000)]
    robot.joints(t, 0.0, -2.0, names=names, position=[0.0] * len(names))
    st = robot.advance(t)
    assert st.mode == FAULT and len(st.fault_reason) <= LOG_LINE_MAX


def test_the_simulator_cuts_the_log_line_of_a_huge_effort_command(ros, capfd):
    """MINOR: one 500 kB log line for a 1e5-element effort message."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from wheelarm_control.ros.qos import COMMAND_QOS
    from wheelarm_sim.node import SimulatorNode

    sim = ros.add(
        SimulatorNode(context=ros.context,
                      parameter_overrides=[Parameter("command_interface", value="effort")])
    )  # fmt: skip
    node = ros.add(rclpy.create_node("big_commander", context=ros.context))
    pub = node.create_publisher(Float64MultiArray, "effort_controller/commands", COMMAND_QOS)
    ros.wait_for(lambda: pub.get_subscription_count() >= 1, 10.0, "the simulator")
    pub.publish(Float64MultiArray(data=[0.5] * 100_000))
    ros.wait_for(lambda: sim.bad_commands >= 1, 10.0, "the simulator to take the command")
    err = capfd.readouterr().err
    assert "bad effort command" in err
    assert max(len(line) for line in err.splitlines()) < 1000
