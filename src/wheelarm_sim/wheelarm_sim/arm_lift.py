"""The arm-lift phase: from four wheels on the floor to the paper's start (1 -> 2 of Fig. 2).

Pure (floats; no ROS, no mujoco). The paper's controller starts at state 2 of Fig. 2,
``(q1, q3, dq2) = (pi/2, q3(0), 0)``: the body lying on the floor, the arms already
lifted to q3(0). How the robot gets there from the four-wheeled mode (1 of Fig. 2: the
arms along the body, q3 = 0, the front wheels on the floor) the paper describes ("the
transformation starts with lifting up the wheel-arms to raise the COG ... due to the
motor torque limits") and does not print: it is not part of the sliding-mode
controller, whose analysis starts at 2. So this phase is the run's set-up, done by the
simulator before the controller starts (docs/MUJOCO.md), with a simple law of a drive
firmware on the true joint angles, at the controller's rate:

* the arm follows a minimum-jerk ramp ``q3_ref(t)`` from where it rests to q3(0) in
  ``ramp_s``, then holds it: ``u1 = (G3(q) + J (w^2 e + 2 w de)) / E1`` (from
  M q'' + C + G = E u) with the arms' gravity torque G3 of Eq. (1) as feed-forward
  (without it a PD that keeps the current small would sag by ~10 deg under the arms'
  17 N m), e = q3_ref - q3, J the arms' inertia about the axle;
* the wheel is held where it was: ``u2 = M22 (v^2 (q2(0) - q2) - 2 v dq2) / E2``;
* both clipped to the drive limits.

The gains put the arm loop at 12 rad/s and the wheel loop at 5 rad/s, critically
damped, on the reference robot's inertias about the axle with the body on the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wheelarm_control.errors import ParamError
from wheelarm_control.params import RobotParams

__all__ = ["ArmLift", "min_jerk"]


def min_jerk(tau: float) -> float:
    """The minimum-jerk blend 10 t^3 - 15 t^4 + 6 t^5 of tau in [0, 1] (clamped)."""
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def _min_jerk_rate(tau: float) -> float:
    """d min_jerk / d tau."""
    if not 0.0 < tau < 1.0:
        return 0.0
    return 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)


@dataclass(frozen=True, slots=True)
class ArmLift:
    """The lift law: arms from q3_start to q3_target, the wheel held.

    Attributes
    ----------
    robot : RobotParams
        The robot whose gravity the feed-forward cancels and whose drives act.
    q3_start_rad, q3_target_rad : float, rad
        Where the arms rest (four-wheeled mode: 0) and q3(0) of the controller.
    q2_hold_rad : float, rad
        The wheel angle held.
    ramp_s : float, s
        Duration of the ramp (> 0).
    hold_s : float, s
        Time at q3_target after the ramp before the phase ends (>= 0): the arms settle.
    i_max_arm_a, i_max_wheel_a : float, A
        The drive limits (inf = none).
    """

    robot: RobotParams
    q3_start_rad: float
    q3_target_rad: float
    q2_hold_rad: float = 0.0
    ramp_s: float = 2.0
    hold_s: float = 0.5
    i_max_arm_a: float = math.inf
    i_max_wheel_a: float = math.inf
    arm_omega_rad_s: float = 12.0
    wheel_omega_rad_s: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ramp_s) and self.ramp_s > 0.0):
            raise ParamError(f"simulator.arm_lift_s = {self.ramp_s!r}: must be finite and > 0")
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0.0):
            raise ParamError(
                f"simulator.arm_lift_hold_s = {self.hold_s!r}: must be finite and >= 0"
            )

    @property
    def duration_s(self) -> float:
        """The phase's length [s]: ramp and hold."""
        return self.ramp_s + self.hold_s

    def reference(self, t_s: float) -> tuple[float, float]:
        """q3_ref [rad] and its rate [rad/s] at t_s since the phase began."""
        d = self.q3_target_rad - self.q3_start_rad
        tau = t_s / self.ramp_s
        return self.q3_start_rad + d * min_jerk(tau), d * _min_jerk_rate(tau) / self.ramp_s

    def currents(self, t_s: float, x: tuple[float, ...]) -> tuple[float, float]:
        """The arm and wheel currents [A] at t_s [s] in the true state x (6 values)."""
        p = self.robot
        q1, q2, q3, _dq1, dq2, dq3 = x
        ref, dref = self.reference(t_s)
        # the arms' gravity torque on q3 (G3 of Eq. (1); q1 + q3 is the arm's angle from
        # the vertical), the inertia of both arms with their front wheels about the axle
        g3 = -p.g * (p.m3 * p.l2 + p.m4 * p.L) * 2.0 * math.sin(q1 + q3)
        inertia_arm = 2.0 * (p.J3 + p.m3 * p.l2**2 + p.m4 * p.L**2 + p.J4)
        e1 = 2.0 * p.n1 * p.Kt1
        w = self.arm_omega_rad_s
        u1 = (g3 + inertia_arm * (w * w * (ref - q3) + 2.0 * w * (dref - dq3))) / e1
        # the wheel: the whole robot's translation on the wheel (M22 of Eq. (1))
        m_all = p.m1 + 2.0 * (p.m2 + p.m3 + p.m4)
        inertia_wheel = m_all * p.r**2 + 2.0 * (p.J2 + p.J4)
        e2 = 2.0 * p.n2 * p.Kt2
        v = self.wheel_omega_rad_s
        u2 = inertia_wheel * (v * v * (self.q2_hold_rad - q2) - 2.0 * v * dq2) / e2
        return _clip(u1, self.i_max_arm_a), _clip(u2, self.i_max_wheel_a)


def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)
