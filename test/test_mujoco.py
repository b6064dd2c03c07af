"""The robot in MuJoCo: the generated MJCF (wheelarm_sim.mjcf), its state mapping, and
the MuJoCo plant (wheelarm_sim.mujoco_plant) against the numpy model (issue 22)."""

from __future__ import annotations

import math
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # as mujoco_plant: the backend is chosen at import
import mujoco
import numpy as np
import pytest
import yaml

from wheelarm_control import model
from wheelarm_control.errors import ParamError
from wheelarm_control.params import ControllerParams, load_robot_params
from wheelarm_control.share import config_file
from wheelarm_sim.mjcf import JOINTS, MjcfOptions, joint_state, project_state, robot_mjcf
from wheelarm_tools.cli import main

DEG = math.pi / 180.0
ROBOT = load_robot_params(config_file("robot.yaml"))
# a robot unlike the reference one in every value the model takes from the file
OTHER = ROBOT.scaled(
    {"m1": 1.3, "m2": 0.8, "m3": 1.5, "m4": 0.7, "J1": 1.2, "J2": 0.9, "J3": 1.4, "J4": 0.6,
     "r": 0.9, "l1": 1.1, "l2": 0.8, "L": 1.2, "n1": 0.5, "Kt1": 1.3, "n2": 2.0, "Kt2": 0.7}
)  # fmt: skip


def _load(robot=ROBOT, options=None):
    m = mujoco.MjModel.from_xml_string(robot_mjcf(robot, options))
    return m, mujoco.MjData(m)


def _set(m, d, pos, vel=None):
    for n in JOINTS:
        d.qpos[m.joint(n).qposadr[0]] = pos[n]
        d.qvel[m.joint(n).dofadr[0]] = 0.0 if vel is None else vel[n]


@pytest.mark.parametrize("robot", [ROBOT, OTHER], ids=["reference", "other"])
def test_masses_inertias_and_lengths_are_the_files(robot):
    ctrl = ControllerParams.defaults()
    m, _ = _load(robot, MjcfOptions.from_controller(ctrl))
    assert m.nq == m.nv == len(JOINTS) and [m.joint(i).name for i in range(m.njnt)] == list(JOINTS)
    parts = {
        "body": (robot.m1, robot.J1, robot.l1),
        "wheel_left": (robot.m2, robot.J2, 0.0),
        "wheel_right": (robot.m2, robot.J2, 0.0),
        "arm_left": (robot.m3, robot.J3, robot.l2),
        "arm_right": (robot.m3, robot.J3, robot.l2),
        "front_left": (robot.m4, robot.J4, 0.0),
        "front_right": (robot.m4, robot.J4, 0.0),
    }
    for name, (mass, j_yy, cog) in parts.items():
        b = m.body(name)
        assert b.mass[0] == pytest.approx(mass, rel=1e-12), name
        assert b.inertia[1] == pytest.approx(j_yy, rel=1e-12), name  # about the axle axis +y
        assert b.ipos[2] == pytest.approx(cog, abs=1e-12) and b.ipos[0] == 0.0, name
    total = robot.m1 + 2.0 * (robot.m2 + robot.m3 + robot.m4)
    assert sum(m.body_mass) == pytest.approx(total, rel=1e-12)  # the world body has none
    assert m.body("front_left").pos[2] == pytest.approx(robot.L, rel=1e-12)
    assert m.body("body").pos[2] == pytest.approx(robot.r, rel=1e-12)  # axle at wheel height
    for g in ("wheel_left", "front_right"):
        assert m.geom(g).size[0] == pytest.approx(robot.r, rel=1e-12)
    assert m.opt.gravity[2] == pytest.approx(-robot.g)
    for name, gear, i_max in (
        ("arm_left", robot.n1 * robot.Kt1, ctrl.i_max_arm_a),
        ("wheel_right", robot.n2 * robot.Kt2, ctrl.i_max_wheel_a),
    ):
        a = m.actuator(name)
        assert a.gear[0] == pytest.approx(gear, rel=1e-12)
        np.testing.assert_allclose(a.ctrlrange, [-i_max, i_max])


