"""Section V: the sweep of q3(0), and whether (theta_g, dtheta_g) leaves the region E.

From x0 = (pi/2, 0, q3(0), 0) for each q3(0) (-180 deg to 0 in 0.1 deg), one
closed-loop run (:func:`wheelarm_sim.closed_loop.run`) with an observer that tests
membership of E (Theorem 1) along the way; the batch is split over processes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import InvalidStateError, ProcessPoolExecutor
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wheelarm_control import model, stability
from wheelarm_control.controller_config import ControllerConfig, make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.model import whole_body
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_control.stability import SectionIV

from .closed_loop import run, with_progress
from .plant import PlantOptions, _check_positive, initial_state, n_steps_of, steps_per_period

__all__ = [
    "IDEAL_I_MAX_A",
    "StoppablePool",
    "SweepResult",
    "process_pool",
    "section5_config",
    "sweep",
    "sweep_q3_grid",
]

Array = NDArray[np.float64]


class SweepResult(NamedTuple):
    """Section V: one closed-loop run per q3(0), (theta_g, dtheta_g) tested against E.

    Attributes
    ----------
    q3_0_rad : ndarray (N,), rad
    start_in_e : ndarray (N,), bool
        The initial state lies in E.
    entered_e : ndarray (N,), bool
        (theta_g, dtheta_g) is in E at some checked time (t = 0 included).
    left_e_after_entry : ndarray (N,), bool
        It is outside E at a checked time after one at which it was inside.
    final_x : ndarray (N, 6)
        State at the end [rad, rad/s].
    wall_s : float
        Wall-clock time of the sweep [s].
    """

    q3_0_rad: Array
    start_in_e: NDArray[np.bool_]
    entered_e: NDArray[np.bool_]
    left_e_after_entry: NDArray[np.bool_]
    final_x: Array
    wall_s: float

    def counts(self) -> dict[str, int | float]:
        """Return the JSON form of ``wheelarm sweep --json``."""
        return {
            "runs": int(self.q3_0_rad.size),
            "start_in_e": int(np.count_nonzero(self.start_in_e)),
            "entered_e": int(np.count_nonzero(self.entered_e)),
            "left_e_after_entry": int(np.count_nonzero(self.left_e_after_entry)),
            "wall_s": float(self.wall_s),
        }


def sweep_q3_grid(start_deg: float = -180.0, stop_deg: float = 0.0, step_deg: float = 0.1) -> Array:
    """q3(0) grid of Section V, both ends included (1801 values by default) [rad]."""
    n = round((stop_deg - start_deg) / step_deg) + 1
    return np.radians(np.linspace(start_deg, stop_deg, n))


# ------------------------------------------------------------------ batched RK4


# ------------------------------------------------------------------ Section V sweep


#: Current limit that never binds [A], for the ideal actuators of Section V.
IDEAL_I_MAX_A = 1e6


def section5_config(robot: RobotParams, ctrl: ControllerParams) -> ControllerConfig:
    """The controller of the paper's simulation study (Section V): SMC alone, ideal drives.

    The paper's sweep uses the law (11) without the LQR switch (that is the
    experiment's, Section VI) and states no current limit, so the switch is off, the
    current limits are lifted (:data:`IDEAL_I_MAX_A`) and the |q1| fault limit is
    180 deg (the runs from q3(0) near -180 deg pass q1 = 100 deg on the way up).

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
        The design (lambda, K, c, P); its switch, limits and q1_limit are replaced.

    Returns
    -------
    ControllerConfig
    """
    ideal = ctrl.replace(
        switch_enabled=False,
        i_max_arm_a=IDEAL_I_MAX_A,
        i_max_wheel_a=IDEAL_I_MAX_A,
        q1_limit_deg=180.0,
    )
    return make_config(robot, ideal)


def _inside(sec: SectionIV, th: Array, dth: Array) -> NDArray[np.bool_]:
    """(theta_g, dtheta_g) in E = {V <= gamma}, Eq. (21)."""
    return stability.in_E(sec, th, dth)


class _RegionMonitor:
    """Observer: start in E, entered E, left E after entering, every check_every steps."""

    def __init__(self, cfg: ControllerConfig, check_every: int) -> None:
        self.k = cfg.consts
        self.sec = stability.section4(cfg.robot, cfg.ctrl)
        self.check_every = check_every
        self.start: NDArray[np.bool_] | None = None
        self.entered: NDArray[np.bool_] | None = None
        self.left: NDArray[np.bool_] | None = None

    def on_step(self, i, t_s, rows, u, saturated, state, tick) -> None:
        if i % self.check_every:
            return
        inside = _inside(self.sec, *whole_body(self.k, rows[0], rows[2], rows[3], rows[5]))
        if self.start is None:
            self.start = inside.copy()
            self.entered = inside.copy()
            self.left = np.zeros_like(inside)
            return
        self.left |= self.entered & ~inside
        self.entered |= inside


def _sweep_chunk(
    cfg: ControllerConfig,
    q3_0: Array,
    duration_s: float,
    dt_s: float,
    rate_hz: float,
    check_every: int,
    plant: PlantOptions,
    progress: Callable[[float], None] | None = None,
) -> tuple[Array, Array, Array, Array]:
    """Run one chunk of the sweep; return (start_in_e, entered, left, final_x)."""
    monitor = _RegionMonitor(cfg, check_every)
    observers: list = [monitor]
    if progress is not None:
        observers.append(with_progress(progress, n_steps_of("duration_s", duration_s, dt_s)))
    end = run(
        cfg,
        initial_state(q3_0),
        duration_s,
        dt_s=dt_s,
        rate_hz=rate_hz,
        plant=plant,
        observers=observers,
    )
    return monitor.start, monitor.entered, monitor.left, end.final_x


def _worker_init() -> None:
    """A worker ignores SIGINT: Ctrl-C reaches the whole process group, and the parent
    alone decides (it stops the pool; a worker's KeyboardInterrupt would print a traceback)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}

#: The hook :func:`_ignore_cancelled_future_race` passes every other exception to (the one
#: in place when :func:`process_pool` installed it).
_previous_excepthook = threading.excepthook


def _ignore_cancelled_future_race(args: threading.ExceptHookArgs) -> None:
    """threading.excepthook without CPython's gh-107219 race (fixed upstream in 3.12).

    A stopped ``pool.map`` cancels its pending futures; when the workers are then ended,
    the pool's manager thread marks every pending future failed, and on a cancelled one
    Python 3.11 raises InvalidStateError there: a traceback on stderr after the tool's
    one stop line. That exception of that thread is dropped; every other goes on.
    """
    if isinstance(args.exc_value, InvalidStateError) and (
        type(args.thread).__name__ == "_ExecutorManagerThread"
    ):
        return
    _previous_excepthook(args)


class StoppablePool(ProcessPoolExecutor):
    """A ProcessPoolExecutor that, left by an exception (a stop signal: KeyboardInterrupt),
    terminates its workers at once instead of waiting for the tasks they are running.

    ``ProcessPoolExecutor.__exit__`` waits for every running task, so a stopped study
    went on for seconds, and a SIGTERM that killed the parent left the workers (and the
    forkserver and resource tracker they keep alive) running.
    """

    def _adjust_process_count(self) -> None:
        # A stop signal handled inside Process.start() (after the forkserver has forked the
        # worker, before the pool has its pid) leaves a worker that terminate() cannot
        # see; it then outlives the parent and prints a traceback when the parent's
        # semaphores are gone. So a SIGINT or SIGTERM is noted while a worker starts and
        # raised again once the pool knows it. (Blocking the signal is not enough: the
        # kernel hands it to another thread, and Python still runs the handler here.)
        if threading.current_thread() is not threading.main_thread():
            super()._adjust_process_count()  # type: ignore[misc]
            return
        noted: list[int] = []
        # only a handler a program set on purpose (the tools' stop_signals_raise): Python's
        # default one may stand for rclpy's, installed from C, which could not be put back
        saved = {
            sig: signal.signal(sig, lambda n, _f: noted.append(n))
            for sig in STOP_SIGNALS
            if callable(h := signal.getsignal(sig)) and h is not signal.default_int_handler
        }
        try:
            super()._adjust_process_count()  # type: ignore[misc]
        finally:
            for sig, handler in saved.items():
                signal.signal(sig, handler)
            if noted:
                signal.raise_signal(noted[0])  # now its own handler runs

    def __exit__(self, exc_type: object, exc: object, tb: object) -> bool:
        if exc_type is None:
            return bool(super().__exit__(exc_type, exc, tb))
        self.terminate()
        return False

    def terminate(self, timeout_s: float = 1.0) -> None:
        """Cancel what is queued and end every worker (SIGTERM, then SIGKILL after
        ``timeout_s``); never raises."""
        procs = list((getattr(self, "_processes", None) or {}).values())
        manager = getattr(self, "_executor_manager_thread", None)
        self.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                p.terminate()
        deadline = time.monotonic() + timeout_s
        for p in procs:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                p.join(max(0.0, deadline - time.monotonic()))
                if p.is_alive():
                    p.kill()
                    p.join(timeout_s)
        if manager is not None:
            # Python's exit hook writes to the manager's wakeup pipe without the lock the
            # manager closes it under (3.11): a stopped study printed 'OSError: Bad file
            # descriptor' from threading._shutdown. Once the manager is done, the hook
            # sees the pipe closed.
            manager.join(timeout_s)


def process_pool(max_workers: int) -> StoppablePool:
    """A pool of worker processes started from a clean forkserver.

    Never ``fork`` the caller: it may hold DDS threads (an rclpy node, a test
    harness), and a forked copy of a threaded process can die or deadlock. The workers
    ignore SIGINT, and an exception (a stop signal) leaving the ``with`` block ends them
    at once (:class:`StoppablePool`), with no traceback of Python's own race in doing so
    (:func:`_ignore_cancelled_future_race`).
    """
    global _previous_excepthook
    if threading.excepthook is not _ignore_cancelled_future_race:
        _previous_excepthook, threading.excepthook = (
            threading.excepthook,
            _ignore_cancelled_future_race,
        )
    return StoppablePool(
        max_workers=max_workers,
        mp_context=multiprocessing.get_context("forkserver"),
        initializer=_worker_init,
    )


def sweep(
    cfg: ControllerConfig,
    q3_0_rad: ArrayLike | None = None,
    *,
    duration_s: float = 10.0,
    dt_s: float = 1e-3,
    rate_hz: float = 100.0,
    check_every: int = 1,
    plant: PlantOptions | None = None,
    workers: int = 1,
    progress: Callable[[float], None] | None = None,
) -> SweepResult:
    """Section V: from x0 = (pi/2, 0, q3(0), 0) for each q3(0), does (theta_g, dtheta_g)
    leave the region E of Theorem 1 once it has entered it?

    Parameters
    ----------
    cfg : ControllerConfig
        The controller; :func:`section5_config` gives the paper's (SMC alone, ideal
        drives). With the configured current limits the runs from q3(0) above about
        -85 deg saturate and many leave E.
    q3_0_rad : array_like (N,) or None, rad
        Initial arm angles; None = :func:`sweep_q3_grid` (-180 deg to 0 in 0.1 deg).
    duration_s, dt_s, rate_hz : float
        10 s runs, 1 ms RK4, controller sampled at 100 Hz and held.
    check_every : int
        Test membership of E every this many RK4 steps (1 = every step).
    plant : PlantOptions or None
        Its ``robot`` may hold one RobotParams per q3(0).
    workers : int
        Split the batch over this many processes (>= 1); the first part runs in this
        process, the others in a process pool.
    progress : callable(fraction) or None
        Called about 100 times with the fraction done (of this process's part).

    Returns
    -------
    SweepResult
    """
    plant = plant or PlantOptions()
    q3 = (
        sweep_q3_grid()
        if q3_0_rad is None
        else model.check_array("q3_0_rad", np.atleast_1d(q3_0_rad), None).ravel()
    )
    dt = _check_positive("dt_s", dt_s)
    dur = _check_positive("duration_s", duration_s)
    n_steps_of("duration_s", dur, dt)
    steps_per_period(rate_hz, dt)
    if not (isinstance(check_every, int) and check_every >= 1):
        raise ParamError(f"check_every = {check_every!r}: must be an int >= 1")
    if not (isinstance(workers, int) and workers >= 1):
        raise ParamError(f"workers = {workers!r}: must be an int >= 1")
    n_robots = plant.n_robots()
    if n_robots is not None and n_robots != q3.size:
        raise ParamError(f"plant.robot: expected {q3.size} robots (one per run), got {n_robots}")
    t0 = time.perf_counter()
    chunks = [c for c in np.array_split(np.arange(q3.size), workers) if c.size]

    def args(c: NDArray[np.intp]) -> tuple:
        opts = plant
        if isinstance(plant.robot, tuple):
            opts = dataclasses.replace(plant, robot=tuple(plant.robot[j] for j in c))
        return (cfg, q3[c], dur, dt, float(rate_hz), check_every, opts)

    if len(chunks) == 1:
        parts = [_sweep_chunk(*args(chunks[0]), progress)]
    else:
        with process_pool(len(chunks) - 1) as pool:
            futures = [pool.submit(_sweep_chunk, *args(c)) for c in chunks[1:]]
            parts = [_sweep_chunk(*args(chunks[0]), progress)]
            parts += [f.result() for f in futures]
    start, entered, left, final_x = (np.concatenate(p) for p in zip(*parts, strict=True))
    return SweepResult(
        q3_0_rad=q3,
        start_in_e=start,
        entered_e=entered,
        left_e_after_entry=left,
        final_x=final_x,
        wall_s=time.perf_counter() - t0,
    )
