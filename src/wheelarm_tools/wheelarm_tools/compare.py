"""Fig. 7 in simulation: wheel travel of the SMC and of the velocity-blind baseline.

Both controllers start from the same state (q3(0) = -120 deg by default), run on the
same nominal plant at 100 Hz with the same current limits, and see the true state.
The paper reports the largest wheel angle during the transformation: 246 deg (0.86 m)
for its SMC on the real robot, against 867 deg (3.0 m) and 642 deg (2.2 m) for the
earlier two-level methods [9] and [10].
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.controller_config import make_config
from wheelarm_control.outcome import Outcome, SuccessCriterion, evaluate
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_sim.closed_loop import closed_loop
from wheelarm_sim.plant import initial_state

__all__ = ["PAPER_TRAVEL_DEG", "Comparison", "compare", "markdown_table", "plot_compare"]

#: Largest wheel angle of Fig. 7 (experiment), deg.
PAPER_TRAVEL_DEG: dict[str, float] = {"smc": 246.0, "ref9": 867.0, "ref10": 642.0}

_LABELS = {"smc": "SMC + LQR (paper's method)", "baseline": "velocity-blind two-level baseline"}


class Comparison(NamedTuple):
    """Time series and figures of merit of both controllers.

    Attributes
    ----------
    q3_0_rad : float, rad
    r_m : float, m
        Wheel radius (travel in metres = r * angle).
    t : ndarray (T,), s
    q2_rad : dict method -> ndarray (T,), rad
    rows : list of dict
        One per method: ``method``, ``max_q2_deg``, ``max_q2_m``, ``final_q2_deg``,
        ``switch_time_s``, ``peak_arm_a``, ``peak_wheel_a``, ``clipped_ticks``,
        ``outcome``.
    """

    q3_0_rad: float
    r_m: float
    t: NDArray[np.float64]
    q2_rad: dict[str, NDArray[np.float64]]
    rows: list[dict[str, Any]]

    def summary(self) -> dict[str, Any]:
        """The JSON form of ``wheelarm compare --json``."""
        return {
            "q3_0_deg": math.degrees(self.q3_0_rad),
            "rows": self.rows,
            "paper_max_q2_deg": PAPER_TRAVEL_DEG,
        }


def compare(
    robot: RobotParams,
    ctrl: ControllerParams,
    q3_0_rad: float = math.radians(-120.0),
    duration_s: float = 20.0,
) -> Comparison:
    """Run the SMC and the baseline from the same start and measure the wheel travel.

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
        One configuration for both (gains, switch thresholds, LQR, current limits).
    q3_0_rad : float, rad
    duration_s : float, s

    Returns
    -------
    Comparison
    """
    cfg = make_config(robot, ctrl)
    x0 = initial_state(np.array([q3_0_rad]))
    crit = SuccessCriterion()
    rows = []
    q2: dict[str, NDArray[np.float64]] = {}
    t = np.empty(0)
    for method in ("smc", "baseline"):
        res = closed_loop(cfg, x0, duration_s, controller=method, record_every=1)
        t = res.t
        q2[method] = res.x[0, :, 1]
        flags = (res.clipped_ticks, res.faulted, crit, res.nonfinite, res.fell)
        out = evaluate(res.final_x, *flags)[0]
        travel = float(res.max_abs_q2_rad[0])
        rows.append(
            {
                "method": method,
                "max_q2_deg": math.degrees(travel),
                "max_q2_m": travel * robot.r,
                "final_q2_deg": math.degrees(float(res.final_x[0, 1])),
                "switch_time_s": _finite(float(res.switch_time_s[0])),
                "peak_arm_a": float(res.peak_u_a[0, 0]),
                "peak_wheel_a": float(res.peak_u_a[0, 1]),
                "clipped_ticks": int(res.clipped_ticks[0]),
                "outcome": Outcome(int(out)).name.lower(),
            }
        )
    return Comparison(float(q3_0_rad), robot.r, t, q2, rows)


def markdown_table(cmp: Comparison) -> str:
    """The comparison as a Markdown table, with the paper's experimental values."""
    lines = [
        f"| controller (simulation, q3(0) = {math.degrees(cmp.q3_0_rad):.0f} deg) "
        "| max q2 [deg] | max travel [m] | switch to LQR [s] | peak arm / wheel [A] "
        "| ticks clipped | outcome at deadline |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for row in cmp.rows:
        lines.append(
            f"| {_LABELS[row['method']]} | {row['max_q2_deg']:.0f} | {row['max_q2_m']:.2f} "
            f"| {_fmt(row['switch_time_s'])} | {row['peak_arm_a']:.2f} / {row['peak_wheel_a']:.2f} "
            f"| {row['clipped_ticks']} | {row['outcome']} |"
        )
    r = cmp.r_m
    p = PAPER_TRAVEL_DEG
    lines += [
        "",
        "| paper, Fig. 7 (real robot) | max q2 [deg] | max travel [m] |",
        "|---|---:|---:|",
        f"| proposed SMC | {p['smc']:.0f} | {math.radians(p['smc']) * r:.2f} |",
        f"| two-level method [9] | {p['ref9']:.0f} | {math.radians(p['ref9']) * r:.2f} |",
        f"| two-level method [10] | {p['ref10']:.0f} | {math.radians(p['ref10']) * r:.2f} |",
    ]
    return "\n".join(lines) + "\n"


def plot_compare(cmp: Comparison, path: str | Path) -> Path:
    """q2(t) of both controllers with their switching times (PNG, Agg).

    Parameters
    ----------
    cmp : Comparison
    path : str or Path

    Returns
    -------
    Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import save_png

    fig, ax = plt.subplots(figsize=(7.0, 3.9))
    colors = {"smc": "#377eb8", "baseline": "#e41a1c"}
    for row in cmp.rows:
        m = row["method"]
        ax.plot(cmp.t, np.degrees(cmp.q2_rad[m]), color=colors[m], lw=1.8, label=_LABELS[m])
        ts = row["switch_time_s"]
        if ts is not None:
            ax.axvline(ts, color=colors[m], ls=":", lw=1.0)
        ax.annotate(
            f"max {row['max_q2_deg']:.0f} deg ({row['max_q2_m']:.2f} m)",
            xy=(cmp.t[-1], row["max_q2_deg"]),
            xytext=(-4, 4),
            textcoords="offset points",
            ha="right",
            va="bottom",
            color=colors[m],
            fontsize=8.5,
        )
    for key, ls in (("smc", "-."), ("ref9", "--"), ("ref10", (0, (1, 2)))):
        ax.axhline(PAPER_TRAVEL_DEG[key], color="0.55", ls=ls, lw=0.9)
    ax.text(
        0.2,
        PAPER_TRAVEL_DEG["ref9"],
        "paper, real robot: 246 (SMC), 642 [10], 867 [9] deg",
        color="0.4",
        fontsize=8,
        va="bottom",
    )
    ax.set_xlabel("time [s]   (dotted: switch to LQR)")
    ax.set_ylabel("wheel angle q2 [deg]")
    sec = ax.secondary_yaxis(
        "right", functions=(lambda d: np.radians(d) * cmp.r_m, lambda m: np.degrees(m / cmp.r_m))
    )
    sec.set_ylabel("travel [m]")
    ax.set_xlim(cmp.t[0], cmp.t[-1])
    top = max(row["max_q2_deg"] for row in cmp.rows)
    ax.set_ylim(min(0.0, ax.get_ylim()[0]), 1.12 * max(top, PAPER_TRAVEL_DEG["ref9"]))
    ax.grid(alpha=0.3)
    ax.legend(loc="center right", fontsize=8.5)
    ax.set_title(
        f"Fig. 7 in simulation: wheel travel from q3(0) = {math.degrees(cmp.q3_0_rad):.0f} deg",
        fontsize=10.5,
    )
    fig.tight_layout()
    return save_png(fig, path, dpi=110)


def _finite(v: float) -> float | None:
    """v, or None for NaN (JSON has no NaN)."""
    return v if math.isfinite(v) else None


def _fmt(v: float | None) -> str:
    """Two decimals, or 'none'."""
    return "none" if v is None else f"{v:.2f}"
