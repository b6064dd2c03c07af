"""Tests of the robust level-1 law (wheelarm_control.robust) and the gyro dq2 estimate.

Structural claims of docs/ROBUST_DESIGN.md: with its robust terms off it is the paper's
law bit for bit; its observer estimates a constant disturbance of the sliding dynamics
and estimates nothing where there is none; saturation-aware reaching keeps the command
inside the limits whenever the equivalent part is; the scalar (tick) and batched
(simulation) forms agree state by state, through the one mode machine.
"""

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import CONFIG_DIR
from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.estimator import estimate, initial_estimator_state
from wheelarm_control.laws import make_law
from wheelarm_control.node_params import (
    DESCRIPTIONS,
    SCHEMA,
    all_defaults,
    build_runtime,
    params_file_warning,
)
from wheelarm_control.paper_smc import PaperSmc
from wheelarm_control.params import ControllerParams, load_controller_params
from wheelarm_control.robust import RobustSmc, reaching_scale, reaching_scale_batch
from wheelarm_control.smc import sliding_lean
from wheelarm_control.supervisor import (
    Mode,
    initial_batch_state,
    initial_state,
    step,
    step_batch,
)

ROBUST = {"level1_law": "robust", "eso_bandwidth_rad_s": 30.0, "reaching_i_frac": 0.95}


def _states(n, seed=3):
    """n states of the transformation's range (body tipping, arm lifting, moving)."""
    g = np.random.default_rng(seed)
    lo = np.array([-0.3, -5.0, math.radians(-130.0), -2.0, -8.0, -2.0])
    hi = np.array([math.pi / 2, 5.0, 0.0, 2.0, 8.0, 2.0])
    return g.uniform(lo, hi, (n, 6))


@pytest.fixture(scope="module")
def ctrl_robust(ctrl):
    return ctrl.replace(**ROBUST)


@pytest.fixture(scope="module")
def law(robot, ctrl_robust):
    return RobustSmc(robot, ctrl_robust, 1e-2)


# ---------------------------------------------------------------- selection by parameter


def test_default_is_the_paper_law(robot, ctrl, cfg):
    assert ctrl.level1_law == "smc" and ctrl.dq2_source == "angle"
    assert isinstance(cfg.law, PaperSmc) and cfg.law.name == "smc" and not cfg.law.stateful


def test_level1_law_parameter_selects_the_robust_law(robot, ctrl_robust):
    cfg = make_config(robot, ctrl_robust)
    assert cfg.law.name == "robust" and cfg.law.stateful
    assert make_config(robot, ctrl_robust, law="smc").law.name == "smc"  # an explicit override


def test_unknown_law_is_refused_with_the_known_names(robot, ctrl):
    with pytest.raises(
        ParamError, match=r"controller\.level1_law = 'pid': must be one of smc, robust"
    ):
        ctrl.replace(level1_law="pid")
    with pytest.raises(
        ParamError, match=r"controller\.dq2_source = 'imu': must be one of angle, gyro"
    ):
        ctrl.replace(dq2_source="imu")
    with pytest.raises(ParamError, match=r"law = 'pid': must be one of smc, baseline, robust"):
        make_config(robot, ctrl, law="pid")


def test_observer_bandwidth_is_bounded_by_the_control_rate(ctrl):
    assert ctrl.replace(eso_bandwidth_rad_s=40.0).eso_bandwidth_rad_s == 40.0  # w T = 0.4
    with pytest.raises(
        ParamError, match=r"eso_bandwidth_rad_s = 40.0: must be <= 20 at rate_hz = 50"
    ):
        ctrl.replace(eso_bandwidth_rad_s=40.0, rate_hz=50.0)


def test_node_parameters_exist_with_descriptions():
    def values_of(**changes):
        return {**all_defaults(), **changes}

    for key in ("level1_law", "dq2_source", "eso_bandwidth_rad_s", "eso_d_max_rad_s2"):
        assert key in SCHEMA and DESCRIPTIONS[key]
    assert "one of smc, robust" in DESCRIPTIONS["level1_law"]
    assert "[0, 40]" in DESCRIPTIONS["eso_bandwidth_rad_s"]
    rt = build_runtime(values_of(**ROBUST, dq2_source="gyro"))
    assert rt.cfg.law.name == "robust" and rt.tick.dq2_source == "gyro"
    with pytest.raises(ParamError, match=r"level1_law = 'pid': must be one of smc, robust"):
        build_runtime(values_of(level1_law="pid"))


