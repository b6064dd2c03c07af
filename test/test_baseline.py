"""Tests of wheelarm_control.baseline: the velocity-blind two-level controller."""

import math

import numpy as np
import pytest

from wheelarm_control import baseline, model
from wheelarm_control.errors import ShapeError
from wheelarm_control.supervisor import (
    Mode,
    SupervisorState,
    initial_batch_state,
    initial_state,
    step,
    step_batch,
)
from wheelarm_sim import plant
from wheelarm_sim.closed_loop import closed_loop

RNG = np.random.default_rng(6)
STATES = np.column_stack(
    [
        RNG.uniform(-0.8, 1.4, 20),
        RNG.uniform(-3, 3, 20),
        RNG.uniform(-2.0, 0.2, 20),
        RNG.uniform(-1, 1, (20, 3)),
    ]
)


def test_surface_has_no_wheel_velocity(cfg):
    x = STATES.copy()
    t0 = baseline.baseline_terms(cfg, x)
    x[:, 4] += 5.0  # dq2 changes nothing in s'
    t1 = baseline.baseline_terms(cfg, x)
    np.testing.assert_allclose(t0.s, t1.s, atol=1e-12)
    ctrl = cfg.ctrl
    np.testing.assert_allclose(
        t0.s[:, 0], ctrl.lambda1 * t0.theta_g + ctrl.lambda2 * t0.dtheta_g, atol=1e-12
    )


def test_ds_dt_is_A_plus_B_u_along_the_dynamics(robot, cfg):
    # oracle: finite difference of s' along one short step of the model
    u = RNG.uniform(-2, 2, (20, 2))
    terms = baseline.baseline_terms(cfg, STATES)
    q, dq = STATES[:, :3], STATES[:, 3:]
    ddq = model.forward_dynamics(robot, q, dq, u)
    h = 1e-6
    xp = np.concatenate([q + h * dq, dq + h * ddq], axis=-1)
    xm = np.concatenate([q - h * dq, dq - h * ddq], axis=-1)
    fd = (baseline.baseline_terms(cfg, xp).s - baseline.baseline_terms(cfg, xm).s) / (2 * h)
    pred = terms.A + np.einsum("nij,nj->ni", terms.B, u)
    np.testing.assert_allclose(fd, pred, rtol=1e-5, atol=1e-5)


def test_law_gives_reaching_dynamics(cfg):
    u, terms, valid = baseline.baseline_control(cfg, STATES)
    assert valid.all()
    sdot = terms.A + np.einsum("nij,nj->ni", terms.B, u)
    K = np.array([cfg.ctrl.k1, cfg.ctrl.k2])
    np.testing.assert_allclose(sdot, -K * np.tanh(cfg.ctrl.c * terms.s), atol=1e-9)


def test_single_step_matches_batch(cfg_baseline):
    out_b = step_batch(cfg_baseline, initial_batch_state(len(STATES)), STATES, 0.5)
    for i, x in enumerate(STATES):
        out = step(cfg_baseline, initial_state(), x, 0.5)
        np.testing.assert_allclose(out.u_a, out_b.u[i], atol=1e-9)
        assert out.saturated == out_b.saturated[i]
        assert int(out.state.mode) == int(out_b.state.mode[i])


def test_switch_ignores_wheel_velocity_and_latches_lqr(cfg, cfg_baseline):
    x = (0.05, 1.3, 0.02, 0.0, 3.0, 0.0)  # body up, wheel fast: the SMC would not switch
    out = step(cfg_baseline, initial_state(), x, 2.0)
    assert out.state.mode == Mode.LQR
    assert out.state.q2_ref_rad == pytest.approx(1.3)
    assert out.state.switch_time_s == pytest.approx(2.0)
    e = np.array(x) - np.array([0, 1.3, 0, 0, 0, 0])
    u = -(np.asarray(cfg.K_lq) @ e)
    i_max = np.array([cfg.ctrl.i_max_arm_a, cfg.ctrl.i_max_wheel_a])
    np.testing.assert_allclose(out.u_a, np.clip(u, -i_max, i_max))
    again = step(cfg_baseline, out.state, (0.5, 1.3, 0.5, 0, 0, 0), 2.01)
    assert again.state.mode == Mode.LQR


def test_faults_are_states(cfg_baseline):
    out = step(cfg_baseline, initial_state(), (math.nan, 0, 0, 0, 0, 0), 0.0)
    assert out.state.mode == Mode.FAULT and out.u_a == (0.0, 0.0)
    out = step(cfg_baseline, initial_state(), (2.5, 0, 0, 0, 0, 0), 0.0)
    assert out.state.mode == Mode.FAULT and "q1_limit" in out.state.fault_reason
    later = step(cfg_baseline, out.state, (0, 0, 0, 0, 0, 0), 0.01)
    assert later.state.mode == Mode.FAULT and later.u_a == (0.0, 0.0)
    with pytest.raises(ShapeError, match="x"):
        step(cfg_baseline, SupervisorState(Mode.SMC), (0, 0, 0), 0.0)


@pytest.mark.slow  # two long simulations
def test_baseline_gets_up_and_travels_farther_than_smc(cfg):
    x0 = plant.initial_state(np.radians([-120.0]))
    res = {k: closed_loop(cfg, x0, 20.0, controller=k) for k in ("smc", "baseline")}
    for r in res.values():
        assert np.all(np.abs(r.final_x[0, [0, 2]]) < math.radians(1.0))
        assert abs(r.final_x[0, 4]) < math.radians(1.0)
        assert not r.faulted[0]
    assert res["baseline"].max_abs_q2_rad[0] > 2.0 * res["smc"].max_abs_q2_rad[0]
