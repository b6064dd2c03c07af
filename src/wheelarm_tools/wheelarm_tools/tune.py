"""``wheelarm tune``: search the design's parameters for the best Monte Carlo outcome.

Each evaluation runs the Monte Carlo study of :mod:`wheelarm_tools.robustness` (plant
mismatch, sensor noise, q3(0) ~ U(-130, -110) deg) for one design and scores it
(:func:`objective_terms`, lower is better)::

    J = (1 - success rate) + w_travel_per_rev * wheel travel [rev] + w_current * peak current

* success rate: :class:`~wheelarm_control.outcome.SuccessCriterion` (upright and at rest
  at the deadline, no fault, never clipped at a current limit);
* wheel travel: the mean over the runs of max |q2| in wheel revolutions, each run
  capped at ``travel_cap_rev``; ``w_travel_per_rev`` = 0.005;
* peak current: the mean over the runs of max(peak arm / arm limit, peak wheel /
  wheel limit), at most 1; ``w_current`` = 0.01 (:class:`ObjectiveWeights`).

So the secondary terms together are at most 0.03 and decide only between designs of
nearly the same success rate: one revolution less of wheel travel is worth half a
percentage point of success. Common random numbers: every evaluation uses the same
tuning seed, so the objective is a deterministic function of the parameters and the
search (:func:`wheelarm_tools.optimise.minimise`) is reproducible. The result is then
measured on a held-out seed with ``n_final`` runs, next to the starting design on the
same runs, so the figure is not the tuner's own noise.

The runs are simulated in chunks (:func:`wheelarm_tools.robustness.run_chunk`) by a
:class:`ChunkRunner`, a process pool or a dask cluster kept for the whole search;
a generation's members go out together.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wheelarm_control.controller_config import ControllerConfig, make_config
from wheelarm_control.errors import WheelarmError
from wheelarm_control.outcome import Outcome
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_sim.closed_loop import simulate
from wheelarm_sim.plant import initial_state

from .optimise import Iteration, OptimiseResult, minimise
from .robustness import (
    CHUNK_RUNS,
    DEFAULT_SENSORS,
    ChunkResult,
    StudyResult,
    StudySpec,
    run_chunk,
    start_local_cluster,
)
from .tune_space import Dimension, changed_values, controller_at, start_point

__all__ = [
    "INVALID_OBJECTIVE",
    "ChunkRunner",
    "MonteCarloObjective",
    "ObjectiveWeights",
    "Terms",
    "TuneResult",
    "TuneSettings",
    "estimate_wall_s",
    "objective_terms",
    "run_tune",
]

#: The objective of a design the parameter rules refuse (worse than any valid one).
INVALID_OBJECTIVE = 2.0

#: Wall time of one chunk of n runs of 15 s on one core [s]: a + b n, measured on the
#: 2-core machine with the other core busy (2.2 s for 8 runs, 6.5 s for 500); the fixed
#: part is the batched loop's per-step cost, so a chunk should hold many runs.
CHUNK_FIXED_S_PER_15S = 2.2
CHUNK_PER_RUN_S_PER_15S = 0.01


@dataclass(frozen=True, slots=True)
class Terms:
    """The objective of one design and its parts (see the module doc)."""

    objective: float
    success_rate: float
    travel_rev: float
    current_fraction: float

    def to_json(self) -> dict[str, float]:
        return {
            "objective": self.objective,
            "success_rate": self.success_rate,
            "mean_wheel_travel_rev": self.travel_rev,
            "mean_peak_current_fraction": self.current_fraction,
        }


@dataclass(frozen=True, slots=True)
class ObjectiveWeights:
    """The secondary terms of the objective (recorded in tune.json)."""

    w_travel_per_rev: float = 0.005
    """Weight of the mean wheel travel [1/rev]."""
    travel_cap_rev: float = 4.0
    """A run's wheel travel counts up to this many revolutions [rev]."""
    w_current: float = 0.01
    """Weight of the mean peak current as a fraction of the limit [-]."""


