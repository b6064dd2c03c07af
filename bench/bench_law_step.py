"""Step time of the scalar mode machine at 100 Hz for each design (prints, asserts nothing).

    .venv/bin/python bench/bench_law_step.py [--calls 20000] [FILE ...]

``supervisor.step`` on the start state (SMC) and on an upright state in LQR, each call
with the previous call's state; the median over 5 rounds of ``calls`` calls [us].
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from wheelarm_control.controller_config import make_config
from wheelarm_control.params import load_controller_params, load_robot_params
from wheelarm_control.supervisor import Mode, SupervisorState, step


def per_call_us(cfg, x, mode: Mode, calls: int) -> float:
    st = SupervisorState(mode, 0.0 if mode == Mode.LQR else math.nan)
    t0 = time.perf_counter()
    for k in range(calls):
        st = step(cfg, st, x, 0.01 * k).state
        if st.mode != mode:  # stay in the mode measured
            st = SupervisorState(mode, 0.0 if mode == Mode.LQR else math.nan)
    return (time.perf_counter() - t0) / calls * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument(
        "files",
        nargs="*",
        default=[
            "config/controller.yaml",
            "config/controller_robust.yaml",
            "config/controller_robust_i.yaml",
            "config/controller_sta.yaml",
        ],
    )
    a = ap.parse_args()
    robot = load_robot_params("config/robot.yaml")
    smc_x = (math.pi / 2, 0.0, math.radians(-120.0), 0.0, 0.0, 0.0)
    lqr_x = (0.001, 0.01, -0.002, 0.0, 0.01, 0.0)
    for f in a.files:
        cfg = make_config(robot, load_controller_params(f))
        smc = statistics.median(per_call_us(cfg, smc_x, Mode.SMC, a.calls) for _ in range(5))
        lqr = statistics.median(per_call_us(cfg, lqr_x, Mode.LQR, a.calls) for _ in range(5))
        print(f"{f}: SMC {smc:.1f} us, LQR {lqr:.1f} us per step")


if __name__ == "__main__":
    main()
