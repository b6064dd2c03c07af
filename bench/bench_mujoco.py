"""MuJoCo against the numpy plant: physics steps per second (prints figures, asserts nothing).

    .venv/bin/python bench/bench_mujoco.py [--steps N] [--repeat R]

1. Open loop, one state, the current held: the numpy plant's lean RK4
   (plant.rk4_steps, 1 ms) against mujoco.mj_step (1 ms) of the generated model, RK4
   and implicitfast, idealised (exact rolling, no body contact) and with the contacts.
2. The closed loop of the nominal run (10 s, 100 Hz controller on the true state):
   wheelarm_sim.closed_loop.simulate (batched path, one run) against
   wheelarm_sim.mujoco_plant.simulate. Best of R.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import mujoco

from wheelarm_control.controller_config import make_config
from wheelarm_control.model import model_constants
from wheelarm_control.params import ControllerParams, load_robot_params
from wheelarm_sim import closed_loop, mujoco_plant, plant
from wheelarm_sim.mjcf import MjcfOptions

CONFIG = Path(__file__).resolve().parents[1] / "config"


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
    print(f"mujoco {mujoco.__version__}")


if __name__ == "__main__":
    main()
