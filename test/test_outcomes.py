"""Outcomes that cannot be misread: the floor, the verdict and its exit code, the figure.

The plant has a floor (the body stops at |q1| = 90 deg, wheelarm_control.floor); a body
that lifted off and comes back to it fell. Every tool ends with one verdict line
(wheelarm_control.metrics.verdict) and exits with its code; the figures draw no
controller signal in FAULT.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelarm_control import metrics
from wheelarm_control.floor import FLOOR_Q1_RAD, LIFT_OFF_RAD, fell_index, floor_q1_rad
from wheelarm_control.model import model_constants
from wheelarm_sim import plant
from wheelarm_sim.closed_loop import closed_loop

HALF_PI = math.pi / 2


def falling_state() -> tuple[float, ...]:
    """The body at 60 deg, falling forward at 2 rad/s, arms at -30 deg: it hits the floor."""
    return (math.radians(60.0), 0.3, math.radians(-30.0), 2.0, 0.5, -0.4)


# ---------------------------------------------------------------- the floor


def test_the_floor_angle_is_the_start_pose(robot):
    assert floor_q1_rad(robot) == FLOOR_Q1_RAD == HALF_PI
    assert plant.initial_state(math.radians(-120.0))[0] == FLOOR_Q1_RAD


def test_a_falling_body_stops_on_the_floor_scalar(robot):
    k = model_constants(robot)
    x = falling_state()
    q1_max = 0.0
    for _ in range(200):  # 0.2 s at zero current: gravity, then the floor
        x = plant.rk4_step(k, x, (0.0, 0.0), 1e-3)
        q1_max = max(q1_max, x[0])
    assert q1_max == FLOOR_Q1_RAD  # reached, never passed (the old plant went on past 90 deg)
    assert x[0] == FLOOR_Q1_RAD and x[3] == 0.0  # lying on it, at rest in pitch
    assert all(math.isfinite(v) for v in x)


def test_the_floor_stops_a_backward_fall_too(robot):
    k = model_constants(robot)
    x = (math.radians(-70.0), 0.0, 0.0, -2.0, 0.0, 0.0)
    x = plant.rk4_steps(k, x, (0.0, 0.0), 1e-3, 300)
    assert x[0] == -FLOOR_Q1_RAD and x[3] == 0.0


def test_the_floor_impulse_keeps_the_generalised_momentum_off_q1(robot):
    """Frictionless contact: the impulse acts on the q1 row only, so rows 2 and 3 of M dq
    (the wheel's and the arm's momentum) are the same before and after the stop."""
    from wheelarm_control import model

    k = model_constants(robot)
    before = (HALF_PI + 1e-4, 0.0, math.radians(-40.0), 1.5, 0.7, -0.3)
    after = plant.floor_lean(k, before)
    assert after[0] == HALF_PI and after[3] == 0.0
    m_after = model.M(robot, np.array([after[0], 0.0, after[2]]))
    m_before = model.M(robot, np.array([after[0], 0.0, before[2]]))
    p_before = m_before @ np.array(before[3:])
    p_after = m_after @ np.array(after[3:])
    np.testing.assert_allclose(p_after[1:], p_before[1:], rtol=1e-12, atol=1e-12)


def test_scalar_and_batched_floor_agree(robot):
    k = model_constants(robot)
    starts = [
        falling_state(),
        (math.radians(-70.0), 0.0, 0.1, -2.0, 0.3, 0.2),
        (0.1, 0.0, 0.0, 0.0, 0.0, 0.0),  # upright-ish: never touches
        (HALF_PI, 0.0, math.radians(-120.0), 0.0, 0.0, 0.0),  # lying: stays
    ]
    u = np.array([[0.5, -1.0], [0.0, 0.0], [0.2, 0.1], [0.0, 0.0]])
    rows = [np.array([s[j] for s in starts]) for j in range(6)]
    f = plant.generalised_forces(k, u[:, 0], u[:, 1], 0.0)
    for _ in range(300):
        rows = plant.rk4_batch_step(k, rows, f, 1e-3)
    batch = np.stack(rows, axis=-1)
    for i, s in enumerate(starts):
        one = plant.rk4_steps(k, s, tuple(u[i]), 1e-3, 300)
        np.testing.assert_allclose(batch[i], one, rtol=1e-10, atol=1e-12)
    assert np.all(np.abs(batch[:, 0]) <= FLOOR_Q1_RAD)
    assert batch[0, 0] == FLOOR_Q1_RAD and batch[1, 0] == -FLOOR_Q1_RAD


def test_open_loop_integrate_has_the_floor(robot):
    x = plant.integrate(robot, np.array([falling_state()]), np.zeros((1, 2)), 0.3)
    assert x[0, 0] == FLOOR_Q1_RAD


def test_fell_index_needs_a_lift_off_first():
    lying = np.full(10, HALF_PI)
    assert fell_index(lying) is None  # never lifted: a stall on the floor is no fall
    barely = np.array([HALF_PI, HALF_PI - 0.5 * LIFT_OFF_RAD, HALF_PI])
    assert fell_index(barely) is None
    fall = np.array([HALF_PI, 1.0, 0.5, 1.2, HALF_PI, HALF_PI])
    assert fell_index(fall) == 4
    assert fell_index(np.array([HALF_PI, 0.3, -HALF_PI])) == 2


#: The plant of config/simulator_mismatch.yaml (the paper's design falls with it).
MISMATCH = {
    "m1": 1.08, "m3": 0.95, "J1": 1.06, "r": 1.03, "l1": 0.96,
    "n1": 0.92, "n2": 0.95, "Kt1": 0.92, "Kt2": 0.95,
}  # fmt: skip


def test_the_closed_loop_reports_a_fall(cfg, robot):
    """The mismatched plant: the SMC lifts the body to about 24 deg, it falls back (0.88 s)."""
    x0 = plant.initial_state(np.radians([-120.0, -120.0]))
    res = closed_loop(cfg, x0, 3.0, plant_robots=[robot, robot.scaled(MISMATCH)])
    assert not res.fell[0] and math.isnan(res.fell_time_s[0])
    assert res.fell[1] and 0.5 < res.fell_time_s[1] < 1.5
    assert np.all(np.abs(res.final_x[:, 0]) <= FLOOR_Q1_RAD)


def test_the_monte_carlo_outcome_of_a_fall_is_fell(cfg, robot):
    from wheelarm_control.outcome import Outcome, SuccessCriterion, evaluate

    x0 = plant.initial_state(np.radians([-120.0]))
    res = closed_loop(cfg, x0, 3.0, plant_robots=[robot.scaled(MISMATCH)])
    out = evaluate(
        res.final_x, res.clipped_ticks, res.faulted, SuccessCriterion(), res.nonfinite, res.fell
    )
    assert out[0] == Outcome.FELL


# ---------------------------------------------------------------- the verdict


def series(q1: list[float], *, q3: float = 0.0, dq2: float = 0.0, dt: float = 0.1):
    n = len(q1)
    t = np.arange(n) * dt
    q = np.column_stack([q1, np.zeros(n), np.full(n, q3)])
    dq = np.column_stack([np.zeros(n), np.full(n, dq2), np.zeros(n)])
    return t, q, dq


def test_verdict_upright_at_the_settle_time():
    t, q, dq = series([HALF_PI, 1.0, 0.3, 0.05, 0.001, 0.0005, 0.0])
    v = metrics.verdict(t, q, dq)
    assert (v.outcome, v.exit_code) == ("upright", 0)
    assert v.t_s == pytest.approx(0.4)
    assert v.t_s == metrics.settle_time(t, q, dq)
    assert v.line().startswith("verdict: upright at 0.40 s")


def test_verdict_fell_names_the_time_and_a_later_fault():
    t, q, dq = series([HALF_PI, 1.0, 0.5, 1.2, HALF_PI, HALF_PI])
    v = metrics.verdict(t, q, dq, fault_time_s=0.5, fault_reason="|q1| too large")
    assert (v.outcome, v.exit_code) == ("fell", 3)
    assert v.t_s == pytest.approx(0.4)
    assert "floor" in v.reason and "FAULT at 0.50 s: |q1| too large" in v.reason
    assert v.line().startswith("verdict: fell at 0.40 s: ")


def test_verdict_fault_first_then_fall():
    t, q, dq = series([HALF_PI, 1.0, 0.5, 1.2, HALF_PI, HALF_PI])
    v = metrics.verdict(t, q, dq, fault_time_s=0.2, fault_reason="det B near zero")
    assert (v.outcome, v.exit_code, v.t_s) == ("fault", 4, 0.2)
    assert v.reason.startswith("det B near zero") and "fell to the floor at 0.40 s" in v.reason


def test_verdict_over_current_and_not_upright():
    t, q, dq = series([HALF_PI, 1.0, 0.5, 0.3])
    over = metrics.verdict(t, q, dq, clipped=7)
    assert (over.outcome, over.exit_code) == ("over-current", 5)
    assert over.t_s == pytest.approx(0.3) and "7 control periods" in over.reason
    still = metrics.verdict(t, q, dq)
    assert (still.outcome, still.exit_code) == ("not upright", 6)
    assert "q1 17.19 deg" in still.reason


def test_verdict_a_non_finite_state_is_a_fault():
    t, q, dq = series([HALF_PI, 1.0, 0.5, 0.3])
    q[2, 0] = np.nan
    v = metrics.verdict(t, q, dq)
    assert (v.outcome, v.t_s) == ("fault", pytest.approx(0.2)) and "non-finite" in v.reason


def test_every_verdict_but_upright_exits_non_zero():
    assert metrics.EXIT_CODES["upright"] == 0
    codes = [c for k, c in metrics.EXIT_CODES.items() if k != "upright"]
    assert all(c not in (0, 1, 2) for c in codes) and len(set(codes)) == len(codes)


# ---------------------------------------------------------------- wheelarm simulate


def run_simulate(capsys, tmp_path, *args):
    from wheelarm_tools.cli import main

    code = main(["simulate", *args, "--out", str(tmp_path), "--force"])
    return code, capsys.readouterr().out.strip().splitlines()


def test_simulate_upright_exits_0_with_the_verdict_last(capsys, tmp_path):
    code, lines = run_simulate(capsys, tmp_path, "--q3-0", "-120")
    assert code == 0
    assert lines[-1].startswith("verdict: upright at 4.")  # 4.47 s: the one settle time


def test_simulate_a_fall_exits_3_and_says_fell(capsys, tmp_path):
    """q3(0) = 0 (arms down): the paper's SMC throws the body over and back to the floor."""
    code, lines = run_simulate(capsys, tmp_path, "--q3-0", "0", "--duration", "2")
    assert code == metrics.EXIT_CODES["fell"] == 3
    assert lines[-1].startswith("verdict: fell at 0.5")