def test_a_known_pose_maps_to_the_expected_q():
    m, d = _load()
    r = ROBOT.r
    pos = dict.fromkeys(JOINTS, 0.0)
    pos.update(
        base_x=0.4, pitch=0.3, wheel_left=0.5, wheel_right=0.7, arm_left=-1.0, arm_right=-1.2
    )
    vel = dict.fromkeys(JOINTS, 0.0)
    vel.update(pitch=-0.2, wheel_left=1.0, wheel_right=2.0, arm_left=0.4, arm_right=0.6)
    x = project_state(pos, vel)
    np.testing.assert_allclose(x, [0.3, 0.3 + 0.6, -1.1, -0.2, -0.2 + 1.5, 0.5], atol=1e-15)
    # the conventions: q1 > 0 tips the body's z axis towards +x; the arm at q1 + q3 from
    # the vertical, the COGs and the front axle where Eq. (1) puts them
    _set(m, d, pos)
    mujoco.mj_kinematics(m, d)
    q1, q3 = 0.3, -1.0  # the left arm
    x0 = 0.4
    np.testing.assert_allclose(
        d.body("body").xipos[[0, 2]],
        [x0 + ROBOT.l1 * math.sin(q1), r + ROBOT.l1 * math.cos(q1)],
        atol=1e-12,
    )
    np.testing.assert_allclose(
        d.body("arm_left").xipos[[0, 2]],
        [x0 + ROBOT.l2 * math.sin(q1 + q3), r + ROBOT.l2 * math.cos(q1 + q3)],
        atol=1e-12,
    )
    np.testing.assert_allclose(
        d.body("front_left").xpos[[0, 2]],
        [x0 + ROBOT.L * math.sin(q1 + q3), r + ROBOT.L * math.cos(q1 + q3)],
        atol=1e-12,
    )
    # and back: the project's state -> joints -> the same state
    x = (math.pi / 2, 1.0, -120.0 * DEG, 0.1, -0.3, 0.2)
    p, v = joint_state(x, r)
    np.testing.assert_allclose(project_state(p, v), x, atol=1e-15)
    assert p["base_x"] == pytest.approx(r * 1.0) and v["base_x"] == pytest.approx(r * -0.3)
    assert p["front_left"] + p["arm_left"] == pytest.approx(p["wheel_left"])  # on the belt


@pytest.mark.parametrize("drives", ["paper", "physical"])
def test_idealised_accelerations_are_those_of_eq_1(drives):
    """MuJoCo's forward dynamics = M^-1 (E u - C - G) of Eq. (1) at random states and
    currents (exact rolling and belt: soft equality constraints of impedance 0.9999,
    so 1e-4 of the constraint forces leaks: tolerance 1e-3 of the acceleration scale).
    ``physical`` has E = [[0, -E2], [0, E2], [E1, 0]] (each motor between its parts)."""
    rng = np.random.default_rng(3)
    E1, E2 = 2 * OTHER.n1 * OTHER.Kt1, 2 * OTHER.n2 * OTHER.Kt2
    E = model.E(OTHER) if drives == "paper" else np.array([[0, -E2], [0, E2], [E1, 0]])
    m, d = _load(OTHER, MjcfOptions.idealised(drives=drives))
    ids = [m.actuator(n).id for n in ("arm_left", "arm_right", "wheel_left", "wheel_right")]
    for _ in range(20):
        q = rng.uniform([-math.pi, -10, -math.pi], [math.pi, 10, math.pi])
        dq = rng.uniform(-3, 3, 3)
        u = rng.uniform(-5, 5, 2)
        p, v = joint_state((*q, *dq), OTHER.r)
        _set(m, d, p, v)
        d.ctrl[ids] = [u[0], u[0], u[1], u[1]]
        mujoco.mj_forward(m, d)
        a = {n: d.qacc[m.joint(n).dofadr[0]] for n in JOINTS}
        got = project_state(p, a)[3:]  # accelerations map as the rates do
        M, C, G = model.M(OTHER, q), model.C(OTHER, q, dq), model.G(OTHER, q)
        want = np.linalg.solve(M, E @ u - C - G)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-3 * max(1.0, np.abs(want).max()))


