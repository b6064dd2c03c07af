"""``wheelarm worstcase``: the point of the mismatch box with the lowest success.

    wheelarm worstcase --controller FILE [--mismatch M] [--params n1,Kt1,...]
        [--q3-0 DEG,DEG,...] [--draws R] [--iterations I] [--popsize P] [--n-final R]
        [--n-mean N] [--seed S] [--no-noise] [disturbance options] [--workers W]
        [--out DIR] [--force] [--json]

The search is :func:`wheelarm_tools.worstcase.worst_case`; ``--out`` writes
``worstcase.json`` and ``worstcase.png``.
"""

from __future__ import annotations

import argparse
import json

from wheelarm_control.errors import WheelarmError

from . import preflight
from .cli_common import (
    Progress,
    add_duration,
    add_json,
    add_out,
    add_workers,
    load_robot_controller,
    plan_outputs,
    print_json,
    write_figure_and_text,
)
from .cli_drives import add_effects, effects_of
from .cli_studies import comma_separated_numbers
from .preflight import check_range

__all__ = ["WORSTCASE_FILES", "add_worstcase", "cmd_worstcase"]

WORSTCASE_FILES = ("worstcase.png", "worstcase.json")


def add_worstcase(p: argparse.ArgumentParser) -> None:
    from .worstcase import SENSITIVE

    p.add_argument("--mismatch", type=float, default=0.1, help="box [1-m, 1+m] (default 0.1)")
    p.add_argument("--params", default=",".join(SENSITIVE), metavar="NAME,...",
                   help=f"the parameters searched (default {','.join(SENSITIVE)})")  # fmt: skip
    p.add_argument("--q3-0", type=comma_separated_numbers, default=[-130.0, -120.0, -110.0],
                   metavar="DEG,...", help="starts of each point (-130,-120,-110)")  # fmt: skip
    p.add_argument("--draws", type=int, default=10, help="noise draws per point and start (10)")
    p.add_argument(
        "--iterations", type=int, default=3, help="optimiser generations (3; 0 = corners)"
    )
    p.add_argument("--popsize", type=int, default=4, help="population per parameter (4)")
    p.add_argument(
        "--n-final", type=int, default=20, help="fresh draws per start of the worst (20)"
    )
    p.add_argument(
        "--n-mean", type=int, default=200, help="runs of the study's mean (200; 0 = none)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of noise and optimiser (0)")
    p.add_argument("--no-noise", action="store_true", help="the controller sees the true state")
    add_duration(p, 15.0, "deadline of each run")
    add_effects(p)
    add_workers(p)
    add_out(p, "write worstcase.json and .png here")
    add_json(p)


def cmd_worstcase(args: argparse.Namespace) -> int:
    """Corners, optimiser, the worst point on fresh noise, the mean beside it."""
    from . import worstcase as wc
    from .robustness import DEFAULT_SENSORS

    check_range("--mismatch", args.mismatch, 0.0, 0.9, lo_open=True)
    for name in ("draws", "popsize", "n_final"):
        check_range(f"--{name.replace('_', '-')}", getattr(args, name), 1, 10_000)
    check_range("--iterations", args.iterations, 0, 1000)
    check_range("--n-mean", args.n_mean, 0, 100_000)
    check_range("--seed", args.seed, 0)
    check_range("--duration", args.duration, 0.0, lo_open=True, unit="s")
    if args.workers is not None:
        check_range("--workers", args.workers, 1)
    params = tuple(v.strip() for v in args.params.split(",") if v.strip())
    if len(params) > 10:
        raise WheelarmError(
            f"--params: {len(params)} names give 2^{len(params)} corners; at most 10"
        )
    effects = effects_of(args)
    robot, ctrl = load_robot_controller(args)
    spec = wc.WorstSpec(
        robot,
        ctrl,
        mismatch=args.mismatch,
        params=params,
        q3_0_deg=tuple(args.q3_0),
        draws=args.draws,
        seed=args.seed,
        duration_s=args.duration,
        sensors=None if args.no_noise else DEFAULT_SENSORS,
        effects=effects,
    )
    runs = (
        (2 ** len(params) + (args.iterations + 1) * args.popsize * len(params))
        * len(args.q3_0)
        * args.draws
    )
    preflight.check_memory(f"{runs} runs", runs * 1024)
    outputs = plan_outputs(args, *WORSTCASE_FILES) if args.out is not None else None
    res = wc.worst_case(
        spec,
        iterations=args.iterations,
        popsize=args.popsize,
        n_final=args.n_final,
        n_mean=args.n_mean,
        workers=args.workers or 1,
        progress=Progress("worstcase"),
    )
    summary = res.summary()
    if outputs is not None:
        write_figure_and_text(
            outputs,
            ("worstcase.png", lambda path: wc.plot_worst(res, path)),
            ("worstcase.json", lambda: json.dumps(summary, indent=1) + "\n"),
        )
    if args.json:
        print_json(summary)
        return 0
    w, f = res.worst, res.final
    print(
        f"worst of {len(res.corners)} corners and {len(res.searched)} optimiser points "
        f"(±{100 * args.mismatch:g} % of {', '.join(params)}):"
    )
    print("  factors " + ", ".join(f"{k} {v:.3f}" for k, v in w.factors.items()))
    print(
        f"  success {100 * w.success:.1f} % in the search ({args.draws} draws per start), "
        f"{100 * f.success:.1f} % on fresh noise ({args.n_final} per start); worst q3(0) "
        f"{f.worst_q3_0_deg:g} deg: "
        + ", ".join(f"{q:g} deg {100 * s:.0f} %" for q, s in f.per_q3.items())
    )
    if args.n_mean:
        print(f"  the study's mean at ±{100 * args.mismatch:g} %: {100 * res.mean_success:.1f} % "
              f"({res.mean_runs} runs)")  # fmt: skip
    return 0
