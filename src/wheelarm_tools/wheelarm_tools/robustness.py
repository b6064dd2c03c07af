"""Monte Carlo robustness of the transformation: model mismatch, sensor noise, q3(0).

Each run draws, from its own generator ``default_rng([seed, i])`` (so a run's
result depends only on the seed and its index, never on how runs are split over
processes or machines):

1. a factor ``U(1 - m, 1 + m)`` for every physical parameter of
   :data:`MISMATCH_KEYS`, applied to the **plant only**: the controller keeps the
   nominal model (its :class:`ControllerConfig` is built once from the nominal
   robot and never changes);
2. ``q3(0) ~ U(q3_lo, q3_hi)``, the start ``x0 = (pi/2, 0, q3(0), 0, 0, 0)``;
3. the sensor noise of the whole run (IMU pitch and gyro rate noise, message drops).

The controller sees the state through the sensor chain of the robot (Section VI,
the models of :mod:`wheelarm_sim.sensors`): q1 from the IMU, dq1 from the gyro
(bias and noise), q2, q3 from quantised encoders, dq2, dq3 as their difference
quotients (the estimator of :mod:`wheelarm_control.estimator`), each message
delayed by its latency and dropped with a probability (the last value is held).

**Success** is :class:`~wheelarm_control.outcome.SuccessCriterion` on the true plant
state (:mod:`wheelarm_control.outcome`: upright and at rest at the deadline, finite, no
fault, never clipped at a current limit). The success rate comes with a 95 % Wilson
(or Clopper-Pearson) interval (:func:`~wheelarm_control.outcome.confidence_interval`);
the figure is :func:`wheelarm_tools.plots.plot_robustness`. The runs are simulated in
vectorised chunks (the one batched closed loop,
:func:`wheelarm_sim.closed_loop.closed_loop`, with one set of plant constants and
one sensor chain per run) in parallel
with :class:`ProcessPoolExecutor`, or on a ``dask.distributed`` cluster (an
existing scheduler or a LocalCluster).
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError, WheelarmError
from wheelarm_control.laws import LAWS
from wheelarm_control.outcome import Outcome, SuccessCriterion, confidence_interval, evaluate
from wheelarm_control.params import ROBOT_KEYS, ControllerParams, RobotParams
from wheelarm_sim import plant
from wheelarm_sim.closed_loop import closed_loop
from wheelarm_sim.drives import DriveEffects
from wheelarm_sim.sensors import SensorParams
from wheelarm_sim.sweep import process_pool

__all__ = [
    "CHUNK_RUNS",
    "CONTROLLERS",
    "DEFAULT_SENSORS",
    "MISMATCH_KEYS",
    "StudyResult",
    "StudySpec",
    "draw_run",
    "mismatch_sweep",
    "run_chunk",
    "run_study",
]

Array = NDArray[np.float64]

#: The physical parameters that are mismatched (all of Table I but gravity).
MISMATCH_KEYS: tuple[str, ...] = tuple(k for k in ROBOT_KEYS if k != "g")

#: Runs in one chunk of :func:`run_study` (at most; a chunk should hold many runs, since
#: the batched loop's per-step cost is the larger part of a small chunk's time).
CHUNK_RUNS = 250

#: Controllers the closed loop can run: the paper's SMC + LQR, and the baseline.
CONTROLLERS: tuple[str, ...] = tuple(LAWS)

#: Sensor chain of the study: InertiaCube3-like pitch noise, CRS03-like rate noise
#: and bias, 14-bit joint encoders, 1 % message loss, 2 ms IMU latency.
DEFAULT_SENSORS = SensorParams(
    imu_noise_std_rad=math.radians(0.1),
    gyro_noise_std_rad_s=math.radians(0.3),
    gyro_bias_rad_s=math.radians(0.1),
    encoder_counts_per_rev=16384,
    imu_latency_s=0.002,
    gyro_latency_s=0.0,
    joint_latency_s=0.0,
    drop_probability=0.01,
)


# ------------------------------------------------------------------ the study


@dataclass(frozen=True, slots=True)
class StudySpec:
    """Everything that defines a Monte Carlo study (picklable; sent to the workers).

    Attributes
    ----------
    robot : RobotParams
        Nominal robot: the controller's model, and the plant before mismatch.
    ctrl : ControllerParams
    n_runs : int
        N >= 1.
    mismatch : float
        Relative half-width m of the uniform factors U(1 - m, 1 + m), in [0, 0.9].
    seed : int
        Run i uses ``default_rng([seed, i])``.
    q3_0_range_rad : (float, float), rad
        q3(0) ~ U(lo, hi) (lo == hi gives a fixed q3(0)).
    duration_s : float, s
        Deadline of the success criterion.
    sensors : SensorParams or None
        The sensor chain (None = the controller sees the true state).
    controller : str or None
        A level-1 law of :data:`CONTROLLERS` in place of ``ctrl.level1_law``; None =
        the controller file's own law.
    criterion : SuccessCriterion
    mismatch_keys : tuple of str
        Parameters that are mismatched (default: all but g).
    effects : DriveEffects or None
        Unmatched disturbances and drive effects of the plant (:mod:`wheelarm_sim.drives`).
    """

    robot: RobotParams
    ctrl: ControllerParams
    n_runs: int = 1000
    mismatch: float = 0.1
    seed: int = 0
    q3_0_range_rad: tuple[float, float] = (math.radians(-130.0), math.radians(-110.0))
    duration_s: float = 15.0
    sensors: SensorParams | None = DEFAULT_SENSORS
    controller: str | None = None
    criterion: SuccessCriterion = field(default_factory=SuccessCriterion)
    mismatch_keys: tuple[str, ...] = MISMATCH_KEYS
    effects: DriveEffects | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.n_runs, int) and self.n_runs >= 1):
            raise ParamError(f"robustness.n_runs = {self.n_runs!r}: must be an int >= 1")
        if not 0.0 <= self.mismatch <= 0.9:
            raise ParamError(f"robustness.mismatch = {self.mismatch!r}: must be in [0, 0.9]")
        lo, hi = self.q3_0_range_rad
        if not lo <= hi:
            raise ParamError(f"robustness.q3_0_range_rad = {self.q3_0_range_rad!r}: need lo <= hi")
        unknown = sorted(set(self.mismatch_keys) - set(ROBOT_KEYS))
        if unknown:
            raise ParamError(f"robustness.mismatch_keys: unknown key(s) {', '.join(unknown)}")
        if self.controller is not None and self.controller not in CONTROLLERS:
            raise ParamError(
                f"robustness.controller = {self.controller!r}: must be one of {CONTROLLERS}"
            )


def draw_run(spec: StudySpec, i: int) -> tuple[Array, float, np.random.Generator]:
    """The random draws of run i: mismatch factors, q3(0), and its noise generator.

    Parameters
    ----------
    spec : StudySpec
    i : int
        Run index, 0 <= i < n_runs.

    Returns
    -------
    factors : ndarray (len(spec.mismatch_keys),)
        Plant parameter = nominal * factor.
    q3_0 : float, rad
    rng : numpy.random.Generator
        The generator, positioned after these draws (the run's sensor noise follows).
    """
    g = np.random.default_rng([int(spec.seed), int(i)])
    m = spec.mismatch
    factors = g.uniform(1.0 - m, 1.0 + m, len(spec.mismatch_keys))
    lo, hi = spec.q3_0_range_rad
    q3_0 = float(g.uniform(lo, hi))
    return factors, q3_0, g


class ChunkResult(NamedTuple):
    """Results of runs ``index`` (arrays over those runs)."""

    index: NDArray[np.int64]
    factors: Array
    q3_0_rad: Array
    outcome: NDArray[np.int8]
    score: Array
    final_x: Array
    peak_u_a: Array
    clipped_ticks: NDArray[np.int64]
    max_abs_q2_rad: Array
    switch_time_s: Array


def run_chunk(spec: StudySpec, index: Sequence[int]) -> ChunkResult:
    """Simulate runs ``index`` of the study together (one vectorised batch).

    Parameters
    ----------
    spec : StudySpec
    index : sequence of int

    Returns
    -------
    ChunkResult
    """
    idx = np.asarray(index, dtype=np.int64)
    cfg = make_config(spec.robot, spec.ctrl)
    draws = [draw_run(spec, int(i)) for i in idx]
    factors = np.array([d[0] for d in draws]).reshape(idx.size, len(spec.mismatch_keys))
    q3_0 = np.array([d[1] for d in draws])
    robots = [spec.robot.scaled(dict(zip(spec.mismatch_keys, fac, strict=True))) for fac in factors]
    res = closed_loop(
        cfg,
        plant.initial_state(q3_0),
        spec.duration_s,
        controller=spec.controller,
        plant_robots=robots,
        sensors=spec.sensors,
        rngs=[d[2] for d in draws] if spec.sensors is not None else None,
        effects=spec.effects,
    )
    crit = spec.criterion
    outcome = evaluate(res.final_x, res.clipped_ticks, res.faulted, crit, res.nonfinite, res.fell)
    return ChunkResult(
        idx,
        factors,
        q3_0,
        outcome,
        crit.score(res.final_x),
        res.final_x,
        res.peak_u_a,
        res.clipped_ticks,
        res.max_abs_q2_rad,
        res.switch_time_s,
    )


@dataclass(frozen=True)
class StudyResult:
    """All runs of a study, in run order, and how they were computed."""

    spec: StudySpec
    runs: ChunkResult
    engine: str
    workers: int
    wall_s: float

    @property
    def n_success(self) -> int:
        """Number of successful runs."""
        return int(np.count_nonzero(self.runs.outcome == Outcome.SUCCESS))

    def interval(self, method: str = "wilson") -> tuple[float, float]:
        """95 % interval of the success probability."""
        return confidence_interval(self.n_success, self.spec.n_runs, 0.95, method)

    def worst(self, k: int = 5) -> list[dict[str, Any]]:
        """The k runs with the largest final error (score), with their largest factors."""
        r = self.runs
        keys = self.spec.mismatch_keys
        order = np.argsort(-np.where(np.isfinite(r.score), r.score, 1e300), kind="stable")
        out = []
        for j in order[:k]:
            dev = np.argsort(-np.abs(r.factors[j] - 1.0))[:3]
            x = r.final_x[j]
            out.append(
                {
                    "run": int(r.index[j]),
                    "outcome": Outcome(int(r.outcome[j])).name.lower(),
                    "score": float(r.score[j]) if np.isfinite(r.score[j]) else None,
                    "q3_0_deg": math.degrees(float(r.q3_0_rad[j])),
                    "final_q1_deg": _deg(x[0]),
                    "final_q3_deg": _deg(x[2]),
                    "final_dq2_deg_s": _deg(x[4]),
                    "peak_arm_a": float(r.peak_u_a[j, 0]),
                    "peak_wheel_a": float(r.peak_u_a[j, 1]),
                    "largest_factors": {keys[d]: round(float(r.factors[j, d]), 4) for d in dev},
                }
            )
        return out

    def sensitivity(self) -> list[dict[str, Any]]:
        """Per parameter: failure rate with factor < 1 and > 1, sorted by the difference."""
        r = self.runs
        fail = r.outcome != Outcome.SUCCESS
        out = []
        for j, key in enumerate(self.spec.mismatch_keys):
            lo = r.factors[:, j] < 1.0
            hi = ~lo
            f_lo = float(np.mean(fail[lo])) if np.any(lo) else None
            f_hi = float(np.mean(fail[hi])) if np.any(hi) else None
            out.append({"param": key, "fail_rate_low": f_lo, "fail_rate_high": f_hi})
        return sorted(
            out, key=lambda d: -abs((d["fail_rate_high"] or 0.0) - (d["fail_rate_low"] or 0.0))
        )

    def summary(self, worst: int = 5) -> dict[str, Any]:
        """The JSON form of ``wheelarm robustness --json`` (stable keys with units)."""
        spec = self.spec
        r = self.runs
        lo, hi = self.interval("wilson")
        cp = self.interval("exact")
        counts = {o.name.lower(): int(np.count_nonzero(r.outcome == o)) for o in Outcome}
        ok = r.outcome == Outcome.SUCCESS
        return {
            "controller": spec.controller or spec.ctrl.level1_law,
            "runs": spec.n_runs,
            "successes": self.n_success,
            "success_rate": self.n_success / spec.n_runs,
            "ci95_wilson": [lo, hi],
            "ci95_clopper_pearson": list(cp),
            "outcomes": counts,
            "mismatch": spec.mismatch,
            "seed": spec.seed,
            "q3_0_range_deg": [math.degrees(v) for v in spec.q3_0_range_rad],
            "deadline_s": spec.duration_s,
            "sensors": None if spec.sensors is None else spec.sensors.to_mapping(),
            **_effects_json(spec.effects),
            "criterion": {
                "q1_tol_deg": math.degrees(spec.criterion.q1_tol_rad),
                "q3_tol_deg": math.degrees(spec.criterion.q3_tol_rad),
                "rate_tol_deg_s": math.degrees(spec.criterion.rate_tol_rad_s),
                "allow_clipping": spec.criterion.allow_clipping,
                "i_max_arm_a": spec.ctrl.i_max_arm_a,
                "i_max_wheel_a": spec.ctrl.i_max_wheel_a,
            },
            "max_wheel_travel_deg_median": (
                _deg(np.median(r.max_abs_q2_rad[ok])) if ok.any() else None
            ),
            "peak_wheel_a_max": float(np.max(r.peak_u_a[:, 1])),
            "worst": self.worst(worst),
            "sensitivity": self.sensitivity()[:5],
            "engine": self.engine,
            "workers": self.workers,
            "wall_s": self.wall_s,
        }


def _effects_json(effects: DriveEffects | None) -> dict[str, Any]:
    """The drive effects of a study for its JSON (no key when none: old files stay)."""
    if effects is None:
        return {}
    return {"effects": {f: getattr(effects, f) for f in effects.__dataclass_fields__}}


def _deg(v: float) -> float | None:
    """Degrees of a finite value, None for NaN (JSON has no NaN)."""
    v = float(v)
    return math.degrees(v) if math.isfinite(v) else None


def _concat(parts: Sequence[ChunkResult]) -> ChunkResult:
    """Join chunk results and sort them by run index."""
    joined = ChunkResult(*(np.concatenate(a) for a in zip(*parts, strict=True)))
    order = np.argsort(joined.index, kind="stable")
    return ChunkResult(*(a[order] for a in joined))


def run_study(
    spec: StudySpec,
    *,
    engine: str = "process",
    workers: int | None = None,
    chunk_size: int = CHUNK_RUNS,
    scheduler: str | None = None,
    local_processes: bool = True,
) -> StudyResult:
    """Run the Monte Carlo study in vectorised chunks, in parallel.

    Parameters
    ----------
    spec : StudySpec
    engine : {"process", "dask"}
        ``process``: a ProcessPoolExecutor on this machine (workers = 1 runs inline).
        ``dask``: ``dask.distributed`` on the scheduler at ``scheduler``, or a
        LocalCluster of ``workers`` workers when it is None.
    workers : int, optional
        Parallel workers (default: the CPU count).
    chunk_size : int
        At most this many runs per vectorised chunk.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``); dask only.
    local_processes : bool
        LocalCluster workers are processes (True) or threads (False).

    Returns
    -------
    StudyResult
        Independent of the engine for a given spec and chunk plan. The plan is
        ``max(min(workers, n_runs), ceil(n_runs / chunk_size))`` equal chunks, so more
        workers than chunks of ``chunk_size`` cut smaller ones, and that can move a run
        decided within a hair: the LQR rows of a tick are one BLAS product, whose
        last bit OpenBLAS rounds by its row count (``--n 1000 --mismatch 0.1``: 447
        successes with 1 to 4 or 8 workers, 446 with 5; chunks of 500: 448).
    """
    w = workers if workers is not None else (os.cpu_count() or 1)
    if not (isinstance(w, int) and w >= 1):
        raise ParamError(f"workers = {workers!r}: must be an int >= 1")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ParamError(f"chunk_size = {chunk_size!r}: must be an int >= 1")
    n_chunks = max(min(w, spec.n_runs), math.ceil(spec.n_runs / chunk_size))
    chunks = [c for c in np.array_split(np.arange(spec.n_runs), n_chunks) if c.size]
    t0 = time.perf_counter()
    if engine == "process":
        if w == 1:
            parts = [run_chunk(spec, c) for c in chunks]
        else:
            with process_pool(min(w, len(chunks))) as pool:
                parts = list(pool.map(run_chunk, [spec] * len(chunks), chunks))
    elif engine == "dask":
        parts = _run_dask(spec, chunks, w, scheduler, local_processes)
    else:
        raise ParamError(f"engine = {engine!r}: must be 'process' or 'dask'")
    return StudyResult(spec, _concat(parts), engine, w, time.perf_counter() - t0)


def _run_dask(
    spec: StudySpec,
    chunks: list[NDArray[np.int64]],
    workers: int,
    scheduler: str | None,
    processes: bool,
) -> list[ChunkResult]:
    """Map the chunks over a dask.distributed cluster (existing or local)."""
    try:
        from distributed import Client
    except ImportError as err:
        raise WheelarmError(
            "engine 'dask' needs the optional dependency dask[distributed]"
        ) from err
    if scheduler is not None:
        with Client(scheduler) as client:
            futures = client.map(run_chunk, [spec] * len(chunks), chunks, pure=False)
            try:
                return client.gather(futures)
            except KeyboardInterrupt:  # a stop signal: the cluster's tasks are dropped
                quiet_dask_shutdown()
                client.cancel(futures)
                raise
    with sigint_ignored_by_children():
        cluster = start_local_cluster(workers, processes)
    stopped = False
    try:
        with Client(cluster) as client:
            futures = client.map(run_chunk, [spec] * len(chunks), chunks, pure=False)
            try:
                return client.gather(futures)
            except KeyboardInterrupt:
                end_local_dask_workers(cluster)
                raise
    except KeyboardInterrupt:
        stopped = True
        close_stopped_cluster(cluster)
        raise
    finally:
        if not stopped:  # (after close_stopped_cluster a second close would hang)
            cluster.close()


@contextlib.contextmanager
def sigint_ignored_by_children() -> Iterator[None]:
    """SIGINT ignored while the block starts processes (a dask LocalCluster's workers).

    Ctrl-C reaches the whole process group; a worker that gets it prints a traceback. A
    signal ignored at exec stays ignored in the new Python, so the workers leave the stop
    to this process. The cost: a Ctrl-C during the block itself is lost (SIGTERM is not).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, saved)


