"""The measured margins of the robust design's argument (prints figures, asserts nothing).

    .venv/bin/python bench/bench_robust_margins.py [--n 40] [--seed 11] [--mismatch 0.1]
        [--controller config/controller_robust.yaml]

N runs of the study's draws (factors U(1 -/+ m) on the plant, q3(0) ~ U(-130, -110) deg),
the true state (no sensors), 5 s, the 4 A / 12 A limits; at each tick in SMC the lumped
model error d of the sliding dynamics (:mod:`wheelarm_sim.lumped`), its rate, the
observer's error d - d_hat, and the eigenvalues mu of B' B^-1 of those plants at their
start and upright. ``docs/ROBUST_DESIGN.md`` quotes these figures (seed 11, never used
for tuning).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from wheelarm_control.controller_config import make_config
from wheelarm_control.params import load_controller_params, load_robot_params
from wheelarm_control.robust_margins import gamma_eigenvalues, start_state
from wheelarm_sim.closed_loop import run
from wheelarm_sim.lumped import LumpedRecorder, lumped_error
from wheelarm_sim.plant import PlantOptions, initial_state
from wheelarm_tools.robustness import MISMATCH_KEYS


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--mismatch", type=float, default=0.1)
    ap.add_argument("--controller", default="config/controller_robust.yaml")
    a = ap.parse_args()
    robot = load_robot_params("config/robot.yaml")
    ctrl = load_controller_params(a.controller)
    cfg = make_config(robot, ctrl)
    m = a.mismatch
    robots, q30 = [], []
    for i in range(a.n):
        g = np.random.default_rng([a.seed, i])
        f = g.uniform(1 - m, 1 + m, len(MISMATCH_KEYS))
        q30.append(g.uniform(math.radians(-130), math.radians(-110)))
        robots.append(robot.scaled(dict(zip(MISMATCH_KEYS, f, strict=True))))
    rec = LumpedRecorder()
    opts = PlantOptions(robot=tuple(robots), i_max_arm_a=4.0, i_max_wheel_a=12.0)
    run(cfg, initial_state(np.array(q30)), 5.0, plant=opts, observers=[rec])
    lum = lumped_error(cfg, rec)
    T = 1.0 / ctrl.rate_hz
    rate = np.diff(lum.d, axis=1) / T
    both = lum.in_smc[:, 1:] & lum.in_smc[:, :-1]
    late = lum.in_smc.copy()
    late[:, : int(0.5 / T)] = False
    print(f"{a.n} runs, seed {a.seed}, +-{m:.0%}, {a.controller}")
    for ch in range(2):
        r = np.abs(rate[..., ch][both])
        peak = np.where(lum.in_smc, np.abs(lum.d[..., ch]), 0.0).max(axis=1)
        e = np.abs(lum.d[..., ch] - lum.d_hat[..., ch])[late]
        print(
            f"channel {ch + 1}: |d'| 95 % {np.percentile(r, 95):.1f}, 99 % "
            f"{np.percentile(r, 99):.1f}, max {r.max():.1f} rad/s^3; |d| peak median "
            f"{np.median(peak):.2f}, max {peak.max():.2f} rad/s^2; |d - d_hat| after 0.5 s "
            f"95 % {np.percentile(e, 95):.2f}, max {e.max():.2f} rad/s^2"
        )
    mus = np.concatenate(
        [
            gamma_eigenvalues(robot, r, ctrl, start_state(q))
            for r, q in zip(robots, q30, strict=True)
        ]
        + [gamma_eigenvalues(robot, r, ctrl, (0.0,) * 6) for r in robots]
    )
    print(
        f"mu of B' B^-1: real part {mus.real.min():.3f} to {mus.real.max():.3f}, "
        f"|imag| up to {np.abs(mus.imag).max():.3f}"
    )


if __name__ == "__main__":
    main()
