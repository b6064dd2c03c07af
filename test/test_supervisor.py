"""Tests of wheelarm_control.supervisor: SMC -> LQR switch, saturation, faults."""

import math
import re

import numpy as np
import pytest

from conftest import random_states
from wheelarm_control import smc, supervisor
from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError, ShapeError
from wheelarm_control.supervisor import (
    Mode,
    SupervisorState,
    fault,
    initial_state,
    step,
)

START = (math.pi / 2, 0.0, math.radians(-120.0), 0.0, 0.0, 0.0)
NEAR = (0.05, 1.3, 0.02, 0.01, 0.03, -0.02)  # inside every switch threshold


def test_mode_values_match_messages():
    # the message definitions, not a copy of their numbers (the generated classes import
    # no rclpy); the controller publishes int(Mode) in both messages
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    assert [Mode.IDLE, Mode.SMC, Mode.LQR, Mode.FAULT] == [0, 1, 2, 3]
    for msg in (MotorCommand, ControllerState):
        consts = {k[len("MODE_") :]: v for k, v in vars(msg).items() if k.startswith("MODE_")}
        assert consts == {m.name: m.value for m in Mode}, msg.__name__


def test_initial_state():
    st = initial_state()
    assert st.mode == Mode.SMC
    assert math.isnan(st.switch_time_s)
    assert st.fault_reason == ""


def test_smc_step_is_eq11(robot, ctrl, cfg):
    out = step(cfg, initial_state(), START, 0.0)
    cmd = smc.smc_control(robot, ctrl, np.array(START))
    np.testing.assert_allclose(out.u_a, cmd.u, rtol=1e-12)
    assert out.state.mode == Mode.SMC
    assert not out.saturated  # the limits of controller.yaml hold the nominal start
    np.testing.assert_allclose([out.s1, out.s2], cmd.terms.s, rtol=1e-12)
    assert out.det_B == pytest.approx(float(cmd.terms.det_B), rel=1e-12)
    assert math.isfinite(out.theta_g) and out.dtheta_g == 0.0


