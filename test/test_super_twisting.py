"""Tests of the super-twisting level-1 law (wheelarm_control.super_twisting).

Its structure (docs/results/SUPER_TWISTING.md): the scalar (tick) and batched
(simulation) forms agree state by state and through the mode machine; every output is
finite and bounded, the integral v moves by at most T k2 per tick and stays within
v_max, and its anti-windup never pushes a clipped current further out; on the nominal
model the law reaches the surface and the run ends upright; its integral is fresh at
activation; bad gains are refused with their range.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG_DIR
from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.laws import LAWS, make_law
from wheelarm_control.params import load_controller_params
from wheelarm_control.smc import sliding_lean
from wheelarm_control.super_twisting import SuperTwistingSmc, levant_k1_min, levant_rule
from wheelarm_control.supervisor import (
    Mode,
    initial_batch_state,
    initial_state,
    step,
    step_batch,
)

STA = {"level1_law": "super_twisting", "sta_k1": [3.8, 3.5], "sta_k2": [7.2, 6.1]}


def _states(n, seed=3):
    """n states of the transformation's range (body tipping, arm lifting, moving)."""
    g = np.random.default_rng(seed)
    lo = np.array([-0.3, -5.0, math.radians(-130.0), -2.0, -8.0, -2.0])
    hi = np.array([math.pi / 2, 5.0, 0.0, 2.0, 8.0, 2.0])
    return g.uniform(lo, hi, (n, 6))


@pytest.fixture(scope="module", params=[0.0, 0.95], ids=["plain", "sat-aware"])
def ctrl_sta(request, ctrl):
    return ctrl.replace(**STA, reaching_i_frac=request.param)


@pytest.fixture(scope="module")
def law(robot, ctrl_sta):
    return SuperTwistingSmc(robot, ctrl_sta, 1e-2)


# ---------------------------------------------------------------- selection, parameters


def test_level1_law_parameter_selects_the_super_twisting_law(robot, ctrl):
    assert LAWS["super_twisting"] is SuperTwistingSmc
    cfg = make_config(robot, ctrl.replace(**STA))
    assert cfg.law.name == "super_twisting" and cfg.law.stateful
    assert make_law("super_twisting", robot, ctrl, 1e-2).name == "super_twisting"


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"sta_k1": [0.0, 3.0]},
            r"controller\.sta_k1 = \[0\.0, 3\.0\]: element 0 = 0: .*\(0, 1000\]",
        ),
        (
            {"sta_k2": [5.0, -1.0]},
            r"controller\.sta_k2 = \[5\.0, -1\.0\]: element 1 = -1: .*\(0, 1000\]",
        ),
        ({"sta_k2": [5.0]}, r"controller\.sta_k2 = \[5\.0\]: must have 2 elements, got 1"),
        ({"sta_v_max_rad_s2": 0.0}, r"controller\.sta_v_max_rad_s2 = 0\.0: .*\(0, 1000\]"),
        ({"sta_v_max_rad_s2": 2e3}, r"controller\.sta_v_max_rad_s2 = 2000\.0: .*\(0, 1000\]"),
        ({"level1_law": "twisting"}, r"must be one of smc, robust, super_twisting"),
    ],
)
def test_bad_parameters_are_refused_with_their_range(ctrl, change, message):
    with pytest.raises(ParamError, match=message):
        ctrl.replace(**change)


def test_controller_sta_yaml_loads():
    c = load_controller_params(CONFIG_DIR / "controller_sta.yaml")
    assert c.level1_law == "super_twisting" and c.dq2_source == "gyro"
    # the Levant condition the design document states: k2 above the rate bound L
    assert all(k2 > 6.5 for k2 in c.sta_k2)


