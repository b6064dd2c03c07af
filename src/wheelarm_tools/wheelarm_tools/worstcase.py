"""The worst case of the mismatch box beside the mean (``wheelarm worstcase``).

The Monte Carlo study (:mod:`wheelarm_tools.robustness`) draws every factor independently
from U(1 - m, 1 + m) and so almost never visits the corners of the box. This search looks
for the point of the box with the lowest success:

1. **corners**: every corner of the box of the sensitive parameters (``params``; the
   others stay nominal), 2^k points;
2. **optimiser**: scipy's differential evolution over the same box (vectorised: one
   generation is one batch of runs), its first population seeded with the worst corners;
3. **the worst point** found is evaluated again on fresh noise (``n_final`` draws at each
   q3(0)), and the study's mean at the same m is run beside it.

A point's **success** is the share of successful runs over its ``draws`` noise draws at
each q3(0) of ``q3_0_deg`` (common random numbers: every point sees the same noise, so
points are compared, not draws), and its **worst q3(0)** the start with the fewest. The
optimiser minimises success + 1e-3 x mean(min(score, 10)) / 10 (the final error breaks the
ties of a piecewise-constant rate). Runs are split over a process pool; a point's result
depends only on the seed, never on the split.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.outcome import Outcome, SuccessCriterion, evaluate
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_sim import plant
from wheelarm_sim.closed_loop import closed_loop
from wheelarm_sim.drives import DriveEffects
from wheelarm_sim.sensors import SensorParams
from wheelarm_sim.sweep import process_pool

from .robustness import DEFAULT_SENSORS, MISMATCH_KEYS, StudySpec, run_study

__all__ = ["SENSITIVE", "Point", "WorstSpec", "evaluate_points", "worst_case"]

Array = NDArray[np.float64]

#: The parameters the ±10 % study is most sensitive to (its sensitivity table: the arm
#: drive, the body's mass and length; issue 24's corner n1 = Kt1 = 0.9, m1 = l1 = 1.1).
SENSITIVE: tuple[str, ...] = ("n1", "Kt1", "m1", "l1", "J1", "n2")


@dataclass(frozen=True, slots=True)
class WorstSpec:
    """What defines a worst-case search (picklable).

    Attributes
    ----------
    robot, ctrl : the nominal robot (the controller's model) and the design
    mismatch : float
        Half-width m of the box [1 - m, 1 + m] of each factor, in (0, 0.9].
    params : tuple of str
        The sensitive parameters searched (the others nominal).
    q3_0_deg : tuple of float
        The starts each point is run from [deg].
    draws : int
        Noise draws per point and start.
    seed : int
    duration_s : float
    sensors : SensorParams or None
    effects : DriveEffects or None
    criterion : SuccessCriterion
    """

    robot: RobotParams
    ctrl: ControllerParams
    mismatch: float = 0.1
    params: tuple[str, ...] = SENSITIVE
    q3_0_deg: tuple[float, ...] = (-130.0, -120.0, -110.0)
    draws: int = 10
    seed: int = 0
    duration_s: float = 15.0
    sensors: SensorParams | None = DEFAULT_SENSORS
    effects: DriveEffects | None = None
    criterion: SuccessCriterion = field(default_factory=SuccessCriterion)

    def __post_init__(self) -> None:
        if not 0.0 < self.mismatch <= 0.9:
            raise ParamError(f"worstcase.mismatch = {self.mismatch!r}: must be in (0, 0.9]")
        unknown = sorted(set(self.params) - set(MISMATCH_KEYS))
        if unknown or not self.params or len(set(self.params)) != len(self.params):
            raise ParamError(
                f"worstcase.params = {list(self.params)!r}: distinct names of "
                f"{', '.join(MISMATCH_KEYS)}"
                + (f" (unknown: {', '.join(unknown)})" if unknown else "")
            )
        if not (isinstance(self.draws, int) and self.draws >= 1):
            raise ParamError(f"worstcase.draws = {self.draws!r}: must be an int >= 1")
        if not self.q3_0_deg or not all(-180.0 <= q <= 0.0 for q in self.q3_0_deg):
            raise ParamError(f"worstcase.q3_0_deg = {self.q3_0_deg!r}: starts in [-180, 0] deg")


@dataclass(frozen=True)
class Point:
    """One point of the box and how it did."""

    factors: dict[str, float]
    success: float
    per_q3: dict[float, float]
    score: float
    stage: str

    @property
    def worst_q3_0_deg(self) -> float:
        return min(self.per_q3, key=lambda q: (self.per_q3[q], q))

    def to_json(self) -> dict[str, Any]:
        return {
            "factors": {k: round(v, 6) for k, v in self.factors.items()},
            "success": self.success,
            "success_by_q3_0_deg": {f"{q:g}": s for q, s in self.per_q3.items()},
            "worst_q3_0_deg": self.worst_q3_0_deg,
            "stage": self.stage,
        }


def _runs_of(spec: WorstSpec, n_points: int, draws: int) -> NDArray[np.int64]:
    """The runs of n points, rows (point, start, draw) in that order."""
    nq = len(spec.q3_0_deg)
    return np.array(
        list(itertools.product(range(n_points), range(nq), range(draws))), dtype=np.int64
    )


def run_points(spec: WorstSpec, factors: Array, idx: NDArray[np.int64], seed_tag: int) -> Array:
    """Outcome (success 0/1) and score of the runs ``idx`` (rows point, start, draw): (R, 2)."""
    cfg = make_config(spec.robot, spec.ctrl)
    robots = [spec.robot.scaled(dict(zip(spec.params, factors[p], strict=True))) for p in idx[:, 0]]
    q3 = np.radians([spec.q3_0_deg[q] for q in idx[:, 1]])
    rngs = [np.random.default_rng([spec.seed, seed_tag, int(q), int(d)]) for _, q, d in idx]
    res = closed_loop(
        cfg,
        plant.initial_state(q3),
        spec.duration_s,
        plant_robots=robots,
        sensors=spec.sensors,
        rngs=rngs if spec.sensors is not None else None,
        effects=spec.effects,
    )
    crit = spec.criterion
    out = evaluate(res.final_x, res.clipped_ticks, res.faulted, crit, res.nonfinite, res.fell)
    return np.column_stack([out == Outcome.SUCCESS, np.minimum(crit.score(res.final_x), 10.0)])


def evaluate_points(
    spec: WorstSpec,
    factors: Array,
    *,
    draws: int | None = None,
    seed_tag: int = 0,
    workers: int = 1,
    chunk_runs: int = 250,
    stage: str = "",
) -> list[Point]:
    """Success of each of P points (factors (P, k)) over the starts and noise draws."""
    draws = spec.draws if draws is None else draws
    factors = np.atleast_2d(np.asarray(factors, dtype=np.float64))
    idx = _runs_of(spec, factors.shape[0], draws)
    n_chunks = max(min(workers, len(idx)), math.ceil(len(idx) / chunk_runs))
    chunks = [c for c in np.array_split(np.arange(len(idx)), n_chunks) if c.size]
    if workers == 1:
        parts = [run_points(spec, factors, idx[c], seed_tag) for c in chunks]
    else:
        with process_pool(min(workers, len(chunks))) as pool:
            parts = list(
                pool.map(
                    run_points,
                    [spec] * len(chunks),
                    [factors] * len(chunks),
                    [idx[c] for c in chunks],
                    [seed_tag] * len(chunks),
                )
            )
    res = np.concatenate(parts)
    nq = len(spec.q3_0_deg)
    ok = res[:, 0].reshape(factors.shape[0], nq, draws)
    sc = res[:, 1].reshape(factors.shape[0], nq, draws)
    return [
        Point(
            dict(zip(spec.params, map(float, factors[p]), strict=True)),
            float(ok[p].mean()),
            {q: float(ok[p, j].mean()) for j, q in enumerate(spec.q3_0_deg)},
            float(sc[p].mean()),
            stage,
        )
        for p in range(factors.shape[0])
    ]


@dataclass
class WorstResult:
    """What :func:`worst_case` found."""

    spec: WorstSpec
    corners: list[Point]
    searched: list[Point]
    worst: Point
    final: Point
    mean_success: float
    mean_runs: int
    wall_s: float

    def summary(self) -> dict[str, Any]:
        s = self.spec
        return {
            "controller": s.ctrl.level1_law,
            "mismatch": s.mismatch,
            "params": list(s.params),
            "q3_0_deg": list(s.q3_0_deg),
            "draws": s.draws,
            "seed": s.seed,
            "deadline_s": s.duration_s,
            "sensors": s.sensors is not None,
            "corners": len(self.corners),
            "optimiser_points": len(self.searched),
            "worst": self.worst.to_json(),
            "worst_fresh_noise": self.final.to_json(),
            "mean_success": self.mean_success if math.isfinite(self.mean_success) else None,
            "mean_runs": self.mean_runs,
            "corner_successes": sorted(p.success for p in self.corners),
            "wall_s": self.wall_s,
        }


def worst_case(
    spec: WorstSpec,
    *,
    iterations: int = 3,
    popsize: int = 4,
    n_final: int = 20,
    n_mean: int = 200,
    workers: int = 1,
    progress: Callable[[float], None] | None = None,
) -> WorstResult:
    """Corners, then differential evolution, then the worst point on fresh noise and the mean.

    Parameters
    ----------
    spec : WorstSpec
    iterations : int
        Generations of the optimiser (0: corners only).
    popsize : int
        Population = popsize x k points (scipy's convention).
    n_final : int
        Noise draws per start of the final evaluation of the worst point.
    n_mean : int
        Runs of the study's mean at the same m (0: none).
    workers : int
    progress : callable, optional
        Called with the fraction done.
    """
    from scipy.optimize import differential_evolution

    t0 = time.perf_counter()
    k = len(spec.params)
    m = spec.mismatch
    pop = popsize * k
    total = 2**k + iterations * pop + (pop if iterations else 0) + 1 + (1 if n_mean else 0)
    done = [0]

    def tick(n: int) -> None:
        done[0] += n
        if progress is not None:
            progress(min(1.0, done[0] / total))

    corners_f = np.array(list(itertools.product((1.0 - m, 1.0 + m), repeat=k)))
    corners = evaluate_points(spec, corners_f, workers=workers, stage="corner")
    tick(len(corners))
    searched: list[Point] = []
    if iterations:
        order = sorted(range(len(corners)), key=lambda i: (corners[i].success, -corners[i].score))
        rng = np.random.default_rng([spec.seed, 99])
        init = rng.uniform(1.0 - m, 1.0 + m, (pop, k))
        n_seed = min(pop // 2, len(order))
        init[:n_seed] = corners_f[order[:n_seed]]

        def f(xs: Array) -> Array:  # vectorised: xs (k, S)
            pts = evaluate_points(spec, xs.T, workers=workers, stage="optimiser")
            searched.extend(pts)
            tick(len(pts))
            return np.array([p.success - 1e-3 * p.score / 10.0 for p in pts])

        differential_evolution(
            f,
            [(1.0 - m, 1.0 + m)] * k,
            init=init,
            maxiter=iterations,
            popsize=popsize,
            seed=spec.seed,
            polish=False,
            vectorized=True,
            updating="deferred",
            tol=0.0,
        )
    every = corners + searched
    worst = min(every, key=lambda p: (p.success, -p.score))
    wf = np.array([[worst.factors[n] for n in spec.params]])
    final = evaluate_points(
        spec, wf, draws=n_final, seed_tag=1, workers=workers, stage="fresh noise"
    )[0]
    tick(1)
    mean_success = math.nan
    if n_mean:
        st = StudySpec(
            spec.robot,
            spec.ctrl,
            n_runs=n_mean,
            mismatch=m,
            seed=spec.seed,
            duration_s=spec.duration_s,
            sensors=spec.sensors,
            criterion=spec.criterion,
        )
        r = run_study(st, workers=workers)
        mean_success = r.n_success / n_mean
        tick(1)
    return WorstResult(
        spec, corners, searched, worst, final, mean_success, n_mean, time.perf_counter() - t0
    )


def plot_worst(res: WorstResult, path: Any) -> Any:
    """Corners' successes (sorted) with the mean, and the worst point by q3(0)."""
    from matplotlib.figure import Figure

    from .plots import save_png

    fig = Figure(figsize=(10, 4))
    a, b = fig.subplots(1, 2)
    succ = sorted(p.success for p in res.corners)
    a.bar(range(len(succ)), [100 * s for s in succ], color="tab:blue", label="corners")
    if res.searched:
        a.scatter(
            np.linspace(0, len(succ) - 1, len(res.searched)),
            sorted(100 * p.success for p in res.searched),
            s=8,
            color="tab:orange",
            label="optimiser (sorted)",
        )
    if math.isfinite(res.mean_success):
        a.axhline(100 * res.mean_success, color="k", ls="--", label="study mean")
    a.set_xlabel("point (sorted by success)")
    a.set_ylabel("success [%]")
    a.set_title(f"±{100 * res.spec.mismatch:g} % box of {', '.join(res.spec.params)}")
    a.legend(fontsize=8)
    qs = list(res.final.per_q3)
    b.plot(qs, [100 * res.final.per_q3[q] for q in qs], "o-", label="worst point, fresh noise")
    b.plot(qs, [100 * res.worst.per_q3[q] for q in qs], "x--", label="worst point, search")
    b.set_xlabel("q3(0) [deg]")
    b.set_ylabel("success [%]")
    b.set_ylim(-5, 105)
    b.set_title(", ".join(f"{k} {v:.3f}" for k, v in res.worst.factors.items()), fontsize=8)
    b.legend(fontsize=8)
    fig.tight_layout()
    return save_png(fig, path, dpi=100)
