"""Figures in the style of the paper (matplotlib, Agg backend, PNG).

* :func:`plot_transformation`: Fig. 5/6, theta_g, q1, q2, q3, u1, u2, s1, s2 against
  time for several runs overlaid (e.g. c = 1 and c = 50), mode switches marked;
* :func:`plot_region_e`: Fig. 4, the region E of Theorem 1 in the
  (theta_g, dtheta_g) plane with trajectories;
* :func:`plot_robustness`: the Monte Carlo study (:mod:`wheelarm_tools.robustness`),
  success rate against mismatch and failure rate per parameter;
* :func:`plot_tune`: ``wheelarm tune``, the objective per iteration and the held-out
  success rate of the starting and the tuned design.

Inputs are arrays in SI units and radians; the axes show degrees. Each figure is
written to a temporary file beside the target and then renamed, so a failed plot
never leaves a half-written PNG.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, PercentFormatter
from numpy.typing import ArrayLike, NDArray

from wheelarm_control.files import write_atomic
from wheelarm_control.stability import SectionIV

if TYPE_CHECKING:
    from .robustness import StudyResult

__all__ = [
    "TransformationSeries",
    "fault_spans",
    "plot_region_e",
    "plot_robustness",
    "plot_transformation",
    "plot_tune",
    "rate_limits",
    "region_e_boundary",
    "save_png",
    "transformation_panels",
]

_MODE_NAMES = {0: "IDLE", 1: "SMC", 2: "LQR", 3: "FAULT"}
_FAULT = 3
#: The panels that show what the controller computes (theta_g, s1, s2): none in FAULT.
_CONTROLLER_PANELS = ("theta_g [deg]", "s1 [deg/s]", "s2 [deg/s]")


class TransformationSeries(Protocol):
    """What :func:`plot_transformation` reads from a run (e.g. a ``SimResult``).

    ``t (T,)`` s, ``q (T, 3)`` rad, ``u (T, 2)`` A, ``s (T, 2)`` rad/s,
    ``theta_g (T,)`` rad, ``mode (T,)`` int.
    """

    @property
    def t(self) -> NDArray[np.float64]: ...
    @property
    def q(self) -> NDArray[np.float64]: ...
    @property
    def u(self) -> NDArray[np.float64]: ...
    @property
    def s(self) -> NDArray[np.float64]: ...
    @property
    def theta_g(self) -> NDArray[np.float64]: ...
    @property
    def mode(self) -> NDArray[np.integer]: ...


def save_png(fig: Figure, out_path: str | Path, *, dpi: int = 120) -> Path:
    """Write fig as PNG via a temporary file in the target directory, then rename.

    The figure is closed in any case; a failed write leaves no file behind, and the
    final file has mode :data:`wheelarm_control.files.FILE_MODE` (0644).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    out_path : str or Path
        Its parent directories are created.
    dpi : int

    Returns
    -------
    Path
    """
    try:
        return write_atomic(out_path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
    finally:
        plt.close(fig)


def fault_spans(t: ArrayLike, mode: ArrayLike) -> list[tuple[float, float]]:
    """The intervals [t_start, t_end] in which the mode is FAULT (t_end: the next sample's
    time, or the last sample's)."""
    ta = np.asarray(t, dtype=np.float64)
    on = np.asarray(mode) == _FAULT
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    return [
        (float(ta[a]), float(ta[min(b, ta.size - 1)]))
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def transformation_panels(run: TransformationSeries) -> dict[str, NDArray[np.float64]]:
    """The eight curves of :func:`plot_transformation` (degrees, A), by panel label.

    theta_g, s1 and s2 are the controller's quantities: NaN wherever the mode is FAULT
    (the controller computes none there; a line that went on at 0 would read as the
    target reached). q1, q2, q3 are the plant's, u1, u2 the currents it was sent.
    """
    fault = np.asarray(run.mode) == _FAULT

    def ctrl(y: ArrayLike) -> NDArray[np.float64]:
        return np.where(fault, np.nan, np.asarray(y, dtype=np.float64))

    return {
        "theta_g [deg]": ctrl(np.degrees(run.theta_g)),
        "q1 [deg]": np.degrees(run.q[:, 0]),
        "q2 [deg]": np.degrees(run.q[:, 1]),
        "q3 [deg]": np.degrees(run.q[:, 2]),
        "u1 (arm) [A]": np.asarray(run.u[:, 0], dtype=np.float64),
        "u2 (wheel) [A]": np.asarray(run.u[:, 1], dtype=np.float64),
        "s1 [deg/s]": ctrl(np.degrees(run.s[:, 0])),
        "s2 [deg/s]": ctrl(np.degrees(run.s[:, 1])),
    }


def plot_transformation(
    runs: Sequence[tuple[str, TransformationSeries]],
    out_path: str | Path,
    *,
    title: str | None = None,
) -> Path:
    """Time responses of a transformation, Fig. 5 (simulation) / Fig. 6 (experiment).

    Eight panels: theta_g, q1, q2, q3 [deg], u1, u2 [A], s1, s2 [deg/s]
    (:func:`transformation_panels`). Each run is one colour; a dotted vertical line of
    that colour marks each change of its supervisor mode (e.g. SMC -> LQR), annotated
    with the new mode; a FAULT interval is shaded red on every panel, and the
    controller's curves (theta_g, s1, s2) stop where it begins.

    Parameters
    ----------
    runs : sequence of (label, series)
        E.g. ``[("c = 1", r1), ("c = 50", r50)]``; series as :class:`TransformationSeries`.
    out_path : str or Path
        PNG to write (parents are created).
    title : str or None

    Returns
    -------
    Path
        out_path.
    """
    curves = [transformation_panels(run) for _label, run in runs]
    labels = list(curves[0]) if curves else []
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True, layout="constrained")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    spans = [fault_spans(run.t, run.mode) for _label, run in runs]
    for ax, ylabel in zip(axes.T.ravel(), labels, strict=True):
        for i, (label, run) in enumerate(runs):
            colour = colours[i % len(colours)]
            for a, b in spans[i]:
                ax.axvspan(a, b, color="#d7191c", alpha=0.12, lw=0)
            ax.plot(run.t, curves[i][ylabel], color=colour, lw=1.3, label=label)
            mode = np.asarray(run.mode)
            for k in np.flatnonzero(mode[1:] != mode[:-1]) + 1:
                ax.axvline(run.t[k], color=colour, ls=":", lw=1.0)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.4)
        ax.axhline(0.0, color="0.3", lw=0.6)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    # annotate the mode switches once, on the theta_g panel
    top = axes[0, 0]
    for i, (_label, run) in enumerate(runs):
        mode = np.asarray(run.mode)
        for k in np.flatnonzero(mode[1:] != mode[:-1]) + 1:
            top.annotate(
                f"{_MODE_NAMES.get(int(mode[k]), mode[k])} at {run.t[k]:.2f} s",
                xy=(run.t[k], 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(3, -12 - 11 * i),
                textcoords="offset points",
                fontsize=8,
                color=colours[i % len(colours)],
            )
    for i, _ in enumerate(runs):
        for a, _b in spans[i]:
            top.annotate(
                "FAULT (no controller output)",
                xy=(a, 0.5),
                xycoords=("data", "axes fraction"),
                xytext=(4, 0),
                textcoords="offset points",
                fontsize=8,
                color="#d7191c",
            )
    axes[0, 0].legend(loc="upper right")
    if title:
        fig.suptitle(title)
    return save_png(fig, out_path)


def region_e_boundary(sec: SectionIV, n: int = 400) -> tuple[NDArray, NDArray]:
    """Points of the boundary V = gamma of E, Eq. (21).

    Parameters
    ----------
    sec : SectionIV
    n : int
        Number of points.

    Returns
    -------
    theta_g : ndarray (n,), rad
    dtheta_g : ndarray (n,), rad/s
    """
    chol = np.linalg.cholesky(sec.P)  # P = chol chol^T; x = sqrt(gamma) chol^-T (cos, sin)
    phi = np.linspace(0.0, 2.0 * math.pi, n)
    circle = np.stack([np.cos(phi), np.sin(phi)])
    x = math.sqrt(sec.gamma) * np.linalg.solve(chol.T, circle)
    return x[0], x[1]


def plot_region_e(
    sec: SectionIV,
    trajectories: Sequence[tuple[str, ArrayLike, ArrayLike]],
    out_path: str | Path,
    *,
    title: str | None = None,
) -> Path:
    """The region E of Theorem 1 with trajectories of (theta_g, dtheta_g), Fig. 4.

    Parameters
    ----------
    sec : SectionIV
        From :func:`wheelarm_control.stability.section4` (P, gamma).
    trajectories : sequence of (label, theta_g (T,) rad, dtheta_g (T,) rad/s)
        Drawn dashed, dash-dotted, ...; the start is marked with a cross.
    out_path : str or Path
        PNG to write.
    title : str or None

    Returns
    -------
    Path
        out_path.
    """
    fig, ax = plt.subplots(figsize=(8, 6), layout="constrained")
    bt, bdt = region_e_boundary(sec)
    ax.fill(np.degrees(bt), np.degrees(bdt), color="tab:blue", alpha=0.12)
    ax.plot(
        np.degrees(bt), np.degrees(bdt), color="tab:blue", lw=1.5,
        label=f"boundary of E (V = γ = {sec.gamma:.3g})",
    )  # fmt: skip
    styles = ["--", "-.", ":", (0, (5, 1, 1, 1, 1, 1))]
    colours = ["tab:red", "tab:green", "tab:purple", "tab:orange"]
    for i, (label, th, dth) in enumerate(trajectories):
        th_d = np.degrees(np.asarray(th, dtype=float))
        dth_d = np.degrees(np.asarray(dth, dtype=float))
        c = colours[i % len(colours)]
        ax.plot(th_d, dth_d, ls=styles[i % len(styles)], color=c, lw=1.5, label=label)
        ax.plot(th_d[:1], dth_d[:1], "x", color=c, ms=10, mew=2)
    ax.plot([0.0], [0.0], "k+", ms=10)
    ax.set_xlabel("θg [deg]")
    ax.set_ylabel("dθg/dt [deg/s]")
    ax.grid(True, alpha=0.4)
    ax.legend(loc="lower left")
    ax.set_title(title or "Region E of Theorem 1 (s1 = 0, q3 = 0); × = initial state")
    return save_png(fig, out_path)


#: The level-1 laws by the name a study figure gives them.
_LAW_NAMES = {
    "smc": "paper's SMC",
    "robust": "robust SMC",
    "super_twisting": "super-twisting SMC",
    "baseline": "baseline",
}


def plot_robustness(
    main: StudyResult, levels: Sequence[StudyResult], path: str | os.PathLike[str]
) -> Path:
    """Success rate against mismatch (95 % Wilson bars) and failure rate per parameter.

    Every label is legible: the rate labels alternate above and below their points (two
    levels 2 % apart would overlap), the axes leave room for the outermost ones, and
    the legend sits below the bars, not over them.

    Parameters
    ----------
    main : StudyResult
        The study whose per-parameter failure rates are drawn (right panel).
    levels : sequence of StudyResult
        Studies at several mismatch levels (left panel); may be empty.
    path : path-like
        PNG, written through a temporary file and renamed.

    Returns
    -------
    pathlib.Path
    """
    fig, (ax1, ax2) = plt.subplots(
        1, 2, figsize=(11.0, 4.6), gridspec_kw={"width_ratios": [1.0, 1.5]}, layout="constrained"
    )
    pts = sorted([*levels, main], key=lambda r: r.spec.mismatch)
    seen: dict[float, StudyResult] = {r.spec.mismatch: r for r in pts}
    m = np.array(sorted(seen))
    rate = np.array([seen[v].n_success / seen[v].spec.n_runs for v in m])
    ci = np.array([seen[v].interval() for v in m])
    ax1.errorbar(
        100 * m,
        100 * rate,
        yerr=100 * np.abs(ci.T - rate),
        fmt="o-",
        color="#377eb8",
        capsize=4,
        lw=1.6,
    )
    for k, (v, r) in enumerate(zip(m, rate, strict=True)):
        above = k % 2 == 0
        ax1.annotate(
            f"{100 * r:.0f} %",
            (100 * v, 100 * (ci[k, 1] if above else ci[k, 0])),
            xytext=(0, 3 if above else -3),
            textcoords="offset points",
            ha="center",
            va="bottom" if above else "top",
            fontsize=8,
        )
    span = 100 * float(m[-1] - m[0]) if m.size > 1 else 10.0
    ax1.set_xlim(100 * m[0] - 0.08 * span, 100 * m[-1] + 0.08 * span)
    ax1.set_xlabel("plant parameter mismatch +/- [%]\n(uniform, each parameter)")
    ax1.set_ylabel("success rate (95 % Wilson CI)")
    ax1.yaxis.set_major_formatter(PercentFormatter(decimals=0))
    ax1.set_ylim(-6, 108)
    ax1.grid(alpha=0.3)
    law = main.spec.controller or main.spec.ctrl.level1_law
    n = main.spec.n_runs
    ax1.set_title(
        f"{_LAW_NAMES.get(law, law)} + LQR, N = {n} per level,\nq3(0) ~ U(-130, -110) deg",
        fontsize=9.5,
    )

    sens = main.sensitivity()
    keys = [d["param"] for d in sens]
    lo = np.array([d["fail_rate_low"] or 0.0 for d in sens])
    hi = np.array([d["fail_rate_high"] or 0.0 for d in sens])
    y = np.arange(len(keys))
    ax2.barh(y - 0.2, 100 * lo, 0.4, color="#984ea3", label="factor < 1 (plant smaller)")
    ax2.barh(y + 0.2, 100 * hi, 0.4, color="#ff7f00", label="factor > 1 (plant larger)")
    ax2.set_yticks(y, keys)
    ax2.invert_yaxis()
    ax2.set_xlabel("failure rate [%] of the runs with the parameter's factor below / above 1")
    ax2.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax2.grid(axis="x", alpha=0.3)
    ax2.set_title(
        f"Which parameter: failures at +/- {100 * main.spec.mismatch:.0f} %\n"
        f"({main.spec.n_runs - main.n_success}/{main.spec.n_runs} runs failed)",
        fontsize=9.5,
    )
    return save_png(fig, path, dpi=110)


def rate_limits(rates_pct: ArrayLike, min_span: float = 10.0) -> tuple[float, float]:
    """Axis limits [%] for success rates: the data with a margin, at least ``min_span``
    percentage points wide, never beyond -2 % ... 102 %.

    A flat 0 % line would otherwise get matplotlib's +/- 0.04 around it, and a rate
    axis from 0 to 100 would flatten a search that moved from 95 % to 99 %.
    """
    r = np.asarray(rates_pct, dtype=float)
    lo, hi = float(np.min(r)), float(np.max(r))
    pad = max(0.08 * (hi - lo), 0.5 * max(0.0, min_span - (hi - lo)))
    lo, hi = lo - pad, hi + pad
    if lo < -2.0:
        lo, hi = -2.0, max(hi, min_span - 2.0)
    if hi > 102.0:
        lo, hi = min(lo, 102.0 - min_span), 102.0
    return lo, hi


def plot_tune(summary: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """``wheelarm tune``: the best objective and its success rate per iteration, and the
    held-out success rate (95 % Wilson CI) of the starting and the tuned design.

    Drawn from ``tune.json`` alone (:func:`wheelarm_tools.tune_report.summary`), so a
    committed report's figure can be drawn again from its JSON.

    Parameters
    ----------
    summary : mapping
        The ``tune.json`` object.
    path : path-like
        PNG, written through a temporary file and renamed.

    Returns
    -------
    pathlib.Path
    """
    s = summary["settings"]
    history = summary["iterations"]
    it = np.array([h["iteration"] for h in history])
    obj = np.array([h["objective"] for h in history])
    rate = 100 * np.array([h["success_rate"] for h in history])
    from .tune import INVALID_OBJECTIVE

    # a start the search's rules refuse (the travel bound) has no success rate to show
    start = summary["start_tuning_seed"]
    start_rate = None if start["objective"] >= INVALID_OBJECTIVE else 100 * start["success_rate"]
    fig, (ax1, ax2) = plt.subplots(
        1, 2, figsize=(10.5, 4.0), gridspec_kw={"width_ratios": [1.6, 1.0]}, layout="constrained"
    )
    ax1.plot(it, obj, "o-", color="#e41a1c", ms=3, lw=1.4, label="best objective")
    ax1.set_xlabel("iteration (generation; 0 = initial population)")
    ax1.set_ylabel("objective (lower is better)", color="#e41a1c")
    ax1.grid(alpha=0.3)
    twin = ax1.twinx()
    twin.plot(it, rate, "s-", color="#377eb8", ms=3, lw=1.2)
    if start_rate is not None:
        twin.axhline(start_rate, color="#377eb8", ls=":", lw=1.0)
    if start_rate is not None:
        twin.annotate(
            "start design",
            (it[0], start_rate),
            xytext=(4, 3),
            textcoords="offset points",
            ha="left",
            va="bottom",
            fontsize=8,
            color="#377eb8",
        )
    else:  # at the right end, clear of the objective's first drop
        twin.annotate(
            "start design: refused by the search's rules",
            (it[-1], rate[-1]),
            xytext=(0, -5),
            textcoords="offset points",
            ha="right",
            va="top",
            fontsize=8,
            color="#377eb8",
        )
    ax1.xaxis.set_major_locator(MaxNLocator(integer=True))
    twin.set_ylim(*rate_limits([*rate] + ([] if start_rate is None else [start_rate])))
    twin.yaxis.set_major_formatter(PercentFormatter(decimals=0))
    twin.set_ylabel(
        f"its success rate (tuning seed {s['seed']}, N = {s['runs_per_evaluation']})",
        color="#377eb8",
    )
    ax1.set_title(
        f"Search: {s['popsize']} designs per iteration, mismatch +/- {100 * s['mismatch']:.0f} %",
        fontsize=9.5,
    )
    final = summary["final"]
    names = ("start", "tuned")
    r = 100 * np.array([final[k]["success_rate"] for k in names])
    ci = 100 * np.array([final[k]["ci95_wilson"] for k in names])
    worse = r[1] < r[0] and start_rate is not None
    colours = ["#999999", "#e41a1c" if worse else "#4daf4a"]
    ax2.bar(names, r, color=colours, width=0.55)
    ax2.errorbar(names, r, yerr=np.abs(ci.T - r), fmt="none", ecolor="k", capsize=5)
    for k, v in enumerate(r):
        ax2.annotate(
            f"{v:.1f} %",
            (k, ci[k, 1]),
            xytext=(0, 4),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=9,
        )
    ax2.set_ylim(0, 112)
    ax2.yaxis.set_major_formatter(PercentFormatter(decimals=0))
    ax2.set_ylabel("success rate (95 % Wilson CI)")
    ax2.grid(axis="y", alpha=0.3)
    held = f"Held out: seed {final['holdout_seed']}, N = {final['runs']}"
    ax2.set_title(held + ("\nWORSE than the start" if worse else ""), fontsize=9.5)
    return save_png(fig, path, dpi=110)