def test_switch_to_lqr_is_latched_and_holds_q2(ctrl, cfg):
    out = step(cfg, initial_state(), NEAR, 4.9)
    st = out.state
    assert st.mode == Mode.LQR
    assert st.switch_time_s == 4.9
    assert st.q2_ref_rad == NEAR[1]
    xr = np.array([0.0, NEAR[1], 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(out.u_a, -cfg.K_lq @ (np.array(NEAR) - xr), rtol=1e-12)
    assert math.isnan(out.det_B)
    # far from the target again: still LQR, same reference
    far = (0.5, 2.0, -0.5, 0.3, 1.0, 0.0)
    out2 = step(cfg, st, far, 5.0)
    assert out2.state.mode == Mode.LQR
    assert out2.state.switch_time_s == 4.9
    expected = -cfg.K_lq @ (np.array(far) - xr)
    limits = np.array([ctrl.i_max_arm_a, ctrl.i_max_wheel_a])
    np.testing.assert_allclose(out2.u_a, np.clip(expected, -limits, limits), rtol=1e-12)


@pytest.mark.parametrize("index", [0, 2, 4])
def test_no_switch_if_one_threshold_is_exceeded(index, cfg):
    x = list(NEAR)
    x[index] = math.radians(11.0)  # 11 deg or deg/s > 10
    if index == 0:  # theta_g = q1 + alpha(q3); q3 small so theta_g ~ q1
        x[2] = 0.0
    assert step(cfg, initial_state(), x, 1.0).state.mode == Mode.SMC


def test_switch_can_be_disabled(robot, ctrl):
    cfg = make_config(robot, ctrl.replace(switch_enabled=False))
    out = step(cfg, initial_state(), NEAR, 1.0)
    assert out.state.mode == Mode.SMC
    assert math.isfinite(out.det_B)


def test_saturation_clips_and_flags(robot, ctrl):
    cfg = make_config(robot, ctrl.replace(i_max_arm_a=1.0, i_max_wheel_a=2.0))
    out = step(cfg, initial_state(), START, 0.0)
    assert out.saturated
    assert out.u_a == (1.0, 2.0)  # the unclipped command is (2.58, 8.57) A
    out = step(cfg, initial_state(), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0)
    assert not out.saturated


@pytest.mark.parametrize(
    ("x", "match"),
    [
        ((math.nan, 0.0, 0.0, 0.0, 0.0, 0.0), r"non-finite state estimate: x\[0\]"),
        ((0.0, 0.0, 0.0, 0.0, math.inf, 0.0), r"x\[4\] = inf"),
        ((math.radians(101.0), 0.0, 0.0, 0.0, 0.0, 0.0), r"\|q1\| = 101\.0 deg exceeds"),
        ((math.radians(-120.0), 0.0, 0.0, 0.0, 0.0, 0.0), "q1_limit"),
    ],
)
def test_faults_give_zero_current_and_a_reason_latched(x, match, cfg):
    out = step(cfg, initial_state(), x, 0.0)
    assert out.state.mode == Mode.FAULT
    assert out.u_a == (0.0, 0.0)

    assert re.search(match, out.state.fault_reason)
    # latched: a good state afterwards still gives zero current and keeps the reason
    again = step(cfg, out.state, START, 0.01)
    assert again.state.mode == Mode.FAULT
    assert again.u_a == (0.0, 0.0)
    assert again.state.fault_reason == out.state.fault_reason
    # a new activation starts over
    assert step(cfg, initial_state(), START, 0.02).state.mode == Mode.SMC


def test_singular_B_faults(robot, ctrl):
    cfg = make_config(robot, ctrl, det_B_min_rel=10.0)  # every det B counts as near singular
    out = step(cfg, initial_state(), START, 0.0)
    assert out.state.mode == Mode.FAULT
    assert out.u_a == (0.0, 0.0)
    assert "singular" in out.state.fault_reason


def test_external_fault_keeps_first_reason(cfg):
    st = fault(initial_state(), "imu/data stale")
    assert st.mode == Mode.FAULT
    assert fault(st, "gyro/data stale").fault_reason == "imu/data stale"
    assert step(cfg, st, START, 0.0).u_a == (0.0, 0.0)


def test_idle_gives_zero_current(cfg):
    out = step(cfg, SupervisorState(Mode.IDLE), START, 0.0)
    assert out.u_a == (0.0, 0.0)
    assert out.state.mode == Mode.IDLE


def test_make_config_checks_proposition1_and_gain(robot, ctrl, cfg):
    with pytest.raises(ParamError, match="lambda2"):
        make_config(robot.scaled({"J1": 20.0}), ctrl)
    assert cfg.K_lq.shape == (2, 6)
    assert not cfg.K_lq.flags.writeable
    assert cfg.proposition1_margin > 0


def test_step_shape_error(cfg):
    with pytest.raises(ShapeError, match="x: expected 6 values, got 5"):
        step(cfg, initial_state(), (0.0,) * 5, 0.0)


# ------------------------------------------------------------------ scalar and batched


def test_batch_step_matches_supervisor_step(cfg) -> None:
    rng = np.random.default_rng(5)
    x = random_states(60, seed=6)
    x[:10] *= 0.02  # near upright: these switch
    x[10, 0] = 1.9  # beyond q1_limit
    x[11, 3] = np.nan
    modes = rng.choice([Mode.SMC, Mode.LQR, Mode.FAULT, Mode.IDLE], size=60, p=[0.6, 0.2, 0.1, 0.1])
    modes[:12] = Mode.SMC
    q2_ref = np.where(modes == Mode.LQR, rng.uniform(-1, 1, 60), np.nan)
    state = supervisor.BatchState(modes.astype(np.int8), q2_ref, np.full(60, np.nan))
    out = supervisor.step_batch(cfg, state, x, 1.25)
    for i in range(60):
        si = supervisor.SupervisorState(Mode(int(modes[i])), q2_ref[i])
        ref = supervisor.step(cfg, si, tuple(x[i]), 1.25)
        assert out.state.mode[i] == ref.state.mode, i
        np.testing.assert_allclose(out.u[i], ref.u_a, rtol=1e-12, atol=1e-12)
        assert out.saturated[i] == ref.saturated
        np.testing.assert_equal(out.state.q2_ref_rad[i], ref.state.q2_ref_rad)
        np.testing.assert_equal(out.state.switch_time_s[i], ref.state.switch_time_s)
    assert np.count_nonzero(out.state.mode[:10] == Mode.LQR) == 10
    assert out.state.mode[10] == Mode.FAULT and out.state.mode[11] == Mode.FAULT


# ------------------------------------------------------------------ the LQR's velocity low-pass


def test_the_lqr_velocity_low_pass_acts_on_dq2_dq3_from_the_estimate_at_the_switch(robot, ctrl):
    tau_s = 0.05
    cfg = make_config(robot, ctrl.replace(lqr_velocity_filter_tau_s=tau_s))
    plain = make_config(robot, ctrl)
    out = step(cfg, initial_state(), NEAR, 4.9)
    # the switch tick commands as the plain design does; the low-pass starts there
    np.testing.assert_allclose(out.u_a, step(plain, initial_state(), NEAR, 4.9).u_a, rtol=1e-15)
    assert out.state.lqr_v == (NEAR[4], NEAR[5])
    nxt = (0.04, 1.31, 0.01, 0.02, 0.5, -0.4)  # a jump of dq2 and dq3 (noise)
    out2 = step(cfg, out.state, nxt, 4.91)
    a = 0.01 / (tau_s + 0.01)
    v = (NEAR[4] + a * (nxt[4] - NEAR[4]), NEAR[5] + a * (nxt[5] - NEAR[5]))
    assert out2.state.lqr_v == pytest.approx(v, rel=1e-12)
    xr = np.array([0.0, NEAR[1], 0.0, 0.0, 0.0, 0.0])
    seen = np.array([*nxt[:4], *v])
    np.testing.assert_allclose(out2.u_a, -cfg.K_lq @ (seen - xr), rtol=1e-12)
    # a sixth of the jump reaches the command, not all of it
    raw = -cfg.K_lq @ (np.array(nxt) - xr)
    assert abs(out2.u_a[1] - out.u_a[1]) < abs(raw[1] - out.u_a[1])
    # off (the default): no filter state, the raw estimate
    off = step(plain, initial_state(), NEAR, 4.9).state
    assert off.lqr_v == () and step(plain, off, nxt, 4.91).state.lqr_v == ()
    np.testing.assert_allclose(step(plain, off, nxt, 4.91).u_a, raw, rtol=1e-12)
    # switched off at run time (a parameter set), then on again: it starts afresh from the
    # estimate of that tick, not from the value it had before
    cleared = step(plain, out2.state, nxt, 4.92).state
    assert cleared.lqr_v == ()
    later = (0.0, 1.3, 0.0, 0.0, -0.2, 0.1)
    assert step(cfg, cleared, later, 4.93).state.lqr_v == pytest.approx((-0.2, 0.1), rel=1e-12)


def test_the_lqr_velocity_low_pass_is_carried_alike_by_the_scalar_and_batched_machines(
    robot, ctrl
) -> None:
    tuned = ctrl.replace(lqr_velocity_filter_tau_s=0.08, lqr_q3_integral_weight=40.0)
    cfg = make_config(robot, tuned)
    g = np.random.default_rng(9)
    n, ticks = 6, 40
    xs = g.normal(0.0, 0.02, (ticks, n, 6))
    xs[:, :, 4:6] += g.normal(0.0, 0.5, (ticks, n, 2))  # noisy velocities
    for j in range(n):  # run j leans 0.6 rad for its first 3 j ticks: the runs switch apart
        xs[: 3 * j, j, 0] += 0.6
    states = [initial_state() for _ in range(n)]
    bstate = supervisor.initial_batch_state(n)
    for k in range(ticks):
        bout = supervisor.step_batch(cfg, bstate, xs[k], 0.01 * k)
        for j in range(n):
            out = step(cfg, states[j], tuple(xs[k, j]), 0.01 * k)
            np.testing.assert_allclose(bout.u[j], out.u_a, rtol=1e-12, atol=1e-12)
            assert bout.state.mode[j] == out.state.mode
            if out.state.lqr_v:
                np.testing.assert_allclose(bout.state.lqr_v[j], out.state.lqr_v, rtol=1e-12)
            states[j] = out.state
        bstate = bout.state
    assert all(s.mode == Mode.LQR for s in states)
    assert len({s.switch_time_s for s in states}) == n  # each from its own switch


def test_continuous_control_is_refused_with_the_lqr_velocity_low_pass(robot, ctrl):
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state as x_start

    filtered = make_config(robot, ctrl.replace(lqr_velocity_filter_tau_s=0.1))
    with pytest.raises(ParamError, match="velocity low-pass runs at the control rate"):
        simulate(filtered, x_start(-2.0), 0.1, rate_hz=None)
