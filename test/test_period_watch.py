"""A control step overdue while driving faults from outside the executor, with zero current.

A sensor flood grows the EventsExecutor's queue, and the control timer (whose due time and
dispatch go through that queue) runs hundreds of milliseconds late. The period watch is a
thread beside the executor: here the executor is held up for far longer than the watch's
bound (seconds against 0.25 s), so the outcome does not depend on the machine's load.
"""

from __future__ import annotations

import math
import time

from wheelarm_control.period_watch import (
    DEGRADED_WINDOW_S,
    LOST_MIN_S,
    PeriodWatch,
    busiest,
    lost_after_s,
    period_lost,
)
from wheelarm_control.ros.clock_watch import CLOCK_TIMEOUT_S

LIVE_MODES = (1, 2)
FAULT = 3
#: How long a test holds the executor up [s]: many times the watch's 0.25 s bound.
HOLD_S = 3.0


def test_the_bound_is_generous_and_longer_on_sim_time():
    assert lost_after_s(0.01) == LOST_MIN_S == 0.25  # 25 periods at 100 Hz
    assert lost_after_s(0.1) == 1.0  # a 10 Hz loop: 10 periods
    # on sim time, after the clock watch (a stopped /clock is its fault); off with it
    assert lost_after_s(0.01, CLOCK_TIMEOUT_S) == 2.0 * CLOCK_TIMEOUT_S
    assert lost_after_s(0.01, math.inf) == math.inf


def test_an_infinite_bound_never_faults():
    clock = FakeClock()
    lost: list = []
    watch = PeriodWatch(lambda r, t: lost.append(r), lambda: {}, clock=clock)
    watch.stepped(True, 0.01, math.inf, "SMC")
    for _ in range(500):
        clock.t += 0.02
        assert watch.check() == ""
    assert lost == []


def test_the_reason_names_the_flood_or_the_starvation():
    assert busiest({}, 1.0) == ("", 0, False)
    assert busiest({"imu/data": 5000, "joint_states": 30}, 0.5) == ("imu/data", 5000, True)
    assert busiest({"imu/data": 100, "joint_states": 30}, 0.5) == ("imu/data", 100, False)
    line = period_lost(0.5, 0.01, "SMC", {"imu/data": 5000, "joint_states": 30})
    assert line.startswith("control period lost: no control step for 0.50 s")
    assert "while in SMC: flood on imu/data: 5000 messages" in line
    assert "its subscription is closed until ~/reset" in line and "zero current" in line
    line = period_lost(0.5, 0.01, "LQR", {"imu/data": 40, "joint_states": 30})
    assert "flood" not in line and "the executor or the process is starved" in line
    assert "the busiest input is imu/data, 40 messages" in line
    assert "all: imu/data 40, joint_states 30" in line
    line = period_lost(0.5, 0.01, "LQR", {"imu/data": 0})
    assert "starved; no input was delivered in that time" in line


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_the_watch_faults_once_when_a_driving_step_is_overdue():
    clock = FakeClock()
    counts = {"imu/data": 0, "joint_states": 0}
    lost: list[tuple[str, str]] = []
    watch = PeriodWatch(lambda r, t: lost.append((r, t)), lambda: counts, clock=clock)

    def look(after_s: float) -> str:  # the watch's own looks come every 20 ms
        end = clock.t + after_s
        while clock.t < end - 1e-9:
            clock.t += 0.02
            if watch.check():
                return lost[-1][0]
        return ""

    # not driving (IDLE, start-up): a step never comes, and nothing is lost
    watch.stepped(False, 0.01, 0.25, "IDLE")
    assert look(2.0) == ""
    # driving, steps on time: nothing (the gap rule alone: here a step every 20 ms)
    for _ in range(100):
        watch.stepped(True, 0.01, 0.25, "SMC", count=False)
        assert look(0.02) == ""
    # no step for 0.3 s while 3000 IMU messages come: a flood on imu/data
    counts["imu/data"] += 3000
    counts["joint_states"] += 30
    reason = look(0.3)
    assert reason.startswith("control period lost") and "flood on imu/data" in reason, reason
    assert lost == [(reason, "imu/data")]
    assert look(2.0) == ""  # once per loss
    # a step re-arms; a starvation without any input is named as such, with no topic
    watch.stepped(True, 0.01, 0.25, "LQR", count=False)
    assert "starved; no input was delivered" in look(0.3)
    assert lost[-1][1] == ""
    # disarmed (the timer stopped): nothing
    watch.stepped(True, 0.01, 0.25, "LQR", count=False)
    watch.disarm()
    assert look(2.0) == ""


