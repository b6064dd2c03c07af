"""The study subcommands of ``wheelarm``: ``robustness``, ``compare``, ``roa``, ``limits``.

Each is an argument adder and a handler, registered in :data:`wheelarm_tools.cli.COMMANDS`;
the studies themselves are :mod:`wheelarm_tools.robustness`, :mod:`wheelarm_tools.compare`
and :mod:`wheelarm_tools.roa`, :mod:`wheelarm_tools.limits_sweep`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wheelarm_control.errors import WheelarmError
from wheelarm_control.params import ControllerParams, load_controller_params, load_robot_params
from wheelarm_control.share import config_file

from . import preflight
from .cli_common import (
    add_duration,
    add_json,
    add_out,
    add_workers,
    load_params,
    load_robot_controller,
    log,
    plan_outputs,
    print_json,
    write_figure_and_text,
)
from .cli_drives import add_effects, effects_of
from .preflight import check_range

__all__ = [
    "ROBUSTNESS_BYTES_PER_RUN",
    "ROBUSTNESS_FILES",
    "add_limits",
    "add_out_json",
    "add_robustness",
    "cmd_compare",
    "cmd_limits",
    "cmd_roa",
    "cmd_robustness",
    "comma_separated_numbers",
]


def comma_separated_numbers(text: str) -> list[float]:
    """``"0,0.05,0.1"`` -> [0.0, 0.05, 0.1] (argparse names this function in its error)."""
    return [float(x) for x in text.split(",")]


#: Memory kept per Monte Carlo run until the end of a study [bytes] (its ChunkResult
#: row is about 0.2 kB; with the index arrays and the chunks' bookkeeping, rounded up).
ROBUSTNESS_BYTES_PER_RUN = 1024

#: The outputs of ``wheelarm robustness --out``.
ROBUSTNESS_FILES = ("robustness.png", "robustness.json")


def _check_robustness_args(args: argparse.Namespace) -> None:
    check_range("--n", args.n, 1)
    check_range("--mismatch", args.mismatch, 0.0, 0.9)
    for m in args.levels:
        check_range("--levels: level", m, 0.0, 0.9)
    check_range("--seed", args.seed, 0)
    if args.workers is not None:
        check_range("--workers", args.workers, 1)
    if args.scheduler is not None and args.engine != "dask":
        raise WheelarmError("--scheduler: only with --engine dask")
    levels = {m for m in args.levels if m != args.mismatch}
    runs = args.n * (1 + len(levels))
    preflight.check_memory(f"--n {args.n} ({runs} runs)", runs * ROBUSTNESS_BYTES_PER_RUN)


def add_robustness(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=1000, help="number of runs N (default 1000)")
    p.add_argument(
        "--mismatch", type=float, default=0.1, help="plant parameter factors U(1-m, 1+m) (0.1)"
    )
    p.add_argument(
        "--levels",
        type=comma_separated_numbers,
        default=[],
        metavar="M1,M2,...",
        help="also run these mismatch levels for the figure (e.g. 0,0.05,0.1,0.2)",
    )
    p.add_argument("--seed", type=int, default=0, help="run i uses default_rng([seed, i])")
    p.add_argument("--no-noise", action="store_true", help="the controller sees the true state")
    add_effects(p)
    add_workers(p)
    p.add_argument("--engine", choices=("process", "dask"), default="process")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler (default LocalCluster)")
    p.add_argument(
        "--physics",
        choices=("model", "mujoco"),
        default="model",
        help="model: the batched numpy plant; mujoco: the full MuJoCo robot from four wheels "
        "with friction, damping and drive delay drawn too (docs/MUJOCO.md)",
    )
    p.add_argument(
        "--starts-step",
        type=float,
        default=0.0,
        metavar="DEG",
        help="mujoco: also the q3(0) = -180..0 deg starts on this grid (0.1 = 1801; 0 = none)",
    )
    p.add_argument(
        "--beside", type=Path, default=None, help="mujoco: another design's json in the figure"
    )
    add_out(p, "write robustness.json and .png here")
    add_json(p)


def cmd_robustness(args: argparse.Namespace) -> int:
    """Monte Carlo: success rate under plant mismatch, sensor noise and random q3(0)."""
    from . import robustness as rb

    _check_robustness_args(args)
    if args.physics == "mujoco":
        from .cli_mj_study import cmd_mj_robustness

        return cmd_mj_robustness(args)
    robot, ctrl = load_robot_controller(args)
    outputs = plan_outputs(args, *ROBUSTNESS_FILES) if args.out is not None else None
    kw = {"n_runs": args.n, "mismatch": args.mismatch, "seed": args.seed}
    kw["effects"] = effects_of(args)
    spec = rb.StudySpec(robot, ctrl, **kw, sensors=None if args.no_noise else rb.DEFAULT_SENSORS)
    eng = {"engine": args.engine, "workers": args.workers, "scheduler": args.scheduler}
    res = rb.run_study(spec, **eng)
    summary = res.summary()
    levels = [m for m in args.levels if m != args.mismatch]
    sweep = rb.mismatch_sweep(spec, levels, **eng) if levels else []
    summary["levels"] = [
        {"mismatch": r.spec.mismatch, "successes": r.n_success, "ci95_wilson": list(r.interval())}
        for r in sweep
    ]
    if outputs is not None:
        from .plots import plot_robustness  # matplotlib only when a figure is drawn

        write_figure_and_text(
            outputs,
            ("robustness.png", lambda path: plot_robustness(res, sweep, path)),
            ("robustness.json", lambda: json.dumps(summary, indent=1) + "\n"),
        )
    if args.json:
        print_json(summary)
        return 0
    lo, hi = summary["ci95_wilson"]
    print(
        f"{summary['successes']}/{summary['runs']} upright and at rest by "
        f"{summary['deadline_s']:g} s within the current limits: "
        f"{100 * summary['success_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )
    print(f"  outcomes {summary['outcomes']}")
    for lv in summary["levels"]:
        print(f"  mismatch {lv['mismatch']:g}: {lv['successes']}/{summary['runs']}")
    for w in summary["worst"]:
        print(
            f"  worst run {w['run']}: {w['outcome']}, q3(0) {w['q3_0_deg']:.1f} deg, "
            f"factors {w['largest_factors']}"
        )
    return 0


def add_out_json(p: argparse.ArgumentParser) -> None:
    add_out(p, "write the table/figure here")
    add_json(p)


def cmd_compare(args: argparse.Namespace) -> int:
    """Fig. 7 in simulation: wheel travel of the SMC and of the two-level baseline."""
    from . import compare

    robot, ctrl = load_robot_controller(args)
    outputs = plan_outputs(args, "compare_q2.png", "compare.md") if args.out is not None else None
    cmp = compare.compare(robot, ctrl)
    table = compare.markdown_table(cmp)
    if outputs is not None:
        write_figure_and_text(
            outputs,
            ("compare_q2.png", lambda path: compare.plot_compare(cmp, path)),
            ("compare.md", lambda: table),
        )
    if args.json:
        print_json(cmp.summary())
        return 0
    print(table, end="")
    return 0


def cmd_roa(args: argparse.Namespace) -> int:
    """Region of attraction over (q3(0), dq1(0)): SMC, + switch, + current limits, vs E."""
    from . import roa

    robot, ctrl = load_robot_controller(args)
    outputs = plan_outputs(args, "roa.png") if args.out is not None else None
    res = roa.region_of_attraction(robot, ctrl)
    summary = res.summary()
    if outputs is not None:
        with outputs.writing():
            png = roa.plot_roa(res, robot, ctrl, outputs.path("roa.png"))
        log(f"wrote {png}")
    if args.json:
        print_json(summary)
        return 0
    print(f"{summary['points']} initial states, {summary['start_in_e']} start in E")
    for v, c in summary["variants"].items():
        print(
            f"  {v:<18} upright: {c['success']}  (outside E: {c['success_outside_e']}, "
            f"failed inside E: {c['fail_in_e']})"
        )
    return 0


# ------------------------------------------------------------------ limits


def add_limits(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--compare",
        type=Path,
        action="append",
        default=[],
        metavar="PATH",
        help="another controller YAML to sweep beside --controller (repeatable), "
        "e.g. config/controller_robust.yaml",
    )
    p.add_argument(
        "--step-deg",
        type=float,
        default=0.1,
        metavar="DEG",
        help="q3(0) grid step from -180 to 0 deg; must divide 180 (default 0.1: 1801 starts)",
    )
    add_duration(p, 15.0, "deadline")
    add_out(p, "write limits.png and limits.json here")
    add_json(p)


def _limits_grid(step_deg: float) -> int:
    """Number of starts of the grid -180 ... 0 deg in step_deg; refuse a step that does not fit."""
    check_range("--step-deg", step_deg, 0.0, 180.0, lo_open=True, unit="deg")
    n = round(180.0 / step_deg)
    if abs(n * step_deg - 180.0) > 1e-9 * 180.0:
        raise WheelarmError(f"--step-deg {step_deg:g}: must divide 180 deg (e.g. 0.1, 1, 10)")
    return n + 1


def _check_limits_duration(duration_s: float, ctrl: ControllerParams, path: Path) -> None:
    """Refuse a deadline that is not a positive multiple of the design's control period."""
    from wheelarm_sim import plant

    try:
        n = plant.n_steps_of("--duration", duration_s, 1e-3)
        ok = n % plant.steps_per_period(ctrl.rate_hz, 1e-3) == 0
    except WheelarmError:
        ok = False
    if not ok:
        raise WheelarmError(
            f"--duration {duration_s:g}: must be a positive multiple of the control period "
            f"1/rate_hz of {path}"
        )


