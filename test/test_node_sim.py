"""The simulator node against a scripted controller: lockstep protocol, conventions, timeouts.

A plain test node plays the controller: it listens to the sensors and /clock and
sends motor_command messages stamped as it chooses.
"""

from __future__ import annotations

import math
import time

import pytest
from ros_helpers import PERIOD_NS, FakeController

from wheelarm_control.conventions import stamp_ns


def make_sim(ros, **params):
    """A simulator node in lockstep unless ``clock_mode`` is given (the default is realtime)."""
    from rclpy.parameter import Parameter

    from wheelarm_sim.node import SimulatorNode

    params = {"clock_mode": "lockstep", **params}
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(SimulatorNode(context=ros.context, parameter_overrides=overrides))


@pytest.fixture
def lockstep(ros):
    ctrl = FakeController(ros)
    sim = make_sim(ros, command_timeout_s=30.0)
    assert ros.spin_until(lambda: sim._cmd_sub.get_publisher_count() > 0)
    return sim, ctrl


def test_a_held_plant_runs_on_by_itself_until_a_controller_can_command(ros):
    """Nothing publishes motor_command: the held plant's clock advances one period per
    wall period (the arm lift, the sensors and /clock run before a controller is up)."""
    from rosgraph_msgs.msg import Clock

    probe = ros.add(__import__("rclpy").create_node("clock_probe", context=ros.context))
    clock: list = []
    probe.create_subscription(Clock, "/clock", clock.append, 100)
    sim = make_sim(ros, command_timeout_s=30.0)
    assert ros.spin_until(lambda: len({stamp_ns(m.clock) for m in clock}) >= 3, timeout_s=10.0)
    assert sim._cmd_sub.get_publisher_count() == 0 and not sim.live


def test_held_until_a_live_command_then_one_period_per_command(ros, lockstep):
    sim, ctrl = lockstep
    # a controller that can command paces the held plant: no command, no period (a hold
    # that ran on beside its commands let the machine's load pick the release period);
    # its /clock is sent again meanwhile, for a controller that has none yet
    ctrl.wait_clock(0)
    t = ctrl.now_ns()
    periods = sim.periods
    ros.spin_until(lambda: False, timeout_s=0.3)
    assert sim.periods == periods and ctrl.now_ns() == t and not sim.live
    # an IDLE command advances the clock one period, the plant stays held
    ctrl.send(t, 1.0, 1.0, mode=0)
    ctrl.wait_clock(t + PERIOD_NS)
    assert sim.periods == periods + 1 and not sim.live and sim.x == sim.cfg.x0
    # the first SMC command releases the plant; exactly one period per command
    t = ctrl.release(sim, 0.5, 2.0)
    assert sim.live and sim.x != sim.cfg.x0
    periods = sim.periods
    ros.spin_until(lambda: False, timeout_s=0.3)  # no command: no advance once live
    assert sim.periods == periods and ctrl.now_ns() == t
    late = sim.late_commands
    ctrl.send(t - PERIOD_NS, 0.5, 2.0)  # a stale stamp is ignored and counted
    ctrl.send(t, 0.5, 2.0)
    ctrl.wait_clock(t + PERIOD_NS)
    assert sim.late_commands == late + 1 and sim.periods == periods + 1
    assert sim.plant_time_s == pytest.approx(0.02)


def test_a_silent_publisher_holds_the_plant_a_timeout_per_period_and_is_named(ros, capfd):
    """A motor_command publisher that sends nothing the loop can take (a second node, a
    controller left inactive): the held plant's clock moves on one period per
    command_timeout_s, with a WARN that says so, never silently."""
    ctrl = FakeController(ros)
    sim = make_sim(ros, command_timeout_s=0.2)
    assert ros.spin_until(lambda: sim._cmd_sub.get_publisher_count() > 0)
    ctrl.send(-PERIOD_NS, 0.0, 0.0, mode=0)  # a stamp no period has: not taken
    periods, t0 = sim.periods, time.monotonic()
    assert ros.spin_until(lambda: sim.periods >= periods + 2, timeout_s=10.0)
    assert time.monotonic() - t0 >= 0.2 and not sim.live
    assert ros.spin_until(lambda: sim.late_commands == 1, timeout_s=5.0)
    err = capfd.readouterr().err
    assert "plant held: no command for t =" in err and "the clock moves on one period" in err