def test_simulate_not_upright_at_the_end_exits_6(capsys, tmp_path):
    code, lines = run_simulate(capsys, tmp_path, "--q3-0", "-120", "--duration", "1")
    assert code == 6 and lines[-1].startswith("verdict: not upright at 1.00 s")


def test_simulate_json_carries_the_verdict_and_its_code(capsys, tmp_path):
    import json

    from wheelarm_tools.cli import main

    code = main(["simulate", "--q3-0", "0", "--duration", "2", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 3 and out["verdict"]["outcome"] == "fell" and out["verdict"]["exit_code"] == 3


def test_simulate_help_lists_the_exit_codes(capsys):
    from wheelarm_tools.cli import main

    assert main(["simulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "exit codes: 0 the robot ended upright" in text and "3 it fell" in text


def test_simulate_fault_reason_comes_from_the_mode_machine(cfg):
    """A FAULT in a SimResult is explained by the scalar supervisor at that sample."""
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_tools.cli import fault_of

    res = simulate(cfg, plant.initial_state(math.radians(-120.0)), 0.5)
    assert fault_of(cfg, res) == (pytest.approx(math.nan, nan_ok=True), "")
    k = 20
    q = res.q.copy()
    q[k, 0] = math.radians(120.0)  # beyond q1_limit (100 deg)
    mode = res.mode.copy()
    mode[k:] = 3
    t_s, reason = fault_of(cfg, res._replace(q=q, mode=mode))
    assert t_s == pytest.approx(res.t[k]) and "q1_limit" in reason


# ---------------------------------------------------------------- figures


def faulted_run():
    from types import SimpleNamespace

    n = 50
    t = np.arange(n) * 0.01
    mode = np.where(np.arange(n) < 30, 1, 3).astype(np.int8)
    s = np.full((n, 2), 0.1)
    return SimpleNamespace(
        t=t,
        q=np.zeros((n, 3)),
        u=np.ones((n, 2)),
        s=s,
        theta_g=np.full(n, 0.2),
        mode=mode,
    )


def test_the_figure_draws_no_controller_signal_in_fault():
    from wheelarm_tools import plots

    run = faulted_run()
    panels = plots.transformation_panels(run)
    for name in ("theta_g [deg]", "s1 [deg/s]", "s2 [deg/s]"):
        assert np.all(np.isfinite(panels[name][:30])), name
        assert np.all(np.isnan(panels[name][30:])), name  # stopped, not drawn at 0
    assert np.all(np.isfinite(panels["q1 [deg]"])) and np.all(panels["u1 (arm) [A]"] == 1.0)
    assert plots.fault_spans(run.t, run.mode) == [(pytest.approx(0.30), pytest.approx(0.49))]


def test_the_figure_with_a_fault_is_written(tmp_path):
    from wheelarm_tools import plots

    path = plots.plot_transformation([("run", faulted_run())], tmp_path / "f.png")
    assert path.stat().st_size > 10_000


def test_the_report_keeps_nan_where_the_controller_computed_none():
    """controller/state says NaN for theta_g, s1, s2 in FAULT: the report no longer zeros them."""
    from wheelarm_bag.series import StateSeries
    from wheelarm_tools.report import report_series

    n = 6
    nan = np.nan
    fields = {f: None for f in StateSeries._fields}
    fields.update(
        stamp_ns=np.arange(n, dtype=np.int64) * 10_000_000,
        mode=np.array([1, 1, 1, 3, 3, 3]),
        q=np.zeros((n, 3)),
        dq=np.zeros((n, 3)),
        u=np.zeros((n, 2)),
        s=np.array([[0.1, 0.1]] * 3 + [[nan, nan]] * 3),
        theta_g=np.array([0.2] * 3 + [nan] * 3),
    )
    rs = report_series(StateSeries(**fields), None)
    assert np.all(np.isnan(rs.theta_g[3:])) and np.all(np.isnan(rs.s[3:]))
