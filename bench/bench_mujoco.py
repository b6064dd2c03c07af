"""MuJoCo against the numpy plant: physics steps per second (prints figures, asserts nothing).

    .venv/bin/python bench/bench_mujoco.py [--steps N] [--repeat R]

1. Open loop, one state, the current held: the numpy plant's lean RK4
   (plant.rk4_steps, 1 ms) against mujoco.mj_step (1 ms) of the generated model, RK4
   and implicitfast, idealised (exact rolling, no body contact) and with the contacts.
2. The closed loop of the nominal run (10 s, 100 Hz controller on the true state):
   wheelarm_sim.closed_loop.simulate (batched path, one run) against
   wheelarm_sim.mujoco_plant.simulate. Best of R.
3. The lockstep closed loop through the two nodes (controller with use_sim_time on
   config/controller_robust.yaml, simulator clock_mode lockstep), 15 s of plant time:
   physics model against mujoco (from four wheels, implicitfast); the simulator's
   sim_s_per_wall_s (plant time from the first command over the wall time since; the
   arm lift's 2.5 s before it run at the same pace).
4. The randomised study: --study-runs runs of ``wheelarm robustness --physics mujoco``
   (run_mj_chunk, one process) -> runs per second -> the wall time of 400 runs on 2
   workers if both cores were free; beside it the numpy study (robustness.run_study,
   N = 400, 2 workers), measured.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco

from wheelarm_control.controller_config import make_config
from wheelarm_control.model import model_constants
from wheelarm_control.params import ControllerParams, load_robot_params
from wheelarm_sim import closed_loop, mujoco_plant, plant
from wheelarm_sim.mjcf import MjcfOptions

CONFIG = Path(__file__).resolve().parents[1] / "config"
VENV = Path(sys.prefix)
CONTROLLER = VENV / "lib" / "wheelarm_control" / "controller"
SIMULATOR = VENV / "lib" / "wheelarm_sim" / "simulator"


def _nodes(physics: str, duration_s: float, domain_id: int) -> dict:
    """One lockstep run of the two node processes; the simulator's JSON summary."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        RCUTILS_LOGGING_SEVERITY_THRESHOLD="WARN",
    )
    ctrl = subprocess.Popen(
        [str(CONTROLLER), "--ros-args", "--params-file", str(CONFIG / "controller_robust.yaml"),
         "-p", "use_sim_time:=true"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        sim = subprocess.run(
            [str(SIMULATOR), "--ros-args", "-p", "clock_mode:=lockstep",
             "-p", f"duration_s:={duration_s}", "-p", f"physics:={physics}"],
            env=env, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        ctrl.send_signal(signal.SIGINT)
        try:
            ctrl.wait(timeout=10)
        except subprocess.TimeoutExpired:
            ctrl.kill()
    lines = [ln for ln in sim.stdout.splitlines() if ln.startswith("{")]
    if sim.returncode != 0 or not lines:
        raise RuntimeError(f"simulator failed ({sim.returncode}): {sim.stderr[-2000:]}")
    return json.loads(lines[-1])


def _best(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--study-runs", type=int, default=8, help="runs of the MuJoCo study timed")
    ap.add_argument("--domain-id", type=int, default=61)
    a = ap.parse_args()
    robot = load_robot_params(CONFIG / "robot.yaml")
    ctrl = ControllerParams.defaults()
    x0 = plant.initial_state(math.radians(-120.0))
    # the lifting phase's first command, held (both plants move the same way)
    u = (2.58, 8.57)
    n = a.steps
    k = model_constants(robot)
    s = _best(lambda: plant.rk4_steps(k, tuple(x0), u, 1e-3, n), a.repeat)
    print(f"numpy lean RK4 (rk4_steps)            {n / s:10.0f} steps/s")
    for name, opts in (
        ("mujoco RK4, idealised", MjcfOptions.idealised()),
        ("mujoco implicitfast, idealised", MjcfOptions.idealised(integrator="implicitfast")),
        ("mujoco RK4, contacts", MjcfOptions.from_controller(ctrl)),
        (
            "mujoco implicitfast, contacts",
            MjcfOptions.from_controller(ctrl, integrator="implicitfast"),
        ),
    ):
        p = mujoco_plant.MujocoPlant(robot, opts)

        def run(p: mujoco_plant.MujocoPlant = p) -> None:
            p.reset(tuple(x0))
            p.set_currents(*u)
            p.step(n)

        s = _best(run, a.repeat)
        print(f"{name:<38}{n / s:10.0f} steps/s")
    cfg = make_config(robot, ctrl)
    s_np = _best(lambda: closed_loop.simulate(cfg, x0, 10.0, rate_hz=100.0), a.repeat)
    print(f"closed loop 10 s, numpy (closed_loop.simulate)   {s_np:6.2f} s wall")
    opts = MjcfOptions.idealised()
    s_mj = _best(lambda: mujoco_plant.simulate(cfg, tuple(x0), 10.0, options=opts), a.repeat)
    print(f"closed loop 10 s, mujoco idealised (RK4)         {s_mj:6.2f} s wall")
    for physics in ("model", "mujoco"):
        best = 0.0
        for i in range(a.repeat):
            summary = _nodes(physics, 15.0, a.domain_id + i)
            best = max(best, summary["sim_s_per_wall_s"])
        print(
            f"nodes lockstep 15 s, physics {physics:<7} {best:6.1f} x real time "
            f"(upright: {summary['upright']})"
        )
    from wheelarm_control.params import load_controller_params
    from wheelarm_tools import mj_robustness as mr
    from wheelarm_tools import robustness as rb

    robust = load_controller_params(CONFIG / "controller_robust.yaml")
    spec = mr.MjStudySpec(robot, robust, n_runs=a.study_runs, seed=22)
    t0 = time.perf_counter()
    mr.run_mj_chunk(spec, range(a.study_runs))
    per_run = (time.perf_counter() - t0) / a.study_runs
    print(
        f"mujoco study: {per_run:5.2f} s per run (2.5 s lift + 15 s) in one process -> "
        f"400 runs on 2 free cores {400 * per_run / 2 / 60:5.1f} min"
    )
    t0 = time.perf_counter()
    rb.run_study(rb.StudySpec(robot, robust, n_runs=400, seed=22), workers=2)
    print(f"numpy study: 400 runs x 15 s on 2 workers {time.perf_counter() - t0:6.1f} s")
    print(f"mujoco {mujoco.__version__}")


if __name__ == "__main__":
    main()
