"""``wheelarm tune``: the argument adder and the handler (the work is
:mod:`wheelarm_tools.tune`, the outputs :mod:`wheelarm_tools.tune_report`).

The documented run (README)::

    wheelarm tune --out runs/tune

searches the default space (:data:`wheelarm_tools.tune_space.DEFAULT_SPACE`) with
N = 200 runs per evaluation, 20 generations of 8 designs on the tuning seed 1, then
measures the start and the tuned design with 1000 runs on the held-out seed 0 (the
default seed of ``wheelarm robustness``, which so reproduces the held-out figure).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import yaml

from wheelarm_control.errors import WheelarmError
from wheelarm_control.files import write_text_atomic
from wheelarm_control.share import config_file

from . import preflight
from .cli_common import (
    add_duration,
    add_json,
    add_out,
    add_workers,
    load_robot_controller,
    log,
    plan_outputs,
    print_json,
)
from .cli_studies import ROBUSTNESS_BYTES_PER_RUN
from .optimise import MIN_POPSIZE
from .preflight import check_range

__all__ = ["EXIT_WORSE", "TUNE_FILES", "TUNE_MAX_WALL_S", "add_tune", "cmd_tune", "worse_line"]

#: The outputs of ``wheelarm tune --out DIR``.
TUNE_FILES = ("controller_tuned.yaml", "tune.json", "tune.png", "tune.md")

#: The exit code when the tuned design did worse than the start on the held-out seed
#: (the run itself finished; its report is written, the params file is not).
EXIT_WORSE = 3

#: A budget whose estimated wall time is above this is refused before it starts [s].
TUNE_MAX_WALL_S = 24 * 3600.0


TUNE_EPILOG = f"""\
The held-out check: after the search the start and the tuned design are both run
--n-final times on --holdout-seed. If the tuned design succeeds less often, one line
says so (WORSE: ...), controller_tuned.yaml is not written (tune.json, tune.md and
tune.png are) and the exit code is {EXIT_WORSE}; --keep-worse writes it and exits 0.
A start that breaks --max-nominal-wheel-deg is no design to fall back on: then the
line is a note and the file is written.