def test_controller_robust_yaml_loads():
    path = CONFIG_DIR / "controller_robust.yaml"
    c = load_controller_params(path)
    assert c.level1_law == "robust" and c.dq2_source == "gyro" and c.eso_bandwidth_rad_s > 0
    # the node takes the file as it is: every key is a declared parameter, and it builds
    assert params_file_warning(str(path), "/controller", set(SCHEMA) | {"use_sim_time"}) == ""
    ((_, section),) = yaml.safe_load(path.read_text()).items()
    rt = build_runtime({**all_defaults(), **section["ros__parameters"]})
    assert rt.cfg.law.name == "robust" and rt.tick.dq2_source == "gyro"


# ---------------------------------------------------------------- the law's structure


def test_robust_terms_off_is_the_paper_law_bit_for_bit(robot, ctrl):
    off = RobustSmc(robot, ctrl.replace(level1_law="robust"), 1e-2)
    paper = PaperSmc(robot, ctrl, 1e-2)
    X = _states(200)
    for x in X:
        xs = tuple(float(v) for v in x)
        got, z = off.step_z(xs, ())
        assert got == paper.step(xs) and z == ()
    u, th, valid = off.step_batch(X)
    u0, th0, valid0 = paper.step_batch(X)
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(th, th0)
    np.testing.assert_array_equal(valid, valid0)


def _sliding_plant(law, x0, d_true, n_ticks):
    """Tick the law on a plant whose sliding dynamics are exactly ds/dt = A + B u + d.

    s1, s2 are linear in dq2, dq3 (coefficient 1), so holding q and dq1 and setting
    dq2, dq3 realises any s: s_{k+1} = s_k + T (A_k + B_k sat(u_k) + d) (explicit Euler
    at the law's own period). Returns the law's states z_k.
    """
    x = list(x0)
    z: tuple = ()
    zs = []
    l1, l2, l3 = law.ctrl.lambda1, law.ctrl.lambda2, law.ctrl.lambda3
    for _ in range(n_ticks):
        t = sliding_lean(law.consts, l1, l2, l3, x)
        res, z = law.step_z(tuple(x), z)
        zs.append(z)
        u1 = min(law.i1, max(-law.i1, res.u1))
        u2 = min(law.i2, max(-law.i2, res.u2))
        s1 = t.s1 + law.T * (t.A1 + t.B11 * u1 + t.B12 * u2 + d_true[0])
        s2 = t.s2 + law.T * (t.A2 + t.B21 * u1 + t.B22 * u2 + d_true[1])
        dq3 = s2 - l3 * x[2]
        x[5] = dq3
        x[4] = s1 - l1 * t.theta_g - l2 * (x[3] + _zeta(law, x[2]) * dq3)
    return zs


def _zeta(law, q3):
    b1, b2 = law.consts.beta1, law.consts.beta2
    c = math.cos(q3)
    return (4 * b2 * b2 + 2 * b1 * b2 * c) / (b1 * b1 + 4 * b2 * b2 + 4 * b1 * b2 * c)


X0 = (0.6, 0.0, math.radians(-60.0), 0.0, 0.5, 0.3)


def test_observer_converges_on_a_constant_disturbance(law):
    d_true = (1.5, -0.8)  # rad/s^2, inside eso_d_max
    zs = _sliding_plant(law, X0, d_true, 200)  # 2 s = 60 / w
    assert zs[0][2:] == (0.0, 0.0)  # fresh: no estimate at mode entry
    np.testing.assert_allclose(zs[-1][2:], d_true, atol=1e-6)
    # a double pole at w: within 5 % after 0.25 s at w = 30 rad/s
    np.testing.assert_allclose(zs[25][2:], d_true, rtol=0.05, atol=0.05)


def test_observer_estimates_nothing_at_the_nominal_model(law):
    zs = _sliding_plant(law, X0, (0.0, 0.0), 100)
    assert max(abs(v) for z in zs for v in z[2:]) < 1e-9


def test_observer_estimate_is_bounded(law):
    zs = _sliding_plant(law, X0, (500.0, -500.0), 50)
    assert all(abs(v) <= law.d_max for z in zs for v in z[2:])


# ---------------------------------------------------------------- saturation-aware reaching

_F = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=500, deadline=None)
@given(e1=_F, e2=_F, r1=_F, r2=_F, c1=st.floats(0.1, 20.0), c2=st.floats(0.1, 20.0))
def test_reaching_scale_is_the_largest_share_inside_the_bounds(e1, e2, r1, r2, c1, c2):
    a = reaching_scale(e1, e2, r1, r2, c1, c2)
    inside_at = [abs(e1 + al * r1) <= c1 and abs(e2 + al * r2) <= c2 for al in (0.0, 1.0)]
    if inside_at[1]:
        assert a == 1.0
    if inside_at[0]:  # the equivalent part alone inside: an answer exists
        assert a is not None
    if a is not None:
        assert 0.0 <= a <= 1.0
        assert abs(e1 + a * r1) <= c1 * (1 + 1e-12) and abs(e2 + a * r2) <= c2 * (1 + 1e-12)
    ab, ok = reaching_scale_batch(np.array([[e1, e2]]), np.array([[r1, r2]]), np.array([c1, c2]))
    assert bool(ok[0]) == (a is not None)
    if a is not None:
        assert ab[0] == pytest.approx(a, rel=1e-12, abs=1e-12)