def test_the_four_wheeled_start_rests_on_the_floor():
    """Zero current from (q1, q3) = (90, -120) deg: the body lies on the floor and stays
    there (the axle at wheel height, a few mm of contact softness); the unpowered arms
    fall back until their front wheels rest on the floor behind, at q1 + q3 = -90 deg."""
    from wheelarm_sim.mujoco_plant import MujocoPlant

    plant = MujocoPlant(ROBOT, MjcfOptions())
    plant.reset((math.pi / 2, 0.0, -120.0 * DEG, 0.0, 0.0, 0.0))
    plant.step(1000)
    q1, _q2, q3, dq1, _dq2, dq3 = plant.x
    x_m, z_m = plant.base_xz
    assert abs(q1 - math.pi / 2) < 1.0 * DEG and abs(q3 + 180.0 * DEG) < 1.0 * DEG
    assert abs(dq1) < 0.01 and abs(dq3) < 0.01
    assert abs(x_m) < 0.005 and -0.01 < z_m <= 0.0
    # without the body's contact the model has nothing to hold it: it falls past 90 deg
    free = MujocoPlant(ROBOT, MjcfOptions(body_contact=False))
    free.reset((math.pi / 2, 0.0, -120.0 * DEG, 0.0, 0.0, 0.0))
    free.step(300)
    assert free.x[0] > math.pi / 2 + 5.0 * DEG


def test_options_are_checked():
    with pytest.raises(ParamError, match="drives"):
        MjcfOptions(drives="ideal")  # type: ignore[arg-type]
    with pytest.raises(ParamError, match="friction"):
        MjcfOptions(friction=0.0)
    with pytest.raises(ParamError, match="i_max_arm_a"):
        MjcfOptions(i_max_arm_a=-1.0)
    with pytest.raises(ParamError, match="body_friction"):
        MjcfOptions(body_friction=-0.1)


