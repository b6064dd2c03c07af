"""``wheelarm robustness --physics mujoco``: the randomised-physics study's command.

The study is :mod:`wheelarm_tools.mj_robustness`; this module reads the arguments that
:func:`wheelarm_tools.cli_studies.add_robustness` declares, runs it with progress on
stderr, and writes ``mj_robustness.json`` and ``mj_robustness.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from wheelarm_control.errors import WheelarmError

from .cli_common import load_robot_controller, log, plan_outputs, print_json, write_figure_and_text

__all__ = ["MJ_ROBUSTNESS_FILES", "cmd_mj_robustness"]

#: The outputs of ``wheelarm robustness --physics mujoco --out``.
MJ_ROBUSTNESS_FILES = ("mj_robustness.png", "mj_robustness.json")


def _beside(path: Path | None) -> list[tuple[str, dict[str, Any]]]:
    """The other design's study (its mj_robustness.json), drawn beside this one."""
    if path is None:
        return []
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return [(str(data["design"]), data)]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise WheelarmError(f"--beside {path}: not an mj_robustness.json ({err})") from None


def cmd_mj_robustness(args: argparse.Namespace) -> int:
    """The study on the full MuJoCo robot from four wheels (both ``--controller`` files)."""
    from . import mj_robustness as mr

    if args.levels:
        raise WheelarmError("--levels: only with --physics model")
    if args.engine != "process":
        raise WheelarmError("--engine dask: only with --physics model (the pool runs here)")
    if not 0.0 <= args.starts_step <= 180.0:
        raise WheelarmError(f"--starts-step {args.starts_step:g}: must be in [0, 180] deg")
    robot, ctrl = load_robot_controller(args)
    beside = _beside(args.beside)
    outputs = plan_outputs(args, *MJ_ROBUSTNESS_FILES) if args.out is not None else None
    workers = args.workers or os.cpu_count() or 1
    spec = mr.MjStudySpec(
        robot,
        ctrl,
        n_runs=args.n,
        mismatch=args.mismatch,
        seed=args.seed,
        sensors=None if args.no_noise else mr.DEFAULT_SENSORS,
    )
    design = str(args.controller or "config/controller.yaml")
    runs, wall = mr.run_mj_study(spec, workers=workers, progress=mr.stderr_progress("study"))
    summary = {"design": design, **mr.mj_summary(spec, runs, wall, workers)}
    if args.starts_step > 0:
        n = round(180.0 / args.starts_step) + 1
        grid = np.linspace(-180.0, 0.0, n)
        up, s_wall = mr.starts_sweep(
            robot, ctrl, grid, workers=workers, progress=mr.stderr_progress("starts")
        )
        summary["starts"] = {
            "q3_0_deg": [-180.0, 0.0],
            "step_deg": args.starts_step,
            "starts": n,
            "upright": int(np.count_nonzero(up)),
            "upright_q3_0_deg": [float(v) for v in grid[up]],
            "wall_s": s_wall,
        }
    if outputs is not None:
        write_figure_and_text(
            outputs,
            (
                "mj_robustness.png",
                lambda path: mr.plot_mj_robustness([(design, summary), *beside], path),
            ),
            ("mj_robustness.json", lambda: json.dumps(summary, indent=1) + "\n"),
        )
    if args.json:
        print_json(summary)
        return 0
    lo, hi = summary["ci95_wilson"]
    print(
        f"{summary['successes']}/{summary['runs']} upright and at rest by "
        f"{summary['deadline_s']:g} s on MuJoCo from four wheels: "
        f"{100 * summary['success_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )
    print(f"  outcomes {summary['outcomes']}; wall {wall:.1f} s on {workers} worker(s)")
    if "starts" in summary:
        st = summary["starts"]
        print(
            f"  starts: {st['upright']}/{st['starts']} q3(0) come upright "
            f"(step {st['step_deg']:g} deg)"
        )
    if not math.isfinite(summary["max_slip_m_s_max"]):
        log("warning: a run's slip was not finite")
    return 0
