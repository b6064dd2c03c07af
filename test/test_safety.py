"""The safety envelope of the one tick: hostile inputs never give a command off the wire.

Table-driven per input class, then a property test (hypothesis) that feeds the real
tick random samples, extreme finite values, odd stamps and refused inputs, and holds
the invariant: every command is finite, within the limits, and zero unless the mode
is SMC or LQR.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG_DIR
from wheelarm_control import supervisor
from wheelarm_control.controller_config import make_config
from wheelarm_control.conventions import JointMap
from wheelarm_control.errors import ParamError
from wheelarm_control.params import ControllerParams, load_controller_params
from wheelarm_control.supervisor import Mode
from wheelarm_control.tick import (
    Samples,
    initial_tick_state,
    stamp_rule,
    tick,
    tick_config,
)

PERIOD = 10_000_000


def samples_at(t_ns: int, q1=1.2, dq1=0.0, joints=(0.1, 0.1, -2.0, -2.0)) -> Samples:
    """Fresh samples of all three sensors at t_ns (a near four-wheeled pose)."""
    return Samples(
        q1_rad=q1,
        imu_rx_ns=t_ns,
        dq1_rad_s=dq1,
        gyro_rx_ns=t_ns,
        joint_pos_rad=list(joints),
        joint_stamp_ns=t_ns,
        joint_rx_ns=t_ns,
    )


def run_ticks(tc, sample_list):
    state = initial_tick_state()
    outs = []
    for k, sm in enumerate(sample_list):
        out = tick(tc, sm, state, k * PERIOD)
        state = out.state
        outs.append(out)
    return outs


@pytest.fixture(scope="module")
def tc(cfg):
    return tick_config(cfg)


def assert_safe(out, cfg) -> None:
    u1, u2 = out.u_a
    assert math.isfinite(u1) and math.isfinite(u2), out
    assert abs(u1) <= cfg.ctrl.i_max_arm_a and abs(u2) <= cfg.ctrl.i_max_wheel_a, out
    if out.mode not in (Mode.SMC, Mode.LQR):
        assert out.u_a == (0.0, 0.0), out


# ------------------------------------------------------------------ table-driven


@pytest.mark.parametrize(
    ("name", "bad", "reason"),
    [
        ("absurd gyro rate", {"dq1": 1e6}, "gyro/data"),
        ("gyro rate beyond a MEMS range", {"dq1": 40.0}, "gyro/data"),
        ("arm of many turns", {"joints": (0.1, 0.1, -60.0, -60.0)}, "arm_left"),
        ("wheel beyond 1e5 turns", {"joints": (1e7, 1e7, -2.0, -2.0)}, "wheel_left"),
        ("huge but finite wheel", {"joints": (1e300, 1e300, -2.0, -2.0)}, "wheel_left"),
    ],
)
def test_implausible_input_is_a_sensor_fault(tc, cfg, name, bad, reason):
    ok = [samples_at(k * PERIOD) for k in range(3)]
    outs = run_ticks(tc, [*ok, samples_at(3 * PERIOD, **bad)])
    assert outs[2].mode == Mode.SMC and outs[2].u_a != (0.0, 0.0)
    last = outs[-1]
    assert last.mode == Mode.FAULT and last.u_a == (0.0, 0.0), name
    assert reason in last.fault_reason
    assert_safe(last, cfg)


@pytest.mark.parametrize(
    ("key", "bound", "bad", "reason"),
    [
        # each value is inside the default bound and beyond the one set here
        ("gyro_rate_limit_deg_s", 100.0, {"dq1": 2.0}, "gyro/data"),
        ("arm_angle_limit_deg", 180.0, {"joints": (0.1, 0.1, -3.2, -3.2)}, "arm_left"),
        ("wheel_angle_limit_turns", 10.0, {"joints": (70.0, 70.0, -2.0, -2.0)}, "wheel_left"),
    ],
)
def test_plausibility_bounds_are_the_parameters(cfg, key, bound, bad, reason):
    stream = [samples_at(k * PERIOD, **bad) for k in range(3)]
    assert [o.mode for o in run_ticks(tick_config(cfg), stream)] == [Mode.SMC] * 3
    tight = make_config(cfg.robot, cfg.ctrl.replace(**{key: bound}))
    first = run_ticks(tick_config(tight), stream)[0]
    assert first.mode == Mode.FAULT and first.u_a == (0.0, 0.0)
    assert reason in first.fault_reason


def test_joint_rate_bound_and_stamp_tolerance_are_the_parameters(cfg):
    # a 0.5 rad arm step in 10 ms: 50 rad/s, under 7200 deg/s, over 1000 deg/s
    step = [samples_at(0), samples_at(PERIOD, joints=(0.1, 0.1, -1.5, -1.5))]
    assert run_ticks(tick_config(cfg), step)[-1].mode == Mode.SMC
    tight = cfg.ctrl.replace(joint_rate_limit_deg_s=1000.0, stamp_future_tol_s=0.5)
    tc_tight = tick_config(make_config(cfg.robot, tight))
    last = run_ticks(tc_tight, step)[-1]
    assert last.mode == Mode.FAULT and "estimated" in last.fault_reason
    assert tick_config(cfg).limits.stamp_future_s == 0.1
    assert tc_tight.limits.stamp_future_s == 0.5


def test_plausibility_bounds_have_ranges():
    with pytest.raises(ParamError, match=r"arm_angle_limit_deg = 90\.0: must be >= 180"):
        ControllerParams.defaults().replace(arm_angle_limit_deg=90.0)
    with pytest.raises(ParamError, match=r"gyro_rate_limit_deg_s = 1e\+300"):
        ControllerParams.defaults().replace(gyro_rate_limit_deg_s=1e300)


def test_joint_rate_from_a_jump_is_a_fault(tc):
    # each sample plausible, but a 2 rad jump in 10 ms is 200 rad/s of arm rate
    outs = run_ticks(tc, [samples_at(0), samples_at(PERIOD, joints=(0.1, 0.1, 3.0, 3.0))])
    assert outs[-1].mode == Mode.FAULT and "estimated" in outs[-1].fault_reason


def test_overflow_in_the_control_law_is_a_fault_never_nan(cfg):
    """Finite states that overflow inside the law (the NaN-in-SMC finding)."""
    for x in [
        (0.5, 0.0, -2.0, 1e155, 0.0, 1e155),
        (0.5, 0.0, -2.0, 1e200, 1e200, -1e200),
        (0.5, 1e308, -2.0, 0.0, 1e308, 0.0),
    ]:
        out = supervisor.step(cfg, supervisor.initial_state(), x, 0.0)
        assert all(math.isfinite(v) for v in out.u_a), (x, out)
        if out.state.mode == Mode.FAULT:
            assert out.u_a == (0.0, 0.0) and out.state.fault_reason


def test_batched_overflow_is_a_fault_too(cfg):
    x = np.array([[0.5, 0.0, -2.0, 1e155, 0.0, 1e155], [1.2, 0.0, -2.0, 0.0, 0.0, 0.0]])
    with np.errstate(all="ignore"):
        out = supervisor.step_batch(cfg, supervisor.initial_batch_state(2), x, 0.0)
    assert np.all(np.isfinite(out.u))
    assert out.state.mode[1] == Mode.SMC


def test_the_guard_refuses_what_the_mode_machine_should_never_give(cfg, tc, monkeypatch):
    """Even a broken law cannot put a NaN or an over-limit current on the wire."""
    import wheelarm_control.tick as tick_mod

    for bad_u in [(math.nan, 0.0), (0.0, 1e9), (math.inf, -math.inf)]:

        def broken(*args, _u=bad_u, **kw):
            out = supervisor.step(*args, **kw)
            return out._replace(u_a=_u)

        monkeypatch.setattr(tick_mod, "step", broken)
        outs = run_ticks(tc, [samples_at(0)])
        assert outs[0].mode == Mode.FAULT and "output guard" in outs[0].fault_reason
        assert outs[0].u_a == (0.0, 0.0)


@pytest.mark.parametrize(
    ("stamp", "last", "rx", "why"),
    [
        (10 * 10**9, None, 1 * 10**9, "future"),
        (5 * 10**8, 6 * 10**8, 7 * 10**8, "behind"),
        (6 * 10**8, 6 * 10**8, 7 * 10**8, "behind"),  # a stamp that stays constant
    ],
)
def test_stamp_rules(stamp, last, rx, why):
    assert why in stamp_rule(stamp, last, rx, 100_000_000)


def test_stamp_rule_accepts_a_normal_stream():
    assert stamp_rule(1_010_000_000, 1_000_000_000, 1_012_000_000, 100_000_000) == ""
    # a lockstep sample one period ahead of the controller's clock is fine
    assert stamp_rule(1_010_000_000, 1_000_000_000, 1_000_000_000, 100_000_000) == ""


def test_rejected_joint_samples_go_stale_with_the_reason(tc):
    """A future-stamped stream cannot freeze the velocity estimate silently."""
    sm = samples_at(0)
    state = initial_tick_state()
    out = tick(tc, sm, state, 0)
    assert out.mode == Mode.SMC
    state = out.state
    t = 0
    while out.mode != Mode.FAULT and t < 20 * PERIOD:
        t += PERIOD
        sm.imu_rx_ns = sm.gyro_rx_ns = t
        assert not sm.accept_stamp("joint_states", t + 10**12, t, 100_000_000)
        out = tick(tc, sm, state, t)
        state = out.state
    assert out.mode == Mode.FAULT
    assert "joint_states stale" in out.fault_reason and "in the future" in out.fault_reason
    assert t <= tc.timeout_ns + PERIOD
    assert sm.rejected["joint_states"] >= 1


def test_extra_joints_and_missing_joints():
    jm = JointMap(("wheel_left", "wheel_right", "arm_left", "arm_right"))
    msg = SimpleNamespace(
        name=["wheel_left", "wheel_right", "arm_left", "arm_right"],
        position=[1.0, 2.0, 3.0, 4.0],
        velocity=[],
        effort=[],
    )
    out = [0.0] * 4
    assert jm.decode(msg, out) == "" and out == [1.0, 2.0, 3.0, 4.0]
    msg.position = [1.0, 2.0, 3.0]
    assert "lengths" in jm.decode(msg, out)


# ------------------------------------------------------------------ property-based

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
value = st.one_of(finite, any_float, st.sampled_from([0.0, 1e-300, 1e300, -1e300, 1e155]))


@st.composite
def sample_streams(draw):
    n = draw(st.integers(min_value=1, max_value=12))
    stream = []
    for k in range(n):
        t = k * PERIOD
        stale = draw(st.booleans())
        refused = draw(st.sampled_from(["", "", "", "imu/data: not a unit quaternion"]))
        sm = Samples(
            q1_rad=draw(value),
            imu_rx_ns=None if stale and k == 0 else t - draw(st.integers(0, 10 * PERIOD)),
            dq1_rad_s=draw(value),
            gyro_rx_ns=t,
            joint_pos_rad=[draw(value) for _ in range(4)],
            joint_stamp_ns=t + draw(st.integers(-10 * PERIOD, 10 * PERIOD)),
            joint_rx_ns=t,
            input_fault=refused,
        )
        stream.append(sm)
    return stream


@pytest.fixture(scope="module")
def configs(robot):
    ctrl = ControllerParams.defaults()
    return [
        make_config(robot, ctrl),
        make_config(robot, ctrl, law="baseline"),
        make_config(robot, ctrl.replace(switch_enabled=False, c=0.0)),
        # the robust law as shipped: its observer state is carried tick to tick, and its
        # dq2 comes from the gyro (config/controller_robust.yaml)
        make_config(robot, load_controller_params(CONFIG_DIR / "controller_robust.yaml")),
        # the super-twisting law as tuned: its integral v is carried tick to tick
        make_config(robot, load_controller_params(CONFIG_DIR / "controller_sta.yaml")),
        # the robust law with its arm swung into -130..-110 deg first (a wrapper)
        make_config(robot, load_controller_params(CONFIG_DIR / "controller_robust_af.yaml")),
    ]


def test_the_property_covers_every_law(configs):
    from wheelarm_control.arm_first import ArmFirst
    from wheelarm_control.laws import LAWS

    assert {c.law.name for c in configs} == set(LAWS)
    assert any(isinstance(c.law, ArmFirst) for c in configs)


@settings(max_examples=400, deadline=None)
@given(streams=sample_streams(), which=st.integers(0, 4))
def test_every_command_is_finite_bounded_and_zero_outside_smc_lqr(configs, streams, which):
    cfg = configs[which]
    tc = tick_config(cfg)
    state = initial_tick_state()
    for k, sm in enumerate(streams):
        out = tick(tc, sm, state, k * PERIOD)
        assert_safe(out, cfg)
        state = out.state
        if sm.input_fault:
            assert out.mode == Mode.FAULT