def test_cli_writes_a_loadable_file_and_refuses_to_replace_it(tmp_path: Path, capsys):
    out = tmp_path / "robot.xml"
    robot = tmp_path / "robot.yaml"
    robot.write_text(yaml.safe_dump(OTHER.to_mapping()))
    assert main(["mjcf", "--out", str(out), "--robot", str(robot)]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.body("body").mass[0] == pytest.approx(OTHER.m1)
    capsys.readouterr()
    assert main(["mjcf", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("wheelarm mjcf: error: ") and "exists already" in err
    assert err.count("\n") == 1
    assert main(["mjcf", "--out", str(out), "--force", "--drives", "physical"]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.body("body").mass[0] == pytest.approx(ROBOT.m1) and m.ntendon == 2  # belts only
    assert main(["mjcf", "--out", str(tmp_path / "x.xml"), "--friction", "0"]) == 1
    assert main(["mjcf", "--out", str(tmp_path / "x.xml"), "--drives", "magic"]) == 2


# ------------------------------------------------------------------ step 2: the two engines agree


@pytest.fixture(scope="module")
def numpy_run():
    """The oracle: the numpy model's closed loop (1 kHz RK4, 100 Hz controller on the true
    state), the paper's design from q3(0) = -120 deg."""
    from wheelarm_control.controller_config import make_config
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state

    cfg = make_config(ROBOT, ControllerParams.defaults())
    x0 = initial_state(-120.0 * DEG)
    return cfg, tuple(x0), simulate(cfg, x0, 10.0, rate_hz=100.0)


def _figures(res):
    from wheelarm_control import metrics

    m = metrics.transformation_metrics(res.t, res.q, res.dq, res.u, res.mode, r_m=ROBOT.r)
    return m.to_json()


@pytest.mark.parametrize("rolling", ["constraint", "contact"])
def test_idealised_mujoco_reproduces_the_numpy_run(numpy_run, rolling):
    """No body or front-wheel contact, no joint friction, the paper's drives: MuJoCo (RK4,
    1 ms) in closed loop with the paper's design reproduces the numpy model's run. The
    tolerances of issue 22: largest wheel angle 2 %, switch to LQR 0.05 s, peak currents
    5 %. Measured: 212.8205 (exact rolling) and 212.8224 (friction contact) vs 212.8205
    deg, 3.29 vs 3.29 s, the peaks equal to 1e-9 A (both at t = 0, the same state); the
    trajectories differ by at most 0.025 deg (exact rolling: soft equality constraints)
    and 0.019 deg (contact: the wheels sink ~1 mm), so 0.1 deg bounds them."""
    from wheelarm_sim import mujoco_plant

    cfg, x0, ref = numpy_run
    opts = MjcfOptions.idealised(rolling=rolling, friction=1.0)
    res = mujoco_plant.simulate(cfg, x0, 10.0, options=opts)
    want, got = _figures(ref), _figures(res)
    assert got["max_wheel_angle_deg"] == pytest.approx(want["max_wheel_angle_deg"], rel=0.02)
    assert abs(got["switch_time_s"] - want["switch_time_s"]) <= 0.05
    assert got["peak_arm_current_a"] == pytest.approx(want["peak_arm_current_a"], rel=0.05)
    assert got["peak_wheel_current_a"] == pytest.approx(want["peak_wheel_current_a"], rel=0.05)
    dq = np.degrees(np.abs(res.q - ref.q).max(axis=0))
    assert dq.max() < 0.1
    assert res.mode[-1] == 2 and abs(res.q[-1, 0]) < 0.01 * DEG  # upright, in LQR


def test_physical_drives_fall(numpy_run):
    """With each motor between the parts it joins (E = [[0, -E2], [0, E2], [E1, 0]]) the
    paper's controller, designed on E as printed, does not stand the robot up: it faults
    on |q1| > 100 deg (numpy with that E: at 1.47 s). MuJoCo says the same."""
    from wheelarm_sim import mujoco_plant

    cfg, x0, _ = numpy_run
    ctrl = cfg.ctrl
    opts = MjcfOptions.idealised(
        drives="physical", i_max_arm_a=ctrl.i_max_arm_a, i_max_wheel_a=ctrl.i_max_wheel_a
    )
    res = mujoco_plant.simulate(cfg, x0, 3.0, options=opts)
    assert res.mode[-1] == 3 and np.isnan(res.switch_time_s)


# ------------------------------------------------------------------ step 3: physics: mujoco


def _sim_run(physics: str):
    from wheelarm_sim.sim_params import SimulatorParams
    from wheelarm_sim.sim_run import SimConfig, SimRun

    values = {**SimulatorParams.defaults().to_mapping(), "physics": physics}
    values["mujoco_integrator"] = "RK4"  # as the model's plant
    cfg = SimConfig.from_params(SimulatorParams.from_mapping(values))

    def ignore(*_a) -> None:
        return None

    run = SimRun(cfg, 0, on_imu=ignore, on_gyro=ignore, on_joints=ignore, on_true=ignore)
    run.start()
    return run


def test_physics_parameter_is_checked():
    from wheelarm_sim.sim_params import SimulatorParams

    assert SimulatorParams.defaults().physics == "model"
    values = {**SimulatorParams.defaults().to_mapping(), "physics": "bullet"}
    with pytest.raises(ParamError, match=r"simulator\.physics = 'bullet': must be one of model"):
        SimulatorParams.from_mapping(values)


def test_simulator_run_on_mujoco_ideal_follows_the_model():
    """SimRun's plant behind the same interface: held, then released with held currents,
    MuJoCo where the model holds moves as the RK4 of the model (0.5 s, the currents of
    the first command: within 1e-3 rad and rad/s; measured 2e-5)."""
    runs = [_sim_run(p) for p in ("model", "mujoco_ideal")]
    for run in runs:
        run.advance_to(50)  # held: the plant does not move before the first command
        assert run.x == run.cfg.x0
        run.release()
        run.u = run.currents(2.58, 8.57)
        run.advance_to(550)
    np.testing.assert_allclose(runs[1].x, runs[0].x, rtol=0, atol=1e-3)
    assert runs[0].x[0] < math.pi / 2 - 5.0 * DEG  # it moved: the body lifts


def test_simulator_node_on_mujoco_ideal_stands_up(ros, numpy_run):
    """The real nodes (controller + simulator, lockstep, the encoders' difference
    quotients) with the MuJoCo plant where the model holds: upright, in LQR, the wheel
    travel of the numpy model's run within 2 % (measured 213.15 vs 212.82 deg: the
    node's rates are 10 ms difference quotients, the oracle's the true ones)."""
    from ros_helpers import run_loop

    sim, ctrl, _u = run_loop(ros, 10.0, sim_params={"physics": "mujoco_ideal"})
    q1, _q2, q3, _dq1, dq2, _dq3 = sim.x
    assert abs(q1) < 1.0 * DEG and abs(q3) < 1.0 * DEG and abs(dq2) < 1.0 * DEG
    assert sim.summary["upright"] and ctrl.supervisor_state.mode == 2
    want = _figures(numpy_run[2])["max_wheel_angle_deg"]
    assert sim.summary["max_abs_q2_deg"] == pytest.approx(want, rel=0.02)


# ------------------------------------------------------------------ where the model does not hold


@pytest.mark.parametrize(
    ("body_friction", "stands_up"),
    # measured: the body lifts at 0.17 s, switch 3.29 s, 212.8 deg (mu 0); never in 10 s,
    # 0.5 deg (mu 1, the wheels' 77 N of thrust against the body's friction)
    [(0.0, True), (1.0, False)],
)
def test_from_four_wheels_on_the_floor(numpy_run, body_friction, stands_up):
    """Everything on the floor with contacts (rear wheels rolling at mu 1, the body
    lying on its face, the front wheels free to land): the paper's design stands the
    robot up if the body slides freely (a skid), as in the model; with the body's
    friction at 1 it never lifts the body (docs/MUJOCO.md)."""
    from wheelarm_sim import mujoco_plant

    cfg, x0, ref = numpy_run
    opts = MjcfOptions.from_controller(cfg.ctrl, body_friction=body_friction)
    res = mujoco_plant.simulate(cfg, x0, 10.0, options=opts)
    if stands_up:
        assert res.mode[-1] == 2 and abs(res.q[-1, 0]) < 1.0 * DEG
        want = _figures(ref)["max_wheel_angle_deg"]
        assert _figures(res)["max_wheel_angle_deg"] == pytest.approx(want, rel=0.02)
    else:
        assert res.mode[-1] == 1 and res.q[:, 0].min() > 85.0 * DEG
        assert np.abs(res.q[:, 1]).max() < 5.0 * DEG


# ------------------------------------------------------------------ the whole transformation


def _four_wheels_run(duration_s: float = 0.0, **extra):
    from wheelarm_sim.sim_params import SimulatorParams
    from wheelarm_sim.sim_run import SimConfig, SimRun

    values = {
        **SimulatorParams.defaults().to_mapping(),
        "physics": "mujoco",
        "duration_s": duration_s,
        **extra,
    }
    cfg = SimConfig.from_params(SimulatorParams.from_mapping(values))
    got: list = []

    def note(*a) -> None:
        got.append(a[0])

    run = SimRun(cfg, 0, on_imu=note, on_gyro=note, on_joints=note, on_true=lambda *_a: None)
    run.start()
    return cfg, run, got


def test_the_arm_lift_raises_the_arms_while_the_body_rests():
    """physics: mujoco starts on four wheels (q1 = 90 deg, q3 = 0: the front wheels on the
    floor); before any command the simulator lifts the arms to initial_q3_deg (-120) in
    2.5 s with the body on the floor and the wheel held, and delivers no sensor sample
    until then (the controller idles). Measured: q3 -119.98 deg, q1 90.0 deg, wheel
    0.003 deg, peak 2.2 A (the arms' gravity torque at the start, 1.9 A)."""
    cfg, run, got = _four_wheels_run()
    assert cfg.x0[2] == 0.0 and cfg.arm_lift is not None and cfg.lift_steps == 2500
    run.advance_to(cfg.lift_steps - 10)
    assert got == [] and not run.live  # no sensor sample in the lift
    q1, q2, q3, dq1, _dq2, dq3 = run.x
    assert abs(q3 + 120.0 * DEG) < 1.0 * DEG and abs(dq3) < 1.0 * DEG
    assert abs(q1 - 90.0 * DEG) < 1.0 * DEG and abs(dq1) < 1.0 * DEG  # on the floor
    assert abs(q2) < 1.0 * DEG
    assert 1.5 < run.lift_peak_a[0] <= 4.0
    run.advance_to(cfg.lift_steps + 20)
    assert got and min(got) >= cfg.lift_steps * cfg.dt_ns  # the sensors start at its end
    s = run.floor_summary()
    assert s["arm_lift"]["duration_s"] == pytest.approx(2.5)
    assert s["body_left_floor_s"] is None and not s["slip"]["slipped"]


def test_four_wheels_needs_the_floor():
    from wheelarm_sim.sim_params import SimulatorParams

    values = {**SimulatorParams.defaults().to_mapping(), "start_mode": "four_wheels"}
    with pytest.raises(ParamError, match=r"simulator\.start_mode = 'four_wheels': needs physics"):
        SimulatorParams.from_mapping(values)
    assert not SimulatorParams.from_mapping({**values, "start_mode": "auto"}).four_wheels
    held = {**values, "physics": "mujoco", "start_mode": "held"}
    assert not SimulatorParams.from_mapping(held).four_wheels
    assert SimulatorParams.from_mapping({**held, "start_mode": "auto"}).four_wheels


def _robust_params() -> dict:
    text = yaml.safe_load(config_file("controller_robust.yaml").read_text())
    return {k: v for k, v in text["/**"]["ros__parameters"].items() if k != "robot_params_file"}


def test_nodes_stand_the_robot_up_from_four_wheels(ros):
    """Done-when of issue 22: the simulator node (physics: mujoco, lockstep) and the
    controller node on the robust design (use_sim_time) from the four-wheeled rest: the
    arm lift, then the SMC lifts the body off the floor, the LQR holds it upright.
    Measured (in-process twin, run_lockstep): body off the floor 0.04 s after the first
    command, never back; switch 4.26 s; upright from 10.9 s; drift 0.6 mm."""
    from ros_helpers import run_loop

    sim, ctrl, _u = run_loop(
        ros, 15.0, sim_params={"physics": "mujoco"}, ctrl_params=_robust_params()
    )
    s = sim.summary
    assert s["upright"] and ctrl.supervisor_state.mode == 2, s["verdict"]
    assert s["arm_lift"]["q3_target_deg"] == pytest.approx(-120.0)
    assert s["body_left_floor_s"] is not None and 0.0 <= s["body_left_floor_s"] < 1.0
    assert s["body_touched_floor_s"] is None
    assert not s["slip"]["slipped"] and s["slip"]["max_drift_m"] < 0.005


def test_lockstep_twin_matches_the_nodes_figures():
    """run_lockstep (the nodes' loop without ROS) on the same set-up: upright, the paper's
    design too (measured: switch 3.35 s, upright from 6.33 s, 218.1 deg of wheel)."""
    from wheelarm_control.controller_config import make_config
    from wheelarm_control.params import load_controller_params
    from wheelarm_sim.lockstep import run_lockstep

    cfg, _run, _ = _four_wheels_run(10.0)
    run, info = run_lockstep(cfg, make_config(ROBOT, ControllerParams.defaults()))
    s = run.summary(1.0)
    assert s["upright"] and info["mode"] == "LQR"
    assert 3.0 < info["switch_time_s"] < 3.7
    assert s["max_abs_q2_deg"] == pytest.approx(218.1, rel=0.05)
    assert 0.0 <= s["body_left_floor_s"] < 0.5
    with pytest.raises(ValueError, match="drive_delay_steps"):
        run_lockstep(cfg, make_config(ROBOT, load_controller_params(
            config_file("controller_robust.yaml"))), drive_delay_steps=11)  # fmt: skip


# ------------------------------------------------------------------ the randomised study


def test_mj_study_is_seeded_and_independent_of_the_split():
    """A small study (3 runs, 2 s after the lift): its draws lie in their ranges, and
    the same seed gives the same runs whether they run in one chunk or one by one; another
    seed draws other physics."""
    from wheelarm_tools import mj_robustness as mr

    spec = mr.MjStudySpec(ROBOT, ControllerParams.defaults(), n_runs=3, seed=5, duration_s=2.0)
    a, _ = mr.run_mj_study(spec, chunk_runs=3)
    b, _ = mr.run_mj_study(spec, chunk_runs=1)
    for name, x, y in zip(mr.MjRuns._fields, a, b, strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.index.tolist() == [0, 1, 2]
    assert np.all((a.friction >= 0.4) & (a.friction <= 1.2))
    assert np.all((a.delay_ms >= 0) & (a.delay_ms <= 10)) and a.factors.shape == (3, 8)
    assert np.all(np.abs(a.factors - 1.0) <= 0.1)
    assert np.all(np.isfinite(a.final_x)) and np.all(a.max_drift_m >= 0.0)
    other = mr.draw_mj_run(mr.MjStudySpec(ROBOT, ControllerParams.defaults(), seed=6), 0)
    assert other.friction != a.friction[0]
    s = mr.mj_summary(spec, a, 1.0, 1)
    assert s["runs"] == 3 and sum(s["outcomes"].values()) == 3
    assert sum(b["runs"] for b in s["by_friction"]) == 3
    assert sum(b["runs"] for b in s["by_delay_ms"]) == 3
    assert s["mismatch_keys"] == ["m1", "m2", "m3", "m4", "J1", "J2", "J3", "J4"]


def test_mj_study_cli_refuses_what_it_does_not_do(capsys):
    for extra in (["--levels", "0.05"], ["--engine", "dask"], ["--starts-step", "200"]):
        assert main(["robustness", "--physics", "mujoco", "--n", "1", *extra]) == 1
        err = capsys.readouterr().err
        assert err.startswith("wheelarm robustness: error: ") and err.count("\n") == 1, err
