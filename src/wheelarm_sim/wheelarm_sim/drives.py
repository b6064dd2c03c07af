"""Unmatched disturbances and drives as they are: what the model leaves out.

:class:`DriveEffects` names four departures of the real robot from the model (1)-(2),
none of which the sliding dynamics' input matrix can cancel directly:

* ``body_torque_nm``: a constant external pitch torque on the body (a slope, a load
  offset), on the q1 row from t = 0 to the end;
* ``current_lag_s``: the current loop as a first-order lag of time constant tau_c: over a
  control period T the applied current is the lag's mean for the held command u,
  u + (i - u) (tau_c / T) (1 - exp(-T/tau_c)), and the lag's state i moves to
  u + (i - u) exp(-T/tau_c) (the exact impulse of the lagged current, held over the tick);
* ``delay_ticks``: the computation delay: the drives get the command of ``delay_ticks``
  control periods ago (zero current before the first);
* ``friction_*``: joint friction at the arm joint (dq3) and the wheel joint (dq2 - dq1):
  viscous b w plus Coulomb c sgn(w) [N m], sampled at the tick and held (like the
  command), acting as a torque of the joint's motor would (an equivalent current
  -(b w + c sgn w) / (2 n Kt) added after the drive limits).

:class:`DisturbedPlant` is a :class:`~wheelarm_sim.plant.PlantOptions` with them: the
closed loop (:func:`wheelarm_sim.closed_loop.run`) calls its :meth:`forces` once per
tick, and as an observer it sees the true state at each step (for the friction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.errors import ParamError
from wheelarm_control.model import ModelConstants
from wheelarm_control.model_lean import generalised_forces
from wheelarm_control.params import RobotParams

from .plant import Forces, PlantOptions

__all__ = ["DisturbedPlant", "DriveEffects"]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class DriveEffects:
    """Unmatched disturbances and drive effects of the plant (all 0 = the model).

    Attributes
    ----------
    body_torque_nm : float
        Constant pitch torque on the body [N m].
    current_lag_s : float
        Time constant of the current loop [s], >= 0.
    delay_ticks : int
        Control periods between the command and the drives, >= 0.
    friction_arm_viscous_nm_s : float
        Arm joint viscous friction [N m s/rad] (both arms together), >= 0.
    friction_arm_coulomb_nm : float
        Arm joint Coulomb friction [N m], >= 0.
    friction_wheel_viscous_nm_s, friction_wheel_coulomb_nm : float
        The same at the wheel joints (both wheels together).
    """

    body_torque_nm: float = 0.0
    current_lag_s: float = 0.0
    delay_ticks: int = 0
    friction_arm_viscous_nm_s: float = 0.0
    friction_arm_coulomb_nm: float = 0.0
    friction_wheel_viscous_nm_s: float = 0.0
    friction_wheel_coulomb_nm: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.body_torque_nm):
            raise ParamError(f"body_torque_nm = {self.body_torque_nm!r}: must be finite")
        if not (isinstance(self.delay_ticks, int) and 0 <= self.delay_ticks <= 100):
            raise ParamError(f"delay_ticks = {self.delay_ticks!r}: must be an int in [0, 100]")
        for name in (
            "current_lag_s",
            "friction_arm_viscous_nm_s",
            "friction_arm_coulomb_nm",
            "friction_wheel_viscous_nm_s",
            "friction_wheel_coulomb_nm",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParamError(f"{name} = {v!r}: must be finite and >= 0")

    @property
    def any(self) -> bool:
        """Some effect is on."""
        return self != DriveEffects()

    @property
    def has_friction(self) -> bool:
        return (
            self.friction_arm_viscous_nm_s > 0.0
            or self.friction_arm_coulomb_nm > 0.0
            or self.friction_wheel_viscous_nm_s > 0.0
            or self.friction_wheel_coulomb_nm > 0.0
        )


class DisturbedPlant:
    """A :class:`PlantOptions` with :class:`DriveEffects`, for one closed-loop run (stateful).

    Parameters
    ----------
    base : PlantOptions
        Mismatch and drive limits (its push is ignored: ``body_torque_nm`` replaces it).
    effects : DriveEffects
    period_s : float
        The control period T [s].
    n_runs : int
    """

    def __init__(self, base: PlantOptions, effects: DriveEffects, period_s: float, n_runs: int):
        self.base = base
        self.effects = effects
        self.T = period_s
        self._queue: list[Array] = [np.zeros((n_runs, 2)) for _ in range(effects.delay_ticks)]
        self._i = np.zeros((n_runs, 2))
        self._x: Array | None = None

    # the PlantOptions interface that run() uses
    def constants(self, default: RobotParams, n_runs: int | None = None) -> ModelConstants:
        self._k = self.base.constants(default, n_runs)
        return self._k

    def push_at(self, t_s: float) -> float:
        return self.effects.body_torque_nm

    def on_step(self, i, t_s, rows, u, saturated, state, tick) -> None:
        """Observer: keep the true state of the tick (the friction is sampled there)."""
        if tick and self.effects.has_friction:
            self._x = np.stack(rows, axis=-1)

    def forces(self, k: ModelConstants, u: Array, tau_body_nm: Any) -> Forces:
        e = self.effects
        if e.delay_ticks:
            self._queue.append(u.copy())
            u = self._queue.pop(0)
        u1, u2 = self.base.currents(u)
        if e.current_lag_s > 0.0:
            cmd = np.stack([u1, u2], axis=-1)
            r = math.exp(-self.T / e.current_lag_s)
            mean = cmd + (self._i - cmd) * (e.current_lag_s / self.T) * (1.0 - r)
            self._i = cmd + (self._i - cmd) * r
            u1, u2 = mean[:, 0], mean[:, 1]
        if e.has_friction and self._x is not None:
            x = self._x
            w_arm = x[:, 5]
            w_wheel = x[:, 4] - x[:, 3]
            tau_a = e.friction_arm_viscous_nm_s * w_arm + e.friction_arm_coulomb_nm * np.sign(w_arm)
            tau_w = e.friction_wheel_viscous_nm_s * w_wheel + e.friction_wheel_coulomb_nm * np.sign(
                w_wheel
            )
            # the kernel's E1 = 2 n1 Kt1, E2 = 2 n2 Kt2: the joints' torque per A (both sides)
            u1 = u1 - tau_a / k.E1
            u2 = u2 - tau_w / k.E2
        return generalised_forces(k, u1, u2, tau_body_nm)
