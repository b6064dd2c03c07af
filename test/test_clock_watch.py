"""A time source that goes away is a fault; the time base cannot change under a running loop."""

from __future__ import annotations

import pytest

from wheelarm_control.ros.clock_watch import CLOCK_TIMEOUT_S, clock_stopped

LIVE_MODES = (1, 2)
FAULT = 3


def test_clock_stopped_rule():
    assert clock_stopped(0.0, "/clock", 1, CLOCK_TIMEOUT_S) == ""
    assert clock_stopped(CLOCK_TIMEOUT_S - 0.01, "/clock", 1, CLOCK_TIMEOUT_S) == ""
    line = clock_stopped(1.2, "/r1/clock", 1, CLOCK_TIMEOUT_S)
    assert line.startswith("clock stopped: ROS time has not advanced for 1.20 s (wall)")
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
