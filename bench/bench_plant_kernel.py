"""Benchmark the batched plant step: compiled (numba) against the same formulas on numpy.

    .venv/bin/python bench/bench_plant_kernel.py [--steps 2000] [--rounds 3]

For batches of N = 1, 8, 250 and 1000 runs (one plant per run, half of them on the
floor): the median time of one step of :func:`wheelarm_sim.plant.rk4_batch_step` (the
compiled kernel of :mod:`wheelarm_sim.plant_kernel`) and of the numpy rows it replaced,
``floor_rows(k, _rk4(accel_rows, k, rows, f, h))``, measured alternately in this process;
their ratio; and whether the two results are the same bits. Also the first call's time
(numba's import and the compilation, or the cache's load).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from wheelarm_control.model_lean import accel_rows
from wheelarm_control.params import load_robot_params
from wheelarm_sim import plant

ROBOT = Path(__file__).resolve().parents[1] / "config" / "robot.yaml"


def batch(n: int, seed: int = 0) -> tuple:
    rng = np.random.default_rng(seed)
    robot = load_robot_params(ROBOT)
    k = plant.plant_constants([robot.scaled({"m1": f}) for f in rng.uniform(0.9, 1.1, n)])
    x = np.stack([rng.normal(0.0, s, n) for s in (1.0, 3.0, 2.0, 5.0, 5.0, 5.0)])
    x[0, : n // 2] = plant.FLOOR_Q1_RAD - 1e-4
    f = tuple(rng.normal(0.0, 3.0, n) for _ in range(3))
    return k, x, f


def per_step_us(step, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    k, x, f = batch(4)
    t0 = time.perf_counter()
    plant.rk4_batch_step(k, x, f, 1e-3)
    print(f"first call (numba import, compile or cache load): {time.perf_counter() - t0:.2f} s")
    print(f"{'N':>5} {'compiled us':>12} {'numpy us':>10} {'numpy/compiled':>15}  same bits")
    for n in (1, 8, 250, 1000):
        k, x, f = batch(n)
        rows = list(x)

        def compiled_step(k=k, x=x, f=f):
            return plant.rk4_batch_step(k, x, f, 1e-3)

        def numpy_step(k=k, rows=rows, f=f):
            return np.stack(plant.floor_rows(k, plant._rk4(accel_rows, k, rows, f, 1e-3)))

        compiled, rows_path = [], []
        for _ in range(args.rounds):
            compiled.append(per_step_us(compiled_step, args.steps))
            rows_path.append(per_step_us(numpy_step, args.steps))
        got, want = compiled_step(), numpy_step()
        a, b = statistics.median(compiled), statistics.median(rows_path)
        print(f"{n:>5} {a:>12.1f} {b:>10.1f} {b / a:>15.1f}  {np.array_equal(got, want)}")


if __name__ == "__main__":
    main()
