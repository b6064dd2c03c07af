"""Randomised physics on the full MuJoCo robot: ``wheelarm robustness --physics mujoco``.

Each run is the whole transformation as the nodes run it
(:func:`~wheelarm_sim.lockstep.run_lockstep`: the simulator's
:class:`~wheelarm_sim.sim_run.SimRun` with ``physics: mujoco`` and the controller's
tick, lockstep at 100 Hz): at rest on four wheels, the arm lift to q3(0), then the
design's SMC and LQR, the study's sensor chain
(:data:`wheelarm_tools.robustness.DEFAULT_SENSORS`). Run i draws from its own generator
``default_rng([seed, i])`` (independent of how runs are split over processes):

1. a factor ``U(1 - m, 1 + m)`` for each mass and inertia (m1..m4, J1..J4) of the
   plant; the controller keeps the nominal model;
2. ``q3(0) ~ U(q3_lo, q3_hi)`` (the lift's target and the controller's start);
3. the wheels' floor friction ``U(0.4, 1.2)`` (the body's skid keeps its 0.1);
4. viscous damping of each arm joint ``U(0, 0.5)`` and of each wheel joint
   ``U(0, 0.05)`` N m s/rad (a 150:1 and a 30:1 gearbox reflect the motor's losses by
   n^2: 1e-5 N m s/rad of motor damping is 0.2 and 0.01 at the joint);
5. the drives' delay, a whole number of ms in [0, 10] (the current the drive sets lags
   the command's stamp);
6. the seed of the run's sensor noise.

Success is :class:`~wheelarm_control.outcome.SuccessCriterion` at the deadline (upright
and at rest, no fall, no fault, finite; never clipped at a current limit unless
``allow_clipping``), as in today's study. MuJoCo's integrator is ``implicitfast``
(3x RK4's speed; the agreement with the numpy model stays inside issue 22's
tolerances, docs/MUJOCO.md).

:func:`starts_sweep` is the q3(0) sweep of Section V on the full robot (nominal
plant, no sensor noise, the design's 4 A / 12 A limits, clipping allowed: does it come
upright?).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.outcome import Outcome, SuccessCriterion, confidence_interval, evaluate
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_sim.sensors import SensorParams
from wheelarm_sim.sim_params import SimulatorParams
from wheelarm_sim.sweep import process_pool

from .robustness import DEFAULT_SENSORS

__all__ = [
    "MJ_MISMATCH_KEYS",
    "MjRuns",
    "MjStudySpec",
    "draw_mj_run",
    "mj_summary",
    "plot_mj_robustness",
    "run_mj_chunk",
    "run_mj_study",
    "starts_sweep",
]

Array = NDArray[np.float64]

#: The plant parameters the study mismatches: masses and inertias.
MJ_MISMATCH_KEYS: tuple[str, ...] = ("m1", "m2", "m3", "m4", "J1", "J2", "J3", "J4")


@dataclass(frozen=True, slots=True)
class MjStudySpec:
    """A randomised-physics study (picklable; sent to the workers)."""

    robot: RobotParams
    ctrl: ControllerParams
    n_runs: int = 400
    mismatch: float = 0.1
    seed: int = 0
    q3_0_range_rad: tuple[float, float] = (math.radians(-130.0), math.radians(-110.0))
    duration_s: float = 15.0
    sensors: SensorParams | None = DEFAULT_SENSORS
    friction_range: tuple[float, float] = (0.4, 1.2)
    arm_damping_range_nms: tuple[float, float] = (0.0, 0.5)
    wheel_damping_range_nms: tuple[float, float] = (0.0, 0.05)
    delay_range_ms: tuple[int, int] = (0, 10)
    skid_friction: float = 0.1
    integrator: str = "implicitfast"
    criterion: SuccessCriterion = field(default_factory=SuccessCriterion)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_runs, int) and self.n_runs >= 1):
            raise ParamError(f"robustness.n_runs = {self.n_runs!r}: must be an int >= 1")
        if not 0.0 <= self.mismatch <= 0.9:
            raise ParamError(f"robustness.mismatch = {self.mismatch!r}: must be in [0, 0.9]")
        lo, hi = self.delay_range_ms
        if not 0 <= lo <= hi <= round(1e3 / self.ctrl.rate_hz):
            raise ParamError(
                f"robustness.delay_range_ms = {self.delay_range_ms!r}: must lie in one "
                "control period"
            )


class MjDraw(NamedTuple):
    """The random draws of one run."""

    factors: Array
    q3_0_rad: float
    friction: float
    arm_damping_nms: float
    wheel_damping_nms: float
    delay_ms: int
    sensor_seed: int


def draw_mj_run(spec: MjStudySpec, i: int) -> MjDraw:
    """Run i's draws, from ``default_rng([seed, i])`` in a fixed order."""
    g = np.random.default_rng([int(spec.seed), int(i)])
    m = spec.mismatch
    factors = g.uniform(1.0 - m, 1.0 + m, len(MJ_MISMATCH_KEYS))
    q3_0 = float(g.uniform(*spec.q3_0_range_rad))
    friction = float(g.uniform(*spec.friction_range))
    arm_d = float(g.uniform(*spec.arm_damping_range_nms))
    wheel_d = float(g.uniform(*spec.wheel_damping_range_nms))
    lo, hi = spec.delay_range_ms
    delay = int(g.integers(lo, hi + 1))
    return MjDraw(factors, q3_0, friction, arm_d, wheel_d, delay, int(g.integers(2**31)))