def run_steps(watch, clock, step_every_s: float, seconds: float, count: bool = True) -> str:
    """Steps every ``step_every_s`` while driving, the watch looking every 20 ms."""
    next_step = clock.t
    end = clock.t + seconds
    while clock.t < end:
        clock.t += 0.01
        if clock.t >= next_step - 1e-9:
            watch.stepped(True, 0.01, 0.25, "SMC", count=count)
            next_step += step_every_s
        if round(clock.t * 100) % 2 == 0:
            reason = watch.check()
            if reason:
                return reason
    return ""


def test_a_loop_that_runs_at_a_fifth_of_its_rate_faults_as_degraded():
    clock = FakeClock()
    counts = {"imu/data": 0}
    lost: list = []
    watch = PeriodWatch(lambda r, t: lost.append((r, t)), lambda: counts, clock=clock)
    # every gap 100 ms, far below the 0.25 s bound, yet 10 steps a second where 100 are due
    reason = run_steps(watch, clock, 0.1, 5.0)
    assert reason.startswith("control period degraded: "), reason
    assert "control steps in the last 2 s (wall) where 200 are due" in reason, reason
    assert len(lost) == 1
    # not before a whole window of driving: it gets its chance first
    assert DEGRADED_WINDOW_S <= clock.t - 100.0 <= DEGRADED_WINDOW_S + 0.5, clock.t


def test_a_slower_but_sound_loop_and_sim_time_are_not_degraded():
    clock = FakeClock()
    watch = PeriodWatch(lambda r, t: None, lambda: {}, clock=clock)
    assert run_steps(watch, clock, 0.03, 5.0) == ""  # a third of the rate: still enough
    # on sim time a slow simulator spaces the steps in wall time: not counted
    watch = PeriodWatch(lambda r, t: None, lambda: {}, clock=clock)
    assert run_steps(watch, clock, 0.1, 5.0, count=False) == ""


def test_a_paused_process_is_not_blamed_on_the_executor():
    clock = FakeClock()
    lost: list = []
    held: list[str] = []
    watch = PeriodWatch(
        lambda r, t: lost.append(r), lambda: {}, clock=clock, on_held_up=held.append
    )
    watch.stepped(True, 0.01, 0.25, "SMC")
    clock.t += 5.0  # the whole process (the watch too) was paused 5 s
    assert watch.check() == ""
    # not a fault, but not silent either
    assert len(held) == 1 and held[0].startswith("no control step for 5.00 s while in SMC")
    assert "this watch was held up too (5.00 s between two looks)" in held[0], held
    looks = 0
    while not lost and looks < 100:  # the executor gets its chance first: 0.25 s more
        clock.t += 0.02
        looks += 1
        watch.check()
    assert len(lost) == 1 and looks == 13, (looks, lost)


def test_the_watch_thread_starts_and_stops():
    lost: list = []
    watch = PeriodWatch(lambda r, t: lost.append(r), lambda: {})
    watch.start()
    watch.start()  # idempotent
    with watch.lock:
        watch.stepped(True, 0.01, 0.05, "SMC")
    deadline = time.monotonic() + 10.0
    while not lost and time.monotonic() < deadline:
        time.sleep(0.01)
    watch.stop()
    watch.stop()
    assert lost and lost[0].startswith("control period lost"), lost
    assert watch.error == ""


# ---------------------------------------------------------------- the node


