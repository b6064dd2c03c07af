"""The plant: fixed-step RK4 of the nonlinear model (1)-(2), and how it differs from the model.

Three paths integrate the same equations:

* :func:`rk4_step` / :func:`rk4_steps`: one state, plain floats and ``math.*``
  (for the simulator node, 1 kHz in ROS lockstep), unchecked;
* :func:`rk4_batch_step`: one RK4 step of a batch held as rows (one array per state
  component) with the generalised forces held, over per-run plant constants
  (:func:`plant_constants`); :func:`integrate` (open loop, checked) and the closed
  loop (:mod:`wheelarm_sim.closed_loop`) are built on it.

The accelerations are the closed-form kernel of :mod:`wheelarm_control.model_lean`
(:func:`~wheelarm_control.model_lean.accel_lean` on floats,
:func:`~wheelarm_control.model_lean.accel_rows` on arrays) with the generalised force
Q = E u + [tau, 0, 0], where tau is an external pitch torque on the body (a push).
:class:`PlantOptions` says how the plant differs from the controller's model (its
parameters, one set per run or for all, its drive limits, the push) and turns a command
into held forces (:meth:`PlantOptions.forces`).

**The floor** (:mod:`wheelarm_control.floor`): the body cannot pass |q1| = pi/2 (lying on
the floor, the start pose). After every RK4 step, a body beyond it is put back on it
and, if it still moves into the floor, stopped by an inelastic, frictionless contact:
the floor's impulse J acts on the q1 row only (the height of a point of the body depends
on q1 alone), dq+ = dq- + M^-1 e1 J with J such that dq1+ = 0, so the wheel and the arm
take the momentum that the coupling gives them (:func:`floor_rows`, :func:`floor_lean`,
the same formulas on arrays and floats). A body resting on the floor is held there the
same way, step by step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wheelarm_control import model
from wheelarm_control.errors import ParamError
from wheelarm_control.floor import FLOOR_Q1_RAD
from wheelarm_control.model import ModelConstants, model_constants
from wheelarm_control.model_lean import accel_lean, generalised_forces
from wheelarm_control.params import RobotParams

from . import plant_kernel

__all__ = [
    "Forces",
    "PlantOptions",
    "floor_lean",
    "floor_rows",
    "initial_state",
    "integrate",
    "n_steps_of",
    "plant_constants",
    "rk4_batch_step",
    "rk4_step",
    "rk4_steps",
    "steps_per_period",
]

Array = NDArray[np.float64]

#: Generalised forces held over a step, (Q1 - Q3, Q2, Q3) [N m]: floats or (N,) arrays,
#: from :func:`wheelarm_control.model_lean.generalised_forces` or :meth:`PlantOptions.forces`.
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


def _rk4(acc: Callable[..., tuple], k: ModelConstants, x: Sequence, f: Forces, h: float) -> tuple:
    """One RK4 step of x = (q1, q2, q3, dq1, dq2, dq3) with the forces f held, step h [s].

    The stages and the update of both paths: ``acc`` is
    :func:`~wheelarm_control.model_lean.accel_lean` with x six floats, or
    :func:`~wheelarm_control.model_lean.accel_rows` with x six (N,) arrays (new arrays out).
    """
    q1, q2, q3, w1, w2, w3 = x
    p13, p2, p3 = f
    h2 = 0.5 * h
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
    return (
        q1 + h6 * (w1 + 2.0 * (v1 + y1) + z1),
        q2 + h6 * (6.0 * w2 + h * (a2 + b2 + c2)),
        q3 + h6 * (w3 + 2.0 * (v3 + y3) + z3),
        w1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
        w2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
        w3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
    )


def _impulse_lean(
    k: ModelConstants, q1: Any, q3: Any, cos: Callable[[Any], Any] = math.cos
) -> tuple[Any, Any, Any]:
    """M^-1 e1 of a state: the rates one unit of q1 impulse gives [1/(kg m^2)].

    The kernel's elimination (:func:`wheelarm_control.model_lean.accel_lean`) with the
    right-hand side Q = e1 (Q1 - Q3 = 1, Q2 = Q3 = 0) and no C, G. Floats with
    ``math.cos``; the same formula serves arrays (``np.cos``, :func:`floor_rows`) and
    casadi symbols (``casadi.cos``, :mod:`wheelarm_sim.trajopt`).
    """
    bme = k.rb1 * cos(q1)
    e = k.e0 * cos(q1 + q3)
    ec = e * k.inv_M13
    bac = bme * k.inv_a_c
    a2 = -bac / (k.M22 - ec * e - bac * bme)
    a1 = (1.0 - bme * a2) * k.inv_a_c
    return a1, a2, -e * a2 * k.inv_M13 - a1


def floor_lean(k: ModelConstants, x: Sequence[float]) -> tuple[float, ...]:
    """The floor on one state (floats): |q1| <= pi/2, an inelastic stop into it.

    Parameters
    ----------
    k : ModelConstants
    x : sequence of 6 floats
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s, after a step.

    Returns
    -------
    tuple of 6 floats
        x itself while the body is off the floor; else q1 = +-pi/2 and, if dq1 goes into
        the floor, dq1 = 0 with dq2, dq3 changed by the contact impulse (module doc).
    """
    q1 = x[0]
    if -FLOOR_Q1_RAD < q1 < FLOOR_Q1_RAD:
        return tuple(x)
    side = FLOOR_Q1_RAD if q1 > 0.0 else -FLOOR_Q1_RAD
    w1 = x[3]
    if not w1 * side > 0.0:  # on the floor, moving away from it, at rest (or NaN: as rows)
        return (side, x[1], x[2], w1, x[4], x[5])
    m1, m2, m3 = _impulse_lean(k, side, x[2])
    j = w1 / m1
    return (side, x[1], x[2], 0.0, x[4] - m2 * j, x[5] - m3 * j)


def floor_rows(k: ModelConstants, x: Sequence[Array]) -> list[Array]:
    """:func:`floor_lean` on a batch held as rows (6 arrays (N,)); the rows are not modified.

    The constants may be (N,) arrays (one plant per run). Non-finite rows pass unchanged.
    """
    q1 = x[0]
    on = np.abs(q1) >= FLOOR_Q1_RAD
    if not np.any(on):
        return list(x)
    side = np.where(q1 > 0.0, FLOOR_Q1_RAD, -FLOOR_Q1_RAD)
    w1 = x[3]
    into = on & (w1 * side > 0.0)
    q1n = np.where(on, side, q1)
    m1, m2, m3 = _impulse_lean(k, q1n, x[2], np.cos)
    j = np.where(into, w1 / m1, 0.0)
    return [
        q1n,
        x[1],
        x[2],
        np.where(into, 0.0, w1),
        np.where(into, x[4] - m2 * j, x[4]),
        np.where(into, x[5] - m3 * j, x[5]),
    ]


def rk4_batch_step(k: ModelConstants, x: Sequence[Array], f: Forces, dt_s: float) -> Array:
    """One RK4 step of a batch held as rows, with the generalised forces held (unchecked).

    The batched twin of :func:`rk4_steps`: the stages of :func:`_rk4` with
    :func:`~wheelarm_control.model_lean.accel_rows`, then the floor (:func:`floor_lean`;
    :func:`floor_rows` on the rows), compiled and run run by run
    (:mod:`wheelarm_sim.plant_kernel`, the same bits as those numpy functions).

    Parameters
    ----------
    k : ModelConstants
        From :func:`plant_constants`: floats, or (N,) arrays (one plant per run). Its
        values are read once per object (do not change its arrays in place).
    x : ndarray (6, N) or sequence of 6 ndarray (N,)
        The rows [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.
    f : Forces
        (Q1 - Q3, Q2, Q3) [N m], floats or (N,) arrays, e.g. :meth:`PlantOptions.forces`.
    dt_s : float
        Step [s].

    Returns
    -------
    ndarray (6, N)
        The rows after the step (a new array; x is not modified).
    """
    global _kmat_of
    kept = _kmat_of  # read once: another thread may replace it
    if kept[0] is not k:  # the loops hand the same constants in every step
        kept = _kmat_of = (k, plant_kernel.constants_matrix(k))
    return plant_kernel.rk4_floor_rows(kept[1], x, f, dt_s)


#: The last constants rk4_batch_step was given and their matrix (kept: they rarely change).
_kmat_of: tuple[Any, Any] = (None, None)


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
    :func:`rk4_batch_step` (floats and :func:`wheelarm_control.model_lean.accel_lean`;
    the floor after each step, :func:`floor_lean`).

    Returns
    -------
    x_next : tuple of 6 floats
    """
    f = generalised_forces(k, u[0], u[1], tau_body_nm)
    y = tuple(float(v) for v in x)
    h = float(dt_s)
    for _ in range(n_steps):
        y = floor_lean(k, _rk4(accel_lean, k, y, f, h))
    return y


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


# ------------------------------------------------------------------ sampling


def steps_per_period(rate_hz: float | None, dt_s: float) -> int:
    """RK4 steps of dt_s per controller period 1/rate_hz (1 when continuous, None).

    Raises ``ParamError`` naming rate_hz unless 1/rate_hz is a multiple of dt_s.
    """
    if rate_hz is None:
        return 1
    rate = _check_positive("rate_hz", rate_hz)
    return n_steps_of("1/rate_hz", 1.0 / rate, dt_s)