_X = st.tuples(
    st.floats(-0.3, math.pi / 2),
    st.floats(-5.0, 5.0),
    st.floats(math.radians(-130.0), 0.0),
    st.floats(-3.0, 3.0),
    st.floats(-15.0, 15.0),
    st.floats(-3.0, 3.0),
)


@settings(max_examples=300, deadline=None)
@given(x=_X, d1=st.floats(-20.0, 20.0), d2=st.floats(-20.0, 20.0))
def test_saturation_aware_reaching_never_commands_beyond_the_limits(law, x, d1, d2):
    """Wherever the equivalent part -B^-1 (A + d_hat) is inside the bounds, so is u."""
    t = sliding_lean(law.consts, law.ctrl.lambda1, law.ctrl.lambda2, law.ctrl.lambda3, x)
    # a z whose correction leaves d_hat = (d1, d2): s_hat = s (no innovation)
    res, _ = law.step_z(x, (t.s1, t.s2, d1, d2))
    a1, a2 = t.A1 + d1, t.A2 + d2
    e1 = -(t.B22 * a1 - t.B12 * a2) / t.det
    e2 = -(t.B11 * a2 - t.B21 * a1) / t.det
    if abs(e1) <= law.c1 and abs(e2) <= law.c2:
        assert abs(res.u1) <= law.c1 and abs(res.u2) <= law.c2
        assert abs(res.u1) < law.i1 and abs(res.u2) < law.i2  # never at the limit itself


# ---------------------------------------------------------------- scalar vs batched


def test_scalar_and_batched_law_agree_state_by_state(law):
    X = _states(300, seed=5)
    g = np.random.default_rng(9)
    Z = np.concatenate([g.normal(0, 1, (300, 2)), g.normal(0, 5, (300, 2))], axis=1)
    Z[::7] = np.nan  # some fresh observers
    u, th, valid, z_new = law.step_batch_z(X, Z)
    for i, x in enumerate(X):
        zi = () if np.isnan(Z[i, 0]) else tuple(Z[i])
        res, z = law.step_z(tuple(float(v) for v in x), zi)
        assert bool(valid[i]) == (not res.reason)
        np.testing.assert_allclose(u[i], (res.u1, res.u2), rtol=1e-9, atol=1e-9)
        assert th[i] == pytest.approx(res.theta_g, abs=1e-12)
        np.testing.assert_allclose(z_new[i], z, rtol=1e-9, atol=1e-9)


def test_mode_machine_carries_the_observer_scalar_and_batched_alike(robot, ctrl_robust):
    """The same estimates through step and step_batch: u, modes and law states agree;
    the state is fresh at activation and dropped at the switch to the LQR."""
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state as x_start

    cfg = make_config(robot, ctrl_robust)
    sim = simulate(cfg, x_start(math.radians(-120.0)), 6.0, record_every=10)
    xs = np.concatenate([sim.q, sim.dq], axis=-1)
    state = initial_state()
    assert state.law_z == ()
    bstate = initial_batch_state(1)
    switched = False
    for k, x in enumerate(xs):
        t = float(sim.t[k])
        out = step(cfg, state, tuple(x), t)
        bout = step_batch(cfg, bstate, x[None], t)
        state, bstate = out.state, bout.state
        np.testing.assert_allclose(bout.u[0], out.u_a, rtol=1e-9, atol=1e-9)
        assert int(bstate.mode[0]) == int(state.mode)
        if state.mode == Mode.SMC:
            assert len(state.law_z) == 4
            np.testing.assert_allclose(bstate.law_z[0], state.law_z, rtol=1e-9, atol=1e-12)
        else:
            switched = True
            assert state.law_z == () and np.all(np.isnan(bstate.law_z[0]))
    assert switched


def test_continuous_control_is_refused_for_the_stateful_law(robot, ctrl_robust):
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state as x_start

    with pytest.raises(ParamError, match="observer runs at the control rate"):
        simulate(make_config(robot, ctrl_robust), x_start(-2.0), 0.1, rate_hz=None)


# ---------------------------------------------------------------- dq2 from the gyro


