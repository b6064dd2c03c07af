"""Arm first: from a start outside the design's window, the arm swings there before the lift.

Beyond the paper. A level-1 law is tuned for starts q3(0) in a window (the robust
design: -130..-110 deg, the study's range); from other starts it may need more current
than the drives have (docs/results/ALTERNATIVES.md: 935 of the 1801 starts under
4 A / 12 A). The trajectory optimisation under the limits (docs/TRAJOPT.md) finds a
way up from such starts that first moves the arm while the body lies on the floor, then
lifts. :class:`ArmFirst` wraps a law so: at activation, if q3 is outside
[``arm_first_q3_min_deg``, ``arm_first_q3_max_deg``], the arm first goes to the nearest
bound with the body on the floor, the wheels held; then the wrapped law takes over,
fresh, as from a start at that bound.

The swing command (the body on the floor, q1 = pi/2)::

    u1 = clip(u_hold(q1, q3) + kp (q3_t - q3) - kd dq3, -i_max_arm_a, arm_first_i_max_a)
    u2 = -kw dq2

u_hold = -2 beta2 g sin(q1 + q3) / (2 n1 Kt1) holds the arm against gravity (row 3 of
(1) at rest). kp, kd place the arm's poles at ``ARM_POLE_RAD_S`` (critically damped,
on the model's M33). A positive u1 turns the body off the floor, a negative one into
it (E, Eq. (1)): only the positive side is capped, below the least arm current that
lifts the body from rest with u2 = 0 (1.91 A on the reference robot), so the swing
does not lift the body. That current is also about what holds the arm level
(2 beta2 g / (2 n1 Kt1) = 1.91 A there): from starts behind about -166 deg the arm
cannot be raised on the arm current alone, and it sinks below the floor, which the
numpy plant does not model (docs/results/ARM_FIRST.md counts those starts apart).

The hand-over comes when q3 is within
``ARRIVE_TOL_RAD`` of the bound and |dq3| below ``ARRIVE_RATE_RAD_S``, or at once if
the body has left the floor (|q1| below pi/2 - ``LIFTED_RAD``): lifting is the
wrapped law's job.

The law's state z is (phase, q3_t, *z of the wrapped law): phase 0 = swinging,
1 = the wrapped law commands; ``()`` / a NaN row = fresh (at activation). With the
default window [-180, 180] deg no start swings, and the wrapped law commands bit for
bit as without the wrapper (:func:`wheelarm_control.laws.make_law` does not wrap it).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .errors import ParamError
from .model import model_constants
from .paper_smc import PaperSmc
from .params import ControllerParams, RobotParams
from .robust import ESO_STATE_SIZE
from .smc import SmcLean, sliding_lean

__all__ = [
    "ARM_FIRST_STATE_SIZE",
    "ARM_POLE_RAD_S",
    "ARRIVE_RATE_RAD_S",
    "ARRIVE_TOL_RAD",
    "LIFTED_RAD",
    "WHEEL_DAMPING_S",
    "ArmFirst",
    "arm_first_enabled",
]

Array = NDArray[np.float64]

#: Floats of the wrapper's state: phase, q3 target, then the wrapped law's state.
ARM_FIRST_STATE_SIZE = 2 + ESO_STATE_SIZE

#: The swing's double pole [rad/s]: about 1 s from 120 deg away to the bound.
ARM_POLE_RAD_S = 4.0
#: The hand-over: |q3 - bound| below this [rad] ...
ARRIVE_TOL_RAD = math.radians(1.0)
#: ... and |dq3| below this [rad/s].
ARRIVE_RATE_RAD_S = math.radians(5.0)
#: The body has left the floor when |q1| is this far below pi/2 [rad].
LIFTED_RAD = math.radians(3.0)
#: Time constant of the wheel damping while the arm swings [s].
WHEEL_DAMPING_S = 0.3

_HALF_PI = 0.5 * math.pi


def arm_first_enabled(ctrl: ControllerParams) -> bool:
    """The window is narrower than [-180, 180] deg: some starts swing the arm first."""
    return ctrl.arm_first_q3_min_rad > -math.pi or ctrl.arm_first_q3_max_rad < math.pi


class ArmFirst:
    """A law of (11)'s family with the arm swung into its window first (module doc).

    Parameters
    ----------
    inner : PaperSmc
        The wrapped law (``smc``, ``robust`` or ``super_twisting``).
    robot : RobotParams
        The controller's model (the hold current and the swing's gains).
    ctrl : ControllerParams
        ``arm_first_q3_min_rad``, ``arm_first_q3_max_rad``, ``arm_first_i_max_a``.
    """

    stateful = True
    state_size = ARM_FIRST_STATE_SIZE

    def __init__(self, inner: object, robot: RobotParams, ctrl: ControllerParams) -> None:
        if not isinstance(inner, PaperSmc):
            name = getattr(inner, "name", type(inner).__name__)
            raise ParamError(
                f"arm_first_q3_min_deg/max_deg: the law {name!r} cannot swing its arm first "
                "(smc, robust and super_twisting can)"
            )
        self.inner = inner
        self.name = inner.name
        self.switch_on_dq2 = inner.switch_on_dq2
        self.two_level = inner.two_level
        k = model_constants(robot)
        self.consts = k
        self.lo = ctrl.arm_first_q3_min_rad
        self.hi = ctrl.arm_first_q3_max_rad
        self.i_up = min(ctrl.arm_first_i_max_a, ctrl.i_max_arm_a)  # u1 > 0 lifts the body
        self.i_down = ctrl.i_max_arm_a  # u1 < 0 presses it into the floor
        self.hold = k.g2 / k.E1  # [A] per sin(q1 + q3)
        self.kp = k.M13 * ARM_POLE_RAD_S**2 / k.E1  # [A/rad]
        self.kd = 2.0 * k.M13 * ARM_POLE_RAD_S / k.E1  # [A s/rad]
        self.kw = k.M22 / (WHEEL_DAMPING_S * k.E2)  # [A s/rad]
        self._gains = (ctrl.lambda1, ctrl.lambda2, ctrl.lambda3)

    def surface(self, x: tuple[float, ...]) -> tuple[float, float, float, float]:
        return self.inner.surface(x)

    def surface_batch(self, q: Array, dq: Array) -> tuple[Array, Array, Array]:
        return self.inner.surface_batch(q, dq)

    def _swing(self, x: tuple[float, ...], target: float) -> tuple[float, float]:
        q1, _, q3, _, w2, w3 = x
        u1 = -self.hold * math.sin(q1 + q3) + self.kp * (target - q3) - self.kd * w3
        return min(self.i_up, max(-self.i_down, u1)), -self.kw * w2

    # ---------------------------------------------------------------- scalar (the tick)

    def step(self, x: tuple[float, ...]) -> SmcLean:
        """The command with a fresh state (as at mode entry)."""
        return self.step_z(x, ())[0]

    def step_z(self, x: tuple[float, ...], z: tuple[float, ...]) -> tuple[SmcLean, tuple]:
        """The command for one state and the state for the next tick.

        Parameters
        ----------
        x : tuple of 6 floats
        z : tuple
            ``()`` (fresh) or the previous tick's (phase, q3_t, *inner z).
        """
        if z:
            phase, target, inner_z = z[0], z[1], tuple(z[2:])
        else:
            q3 = x[2]
            target = min(self.hi, max(self.lo, q3))
            phase = 0.0 if target != q3 else 1.0
            inner_z = ()
        if phase == 0.0 and (
            abs(x[0]) < _HALF_PI - LIFTED_RAD
            or (abs(x[2] - target) < ARRIVE_TOL_RAD and abs(x[5]) < ARRIVE_RATE_RAD_S)
        ):
            phase = 1.0
        if phase == 0.0:
            l1, l2, l3 = self._gains
            sl = sliding_lean(self.consts, l1, l2, l3, x)
            u1, u2 = self._swing(x, target)
            res = SmcLean(u1, u2, sl.s1, sl.s2, sl.theta_g, sl.dtheta_g, sl.det, "")
            return res, (phase, target)
        if self.inner.stateful:
            res, inner_z = self.inner.step_z(x, inner_z)
        else:
            res = self.inner.step(x)
        return res, (phase, target, *inner_z)

    # ---------------------------------------------------------------- batched (simulation)

    def step_batch(self, x: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        """As :meth:`step_batch_z` with fresh states."""
        z = np.full((x.shape[0], ARM_FIRST_STATE_SIZE), math.nan)
        u, th, valid, _ = self.step_batch_z(x, z)
        return u, th, valid

    def step_batch_z(self, x: Array, z: Array) -> tuple[Array, Array, NDArray[np.bool_], Array]:
        """:meth:`step_z` for N states: u (N, 2), theta_g (N,), valid (N,), next z (N, 6).

        A row of z whose phase is NaN is fresh (``()`` of the scalar form).
        """
        q1, q3, w2, w3 = x[:, 0], x[:, 2], x[:, 4], x[:, 5]
        fresh = np.isnan(z[:, 0])
        clipped = np.minimum(self.hi, np.maximum(self.lo, q3))
        target = np.where(fresh, clipped, z[:, 1])
        phase = np.where(fresh, np.where(clipped != q3, 0.0, 1.0), z[:, 0])
        ends = (np.abs(q1) < _HALF_PI - LIFTED_RAD) | (
            (np.abs(q3 - target) < ARRIVE_TOL_RAD) & (np.abs(w3) < ARRIVE_RATE_RAD_S)
        )
        phase = np.where((phase == 0.0) & ends, 1.0, phase)
        swing = phase == 0.0
        inner_z = z[:, 2:]
        if self.inner.stateful:
            u, th, valid, inner_new = self.inner.step_batch_z(x, inner_z)
        else:
            u, th, valid = self.inner.step_batch(x)
            inner_new = inner_z
        u1 = -self.hold * np.sin(q1 + q3) + self.kp * (target - q3) - self.kd * w3
        u_swing = np.stack([np.clip(u1, -self.i_down, self.i_up), -self.kw * w2], axis=-1)
        u = np.where(swing[:, None], u_swing, u)
        valid = valid | swing
        z_new = np.empty_like(z)
        z_new[:, 0] = phase
        z_new[:, 1] = target
        z_new[:, 2:] = np.where(swing[:, None], math.nan, inner_new)
        return u, th, valid, z_new