class MjRuns(NamedTuple):
    """Results of runs ``index`` (arrays over those runs)."""

    index: NDArray[np.int64]
    factors: Array
    q3_0_rad: Array
    friction: Array
    arm_damping_nms: Array
    wheel_damping_nms: Array
    delay_ms: Array
    outcome: NDArray[np.int8]
    final_x: Array
    clipped_ticks: NDArray[np.int64]
    max_abs_q2_rad: Array
    switch_time_s: Array
    lift_off_s: Array
    max_slip_m_s: Array
    max_drift_m: Array


def _sim_config(spec: MjStudySpec, d: MjDraw) -> Any:
    from wheelarm_sim.mjcf import MjcfOptions
    from wheelarm_sim.sim_run import SimConfig

    values = {
        **SimulatorParams.defaults().to_mapping(),
        "physics": "mujoco",
        "clock_mode": "lockstep",
        "duration_s": spec.duration_s,
        "initial_q3_deg": math.degrees(d.q3_0_rad),
        "mujoco_integrator": spec.integrator,
        "floor_friction": d.friction,
        "skid_friction": spec.skid_friction,
        "seed": d.sensor_seed,
        **(spec.sensors or SensorParams.off()).to_mapping(),
        **{f"plant_scale.{k}": float(f) for k, f in zip(MJ_MISMATCH_KEYS, d.factors, strict=True)},
    }
    cfg = SimConfig.from_params(SimulatorParams.from_mapping(values), spec.robot)
    mj = replace(
        cfg.mjcf or MjcfOptions(),
        arm_damping_nms=d.arm_damping_nms,
        wheel_damping_nms=d.wheel_damping_nms,
    )
    return replace(cfg, mjcf=mj)