def test_gain_conditions_are_the_documented_figures():
    """docs/results/SUPER_TWISTING.md: the start gains are Levant's rule for L = (6.5,
    5.5) rad/s^3; the 1998 sufficient condition asks k1 >= 23.4, 21.5 of them; at
    mu = 0.649, k2 > L needs k2 > 10.0; k2 <= L has no k1 at all."""
    k1, k2 = zip(levant_rule(6.5), levant_rule(5.5), strict=True)
    start = load_controller_params(CONFIG_DIR / "tune" / "sta_start.yaml")
    np.testing.assert_allclose(start.sta_k1, k1, atol=0.005)
    np.testing.assert_allclose(start.sta_k2, k2, atol=0.005)
    assert levant_k1_min(start.sta_k2[0], 6.5) == pytest.approx(23.4, abs=0.05)
    assert levant_k1_min(start.sta_k2[1], 5.5) == pytest.approx(21.5, abs=0.05)
    assert levant_k1_min(6.5 / 0.649 * 0.999, 6.5, mu=0.649) == math.inf
    assert math.isfinite(levant_k1_min(6.5 / 0.649 * 1.001, 6.5, mu=0.649))
    assert levant_k1_min(6.5, 6.5) == math.inf


def test_configure_logs_the_gain_conditions():
    """The node's design lines carry k2 against the assumed L, a warning where k2 <= L."""
    from wheelarm_control.node_params import all_defaults, build_runtime, design_lines

    def lines(**changes):
        return design_lines(build_runtime({**all_defaults(), **STA, **changes}))

    sta = [(ok, text) for ok, text in lines() if text.startswith("super-twisting")]
    assert [ok for ok, _ in sta] == [True, True]
    assert "k2 = 7.2 > L = 6.5 rad/s^3" in sta[0][1] and "k1 >= 22.56" in sta[0][1]
    low = [(ok, text) for ok, text in lines(sta_k2=[5.0, 6.1]) if "s1: k2" in text]
    assert low == [(False, low[0][1])] and "k2 = 5 <= L = 6.5" in low[0][1]
    assert not any(
        "super-twisting" in text for _, text in design_lines(build_runtime(all_defaults()))
    )


# ---------------------------------------------------------------- scalar vs batched


def test_scalar_and_batched_law_agree_state_by_state(law):
    X = _states(300, seed=5)
    g = np.random.default_rng(9)
    Z = np.concatenate([g.normal(0, 10, (300, 2)), np.zeros((300, 2))], axis=1)
    Z[::7] = np.nan  # some fresh integrals
    u, th, valid, z_new = law.step_batch_z(X, Z)
    clipped = 0
    for i, x in enumerate(X):
        zi = () if np.isnan(Z[i, 0]) else tuple(Z[i, :2])
        res, z = law.step_z(tuple(float(v) for v in x), zi)
        assert bool(valid[i]) == (not res.reason)
        np.testing.assert_allclose(u[i], (res.u1, res.u2), rtol=1e-9, atol=1e-9)
        assert th[i] == pytest.approx(res.theta_g, abs=1e-12)
        if res.reason:
            assert z == zi and (np.isnan(z_new[i, 0]) or tuple(z_new[i, :2]) == zi)
        else:
            assert len(z) == 2
            np.testing.assert_allclose(z_new[i, :2], z, rtol=1e-9, atol=1e-12)
        clipped += abs(res.u1) > law.i1 or abs(res.u2) > law.i2
    assert clipped > 10  # the anti-windup branch is exercised too
    np.testing.assert_array_equal(z_new[:, 2:], Z[:, 2:])  # passed through


