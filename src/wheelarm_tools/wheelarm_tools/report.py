"""A run's report as pure functions of arrays: summary numbers, Markdown, figure.

``summarize(state, true, r_m)`` takes the decoded series of ``series.load_run`` (no
bag, no ROS) and returns a JSON-able dict; ``markdown(summary)`` renders it;
``write_report`` adds the Fig. 5/6-style figure (``wheelarm_tools.plots``) and
writes the three files (each via a temporary file and rename). The figure shows a
window of the run (:func:`window`: ``--start``/``--end``, by default the
transformation and a little after it); the summary always covers the whole run.

The transformation starts at the first control tick whose mode is not IDLE (the
simulator holds the plant until that first command), so times are counted from
there, as in ``closed_loop.simulate``. The metrics use the plant's true state
(``sim/true_state``, sampled at the tick stamps) when the bag has it, else the
controller's estimate; ``source`` says which.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from wheelarm_bag.errors import BagError
from wheelarm_bag.series import StateSeries, TrueSeries
from wheelarm_control import metrics
from wheelarm_control.errors import WheelarmError
from wheelarm_control.files import write_text_atomic
from wheelarm_control.supervisor import Mode

from .preflight import Problems

_HALF_DEG = math.radians(0.5)

#: The files :func:`write_report` writes into its directory.
REPORT_FILES = ("transformation.png", "summary.json", "summary.md")


class ReportSeries(NamedTuple):
    """The transformation window of a run, ready for the metrics and the figure."""

    t: np.ndarray  # (T,) s from the first non-IDLE tick
    q: np.ndarray  # (T, 3) rad
    dq: np.ndarray  # (T, 3) rad/s
    u: np.ndarray  # (T, 2) A
    s: np.ndarray  # (T, 2) rad/s
    theta_g: np.ndarray  # (T,) rad
    mode: np.ndarray  # (T,)
    source: str


def report_series(state: StateSeries, true: TrueSeries | None) -> ReportSeries:
    """Cut the run to the transformation window and pick the state source.

    Raises
    ------
    BagError
        No tick in a mode other than IDLE (the controller never started).
    """
    live = np.flatnonzero(state.mode != int(Mode.IDLE))
    if live.size == 0:
        raise BagError("controller/state: the controller never left IDLE")
    k0 = int(live[0])
    stamp = state.stamp_ns[k0:]
    t = (stamp - stamp[0]) * 1e-9
    q, dq, source = state.q[k0:], state.dq[k0:], "controller/state"
    if true is not None and true.stamp_ns.size:
        idx = np.searchsorted(true.stamp_ns, stamp, side="right") - 1
        if idx[0] >= 0:
            q, dq, source = true.q[idx], true.dq[idx], "sim/true_state"
    return ReportSeries(
        t=t,
        q=q,
        dq=dq,
        u=state.u[k0:],
        s=state.s[k0:],  # NaN where the controller computed none (FAULT): not zeros
        theta_g=state.theta_g[k0:],
        mode=state.mode[k0:],
        source=source,
    )


#: A run counts as moving while some |dq_i| is above this [rad/s] (1 deg/s).
MOVING_RAD_S = math.radians(1.0)
#: The default window ends this long after the transformation: max(1 s, 20 % of it).
WINDOW_MARGIN_S = 1.0
WINDOW_MARGIN_FRACTION = 0.2


def default_window(series: ReportSeries) -> tuple[float, float]:
    """The figure's default window [s]: from the start of SMC to a little after the
    transformation, not the whole recording (a 65 s run would squeeze it to the left).

    The transformation ends when the run settles (q1, q3 within 0.5 deg, dq2 within
    0.5 deg/s, :func:`wheelarm_control.metrics.transformation_metrics`), or, if it never
    does, at the later of the last mode change (a FAULT) and the end of motion (every
    |dq_i| below 1 deg/s from then on). The window ends max(1 s, 20 %) after that,
    at most at the end of the run.
    """
    t = series.t
    m = metrics.transformation_metrics(t, series.q, series.dq, series.u, series.mode, r_m=1.0)
    end = m.settle_time_s
    if not math.isfinite(end):
        moving = np.flatnonzero(np.max(np.abs(series.dq), axis=1) > MOVING_RAD_S)
        switches = np.flatnonzero(series.mode[1:] != series.mode[:-1]) + 1
        last = [t[moving[-1]]] if moving.size else []
        last += [t[switches[-1]]] if switches.size else []
        end = max(last, default=float(t[-1]))
    end += max(WINDOW_MARGIN_S, WINDOW_MARGIN_FRACTION * end)
    return float(t[0]), float(min(end, t[-1]))


def window(
    series: ReportSeries, start_s: float | None = None, end_s: float | None = None
) -> tuple[float, float]:
    """The figure's window [s]: ``--start``/``--end`` (None: :func:`default_window`'s).

    Raises
    ------
    WheelarmError
        A bound outside the run (0 to its duration, from the first command) or a
        start not before the end; every problem in one line.
    """
    duration = float(series.t[-1])
    default_end = default_window(series)[1]
    problems = Problems()
    for option, v in (("--start", start_s), ("--end", end_s)):
        if v is not None and not 0.0 <= v <= duration:
            problems.add(
                f"{option} {v:g}: outside the run, which lasts {duration:.2f} s from the "
                "first command"
            )
    problems.raise_any()
    start = start_s if start_s is not None else 0.0
    if end_s is not None:
        end = end_s
    elif default_end > start:
        end = default_end
    else:  # a --start after the transformation: up to the end of the run
        end = duration
    if not start < end:
        raise WheelarmError(f"--start {start:g} --end {end:g}: the start must be before the end")
    return start, end


def crop(series: ReportSeries, start_s: float, end_s: float) -> ReportSeries:
    """The samples of ``series`` with start_s <= t <= end_s (times unchanged)."""
    keep = (series.t >= start_s) & (series.t <= end_s)
    if np.count_nonzero(keep) < 2:
        raise WheelarmError(
            f"--start {start_s:g} --end {end_s:g}: fewer than two control periods in the window"
        )
    return ReportSeries(*(a[keep] for a in series[:-1]), source=series.source)


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def summarize(series: ReportSeries, state: StateSeries, r_m: float) -> dict[str, Any]:
    """The summary of a run (JSON-able; units in the keys; None where undefined).

    Parameters
    ----------
    series : ReportSeries
        From :func:`report_series`.
    state : StateSeries
        The whole ``controller/state`` series (faults and switch time as reported).
    r_m : float
        Wheel radius [m].
    """
    m = metrics.transformation_metrics(
        series.t, series.q, series.dq, series.u, series.mode, r_m=r_m
    )
    out: dict[str, Any] = dict(m.to_json())
    t, q, dq = series.t, series.q, series.dq
    out["source"] = series.source
    out["samples"] = int(t.size)
    out["duration_s"] = float(t[-1])
    out["distance_m"] = float(r_m * (q[-1, 1] - q[0, 1]))
    out["settle_time_s"] = _num(m.settle_time_s)
    out["settle_time_q1_s"] = _num(metrics.settling_time(t, q[:, 0], _HALF_DEG))
    out["settle_time_q3_s"] = _num(metrics.settling_time(t, q[:, 2], _HALF_DEG))
    out["settle_time_theta_g_s"] = _num(
        metrics.settling_time(t, np.nan_to_num(series.theta_g, nan=np.inf), _HALF_DEG)
    )
    out["final_state"] = {
        "q1_deg": math.degrees(q[-1, 0]),
        "q2_deg": math.degrees(q[-1, 1]),
        "q3_deg": math.degrees(q[-1, 2]),
        "dq1_deg_s": math.degrees(dq[-1, 0]),
        "dq2_deg_s": math.degrees(dq[-1, 1]),
        "dq3_deg_s": math.degrees(dq[-1, 2]),
    }
    switched = state.switch_time_s[np.isfinite(state.switch_time_s)]
    out["controller_switch_time_s"] = float(switched[0]) if switched.size else None
    changes = np.flatnonzero(series.mode[1:] != series.mode[:-1]) + 1
    out["mode_switches"] = [
        {
            "t_s": float(t[k]),
            "from": Mode(int(series.mode[k - 1])).name,
            "to": Mode(int(series.mode[k])).name,
        }
        for k in changes
    ]
    faults: list[dict[str, Any]] = []
    seen: set[str] = set()
    t0 = state.stamp_ns[np.flatnonzero(state.mode != int(Mode.IDLE))[0]]
    for k, reason in enumerate(state.fault_reason):
        if reason and reason not in seen:
            seen.add(reason)
            faults.append({"t_s": float((state.stamp_ns[k] - t0) * 1e-9), "reason": reason})
    out["faults"] = faults
    out["saturated_ticks"] = int(np.count_nonzero(state.saturated))
    out["final_mode"] = Mode(int(series.mode[-1])).name
    out["verdict"] = metrics.verdict(
        t,
        q,
        dq,
        fault_time_s=faults[0]["t_s"] if faults else math.nan,
        fault_reason=faults[0]["reason"] if faults else "",
        clipped=out["saturated_ticks"],
    ).to_json()
    return out


def markdown(summary: dict[str, Any], title: str = "wheelarm run") -> str:
    """The summary as a Markdown document."""

    def fmt(v: Any, unit: str = "", digits: int = 3) -> str:
        if v is None:
            return "n/a"
        return f"{v:.{digits}f}{unit}" if isinstance(v, float) else f"{v}{unit}"

    f = summary["final_state"]
    lines = [
        f"# {title}",
        "",
        f"State from `{summary['source']}`; {summary['samples']} control periods, "
        f"{fmt(summary['duration_s'], ' s', 2)} from the first command.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| max wheel angle | {fmt(summary['max_wheel_angle_deg'], ' deg', 1)} |",
        f"| largest travel (r · max wheel angle) | {fmt(summary['max_travel_m'], ' m')} |",
        f"| distance travelled (final) | {fmt(summary['distance_m'], ' m')} |",
        f"| peak arm current u1 | {fmt(summary['peak_arm_current_a'], ' A', 2)} |",
        f"| peak wheel current u2 | {fmt(summary['peak_wheel_current_a'], ' A', 2)} |",
        f"| SMC → LQR switch | {fmt(summary['switch_time_s'], ' s', 2)} |",
        f"| upright from ({metrics.UPRIGHT.describe()}, to the end) "
        f"| {fmt(summary['settle_time_s'], ' s', 2)} |",
        f"| settling time q1 / q3 / theta_g (0.5 deg) | {fmt(summary['settle_time_q1_s'], ' s', 2)}"
        f" / {fmt(summary['settle_time_q3_s'], ' s', 2)}"
        f" / {fmt(summary['settle_time_theta_g_s'], ' s', 2)} |",
        f"| final q1, q2, q3 | {f['q1_deg']:.2f}, {f['q2_deg']:.1f}, {f['q3_deg']:.2f} deg |",
        f"| final dq1, dq2, dq3 | {f['dq1_deg_s']:.2f}, {f['dq2_deg_s']:.2f}, "
        f"{f['dq3_deg_s']:.2f} deg/s |",
        f"| final mode | {summary['final_mode']} |",
        f"| saturated periods | {summary['saturated_ticks']} |",
        "",
        "Mode switches: "
        + (
            ", ".join(
                f"{s['from']} → {s['to']} at {s['t_s']:.2f} s" for s in summary["mode_switches"]
            )
            or "none"
        ),
        "",
        "Faults: "
        + ("; ".join(f"{x['reason']} (at {x['t_s']:.2f} s)" for x in summary["faults"]) or "none"),
        "",
        f"**{summary['verdict']['line']}**",
        "",
    ]
    return "\n".join(lines)


def write_report(
    series: ReportSeries,
    summary: dict[str, Any],
    out_dir: Path | str,
    title: str = "wheelarm run",
    figure_window_s: tuple[float, float] | None = None,
) -> dict[str, Path]:
    """Write ``transformation.png``, ``summary.json`` and ``summary.md`` into ``out_dir``.

    The figure shows ``figure_window_s`` (default: :func:`default_window`) and says
    so; the summary covers the whole run.
    """
    from .plots import plot_transformation

    out = Path(out_dir)
    start, end = figure_window_s or default_window(series)
    shown = crop(series, start, end)
    duration = float(series.t[-1])
    if (start, end) != (float(series.t[0]), duration):
        title += (
            f"\nshown: {start:.2f} to {end:.2f} s of {duration:.2f} s (--start/--end); "
            "the summary numbers cover the whole run"
        )
    png = plot_transformation([(series.source, shown)], out / "transformation.png", title=title)
    js = write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    md = write_text_atomic(out / "summary.md", markdown(summary, title))
    return {"figure": png, "json": js, "markdown": md}