def run_mj_chunk(spec: MjStudySpec, index: Sequence[int], q3_grid: Array | None = None) -> MjRuns:
    """Simulate runs ``index`` one after the other (MuJoCo steps one model at a time).

    ``q3_grid``: run i starts at q3_grid[i] [rad] instead of its drawn q3(0).
    """
    from wheelarm_sim.lockstep import run_lockstep

    cfg = make_config(spec.robot, spec.ctrl)
    rows = []
    for i in index:
        d = draw_mj_run(spec, int(i))
        if q3_grid is not None:
            d = d._replace(q3_0_rad=float(q3_grid[int(i)]))
        sim = _sim_config(spec, d)
        run, info = run_lockstep(sim, cfg, drive_delay_steps=d.delay_ms * sim.dt_ns // 1_000_000)
        fs = run.floor_summary()
        v = run.verdict()
        x = np.array(run.x, dtype=float)
        faulted = info["mode"] == "FAULT" or not math.isnan(run.fault_s)
        fell = not math.isnan(run.fell_s)
        out = evaluate(
            x[None],
            [info["saturated_ticks"]],
            [faulted],
            spec.criterion,
            [bool(run.diverged)],
            [fell or v.outcome == "fell"],
        )[0]
        sw = info["switch_time_s"]
        lo = fs.get("body_left_floor_s")
        rows.append(
            (
                int(i), d.factors, d.q3_0_rad, d.friction, d.arm_damping_nms,
                d.wheel_damping_nms, d.delay_ms, int(out), x, info["saturated_ticks"],
                run.max_abs_q2, math.nan if sw is None else sw,
                math.nan if lo is None else lo, fs["slip"]["max_speed_m_s"],
                fs["slip"]["max_drift_m"],
            )
        )  # fmt: skip
    cols = list(zip(*rows, strict=True)) if rows else [[] for _ in MjRuns._fields]
    dtypes = (np.int64, float, float, float, float, float, float, np.int8, float, np.int64)
    arrays = [np.array(c, dtype=dt) for c, dt in zip(cols[:10], dtypes, strict=True)]
    arrays += [np.array(c, dtype=float) for c in cols[10:]]
    arrays[1] = arrays[1].reshape(len(rows), len(MJ_MISMATCH_KEYS))
    arrays[8] = arrays[8].reshape(len(rows), 6)
    return MjRuns(*arrays)


def _concat(parts: Sequence[MjRuns]) -> MjRuns:
    joined = MjRuns(*(np.concatenate(a) for a in zip(*parts, strict=True)))
    order = np.argsort(joined.index, kind="stable")
    return MjRuns(*(a[order] for a in joined))


def run_mj_study(
    spec: MjStudySpec,
    *,
    workers: int = 1,
    chunk_runs: int = 8,
    progress: Callable[[int, int], None] | None = None,
    q3_grid: Array | None = None,
) -> tuple[MjRuns, float]:
    """All runs of the study on a process pool (workers = 1: inline); (runs, wall [s]).

    ``progress(done, total)`` is called after each chunk. The result does not depend on
    workers or chunk_runs. ``q3_grid``: as :func:`run_mj_chunk`.
    """
    chunks = [c for c in np.array_split(np.arange(spec.n_runs), -(-spec.n_runs // chunk_runs))]
    t0 = time.perf_counter()
    parts: list[MjRuns] = []
    done = 0
    if workers <= 1:
        for c in chunks:
            parts.append(run_mj_chunk(spec, c, q3_grid))
            done += c.size
            if progress:
                progress(done, spec.n_runs)
    else:
        with process_pool(min(workers, len(chunks))) as pool:
            futures = [pool.submit(run_mj_chunk, spec, c, q3_grid) for c in chunks]
            for f in as_completed(futures):
                part = f.result()
                parts.append(part)
                done += part.index.size
                if progress:
                    progress(done, spec.n_runs)
    return _concat(parts), time.perf_counter() - t0


def stderr_progress(label: str) -> Callable[[int, int], None]:
    """A progress callback printing ``label: done/total`` on stderr (every ~10 %)."""
    state = {"last": -1}

    def show(done: int, total: int) -> None:
        step = max(1, total // 10)
        if done == total or done // step != state["last"]:
            state["last"] = done // step
            print(f"{label}: {done}/{total} runs", file=sys.stderr, flush=True)

    return show


def _rate(ok: NDArray[np.bool_]) -> dict[str, Any]:
    n, k = int(ok.size), int(np.count_nonzero(ok))
    lo, hi = confidence_interval(k, n, 0.95, "wilson") if n else (math.nan, math.nan)
    return {
        "runs": n,
        "successes": k,
        "success_rate": k / n if n else None,
        "ci95_wilson": [lo, hi],
    }


def _bins(values: Array, ok: NDArray[np.bool_], edges: Sequence[float]) -> list[dict[str, Any]]:
    out = []
    for a, b in itertools.pairwise(edges):
        sel = (values >= a) & ((values < b) if b != edges[-1] else (values <= b))
        out.append({"from": a, "to": b, **_rate(ok[sel])})
    return out


def mj_summary(spec: MjStudySpec, runs: MjRuns, wall_s: float, workers: int) -> dict[str, Any]:
    """The JSON form of one design's study (stable keys with units)."""
    ok = runs.outcome == Outcome.SUCCESS
    counts = {o.name.lower(): int(np.count_nonzero(runs.outcome == o)) for o in Outcome}
    fin = np.isfinite(runs.lift_off_s)
    return {
        "physics": "mujoco",
        "controller": spec.ctrl.level1_law,
        **_rate(ok),
        "ci95_clopper_pearson": list(confidence_interval(int(ok.sum()), ok.size, 0.95, "exact")),
        "outcomes": counts,
        "mismatch": spec.mismatch,
        "mismatch_keys": list(MJ_MISMATCH_KEYS),
        "seed": spec.seed,
        "q3_0_range_deg": [math.degrees(v) for v in spec.q3_0_range_rad],
        "deadline_s": spec.duration_s,
        "floor_friction_range": list(spec.friction_range),
        "skid_friction": spec.skid_friction,
        "arm_damping_range_nms": list(spec.arm_damping_range_nms),
        "wheel_damping_range_nms": list(spec.wheel_damping_range_nms),
        "drive_delay_range_ms": list(spec.delay_range_ms),
        "integrator": spec.integrator,
        "sensors": None if spec.sensors is None else spec.sensors.to_mapping(),
        "allow_clipping": spec.criterion.allow_clipping,
        "by_friction": _bins(runs.friction, ok, [0.4, 0.6, 0.8, 1.0, 1.2]),
        "by_delay_ms": _bins(runs.delay_ms, ok, [0, 3, 6, 10]),
        "lift_off_s_median": float(np.median(runs.lift_off_s[fin])) if fin.any() else None,
        "switch_time_s_median": (
            float(np.nanmedian(runs.switch_time_s))
            if np.isfinite(runs.switch_time_s).any()
            else None
        ),
        "max_slip_m_s_max": float(np.max(runs.max_slip_m_s)),
        "max_drift_m_max": float(np.max(runs.max_drift_m)),
        "failed_runs": [int(i) for i in runs.index[~ok][:20]],
        "workers": workers,
        "wall_s": wall_s,
    }


def starts_sweep(
    robot: RobotParams,
    ctrl: ControllerParams,
    q3_0_deg: Sequence[float],
    *,
    duration_s: float = 15.0,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[NDArray[np.bool_], float]:
    """Which q3(0) starts come upright on the full robot (nominal, no noise, no delay,
    floor friction 1, clipping allowed); (upright per start, wall [s])."""
    spec = MjStudySpec(
        robot, ctrl, n_runs=len(q3_0_deg), mismatch=0.0, sensors=None,
        friction_range=(1.0, 1.0), arm_damping_range_nms=(0.0, 0.0),
        wheel_damping_range_nms=(0.0, 0.0), delay_range_ms=(0, 0), duration_s=duration_s,
        criterion=SuccessCriterion(allow_clipping=True),
    )  # fmt: skip
    grid = np.radians(np.asarray(q3_0_deg, dtype=float))
    runs, wall = run_mj_study(spec, workers=workers, progress=progress, q3_grid=grid)
    return runs.outcome == Outcome.SUCCESS, wall


def plot_mj_robustness(studies: Sequence[tuple[str, dict[str, Any]]], path: Any) -> Any:
    """Success rate by floor friction and by drive delay, one line per design (95 % bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wheelarm_control.files import write_atomic

    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.2), layout="constrained")
    for k, (key, xlabel) in enumerate(
        (("by_friction", "floor friction of the wheels [-]"), ("by_delay_ms", "drive delay [ms]"))
    ):
        ax = axes[k]
        for j, (name, s) in enumerate(studies):
            rows = s[key]
            x = np.array([(r["from"] + r["to"]) / 2 for r in rows]) + (j - 0.5) * 0.01 * (
                rows[-1]["to"] - rows[0]["from"]
            )
            y = np.array(
                [np.nan if r["success_rate"] is None else 100 * r["success_rate"] for r in rows]
            )
            ci = np.array([[100 * c for c in r["ci95_wilson"]] for r in rows])
            ax.errorbar(
                x, y, yerr=[y - ci[:, 0], ci[:, 1] - y], marker="o", capsize=3,
                label=f"{name}: {s['successes']}/{s['runs']} ({100 * s['success_rate']:.1f} %)",
            )  # fmt: skip
        ax.set_xlabel(xlabel)
        ax.set_ylabel("upright and at rest at the deadline [%]")
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    s0 = studies[0][1]
    fig.suptitle(
        f"MuJoCo, from four wheels: masses and inertias +-{100 * s0['mismatch']:g} %, "
        f"friction {s0['floor_friction_range'][0]:g}-{s0['floor_friction_range'][1]:g}, "
        f"joint damping, delay 0-{s0['drive_delay_range_ms'][1]} ms, sensor noise; "
        f"seed {s0['seed']}",
        fontsize=9,
    )
    try:
        return write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    finally:
        plt.close(fig)
