"""wheelarm trajopt: the optimal-control check of a start under the current limits.

The NLP's dynamics are the plant's (the casadi evaluation of the plant's kernel equals
the model's forward dynamics, its floor step equals the plant's); a way up it finds
stays within the limits, keeps the front wheels above the floor and, replayed open loop
through the project's plant, ends upright and at rest, where the LQR then holds it; a
plant whose arm drive cannot lift the body is reported as not found; the tool's user
errors are one line and exit 1.
"""

import math

import casadi as ca
import numpy as np
import pytest

from wheelarm_control import model
from wheelarm_control.floor import FLOOR_Q1_RAD, fell_index
from wheelarm_control.outcome import SuccessCriterion
from wheelarm_sim import plant
from wheelarm_sim import trajopt as tj
from wheelarm_tools.cli import main


def _fn(k, f):
    """A casadi Function (x, u) -> f(k, x, u) as one vector."""
    xs = ca.SX.sym("x", 6)
    us = ca.SX.sym("u", 2)
    out = f(k, [xs[i] for i in range(6)], [us[0], us[1]])
    return ca.Function("f", [xs, us], [ca.vertcat(*out)])


def test_casadi_accelerations_equal_the_model(robot):
    k = model.model_constants(robot)
    f = _fn(k, tj.accel_casadi)
    rng = np.random.default_rng(3)
    x = rng.uniform(-3.0, 3.0, (40, 6))
    u = rng.uniform(-12.0, 12.0, (40, 2))
    ref = model.forward_dynamics(robot, x[:, :3], x[:, 3:], u)
    got = np.array([np.asarray(f(x[i], u[i])).ravel() for i in range(40)])
    # the same formula in another order of operations: a few ulps of 1e3 rad/s^2
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-9)


def test_casadi_floor_step_equals_the_plants(robot):
    """On the floor (u = 0: gravity presses the body into it) one 1 ms step of the NLP is
    the plant's step with its floor projection."""
    k = model.model_constants(robot)
    xs = ca.SX.sym("x", 6)
    us = ca.SX.sym("u", 2)
    y, q1_pre, dq1_pre = tj.floor_step_casadi(k, [xs[i] for i in range(6)], [us[0], us[1]], 1e-3)
    f = ca.Function("g", [xs, us], [ca.vertcat(*y), q1_pre, dq1_pre])
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = [FLOOR_Q1_RAD, rng.uniform(-1, 1), rng.uniform(-3, 0), 0.0, *rng.uniform(-2, 2, 2)]
        u = rng.uniform(-0.5, 0.5, 2)
        got, a, b = (np.asarray(v, dtype=float).ravel() for v in f(x, u))
        assert a[0] > FLOOR_Q1_RAD and b[0] > 0.0  # the plant's branch "into the floor"
        ref = plant.rk4_steps(k, x, tuple(u), 1e-3, 1)
        np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-12)


@pytest.fixture(scope="module")
def found(robot):
    spec = tj.TrajoptSpec(robot, math.radians(-120.0), horizon_s=3.0, max_iter=300)
    return tj.find_way_up(spec, contact_ticks=[0])


