"""The plant integrator, the closed loop and the Section V sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import random_states
from wheelarm_control import controller_config, model, model_lean
from wheelarm_control.errors import ParamError, ShapeError
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_control.supervisor import Mode
from wheelarm_sim import plant, sweep
from wheelarm_sim.closed_loop import SimResult, closed_loop, simulate
from wheelarm_sim.plant import PlantOptions

HALF_DEG = math.radians(0.5)


# robot, ctrl, cfg: the session fixtures of conftest.py


@pytest.fixture(scope="module")
def cfg_smc(robot: RobotParams, ctrl: ControllerParams) -> controller_config.ControllerConfig:
    return controller_config.make_config(robot, ctrl.replace(switch_enabled=False))


# ------------------------------------------------------------------ dynamics kernel


def test_accelerations_match_model_batched_and_lean(robot: RobotParams) -> None:
    x = random_states(200)
    u = np.random.default_rng(2).uniform(-10.0, 10.0, (200, 2))
    ref = model.forward_dynamics(robot, x[:, :3], x[:, 3:], u)
    k = plant.plant_constants(robot)
    f = model_lean.generalised_forces(k, u[:, 0], u[:, 1], 0.0)
    got = np.stack(model_lean.accel_rows(k, x[:, 0], x[:, 2], x[:, 3], x[:, 5], *f), axis=-1)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    for i in range(0, 200, 17):
        fi = model_lean.generalised_forces(k, u[i, 0], u[i, 1], 0.0)
        lean = model_lean.accel_lean(k, x[i, 0], x[i, 2], x[i, 3], x[i, 5], *fi)
        np.testing.assert_allclose(lean, ref[i], rtol=1e-12, atol=1e-11)


def test_push_torque_is_a_generalised_force_on_q1(robot: RobotParams) -> None:
    x = random_states(20, seed=3)
    u = np.full((20, 2), 1.5)
    tau = 7.0
    q, dq = x[:, :3], x[:, 3:]
    rhs = u @ model.E(robot).T - model.C(robot, q, dq) - model.G(robot, q)
    rhs[:, 0] += tau
    ref = np.linalg.solve(model.M(robot, q), rhs[..., None])[..., 0]
    k = plant.plant_constants(robot)
    f = model_lean.generalised_forces(k, 1.5, 1.5, tau)
    got = model_lean.accel_rows(k, q[:, 0], q[:, 2], dq[:, 0], dq[:, 2], *f)
    np.testing.assert_allclose(np.stack(got, axis=-1), ref, rtol=1e-12, atol=1e-11)


def test_lean_rk4_matches_batched(robot: RobotParams) -> None:
    k = model.model_constants(robot)
    x = random_states(5, seed=4)
    u = np.array([[2.0, -3.0]] * 5)
    batched = plant.integrate(robot, x, u, 0.05, tau_body_nm=0.3)
    for i in range(5):
        lean = plant.rk4_steps(k, tuple(x[i]), (2.0, -3.0), 1e-3, 50, 0.3)
        np.testing.assert_allclose(lean, batched[i], rtol=1e-12, atol=1e-12)
    one = plant.rk4_step(k, tuple(x[0]), (2.0, -3.0), 1e-3)
    np.testing.assert_allclose(one, plant.integrate(robot, x[0], u[0], 1e-3), atol=1e-14)


def test_batch_step_with_per_run_constants_matches_lean_twin(robot: RobotParams) -> None:
    """rk4_batch_step over one plant per run == rk4_steps of each run with its own plant."""
    robots = [robot.scaled({"m1": f, "J3": 2.0 - f}) for f in (0.85, 1.0, 1.2)]
    k = plant.plant_constants(robots)
    assert np.shape(k.M11) == (3,)
    x = random_states(3, seed=21)
    u = np.array([[1.0, -2.0], [0.5, 3.0], [-4.0, 0.0]])
    opts = PlantOptions(robot=tuple(robots), push_torque_nm=0.7, push_duration_s=1.0)
    f = opts.forces(k, u, opts.push_at(0.0))
    rows = [x[:, i].copy() for i in range(6)]
    for _ in range(20):
        rows = plant.rk4_batch_step(k, rows, f, 1e-3)
    got = np.stack(rows, axis=-1)
    for i, r in enumerate(robots):
        ki = model.model_constants(r)
        lean = plant.rk4_steps(ki, tuple(x[i]), tuple(u[i]), 1e-3, 20, 0.7)
        np.testing.assert_allclose(got[i], lean, rtol=1e-12, atol=1e-12)


def test_plant_options_per_run_robots(cfg, robot) -> None:
    x0 = plant.initial_state(np.radians([-120.0, -90.0]))
    fat = robot.scaled({"m1": 1.2})
    both = simulate(cfg, x0, 0.5, plant=PlantOptions(robot=[robot, fat]))
    for i, r in enumerate((robot, fat)):
        one = simulate(cfg, x0[i], 0.5, plant=PlantOptions(robot=r))
        np.testing.assert_allclose(both.q[i], one.q, rtol=0, atol=1e-12)
    with pytest.raises(ParamError, match=r"plant\.robot: expected 2 robots"):
        simulate(cfg, x0, 0.5, plant=PlantOptions(robot=[robot]))
    with pytest.raises(ParamError, match=r"plant\.robot"):
        PlantOptions(robot=[])
    sw = sweep.sweep(
        cfg,
        np.radians([-120.0, -90.0]),
        duration_s=0.5,
        plant=PlantOptions(robot=[robot, fat]),
        workers=2,
    )
    np.testing.assert_allclose(
        sw.final_x[1, :3],
        simulate(cfg, x0[1], 0.5, plant=PlantOptions(robot=fat)).q[-1],
        atol=1e-12,
    )


def test_simulate_runs_the_baseline(cfg) -> None:
    """controller="baseline" is the baseline's batched step in the same loop."""
    x0 = plant.initial_state(np.radians([-120.0, -60.0]))
    sim = simulate(cfg, x0, 2.0, controller="baseline")
    ref = closed_loop(cfg, x0, 2.0, controller="baseline", plant_i_max_a=(np.inf, np.inf))
    np.testing.assert_array_equal(sim.q[:, -1], ref.final_x[:, :3])
    smc = simulate(cfg, x0, 2.0)
    assert np.max(np.abs(sim.q[:, -1] - smc.q[:, -1])) > 1e-3
    # one mode machine: the baseline has a continuous form too, close to 1 kHz sampling
    cont = simulate(cfg, x0, 0.1, rate_hz=None, controller="baseline")
    fast = simulate(cfg, x0, 0.1, rate_hz=1000.0, controller="baseline")
    np.testing.assert_allclose(cont.q[:, -1], fast.q[:, -1], atol=1e-4)
    with pytest.raises(ParamError, match="law = 'pid'"):
        simulate(cfg, x0, 0.1, controller="pid")


