"""The one batched closed loop: RK4 plant, optional sensor chain, the mode machine.

Every simulation of the controller runs here: :func:`simulate` (time series of a
few runs), :func:`closed_loop` (the Monte Carlo's runs with sensors and mismatch),
the Section V sweep (:mod:`wheelarm_sim.sweep`), the region of attraction and the
comparison with the baseline (wheelarm_tools). They differ only in what they watch,
which is an :class:`Observer` of the loop:

    for i in 0 .. n:                       # plant steps of dt_s
        every 1/rate_hz: x_meas = sensors or true state; u = step_batch(cfg, ...)
        observers see (i, t, true state, u, state)
        if i < n: one RK4 step with u held (or u in every stage: continuous)

The controller is :func:`wheelarm_control.supervisor.step_batch` of ``cfg`` (its
level-1 law is ``cfg.law``: the paper's SMC or the baseline).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wheelarm_control import model
from wheelarm_control.controller_config import ControllerConfig, with_law
from wheelarm_control.errors import ParamError
from wheelarm_control.model_lean import accel_rows
from wheelarm_control.paper_smc import paper_surface
from wheelarm_control.params import RobotParams
from wheelarm_control.supervisor import (
    BatchState,
    Mode,
    initial_batch_state,
    law_batch,
    step_batch,
)

from .drives import DisturbedPlant, DriveEffects
from .observers import Observer, OutcomeStats, Recorder, with_progress
from .plant import (
    PlantOptions,
    _check_positive,
    _rk4_feedback,
    floor_rows,
    n_steps_of,
    rk4_batch_step,
    steps_per_period,
)
from .plant_kernel import held_forces
from .sensors import BatchSensorChain, SensorParams

__all__ = [
    "LoopEnd",
    "LoopResult",
    "Observer",
    "OutcomeStats",
    "Recorder",
    "SimResult",
    "closed_loop",
    "run",
    "simulate",
    "with_progress",
]

Array = NDArray[np.float64]


class LoopEnd(NamedTuple):
    """How the runs ended: true state (N, 6), the mode machine's state, diverged runs."""

    final_x: Array
    state: BatchState
    nonfinite: NDArray[np.bool_]


