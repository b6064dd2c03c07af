"""What the nodes say: the controller's one line per event, the simulator's verdict.

The controller node (in-process, driven tick by tick by a scripted robot) logs SMC
started, the switch to LQR, upright, FAULT with its reason and how to clear it, and the
return to IDLE, once each (wheelarm_control.run_log). The simulator's summary ends with
the run's verdict (upright, fell, fault) from what its plant did and what the
controller's commands said.
"""

from __future__ import annotations

import math

import pytest
from ros_helpers import PERIOD_NS, ScriptedRobot

from wheelarm_control.run_log import RunLog
from wheelarm_control.supervisor import Mode

FAULT, IDLE, SMC, LQR = 3, 0, 1, 2
UPRIGHT_X = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
LYING_X = (math.pi / 2, 0.0, math.radians(-120.0), 0.0, 0.0, 0.0)


# ---------------------------------------------------------------- the run log, pure


def test_run_log_says_each_event_once():
    log = RunLog("/controller/reset")
    said = []
    said += log.tick(Mode.IDLE, 0.0, LYING_X)
    assert said == []  # waiting for the sensors: nothing yet
    said += log.tick(Mode.SMC, 0.01, LYING_X)
    said += log.tick(Mode.SMC, 0.02, LYING_X)
    said += log.tick(Mode.LQR, 3.31, (0.05, 0.0, 0.05, 0.0, 0.1, 0.0))  # not yet in the band
    said += log.tick(Mode.LQR, 4.48, UPRIGHT_X)
    said += log.tick(Mode.LQR, 4.49, UPRIGHT_X)
    said += log.tick(Mode.FAULT, 5.0, UPRIGHT_X, "imu/data stale: 0.05 s old")
    said += log.tick(Mode.FAULT, 5.01, UPRIGHT_X, "imu/data stale: 0.05 s old")
    levels = [lv for lv, _ in said]
    texts = [t for _, t in said]
    assert levels == ["info", "info", "info", "error"]
    assert texts[0].startswith("SMC started at t = 0.010 s")
    assert texts[1] == "switch SMC -> LQR at t = 3.310 s (3.30 s after SMC started)"
    assert texts[2].startswith("upright at t = 4.480 s (4.47 s after SMC started)")
    assert "imu/data stale" in texts[3] and "/controller/reset" in texts[3]
    assert log.idle(6.0, "deactivated") == (
        "info",
        "back to IDLE at t = 6.000 s: zero current (deactivated)",
    )
    log.reset()  # a new run: said again
    assert log.tick(Mode.SMC, 7.0, LYING_X)[0][1].startswith("SMC started at t = 7.000 s")


# ---------------------------------------------------------------- the controller node


def make_controller(ros):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    overrides = [Parameter("use_sim_time", value=True), Parameter("autostart", value=True)]
    return ros.add(ControllerNode(context=ros.context, parameter_overrides=overrides))


def record_lines(ctrl, monkeypatch) -> list[str]:
    """The run-log lines the node logs (through its own _log_line, which logs them)."""
    lines: list[str] = []
    real = type(ctrl)._log_line

    def spy(self, line):
        lines.append(f"{line[0]}: {line[1]}")
        real(self, line)

    monkeypatch.setattr(type(ctrl), "_log_line", spy)
    return lines