Cost: (--iterations + 1) x --popsize evaluations of --n runs each, then 2 x --n-final
runs; the first line printed is the estimate. The smallest useful search is about
--n 50 --iterations 5 --popsize 8 --n-final 200 (the paper's design: 43 % -> 63 %
held out); --n 1 --iterations 1 --popsize 5 fits the tuning seed's noise (44.7 % ->
18.5 %), and its default --n-final 1000 is then most of the wall time.
"""


def add_tune(p: argparse.ArgumentParser) -> None:
    p.epilog = TUNE_EPILOG
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--n", type=int, default=200, help="runs per evaluation (default 200)")
    p.add_argument(
        "--iterations", type=int, default=20, help="generations after the first (default 20)"
    )
    p.add_argument(
        "--popsize", type=int, default=8, help=f"designs per generation, >= {MIN_POPSIZE} (8)"
    )
    p.add_argument("--seed", type=int, default=1, help="tuning seed of every evaluation (1)")
    p.add_argument(
        "--holdout-seed", type=int, default=0, help="seed of the final figure, != --seed (0)"
    )
    p.add_argument(
        "--n-final",
        type=int,
        default=1000,
        help="runs of the held-out figure, for the start and again for the tuned design "
        "(1000); these 2 x N runs come after the search and, for a small search, take "
        "most of the time (a quick look: --n-final 100)",
    )
    p.add_argument(
        "--mismatch", type=float, default=0.1, help="plant parameter factors U(1-m, 1+m) (0.1)"
    )
    p.add_argument("--no-noise", action="store_true", help="the controller sees the true state")
    add_duration(p, 15.0, "deadline of a run")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=LO:HI[:log]",
        help="search this controller parameter (NAME[i] for a list element) in [LO, HI]; "
        "replaces its default bounds",
    )
    p.add_argument("--only-params", action="store_true", help="search only the --param parameters")
    p.add_argument(
        "--max-nominal-wheel-deg",
        type=float,
        default=None,
        metavar="DEG",
        help="refuse designs whose nominal run from q3(0) = -120 deg turns the wheels further "
        "(e.g. 212.8, the paper design's)",
    )
    p.add_argument(
        "--keep-worse",
        action="store_true",
        help="write controller_tuned.yaml and exit 0 even if the tuned design does worse "
        f"than the start on the held-out seed (otherwise: not written, exit {EXIT_WORSE})",
    )
    add_workers(p)
    p.add_argument("--engine", choices=("process", "dask"), default="process")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler (default LocalCluster)")
    add_out(p, "write controller_tuned.yaml, tune.json, tune.png and tune.md here")
    add_json(p)


def _check_settings(args: argparse.Namespace, problems: preflight.Problems) -> None:
    """Every range and consistency rule of the tuning options, each problem kept."""
    check = problems.check
    check(check_range, "--n", args.n, 1)
    check(check_range, "--iterations", args.iterations, 1)
    check(check_range, "--popsize", args.popsize, MIN_POPSIZE)
    check(check_range, "--seed", args.seed, 0)
    check(check_range, "--holdout-seed", args.holdout_seed, 0)
    check(check_range, "--n-final", args.n_final, 1)
    check(check_range, "--mismatch", args.mismatch, 0.0, 0.9)
    check(check_range, "--duration", args.duration, 0.0, 3600.0, lo_open=True, unit="s")
    if args.max_nominal_wheel_deg is not None:
        check(
            check_range, "--max-nominal-wheel-deg", args.max_nominal_wheel_deg, 0.0, 1e6,
            lo_open=True,
        )  # fmt: skip
    if args.seed == args.holdout_seed:
        problems.add(
            f"--holdout-seed {args.holdout_seed}: must differ from --seed, or the final figure "
            "is measured on the runs the tuner fitted"
        )
    if args.workers is not None:
        check(check_range, "--workers", args.workers, 1)
    if args.scheduler is not None and args.engine != "dask":
        problems.add("--scheduler: only with --engine dask")
    if args.out is None:
        problems.add("--out DIR: needed (the tuned params file and the report go there)")


def _settings(args: argparse.Namespace):  # -> TuneSettings
    """The settings of checked arguments (see :func:`_check_settings`)."""
    from .tune import TuneSettings

    return TuneSettings(
        n=args.n,
        iterations=args.iterations,
        popsize=args.popsize,
        seed=args.seed,
        holdout_seed=args.holdout_seed,
        n_final=args.n_final,
        mismatch=args.mismatch,
        noise=not args.no_noise,
        duration_s=args.duration,
        max_nominal_wheel_deg=args.max_nominal_wheel_deg,
    )


def _preflight(settings, workers: int) -> None:
    from .tune import estimate_wall_s

    s = settings
    budget = f"--n {s.n} --iterations {s.iterations} --popsize {s.popsize} --n-final {s.n_final}"
    # a generation's runs are held together, then only their scores
    runs = max(s.n * s.popsize, 2 * s.n_final)
    preflight.check_memory(f"{budget} ({runs} runs at once)", runs * ROBUSTNESS_BYTES_PER_RUN)
    wall = estimate_wall_s(s, workers)
    if wall > TUNE_MAX_WALL_S:
        raise WheelarmError(
            f"{budget}: about {wall / 3600:.3g} h on {workers} worker(s), more than "
            f"{TUNE_MAX_WALL_S / 3600:g} h; not started"
        )


def _rate(res) -> str:
    return f"{100 * res.n_success / res.spec.n_runs:.1f} %"


def worse_line(result, params_written: bool, kept_old: bool) -> str:
    """The one line that says the tuned design lost to the start on the held-out seed."""
    s = result.settings
    if result.start_refused:
        return (
            f"wheelarm tune: note: the tuned design succeeds in {_rate(result.final_tuned)} of "
            f"the held-out runs (seed {s.holdout_seed}, N = {s.n_final}), the start in "
            f"{_rate(result.final_start)}, but the start breaks the search's rules "
            "(--max-nominal-wheel-deg), so controller_tuned.yaml is written"
        )
    if params_written:
        what = "controller_tuned.yaml written all the same (--keep-worse)"
    else:
        what = "controller_tuned.yaml not written (--keep-worse writes it)"
        if kept_old:
            what += "; the one already in --out is left as it was"
    return (
        f"wheelarm tune: WORSE: the tuned design succeeds in {_rate(result.final_tuned)} of "
        f"the held-out runs (seed {s.holdout_seed}, N = {s.n_final}), the start in "
        f"{_rate(result.final_start)}; {what}. Too few runs per evaluation (--n {s.n}) or "
        f"generations (--iterations {s.iterations}) fit the tuning seed's noise; bounds "
        "that leave out the start can too"
    )


def cmd_tune(args: argparse.Namespace) -> int:
    """Search the controller parameters for the best Monte Carlo outcome.

    Exit 0; EXIT_WORSE if the tuned design did worse than the start on the held-out
    seed (its params file is then not written, unless ``--keep-worse``).
    """
    import os

    from . import tune, tune_report
    from .tune_space import build_space

    # every argument problem at once, before any work
    problems = preflight.Problems()
    _check_settings(args, problems)
    space = problems.check(build_space, args.param, defaults=not args.only_params)
    loaded = problems.check(load_robot_controller, args)
    outputs = None if args.out is None else problems.check(plan_outputs, args, *TUNE_FILES)
    problems.raise_any()
    settings = _settings(args)
    robot, ctrl = loaded
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    _preflight(settings, workers)
    start_path = Path(args.controller or config_file("controller.yaml"))
    source = yaml.safe_load(start_path.read_text(encoding="utf-8"))
    est = tune.estimate_wall_s(settings, workers)
    log(
        f"tune: {len(space)} parameters, {settings.iterations + 1} x {settings.popsize} "
        f"designs x {settings.n} runs, then 2 x {settings.n_final} held out; "
        f"estimated {est / 60:.1f} min on {workers} worker(s)"
    )
    t0 = time.perf_counter()

    def progress(it, terms) -> None:
        log(
            f"tune: iteration {it.iteration}/{settings.iterations}  best objective "
            f"{it.best_objective:.4f}  success {100 * terms.success_rate:.1f} % "
            f"(seed {settings.seed}, N = {settings.n})  elapsed {time.perf_counter() - t0:.0f} s"
        )

    with tune.ChunkRunner(args.engine, workers, args.scheduler) as runner:
        result = tune.run_tune(robot, ctrl, space, settings, runner, progress)
    worse = result.worse_than_start
    # a start outside the rules (the travel bound) is no design to fall back on
    params_written = not worse or result.start_refused or args.keep_worse
    summary = tune_report.summary(result, params_file_written=params_written)
    with outputs.writing():
        from .plots import plot_tune  # matplotlib only when a figure is drawn

        written = []
        if params_written:
            text = tune_report.params_file_text(source, result, start_path.name)
            written.append(write_text_atomic(outputs.path("controller_tuned.yaml"), text))
        written += [
            write_text_atomic(outputs.path("tune.json"), json.dumps(summary, indent=1) + "\n"),
            plot_tune(summary, outputs.path("tune.png")),
            write_text_atomic(outputs.path("tune.md"), tune_report.markdown(result)),
        ]
    for w in written:
        log(f"wrote {w}")
    if worse:
        log(worse_line(result, params_written, "controller_tuned.yaml" in outputs.replaced))
    code = 0 if params_written else EXIT_WORSE
    if args.json:
        print_json(summary)
        return code
    fin = summary["final"]
    for name in ("start", "tuned"):
        f = fin[name]
        lo, hi = f["ci95_wilson"]
        print(
            f"{name}: {f['successes']}/{f['runs']} on held-out seed {fin['holdout_seed']}: "
            f"{100 * f['success_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
        )
    wall = result.wall_s
    print(f"  {summary['optimiser']['evaluations']} evaluations, wall time {wall:.0f} s")
    if not math.isfinite(result.search.objective):
        print("  no valid design was found")
    return code