def test_sensors_follow_the_controller_conventions(ros, lockstep):
    sim, ctrl = lockstep
    # drive the plant for 20 periods with a current that lifts the body off the floor
    # (q1 from 90 to about 76 deg; 1 A, -2 A would press it into the floor, where it stays)
    t = ctrl.release(sim, 3.0, 8.0)
    for _ in range(20):
        ctrl.send(t, 3.0, 8.0)
        ctrl.wait_clock(t + PERIOD_NS)
        t += PERIOD_NS
    ros.spin_until(
        lambda: all(
            any(stamp_ns(m.header.stamp) == t for m in lst)
            for lst in (ctrl.imu, ctrl.gyro, ctrl.joints, ctrl.true)
        )
    )
    q1, q2, q3, dq1, _dq2, _dq3 = sim.x
    imu = next(m for m in ctrl.imu if stamp_ns(m.header.stamp) == t)
    o = imu.orientation
    assert (o.x, o.z) == (0.0, 0.0) and o.x**2 + o.y**2 + o.z**2 + o.w**2 == pytest.approx(1)
    assert math.atan2(2 * (o.x * o.z + o.w * o.y), 1 - 2 * (o.x**2 + o.y**2)) == pytest.approx(q1)
    assert imu.header.frame_id == "base_link"
    gyro = next(m for m in ctrl.gyro if stamp_ns(m.header.stamp) == t)
    assert gyro.angular_velocity.y == pytest.approx(dq1) and gyro.orientation_covariance[0] == -1
    js = next(m for m in ctrl.joints if stamp_ns(m.header.stamp) == t)
    assert list(js.name) == ["wheel_left", "wheel_right", "arm_left", "arm_right"]
    assert list(js.position) == pytest.approx([q2 - q1, q2 - q1, q3, q3])
    true = next(m for m in ctrl.true if stamp_ns(m.header.stamp) == t)
    assert list(true.position) == pytest.approx([q1, q2, q3])
    assert abs(q1 - math.pi / 2) > 1e-4  # the plant did move


def test_command_timeout_zero_advances_and_counts(ros):
    ctrl = FakeController(ros)
    sim = make_sim(ros, command_timeout_s=0.1, command_timeout_action="zero")
    t = ctrl.release(sim)  # then go silent
    ctrl.wait_clock(t + 2 * PERIOD_NS, timeout_s=10.0)
    assert sim.command_timeouts >= 2
    assert sim.live


def test_command_timeout_wait_resends_and_does_not_advance(ros):
    ctrl = FakeController(ros)
    sim = make_sim(ros, command_timeout_s=0.1, command_timeout_action="wait")
    t = ctrl.release(sim)
    n_clock = len(ctrl.clock)
    assert ros.spin_until(lambda: sim.command_timeouts >= 2, timeout_s=10.0)
    ros.spin_until(lambda: len(ctrl.clock) > n_clock + 1, timeout_s=2.0)
    assert ctrl.now_ns() == t  # re-sent, not advanced
    assert len(ctrl.clock) > n_clock
    ctrl.send(t, 0.0, 0.0)  # a late command still continues the run
    ctrl.wait_clock(t + PERIOD_NS)


def test_latency_and_drops(ros):
    ctrl = FakeController(ros)
    sim = make_sim(ros, joint_latency_s=0.02, drop_probability=0.5, seed=3, command_timeout_s=30.0)
    t = ctrl.release(sim)
    n_imu = len(ctrl.imu)
    for _ in range(20):  # 20 periods, each advanced by its command
        ctrl.send(t)
        ctrl.wait_clock(t + PERIOD_NS)
        t += PERIOD_NS
    ros.spin_until(lambda: False, timeout_s=0.1)  # quiescent: all published is received
    stamps = [stamp_ns(m.header.stamp) for m in ctrl.joints]
    assert max(stamps) <= t - 2 * PERIOD_NS  # delivered 20 ms after sampling
    assert 0 < len(ctrl.imu) - n_imu < 20  # about half were dropped


def test_duration_ends_the_run_with_a_summary(ros):
    ctrl = FakeController(ros)
    summaries: list = []
    from rclpy.parameter import Parameter

    from wheelarm_sim.node import SimulatorNode

    sim = ros.add(
        SimulatorNode(
            context=ros.context,
            on_done=summaries.append,
            parameter_overrides=[
                Parameter("clock_mode", value="lockstep"),
                Parameter("duration_s", value=0.05),
            ],
        )
    )
    ctrl.wait_clock(PERIOD_NS)
    while not sim.done:
        t = ctrl.now_ns()
        ctrl.send(t)
        assert ros.spin_until(lambda t=t: ctrl.now_ns() > t or sim.done)
    assert summaries and summaries[0]["plant_time_s"] == pytest.approx(0.05)
    assert summaries[0]["upright"] is False


