"""What ``wheelarm tune`` writes: the ROS params file, ``tune.json`` and ``tune.md``.

The params file is the whole controller file in the ``/**: ros__parameters:`` form
of ``config/controller.yaml`` (the node-only keys of the starting file kept), with
the searched values replaced: ``ros2 run wheelarm_control controller --ros-args
--params-file <it>`` and ``wheelarm robustness --controller <it>`` both load it. Its
header says how it was made; it names no path and no time, so the same command
writes the same file.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Mapping
from typing import Any

import yaml

from wheelarm_control.params import parameters_entry

from .robustness import StudyResult
from .tune import TuneResult

__all__ = ["final_json", "markdown", "params_file_text", "summary"]


def final_json(res: StudyResult) -> dict[str, Any]:
    """The held-out Monte Carlo of one design: successes, rate, 95 % Wilson CI."""
    s = res.summary(worst=0)
    return {
        "runs": s["runs"],
        "successes": s["successes"],
        "success_rate": s["success_rate"],
        "ci95_wilson": s["ci95_wilson"],
        "outcomes": s["outcomes"],
        "max_wheel_travel_deg_median": s["max_wheel_travel_deg_median"],
        "peak_wheel_a_max": _finite_or_none(s["peak_wheel_a_max"]),
    }


def _finite_or_none(v: float) -> float | None:
    """JSON has no NaN (a run that diverged has a NaN peak)."""
    return v if math.isfinite(v) else None


def _percent(res: StudyResult) -> str:
    lo, hi = res.interval()
    rate = res.n_success / res.spec.n_runs
    return f"{100 * rate:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"


def params_file_text(source: Any, result: TuneResult, start_name: str) -> str:
    """The tuned params file: ``source`` (the starting file's YAML) with the changes."""
    key, found = parameters_entry(source)
    params = {**found, **result.changes}
    s = result.settings
    labels = textwrap.wrap("Searched: " + ", ".join(d.label for d in result.space) + ".", 86)
    header = [
        f"# Tuned by `wheelarm tune` from {start_name}: the design with the best Monte Carlo",
        f"# objective (success rate, wheel travel, peak current) on seed {s.seed}, "
        f"N = {s.n} per evaluation,",
        f"# {s.iterations} generations of {s.popsize}, mismatch U(1 -/+ {s.mismatch:g}), "
        f"{'sensor noise' if s.noise else 'no sensor noise'}, deadline {s.duration_s:g} s.",
        *(
            [
                f"# Refused: designs whose nominal run from -120 deg turns the wheels beyond "
                f"{s.max_nominal_wheel_deg:g} deg."
            ]
            if s.max_nominal_wheel_deg is not None
            else []
        ),
        f"# Held out (seed {s.holdout_seed}, N = {s.n_final}): "
        f"this design {_percent(result.final_tuned)},",
        f"# the starting design {_percent(result.final_start)}.",
        *(f"# {line}" for line in labels),
        "# Load with --ros-args --params-file <this file>, or wheelarm robustness --controller.",
    ]
    body = yaml.safe_dump(
        {key: {"ros__parameters": params}}, sort_keys=False, default_flow_style=None, width=100
    )
    return "\n".join(header) + "\n" + body


def summary(result: TuneResult, *, params_file_written: bool = True) -> dict[str, Any]:
    """``tune.json``: settings, space, the objective per iteration, the final figures.

    ``final.worse_than_start``: the tuned design did worse on the held-out seed;
    ``final.start_refused``: the start breaks the search's rules (then that is no loss);
    ``params_file_written``: whether controller_tuned.yaml was written (see cli_tune).
    """
    s = result.settings
    search = result.search
    return {
        "settings": {
            "runs_per_evaluation": s.n,
            "iterations": s.iterations,
            "popsize": s.popsize,
            "seed": s.seed,
            "holdout_seed": s.holdout_seed,
            "n_final": s.n_final,
            "mismatch": s.mismatch,
            "sensor_noise": s.noise,
            "deadline_s": s.duration_s,
            "max_nominal_wheel_deg": s.max_nominal_wheel_deg,
        },
        "objective": {
            "formula": "(1 - success_rate) + w_travel * mean_wheel_travel_rev "
            "+ w_current * mean_peak_current_fraction",
            **dataclasses.asdict(s.weights),
        },
        "optimiser": {
            "method": "scipy.optimize.differential_evolution (best1bin, deferred, no polish)",
            "evaluations": search.evaluations,
            "message": search.message,
        },
        "space": [
            {
                "name": d.label,
                "lo": d.lo,
                "hi": d.hi,
                "scale": "log" if d.log else "linear",
                "start": _value(result.start.to_mapping(), d.name, d.index),
                "tuned": _value(result.changes, d.name, d.index),
            }
            for d in result.space
        ],
        "start_tuning_seed": result.start_terms.to_json(),
        "iterations": [
            {
                "iteration": it.iteration,
                "evaluations": it.evaluations,
                "elapsed_s": it.elapsed_s,
                **t.to_json(),
            }
            for it, t in zip(search.history, result.history_terms, strict=True)
        ],
        "final": {
            "holdout_seed": s.holdout_seed,
            "runs": s.n_final,
            "start": final_json(result.final_start),
            "tuned": final_json(result.final_tuned),
            "worse_than_start": result.worse_than_start,
            "start_refused": result.start_refused,
        },
        "params_file_written": params_file_written,
        "changes": result.changes,
        "engine": result.final_tuned.engine,
        "workers": result.final_tuned.workers,
        "wall_s": result.wall_s,
    }


def _value(mapping: Mapping[str, Any], name: str, index: int | None) -> float:
    v = mapping[name]
    return float(v if index is None else v[index])


def markdown(result: TuneResult) -> str:
    """``tune.md``: the held-out figures and the changed parameters as tables."""
    s = result.settings
    rows = [
        "| design | success (held out) | 95 % CI (Wilson) | median max wheel angle |",
        "| --- | --- | --- | --- |",
    ]
    for name, res in (("start", result.final_start), ("tuned", result.final_tuned)):
        lo, hi = res.interval()
        travel = res.summary(worst=0)["max_wheel_travel_deg_median"]
        shown = "-" if travel is None else f"{travel:.0f} deg"
        rows.append(
            f"| {name} | {res.n_success}/{res.spec.n_runs} | "
            f"{100 * lo:.1f}-{100 * hi:.1f} % | {shown} |"
        )
    start = result.start.to_mapping()
    params = ["", "| parameter | start | tuned | bounds |", "| --- | --- | --- | --- |"]
    for d in result.space:
        a = _value(start, d.name, d.index)
        b = _value(result.changes, d.name, d.index)
        scale = ", log" if d.log else ""
        params.append(f"| {d.label} | {a:.4g} | {b:.4g} | [{d.lo:g}, {d.hi:g}{scale}] |")
    head = [
        "# wheelarm tune",
        "",
        f"Tuning seed {s.seed}, N = {s.n} per evaluation, {s.iterations} generations of "
        f"{s.popsize}, mismatch {s.mismatch:g}, {'noise' if s.noise else 'no noise'}, "
        f"{s.duration_s:g} s; held out: seed {s.holdout_seed}, N = {s.n_final}; "
        f"wall time {result.wall_s:.0f} s.",
        "",
    ]
    tail = ["", f"Objective: {summary(result)['objective']['formula']}."]
    if result.worse_than_start and not result.start_refused:
        tail.append(
            "**Worse than the start on the held-out seed**: the search fitted the noise of "
            "the tuning seed (raise --n and --iterations); keep the starting design."
        )
    if not math.isfinite(result.search.objective):
        tail.append("No design was valid.")
    return "\n".join(head + rows + params + tail) + "\n"
