"""Level-1 laws: what the mode machine commands in mode SMC, before the LQR switch.

The mode machine (:mod:`wheelarm_control.supervisor`) owns the modes, the faults, the
switch and the clipping; a law only says, for a state, the currents, the sliding
variables and whether it can command there. Two laws are built in:

* ``"smc"``: the paper's sliding-mode law (11) on the surfaces (7)
  (:class:`PaperSmc`);
* ``"robust"``: (11) with an extended state observer of the sliding dynamics and
  saturation-aware reaching (:class:`wheelarm_control.robust.RobustSmc`, beyond the
  paper; ``docs/ROBUST_DESIGN.md``);
* ``"baseline"``: the velocity-blind two-level law of the comparison of Fig. 7
  (:class:`wheelarm_control.baseline.VelocityBlind`).

A law with ``stateful = True`` (the robust one) also has ``step_z(x, z)`` and
``step_batch_z(x, z)``, which take and return its state z (an observer); the mode
machine carries z (``()`` / NaN rows = fresh, at activation) and calls those instead.

Each comes in a scalar form (the 100 Hz tick: floats, no numpy) and a batched form
(simulation: ``x (N, 6)``); tests check them against each other.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .errors import ParamError
from .model import ModelConstants, model_constants, whole_body
from .params import ControllerParams, RobotParams
from .smc import SmcGains, SmcLean, det_B_eq13, smc_control, smc_gains, smc_lean

__all__ = ["LAWS", "LawStep", "Level1Law", "PaperSmc", "make_law", "paper_surface"]

Array = NDArray[np.float64]

#: One scalar law evaluation: u1, u2 [A], s1, s2 [rad/s], theta_g [rad],
#: dtheta_g [rad/s], det_B, and a reason (non-empty: no command, the state faults).
LawStep = SmcLean


class Level1Law(Protocol):
    """What the mode machine needs of a level-1 law.

    Attributes
    ----------
    name : str
    switch_on_dq2 : bool
        The switch to LQR also waits for ``|dq2|`` below its threshold.
    two_level : bool
        The law is one level of a two-level method: the switch to LQR happens
        whatever ``switch_enabled`` says.
    stateful : bool
        The law has a state the mode machine carries (``step_z``, ``step_batch_z``).
    """

    name: str
    switch_on_dq2: bool
    two_level: bool
    stateful: bool

    def step(self, x: tuple[float, ...]) -> LawStep:
        """Command for one finite state (floats)."""
        ...

    def surface(self, x: tuple[float, ...]) -> tuple[float, float, float, float]:
        """theta_g, dtheta_g, s1, s2 of one finite state."""
        ...

    def step_batch(self, x: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        """u (N, 2) [A] (0 where not valid), theta_g (N,), valid (N,) for finite x (N, 6)."""
        ...

    def surface_batch(self, q: Array, dq: Array) -> tuple[Array, Array, Array]:
        """theta_g (...,), dtheta_g (...,), s (..., 2) of time series q, dq (..., 3)."""
        ...


class PaperSmc:
    """The paper's law (11) on the surfaces (7): ``u = -B^-1 (A + K phi(s))``.

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
    det_B_min_rel : float
        |det B| below this fraction of det B at the upright state gives no command.
    """

    name = "smc"
    switch_on_dq2 = True
    two_level = False
    stateful = False

    def __init__(self, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float) -> None:
        self.robot = robot
        self.ctrl = ctrl
        self.consts: ModelConstants = model_constants(robot)
        self.gains: SmcGains = smc_gains(ctrl)
        self.det_B_min = det_B_min_rel * abs(float(det_B_eq13(robot, ctrl.lambda2, np.zeros(3))))

    def step(self, x: tuple[float, ...]) -> LawStep:
        return smc_lean(self.consts, self.gains, x, self.det_B_min)

    def surface(self, x: tuple[float, ...]) -> tuple[float, float, float, float]:
        k = self.consts
        c = self.ctrl
        b1, b2 = k.beta1, k.beta2
        cq3 = math.cos(x[2])
        sq3 = math.sin(x[2])
        z = (4.0 * b2 * b2 + 2.0 * b1 * b2 * cq3) / (b1 * b1 + 4.0 * b2 * b2 + 4.0 * b1 * b2 * cq3)
        th = x[0] + math.atan2(2.0 * b2 * sq3, b1 + 2.0 * b2 * cq3)
        dth = x[3] + z * x[5]
        return th, dth, c.lambda1 * th + c.lambda2 * dth + x[4], c.lambda3 * x[2] + x[5]

    def step_batch(self, x: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        cmd = smc_control(self.robot, self.ctrl, x, self.det_B_min)
        th = whole_body(self.consts, x[:, 0], x[:, 2], x[:, 3], x[:, 5])[0]
        return cmd.u, th, cmd.valid

    def surface_batch(self, q: Array, dq: Array) -> tuple[Array, Array, Array]:
        return paper_surface(self.consts, self.ctrl, q, dq)


def paper_surface(
    k: ModelConstants, ctrl: ControllerParams, q: Array, dq: Array
) -> tuple[Array, Array, Array]:
    """theta_g, dtheta_g and s = [s1, s2] of Eq. (3)-(7) for time series, unchecked.

    Parameters
    ----------
    k : ModelConstants
    ctrl : ControllerParams
    q : ndarray (..., 3), rad
    dq : ndarray (..., 3), rad/s

    Returns
    -------
    theta_g : ndarray (...,), rad
    dtheta_g : ndarray (...,), rad/s
    s : ndarray (..., 2), rad/s
    """
    th, dth = whole_body(k, q[..., 0], q[..., 2], dq[..., 0], dq[..., 2])
    s = np.empty((*th.shape, 2))
    s[..., 0] = ctrl.lambda1 * th + ctrl.lambda2 * dth + dq[..., 1]
    s[..., 1] = ctrl.lambda3 * q[..., 2] + dq[..., 2]
    return th, dth, s


def _velocity_blind(robot: RobotParams, ctrl: ControllerParams, rel: float) -> Level1Law:
    from .baseline import VelocityBlind  # the baseline module builds on this one

    return VelocityBlind(robot, ctrl, rel)


def _robust(robot: RobotParams, ctrl: ControllerParams, rel: float) -> Level1Law:
    from .robust import RobustSmc  # the robust module builds on this one

    return RobustSmc(robot, ctrl, rel)


#: The laws :func:`make_law` builds, by name.
LAWS = {"smc": PaperSmc, "baseline": _velocity_blind, "robust": _robust}


def make_law(
    name: str, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float
) -> Level1Law:
    """The level-1 law called ``name`` for this robot and design.

    Raises
    ------
    ParamError
        For an unknown name, listing the known ones.
    """
    try:
        factory = LAWS[name]
    except KeyError:
        raise ParamError(f"law = {name!r}: must be one of {', '.join(LAWS)}") from None
    return factory(robot, ctrl, det_B_min_rel)