def test_a_found_way_up_keeps_the_limits_and_its_replay_ends_upright(found, robot):
    assert found.found and found.converged
    spec = found.spec
    assert np.all(np.abs(found.u[:, 0]) <= spec.i_max_arm_a)
    assert np.all(np.abs(found.u[:, 1]) <= spec.i_max_wheel_a)
    # replay independently: the batched plant path, 10 x 1 ms per 10 ms tick
    k = model.model_constants(robot)
    rows = [np.array([v]) for v in plant.initial_state(spec.q3_0_rad)]
    q1 = [rows[0][0]]
    arm = [math.cos(rows[0][0] + rows[2][0])]
    for u1, u2 in found.u:
        f = plant.PlantOptions(i_max_arm_a=4.0, i_max_wheel_a=12.0).forces(
            k, np.array([[u1, u2]]), 0.0
        )
        for _ in range(10):
            rows = plant.rk4_batch_step(k, rows, f, 1e-3)
            q1.append(rows[0][0])
            arm.append(math.cos(rows[0][0] + rows[2][0]))
    final = np.array([r[0] for r in rows])
    assert SuccessCriterion().score(final) < 1.0  # upright and at rest, 1 deg, 1 deg/s
    assert fell_index(np.array(q1)) is None
    assert np.min(np.abs(q1)) < FLOOR_Q1_RAD - 0.5  # it did leave the floor
    assert min(arm) > -1e-6  # the front wheels never below the floor (cos(q1 + q3) >= 0)
    assert found.arm_clearance_m == pytest.approx(robot.L * min(arm), abs=1e-9)


def test_the_lqr_holds_a_found_way_up_within_the_limits(found, robot, ctrl):
    """The upright is unstable; the paper's LQR holds the end of the way up (to 8 s) with
    currents far inside the limits."""
    from wheelarm_control.lqr import lqr_gain

    k_lq = lqr_gain(robot, np.diag(ctrl.q_lq), np.diag(ctrl.r_lq))
    _, score, p1, p2, clipped = tj.hold(found.spec, found.x_replay[-1], k_lq, 5.0)
    assert score < 1.0 and not clipped and p1 < 1.0 and p2 < 1.0


def test_an_arm_drive_too_weak_to_lift_is_not_found(robot):
    """At 0.5 A the arm cannot even hold itself up (about 4.5 N m against about 17 N m of
    its own weight): no way up; the static check says so too."""
    spec = tj.TrajoptSpec(robot, math.radians(-120.0), i_max_arm_a=0.5, horizon_s=1.0,
                          max_iter=40)  # fmt: skip
    res = tj.find_way_up(spec, contact_ticks=[0])
    assert not res.found
    # and a proof of the narrower claim: from rest on the floor, in no arm pose
    assert tj.static_lift_off(robot, 0.5, 12.0)["liftable_q3_deg"] is None
    assert res.summary()["found"] is False and len(res.summary()["attempts"]) == 1


def test_the_static_lift_off_check_agrees_with_the_limits(robot):
    """Within the real limits the body can leave the floor from rest at q3 = -120 deg (the
    main job's start); with no current at all, from no arm angle."""
    ok = tj.static_lift_off(robot, 4.0, 12.0)["liftable_q3_deg"]
    assert ok is not None and ok[0] <= -120.0 <= ok[1]
    assert tj.static_lift_off(robot, 1e-9, 1e-9)["liftable_q3_deg"] is None


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["trajopt", "--q3-deg", "500"], "--q3-deg 500"),
        (["trajopt", "--factors", "n1=abc"], "--factors"),
        (["trajopt", "--factors", "nosuch=1.1"], "nosuch"),
        (["trajopt", "--horizon", "0"], "--horizon"),
        (["trajopt", "--i-max-arm", "-1"], "--i-max-arm"),
        (["trajopt", "--plant", "/nonexistent/robot.yaml"], "/nonexistent/robot.yaml"),
    ],
)
def test_user_errors_are_one_line_and_exit_1(argv, needle, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_the_tool_writes_its_json_and_figure(tmp_path, capsys):
    """A quick, hopeless case (0.5 A arm, 1 s): the files and the JSON say not found."""
    argv = ["trajopt", "--q3-deg", "-120", "--i-max-arm", "0.5", "--horizon", "1",
            "--contact-s", "0", "--max-iter", "20", "--out", str(tmp_path), "--json"]  # fmt: skip
    assert main(argv) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["found"] == 0 and out["starts"] == 1 and out["i_max_arm_a"] == 0.5
    assert json.loads((tmp_path / "trajopt.json").read_text())["results"][0]["found"] is False
    assert (tmp_path / "trajopt.png").stat().st_size > 1000