def close_stopped_cluster(cluster: Any) -> None:
    """Close a local cluster whose workers :func:`end_local_dask_workers` ended.

    Its nannies may not all have seen their worker go yet, and dask's close then fails an
    internal assertion; the processes are gone either way, so that failure is dropped, and
    dask's own close at exit (which would print it) is not run again.
    """
    from distributed.deploy.spec import close_clusters

    atexit.unregister(close_clusters)
    with contextlib.suppress(AssertionError, OSError, RuntimeError, TimeoutError):
        cluster.close(timeout=2)


def start_local_cluster(workers: int, processes: bool = True) -> Any:
    """A dask LocalCluster of ``workers`` one-thread workers on a free HTTP port
    (``dashboard_address=None`` binds 8787, and a second study warned). A stop while its
    workers start ends the clusters started (:func:`close_starting_clusters`)."""
    from distributed import LocalCluster

    try:
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=":0",
        )
    except KeyboardInterrupt:  # none returned to close
        close_starting_clusters()
        raise


def close_starting_clusters() -> None:
    """After a stop inside ``LocalCluster()``: end the clusters this process started.

    No cluster was returned to close, and dask's own close at exit fails (a traceback)
    on a worker still starting; so their workers are ended and they are closed here.
    """
    from distributed.deploy.spec import SpecCluster

    for cluster in list(SpecCluster._instances):
        end_local_dask_workers(cluster)
        close_stopped_cluster(cluster)