def test_the_controller_node_logs_smc_lqr_upright_fault_idle(ros, monkeypatch, capfd):
    from rclpy.lifecycle import TransitionCallbackReturn

    ctrl = make_controller(ros)
    lines = record_lines(ctrl, monkeypatch)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    t = PERIOD_NS
    for _ in range(3):
        st = robot.tick(t)
        t += PERIOD_NS
    assert st.mode == SMC
    # the robot is lifted by hand to upright and held still (20 deg per tick: the
    # estimated rates stay plausible): the switch conditions hold, the LQR takes over
    for k in range(1, 10):
        f = max(0.0, 1.0 - k / 6)
        st = robot.tick(t, q1=f * math.pi / 2, q3=f * math.radians(-120.0))
        t += PERIOD_NS
    assert st.mode == LQR
    st = robot.tick(t, q1=math.radians(101.0), q3=0.0)  # beyond q1_limit
    t += PERIOD_NS
    assert st.mode == FAULT
    robot.tick(t, q1=math.radians(101.0), q3=0.0)
    assert ctrl.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    kinds = [line.split(" at t = ")[0] for line in lines]
    assert kinds == [
        "info: SMC started",
        "info: switch SMC -> LQR",
        "info: upright",
        "error: FAULT",
        "info: back to IDLE",
    ], lines
    assert "q1_limit" in lines[3] and "/controller/reset" in lines[3]
    err = capfd.readouterr().err  # and they reached the log (rcutils prints to stderr)
    assert "SMC started at t = " in err and "call /controller/reset" in err
    assert "back to IDLE at t = " in err


# ---------------------------------------------------------------- the simulator


def sim_run(**values):
    from wheelarm_sim.sim_params import SimulatorParams
    from wheelarm_sim.sim_run import SimConfig, SimRun

    mapping = {**SimulatorParams.defaults().to_mapping(), "clock_mode": "lockstep", **values}
    cfg = SimConfig.from_params(SimulatorParams.from_mapping(mapping))
    noop = lambda *a: None  # noqa: E731
    run = SimRun(cfg, 0, on_imu=noop, on_gyro=noop, on_joints=noop, on_true=noop)
    run.start()
    run.release()
    return run


def test_the_simulator_summary_says_fell_for_a_body_back_on_the_floor():
    run = sim_run(initial_q1_deg=60.0, initial_q3_deg=0.0, duration_s=1.0)
    assert run.advance_to(10_000)  # zero current: it falls
    s = run.summary(1.0)
    assert s["q1_deg"] == pytest.approx(90.0, abs=1e-9)  # on the floor, not through it
    assert s["upright"] is False and s["verdict"]["outcome"] == "fell"
    assert 0.0 < s["fell_s"] < 1.0 and s["verdict"]["line"].startswith("verdict: fell at 0.")


def test_the_simulator_summary_says_upright_with_the_one_band():
    run = sim_run(initial_q1_deg=0.0, initial_q3_deg=0.0, duration_s=0.5)
    assert run.advance_to(10_000)
    s = run.summary(1.0)
    assert s["upright"] is True and s["upright_since_s"] == pytest.approx(0.0, abs=0.011)
    assert s["verdict"]["line"].startswith("verdict: upright at 0.0")


def test_the_simulator_node_summary_names_a_controller_fault(ros, capfd):
    from rclpy.parameter import Parameter
    from ros_helpers import FakeController

    from wheelarm_sim.node import SimulatorNode

    fake = FakeController(ros)
    summaries: list = []
    sim = ros.add(
        SimulatorNode(
            context=ros.context,
            on_done=summaries.append,
            parameter_overrides=[
                Parameter("clock_mode", value="lockstep"),
                Parameter("duration_s", value=0.2),
                Parameter("command_timeout_s", value=30.0),
            ],
        )
    )
    assert ros.spin_until(lambda: sim._cmd_sub.get_publisher_count() > 0)
    fake.release(sim)
    while not sim.done:
        t = fake.now_ns()
        fault = sim.plant_time_s >= 0.1
        fake.send(t, mode=FAULT if fault else SMC)
        assert ros.spin_until(lambda t=t: fake.now_ns() > t or sim.done)
    v = summaries[0]["verdict"]
    assert v["outcome"] == "fault" and v["t_s"] == pytest.approx(0.1, abs=0.011)
    assert summaries[0]["upright"] is False and v["exit_code"] == 4
    err = capfd.readouterr().err
    assert "the controller reported FAULT at t = " in err and "verdict: fault at 0.1" in err
