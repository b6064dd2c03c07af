"""The plant: fixed-step RK4 of the nonlinear model (1)-(2), closed-loop simulation, sweep.

Three paths integrate the same equations:

* :func:`rk4_step` / :func:`rk4_steps`: one state, plain floats and ``math.*``
  (for the simulator node, 1 kHz in ROS lockstep), unchecked;
* :func:`rk4_batch_step`: one RK4 step of a batch held as rows (one array per state
  component) with the generalised forces held, over per-run plant constants
  (:func:`plant_constants`); :func:`integrate` (open loop, checked) and the closed
  loops are built on it;
* :func:`simulate`: the closed loop with a batched controller
  (:mod:`wheelarm_sim.batch_control`: the supervisor or the baseline), sampled at the
  controller's rate and held, or evaluated in every RK4 stage (continuous);
  :func:`sweep` runs Section V.

The accelerations are the closed-form kernel of :mod:`wheelarm_control.model`
(:func:`~wheelarm_control.model.accel_lean` on floats, :func:`~wheelarm_control.model.accel_rows`
on arrays) with the generalised force Q = E u + [tau, 0, 0], where tau is an external
pitch torque on the body (a push). :class:`PlantOptions` says how the plant differs
from the controller's model (its parameters, one set per run or for all, its drive
limits, the push) and turns a command into held forces (:meth:`PlantOptions.forces`).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wheelarm_control import model, stability
from wheelarm_control.errors import ParamError
from wheelarm_control.model import (
    ModelConstants,
    accel_lean,
    accel_rows,
    generalised_forces,
    model_constants,
)
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_control.stability import SectionIV
from wheelarm_control.supervisor import ControllerConfig, make_config

from . import batch_control
from .batch_control import BatchController, BatchState

__all__ = [
    "IDEAL_I_MAX_A",
    "Forces",
    "PlantOptions",
    "SimResult",
    "SweepResult",
    "initial_state",
    "integrate",
    "n_steps_of",
    "plant_constants",
    "process_pool",
    "rk4_batch_step",
    "rk4_step",
    "rk4_steps",
    "section5_config",
    "simulate",
    "steps_per_period",
    "sweep",
    "sweep_q3_grid",
]

Array = NDArray[np.float64]

#: Generalised forces held over a step, (Q1 - Q3, Q2, Q3) [N m]: floats or (N,) arrays,
#: from :func:`wheelarm_control.model.generalised_forces` or :meth:`PlantOptions.forces`.
Forces = tuple[Array | float, Array | float, Array | float]


# ------------------------------------------------------------------ plant constants


def plant_constants(robot: RobotParams | Sequence[RobotParams]) -> ModelConstants:
    """The kernel constants of one plant (floats) or of one plant per run ((N,) arrays).

    Parameters
    ----------
    robot : RobotParams or sequence of N RobotParams
        One set of plant parameters for all runs, or one per run (model mismatch).

    Returns
    -------
    ModelConstants
        Floats, or every field an ndarray (N,), for :func:`rk4_batch_step`.
    """
    if isinstance(robot, RobotParams):
        return model_constants(robot)
    ks = [model_constants(r) for r in robot]
    if not ks:
        raise ParamError("plant robots: expected at least one RobotParams")
    return ModelConstants(*(np.array(v) for v in zip(*ks, strict=True)))


# ------------------------------------------------------------------ options, records


@dataclass(frozen=True, slots=True)
class PlantOptions:
    """How the simulated plant differs from the controller's model.

    Attributes
    ----------
    robot : RobotParams, tuple of RobotParams, or None
        The plant's own parameters (model mismatch): one set for all runs, or one per
        run of the batch (a sequence is stored as a tuple; its length must be the
        number of runs); None = the controller's robot.
    i_max_arm_a, i_max_wheel_a : float
        Current limits of the plant's motor drives [A], > 0; inf = none. The plant
        clips the commanded currents to them (on top of the controller's own limits).
    push_torque_nm : float
        External pitch torque on the body [N m], added to the q1 row of E u.
    push_start_s, push_duration_s : float
        The push acts for push_start_s <= t < push_start_s + push_duration_s [s],
        piecewise constant on the RK4 grid (its value at the start of each step).
    """

    robot: RobotParams | tuple[RobotParams, ...] | None = None
    i_max_arm_a: float = math.inf
    i_max_wheel_a: float = math.inf
    push_torque_nm: float = 0.0
    push_start_s: float = 0.0
    push_duration_s: float = 0.0

    def __post_init__(self) -> None:
        if self.robot is not None and not isinstance(self.robot, RobotParams):
            robots = tuple(self.robot)
            if not robots or not all(isinstance(r, RobotParams) for r in robots):
                raise ParamError(
                    "plant.robot: expected a RobotParams or a non-empty sequence of them"
                )
            object.__setattr__(self, "robot", robots)
        for name in ("i_max_arm_a", "i_max_wheel_a"):
            v = getattr(self, name)
            if not v > 0.0:
                raise ParamError(f"plant.{name} = {v!r}: must be > 0 (inf = no limit)")
        for name in ("push_torque_nm", "push_start_s", "push_duration_s"):
            if not math.isfinite(getattr(self, name)):
                raise ParamError(f"plant.{name} = {getattr(self, name)!r}: must be finite")
        if self.push_duration_s < 0.0:
            raise ParamError(f"plant.push_duration_s = {self.push_duration_s!r}: must be >= 0")

    def push_at(self, t_s: float) -> float:
        """Push torque [N m] at time t_s [s]."""
        t0 = self.push_start_s
        return self.push_torque_nm if t0 <= t_s < t0 + self.push_duration_s else 0.0

    def n_robots(self) -> int | None:
        """Number of per-run parameter sets, or None (one plant for all runs)."""
        return len(self.robot) if isinstance(self.robot, tuple) else None

    def constants(self, default: RobotParams, n_runs: int | None = None) -> ModelConstants:
        """Kernel constants of the plant (:func:`plant_constants`).

        Parameters
        ----------
        default : RobotParams
            The robot when ``robot`` is None (the controller's).
        n_runs : int, optional
            Batch size; with per-run robots their number must equal it.

        Returns
        -------
        ModelConstants
            Floats, or (N,) arrays with per-run robots.
        """
        n = self.n_robots()
        if n is not None and n_runs is not None and n != n_runs:
            raise ParamError(f"plant.robot: expected {n_runs} robots (one per run), got {n}")
        return plant_constants(self.robot if self.robot is not None else default)

    def currents(self, u: Array) -> tuple[Array, Array]:
        """The currents the plant applies: the command u (N, 2) clipped to its drive limits."""
        u1 = u[:, 0]
        u2 = u[:, 1]
        if math.isfinite(self.i_max_arm_a):
            u1 = np.clip(u1, -self.i_max_arm_a, self.i_max_arm_a)
        if math.isfinite(self.i_max_wheel_a):
            u2 = np.clip(u2, -self.i_max_wheel_a, self.i_max_wheel_a)
        return u1, u2

    def forces(self, k: ModelConstants, u: Array, tau_body_nm: float) -> Forces:
        """Generalised forces of the command u (N, 2) [A] through the drives, plus a push.

        Parameters
        ----------
        k : ModelConstants
            From :meth:`constants`.
        u : ndarray (N, 2), A
            The controller's command (clipped here to the plant's drive limits).
        tau_body_nm : float, N m
            The push, e.g. ``push_at(t_s)``.

        Returns
        -------
        Forces
            For :func:`rk4_batch_step`.
        """
        u1, u2 = self.currents(u)
        return generalised_forces(k, u1, u2, tau_body_nm)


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


def initial_state(q3_0_rad: ArrayLike) -> Array:
    """The four-wheeled start with the arms lifted, x = (pi/2, 0, q3(0), 0, 0, 0).

    Parameters
    ----------
    q3_0_rad : array_like (...,), rad

    Returns
    -------
    x0 : ndarray (..., 6)
    """
    q3 = np.asarray(q3_0_rad, dtype=np.float64)
    x0 = np.zeros((*q3.shape, 6))
    x0[..., 0] = math.pi / 2.0
    x0[..., 2] = q3
    return x0


def sweep_q3_grid(start_deg: float = -180.0, stop_deg: float = 0.0, step_deg: float = 0.1) -> Array:
    """q3(0) grid of Section V, both ends included (1801 values by default) [rad]."""
    n = round((stop_deg - start_deg) / step_deg) + 1
    return np.radians(np.linspace(start_deg, stop_deg, n))


# ------------------------------------------------------------------ batched RK4


def rk4_batch_step(k: ModelConstants, x: Sequence[Array], f: Forces, dt_s: float) -> list[Array]:
    """One RK4 step of a batch held as rows, with the generalised forces held (unchecked).

    The batched twin of :func:`rk4_steps` (same stages and update).

    Parameters
    ----------
    k : ModelConstants
        From :func:`plant_constants`: floats, or (N,) arrays (one plant per run).
    x : sequence of 6 ndarray (N,)
        The rows [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    f : Forces
        (Q1 - Q3, Q2, Q3) [N m], floats or (N,) arrays, e.g. :meth:`PlantOptions.forces`.
    dt_s : float
        Step [s].

    Returns
    -------
    list of 6 ndarray (N,)
        The rows after the step (new arrays; x is not modified).
    """
    q1, q2, q3, w1, w2, w3 = x
    p13, p2, p3 = f
    h = dt_s
    h2 = 0.5 * h
    acc = accel_rows
    a1, a2, a3 = acc(k, q1, q3, w1, w3, p13, p2, p3)
    v1 = w1 + h2 * a1
    v3 = w3 + h2 * a3
    b1, b2, b3 = acc(k, q1 + h2 * w1, q3 + h2 * w3, v1, v3, p13, p2, p3)
    y1 = w1 + h2 * b1
    y3 = w3 + h2 * b3
    c1, c2, c3 = acc(k, q1 + h2 * v1, q3 + h2 * v3, y1, y3, p13, p2, p3)
    z1 = w1 + h * c1
    z3 = w3 + h * c3
    d1, d2, d3 = acc(k, q1 + h * y1, q3 + h * y3, z1, z3, p13, p2, p3)
    h6 = h / 6.0
    # w2 + 2 (w2 + h2 a2) + 2 (w2 + h2 b2) + (w2 + h c2) = 6 w2 + h (a2 + b2 + c2)
    return [
        q1 + h6 * (w1 + 2.0 * (v1 + y1) + z1),
        q2 + h6 * (6.0 * w2 + h * (a2 + b2 + c2)),
        q3 + h6 * (w3 + 2.0 * (v3 + y3) + z3),
        w1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
        w2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
        w3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
    ]


def _rk4_feedback(acc: Callable[[Array], Array], x: Array, h: float) -> Array:
    """One RK4 step of dx/dt = acc(x) for x (N, 6), acc giving q'' (N, 3) (state feedback)."""

    def f(y: Array) -> Array:
        return np.concatenate([y[:, 3:], acc(y)], axis=1)

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


# ------------------------------------------------------------------ single state, lean


def rk4_step(
    k: ModelConstants,
    x: Sequence[float],
    u: Sequence[float],
    dt_s: float,
    tau_body_nm: float = 0.0,
) -> tuple[float, float, float, float, float, float]:
    """One RK4 step of one state with the input held (lean path, unchecked).

    Parameters
    ----------
    k : ModelConstants
        From :func:`wheelarm_control.model.model_constants` of the plant's robot
        (compute it once).
    x : sequence of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    u : sequence of 2 floats
        Arm and wheel motor currents [A], applied as given (clip them beforehand).
    dt_s : float
        Step [s].
    tau_body_nm : float
        External pitch torque on the body [N m] (a push), held over the step.

    Returns
    -------
    x_next : tuple of 6 floats
    """
    return rk4_steps(k, x, u, dt_s, 1, tau_body_nm)


def rk4_steps(
    k: ModelConstants,
    x: Sequence[float],
    u: Sequence[float],
    dt_s: float,
    n_steps: int,
    tau_body_nm: float = 0.0,
) -> tuple[float, float, float, float, float, float]:
    """n_steps RK4 steps of one state with the input held (e.g. 10 x 1 ms per 10 ms tick).

    Parameters are as :func:`rk4_step`; ``n_steps`` >= 0. The single-state twin of
    :func:`rk4_batch_step` (floats and :func:`wheelarm_control.model.accel_lean`).

    Returns
    -------
    x_next : tuple of 6 floats
    """
    p13, p2, p3 = generalised_forces(k, u[0], u[1], tau_body_nm)
    q1, q2, q3, w1, w2, w3 = (float(v) for v in x)
    h = float(dt_s)
    h2 = 0.5 * h
    h6 = h / 6.0
    acc = accel_lean
    for _ in range(n_steps):
        a1, a2, a3 = acc(k, q1, q3, w1, w3, p13, p2, p3)
        v1 = w1 + h2 * a1
        v3 = w3 + h2 * a3
        b1, b2, b3 = acc(k, q1 + h2 * w1, q3 + h2 * w3, v1, v3, p13, p2, p3)
        y1 = w1 + h2 * b1
        y3 = w3 + h2 * b3
        c1, c2, c3 = acc(k, q1 + h2 * v1, q3 + h2 * v3, y1, y3, p13, p2, p3)
        z1 = w1 + h * c1
        z3 = w3 + h * c3
        d1, d2, d3 = acc(k, q1 + h * y1, q3 + h * y3, z1, z3, p13, p2, p3)
        q1 += h6 * (w1 + 2.0 * (v1 + y1) + z1)
        q2 += h6 * (6.0 * w2 + h * (a2 + b2 + c2))
        q3 += h6 * (w3 + 2.0 * (v3 + y3) + z3)
        w1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
        w2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
        w3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
    return q1, q2, q3, w1, w2, w3


# ------------------------------------------------------------------ batch, open loop


def _check_positive(name: str, value: float) -> float:
    """Return value as a float if finite and > 0, else raise ParamError naming it."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ParamError(f"{name} = {value!r}: must be finite and > 0")
    return v


def n_steps_of(name: str, total: float, dt_s: float) -> int:
    """Number of dt_s steps in total [s], which must be a positive integer multiple.

    Raises ``ParamError`` naming ``name`` otherwise.
    """
    n = round(total / dt_s)
    if n < 1 or abs(n * dt_s - total) > 1e-9 * max(1.0, total):
        raise ParamError(f"{name} = {total!r}: must be a positive multiple of dt_s = {dt_s!r}")
    return n


def integrate(
    robot: RobotParams,
    x0: ArrayLike,
    u: ArrayLike,
    duration_s: float,
    dt_s: float = 1e-3,
    tau_body_nm: float = 0.0,
) -> Array:
    """RK4 of a batch of states with the input held (open loop), final states only.

    Parameters
    ----------
    robot : RobotParams
    x0 : array_like (..., 6)
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    u : array_like (..., 2), A
        Held currents, broadcast against x0's batch shape.
    duration_s : float
        A positive multiple of dt_s [s].
    dt_s : float
        RK4 step [s].
    tau_body_nm : float
        External pitch torque on the body [N m], held.

    Returns
    -------
    x : ndarray (..., 6)
    """
    x0a = model.check_array("x0", x0, 6)
    ua = model.check_array("u", u, 2)
    dt = _check_positive("dt_s", dt_s)
    n = n_steps_of("duration_s", _check_positive("duration_s", duration_s), dt)
    shape = np.broadcast_shapes(x0a.shape[:-1], ua.shape[:-1])
    X = [np.ascontiguousarray(np.broadcast_to(x0a[..., i], shape)).ravel() for i in range(6)]
    ub = np.broadcast_to(ua, (*shape, 2)).reshape(-1, 2)
    k = model_constants(robot)
    f = generalised_forces(k, ub[:, 0].copy(), ub[:, 1].copy(), float(tau_body_nm))
    for _ in range(n):
        X = rk4_batch_step(k, X, f, dt)
    return np.stack(X, axis=-1).reshape(*shape, 6)


# ------------------------------------------------------------------ closed loop


def steps_per_period(rate_hz: float | None, dt_s: float) -> int:
    """RK4 steps of dt_s per controller period 1/rate_hz (1 when continuous, None).

    Raises ``ParamError`` naming rate_hz unless 1/rate_hz is a multiple of dt_s.
    """
    if rate_hz is None:
        return 1
    rate = _check_positive("rate_hz", rate_hz)
    return n_steps_of("1/rate_hz", 1.0 / rate, dt_s)


def simulate(
    cfg: ControllerConfig,
    x0: ArrayLike,
    duration_s: float = 10.0,
    *,
    dt_s: float = 1e-3,
    rate_hz: float | None = 100.0,
    plant: PlantOptions | None = None,
    record_every: int = 1,
    controller: str | BatchController = "smc",
) -> SimResult:
    """Closed-loop simulation of a controller (by default the supervisor) and the plant, batched.

    Parameters
    ----------
    cfg : ControllerConfig
        From :func:`wheelarm_control.supervisor.make_config`; its robot is the
        controller's model.
    x0 : array_like (..., 6)
        Initial states [rad, rad/s], e.g. :func:`initial_state`.
    duration_s : float
        A positive multiple of dt_s [s].
    dt_s : float
        RK4 step [s] (1 ms default).
    rate_hz : float or None
        Controller rate [Hz]: it samples every 1/rate_hz (a multiple of dt_s) and holds
        its output, as on the robot (100 Hz). None = continuous: the control law is
        evaluated in every RK4 stage (the mode is updated once per step).
    plant : PlantOptions or None
        Mismatch (one robot, or one per run), plant current limits, push. None = the
        nominal plant.
    record_every : int
        Record every this many RK4 steps (>= 1).
    controller : {"smc", "baseline"} or BatchController
        The supervisor of cfg (SMC, LQR switch), the velocity-blind baseline
        (:mod:`wheelarm_control.baseline`), or any
        :class:`~wheelarm_sim.batch_control.BatchController`; continuous control
        needs one with a ``law``.

    Returns
    -------
    SimResult
        Samples at t = 0, record_every dt_s, ..., duration_s (when it divides). ``s``,
        ``theta_g`` and ``dtheta_g`` are those of Eq. (3)-(7) of cfg's model, whatever
        the controller.
    """
    plant = plant or PlantOptions()
    x0a = model.check_array("x0", x0, 6)
    batch_shape = x0a.shape[:-1]
    dt = _check_positive("dt_s", dt_s)
    n = n_steps_of("duration_s", _check_positive("duration_s", duration_s), dt)
    sub = steps_per_period(rate_hz, dt)
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ParamError(f"record_every = {record_every!r}: must be an int >= 1")
    ctl = (
        controller
        if isinstance(controller, BatchController)
        else batch_control.make_controller(cfg, controller)
    )
    if rate_hz is None and ctl.law is None:
        raise ParamError(f"rate_hz = None: controller {ctl.name!r} has no continuous law")
    law = ctl.law if rate_hz is None else None
    xs = x0a.reshape(-1, 6)
    N = xs.shape[0]
    K = plant.constants(cfg.robot, N)
    X = [xs[:, i].copy() for i in range(6)]
    T = n // record_every + 1
    rec_x = np.empty((T, N, 6))
    rec_u = np.empty((T, N, 2))
    rec_mode = np.empty((T, N), dtype=np.int8)
    rec_sat = np.empty((T, N), dtype=bool)
    state = ctl.initial_state(N)
    u = np.zeros((N, 2))
    sat = np.zeros(N, dtype=bool)
    j = 0
    for i in range(n + 1):
        t = i * dt
        xa = np.stack(X, axis=-1)
        if i % sub == 0:
            u, sat, state = ctl.step(state, xa, t)
        if i % record_every == 0:
            rec_x[j] = xa
            rec_u[j] = u
            rec_mode[j] = state.mode
            rec_sat[j] = sat
            j += 1
        if i == n:
            break
        tau = plant.push_at(t)
        if law is not None:

            def acc(y: Array, _s: Any = state, _tau: float = tau) -> Array:
                f = plant.forces(K, law(_s, y)[0], _tau)
                return np.stack(accel_rows(K, y[:, 0], y[:, 2], y[:, 3], y[:, 5], *f), axis=-1)

            X = list(_rk4_feedback(acc, np.stack(X, axis=-1), dt).T.copy())
        else:
            X = rk4_batch_step(K, X, plant.forces(K, u, tau), dt)

    t_rec = np.arange(T) * (record_every * dt)
    x_rec = np.moveaxis(rec_x, 0, 1)  # (N, T, 6)
    q = x_rec[..., :3]
    dq = x_rec[..., 3:]
    th, dth, s = batch_control.surface(batch_control.prepare(cfg), q, dq)

    def shaped(a: np.ndarray) -> np.ndarray:
        return a.reshape(*batch_shape, *a.shape[1:])

    return SimResult(
        t=t_rec,
        q=shaped(np.ascontiguousarray(q)),
        dq=shaped(np.ascontiguousarray(dq)),
        u=shaped(np.moveaxis(rec_u, 0, 1).copy()),
        s=shaped(s),
        theta_g=shaped(th),
        dtheta_g=shaped(dth),
        mode=shaped(rec_mode.T.copy()),
        saturated=shaped(rec_sat.T.copy()),
        switch_time_s=state.switch_time_s.reshape(batch_shape),
    )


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
    dt = dt_s
    n = n_steps_of("duration_s", duration_s, dt)
    sub = steps_per_period(rate_hz, dt)
    N = q3_0.size
    K = plant.constants(cfg.robot, N)
    bc = batch_control.prepare(cfg)
    sec = stability.section4(cfg.robot, cfg.ctrl)
    X = [r.copy() for r in initial_state(q3_0).T]
    state: BatchState = batch_control.initial_state(N)
    inside = _inside(sec, *batch_control.theta_rows(bc, X))
    start = inside.copy()
    entered = inside.copy()
    left = np.zeros(N, dtype=bool)
    forces: Forces = (0.0, 0.0, 0.0)
    u = np.zeros((N, 2))
    tau_held = math.nan
    report = max(1, n // 100)
    for i in range(n):
        t = i * dt
        tau = plant.push_at(t)
        if i % sub == 0:
            out = batch_control.step(bc, state, np.stack(X, axis=-1), t)
            u, state = out.u, out.state
            tau_held = math.nan
        if tau != tau_held:
            forces = plant.forces(K, u, tau)
            tau_held = tau
        X = rk4_batch_step(K, X, forces, dt)
        if (i + 1) % check_every == 0:
            inside = _inside(sec, *batch_control.theta_rows(bc, X))
            left |= entered & ~inside
            entered |= inside
        if progress is not None and (i + 1) % report == 0:
            progress((i + 1) / n)
    return start, entered, left, np.stack(X, axis=-1)


def process_pool(max_workers: int) -> ProcessPoolExecutor:
    """A pool of worker processes started from a clean forkserver.

    Never ``fork`` the caller: it may hold DDS threads (an rclpy node, a test
    harness), and a forked copy of a threaded process can die or deadlock.
    """
    return ProcessPoolExecutor(
        max_workers=max_workers, mp_context=multiprocessing.get_context("forkserver")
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
