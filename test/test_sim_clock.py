"""A starved simulator slows the world; it does not fault the robot it simulates.

The real-time simulator publishes the plant's time on /clock. A controller on that
clock (``use_sim_time:=true``) waits when the simulator stalls; a controller on wall
time, as on a robot, still faults on the stale sensors. Both nodes run in-process on
one executor; the stall is the simulator's timer held for longer than the sensor
timeout (80 ms) while the controller goes on spinning.
"""

from __future__ import annotations

import time

import pytest

STALL_S = 0.5
LIVE_MODES = (1, 2)  # SMC, LQR


def start_pair(ros, use_sim_time: bool):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_sim.node import SimulatorNode

    sim = ros.add(
        SimulatorNode(
            context=ros.context, parameter_overrides=[Parameter("clock_mode", value="realtime")]
        )
    )
    ctrl = ros.add(
        ControllerNode(
            context=ros.context,
            parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)],
        )
    )
    ros.wait_for(
        lambda: ctrl._startup_phase()[0] == "running" and sim.plant_time_s > 0.3,
        30.0,
        "the controller to drive the released plant",
    )
    assert ctrl.supervisor_state.mode in LIVE_MODES, ctrl.supervisor_state
    return sim, ctrl


def stall(ros, sim, ctrl, seconds: float) -> list[tuple[int, str]]:
    """Hold the simulator's timer for `seconds` of wall time; the controller's modes meanwhile."""
    modes: list[tuple[int, str]] = []
    sim._rt_timer.cancel()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ros.executor.spin_once(timeout_sec=0.01)
        st = ctrl.supervisor_state
        modes.append((int(st.mode), st.fault_reason))
    sim._rt_timer.reset()
    return modes


@pytest.mark.parametrize("use_sim_time", [True, False], ids=["sim_time", "wall_time"])
def test_a_stalled_simulator(ros, use_sim_time):
    sim, ctrl = start_pair(ros, use_sim_time)
    t_before = sim._run.t_s
    during = stall(ros, sim, ctrl, STALL_S)
    # a little wall time after the stall: the plant goes on, the controller judges
    ros.spin_until(lambda: False, timeout_s=0.3)
    st = ctrl.supervisor_state
    if use_sim_time:
        # the controller waited with the world: it never faulted, and still drives
        assert all(m in LIVE_MODES for m, _ in during), during[-1]
        assert st.mode in LIVE_MODES, st.fault_reason
        # the plant lost the stall instead of catching up open-loop
        assert sim.realtime_overruns >= 1
        assert sim._run.t_s - t_before < STALL_S
    else:
        # on wall time the stall is a robot whose drivers stopped: stale sensors, FAULT
        assert st.mode == 3 and "stale" in st.fault_reason, (st.mode, st.fault_reason)


def _set_clock(node, t_ns: int) -> None:
    from rclpy.time import Time

    clock = node.get_clock()
    clock._set_ros_time_is_active(True)
    clock.set_ros_time_override(Time(nanoseconds=t_ns, clock_type=clock.clock_type))


def _dispatch(node) -> None:
    """What an executor does with a due timer: rcl's call (moves the next call), then ours."""
    with node._timer.handle:
        node._timer.handle.call_timer()
    node._on_tick()


def test_a_timer_dispatched_twice_at_one_clock_reading_keeps_the_next_period(ros):
    """rclpy's EventsExecutor can call a due timer twice before /clock moves on (a CI run's
    lockstep stall: a tick at 3.140 s, none at 3.150 s, one at 3.160 s, as after two calls
    at 3.140 s). The repeat is no period: it makes no step, and the next period is due."""
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    ctrl = ros.add(
        ControllerNode(
            context=ros.context, parameter_overrides=[Parameter("use_sim_time", value=True)]
        )
    )
    assert ctrl.lifecycle_state() == "active", ctrl.start_failure
    assert ctrl._ticks == 0  # activated before any /clock: no tick at time 0
    period_ns = ctrl.runtime.tick.period_ns
    t_ns = 2_000_000_000
    _set_clock(ctrl, t_ns)
    assert ctrl._timer.is_ready()
    _dispatch(ctrl)
    assert (ctrl._ticks, ctrl.repeated_timer_calls) == (1, 0)
    _dispatch(ctrl)  # the executor's repeat, at the same clock reading
    assert (ctrl._ticks, ctrl.repeated_timer_calls) == (1, 1)
    assert not ctrl._timer.is_ready()
    _set_clock(ctrl, t_ns + period_ns)
    # before the fix rcl's next call was two periods on: the lockstep simulator waited forever
    assert ctrl._timer.is_ready(), ctrl._timer.time_until_next_call()
    _dispatch(ctrl)
    assert (ctrl._ticks, ctrl.repeated_timer_calls) == (2, 1)


def test_activating_on_sim_time_ticks_once_at_the_clocks_reading(ros):
    """A lockstep simulator waits for the command of its current period before it moves
    /clock on; the timer's first call is a period later. So activation ticks once, at the
    clock's reading: no sample yet, IDLE, zero current, stamped with that reading."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from ros_helpers import make_controller

    from wheelarm_msgs.msg import MotorCommand

    ctrl = make_controller(ros, autostart=False)  # on use_sim_time
    sink = ros.add(__import__("rclpy").create_node("command_sink", context=ros.context))
    got: list = []
    sink.create_subscription(MotorCommand, "motor_command", got.append, 10)
    assert ctrl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    ros.wait_for(lambda: ctrl.count_subscribers("motor_command") == 1, 10.0, "the sink")
    t_ns = 3_140_000_000
    _set_clock(ctrl, t_ns)
    assert ctrl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    assert ctrl._ticks == 1 and ctrl._last_tick_ns == t_ns
    ros.wait_for(lambda: len(got) == 1, 5.0, "the activation's command")
    cmd = got[0]
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (3, 140_000_000)
    assert (cmd.mode, cmd.arm_current_a, cmd.wheel_current_a) == (MotorCommand.MODE_IDLE, 0, 0)
    assert not ctrl._timer.is_ready()  # the timer's first call is a period on