def _limits_designs(args: argparse.Namespace) -> list[tuple[str, ControllerParams]]:
    """(label, parameters) of --controller and each --compare file, all loaded now."""
    designs: list[tuple[str, ControllerParams]] = []
    labels: set[str] = set()
    for path in [args.controller or config_file("controller.yaml"), *args.compare]:
        ctrl = load_params(load_controller_params, path)
        _check_limits_duration(args.duration, ctrl, path)
        label, k = Path(path).stem, 2
        while label in labels:
            label, k = f"{Path(path).stem}#{k}", k + 1
        labels.add(label)
        designs.append((label, ctrl))
    return designs


def cmd_limits(args: argparse.Namespace) -> int:
    """The 1801 starts q3(0) = -180 ... 0 deg under each design's current limits."""
    from wheelarm_sim.sweep import sweep_q3_grid

    from . import limits_sweep as ls

    n = _limits_grid(args.step_deg)
    robot = load_params(load_robot_params, args.robot or config_file("robot.yaml"))
    designs = _limits_designs(args)
    outputs = plan_outputs(args, *ls.LIMITS_FILES) if args.out is not None else None
    grid = sweep_q3_grid(step_deg=args.step_deg)
    results = []
    for label, ctrl in designs:
        log(f"limits: {label}, {n} starts ...")
        results.append(ls.limits_sweep(robot, ctrl, grid, label=label, duration_s=args.duration))
    summary = ls.summary(results, args.duration)
    if outputs is not None:
        write_figure_and_text(
            outputs,
            ("limits.png", lambda path: ls.plot_limits(results, path)),
            ("limits.json", lambda: ls.json_text(results, args.duration)),
        )
    if args.json:
        print_json(summary)
        return 0
    print(ls.text_report(results, args.duration), end="")
    return 0