def objective_terms(
    runs: ChunkResult, ctrl: ControllerParams, w: ObjectiveWeights = ObjectiveWeights()
) -> Terms:
    """Score the runs of one design (lower objective is better)."""
    ok = runs.outcome == Outcome.SUCCESS
    success = float(np.mean(ok))
    rev = np.abs(runs.max_abs_q2_rad) / (2.0 * math.pi)
    cap = w.travel_cap_rev
    rev = np.where(np.isfinite(rev), np.minimum(rev, cap), cap)
    limits = np.array([ctrl.i_max_arm_a, ctrl.i_max_wheel_a])
    frac = np.max(np.abs(runs.peak_u_a) / limits, axis=1)
    frac = np.where(np.isfinite(frac), np.minimum(frac, 1.0), 1.0)
    travel, current = float(np.mean(rev)), float(np.mean(frac))
    j = (1.0 - success) + w.w_travel_per_rev * travel + w.w_current * current
    return Terms(j, success, travel, current)


@dataclass(frozen=True, slots=True)
class TuneSettings:
    """The budget and the study of a tuning run (the CLI's options)."""

    n: int = 200
    iterations: int = 20
    popsize: int = 8
    seed: int = 1
    holdout_seed: int = 0
    n_final: int = 1000
    mismatch: float = 0.1
    noise: bool = True
    duration_s: float = 15.0
    #: A design whose nominal run from q3(0) = -120 deg (the paper's experiment: nominal
    #: plant, true state, 10 s) turns the wheels further than this is refused [deg];
    #: None = no such constraint.
    max_nominal_wheel_deg: float | None = None
    #: The secondary terms of the objective (not a CLI option; tune.json records them).
    weights: ObjectiveWeights = ObjectiveWeights()

    def spec(self, robot: RobotParams, ctrl: ControllerParams, *, final: bool) -> StudySpec:
        """The Monte Carlo study of one evaluation (or of the held-out figure)."""
        return StudySpec(
            robot,
            ctrl,
            n_runs=self.n_final if final else self.n,
            mismatch=self.mismatch,
            seed=self.holdout_seed if final else self.seed,
            duration_s=self.duration_s,
            sensors=DEFAULT_SENSORS if self.noise else None,
        )


def _chunks(n_runs: int, workers: int | None = None) -> list[np.ndarray]:
    """The chunks of one design's runs.

    During the search (``workers`` None) they do not depend on the workers, so the
    search, and the params file, are the same on any engine and worker count (a run's
    last bits can depend on the batch it is simulated in). The held-out figure is cut
    as :func:`~wheelarm_tools.robustness.run_study` cuts it, so ``wheelarm robustness
    --controller <tuned file>`` with the same ``--workers`` gives the same count.
    """
    k = math.ceil(n_runs / CHUNK_RUNS)
    if workers is not None:
        k = max(min(workers, n_runs), k)
    return [c for c in np.array_split(np.arange(n_runs), k) if c.size]


def estimate_wall_s(s: TuneSettings, workers: int) -> float:
    """Estimated wall time of a tuning run [s], from the measured chunk cost."""

    def generation(n_runs: int, designs: int, final: bool) -> float:
        chunks = _chunks(n_runs, workers if final else None)
        per = max(c.size for c in chunks)
        cost = (CHUNK_FIXED_S_PER_15S + CHUNK_PER_RUN_S_PER_15S * per) * s.duration_s / 15.0
        return math.ceil(designs * len(chunks) / workers) * cost

    return (s.iterations + 1) * generation(s.n, s.popsize, False) + generation(s.n_final, 2, True)


