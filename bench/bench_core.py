"""Benchmarks of the core (prints figures, asserts nothing).

    .venv/bin/python bench/bench_core.py [--ivp-runs N]

1. The Section V sweep (1801 runs of 10 s, 1 kHz RK4, 100 Hz controller), batched, in
   one process and split over two.
2. The same sweep one run at a time with scipy's solve_ivp restarted every 10 ms (the
   controller's hold), on a subset, scaled to 1801 runs; and the ratio.
3. One controller step (supervisor.step on one state): median and p99, SMC and LQR.
4. One lean RK4 step (plant.rk4_step) against the batched path on one state.

Targets (issue 3): sweep < 8 s on 2 cores and >= 100x the solve_ivp loop; controller
step < 50 us median.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from wheelarm_control import controller_config, model, model_lean, supervisor
from wheelarm_control.params import ControllerParams, load_robot_params
from wheelarm_sim import plant, sweep

CONFIG = Path(__file__).resolve().parents[1] / "config"


def timed(fn, repeat: int) -> np.ndarray:
    """Wall times [s] of repeat calls of fn()."""
    out = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def ivp_run(
    cfg: controller_config.ControllerConfig, q3_0: float, duration_s: float, lean: bool = True
) -> np.ndarray:
    """One closed-loop run with solve_ivp (RK45, rtol 1e-6) restarted at every 10 ms tick.

    The right-hand side is the lean float model (lean=True) or the batched numpy
    model.forward_dynamics on one state (lean=False, the straightforward way).
    """
    k = cfg.consts
    robot = cfg.robot
    period = 1.0 / 100.0
    x = plant.initial_state(q3_0)
    state = supervisor.initial_state()
    for i in range(round(duration_s / period)):
        t = i * period
        out = supervisor.step(cfg, state, tuple(x), t)
        state = out.state
        u1, u2 = out.u_a

        def rhs(_t: float, y: np.ndarray, u1: float = u1, u2: float = u2) -> list[float]:
            a = model_lean.forward_dynamics_lean(k, y[0], y[2], y[3], y[5], u1, u2)
            return [y[3], y[4], y[5], a[0], a[1], a[2]]

        if not lean:
            ua = np.array([u1, u2])

            def rhs(_t: float, y: np.ndarray, ua: np.ndarray = ua) -> np.ndarray:
                return np.concatenate([y[3:], model.forward_dynamics(robot, y[:3], y[3:], ua)])

        x = solve_ivp(rhs, (t, t + period), x, rtol=1e-6, atol=1e-9).y[:, -1]
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ivp-runs", type=int, default=5, help="solve_ivp subset size")
    args = ap.parse_args()

    robot = load_robot_params(CONFIG / "robot.yaml")
    ctrl = ControllerParams.defaults()
    cfg5 = sweep.section5_config(robot, ctrl)

    print("== Section V sweep: 1801 runs x 10 s, 1 kHz RK4, 100 Hz controller, E checked at 1 kHz")
    res2 = sweep.sweep(cfg5, workers=2)
    print(f"batched, 2 processes     {res2.wall_s:8.2f} s   counts {res2.counts()}")
    res1 = sweep.sweep(cfg5, workers=1)
    print(f"batched, 1 process       {res1.wall_s:8.2f} s")

    q3s = np.radians(np.linspace(-170.0, -10.0, args.ivp_runs))
    for lean, what in ((True, "lean float RHS"), (False, "numpy model.forward_dynamics RHS")):
        runs = q3s if lean else q3s[:2]
        t0 = time.perf_counter()
        finals = [ivp_run(cfg5, q, 10.0, lean) for q in runs]
        per_run = (time.perf_counter() - t0) / len(runs)
        loop = per_run * 1801
        print(
            f"solve_ivp loop, {what}: {per_run:.3f} s per run ({len(runs)} runs), "
            f"scaled to 1801: {loop:.0f} s = {loop / 60:.1f} min; ratio to the batched "
            f"sweep {loop / res2.wall_s:.0f}x (2 processes), {loop / res1.wall_s:.0f}x (1)"
        )
        idx = [int(np.argmin(np.abs(res1.q3_0_rad - q))) for q in runs]
        dev = max(np.abs(f - res1.final_x[i]).max() for f, i in zip(finals, idx, strict=True))
        print(f"  (final states: solve_ivp vs the RK4 sweep differ by at most {dev:.1e})")

    print("\n== controller step, supervisor.step on one state")
    cfg = controller_config.make_config(robot, ctrl)
    x_smc = tuple(plant.initial_state(math.radians(-120.0)))
    s_smc = supervisor.initial_state()
    x_lqr = (0.01, 3.0, -0.02, 0.01, 0.02, -0.01)
    s_lqr = supervisor.SupervisorState(supervisor.Mode.LQR, 3.0, 4.0)
    for name, x, s in (("SMC", x_smc, s_smc), ("LQR", x_lqr, s_lqr)):
        ts = timed(lambda x=x, s=s: supervisor.step(cfg, s, x, 1.0), 20000) * 1e6
        print(f"{name}: median {np.median(ts):6.1f} us, p99 {np.percentile(ts, 99):6.1f} us")

    print("\n== one RK4 step (1 ms) of one state")
    k = model.model_constants(robot)
    u = (1.0, 2.0)
    lean = np.median(timed(lambda: plant.rk4_step(k, x_smc, u, 1e-3), 20000)) * 1e6
    xa = np.asarray(x_smc)[None, :]
    ua = np.asarray(u)[None, :]
    batched = np.median(timed(lambda: plant.integrate(robot, xa, ua, 1e-3), 5000)) * 1e6
    ten = np.median(timed(lambda: plant.rk4_steps(k, x_smc, u, 1e-3, 10), 5000)) * 1e6
    print(
        f"lean rk4_step {lean:.1f} us, batched integrate on one state {batched:.1f} us, "
        f"ratio {batched / lean:.0f}x; one 10 ms tick (10 lean steps) {ten:.1f} us"
    )


if __name__ == "__main__":
    main()