def test_gyro_dq2_keeps_imu_noise_out():
    """A robot at rest: IMU noise only. dq2 from q2 sees it, dq2 from the gyro does not."""
    g = np.random.default_rng(1)
    noise = 1e-3 * g.standard_normal(50)
    wheel, dq1 = 0.7, 0.0
    out = {}
    for src in ("angle", "gyro"):
        est = initial_estimator_state()
        dq2 = []
        for k, n in enumerate(noise):
            q1 = 0.1 + n
            x, est = estimate(est, q1, dq1, wheel + q1, -0.5, 0.01 * k, 0.0, src)
            dq2.append(x[4])
        out[src] = np.array(dq2)
    assert np.std(out["angle"][1:]) > 0.05  # 1e-3 rad over 10 ms: ~0.14 rad/s
    np.testing.assert_allclose(out["gyro"], 0.0, atol=1e-12)


def test_gyro_dq2_is_the_wheel_rate_plus_the_body_rate():
    est = initial_estimator_state()
    x, est = estimate(est, 0.2, 0.5, 1.0 + 0.2, 0.0, 0.0, 0.0, "gyro")
    assert x[4] == 0.5  # first sample: wheel rate 0
    # wheel turns 0.03 rad in 10 ms relative to the body while the body pitches at 0.5
    x, est = estimate(est, 0.205, 0.5, 1.03 + 0.205, 0.0, 0.01, 0.0, "gyro")
    assert x[4] == pytest.approx(3.0 + 0.5)
    # a repeated stamp keeps the wheel rate and takes the new gyro rate
    x, _ = estimate(est, 0.205, 0.4, 1.03 + 0.205, 0.0, 0.01, 0.0, "gyro")
    assert x[4] == pytest.approx(3.0 + 0.4)


@pytest.mark.parametrize(("source", "q1_tau"), [("gyro", 0.0), ("gyro", 0.5), ("angle", 0.3)])
def test_batched_chain_equals_the_estimator_with_the_options(source, q1_tau):
    from wheelarm_sim.sensors import BatchSensorChain, SensorParams

    p = SensorParams(
        imu_noise_std_rad=0.01,
        gyro_noise_std_rad_s=0.02,
        encoder_counts_per_rev=4096,
        drop_probability=0.2,
    )
    dt, sub, ticks, tau = 1e-3, 10, 100, 0.02
    t = np.arange((ticks - 1) * sub + 1) * dt
    X = np.stack(
        [0.5 * np.cos(t), 2 * np.sin(0.7 * t), -2 + t / 3, -0.5 * np.sin(t), 1.4 * np.cos(0.7 * t),
         np.full_like(t, 1 / 3)], axis=-1,
    )  # fmt: skip
    chain = BatchSensorChain(p, [np.random.default_rng(7)], ticks, dt, tau, source, q1_tau)
    est = initial_estimator_state()
    res = 2 * math.pi / p.encoder_counts_per_rev
    q1 = dq1 = wheel = arm = stamp = math.nan
    for i in range(len(t)):
        chain.observe(i, X[i][None])
        if i % sub:
            continue
        k = i // sub
        got = chain.measure(k, i * dt, i)[0]
        drop = chain.drops[0, k]  # a dropped message: the last value is held
        if not drop[0]:
            q1 = X[i, 0] + chain.imu[0, k]
        if not drop[1]:
            dq1 = X[i, 3] + chain.gyro[0, k]
        if not drop[2]:
            wheel = math.floor((X[i, 1] - X[i, 0]) / res) * res
            arm = math.floor(X[i, 2] / res) * res
            stamp = i * dt
        x, est = estimate(est, q1, dq1, wheel + q1, arm, stamp, tau, source, q1_tau)
        np.testing.assert_allclose(got, x, rtol=1e-12, atol=1e-12, err_msg=f"tick {k}")
    assert np.count_nonzero(chain.drops[0, 1:]) > 10


def test_q1_filter_attenuates_imu_noise_and_follows_the_gyro():
    g = np.random.default_rng(2)
    est = initial_estimator_state()
    q1s = []
    for k in range(400):  # the body pitches at 0.2 rad/s; IMU noise 0.01 rad
        t = 0.01 * k
        q1_true = 0.2 * t
        x, est = estimate(est, q1_true + 0.01 * g.standard_normal(), 0.2, 1.0, 0.0, t, 0.0,
                          "gyro", 0.5)  # fmt: skip
        q1s.append(x[0] - q1_true)
    err = np.array(q1s[100:])
    assert abs(err.mean()) < 2e-3 and err.std() < 0.25 * 0.01  # no lag, 1/4 of the noise


def test_unknown_dq2_source_is_refused_by_the_chain():
    from wheelarm_sim.sensors import BatchSensorChain, SensorParams

    with pytest.raises(ParamError, match="dq2_source = 'imu'"):
        BatchSensorChain(SensorParams(), [np.random.default_rng(0)], 3, 1e-3, 0.0, "imu")


def test_robust_law_in_make_law(robot, ctrl_robust):
    assert isinstance(make_law("robust", robot, ctrl_robust, 1e-2), RobustSmc)
    assert ControllerParams.defaults().reaching_i_frac == 0.0