def test_mode_machine_carries_the_integral_scalar_and_batched_alike(robot, ctrl):
    """The same estimates through step and step_batch: u, modes and v agree; v is
    fresh at activation and dropped at the switch to the LQR."""
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state as x_start

    cfg = make_config(robot, ctrl.replace(**STA))
    sim = simulate(cfg, x_start(math.radians(-120.0)), 6.0, record_every=10)
    xs = np.concatenate([sim.q, sim.dq], axis=-1)
    state = initial_state()
    assert state.law_z == ()
    bstate = initial_batch_state(1)
    switched = moved = False
    for k, x in enumerate(xs):
        t = float(sim.t[k])
        out = step(cfg, state, tuple(x), t)
        bout = step_batch(cfg, bstate, x[None], t)
        state, bstate = out.state, bout.state
        np.testing.assert_allclose(bout.u[0], out.u_a, rtol=1e-9, atol=1e-9)
        assert int(bstate.mode[0]) == int(state.mode)
        if state.mode == Mode.SMC:
            np.testing.assert_allclose(bstate.law_z[0, :2], state.law_z, rtol=1e-9, atol=1e-12)
            moved |= max(map(abs, state.law_z)) > 0.1
        else:
            switched = True
            assert state.law_z == () and np.all(np.isnan(bstate.law_z[0]))
    assert switched and moved


def test_integral_is_fresh_at_activation(robot, ctrl):
    """A wound-up v does not survive a new activation: its first command is v = 0's."""
    cfg = make_config(robot, ctrl.replace(**STA))
    law = cfg.law
    x = tuple(float(v) for v in _states(1, seed=11)[0])
    state = initial_state()
    for k in range(50):  # wind v up at a fixed state
        state = step(cfg, state, x, 0.01 * k).state
    assert state.mode == Mode.SMC and max(map(abs, state.law_z)) > 1.0
    wound = step(cfg, state, x, 0.5)
    fresh = step(cfg, initial_state(), x, 0.0)  # activation: initial_state()
    res = law.step(x)
    assert fresh.u_a == pytest.approx(
        tuple(min(i, max(-i, u)) for u, i in ((res.u1, law.i1), (res.u2, law.i2))), abs=1e-12
    )
    assert wound.u_a != pytest.approx(fresh.u_a, abs=1e-3)
    _, z1 = law.step_z(x, ())
    assert max(map(abs, z1)) <= max(law.T * law.b1, law.T * law.b2) + 1e-15  # one step from 0


# ---------------------------------------------------------------- finite, bounded

