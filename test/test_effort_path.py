"""The ros2_control command path: joint efforts out of the controller, into the simulator,
and the watchdog that zeros them when the commands stop (issue 11, point 3).

The convention (wheelarm_control.effort): each joint's effort is its own motor's torque,
n Kt i, so a left/right pair gives the model's E column (E1 = 2 n1 Kt1, E2 = 2 n2 Kt2);
checked here against model_lean.generalised_forces and model.E. Then the controller node
with ``command_interface: effort`` (efforts = its currents, zeros on FAULT, deactivate,
shutdown, no motor_command publisher), the closed loop controller + simulator both on
the effort interface in lockstep (the robot stands up, motor_command carries nothing),
and the watchdog, in-process and with the controller process SIGKILLed.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PERIOD_NS, ScriptedRobot, call

DEG = math.pi / 180.0
JOINTS = ["wheel_left", "wheel_right", "arm_left", "arm_right"]
WHEELS, ARMS = ("wheel_left", "wheel_right"), ("arm_left", "arm_right")
LIB = Path(sys.prefix) / "lib"


# ------------------------------------------------------------------ the convention (pure)


@pytest.mark.parametrize("u", [(1.0, 0.0), (0.0, 1.0), (2.58, -8.57), (-3.1, 11.9)])
def test_joint_efforts_make_the_models_generalised_forces(robot, u):
    from wheelarm_control.effort import EffortMap, joint_efforts
    from wheelarm_control.model import E, model_constants
    from wheelarm_control.model_lean import generalised_forces

    u1, u2 = u
    em = EffortMap.make(robot, JOINTS, WHEELS, ARMS)
    tau = em.efforts(u1, u2)
    # each joint: its own motor, n Kt i
    assert tau == pytest.approx(
        [robot.n2 * robot.Kt2 * u2] * 2 + [robot.n1 * robot.Kt1 * u1] * 2, rel=1e-15
    )
    assert joint_efforts(robot, u1, u2) == pytest.approx((tau[2], tau[0]), rel=1e-15)
    arm, wheel = tau[2] + tau[3], tau[0] + tau[1]
    # Q = E u = [[-1, -1], [0, 1], [1, -1]] @ [both arm efforts, both wheel efforts]
    q = E(robot) @ np.array([u1, u2])
    np.testing.assert_allclose(q, [-arm - wheel, wheel, arm - wheel], rtol=1e-14, atol=1e-14)
    p13, p2, p3 = generalised_forces(model_constants(robot), u1, u2)
    assert (p13, p2, p3) == pytest.approx((-2.0 * arm, wheel, arm - wheel), rel=1e-14, abs=1e-14)


def test_efforts_follow_command_joints_and_convert_back(robot):
    from wheelarm_control.effort import EffortMap

    order = ["arm_right", "wheel_left", "arm_left", "wheel_right"]
    em = EffortMap.make(robot, order, WHEELS, ARMS)
    assert em.joints == tuple(order) and em.kinds == (0, 1, 0, 1)
    tau = em.efforts(1.5, -4.0)
    assert tau[0] == tau[2] == pytest.approx(robot.n1 * robot.Kt1 * 1.5)
    assert tau[1] == tau[3] == pytest.approx(robot.n2 * robot.Kt2 * -4.0)
    assert em.currents(tau) == pytest.approx((1.5, -4.0), rel=1e-15)
    # a pair that differs: the planar model takes the pair's mean
    a, w = robot.n1 * robot.Kt1, robot.n2 * robot.Kt2
    assert em.currents([a * 1.0, w * 2.0, a * 3.0, w * 4.0]) == pytest.approx((2.0, 3.0))
    # filled in place
    out = [9.0] * 4
    assert em.efforts(0.0, 0.0, out) is out and out == [0.0] * 4


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], [0.0] * 5, [0.0, math.nan, 0.0, 0.0]])
def test_bad_effort_commands_give_no_currents(robot, bad):
    from wheelarm_control.effort import EffortMap

    assert EffortMap.make(robot, JOINTS, WHEELS, ARMS).currents(bad) is None


@pytest.mark.parametrize(
    "joints",
    [
        ["wheel_left", "wheel_right", "arm_left"],
        ["wheel_left", "wheel_right", "arm_left", "arm_left"],
        ["wheel_left", "wheel_right", "arm_left", "caster"],
        "wheel_left",
    ],
)
def test_command_joints_must_name_each_joint_once(robot, joints):
    from wheelarm_control.effort import EffortMap
    from wheelarm_control.errors import ParamError

    with pytest.raises(ParamError, match=r"controller\.command_joints = .*each of the wheel"):
        EffortMap.make(robot, joints, WHEELS, ARMS)


def test_controller_parameters_of_the_command_path():
    from wheelarm_control.errors import ParamError
    from wheelarm_control.node_params import NODE_DEFAULTS, READ_ONLY, all_defaults, build_runtime
    from wheelarm_control.params import NODE_ONLY_KEYS

    assert NODE_DEFAULTS["command_interface"] == "motor_command"
    assert NODE_DEFAULTS["command_joints"] == JOINTS
    assert "command_interface" in READ_ONLY
    assert {"command_interface", "command_joints"} <= NODE_ONLY_KEYS  # a params file may hold them
    values = all_defaults()
    assert build_runtime(values).command_interface == "motor_command"
    rt = build_runtime({**values, "command_interface": "effort"})
    assert rt.effort.joints == tuple(JOINTS)
    with pytest.raises(ParamError, match=r"controller\.command_interface = 'torque': must be"):
        build_runtime({**values, "command_interface": "torque"})
    renamed = {**values, "wheel_joints": ["lw", "rw"]}
    assert build_runtime(renamed).joint_names[:2] == ("lw", "rw")  # motor_command: not needed
    with pytest.raises(ParamError, match=r"controller\.command_joints = "):
        build_runtime({**renamed, "command_interface": "effort"})
    ok = {
        **renamed,
        "command_interface": "effort",
        "command_joints": ["arm_left", "lw", "rw", "arm_right"],
    }
    assert build_runtime(ok).effort.kinds == (0, 1, 1, 0)


def test_simulator_parameters_of_the_command_path():
    from wheelarm_control.errors import ParamError
    from wheelarm_sim.sim_params import SimulatorParams
    from wheelarm_sim.sim_run import SimConfig

    values = SimulatorParams.defaults().to_mapping()
    assert values["command_interface"] == "motor_command"
    assert SimConfig.from_params(SimulatorParams.defaults()).effort is None
    p = SimulatorParams.from_mapping(
        {**values, "command_interface": "effort", "plant_scale.Kt1": 0.8}
    )
    cfg = SimConfig.from_params(p)
    # the nominal n Kt converts (the plant's own, mismatched Kt1 then makes the torque)
    assert cfg.effort.arm_nm_per_a == pytest.approx(cfg.robot.n1 * cfg.robot.Kt1 / 0.8)
    with pytest.raises(ParamError, match=r"simulator\.command_interface = 'x': must be"):
        SimulatorParams.from_mapping({**values, "command_interface": "x"})
    with pytest.raises(ParamError, match=r"simulator\.command_joints = .*each of the wheel"):
        SimulatorParams.from_mapping(
            {**values, "command_interface": "effort", "command_joints": JOINTS[:3]}
        )


# ------------------------------------------------------------------ the controller node


def _effort_probe(ros, node):
    """Subscribe ``node`` to the effort commands; return the list they are appended to."""
    from std_msgs.msg import Float64MultiArray

    from wheelarm_control.ros.qos import COMMAND_QOS

    got: list = []
    node.create_subscription(
        Float64MultiArray, "effort_controller/commands", got.append, COMMAND_QOS
    )
    return got


def _effort_controller(ros, **params):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    overrides = [
        Parameter("use_sim_time", value=True),
        Parameter("command_interface", value="effort"),
    ]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(ControllerNode(context=ros.context, parameter_overrides=overrides))


def test_controller_publishes_its_currents_as_joint_efforts(ros, robot):
    from wheelarm_control.effort import EffortMap

    order = ["arm_left", "arm_right", "wheel_left", "wheel_right"]
    ctrl = _effort_controller(ros, command_joints=order)
    sim = ScriptedRobot(ros)
    efforts = _effort_probe(ros, sim.node)
    sim.wait_connected()
    ros.wait_for(
        lambda: sim.node.count_publishers("effort_controller/commands") == 1,
        10.0,
        "the controller's effort publisher",
    )
    assert sim.node.count_publishers("motor_command") == 0  # no MotorCommand publisher at all
    states = [sim.tick(k * PERIOD_NS) for k in range(1, 6)]
    ros.wait_for(lambda: len(efforts) >= len(sim.states), 5.0, "one effort command per tick")
    assert states[-1].mode == 1 and len(efforts) == len(sim.states)
    em = EffortMap.make(robot, order, WHEELS, ARMS)
    for st, cmd in zip(sim.states, efforts, strict=True):  # both in publication order
        assert list(cmd.data) == em.efforts(st.arm_current_a, st.wheel_current_a)
    assert abs(efforts[-1].data[0]) > 0.01 and abs(efforts[-1].data[2]) > 0.01
    assert sim.commands == []
    assert ctrl.runtime.effort.joints == tuple(order)


def test_controller_sends_zero_efforts_on_fault_deactivate_and_shutdown(ros):
    from rclpy.lifecycle import TransitionCallbackReturn
    from std_srvs.srv import Trigger

    ctrl = _effort_controller(ros)
    sim = ScriptedRobot(ros)
    efforts = _effort_probe(ros, sim.node)
    sim.wait_connected()
    t = PERIOD_NS
    for _ in range(3):
        st = sim.tick(t)
        t += PERIOD_NS
    ros.wait_for(lambda: len(efforts) == len(sim.states), 5.0, "the efforts of 3 ticks")
    assert st.mode == 1 and any(v != 0.0 for v in efforts[-1].data)

    # FAULT (a non-finite IMU): the tick's command is zero efforts
    st = sim.tick(t, q1=math.nan)
    ros.wait_for(lambda: len(efforts) == len(sim.states), 5.0, "the FAULT tick's efforts")
    assert st.mode == 3 and list(efforts[-1].data) == [0.0] * 4
    t += PERIOD_NS
    assert call(ros, sim.node, Trigger, "/controller/reset", Trigger.Request()).success
    for _ in range(2):
        st = sim.tick(t)
        t += PERIOD_NS
    ros.wait_for(lambda: len(efforts) == len(sim.states), 5.0, "the efforts after the reset")
    assert st.mode == 1 and any(v != 0.0 for v in efforts[-1].data)

    # deactivate: one zero command (and no state)
    n = len(efforts)
    assert ctrl.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    ros.wait_for(lambda: len(efforts) == n + 1, 5.0, "the zero efforts of deactivate")
    assert list(efforts[-1].data) == [0.0] * 4

    # shutdown from active: zero efforts again
    assert ctrl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    # on sim time, activating ticks once at the clock's reading: no sample yet, zero efforts
    ros.wait_for(lambda: len(efforts) == n + 2, 5.0, "the efforts of the activation's tick")
    assert list(efforts[-1].data) == [0.0] * 4
    for _ in range(2):
        st = sim.tick(t)
        t += PERIOD_NS
    ros.wait_for(lambda: len(efforts) == n + 2 + 2, 5.0, "the efforts after re-activation")
    assert st.mode == 1 and any(v != 0.0 for v in efforts[-1].data)
    assert ctrl.trigger_shutdown() == TransitionCallbackReturn.SUCCESS
    ros.wait_for(lambda: len(efforts) == n + 5, 5.0, "the zero efforts of shutdown")
    assert list(efforts[-1].data) == [0.0] * 4


# ------------------------------------------------------------------ the closed loop


@pytest.mark.slow  # a whole closed-loop run over DDS
def test_closed_loop_through_the_effort_path_stands_up(ros):
    """Controller and simulator both on ``command_interface: effort``, lockstep.

    The efforts carry the currents exactly (n Kt i, then back over the same n Kt), so the
    controller's currents are those of the core's own pipeline, as on motor_command
    (test_closed_loop.test_commands_agree_with_the_core); motor_command carries nothing.
    """
    import rclpy
    from rclpy.parameter import Parameter
    from ros_helpers import core_pipeline

    from wheelarm_control.ros.qos import COMMAND_QOS, STATE_QOS
    from wheelarm_msgs.msg import ControllerState, MotorCommand
    from wheelarm_sim.node import SimulatorNode

    ctrl = _effort_controller(ros)
    probe = ros.add(rclpy.create_node("probe", context=ros.context))
    motor: list = []
    states: list = []
    probe.create_subscription(MotorCommand, "motor_command", motor.append, COMMAND_QOS)
    probe.create_subscription(ControllerState, "controller/state", states.append, STATE_QOS)
    efforts = _effort_probe(ros, probe)
    sim = ros.add(
        SimulatorNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("clock_mode", value="lockstep"),
                Parameter("duration_s", value=10.0),
                Parameter("command_interface", value="effort"),
            ],
        )
    )
    ros.wait_for(lambda: sim.done, 120.0, "the lockstep run over efforts to finish")
    q1, _q2, q3, _dq1, dq2, _dq3 = sim.x
    assert abs(q1) < 1.0 * DEG and abs(q3) < 1.0 * DEG and abs(dq2) < 1.0 * DEG
    s = sim.summary
    assert s["upright"] and s["command_timeouts"] == 0 and s["bad_commands"] == 0, s
    assert ctrl.supervisor_state.mode == 2  # LQR after the switch
    # motor_command: no publisher, nothing received
    assert probe.count_publishers("motor_command") == 0
    ros.spin_for(0.2)
    assert motor == []
    assert len(efforts) >= 1000
    # the controller's currents over the effort path == the core's pipeline
    live = np.array([(m.arm_current_a, m.wheel_current_a) for m in states if m.mode in (1, 2)])
    n = min(len(live), 1000)
    assert n >= 999
    np.testing.assert_allclose(live[:n], core_pipeline(n), rtol=0, atol=1e-9)


# ------------------------------------------------------------------ the watchdog


def _watch(ros, node, got: list, tag: str):
    """Record (receive time [s, monotonic], is the watchdog's own, data) of effort commands."""
    from std_msgs.msg import Float64MultiArray

    from wheelarm_control.ros.qos import COMMAND_QOS

    def on(m):
        own = len(m.layout.dim) > 0 and m.layout.dim[0].label == tag
        got.append((time.monotonic(), own, list(m.data)))

    return node.create_subscription(
        Float64MultiArray, "effort_controller/commands", on, COMMAND_QOS
    )


def test_watchdog_zeros_when_commands_stop_and_yields_when_they_resume(ros):
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from wheelarm_control.ros.effort_watchdog import EffortWatchdog
    from wheelarm_control.ros.qos import COMMAND_QOS

    # (0.25 s, not the default 0.1 s: a loaded test machine can stall a stream for 0.1 s)
    timeout_s, rate_hz = 0.25, 50.0
    dog = ros.add(
        EffortWatchdog(
            context=ros.context,
            parameter_overrides=[
                Parameter("timeout_s", value=timeout_s),
                Parameter("rate_hz", value=rate_hz),
            ],
        )
    )
    node = ros.add(rclpy.create_node("fake_controller", context=ros.context))
    pub = node.create_publisher(Float64MultiArray, "effort_controller/commands", COMMAND_QOS)
    got: list = []
    _watch(ros, node, got, dog.tag)
    ros.wait_for(lambda: pub.get_subscription_count() >= 2, 10.0, "the watchdog and the probe")
    cmd = Float64MultiArray(data=[0.5, 0.5, -0.2, -0.2])
    ros.spin_for(0.3)
    assert dog.zeros_published == 0  # it never engages before it has seen a command

    def stream(seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            pub.publish(cmd)
            ros.spin_for(0.01)

    stream(0.5)
    assert not dog.engaged and dog.zeros_published == 0 and dog.commands_received >= 20
    n = len(got)
    ros.wait_for(lambda: any(own for _, own, _ in got[n:]), 2.0, "the watchdog's zeros")
    last_cmd = max(t for t, own, _ in got if not own)
    first_zero = min(t for t, own, _ in got if own)
    gap = first_zero - last_cmd
    print(f"watchdog: zeros {gap * 1e3:.1f} ms after the last command")
    assert timeout_s - 0.02 < gap < timeout_s + 1.0 / rate_hz + 0.05
    zeros = [d for _, own, d in got if own]
    assert zeros[0] == [0.0] * 4 and dog.engaged and dog.engagements == 1
    # ... republished at its rate while engaged
    ros.spin_for(0.3)
    assert 0.3 * rate_hz * 0.5 <= sum(own for _, own, _ in got) <= 0.4 * rate_hz + 2
    # commands resume: it stops
    stream(0.2)
    assert not dog.engaged
    k = len(got)
    stream(0.3)
    assert not any(own for _, own, _ in got[k:])


def _stop(proc: subprocess.Popen, sig=signal.SIGTERM, timeout_s=10.0) -> int | None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
            return None
    return proc.returncode


@pytest.mark.slow  # real processes
def test_watchdog_zeros_after_the_controller_process_is_killed(ros, ros_env, tmp_path):
    """Processes as on a robot: the simulator (real time, effort input) in place of the
    hardware, the controller on efforts, the watchdog beside them. SIGKILL the controller
    while it commands torque: the watchdog's zeros follow within timeout + one period."""
    import rclpy

    # (0.25 s, not the default 0.1 s: a loaded test machine can stall a stream for 0.1 s)
    timeout_s, rate_hz = 0.25, 50.0
    env = ros_env(ros.domain_id)
    probe = ros.add(rclpy.create_node("kill_probe", context=ros.context))
    tag = "zeros from /effort_watchdog"
    got: list = []
    sub = _watch(ros, probe, got, tag)
    procs: dict[str, subprocess.Popen] = {}
    try:
        cmd = {
            "dog": [
                str(LIB / "wheelarm_control" / "effort_watchdog"),
                "--ros-args",
                "-p",
                f"timeout_s:={timeout_s}",
                "-p",
                f"rate_hz:={rate_hz}",
            ],
            "sim": [
                str(LIB / "wheelarm_sim" / "simulator"),
                "--ros-args",
                "-p",
                "clock_mode:=realtime",
                "-p",
                "physics_rate_hz:=200.0",  # (a lighter plant process on a shared machine)
                "-p",
                "command_interface:=effort",
            ],
            # (a loaded machine's jitter must not fault it before the kill)
            "ctrl": [
                str(LIB / "wheelarm_control" / "controller"),
                "--ros-args",
                "-p",
                "command_interface:=effort",
                "-p",
                "sensor_timeout_periods:=50.0",
            ],
        }

        def start(name: str) -> None:
            with open(tmp_path / f"{name}.log", "w") as log:  # the child keeps its own fd
                procs[name] = subprocess.Popen(
                    cmd[name], env=env, stdout=log, stderr=subprocess.STDOUT
                )

        def tail(name: str) -> str:
            return (tmp_path / f"{name}.log").read_text()[-2000:]

        # as on a robot: the hardware and the watchdog are up (and discovered) first
        start("dog")
        start("sim")
        ros.wait_for(
            lambda: sub.get_publisher_count() >= 1 and probe.count_publishers("/joint_states") >= 1,
            30.0,
            lambda: f"the watchdog and the simulator to be discovered\n{tail('dog')}{tail('sim')}",
        )
        start("ctrl")
        # torque flowing from the controller, for a while
        ros.wait_for(
            lambda: (
                sub.get_publisher_count() >= 2
                and sum(1 for _, own, d in got if not own and any(d)) >= 50
            ),
            60.0,
            lambda: (
                f"non-zero efforts from the controller ({len(got)} messages)\n"
                f"{tail('ctrl')}{tail('sim')}"
            ),
        )
        # the watchdog has seen the controller's commands too (discovery is per process)
        ros.wait_for(
            lambda: "armed" in tail("dog"), 30.0, lambda: f"the watchdog armed\n{tail('dog')}"
        )
        # (on a starved machine the controller can miss timeout_s, and the watchdog rightly
        # steps in; it must have stepped back for the torque that followed)
        early = sum(own for _, own, _ in got)
        procs["ctrl"].send_signal(signal.SIGKILL)
        procs["ctrl"].wait(timeout=10.0)
        n_before = len(got)
        ros.wait_for(
            lambda: any(own for _, own, _ in got[n_before:]),
            5.0,
            lambda: f"the watchdog's zeros after the kill\n{tail('dog')}",
        )
        last_cmd = max(t for t, own, _ in got if not own)
        first_zero = min(t for t, own, _ in got[n_before:] if own)
        gap = first_zero - last_cmd
        print(
            f"watchdog after SIGKILL: zeros {gap * 1e3:.1f} ms after the last command "
            f"({early} zeros before the kill)"
        )
        # after the kill, and from the watchdog's own timer; how soon (timeout + one check
        # period, 255-271 ms measured) is a wall-time figure, printed above, not asserted
        # tightly: a shared 2-core machine can hold any process for a few hundred ms
        assert 0.0 < gap < timeout_s + 2.0, tail("dog")
        zero = next(d for _, own, d in got[n_before:] if own)
        assert zero == [0.0] * 4

        # it keeps the robot at zero: more zeros follow (waited for, not a fixed window: a
        # loaded machine can hold either process for longer than a few periods)
        def zeros_after_kill() -> int:
            return sum(own for _, own, _ in got[n_before:])

        ros.wait_for(
            lambda: zeros_after_kill() >= 3,
            5.0,
            lambda: f"3 zeros from the watchdog (got {zeros_after_kill()})",
        )
        assert "publishing zeros" in tail("dog")
        assert procs["dog"].poll() is None and procs["sim"].poll() is None
        assert _stop(procs["dog"]) == 0
    finally:
        for proc in procs.values():
            _stop(proc, signal.SIGKILL)