class ChunkRunner:
    """Runs ``run_chunk(spec, index)`` tasks on a process pool or a dask cluster.

    Use as a context manager: the pool (or client) lives for the whole search.
    ``workers == 1`` with the process engine runs the chunks inline.
    """

    def __init__(
        self, engine: str = "process", workers: int | None = None, scheduler: str | None = None
    ) -> None:
        if engine not in ("process", "dask"):
            raise WheelarmError(f"engine {engine!r}: must be 'process' or 'dask'")
        self.engine = engine
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        self.scheduler = scheduler
        self._pool: Any = None
        self._closers: list[Any] = []

    def __enter__(self) -> ChunkRunner:
        if self.engine == "process" and self.workers > 1:
            from wheelarm_sim.sweep import process_pool

            self._pool = process_pool(self.workers)
            self._closers.append(self._pool)
        elif self.engine == "dask":
            try:
                from distributed import Client
            except ImportError as err:
                raise WheelarmError(
                    "engine 'dask' needs the optional dependency dask[distributed]"
                ) from err
            try:
                if self.scheduler is None:
                    cluster = start_local_cluster(self.workers)
                    self._closers.append(cluster)
                    self._pool = Client(cluster)
                else:
                    self._pool = Client(self.scheduler, timeout=30)
            except OSError as err:  # includes a timeout: no scheduler there
                self.__exit__(None, None, None)
                where = self.scheduler or "a LocalCluster"
                raise WheelarmError(f"dask: cannot connect to {where}: {err}") from None
            self._closers.insert(0, self._pool)
        return self

    def __exit__(self, *exc: object) -> None:
        args = exc if len(exc) == 3 else (None, None, None)
        for c in self._closers:  # the exception too: a stopped process pool ends its workers
            c.__exit__(*args)
        self._closers.clear()
        self._pool = None

    def map(self, tasks: Sequence[tuple[StudySpec, np.ndarray]]) -> list[ChunkResult]:
        """The chunk results, in task order."""
        specs = [t[0] for t in tasks]
        index = [t[1] for t in tasks]
        if self._pool is None:
            return [run_chunk(s, i) for s, i in tasks]
        if self.engine == "dask":
            return self._pool.gather(self._pool.map(run_chunk, specs, index, pure=False))
        return list(self._pool.map(run_chunk, specs, index))

    def studies(self, specs: Sequence[StudySpec], *, final: bool = False) -> list[StudyResult]:
        """Run several Monte Carlo studies together; one StudyResult per spec.

        ``final``: cut the runs as ``run_study`` does (see :func:`_chunks`).
        """
        t0 = time.perf_counter()
        tasks, owner = [], []
        for j, spec in enumerate(specs):
            for c in _chunks(spec.n_runs, self.workers if final else None):
                tasks.append((spec, c))
                owner.append(j)
        parts = self.map(tasks)
        wall = time.perf_counter() - t0
        out = []
        for j, spec in enumerate(specs):
            mine = [p for p, o in zip(parts, owner, strict=True) if o == j]
            runs = ChunkResult(*(np.concatenate(a) for a in zip(*mine, strict=True)))
            out.append(StudyResult(spec, runs, self.engine, self.workers, wall))
        return out


@dataclass
class MonteCarloObjective:
    """``objective(points (S, d)) -> (S,)``: each point's design scored by one study.

    Keeps the :class:`Terms` of every point it scored (``terms[tuple(point)]``).
    """

    robot: RobotParams
    start: ControllerParams
    space: Sequence[Dimension]
    settings: TuneSettings
    runner: ChunkRunner
    terms: dict[tuple[float, ...], Terms] = field(default_factory=dict)

    def design(self, point: Sequence[float]) -> ControllerParams | None:
        """The design at a point, or None if a parameter rule or the travel bound refuses it."""
        try:
            ctrl = controller_at(self.start, self.space, point)
            cfg = make_config(self.robot, ctrl)  # Proposition 1, a solvable LQR
        except WheelarmError:
            return None
        bound = self.settings.max_nominal_wheel_deg
        if bound is not None and nominal_wheel_deg(cfg) > bound:
            return None
        return ctrl

    def __call__(self, points: np.ndarray) -> np.ndarray:
        designs = [self.design(p) for p in points]
        valid = [j for j, d in enumerate(designs) if d is not None]
        specs = [self.settings.spec(self.robot, designs[j], final=False) for j in valid]
        results = dict(zip(valid, self.runner.studies(specs), strict=True))
        values = np.full(len(points), INVALID_OBJECTIVE)
        for j, p in enumerate(points):
            if j in results:
                t = objective_terms(results[j].runs, designs[j], self.settings.weights)
            else:
                t = Terms(INVALID_OBJECTIVE, 0.0, 0.0, 0.0)
            self.terms[tuple(float(v) for v in p)] = t
            values[j] = t.objective
        return values


