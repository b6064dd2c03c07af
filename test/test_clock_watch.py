"""A time source that goes away is a fault; the time base cannot change under a running loop."""

from __future__ import annotations

import pytest

from wheelarm_control.ros.clock_watch import CLOCK_TIMEOUT_S, clock_stopped

LIVE_MODES = (1, 2)
FAULT = 3


def test_clock_stopped_rule():
    assert clock_stopped(0.0, "/clock", 1, CLOCK_TIMEOUT_S) == ""
    assert clock_stopped(CLOCK_TIMEOUT_S - 0.01, "/clock", 1, CLOCK_TIMEOUT_S) == ""
    assert clock_stopped(1.4, "/clock", 1, CLOCK_TIMEOUT_S) == ""  # a starved simulator
    line = clock_stopped(CLOCK_TIMEOUT_S + 0.2, "/r1/clock", 1, CLOCK_TIMEOUT_S)
    assert line.startswith(
        f"clock stopped: ROS time has not advanced for {CLOCK_TIMEOUT_S + 0.2:.2f} s (wall)"
    )
    assert "/r1/clock has 1 publisher(s)" in line and "~/reset" in line


def lockstep_pair(ros):
    import rclpy
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_control.ros.qos import COMMAND_QOS
    from wheelarm_msgs.msg import MotorCommand
    from wheelarm_sim.node import SimulatorNode

    ctrl = ros.add(
        ControllerNode(
            context=ros.context, parameter_overrides=[Parameter("use_sim_time", value=True)]
        )
    )
    probe = ros.add(rclpy.create_node("probe", context=ros.context))
    commands: list = []
    probe.create_subscription(MotorCommand, "motor_command", commands.append, COMMAND_QOS)
    sim = ros.add(
        SimulatorNode(
            context=ros.context, parameter_overrides=[Parameter("clock_mode", value="lockstep")]
        )
    )
    ros.wait_for(lambda: sim.live and sim.plant_time_s > 1.0, 60.0, "the lockstep run to go")
    return sim, ctrl, commands


def test_a_clock_publisher_that_dies_faults_the_controller_with_zero_current(ros):
    sim, ctrl, commands = lockstep_pair(ros)
    assert ctrl.supervisor_state.mode in LIVE_MODES
    assert any(c.wheel_current_a != 0.0 for c in commands[-10:])
    # the simulator dies: no /clock any more, so the controller's timer stops with it
    ros.executor.remove_node(sim)
    ros.nodes.remove(sim)
    sim.destroy_node()
    ros.wait_for(
        lambda: ctrl.supervisor_state.mode == FAULT, 5.0 * CLOCK_TIMEOUT_S, "a clock-stopped FAULT"
    )
    assert ctrl.supervisor_state.fault_reason.startswith("clock stopped")
    # the last command on the wire is zero current, in FAULT
    ros.wait_for(lambda: commands[-1].mode == FAULT, 5.0, "the zero command")
    last = commands[-1]
    assert (last.arm_current_a, last.wheel_current_a) == (0.0, 0.0)


def test_a_simulator_starved_for_a_second_and_a_half_only_pauses_the_world(ros):
    # a loaded machine held a lockstep simulator up for over a second: with a 1 s bound
    # that faulted the demo (exit 4); the world only paused, and the run goes on
    sim, ctrl, _ = lockstep_pair(ros)
    ros.executor.remove_node(sim)  # the simulator gets no time; the controller spins on
    ros.spin_for(1.5)
    assert ctrl.supervisor_state.mode in LIVE_MODES, ctrl.supervisor_state.fault_reason
    ros.executor.add_node(sim)
    t_s = sim.plant_time_s
    ros.wait_for(lambda: sim.plant_time_s > t_s + 0.5, 30.0, "the lockstep run to go on")
    assert ctrl.supervisor_state.mode in LIVE_MODES, ctrl.supervisor_state.fault_reason


@pytest.mark.parametrize("value", [True, False])
def test_use_sim_time_cannot_change_while_active(ros, value):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    ctrl = ros.add(
        ControllerNode(
            context=ros.context, parameter_overrides=[Parameter("use_sim_time", value=not value)]
        )
    )
    assert ctrl.lifecycle_state() == "active"
    result = ctrl.set_parameters([Parameter("use_sim_time", value=value)])[0]
    assert not result.successful and "use_sim_time cannot change while active" in result.reason
    assert ctrl.get_parameter("use_sim_time").value is (not value)
    # the same value is no change, and inactive it may change
    assert ctrl.set_parameters([Parameter("use_sim_time", value=not value)])[0].successful
    ctrl.trigger_deactivate()
    assert ctrl.set_parameters([Parameter("use_sim_time", value=value)])[0].successful
    assert ctrl.get_parameter("use_sim_time").value is value