def quiet_dask_shutdown() -> None:
    """After a stop signal: dask's shutdown is expected, so its warnings and the
    tracebacks of its cancelled tasks (asyncio's "exception was never retrieved") are
    not printed; the tool reports the stop in one line."""
    for name in ("distributed", "asyncio", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def end_local_dask_workers(cluster: Any) -> None:
    """After a stop signal: end a local cluster's worker processes at once (its nannies
    would wait seconds for a busy worker, then start new ones), quietly. Only this
    process's own multiprocessing children are ended."""
    quiet_dask_shutdown()
    for nanny in list(getattr(cluster, "workers", {}).values()):
        with contextlib.suppress(AttributeError):
            nanny.close_gracefully()  # dask's own "do not restart its worker"
    for proc in multiprocessing.active_children():
        proc.kill()


def mismatch_sweep(spec: StudySpec, levels: Sequence[float], **engine: Any) -> list[StudyResult]:
    """The study at several mismatch levels (same seed and N), e.g. 0, 5 %, 10 %, 20 %.

    Parameters
    ----------
    spec : StudySpec
        Its ``mismatch`` is replaced by each level in turn.
    levels : sequence of float
    **engine
        Passed to :func:`run_study` (engine, workers, scheduler, ...).

    Returns
    -------
    list of StudyResult, one per level
    """
    fields_ = {f: getattr(spec, f) for f in spec.__dataclass_fields__}
    return [run_study(StudySpec(**{**fields_, "mismatch": float(m)}), **engine) for m in levels]