def test_rk4_fourth_order_against_solve_ivp(robot: RobotParams) -> None:
    from scipy.integrate import solve_ivp  # here: 0.6 s of every worker's collection

    # off the floor (q1 stays within 46..67 deg): the free model, which solve_ivp integrates
    x0 = plant.initial_state(math.radians(-120.0))
    x0[0] = 0.8
    u = np.array([1.0, 2.0])

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        ddq = model.forward_dynamics(robot, y[:3], y[3:], u)
        return np.concatenate([y[3:], ddq])

    ref = solve_ivp(rhs, (0.0, 0.4), x0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errs = [
        np.max(np.abs(plant.integrate(robot, x0, u, 0.4, dt_s=dt) - ref)) for dt in (4e-3, 2e-3)
    ]
    assert errs[1] < 1e-7
    assert 12.0 < errs[0] / errs[1] < 20.0  # 2^4 = 16
    assert np.max(np.abs(plant.integrate(robot, x0, u, 0.4) - ref)) < 1e-9


# ------------------------------------------------------------------ closed loop


@pytest.fixture(scope="module")
def nominal(cfg, cfg_smc) -> dict[str, SimResult]:
    x0 = plant.initial_state(math.radians(-120.0))
    return {"switch": simulate(cfg, x0), "smc": simulate(cfg_smc, x0)}


@pytest.mark.parametrize("which", ["switch", "smc"])
def test_transformation_ends_upright_and_at_rest(nominal, which: str) -> None:
    r = nominal[which]
    assert r.t[-1] == pytest.approx(10.0)
    assert abs(r.q[-1, 0]) < HALF_DEG
    assert abs(r.q[-1, 2]) < HALF_DEG
    assert abs(r.dq[-1, 1]) < HALF_DEG
    assert not np.any(r.mode == Mode.FAULT)
    if which == "switch":
        assert np.any(r.mode == Mode.LQR) and math.isfinite(r.switch_time_s)
        ts = r.switch_time_s
        assert ts == pytest.approx(round(ts * 100) / 100)  # at a 100 Hz tick
    else:
        assert np.all(r.mode == Mode.SMC) and math.isnan(r.switch_time_s)


def test_u_is_held_between_controller_ticks(nominal) -> None:
    u = nominal["smc"].u
    ticks = u[::10]
    np.testing.assert_array_equal(u[:-1], np.repeat(ticks, 10, axis=0)[: len(u) - 1])


def test_sdot_follows_the_reaching_law_with_continuous_control(
    cfg_smc: controller_config.ControllerConfig,
) -> None:
    ctrl = cfg_smc.ctrl
    r = simulate(cfg_smc, plant.initial_state(math.radians(-120.0)), 2.0, rate_hz=None)
    assert not np.any(r.saturated)
    dt = r.t[1] - r.t[0]
    sdot = (r.s[2:] - r.s[:-2]) / (2.0 * dt)
    law = -np.array([ctrl.k1, ctrl.k2]) * np.tanh(ctrl.c * r.s[1:-1])
    np.testing.assert_allclose(sdot, law, atol=1e-5)
    assert np.max(np.abs(law)) > 0.5  # the test is not trivial


def test_simulate_batched_equals_single(cfg: controller_config.ControllerConfig) -> None:
    q30 = np.radians([-150.0, -120.0, -60.0])
    batch = simulate(cfg, plant.initial_state(q30), 2.0)
    assert batch.q.shape == (3, 2001, 3) and batch.mode.shape == (3, 2001)
    for i in range(3):
        one = simulate(cfg, plant.initial_state(q30[i]), 2.0)
        np.testing.assert_allclose(batch.q[i], one.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.u[i], one.u, rtol=0, atol=1e-10)
        np.testing.assert_array_equal(batch.mode[i], one.mode)


def test_plant_options_mismatch_saturation_push(cfg, robot) -> None:
    x0 = plant.initial_state(math.radians(-120.0))
    base = simulate(cfg, x0, 1.0)
    heavy = simulate(cfg, x0, 1.0, plant=PlantOptions(robot=robot.scaled({"m1": 1.2})))
    assert np.max(np.abs(heavy.q - base.q)) > 1e-3
    clipped = simulate(cfg, x0, 1.0, plant=PlantOptions(i_max_wheel_a=1.0))
    assert np.max(np.abs(clipped.q - base.q)) > 1e-3
    push = PlantOptions(push_torque_nm=20.0, push_start_s=0.5, push_duration_s=0.1)
    pushed = simulate(cfg, x0, 1.0, plant=push)
    np.testing.assert_array_equal(pushed.q[:501], base.q[:501])
    assert np.max(np.abs(pushed.q[600:] - base.q[600:])) > 1e-3


def test_entry_checks_name_the_argument(cfg) -> None:
    x0 = plant.initial_state(-2.0)
    with pytest.raises(ShapeError, match="x0"):
        simulate(cfg, np.zeros(4), 1.0)
    with pytest.raises(ParamError, match="rate_hz"):
        simulate(cfg, x0, 1.0, rate_hz=300.0)
    with pytest.raises(ParamError, match="duration_s"):
        simulate(cfg, x0, 0.0005)
    with pytest.raises(ParamError, match="i_max_arm_a"):
        PlantOptions(i_max_arm_a=0.0)


# ------------------------------------------------------------------ Section V


def test_sweep_grid() -> None:
    g = sweep.sweep_q3_grid()
    assert g.size == 1801
    assert math.degrees(g[0]) == pytest.approx(-180.0) and g[-1] == 0.0
    assert math.degrees(g[1] - g[0]) == pytest.approx(0.1)


@pytest.mark.parametrize("per_run_plant", [False, True])
def test_one_run_steps_like_a_row_of_a_batch(robot, per_run_plant):
    """A run stepped alone is row 0 of a batch of two, bit for bit (the compiled step runs
    run by run): a run that falls into the floor and lies on it."""
    robots = [robot, robot.scaled({"m1": 1.1})]
    k2 = plant.plant_constants(robots) if per_run_plant else plant.plant_constants(robot)
    k1 = type(k2)(*(v[:1] for v in k2)) if per_run_plant else k2
    batch = np.array([[v, -v] for v in (1.5, 0.1, -2.0, 0.9, 0.5, -0.2)])
    forces = tuple(np.array([v, v]) for v in (0.5, 1.0, 0.2))
    alone = batch[:, :1].copy()
    for _ in range(3000):
        batch = plant.rk4_batch_step(k2, batch, forces, 1e-3)
        alone = plant.rk4_batch_step(k1, alone, tuple(f[:1] for f in forces), 1e-3)
        assert alone.shape == (6, 1)
    assert float(alone[0][0]) == pytest.approx(math.pi / 2)  # on the floor
    assert alone[:, 0].tolist() == batch[:, 0].tolist()


def numpy_sin_is_libm(x: np.ndarray) -> bool:
    """numpy's sin and cos on these values are the C library's (no SIMD kernel of its own)."""
    return np.sin(x).tolist() == [math.sin(v) for v in x] and np.cos(x).tolist() == [
        math.cos(v) for v in x
    ]


@pytest.mark.parametrize("per_run_plant", [False, True])
def test_the_compiled_step_is_the_numpy_rows_formula(robot, per_run_plant):
    """rk4_batch_step (compiled, run by run) == _rk4 of accel_rows then floor_rows on numpy
    arrays: the same bits where numpy's sin/cos are libm's, as on x86-64 without AVX-512
    (within 1e-12 elsewhere). Runs in the air, into the floor, on it, and diverged ones."""
    rng = np.random.default_rng(5)
    n = 400
    robots = [robot.scaled({"m1": f, "l2": 2.0 - f}) for f in rng.uniform(0.9, 1.1, n)]
    k = plant.plant_constants(robots) if per_run_plant else plant.plant_constants(robot)
    x = np.stack([rng.normal(0.0, s, n) for s in (1.0, 3.0, 2.0, 5.0, 5.0, 5.0)])
    x[0, : n // 2] = np.sign(x[0, : n // 2]) * (plant.FLOOR_Q1_RAD - rng.uniform(0, 1e-3, n // 2))
    x[:, -3] = np.nan
    x[3, -2] = np.inf
    x[4, -1] = np.nan
    f = tuple(rng.normal(0.0, 3.0, n) for _ in range(3))
    h = 2e-3
    got = plant.rk4_batch_step(k, x, f, h)
    with np.errstate(invalid="ignore"):  # the diverged runs
        want = np.stack(plant.floor_rows(k, plant._rk4(model_lean.accel_rows, k, list(x), f, h)))
    on_floor = np.abs(got[0]) == plant.FLOOR_Q1_RAD
    assert 50 < np.sum(on_floor) < n - 50  # both cases are there
    if numpy_sin_is_libm(np.concatenate([x[0], x[0] + x[2]])[: n - 3]):
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert np.isnan(got[:, -3]).all() and not np.isfinite(got[:, -2:]).all(axis=0).any()


def test_without_numba_a_batched_step_is_one_clear_error(monkeypatch, robot):
    """A machine without numba: the first batched step names what to install (the CLI
    prints a WheelarmError as one line), and nothing half-compiled is kept."""
    import builtins
    import sys

    from wheelarm_control.errors import WheelarmError
    from wheelarm_sim import plant_kernel

    real_import = builtins.__import__

    def no_numba(name, *args, **kwargs):
        if name == "numba" or name.startswith("numba."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(plant_kernel, "_kernel", None)
    monkeypatch.delitem(sys.modules, "numba", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_numba)
    k = plant.plant_constants(robot)
    with pytest.raises(WheelarmError, match=r"^numba is not installed.*python3-numba"):
        plant.rk4_batch_step(k, np.zeros((6, 2)), (0.0, 0.0, 0.0), 1e-3)
    assert plant_kernel._kernel is None


def test_the_compiled_step_caches_by_its_sources_and_runs_without_a_cache(tmp_path, monkeypatch):
    """The cache directory is named by the kernel's sources (a change to them is a new
    one); where it cannot be made (a file in its place), there is none, and no error."""
    import numba

    from wheelarm_sim import plant_kernel

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    made = plant_kernel._cache_dir(numba)
    assert made is not None and made.is_dir() and made.parent == tmp_path / "cache" / "wheelarm"
    assert made.name.startswith("numba-") and plant_kernel._cache_dir(numba) == made
    monkeypatch.setattr(plant_kernel, "_SOURCES", (*plant_kernel._SOURCES, "errors.py"))
    assert plant_kernel._cache_dir(numba) not in (None, made)  # other sources, other cache
    monkeypatch.undo()
    monkeypatch.setattr(numba, "__version__", "0.0.test")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert plant_kernel._cache_dir(numba) not in (None, made)  # another numba, too
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file"))
    assert plant_kernel._cache_dir(numba) is None
