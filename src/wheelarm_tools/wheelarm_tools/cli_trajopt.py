"""``wheelarm trajopt``: is there a way up from this start on this plant, within the limits?

    wheelarm trajopt [--plant PATH] [--factors NAME=F,...] [--q3-deg DEG,...]
        [--i-max-arm A] [--i-max-wheel A] [--horizon S] [--contact-s S,...]
        [--max-iter N] [--out DIR] [--force] [--json]

For each start, :func:`wheelarm_sim.trajopt.find_way_up`: the NLP over the plant's own
discretisation, its currents replayed open loop through the plant. The limits default
to the controller file's (``i_max_arm_a``, ``i_max_wheel_a``). ``--out`` writes
``trajopt.json`` and ``trajopt.png`` (q1, q3, u1, u2 of each start against the limits).
Deterministic (IPOPT from fixed initial guesses; no random numbers).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from wheelarm_control.errors import WheelarmError

from .cli_common import (
    add_json,
    add_out,
    finite_or_null,
    load_params,
    load_robot_controller,
    log,
    plan_outputs,
    print_json,
    write_figure_and_text,
)
from .cli_studies import comma_separated_numbers
from .preflight import check_range

__all__ = ["TRAJOPT_FILES", "add_trajopt", "cmd_trajopt", "parse_factors", "plot_trajopt"]

TRAJOPT_FILES = ("trajopt.png", "trajopt.json")


def parse_factors(text: str) -> dict[str, float]:
    """``"n1=0.9,m1=1.1"`` -> {"n1": 0.9, "m1": 1.1} (WheelarmError on a bad item)."""
    out: dict[str, float] = {}
    for item in (v.strip() for v in text.split(",")):
        if not item:
            continue
        name, sep, value = item.partition("=")
        try:
            factor = float(value)
        except ValueError:
            factor = math.nan
        if not sep or not name.strip() or not (math.isfinite(factor) and factor > 0.0):
            raise WheelarmError(f"--factors: {item!r}: expected NAME=FACTOR with FACTOR > 0")
        out[name.strip()] = factor
    return out


def add_trajopt(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", type=Path, default=None, metavar="PATH",
                   help="the plant's robot file (default: --robot)")  # fmt: skip
    p.add_argument("--factors", default="", metavar="NAME=F,...",
                   help="scale the plant, e.g. n1=0.9,Kt1=0.9,m1=1.1 (a corner)")  # fmt: skip
    p.add_argument("--q3-deg", type=comma_separated_numbers, default=[-120.0],
                   metavar="DEG,...", help="starts q3(0), e.g. --q3-deg=-130,-120")  # fmt: skip
    p.add_argument("--i-max-arm", type=float, default=None, metavar="A",
                   help="arm current limit (default: the controller file's)")  # fmt: skip
    p.add_argument("--i-max-wheel", type=float, default=None, metavar="A",
                   help="wheel current limit (default: the controller file's)")  # fmt: skip
    p.add_argument("--horizon", type=float, default=5.0, metavar="S",
                   help="upright and at rest at this time [s] (default 5)")  # fmt: skip
    p.add_argument("--contact-s", type=comma_separated_numbers, default=None, metavar="S,...",
                   help="times on the floor before lift-off to try (default 0.5,0,1)")  # fmt: skip
    p.add_argument("--hold", type=float, default=10.0, metavar="S",
                   help="then the controller's LQR holds it this long [s] (10; 0: no)")  # fmt: skip
    p.add_argument("--max-iter", type=int, default=500, help="IPOPT iterations per solve (500)")
    add_out(p, "write trajopt.json and trajopt.png here")
    add_json(p)


def cmd_trajopt(args: argparse.Namespace) -> int:
    """One optimal-control check per start; prints found / not found for each."""
    from wheelarm_control.params import load_robot_params
    from wheelarm_sim import trajopt as tj

    robot, ctrl = load_robot_controller(args)
    if args.plant is not None:
        robot = load_params(load_robot_params, args.plant)
    factors = parse_factors(args.factors)
    if factors:
        robot = robot.scaled(factors)
    i_arm = ctrl.i_max_arm_a if args.i_max_arm is None else args.i_max_arm
    i_wheel = ctrl.i_max_wheel_a if args.i_max_wheel is None else args.i_max_wheel
    check_range("--i-max-arm", i_arm, 0.0, 1e3, lo_open=True, unit="A")
    check_range("--i-max-wheel", i_wheel, 0.0, 1e3, lo_open=True, unit="A")
    check_range("--horizon", args.horizon, 0.0, 60.0, lo_open=True, unit="s")
    check_range("--max-iter", args.max_iter, 1, 100_000)
    check_range("--hold", args.hold, 0.0, 600.0, unit="s")
    for q in args.q3_deg:
        check_range("--q3-deg", q, -180.0, 180.0, unit="deg")
    specs = [
        tj.TrajoptSpec(robot, math.radians(q), i_arm, i_wheel, args.horizon,
                       max_iter=args.max_iter)
        for q in args.q3_deg
    ]  # fmt: skip
    contact = None
    if args.contact_s is not None:
        for c in args.contact_s:
            check_range("--contact-s", c, 0.0, 0.9 * args.horizon, unit="s")
        contact = [round(c * specs[0].rate_hz) for c in args.contact_s]
    outputs = plan_outputs(args, *TRAJOPT_FILES) if args.out is not None else None
    import numpy as np

    from wheelarm_control.lqr import lqr_gain

    k_lq = lqr_gain(load_robot_controller(args)[0], np.diag(ctrl.q_lq), np.diag(ctrl.r_lq))
    results, rows = [], []
    for spec in specs:
        log(f"trajopt: q3(0) = {math.degrees(spec.q3_0_rad):g} deg ...")
        r = tj.find_way_up(spec, contact)
        row = r.summary()
        if args.hold > 0.0:
            _, score, p1, p2, clipped = tj.hold(spec, r.x_replay[-1], k_lq, args.hold)
            row["hold"] = {
                "until_s": args.horizon + args.hold,
                "score": score,
                "peak_u1_a": p1,
                "peak_u2_a": p2,
                "clipped": clipped,
                "upright": bool(r.found and score < 1.0 and not clipped),
            }
        results.append(r)
        rows.append(row)
    summary: dict[str, Any] = {
        "plant_factors": factors,
        "plant": str(args.plant) if args.plant is not None else "robot",
        "i_max_arm_a": i_arm,
        "i_max_wheel_a": i_wheel,
        "horizon_s": args.horizon,
        "rate_hz": specs[0].rate_hz,
        "found": sum(r.found for r in results),
        "found_and_held": sum(bool(row.get("hold", {}).get("upright")) for row in rows),
        "hold_s": args.hold,
        "starts": len(results),
        "results": rows,
        "lift_off_from_rest": _lift_off_summary(tj.static_lift_off(robot, i_arm, i_wheel)),
        "meaning": "found = IPOPT converged and the currents, replayed open loop through "
        "the plant, end upright and at rest (1 deg, 1 deg/s) within the limits; not found "
        "= no solve from the guesses tried did (a local solver: not a proof)",
    }
    if outputs is not None:
        write_figure_and_text(
            outputs,
            ("trajopt.png", lambda path: plot_trajopt(results, path)),
            ("trajopt.json", lambda: json.dumps(finite_or_null(summary), indent=1) + "\n"),
        )
    if args.json:
        print_json(summary)
        return 0
    for r, s in zip(results, rows, strict=True):
        head = f"q3(0) = {s['q3_0_deg']:g} deg: "
        if r.found:
            held = s.get("hold")
            tail = (
                ""
                if held is None
                else f"; the LQR then holds it to {held['until_s']:g} s: "
                + ("upright" if held["upright"] else "NOT upright")
                + f" (peaks {held['peak_u1_a']:.2g} A / {held['peak_u2_a']:.2g} A)"
            )
            print(
                head + f"found: up at {s['horizon_s']:g} s, lift-off at {s['lift_off_s']:g} s "
                f"(on the floor {r.contact_ticks / r.spec.rate_hz:g} s first), peaks "
                f"{s['peak_u1_a']:.2f} A / {s['peak_u2_a']:.2f} A; replay error "
                f"{s['replay_score']:.2g} of the tolerance" + tail
            )
        else:
            print(head + f"not found ({len(r.attempts)} solves; best: {r.status}, replay "
                  f"error {s['replay_score']:.3g} of the tolerance)")  # fmt: skip
    print(f"{summary['found']} of {len(results)} starts: a way up found and verified")
    return 0


def _lift_off_summary(d: dict) -> dict:
    return {
        "liftable_q3_deg": d["liftable_q3_deg"],
        "meaning": "arm angles from which the body can leave the floor from rest within the "
        "limits (quasi-static: a proof for rest, not for a swinging arm)",
    }


def plot_trajopt(results: list, path: Any) -> Any:
    """q1, q3 [deg] and u1, u2 [A] of each start's trajectory (replay), limits dashed."""
    import numpy as np
    from matplotlib.figure import Figure

    from .plots import save_png

    fig = Figure(figsize=(10, 6))
    axes = fig.subplots(2, 2, sharex=True)
    for r in results:
        label = f"q3(0) {math.degrees(r.spec.q3_0_rad):g}°" + ("" if r.found else " (not found)")
        ls = "-" if r.found else ":"
        t = r.t_s
        axes[0, 0].plot(t, np.degrees(r.x_replay[:, 0]), ls, label=label)
        axes[0, 1].plot(t, np.degrees(r.x_replay[:, 2]), ls, label=label)
        axes[1, 0].step(t[:-1], r.u[:, 0], ls, where="post", label=label)
        axes[1, 1].step(t[:-1], r.u[:, 1], ls, where="post", label=label)
    spec = results[0].spec
    for ax, lim in ((axes[1, 0], spec.i_max_arm_a), (axes[1, 1], spec.i_max_wheel_a)):
        ax.axhline(lim, color="k", ls="--", lw=0.8)
        ax.axhline(-lim, color="k", ls="--", lw=0.8, label="limit")
    for ax, title in zip(axes.flat, ("q1 [deg]", "q3 [deg]", "u1 arm [A]", "u2 wheel [A]"),
                         strict=True):  # fmt: skip
        ax.set_title(title)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    axes[1, 1].legend(fontsize=7)
    fig.suptitle("trajectory optimisation under the current limits (replayed through the plant)")
    fig.tight_layout()
    return save_png(fig, path, dpi=100)