_X = st.tuples(
    st.floats(-0.3, math.pi / 2),
    st.floats(-5.0, 5.0),
    st.floats(math.radians(-130.0), 0.0),
    st.floats(-3.0, 3.0),
    st.floats(-15.0, 15.0),
    st.floats(-3.0, 3.0),
)
_V = st.floats(-40.0, 40.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(x=_X, v1=_V, v2=_V)
def test_outputs_are_finite_and_bounded(law, x, v1, v2):
    """u is finite and bounded by ||B^-1|| (|A| + k1 |s|^(1/2) + v_max); v moves by at
    most T k2 per tick and stays within v_max; inside the limits the sat-aware share
    keeps u within reaching_i_frac of them."""
    res, z = law.step_z(x, (v1, v2))
    assert math.isfinite(res.u1) and math.isfinite(res.u2)
    t = sliding_lean(law.consts, law.ctrl.lambda1, law.ctrl.lambda2, law.ctrl.lambda3, x)
    if res.reason:
        assert (res.u1, res.u2) == (0.0, 0.0) and z == (v1, v2)
        return
    B = np.array([[t.B11, t.B12], [t.B21, t.B22]])
    p = np.array([law.a1 * math.sqrt(abs(t.s1)), law.a2 * math.sqrt(abs(t.s2))])
    bound = np.linalg.norm(np.linalg.inv(B), 2) * (
        np.hypot(t.A1, t.A2) + np.hypot(*p) + math.hypot(law.v_max, law.v_max)
    )
    assert math.hypot(res.u1, res.u2) <= bound * (1 + 1e-9)
    assert all(math.isfinite(v) and abs(v) <= law.v_max for v in z)
    assert abs(z[0] - max(-law.v_max, min(law.v_max, v1))) <= law.T * law.b1 * (1 + 1e-12)
    assert abs(z[1] - max(-law.v_max, min(law.v_max, v2))) <= law.T * law.b2 * (1 + 1e-12)
    a1, a2 = t.A1 - v1, t.A2 - v2
    e1 = -(t.B22 * a1 - t.B12 * a2) / t.det
    e2 = -(t.B11 * a2 - t.B21 * a1) / t.det
    if law.sat_aware and abs(e1) <= law.c1 and abs(e2) <= law.c2:
        assert abs(res.u1) <= law.c1 * (1 + 1e-12) and abs(res.u2) <= law.c2 * (1 + 1e-12)


@settings(max_examples=300, deadline=None)
@given(x=_X, v1=_V, v2=_V)
def test_anti_windup_never_pushes_a_clipped_current_further(robot, ctrl, x, v1, v2):
    """With u affine in v (sat-aware share off): the step of v never increases the
    excess of the clipped currents beyond their limits (to first order, exactly)."""
    law = SuperTwistingSmc(robot, ctrl.replace(**STA), 1e-2)
    res, z = law.step_z(x, (v1, v2))
    if res.reason:
        return
    nxt, _ = law.step_z(x, z)  # the same state with the updated v
    ex = np.array(
        [res.u1 - np.clip(res.u1, -law.i1, law.i1), res.u2 - np.clip(res.u2, -law.i2, law.i2)]
    )
    du = np.array([nxt.u1 - res.u1, nxt.u2 - res.u2])
    assert ex @ du <= 1e-9 * (1.0 + np.abs(du).sum())


# ---------------------------------------------------------------- closed loop


def test_nominal_run_reaches_the_surface_and_ends_upright(robot):
    """From q3(0) = -120 deg on the nominal model with the shipped gains: |s| falls
    below 0.05 rad/s in SMC, the switch to the LQR happens, and the robot is upright
    and at rest at 10 s."""
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state as x_start

    ctrl = load_controller_params(CONFIG_DIR / "controller_sta.yaml")
    cfg = make_config(robot, ctrl)
    sim = simulate(cfg, x_start(math.radians(-120.0)), 10.0, record_every=10)
    smc = sim.mode == int(Mode.SMC)
    assert math.isfinite(float(sim.switch_time_s))
    s_abs = np.abs(sim.s[smc])
    assert float(np.min(np.max(s_abs, axis=-1))) < 0.05  # on the surface, both channels
    assert abs(s_abs[0]).max() > 1.0  # and started far from it
    assert sim.mode[-1] == int(Mode.LQR)
    q_end, dq_end = sim.q[-1], sim.dq[-1]
    assert abs(math.degrees(q_end[0])) < 1.0 and abs(math.degrees(q_end[2])) < 1.0
    assert abs(math.degrees(dq_end[1])) < 5.0


def test_alternatives_row_is_the_measured_files():
    """The super-twisting row of docs/results/ALTERNATIVES.md says what its JSON files hold."""
    import json

    res = CONFIG_DIR.parent / "docs" / "results"
    row = next(
        line
        for line in (res / "ALTERNATIVES.md").read_text().splitlines()
        if line.startswith("| super-twisting")
    )
    alt = res / "alternatives"
    mean = json.loads((alt / "sta_seed31.json").read_text())
    assert mean["runs"] == 1000 and mean["seed"] == 31 and mean["controller"] == "super_twisting"
    lo, hi = mean["ci95_wilson"]
    assert f"{100 * mean['success_rate']:.1f} % ({100 * lo:.1f}–{100 * hi:.1f})" in row
    worst = json.loads((alt / "worstcase_sta.json").read_text())
    assert worst["seed"] == 5 and worst["worst"]["success"] == 0.0 and "**0 %**" in row
    assert f"{sum(v == 0.0 for v in worst['corner_successes'])} of 64 corners fail" in row
    torque = json.loads((alt / "torque_sta.json").read_text())
    assert f"({torque['successes']}/200; {torque['outcomes']['not_upright']} not upright" in row
    lim = json.loads((alt / "limits_sta.json").read_text())["designs"]["controller_sta"]
    assert f"| {lim['upright']} ({100 * lim['upright_share']:.1f} %" in row