def run(
    cfg: ControllerConfig,
    x0: Array,
    duration_s: float,
    *,
    dt_s: float = 1e-3,
    rate_hz: float | None = 100.0,
    plant: PlantOptions | None = None,
    sensors: BatchSensorChain | None = None,
    observers: Sequence[Observer] = (),
    park_nonfinite: bool = False,
) -> LoopEnd:
    """Run N closed loops from x0 (N, 6) for duration_s; the observers keep what they need.

    Parameters
    ----------
    cfg : ControllerConfig
        The controller (its model is the nominal one).
    x0 : ndarray (N, 6)
        Initial true states [rad, rad/s].
    duration_s : float
        A positive multiple of dt_s [s].
    dt_s : float
        RK4 step [s].
    rate_hz : float or None
        Controller rate: it samples every 1/rate_hz (a multiple of dt_s) and its output
        is held. None = continuous: the law is evaluated in every RK4 stage (the mode
        is updated once per step); the controller sees the true state then.
    plant : PlantOptions or None
        Mismatch, drive limits, push; None = the nominal plant.
    sensors : BatchSensorChain or None
        What the controller sees; None = the true state.
    observers : sequence of Observer
    park_nonfinite : bool
        A run whose state becomes non-finite is marked and parked at 0 (its final state
        is NaN), so it cannot spoil the others' arithmetic.

    Returns
    -------
    LoopEnd
    """
    plant = plant or PlantOptions()
    dt = _check_positive("dt_s", dt_s)
    n = n_steps_of("duration_s", _check_positive("duration_s", duration_s), dt)
    sub = steps_per_period(rate_hz, dt)
    if rate_hz is None and sensors is not None:
        raise ParamError("rate_hz = None: continuous control sees the true state, no sensors")
    if rate_hz is None and cfg.law.stateful:
        raise ParamError(
            f"rate_hz = None: the {cfg.law.name} law's observer runs at the control rate "
            f"({cfg.ctrl.rate_hz:g} Hz); continuous control is for the stateless laws"
        )
    if rate_hz is None and cfg.K_z != (0.0, 0.0):
        raise ParamError("rate_hz = None: the LQR's integral runs at the control rate")
    if rate_hz is None and cfg.ctrl.lqr_velocity_filter_tau_s > 0.0:
        raise ParamError("rate_hz = None: the LQR's velocity low-pass runs at the control rate")
    N = x0.shape[0]
    K = plant.constants(cfg.robot, N)
    x = np.ascontiguousarray(x0.T, dtype=np.float64)  # (6, N): the rows q1 .. dq3
    state = initial_batch_state(N)
    u = np.zeros((N, 2))
    sat = np.zeros(N, dtype=bool)
    nonfinite = np.zeros(N, dtype=bool)
    forces: Any = None
    tau_held = 0.0
    for i in range(n + 1):
        t = i * dt
        if park_nonfinite:
            finite = np.isfinite(x)
            if not finite.all():  # (one reduction in the common case: every run finite)
                bad = ~finite.all(axis=0)
                nonfinite |= bad
                x[:, bad] = 0.0
        if sensors is not None:
            sensors.observe(i, x.T)
        tick = i % sub == 0
        if tick:
            meas = sensors.measure(i // sub, t, i) if sensors is not None else x.T.copy()
            u, sat, state = step_batch(cfg, state, meas, t)
            forces = None
        for ob in observers:
            ob.on_step(i, t, x, u, sat, state, tick)
        if i == n:
            break
        tau = plant.push_at(t)
        if rate_hz is None:

            def acc(y: Array, _s: BatchState = state, _tau: float = tau) -> Array:
                f = plant.forces(K, law_batch(cfg, _s, y)[0], _tau)
                return np.stack(accel_rows(K, y[:, 0], y[:, 2], y[:, 3], y[:, 5], *f), axis=-1)

            x = np.stack(floor_rows(K, list(_rk4_feedback(acc, x.T.copy(), dt).T.copy())))
            continue
        if forces is None or tau != tau_held:
            # held until the next tick or push: laid out once, not at every step
            forces = held_forces(plant.forces(K, u, tau), N)
            tau_held = tau
        x = rk4_batch_step(K, x, forces, dt)
    final = x.T.copy()
    final[nonfinite] = np.nan
    return LoopEnd(final, state, nonfinite)


def _with_effects(
    plant: PlantOptions | None,
    effects: DriveEffects | None,
    rate_hz: float | None,
    n: int,
    observers: list[Observer],
) -> Any:
    """The plant with the drive effects (also watching the loop), or the plant itself."""
    if effects is None or not effects.any:
        return plant
    if rate_hz is None:
        raise ParamError("effects: the drive effects act per control tick; not with rate_hz None")
    disturbed = DisturbedPlant(plant or PlantOptions(), effects, 1.0 / rate_hz, n)
    observers.insert(0, disturbed)
    return disturbed


# ------------------------------------------------------------------ simulate


class SimResult(NamedTuple):
    """Time series of a closed-loop simulation; leading axes = the batch shape of x0.

    Attributes
    ----------
    t : ndarray (T,), s
    q : ndarray (..., T, 3), rad
    dq : ndarray (..., T, 3), rad/s
    u : ndarray (..., T, 2), A
        The controller's command (after its saturation) held over [t_k, t_k+1).
    s : ndarray (..., T, 2)
        Sliding variables s1 [rad/s], s2 [rad/s], Eq. (7), of the controller's model.
    theta_g : ndarray (..., T), rad
    dtheta_g : ndarray (..., T), rad/s
    mode : ndarray (..., T), int8
        Supervisor mode (IDLE=0, SMC=1, LQR=2, FAULT=3) in force at t_k.
    saturated : ndarray (..., T), bool
        The controller clipped a current at t_k.
    switch_time_s : ndarray (...,), s
        Time of the switch to LQR; nan if none.
    """

    t: Array
    q: Array
    dq: Array
    u: Array
    s: Array
    theta_g: Array
    dtheta_g: Array
    mode: NDArray[np.int8]
    saturated: NDArray[np.bool_]
    switch_time_s: Array


def simulate(
    cfg: ControllerConfig,
    x0: ArrayLike,
    duration_s: float = 10.0,
    *,
    dt_s: float = 1e-3,
    rate_hz: float | None = 100.0,
    plant: PlantOptions | None = None,
    record_every: int = 1,
    controller: str | None = None,
    effects: DriveEffects | None = None,
) -> SimResult:
    """Closed-loop simulation of the controller and the plant, batched, with time series.

    Parameters
    ----------
    cfg : ControllerConfig
        From :func:`wheelarm_control.controller_config.make_config`; its robot is the
        controller's model.
    x0 : array_like (..., 6)
        Initial states [rad, rad/s], e.g. :func:`wheelarm_sim.plant.initial_state`.
    duration_s : float
        A positive multiple of dt_s [s].
    dt_s : float
        RK4 step [s] (1 ms default).
    rate_hz : float or None
        Controller rate [Hz], sampled and held (100 Hz as on the robot); None =
        continuous control.
    plant : PlantOptions or None
        Mismatch (one robot, or one per run), plant current limits, push.
    record_every : int
        Record every this many RK4 steps (>= 1).
    controller : str or None
        A level-1 law in place of cfg's (``"smc"``, ``"baseline"``); None = cfg's.
    effects : DriveEffects or None
        Unmatched disturbances and drive effects (:mod:`wheelarm_sim.drives`).

    Returns
    -------
    SimResult
        Samples at t = 0, record_every dt_s, ..., duration_s (when it divides). ``s``,
        ``theta_g`` and ``dtheta_g`` are those of Eq. (3)-(7) of cfg's model, whatever
        the law.
    """
    x0a = model.check_array("x0", x0, 6)
    batch_shape = x0a.shape[:-1]
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ParamError(f"record_every = {record_every!r}: must be an int >= 1")
    if controller is not None:
        cfg = with_law(cfg, controller)
    rec = Recorder(record_every)
    observers: list[Observer] = [rec]
    plant = _with_effects(plant, effects, rate_hz, x0a.reshape(-1, 6).shape[0], observers)
    end = run(
        cfg,
        x0a.reshape(-1, 6),
        duration_s,
        dt_s=dt_s,
        rate_hz=rate_hz,
        plant=plant,
        observers=observers,
    )
    n = x0a.reshape(-1, 6).shape[0]
    x_rec = rec.series("x", n, (6,))
    q = np.ascontiguousarray(x_rec[..., :3])
    dq = np.ascontiguousarray(x_rec[..., 3:])
    th, dth, s = paper_surface(cfg.consts, cfg.ctrl, q, dq)

    def shaped(a: np.ndarray) -> np.ndarray:
        return a.reshape(*batch_shape, *a.shape[1:])

    return SimResult(
        t=np.array(rec.t),
        q=shaped(q),
        dq=shaped(dq),
        u=shaped(rec.series("u", n, (2,))),
        s=shaped(s),
        theta_g=shaped(th),
        dtheta_g=shaped(dth),
        mode=shaped(rec.series("mode", n, (), np.int8)),
        saturated=shaped(rec.series("saturated", n, (), bool)),
        switch_time_s=end.state.switch_time_s.reshape(batch_shape),
    )


# ------------------------------------------------------------------ the Monte Carlo's loop


class LoopResult(NamedTuple):
    """What :func:`closed_loop` keeps of N runs (the true plant state).

    Attributes
    ----------
    final_x : ndarray (N, 6)
        State at the deadline [rad, rad/s].
    nonfinite : ndarray (N,), bool
        The state became non-finite (the run is frozen from then on).
    faulted : ndarray (N,), bool
        The controller ended in FAULT.
    fell : ndarray (N,), bool
        The body, once lifted off the floor, reached it again (:mod:`wheelarm_control.floor`).
    fell_time_s : ndarray (N,), s
        When it did; NaN if it never fell.
    clipped_ticks : ndarray (N,), int
        Ticks at which the command was clipped at a current limit.
    peak_u_a : ndarray (N, 2), A
        Largest |command| (arm, wheel) after the controller's clipping.
    max_abs_q2_rad : ndarray (N,), rad
        Wheel travel max |q2(t) - q2(0)|.
    min_arm_clearance : ndarray (N,)
        Least cos(q1 + q3) at the ticks: the front axle's height above its height on
        the floor [arm lengths]; below 0 the front wheels went under the floor.
    switch_time_s : ndarray (N,), s
        Time of the switch to the LQR (level 2); NaN if none.
    t : ndarray (T,), s
        Recorded times (empty unless record_every is given).
    x : ndarray (N, T, 6)
        Recorded true states.
    u : ndarray (N, T, 2), A
        Recorded commands.
    mode : ndarray (N, T), int8
    """

    final_x: Array
    nonfinite: NDArray[np.bool_]
    faulted: NDArray[np.bool_]
    fell: NDArray[np.bool_]
    fell_time_s: Array
    clipped_ticks: NDArray[np.int64]
    peak_u_a: Array
    max_abs_q2_rad: Array
    min_arm_clearance: Array
    switch_time_s: Array
    t: Array
    x: Array
    u: Array
    mode: NDArray[np.int8]


def closed_loop(
    cfg: ControllerConfig,
    x0: ArrayLike,
    duration_s: float,
    *,
    controller: str | None = None,
    plant_robots: Sequence[RobotParams] | None = None,
    sensors: SensorParams | None = None,
    rngs: Sequence[np.random.Generator] | None = None,
    plant_i_max_a: tuple[float, float] | None = None,
    push: PlantOptions | None = None,
    dt_s: float = 1e-3,
    record_every: int | None = None,
    effects: DriveEffects | None = None,
) -> LoopResult:
    """Closed loop of N runs: sampled controller (held), sensor chain, RK4 plant.

    Parameters
    ----------
    cfg : ControllerConfig
        The controller's configuration (nominal model); it is never modified.
    x0 : array_like (N, 6)
        Initial true states [rad, rad/s].
    duration_s : float
        Deadline [s], a multiple of the control period.
    controller : str or None
        A level-1 law in place of cfg's (``"smc"``, ``"baseline"``); None = cfg's.
    plant_robots : sequence of N RobotParams, optional
        The plant's parameters per run (mismatch); None = the controller's robot.
    sensors : SensorParams, optional
        None = the controller sees the true state (as :func:`simulate`).
    rngs : sequence of N numpy Generators
        Required with ``sensors``: the noise of run i comes from ``rngs[i]`` only.
    plant_i_max_a : (float, float), optional
        Plant drive limits (arm, wheel) [A]; None = the controller's limits.
    push : PlantOptions, optional
        Only its push torque fields are used (an external pitch torque).
    dt_s : float
        RK4 step [s].
    record_every : int, optional
        Record every this many control ticks (None = no time series).
    effects : DriveEffects, optional
        Unmatched disturbances and drive effects (:mod:`wheelarm_sim.drives`).

    Returns
    -------
    LoopResult
    """
    xa = model.check_array("x0", x0, 6)
    if xa.ndim != 2:
        raise ParamError(f"x0: expected (N, 6), got {xa.shape}")
    n = xa.shape[0]
    if plant_robots is not None and len(plant_robots) != n:
        raise ParamError(f"plant_robots: expected {n} robots, got {len(plant_robots)}")
    if controller is not None:
        cfg = with_law(cfg, controller)
    sub = steps_per_period(cfg.ctrl.rate_hz, dt_s)
    n_steps = n_steps_of("duration_s", duration_s, dt_s)
    if n_steps % sub:
        raise ParamError(f"duration_s = {duration_s!r}: must be a multiple of the control period")
    i_max = plant_i_max_a or (cfg.ctrl.i_max_arm_a, cfg.ctrl.i_max_wheel_a)
    pushed = (
        {}
        if push is None
        else {f: getattr(push, f) for f in ("push_torque_nm", "push_start_s", "push_duration_s")}
    )
    opts = PlantOptions(
        robot=None if plant_robots is None else tuple(plant_robots),
        i_max_arm_a=i_max[0],
        i_max_wheel_a=i_max[1],
        **pushed,
    )
    chain = None
    if sensors is not None:
        if rngs is None or len(rngs) != n:
            raise ParamError(f"rngs: expected {n} generators with sensors")
        chain = BatchSensorChain(
            sensors,
            rngs,
            n_steps // sub + 1,
            dt_s,
            cfg.ctrl.velocity_filter_tau_s,
            dq2_source=cfg.ctrl.dq2_source,
            q1_tau_s=cfg.ctrl.q1_filter_tau_s,
        )
    stats = OutcomeStats(xa[:, 1])
    observers: list[Observer] = [stats]
    rec = None
    if record_every is not None:
        rec = Recorder(record_every * sub)
        observers.append(rec)
    plant = _with_effects(opts, effects, cfg.ctrl.rate_hz, n, observers)
    end = run(
        cfg,
        xa,
        duration_s,
        dt_s=dt_s,
        rate_hz=cfg.ctrl.rate_hz,
        plant=plant,
        sensors=chain,
        observers=observers,
        park_nonfinite=True,
    )
    rec = rec or Recorder(1)
    return LoopResult(
        final_x=end.final_x,
        nonfinite=end.nonfinite,
        faulted=end.state.mode == int(Mode.FAULT),
        fell=np.isfinite(stats.fell_time_s),
        fell_time_s=stats.fell_time_s.copy(),
        clipped_ticks=stats.clipped,
        peak_u_a=stats.peak,
        max_abs_q2_rad=stats.max_q2,
        min_arm_clearance=stats.min_arm_clearance,
        switch_time_s=end.state.switch_time_s.astype(np.float64),
        t=np.array(rec.t),
        x=rec.series("x", n, (6,)),
        u=rec.series("u", n, (2,)),
        mode=rec.series("mode", n, (), np.int8),
    )
