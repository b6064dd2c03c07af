"""The graph: a second commander or a second /clock source is named; a controller that is
not the only commander does not drive."""

from __future__ import annotations

import pytest
from ros_helpers import PERIOD_NS, ScriptedRobot, make_controller

from wheelarm_control.ros.startup_watch import clock_sources, co_publishers, other_commanders

SMC, FAULT = 1, 3


def test_other_commanders_rule():
    me = "/controller"
    assert other_commanders("/motor_command", co_publishers([(me, "01")], me), me) == ""
    others = co_publishers([(me, "01"), ("/r2/controller", "02")], me)
    line = other_commanders("/motor_command", others, me)
    assert "/r2/controller (publisher 02)" in line and "does not drive" in line
    # judged by GID, not by name: the effort watchdog's name is no pass (its zeros are:
    # the start-up watch judges the effort topic by what it carries)
    topic = "/effort_controller/commands"
    assert co_publishers([(me, "01"), ("/effort_watchdog", "03")], me) == [
        ("/effort_watchdog", "03")
    ]
    # a publisher whose node the graph has not discovered yet is judged at the next check
    unknown = "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"
    assert co_publishers([(me, "01"), (unknown, "04")], me) == []
    line = other_commanders(
        topic, co_publishers([(me, "01"), (unknown, "04"), ("/r2/controller", "02")], me), me
    )
    assert "/r2/controller" in line and "UNKNOWN" not in line


def test_clock_sources_rule():
    assert clock_sources("/clock", ["/simulator"]) == ""
    assert "/player" in clock_sources("/clock", ["/simulator", "/player"])


def test_a_second_commander_faults_the_controller_and_is_named(ros):
    from wheelarm_control.ros.qos import COMMAND_QOS
    from wheelarm_msgs.msg import MotorCommand

    ctrl = make_controller(ros)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    t = PERIOD_NS
    assert robot.tick(t).mode in (0, SMC)
    t += PERIOD_NS
    assert robot.tick(t).mode == SMC
    import rclpy

    rogue = ros.add(rclpy.create_node("rogue_commander", context=ros.context))
    rogue.create_publisher(MotorCommand, "motor_command", COMMAND_QOS)
    import time

    st = None
    deadline = time.monotonic() + 5.0  # the watch looks once a second (steady clock)
    while time.monotonic() < deadline:
        t += PERIOD_NS
        st = robot.tick(t)
        if st.mode == FAULT:
            break
    assert st.mode == FAULT, "a second publisher on motor_command was not noticed"
    assert "/rogue_commander" in st.fault_reason and "another commander" in st.fault_reason
    assert robot.last_command(t).arm_current_a == 0.0
    assert ctrl._watch.holding.get("commanders", "").startswith("another commander")


@pytest.mark.parametrize("n_clocks", [2])
def test_a_second_clock_source_is_named(ros, n_clocks):
    import rclpy
    from rosgraph_msgs.msg import Clock

    from wheelarm_control.ros.qos import CLOCK_PUB_QOS

    ctrl = make_controller(ros)
    robot = ScriptedRobot(ros)  # one /clock publisher
    robot.wait_connected()
    other = ros.add(rclpy.create_node("second_sim", context=ros.context))
    other.create_publisher(Clock, "/clock", CLOCK_PUB_QOS)
    seen: list[dict] = [{}]

    def named() -> bool:
        seen[0] = ctrl._watch.check()
        return "clock sources" in seen[0]

    ros.wait_for(named, 10.0, "the second /clock source to be named")
    line = seen[0]["clock sources"]
    assert "/second_sim" in line and "/scripted_robot" in line
