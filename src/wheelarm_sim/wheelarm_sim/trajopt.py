"""Trajectory optimisation under the current limits: is there a way up at all?

A controller that fails from a start on a plant may fail because of its design or because
no current history within the limits brings that plant up. This module asks the second
question of the plant itself (issue 24, item 5): a multiple-shooting NLP in casadi, solved
by IPOPT, over the simulator's own discretisation.

**The dynamics are the plant's.** Each 10 ms control interval (the controller's 100 Hz,
currents held) is ten 1 ms RK4 steps of :func:`wheelarm_sim.plant._rk4` with the
accelerations of :func:`wheelarm_control.model_lean.accel_rows` (the plant's kernel,
equal to :func:`wheelarm_control.model.forward_dynamics`), evaluated on casadi symbols:
no second copy of the equations of motion.

**The floor** (:mod:`wheelarm_control.floor`, :func:`wheelarm_sim.plant.floor_lean`):
the trajectory has two phases, chosen before the solve. For the first ``contact_ticks``
intervals the body lies on the floor: after every 1 ms step it is put back on q1 = pi/2
and its rate into the floor is stopped by the plant's inelastic impulse (the same
formula, :func:`wheelarm_sim.plant._impulse_lean`), and the step must indeed end in the floor
(q1 >= pi/2, dq1 >= 0 before the projection), so the plant would have done the same.
The arm can move while the body lies (the reaction pushes the body into the floor).
After that the body is free: |q1| < pi/2 after every 1 ms step, so the plant's floor
never acts. The front wheels, which the plant lets pass the floor, are kept above it
(cos(q1 + q3) >= 0 after every step; ``TrajoptSpec.arm_floor``): a way up that swings
the arm through the floor is no way up. A trajectory of the NLP is thus a trajectory of
the plant, up to the solver's tolerance; :func:`replay` checks it by running the
currents open loop through :func:`wheelarm_sim.plant.rk4_steps` (the simulator node's
path).

**The goal**: q1 = q3 = 0 and dq = 0 at the horizon (q2 free), with |u1| <= i_max_arm,
|u2| <= i_max_wheel on every interval; the cost is the mean of (u1/i_max_arm)^2 +
(u2/i_max_wheel)^2. A way up is **found** when IPOPT converges and the replay ends
within the study's success tolerance (:class:`wheelarm_control.outcome.SuccessCriterion`:
1 deg, 1 deg/s), never back on the floor after lift-off, the front wheels never below
it, never above a limit.

**What "not found" means.** IPOPT is a local solver: a failure from every initial guess
and phase length tried is evidence, not a proof, that no way up exists.
:func:`static_lift_off` gives a proof of a weaker statement: the smallest body
acceleration into the air that the limits allow at rest on the floor, over every arm
angle; if it is positive everywhere the body cannot leave the floor from rest in any arm
pose (quasi-static: an arm swung fast could still help).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.errors import ParamError
from wheelarm_control.floor import FLOOR_Q1_RAD, fell_index
from wheelarm_control.model import ModelConstants, f_bar, g_bar, model_constants
from wheelarm_control.model_lean import accel_rows, generalised_forces
from wheelarm_control.outcome import SuccessCriterion
from wheelarm_control.params import RobotParams

from . import plant
from .plant import initial_state, rk4_steps

__all__ = [
    "TrajoptResult",
    "TrajoptSpec",
    "accel_casadi",
    "find_way_up",
    "floor_step_casadi",
    "hold",
    "replay",
    "solve",
    "static_lift_off",
]

Array = NDArray[np.float64]

#: The plant's RK4 step [s] (the simulator's 1 kHz).
PLANT_DT_S = 1e-3
#: Clearance kept from the floor angle in the free phase, and into it in the contact
#: phase [rad], so the plant's floor test takes the NLP's branch despite the tolerance.
FLOOR_MARGIN_RAD = 1e-7


@dataclass(frozen=True, slots=True)
class TrajoptSpec:
    """One question: can this plant get up from this start within these limits?

    Attributes
    ----------
    robot : RobotParams
        The plant (e.g. a corner of the mismatch box).
    q3_0_rad : float
        The start (:func:`wheelarm_sim.plant.initial_state`): on four wheels, at rest.
    i_max_arm_a, i_max_wheel_a : float
        The current limits [A], > 0.
    horizon_s : float
        Time to be upright and at rest [s], a multiple of 1/rate_hz.
    rate_hz : float
        Rate of the piecewise-constant currents [Hz] (the controller's).
    max_iter : int
        IPOPT's iteration limit per solve.
    arm_floor : bool
        The front wheels may not pass below the floor: cos(q1 + q3) >= 0 after every
        1 ms step (the plant does not model that contact, :mod:`wheelarm_control.floor`;
        without this the optimiser swings the arm through the floor). Default True.
    """

    robot: RobotParams
    q3_0_rad: float
    i_max_arm_a: float = 4.0
    i_max_wheel_a: float = 12.0
    horizon_s: float = 5.0
    rate_hz: float = 100.0
    max_iter: int = 500
    arm_floor: bool = True

    def __post_init__(self) -> None:
        for name in ("i_max_arm_a", "i_max_wheel_a", "horizon_s", "rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ParamError(f"{name} = {v!r}: must be finite and > 0")
        if not (math.isfinite(self.q3_0_rad) and abs(self.q3_0_rad) <= math.pi):
            raise ParamError(f"q3_0 = {self.q3_0_rad!r} rad: must be within [-pi, pi]")
        if self.max_iter < 1:
            raise ParamError(f"max_iter = {self.max_iter!r}: must be >= 1")
        self.ticks()
        self.substeps()

    def ticks(self) -> int:
        """Number of control intervals in the horizon."""
        return plant.n_steps_of("horizon_s", self.horizon_s, 1.0 / self.rate_hz)

    def substeps(self) -> int:
        """Plant RK4 steps per control interval."""
        return plant.steps_per_period(self.rate_hz, PLANT_DT_S)


@dataclass(frozen=True, slots=True)
class TrajoptResult:
    """The outcome of :func:`solve` (one phase length and guess) or :func:`find_way_up`.

    Attributes
    ----------
    spec : TrajoptSpec
    found : bool
        IPOPT converged and the replay is upright and at rest, within the limits.
    converged : bool
        IPOPT reported success.
    status : str
        IPOPT's return status.
    contact_ticks : int
        Intervals the body lay on the floor before lift-off.
    cost : float
        Mean of (u1/i_max_arm)^2 + (u2/i_max_wheel)^2 (NaN if not solved).
    t_s : ndarray (N+1,)
        Tick times [s].
    x : ndarray (N+1, 6)
        The NLP's states at the ticks.
    u : ndarray (N, 2)
        The currents [A], held over each interval.
    x_replay : ndarray (N+1, 6)
        The plant's states when the currents are replayed open loop.
    score : float
        Final replay error relative to the success tolerance (< 1: upright at rest).
    fell : bool
        In the replay the body came back to the floor after lift-off.
    arm_clearance_m : float
        The replay's least L cos(q1 + q3) [m] (:func:`replay`).
    iterations : int
        IPOPT iterations.
    attempts : list of dict
        Every solve :func:`find_way_up` made (contact_ticks, guess, status, score).
    """

    spec: TrajoptSpec
    found: bool
    converged: bool
    status: str
    contact_ticks: int
    cost: float
    t_s: Array
    x: Array
    u: Array
    x_replay: Array
    score: float
    fell: bool
    arm_clearance_m: float
    iterations: int
    attempts: list[dict] = field(default_factory=list)

    def summary(self) -> dict:
        """JSON-ready figures (no time series)."""
        xr = self.x_replay[-1]
        lift = np.flatnonzero(np.abs(self.x_replay[:, 0]) < FLOOR_Q1_RAD - 1e-6)
        return {
            "q3_0_deg": round(math.degrees(self.spec.q3_0_rad), 9),
            "i_max_arm_a": self.spec.i_max_arm_a,
            "i_max_wheel_a": self.spec.i_max_wheel_a,
            "horizon_s": self.spec.horizon_s,
            "found": self.found,
            "converged": self.converged,
            "status": self.status,
            "contact_ticks": self.contact_ticks,
            "lift_off_s": float(self.t_s[lift[0]]) if lift.size else None,
            "cost": self.cost,
            "peak_u1_a": float(np.max(np.abs(self.u[:, 0]))) if self.u.size else None,
            "peak_u2_a": float(np.max(np.abs(self.u[:, 1]))) if self.u.size else None,
            "replay_final_deg": {
                "q1": math.degrees(xr[0]),
                "q3": math.degrees(xr[2]),
                "dq1": math.degrees(xr[3]),
                "dq2": math.degrees(xr[4]),
                "dq3": math.degrees(xr[5]),
            },
            "replay_score": self.score,
            "replay_fell": self.fell,
            "replay_arm_clearance_m": self.arm_clearance_m,
            "iterations": self.iterations,
            "attempts": self.attempts,
        }


# ------------------------------------------------------------------ casadi dynamics


def _ca():  # the casadi module, imported only here
    try:
        import casadi
    except ImportError:  # pragma: no cover - a pinned dependency
        raise ParamError(
            "trajopt needs casadi (pip install casadi; rosdep key casadi-pip)"
        ) from None
    # np.sin / np.cos of a casadi symbol (accel_rows) give casadi symbols
    casadi.GlobalOptions.setNumpyMode(1)
    return casadi


def accel_casadi(k: ModelConstants, x: Sequence, u: Sequence) -> tuple:
    """The plant's accelerations (ddq1, ddq2, ddq3) of a casadi state x (6) and current u (2).

    :func:`wheelarm_control.model_lean.accel_rows` itself on casadi symbols (it uses only
    arithmetic, sin and cos).
    """
    _ca()  # numpy's sin and cos on casadi symbols
    p13, p2, p3 = generalised_forces(k, u[0], u[1])
    return accel_rows(k, x[0], x[2], x[3], x[5], p13, p2, p3)


def _rk4_casadi(k: ModelConstants, x: Sequence, u: Sequence, h: float) -> tuple:
    """One plant RK4 step (:func:`wheelarm_sim.plant._rk4`, the same stages) on casadi."""
    f = generalised_forces(k, u[0], u[1])
    return plant._rk4(accel_rows, k, x, f, h)


def floor_step_casadi(k: ModelConstants, x: Sequence, u: Sequence, h: float) -> tuple:
    """One plant step with the body on the floor (q1 > 0 side), on casadi symbols.

    The RK4 step, then the plant's projection of :func:`wheelarm_sim.plant.floor_lean`
    on its branch "beyond the floor and moving into it": q1 = pi/2, dq1 = 0, and the
    impulse's share on dq2, dq3.

    Returns
    -------
    (x_next, q1_pre, dq1_pre)
        The state after the step (6-tuple), and q1, dq1 before the projection (the NLP
        requires q1_pre >= pi/2 and dq1_pre >= 0, where the plant takes this branch).
    """
    ca = _ca()
    y = _rk4_casadi(k, x, u, h)
    m1, m2, m3 = plant._impulse_lean(k, FLOOR_Q1_RAD, y[2], ca.cos)
    j = y[3] / m1
    return (FLOOR_Q1_RAD, y[1], y[2], 0.0 * y[3], y[4] - m2 * j, y[5] - m3 * j), y[0], y[3]


def _interval_functions(k: ModelConstants, n_sub: int, h: float):
    """casadi Functions of one control interval: free (x, u) -> (x+, q1 after each step)
    and on the floor (x, u) -> (x+, q1 and dq1 before each projection); both also give
    cos(q1 + q3) after each step (>= 0: the front wheels not below the floor)."""
    ca = _ca()
    xs = ca.SX.sym("x", 6)
    us = ca.SX.sym("u", 2)
    y = tuple(xs[i] for i in range(6))
    q1s, arm = [], []
    for _ in range(n_sub):
        y = _rk4_casadi(k, y, (us[0], us[1]), h)
        q1s.append(y[0])
        arm.append(ca.cos(y[0] + y[2]))
    free = ca.Function("free", [xs, us], [ca.vertcat(*y), ca.vertcat(*q1s), ca.vertcat(*arm)])
    y = tuple(xs[i] for i in range(6))
    pre_q1, pre_dq1, arm = [], [], []
    for _ in range(n_sub):
        y, a, b = floor_step_casadi(k, y, (us[0], us[1]), h)
        pre_q1.append(a)
        pre_dq1.append(b)
        arm.append(ca.cos(y[0] + y[2]))
    floor = ca.Function(
        "floor",
        [xs, us],
        [ca.vertcat(*y), ca.vertcat(*pre_q1), ca.vertcat(*pre_dq1), ca.vertcat(*arm)],
    )
    return free, floor


# ------------------------------------------------------------------ replay


def replay(spec: TrajoptSpec, u: Array) -> tuple[Array, float, bool]:
    """The currents u (N, 2) [A] open loop through the project's plant (1 ms RK4, floor).

    Returns
    -------
    x : ndarray (N+1, 6)
        States at the ticks.
    score : float
        :meth:`SuccessCriterion.score` of the final state (< 1: upright and at rest).
    fell : bool
        The body came back to the floor after lift-off (checked at every 1 ms step).
    arm_clearance_m : float
        The least height of the front axle above its height on the floor, L cos(q1 + q3)
        [m], over every 1 ms step (< 0: the arm passed through the floor, which the plant
        does not stop).
    """
    k = model_constants(spec.robot)
    n_sub = spec.substeps()
    x = tuple(float(v) for v in initial_state(spec.q3_0_rad))
    out = [x]
    q1_ms = [x[0]]
    arm = math.cos(x[0] + x[2])
    for uk in np.asarray(u, dtype=np.float64):
        for _ in range(n_sub):
            x = rk4_steps(k, x, (float(uk[0]), float(uk[1])), PLANT_DT_S, 1)
            q1_ms.append(x[0])
            arm = min(arm, math.cos(x[0] + x[2]))
        out.append(x)
    xa = np.array(out)
    fell = fell_index(np.array(q1_ms)) is not None
    return xa, float(SuccessCriterion().score(xa[-1])), fell, spec.robot.L * arm


def hold(
    spec: TrajoptSpec, x_end: Array, k_lq: Array, hold_s: float
) -> tuple[Array, float, float, float, bool]:
    """After the horizon: the LQR u = -K (x - x_r) on the plant's true state, clipped to the
    limits, for hold_s [s] at the controller's rate (the upright is unstable: an open-loop
    replay cannot stay there, a controller can).

    Parameters
    ----------
    x_end : ndarray (6,)
        The replay's state at the horizon.
    k_lq : ndarray (2, 6)
        :func:`wheelarm_control.lqr.lqr_gain` of the controller's model.

    Returns
    -------
    x : ndarray (6,)
        The state at the horizon + hold_s.
    score : float
        Its :meth:`SuccessCriterion.score`.
    peak_u1, peak_u2 : float
        The largest commanded currents [A], before clipping.
    clipped : bool
        A command beyond a limit (the study's over-current).
    """
    k = model_constants(spec.robot)
    n_sub = spec.substeps()
    x = tuple(float(v) for v in x_end)
    x_r = np.array([0.0, x[1], 0.0, 0.0, 0.0, 0.0])
    i_max = np.array([spec.i_max_arm_a, spec.i_max_wheel_a])
    peak = np.zeros(2)
    clipped = False
    for _ in range(plant.n_steps_of("hold_s", hold_s, 1.0 / spec.rate_hz)):
        u = -k_lq @ (np.array(x) - x_r)
        peak = np.maximum(peak, np.abs(u))
        clipped |= bool(np.any(np.abs(u) > i_max))
        u = np.clip(u, -i_max, i_max)
        x = rk4_steps(k, x, (float(u[0]), float(u[1])), PLANT_DT_S, n_sub)
    xa = np.array(x)
    return xa, float(SuccessCriterion().score(xa)), float(peak[0]), float(peak[1]), clipped


# ------------------------------------------------------------------ the NLP


def _guess(spec: TrajoptSpec, contact_ticks: int, q3_lift_rad: float, t_up_frac: float) -> Array:
    """States at the ticks (N+1, 6): on the floor the arm moves from q3(0) to q3_lift,
    then q1 and q3 blend (a cosine) to upright over a share t_up_frac of the rest."""
    n = spec.ticks()
    dt = 1.0 / spec.rate_hz
    t = np.arange(n + 1) * dt
    x = np.zeros((n + 1, 6))
    x[:, 0] = FLOOR_Q1_RAD
    q3a = spec.q3_0_rad
    if contact_ticks > 0:
        s = np.clip(t / (contact_ticks * dt), 0.0, 1.0)
        x[:, 2] = q3a + (q3_lift_rad - q3a) * 0.5 * (1.0 - np.cos(math.pi * s))
        q3a = q3_lift_rad
    else:
        x[:, 2] = q3a
    t0 = contact_ticks * dt
    t_up = max(t_up_frac * (spec.horizon_s - t0), dt)
    s = np.clip((t - t0) / t_up, 0.0, 1.0)
    blend = 0.5 * (1.0 - np.cos(math.pi * s))
    up = t >= t0
    x[up, 0] = FLOOR_Q1_RAD * (1.0 - blend[up])
    x[up, 2] = q3a * (1.0 - blend[up])
    x[:, 3] = np.gradient(x[:, 0], dt)
    x[:, 5] = np.gradient(x[:, 2], dt)
    x[0, 3:] = 0.0
    x[-1, 3:] = 0.0
    return x


def solve(
    spec: TrajoptSpec,
    contact_ticks: int = 0,
    x_guess: Array | None = None,
    u_guess: Array | None = None,
) -> TrajoptResult:
    """One NLP: lie on the floor for ``contact_ticks`` intervals, then rise, upright at rest
    at the horizon; IPOPT from the given guess (default :func:`_guess` with the arm
    brought to -120 deg on the floor). The result is replayed (:func:`replay`)."""
    ca = _ca()
    n = spec.ticks()
    if not 0 <= contact_ticks < n:
        raise ParamError(f"contact_ticks = {contact_ticks!r}: must be in [0, {n})")
    n_sub = spec.substeps()
    k = model_constants(spec.robot)
    free, floor = _interval_functions(k, n_sub, 1.0 / (spec.rate_hz * n_sub))
    i_max = np.array([spec.i_max_arm_a, spec.i_max_wheel_a])

    opti = ca.Opti()
    xv = opti.variable(6, n + 1)
    wv = opti.variable(2, n)  # currents as shares of their limits, in [-1, 1]
    uv = ca.diag(i_max) @ wv
    x0 = initial_state(spec.q3_0_rad)
    opti.subject_to(xv[:, 0] == x0)
    nf = n - contact_ticks
    if contact_ticks:
        xn, pq1, pdq1, arm = floor.map(contact_ticks)(xv[:, :contact_ticks], uv[:, :contact_ticks])
        if spec.arm_floor:
            opti.subject_to(ca.vec(arm) >= 0.0)
        opti.subject_to(xv[:, 1 : contact_ticks + 1] == xn)
        opti.subject_to(ca.vec(pq1) >= FLOOR_Q1_RAD + FLOOR_MARGIN_RAD * PLANT_DT_S)
        opti.subject_to(ca.vec(pdq1) >= 0.0)
    xn, q1s, arm = free.map(nf)(xv[:, contact_ticks:n], uv[:, contact_ticks:])
    if spec.arm_floor:
        opti.subject_to(ca.vec(arm) >= 0.0)
    opti.subject_to(xv[:, contact_ticks + 1 :] == xn)
    opti.subject_to(opti.bounded(-FLOOR_Q1_RAD + FLOOR_MARGIN_RAD, ca.vec(q1s),
                                 FLOOR_Q1_RAD - FLOOR_MARGIN_RAD))  # fmt: skip
    opti.subject_to(opti.bounded(-1.0, ca.vec(wv), 1.0))
    for i in (0, 2, 3, 4, 5):
        opti.subject_to(xv[i, n] == 0.0)
    opti.minimize(ca.sumsqr(wv) / n)

    xg = _guess(spec, contact_ticks, math.radians(-120.0), 0.6) if x_guess is None else x_guess
    opti.set_initial(xv, xg.T)
    opti.set_initial(wv, (np.zeros((n, 2)) if u_guess is None else u_guess / i_max).T)
    opti.solver(
        "ipopt",
        {"print_time": False},
        {
            "print_level": 0,
            "sb": "yes",
            "max_iter": spec.max_iter,
            "tol": 1e-8,
            "constr_viol_tol": 1e-10,
        },
    )
    try:
        sol = opti.solve()
        converged = True
        getv = sol.value
    except RuntimeError:  # not converged: IPOPT's last iterate
        converged = False
        getv = opti.debug.value
    stats = opti.stats()
    if stats.get("return_status") == "NonIpopt_Exception_Thrown":
        # casadi turns Ctrl-C / SIGTERM (the tools raise KeyboardInterrupt) into this
        # status: pass the stop on instead of trying the next guess
        raise KeyboardInterrupt
    xs = np.asarray(getv(xv), dtype=np.float64).T.reshape(n + 1, 6)
    w = np.asarray(getv(wv), dtype=np.float64).T.reshape(n, 2)
    u = np.clip(w, -1.0, 1.0) * i_max  # the solver's bounds hold to its tolerance: clip
    if converged:
        u = _refine(spec, free, floor, contact_ticks, u, i_max)
    x_rep, score, fell, arm_m = replay(spec, u)
    arm_ok = arm_m >= -1e-6 or not spec.arm_floor
    found = bool(converged and score < 1.0 and not fell and arm_ok)
    t = np.arange(n + 1) / spec.rate_hz
    return TrajoptResult(
        spec=spec,
        found=found,
        converged=converged,
        status=str(stats.get("return_status", "")),
        contact_ticks=contact_ticks,
        cost=float(np.mean(np.sum(w * w, axis=1))) if converged else math.nan,
        t_s=t,
        x=xs,
        u=u,
        x_replay=x_rep,
        score=score,
        fell=fell,
        arm_clearance_m=arm_m,
        iterations=int(stats.get("iter_count", 0)),
    )


def _refine(spec: TrajoptSpec, free, floor, contact_ticks: int, u: Array, i_max: Array,
            steps: int = 4) -> Array:  # fmt: skip
    """Gauss-Newton on the currents so that the open-loop replay itself ends upright.

    The upright is unstable (the error of an open-loop replay doubles every ~0.12 s), so
    the NLP's tolerance (1e-10) alone would leave the replay off target after seconds
    near it. A few minimum-norm corrections of u with the shooting map's Jacobian (the
    same casadi steps) put the replay's final q1, q3, dq on target to round-off.
    """
    ca = _ca()
    n = spec.ticks()
    nf = n - contact_ticks
    u_sym = ca.MX.sym("u", 2, n)
    xk = ca.MX(ca.DM(initial_state(spec.q3_0_rad)))
    xs = ca.MX.sym("x", 6)
    us = ca.MX.sym("u", 2)
    if contact_ticks:
        fc = ca.Function("fc", [xs, us], [floor(xs, us)[0]])
        xk = fc.mapaccum(contact_ticks)(xk, u_sym[:, :contact_ticks])[:, -1]
    ff = ca.Function("ff", [xs, us], [free(xs, us)[0]])
    xn = ff.mapaccum(nf)(xk, u_sym[:, contact_ticks:])[:, -1]
    res = ca.vertcat(xn[0], xn[2], xn[3], xn[4], xn[5])
    jac = ca.Function("replay_jacobian", [u_sym], [ca.jacobian(res, ca.vec(u_sym))])
    rows = [0, 2, 3, 4, 5]
    best = u
    best_err = np.inf
    for _ in range(steps):
        x_rep = replay(spec, u)[0]
        r = x_rep[-1, rows]
        err = float(np.max(np.abs(r)))
        if err < best_err:
            best, best_err = u, err
        if err < 1e-9:
            break
        jac_u = np.asarray(jac(u.T), dtype=np.float64)
        free_cols = np.abs(u.ravel()) < 0.999 * np.tile(i_max, n)  # ca.vec order
        jac_free = jac_u[:, free_cols]
        du = np.zeros(jac_u.shape[1])
        du[free_cols] = -jac_free.T @ np.linalg.lstsq(jac_free @ jac_free.T, r, rcond=None)[0]
        u = np.clip(u + du.reshape(n, 2), -i_max, i_max)
    return best


def default_contact_ticks(spec: TrajoptSpec) -> tuple[int, ...]:
    """Phase lengths tried by :func:`find_way_up`, in this order: on the floor for 0.5 s
    (time to bring the arm round first), none, 1 s."""
    n = spec.ticks()
    r = spec.rate_hz
    return tuple(c for c in (round(0.5 * r), 0, round(1.0 * r)) if c < n // 2)


def find_way_up(
    spec: TrajoptSpec, contact_ticks: Sequence[int] | None = None, stop_at_first: bool = True
) -> TrajoptResult:
    """:func:`solve` for each phase length (default :func:`default_contact_ticks`); the
    first found (or, with ``stop_at_first=False``, the cheapest found), else the attempt
    whose replay came closest. Every attempt is listed in ``attempts``. Deterministic."""
    best: TrajoptResult | None = None
    attempts: list[dict] = []
    for c in default_contact_ticks(spec) if contact_ticks is None else contact_ticks:
        r = solve(spec, int(c))
        attempts.append(
            {
                "contact_ticks": int(c),
                "status": r.status,
                "converged": r.converged,
                "found": r.found,
                "cost": r.cost,
                "replay_score": r.score,
                "iterations": r.iterations,
            }
        )
        if best is None or _better(r, best):
            best = r
        if best.found and stop_at_first:
            break
    if best is None:
        raise ParamError("contact_ticks: expected at least one phase length")
    return TrajoptResult(**{**_fields(best), "attempts": attempts})


def _better(a: TrajoptResult, b: TrajoptResult) -> bool:
    if a.found != b.found:
        return a.found
    if a.found:
        return a.cost < b.cost
    return a.score < b.score


def _fields(r: TrajoptResult) -> dict:
    return {name: getattr(r, name) for name in TrajoptResult.__slots__}


# ------------------------------------------------------------------ a static bound


def static_lift_off(
    robot: RobotParams, i_max_arm_a: float, i_max_wheel_a: float, n_q3: int = 721
) -> dict:
    """The best body acceleration off the floor at rest, over the arm angle (a proof).

    At rest on the floor (q1 = pi/2, dq = 0) and arm angle q3, ddq1 is affine in u:
    f1 + g11 u1 + g12 u2 (:func:`wheelarm_control.model.f_bar`, ``g_bar``). Its least
    value over the current box is f1 - |g11| i_max_arm - |g12| i_max_wheel; the body
    can leave the floor from rest only where that is negative.

    Returns
    -------
    dict
        ``min_ddq1_rad_s2`` (per q3), ``q3_deg`` grid, ``liftable_q3_deg`` (the range of
        arm angles from which the body can leave the floor from rest, or None).
    """
    q3 = np.linspace(-math.pi, math.pi, n_q3)
    q = np.stack([np.full_like(q3, FLOOR_Q1_RAD), np.zeros_like(q3), q3], axis=-1)
    f1 = f_bar(robot, q, np.zeros_like(q))[:, 0]
    g = g_bar(robot, q)[:, 0, :]
    best = f1 - np.abs(g[:, 0]) * i_max_arm_a - np.abs(g[:, 1]) * i_max_wheel_a
    ok = q3[best < 0.0]
    return {
        "q3_deg": np.degrees(q3),
        "min_ddq1_rad_s2": best,
        "liftable_q3_deg": (
            [float(np.degrees(ok.min())), float(np.degrees(ok.max()))] if ok.size else None
        ),
    }