def driving_pair(ros):
    """A controller (wall time) and a real-time simulator in this process, in SMC/LQR."""
    import rclpy

    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_control.ros.qos import COMMAND_QOS
    from wheelarm_msgs.msg import MotorCommand
    from wheelarm_sim.node import SimulatorNode

    ctrl = ros.add(ControllerNode(context=ros.context))
    probe = ros.add(rclpy.create_node("probe", context=ros.context))
    commands: list = []
    probe.create_subscription(MotorCommand, "motor_command", commands.append, COMMAND_QOS)
    ros.add(SimulatorNode(context=ros.context))
    ros.wait_for(
        lambda: (
            ctrl.supervisor_state.mode in LIVE_MODES
            and sum(c.mode in LIVE_MODES for c in commands) > 20
        ),
        60.0,
        lambda: f"the run to drive (mode {ctrl.supervisor_state}, {len(commands)} commands)",
    )
    return ctrl, commands


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def wall_ros_s(ctrl) -> float:
    return ctrl.get_clock().now().nanoseconds * 1e-9


def test_a_flood_that_holds_the_executor_faults_with_zero_current_while_it_lasts(ros):
    """The flood's messages arrive through the IMU callback, and no control step runs."""
    from sensor_msgs.msg import Imu

    ctrl, commands = driving_pair(ros)
    msg = Imu()
    msg.header.frame_id = "base_link"
    msg.orientation.y = msg.orientation.w = 0.5**0.5
    t_hold = wall_ros_s(ctrl)
    end = time.monotonic() + HOLD_S
    while time.monotonic() < end:  # the executor is held by the flood's callbacks
        ctrl._on_imu(msg)
    t_end = wall_ros_s(ctrl)
    ros.wait_for(
        lambda: any(stamp_s(c) > t_hold and c.mode == FAULT for c in commands),
        10.0,
        "the zero command",
    )
    reason = ctrl.supervisor_state.fault_reason
    assert ctrl.supervisor_state.mode == FAULT, ctrl.supervisor_state
    assert reason.startswith("control period lost: no control step for"), reason
    assert "flood on imu/data" in reason, reason
    after = [c for c in commands if stamp_s(c) > t_hold]
    # the zero came while the executor was held (from the watch's thread), not afterwards
    assert after[0].mode == FAULT and stamp_s(after[0]) < t_end, (after[:3], t_end)
    assert all((c.arm_current_a, c.wheel_current_a) == (0.0, 0.0) for c in after), after[:5]
    # the next steps close the flooding subscription, and the node stays in FAULT
    ros.wait_for(lambda: "imu/data" not in ctrl._subs, 10.0, "imu/data closed")
    assert ctrl.lifecycle_state() == "active" and ctrl.supervisor_state.mode == FAULT


def test_an_executor_held_up_without_a_flood_faults_naming_the_starvation(ros):
    ctrl, commands = driving_pair(ros)
    t_hold = wall_ros_s(ctrl)
    time.sleep(HOLD_S)  # nobody spins: the executor is held (a blocking callback)
    t_end = wall_ros_s(ctrl)
    ros.wait_for(
        lambda: any(stamp_s(c) > t_hold and c.mode == FAULT for c in commands),
        10.0,
        "the zero command",
    )
    reason = ctrl.supervisor_state.fault_reason
    assert reason.startswith("control period lost"), reason
    assert "the executor or the process is starved" in reason and "flood" not in reason
    after = [c for c in commands if stamp_s(c) > t_hold]
    assert after[0].mode == FAULT and stamp_s(after[0]) < t_end, (after[:3], t_end)
    assert all((c.arm_current_a, c.wheel_current_a) == (0.0, 0.0) for c in after), after[:5]
    assert {"imu/data", "joint_states"} <= ctrl._subs.keys()  # no topic is blamed


def test_an_inactive_controller_is_not_watched(ros):
    ctrl, commands = driving_pair(ros)
    ctrl.trigger_deactivate()
    assert ctrl.lifecycle_state() == "inactive"
    time.sleep(1.0)  # four times the bound, no step: the timer is off
    ros.spin_until(lambda: False, timeout_s=0.2)
    assert ctrl.supervisor_state.mode != FAULT, ctrl.supervisor_state
    assert commands[-1].mode == 0 and commands[-1].wheel_current_a == 0.0