@dataclass(frozen=True)
class TuneResult:
    """A finished tuning run: the search, the tuned design, the held-out figures."""

    settings: TuneSettings
    space: tuple[Dimension, ...]
    start: ControllerParams
    tuned: ControllerParams
    changes: dict[str, Any]
    search: OptimiseResult
    history_terms: tuple[Terms, ...]
    start_terms: Terms
    final_start: StudyResult
    final_tuned: StudyResult
    wall_s: float

    @property
    def worse_than_start(self) -> bool:
        """The tuned design succeeds in fewer held-out runs than the start (same runs).

        The search keeps the start if nothing beats it on the tuning seed, but a design
        that beat it there can still lose on the held-out seed: with few runs per
        evaluation (``--n``) the tuner fits that seed's noise.
        """
        return self.final_tuned.n_success < self.final_start.n_success

    @property
    def start_refused(self) -> bool:
        """The start itself breaks the search's rules (say ``max_nominal_wheel_deg``), so
        a tuned design that succeeds less often is the price of the rule, not a loss."""
        return self.start_terms.objective >= INVALID_OBJECTIVE


def run_tune(
    robot: RobotParams,
    start: ControllerParams,
    space: Sequence[Dimension],
    settings: TuneSettings,
    runner: ChunkRunner,
    on_iteration: Callable[[Iteration, Terms], None] | None = None,
) -> TuneResult:
    """Search, then measure the start and the tuned design on the held-out seed.

    ``runner`` must be entered (``with ChunkRunner(...) as runner``).
    """
    t0 = time.perf_counter()
    space = tuple(space)
    if make_config_error := _refusal(robot, start):
        raise WheelarmError(f"the starting design: {make_config_error}")
    objective = MonteCarloObjective(robot, start, space, settings, runner)
    x0 = start_point(start, space)

    def progress(it: Iteration) -> None:
        if on_iteration is not None:
            on_iteration(it, objective.terms[it.best_x])

    search = minimise(
        objective,
        [d.box for d in space],
        x0=x0,
        iterations=settings.iterations,
        popsize=settings.popsize,
        seed=settings.seed,
        on_iteration=progress,
    )
    history = tuple(objective.terms[it.best_x] for it in search.history)
    # the start is the first member of the initial population, the first point scored
    start_terms = next(iter(objective.terms.values()))
    changes = changed_values(start, space, search.x)
    tuned = start.replace(**changes)
    final = runner.studies(
        [settings.spec(robot, c, final=True) for c in (start, tuned)], final=True
    )
    return TuneResult(
        settings,
        space,
        start,
        tuned,
        changes,
        search,
        history,
        start_terms,
        final[0],
        final[1],
        time.perf_counter() - t0,
    )


#: The nominal run of the travel bound: the paper's experiment (Section VI).
NOMINAL_Q3_0_DEG = -120.0
NOMINAL_DURATION_S = 10.0


def nominal_wheel_deg(cfg: ControllerConfig) -> float:
    """Largest |q2| [deg] of the nominal run from q3(0) = -120 deg (inf if not finite)."""
    res = simulate(cfg, initial_state(math.radians(NOMINAL_Q3_0_DEG)), NOMINAL_DURATION_S)
    peak = float(np.max(np.abs(res.q[..., 1])))
    return math.degrees(peak) if math.isfinite(peak) else math.inf


def _refusal(robot: RobotParams, ctrl: ControllerParams) -> str | None:
    try:
        make_config(robot, ctrl)
    except WheelarmError as err:
        return str(err)
    return None
