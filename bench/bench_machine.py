"""How fast this machine is right now: a fixed loop of pure Python, timed in CPU seconds.

    python3 bench/bench_machine.py [--rounds 3]

Run it before and after the suite (``bash scripts/test.sh``) to tell a slower tree from a
slower machine: on a shared host the vCPUs slow down together, and the CPU seconds of a
run with them (docs/TESTING.md, "The machine's own speed"). Prints each round's CPU time
of 3,000,000 steps of ``s += i * i`` and their median; 0.18-0.19 s was this 2-core
machine idle, 0.22-0.28 s the same machine in its slow hours.
"""

from __future__ import annotations

import argparse
import statistics
import time

STEPS = 3_000_000


def probe_cpu_s(steps: int = STEPS) -> float:
    """CPU time [s] of ``steps`` additions of a square, in this process."""
    t0 = time.process_time()
    s = 0
    for i in range(steps):
        s += i * i
    return time.process_time() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    times = [probe_cpu_s() for _ in range(max(1, args.rounds))]
    print(" ".join(f"{t:.3f}" for t in times), f"median {statistics.median(times):.3f} CPU-s")


if __name__ == "__main__":
    main()