def test_realtime_mode_advances_with_the_wall_clock(ros):
    ctrl = FakeController(ros)
    sim = make_sim(ros, clock_mode="realtime")
    assert ros.spin_until(lambda: len(ctrl.joints) >= 5, timeout_s=10.0)
    ctrl.send(0, 0.0, 0.0, mode=1)  # stamps are not matched in real time
    assert ros.spin_until(lambda: sim.live, timeout_s=5.0)
    t0 = sim.plant_time_s
    assert ros.spin_until(lambda: sim.plant_time_s > t0 + 0.05, timeout_s=10.0)
    # /clock: the plant's time, from the wall time at start, one message per 10 ms period
    assert ros.spin_until(lambda: len(ctrl.clock) >= 5, timeout_s=5.0)
    ticks = [stamp_ns(c.clock) for c in ctrl.clock]
    assert all(t % 10_000_000 == ticks[0] % 10_000_000 for t in ticks)
    assert all(b - a == 10_000_000 for a, b in zip(ticks[-4:], ticks[-3:], strict=False))
    assert abs(ticks[-1] * 1e-9 - time.time()) < 5.0  # wall-time epoch (5 s: a busy machine)
    # sensors stamped at their sample times on that clock: none after the newest /clock
    assert stamp_ns(ctrl.joints[-1].header.stamp) <= sim._run.now_ns


def test_realtime_without_publish_clock_sends_no_clock(ros):
    ctrl = FakeController(ros)
    make_sim(ros, clock_mode="realtime", publish_clock=False)
    assert ros.spin_until(lambda: len(ctrl.joints) >= 20, timeout_s=10.0)
    assert not ctrl.clock


def test_realtime_behind_the_wall_clock_is_logged_counted_and_capped(ros, monkeypatch):
    import wheelarm_sim.node as sim_node

    ctrl = FakeController(ros)
    sim = make_sim(ros, clock_mode="realtime")
    assert ros.spin_until(lambda: len(ctrl.joints) >= 5, timeout_s=10.0)
    ctrl.send(0, 0.0, 0.0, mode=1)
    assert ros.spin_until(lambda: sim.live, timeout_s=5.0)
    sim._rt_timer.cancel()  # this test drives the realtime steps itself, on a frozen clock
    now = time.monotonic()
    monkeypatch.setattr(sim_node.time, "monotonic", lambda: now)
    sim._on_realtime()  # caught up to now (late or not, as the machine was)
    late, overruns, j = sim.realtime_late, sim.realtime_overruns, sim._run.j

    def pause(seconds: float) -> tuple[int, int, int]:
        """The process stopped for `seconds`: one realtime step after it."""
        sim._wall0 -= seconds
        before = sim._run.j
        sim._on_realtime()
        return sim.realtime_late - late, sim.realtime_overruns - overruns, sim._run.j - before

    assert pause(0.0) == (0, 0, 0)
    # 5 ms (under one 10 ms controller period): caught up at 1 kHz, not late
    assert pause(0.005) == (0, 0, 5)
    # 60 ms (3 x REALTIME_LATE_S): late; one period caught up, the rest dropped (the
    # world slows down instead of running the plant open-loop in a burst)
    assert pause(3 * sim_node.REALTIME_LATE_S) == (1, 1, 10)
    # 1 s: the same
    assert pause(1.0) == (2, 2, 10)
    sim._finish()
    assert sim.summary["realtime_late"] == late + 2
    assert sim.summary["realtime_overruns"] == overruns + 2
    assert sim._run.j > j


@pytest.mark.parametrize(
    "bad",
    [
        {"clock_mode": "fast"},
        {"imu_rate_hz": 300.0},  # does not divide 1000 Hz
        {"drop_probability": 1.0},
        {"command_timeout_action": "retry"},
        {"plant_scale.m1": -1.0},
    ],
)
def test_invalid_parameters_are_rejected(ros, bad):
    from wheelarm_control.errors import ParamError

    with pytest.raises(ParamError, match=next(iter(bad)).split(".")[-1]):
        make_sim(ros, **bad)
