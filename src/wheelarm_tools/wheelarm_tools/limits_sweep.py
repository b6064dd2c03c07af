"""The Section V sweep under the current limits, for one or more designs (``wheelarm limits``).

From x0 = (pi/2, 0, q3(0), 0, 0, 0) for each q3(0) of the Section V grid (-180 deg to
0 in 0.1 deg, 1801 starts; :func:`wheelarm_sim.sweep.sweep_q3_grid`), one run of the
batched closed loop (:func:`wheelarm_sim.closed_loop.closed_loop`) per start: nominal
plant, true state, 15 s, the design's own switch to the LQR and its configured
current limits (``i_max_arm_a`` / ``i_max_wheel_a``, 4 A / 12 A in both shipped
files): the command is clipped, as on the robot, and the plant's drives have the same
limits.

A start **comes upright** when :class:`~wheelarm_control.outcome.SuccessCriterion`
holds at the deadline with ``allow_clipping=True`` (upright and at rest; the
question is whether it gets up, not whether it stayed inside the limits); of those,
the ones whose command was never clipped are counted apart. For reference each design
is run once more with the limits lifted (:data:`LIFTED_I_MAX_A`): the peak current
it then commands is what it would need from unbounded drives.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.controller_config import make_config
from wheelarm_control.outcome import Outcome, SuccessCriterion, evaluate
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_sim.closed_loop import LoopResult, closed_loop
from wheelarm_sim.sweep import sweep_q3_grid

from .roa import initial_states

__all__ = [
    "LIFTED_I_MAX_A",
    "LIMITS_FILES",
    "DesignSweep",
    "design_summary",
    "json_text",
    "limits_sweep",
    "per_start",
    "plot_limits",
    "summary",
    "text_report",
]

Array = NDArray[np.float64]

#: The outputs of ``wheelarm limits --out``.
LIMITS_FILES = ("limits.png", "limits.json")

#: Current limit of the reference run "limits lifted" [A] (never binds).
LIFTED_I_MAX_A = 1e6

_CRIT = SuccessCriterion(allow_clipping=True)


class DesignSweep(NamedTuple):
    """One design over the grid: under its current limits, and with them lifted.

    Attributes
    ----------
    label : str
        Its name in the report (the controller file's stem).
    ctrl : ControllerParams
    q3_0_rad : ndarray (N,), rad
    outcome : ndarray (N,), int8
        :class:`Outcome` under the limits (clipping allowed).
    clipped_ticks : ndarray (N,), int
        Control ticks at which the command was clipped.
    peak_a : ndarray (N, 2), A
        Peak |current| (arm, wheel) under the limits (after clipping).
    lifted_outcome : ndarray (N,), int8
        Outcome with the limits lifted.
    lifted_peak_a : ndarray (N, 2), A
        Peak |current| (arm, wheel) the design commands with the limits lifted.
    arm_clearance : ndarray (N,)
        Least cos(q1 + q3) under the limits (closed_loop's ``min_arm_clearance``):
        below 0 the front wheels went under the floor, which the plant lets them.
    wall_s : float
        Wall time of both runs [s].
    """

    label: str
    ctrl: ControllerParams
    q3_0_rad: Array
    outcome: NDArray[np.int8]
    clipped_ticks: NDArray[np.int64]
    peak_a: Array
    lifted_outcome: NDArray[np.int8]
    lifted_peak_a: Array
    arm_clearance: Array
    wall_s: float

    @property
    def upright(self) -> NDArray[np.bool_]:
        return self.outcome == Outcome.SUCCESS

    @property
    def clipped(self) -> NDArray[np.bool_]:
        return self.clipped_ticks > 0


def _run(robot: RobotParams, ctrl: ControllerParams, x0: Array, duration_s: float) -> LoopResult:
    return closed_loop(make_config(robot, ctrl), x0, duration_s)


def limits_sweep(
    robot: RobotParams,
    ctrl: ControllerParams,
    q3_0_rad: Sequence[float] | Array | None = None,
    *,
    label: str = "controller",
    duration_s: float = 15.0,
) -> DesignSweep:
    """Run the grid of q3(0) under the design's current limits and with them lifted.

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
        The design as configured (its switch and current limits are used as they are).
    q3_0_rad : array_like (N,), rad
        Default: the Section V grid, -180 deg to 0 in 0.1 deg (1801 starts).
    label : str
    duration_s : float
        Deadline [s], a multiple of the control period.

    Returns
    -------
    DesignSweep
    """
    q3 = sweep_q3_grid() if q3_0_rad is None else np.asarray(q3_0_rad, dtype=np.float64)
    x0 = initial_states(q3, np.zeros(1)).reshape(-1, 6)
    t0 = time.perf_counter()
    lim = _run(robot, ctrl, x0, duration_s)
    lifted_ctrl = ctrl.replace(i_max_arm_a=LIFTED_I_MAX_A, i_max_wheel_a=LIFTED_I_MAX_A)
    free = _run(robot, lifted_ctrl, x0, duration_s)
    wall = time.perf_counter() - t0

    def outcome(r: LoopResult) -> NDArray[np.int8]:
        return evaluate(r.final_x, r.clipped_ticks, r.faulted, _CRIT, r.nonfinite, r.fell)

    return DesignSweep(
        label=label,
        ctrl=ctrl,
        q3_0_rad=q3,
        outcome=outcome(lim),
        clipped_ticks=lim.clipped_ticks,
        peak_a=lim.peak_u_a,
        lifted_outcome=outcome(free),
        lifted_peak_a=free.peak_u_a,
        arm_clearance=lim.min_arm_clearance,
        wall_s=wall,
    )


def _ranges(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Index ranges [i, j] (inclusive) of the runs of True in mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def _counts(out: NDArray[np.int8]) -> dict[str, int]:
    return {o.name.lower(): int(np.count_nonzero(out == o)) for o in Outcome}


def design_summary(d: DesignSweep) -> dict[str, Any]:
    """The JSON form of one design (without the per-start arrays)."""
    q3d = np.degrees(d.q3_0_rad)
    n = int(q3d.size)
    ok = d.upright
    fail_ranges = []
    for i, j in _ranges(~ok):
        counts = {k: v for k, v in _counts(d.outcome[i : j + 1]).items() if v}
        fail_ranges.append(
            {
                "from_deg": round(float(q3d[i]), 3),
                "to_deg": round(float(q3d[j]), 3),
                "starts": int(j - i + 1),
                "outcomes": counts,
            }
        )

    def deg_ranges(mask: NDArray[np.bool_]) -> list[list[float]]:
        return [[round(float(q3d[i]), 3), round(float(q3d[j]), 3)] for i, j in _ranges(mask)]

    over = (d.lifted_peak_a[:, 0] > d.ctrl.i_max_arm_a) | (
        d.lifted_peak_a[:, 1] > d.ctrl.i_max_wheel_a
    )
    k = int(np.count_nonzero(ok))
    above = d.arm_clearance >= 0.0
    lifted_k = int(np.count_nonzero(d.lifted_outcome == Outcome.SUCCESS))
    return {
        "level1_law": d.ctrl.level1_law,
        "i_max_arm_a": d.ctrl.i_max_arm_a,
        "i_max_wheel_a": d.ctrl.i_max_wheel_a,
        "starts": n,
        "upright": k,
        "upright_share": k / n,
        "upright_never_clipped": int(np.count_nonzero(ok & ~d.clipped)),
        "upright_clipped": int(np.count_nonzero(ok & d.clipped)),
        "clipped_starts": int(np.count_nonzero(d.clipped)),
        "outcomes": _counts(d.outcome),
        "upright_arm_above_floor": int(np.count_nonzero(ok & above)),
        "arm_below_floor_starts": int(np.count_nonzero(~above)),
        "arm_below_floor_ranges_deg": deg_ranges(~above),
        "upright_ranges_deg": deg_ranges(ok),
        "upright_never_clipped_ranges_deg": deg_ranges(ok & ~d.clipped),
        "failure_ranges": fail_ranges,
        "clipped_ranges_deg": deg_ranges(d.clipped),
        "limits_lifted": {
            "upright": lifted_k,
            "upright_share": lifted_k / n,
            "peak_arm_a_max": float(np.max(d.lifted_peak_a[:, 0])),
            "peak_wheel_a_max": float(np.max(d.lifted_peak_a[:, 1])),
            "over_limit_starts": int(np.count_nonzero(over)),
            "over_limit_ranges_deg": deg_ranges(over),
        },
        "wall_s": d.wall_s,
    }


def summary(designs: Sequence[DesignSweep], duration_s: float = 15.0) -> dict[str, Any]:
    """The JSON form of ``wheelarm limits --json``: the grid and one entry per design."""
    q3d = np.degrees(designs[0].q3_0_rad)
    step = float(q3d[1] - q3d[0]) if q3d.size > 1 else 0.0
    return {
        "grid_q3_0_deg": [float(q3d[0]), float(q3d[-1])],
        "step_deg": round(step, 9),
        "starts": int(q3d.size),
        "dq1_0_deg_s": 0.0,
        "duration_s": duration_s,
        "plant": "nominal, true state",
        "success": "upright and at rest at the deadline (1 deg, 1 deg/s), clipping allowed",
        "designs": {d.label: design_summary(d) for d in designs},
    }


def per_start(d: DesignSweep) -> dict[str, list[Any]]:
    """The per-start arrays of one design (for limits.json), currents in A to 1 mA."""
    return {
        "outcome": [Outcome(int(o)).name.lower() for o in d.outcome],
        "clipped_ticks": [int(c) for c in d.clipped_ticks],
        "peak_arm_a": np.round(d.peak_a[:, 0], 3).tolist(),
        "peak_wheel_a": np.round(d.peak_a[:, 1], 3).tolist(),
        "lifted_outcome": [Outcome(int(o)).name.lower() for o in d.lifted_outcome],
        "lifted_peak_arm_a": np.round(d.lifted_peak_a[:, 0], 3).tolist(),
        "lifted_peak_wheel_a": np.round(d.lifted_peak_a[:, 1], 3).tolist(),
    }


def json_text(designs: Sequence[DesignSweep], duration_s: float = 15.0) -> str:
    """limits.json: the summary (indented), q3_0_deg and the per-start arrays (one line each)."""
    text = json.dumps(summary(designs, duration_s), indent=1, allow_nan=False)
    q3d = np.round(np.degrees(designs[0].q3_0_rad), 6).tolist()
    parts = [f' "q3_0_deg": {json.dumps(q3d)},', ' "per_start": {']
    for k, d in enumerate(designs):
        rows = [f'   "{name}": {json.dumps(v)}' for name, v in per_start(d).items()]
        end = "" if k == len(designs) - 1 else ","
        parts.append(f"  {json.dumps(d.label)}: {{\n" + ",\n".join(rows) + f"\n  }}{end}")
    return text[: text.rindex("}")].rstrip() + ",\n" + "\n".join(parts) + "\n }\n}\n"


# ------------------------------------------------------------------ figure

#: Colour of each outcome band (upright split by whether the command was ever clipped).
_BANDS = (
    ("upright, never clipped", "#1a9641"),
    ("upright, clipped on the way", "#a6d96a"),
    ("fell back to the floor, or a fault (safety stop)", "#d7191c"),
    ("still moving at the deadline", "#fdae61"),
    ("not upright at the deadline", "#7b3294"),
    ("diverged (non-finite)", "#000000"),
)
_DESIGN_COLOURS = ("#2166ac", "#e66101", "#5e3c99", "#018571")


def _band_codes(d: DesignSweep) -> NDArray[np.int8]:
    codes = np.full(d.outcome.shape, 4, dtype=np.int8)
    codes[(d.outcome == Outcome.FAULT) | (d.outcome == Outcome.FELL)] = 2
    codes[d.outcome == Outcome.MOVING] = 3
    codes[d.outcome == Outcome.NONFINITE] = 5
    codes[d.upright & d.clipped] = 1
    codes[d.upright & ~d.clipped] = 0
    return codes


def plot_limits(designs: Sequence[DesignSweep], path: str | Path) -> Path:
    """Outcome bands, peak |wheel| and |arm| current and time at a limit over q3(0) (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .plots import save_png

    q3d = np.degrees(designs[0].q3_0_rad)
    step = float(q3d[1] - q3d[0]) if q3d.size > 1 else 1.0
    nd = len(designs)
    fig, axes = plt.subplots(
        4, 1, figsize=(10.5, 9.6), sharex=True,
        gridspec_kw={"height_ratios": [0.45 * nd, 2.2, 2.2, 1.4]},
    )  # fmt: skip
    ax_band, ax_w, ax_a, ax_t = axes
    cmap = ListedColormap([c for _, c in _BANDS])
    norm = BoundaryNorm(np.arange(-0.5, len(_BANDS)), cmap.N)
    codes = np.stack([_band_codes(d) for d in designs])
    ax_band.pcolormesh(
        q3d, np.arange(nd), codes, cmap=cmap, norm=norm, shading="nearest", rasterized=True
    )
    ax_band.set_yticks(np.arange(nd))
    ax_band.set_yticklabels(
        [
            f"{d.label} ({d.ctrl.level1_law})\n{int(np.count_nonzero(d.upright))}/{q3d.size} up"
            for d in designs
        ],
        fontsize=8.5,
    )
    ax_band.set_ylim(nd - 0.5, -0.5)
    ax_band.set_title("outcome at the deadline under the current limits", fontsize=9.5, loc="left")
    limit_seen: set[tuple[int, float]] = set()
    for k, d in enumerate(designs):
        col = _DESIGN_COLOURS[k % len(_DESIGN_COLOURS)]
        for ax, j in ((ax_w, 1), (ax_a, 0)):
            ax.plot(q3d, d.peak_a[:, j], color=col, lw=1.6, label=f"{d.label}: under the limits")
            ax.plot(
                q3d, d.lifted_peak_a[:, j], color=col, lw=1.0, ls="--",
                label=f"{d.label}: limits lifted (demand)",
            )  # fmt: skip
            lim = d.ctrl.i_max_wheel_a if j == 1 else d.ctrl.i_max_arm_a
            if (j, lim) not in limit_seen:
                limit_seen.add((j, lim))
                ax.axhline(lim, color="k", lw=1.0, ls=":", label=f"limit {lim:g} A")
        ax_t.plot(q3d, d.clipped_ticks / d.ctrl.rate_hz, color=col, lw=1.3, label=d.label)
    for ax, name, j in ((ax_w, "wheel", 1), (ax_a, "arm", 0)):
        lims = [d.ctrl.i_max_wheel_a if j == 1 else d.ctrl.i_max_arm_a for d in designs]
        demand = max(float(np.max(d.lifted_peak_a[:, j])) for d in designs)
        ax.set_ylim(0.0, max(demand, max(lims)) * 1.06)
        ax.set_ylabel(f"peak |{name} current| [A]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7.5, loc="upper left", ncol=2, framealpha=0.85)
    ax_t.set_ylabel("time clipped [s]")
    ax_t.grid(alpha=0.3)
    ax_t.legend(fontsize=7.5, loc="upper left")
    ax_t.set_xlabel("initial arm angle q3(0) [deg]")
    ax_t.set_xlim(q3d[0] - step / 2, q3d[-1] + step / 2)
    for ax in axes:
        ax.axvline(-120.0, color="0.4", lw=0.8, ls="-.")
    handles = [Patch(color=c, label=name) for name, c in _BANDS[:5]]
    handles.append(Line2D([], [], color="0.4", lw=0.8, ls="-.", label="q3(0) = -120 deg"))
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    limits = sorted(
        {f"{d.ctrl.i_max_arm_a:g} A arm / {d.ctrl.i_max_wheel_a:g} A wheel" for d in designs}
    )
    fig.suptitle(
        f"Transformation under the current limits ({', '.join(limits)}): {q3d.size} starts "
        f"q3(0) = {q3d[0]:g}...{q3d[-1]:g} deg,\ndq1(0) = 0, nominal plant, true state, "
        "commands clipped at the limits",
        fontsize=11,
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    return save_png(fig, path, dpi=110)


#: Outcome names in the text report.
_TEXT_NAMES = {
    "fell": "fell back to the floor",
    "fault": "fault (safety stop)",
    "moving": "still moving",
    "not_upright": "not upright",
    "nonfinite": "diverged",
    "overcurrent": "over current",
}


def _outcome_text(counts: dict[str, int]) -> str:
    return ", ".join(
        f"{_TEXT_NAMES.get(k, k)} {v}" for k, v in counts.items() if v and k != "success"
    )


def text_report(designs: Sequence[DesignSweep], duration_s: float) -> str:
    """The plain-text report of ``wheelarm limits``."""
    s = summary(designs, duration_s)
    lines = [
        f"Under the current limits: q3(0) = {s['grid_q3_0_deg'][0]:g} ... "
        f"{s['grid_q3_0_deg'][1]:g} deg in {s['step_deg']:g} deg ({s['starts']} starts), "
        f"dq1(0) = 0, nominal plant, true state, {duration_s:g} s"
    ]
    for label, d in s["designs"].items():
        n = d["starts"]
        lines.append(
            f"{label} (level 1: {d['level1_law']}, limits {d['i_max_arm_a']:g} A arm / "
            f"{d['i_max_wheel_a']:g} A wheel)"
        )
        lines.append(
            f"  upright and at rest  {d['upright']}/{n} ({100 * d['upright_share']:.1f} %), "
            f"{d['upright_never_clipped']} never clipped, {d['upright_clipped']} clipped"
        )
        spans = ", ".join(f"{a:g}...{b:g}" for a, b in d["upright_never_clipped_ranges_deg"])
        lines.append(f"  never clipped, up    q3(0) in {spans or 'none'} deg")
        below = ", ".join(f"{a:g}...{b:g}" for a, b in d["arm_below_floor_ranges_deg"])
        lines.append(
            f"  arm under the floor  {d['arm_below_floor_starts']} starts"
            + (f" (q3(0) in {below} deg)" if below else "")
            + f"; upright with the arm above it {d['upright_arm_above_floor']}/{n}"
        )
        lines.append(f"  failed               {_outcome_text(d['outcomes']) or 'none'}")
        for r in d["failure_ranges"]:
            what = _outcome_text(r["outcomes"])
            lines.append(f"    q3(0) {r['from_deg']:7.1f} ... {r['to_deg']:7.1f} deg: {what}")
        lf = d["limits_lifted"]
        lines.append(
            f"  limits lifted        {lf['upright']}/{n} upright; peak demand "
            f"{lf['peak_arm_a_max']:.1f} A arm, {lf['peak_wheel_a_max']:.1f} A wheel; "
            f"{lf['over_limit_starts']} starts ask for more than the limits"
        )
        lines.append(f"  wall time            {d['wall_s']:.1f} s")
    return "\n".join(lines) + "\n"
