"""wheelarm worstcase, simulate --plant, the drive effects and the LQR's integral action.

The worst corner of the box is at most the study's mean (a relative claim: no figure
that one rounding can flip); the tools' user errors are one line on stderr and exit 1;
the drive effects reach the plant; the integral of q3 in the LQR brings the arm back in
line under a constant body torque, where the body then leans as the physics demands.
"""

import math

import numpy as np
import pytest
import yaml

from conftest import CONFIG_DIR
from wheelarm_control.controller_config import make_config
from wheelarm_control.lqr_integral import lean_per_torque_rad, lqr_integral_gain
from wheelarm_control.params import load_controller_params
from wheelarm_control.supervisor import (
    initial_batch_state,
    initial_state,
    step,
    step_batch,
)
from wheelarm_sim.closed_loop import closed_loop
from wheelarm_sim.drives import DriveEffects
from wheelarm_sim.plant import initial_state as start
from wheelarm_tools.cli import main


@pytest.fixture(scope="module")
def robust():
    return load_controller_params(CONFIG_DIR / "controller_robust.yaml")


def test_worstcase_finds_a_corner_no_better_than_the_mean(robot, robust):
    from wheelarm_tools.worstcase import WorstSpec, worst_case

    spec = WorstSpec(
        robot,
        robust,
        params=("n1", "Kt1", "m1", "l1"),
        q3_0_deg=(-130.0,),
        draws=1,
        duration_s=10.0,  # the corner's over-current comes at the lift, in the first 2 s
        sensors=None,  # the corner fails on the true state too
    )
    res = worst_case(spec, iterations=0, n_final=1, n_mean=16)
    assert len(res.corners) == 16
    assert res.worst.success <= res.mean_success
    assert res.worst.success <= min(p.success for p in res.corners)
    # the corner (n1 = Kt1 = 0.9, m1 = l1 = 1.1) is among the corners and fails
    named = [p for p in res.corners if p.factors == {"n1": 0.9, "Kt1": 0.9, "m1": 1.1, "l1": 1.1}]
    assert len(named) == 1 and named[0].success <= res.mean_success
    s = res.summary()
    assert s["worst"]["worst_q3_0_deg"] == -130.0 and s["corners"] == 16


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["worstcase", "--params", "n1,foo"], "unknown: foo"),
        (["worstcase", "--mismatch", "0"], "--mismatch"),
        (["worstcase", "--draws", "0"], "--draws"),
        (["worstcase", "--q3-0", "10"], "q3_0_deg"),
        (["simulate", "--plant", "/nonexistent/robot.yaml"], "/nonexistent/robot.yaml"),
        (["simulate", "--friction", "1,2"], "--friction"),
        (["simulate", "--delay-ticks", "-1"], "--delay-ticks"),
        (["robustness", "--current-lag-ms", "-3"], "--current-lag-ms"),
        (["simulate", "--body-torque", "1", "--physics", "mujoco"], "only with --physics model"),
    ],
)
def test_user_errors_are_one_line_and_exit_1(argv, needle, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_simulate_plant_runs_on_the_other_robot_file(tmp_path, capsys):
    """The paper's design is upright on its model and falls on a weaker arm drive."""
    data = yaml.safe_load((CONFIG_DIR / "robot.yaml").read_text())
    data["n1"] *= 0.85
    plant = tmp_path / "weak_arm.yaml"
    plant.write_text(yaml.safe_dump(data))
    out = tmp_path / "runs"
    code = main(["simulate", "--plant", str(plant), "--duration", "6", "--out", str(out)])
    verdict = capsys.readouterr().out.strip().splitlines()[-1]
    assert code != 0 and "upright" not in verdict.split(":")[0], verdict


def test_drive_effects_reach_the_plant(robot, robust):
    cfg = make_config(robot, robust)
    x0 = start(np.radians([-120.0]))
    base = closed_loop(cfg, x0, 2.0, record_every=1)
    for e in (
        DriveEffects(delay_ticks=1),
        DriveEffects(current_lag_s=0.01),
        DriveEffects(friction_arm_viscous_nm_s=1.0, friction_wheel_coulomb_nm=0.5),
        DriveEffects(body_torque_nm=2.0),
    ):
        r = closed_loop(cfg, x0, 2.0, record_every=1, effects=e)
        assert np.max(np.abs(r.x - base.x)) > 1e-3, e
    with pytest.raises(Exception, match="delay_ticks"):
        DriveEffects(delay_ticks=-1)


def test_integral_weight_zero_is_the_plain_lqr_bit_for_bit(robot, robust):
    from wheelarm_control.lqr import lqr_gain

    K, K_z = lqr_integral_gain(robot, np.diag(robust.q_lq), np.diag(robust.r_lq), 0.0)
    assert np.array_equal(K, lqr_gain(robot, np.diag(robust.q_lq), np.diag(robust.r_lq)))
    assert not np.any(K_z)
    assert make_config(robot, robust).K_z == (0.0, 0.0)


def test_integral_is_carried_alike_by_the_scalar_and_batched_mode_machine(robot, robust):
    cfg = make_config(robot, robust.replace(lqr_q3_integral_weight=40.0))
    g = np.random.default_rng(4)
    xs = g.normal(0.0, 0.02, (30, 6))
    xs[0] = 0.0  # switches to LQR at once
    st, bst = initial_state(), initial_batch_state(1)
    from wheelarm_control.supervisor import Mode, SupervisorState

    st = SupervisorState(Mode.SMC)
    for k, x in enumerate(xs):
        out = step(cfg, st, tuple(x), 0.01 * k)
        bout = step_batch(cfg, bst, x[None, :], 0.01 * k)
        np.testing.assert_allclose(bout.u[0], out.u_a, rtol=1e-12, atol=1e-12)
        st, bst = out.state, bout.state
    assert st.mode == Mode.LQR and st.law_z and st.law_z[0] != 0.0


def test_integral_action_rejects_a_constant_body_torque(robot, robust):
    """1 N m from t = 0, nominal plant, true state: without the integral the arm stays
    3.7 deg off (measured); with it both angles are within 1 deg at 15 s, and by 30 s the
    arm is in line and the body leans as the statics demand (0.83 deg)."""
    x0 = start(np.radians([-120.0]))
    tau = DriveEffects(body_torque_nm=1.0)
    plain = closed_loop(make_config(robot, robust), x0, 15.0, effects=tau).final_x[0]
    assert abs(math.degrees(plain[2])) > 2.0
    cfg = make_config(robot, robust.replace(lqr_q3_integral_weight=40.0))
    r = closed_loop(cfg, x0, 30.0, effects=tau, record_every=100)
    at15 = r.x[0, int(np.argmin(np.abs(r.t - 15.0)))]
    assert abs(math.degrees(at15[0])) < 1.0 and abs(math.degrees(at15[2])) < 1.0
    end = r.x[0, -1]
    assert abs(math.degrees(end[2])) < 0.1
    assert math.degrees(end[0]) == pytest.approx(
        math.degrees(lean_per_torque_rad(robot, 1.0)), abs=0.1
    )
    assert not r.faulted[0] and not r.fell[0]
