"""Level-1 laws: what the mode machine commands in mode SMC, before the LQR switch.

The mode machine (:mod:`wheelarm_control.supervisor`) owns the modes, the faults, the
switch and the clipping; a law only says, for a state, the currents, the sliding
variables and whether it can command there. This module is the registry: it imports
the laws, and no law imports it. Four laws are built in:

* ``"smc"``: the paper's sliding-mode law (11) on the surfaces (7)
  (:class:`wheelarm_control.paper_smc.PaperSmc`);
* ``"robust"``: (11) with an extended state observer of the sliding dynamics and
  saturation-aware reaching (:class:`wheelarm_control.robust.RobustSmc`, beyond the
  paper; ``docs/ROBUST_DESIGN.md``);
* ``"super_twisting"``: the super-twisting algorithm on the surfaces (7), with
  anti-windup (:class:`wheelarm_control.super_twisting.SuperTwistingSmc`, beyond the
  paper; ``docs/results/SUPER_TWISTING.md``);
* ``"baseline"``: the velocity-blind two-level law of the comparison of Fig. 7
  (:class:`wheelarm_control.baseline.VelocityBlind`).

A law with ``stateful = True`` (the robust and the super-twisting one) also has
``step_z(x, z)`` and ``step_batch_z(x, z)``, which take and return its state z (an
observer, an integral); the mode machine carries z (``()`` / NaN rows = fresh, at
activation) and calls those instead.

Each comes in a scalar form (the 100 Hz tick: floats, no numpy) and a batched form
(simulation: ``x (N, 6)``); tests check them against each other.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .arm_first import ArmFirst, arm_first_enabled
from .baseline import VelocityBlind
from .errors import ParamError
from .paper_smc import PaperSmc
from .params import ControllerParams, RobotParams
from .robust import RobustSmc
from .smc import SmcLean
from .super_twisting import SuperTwistingSmc

__all__ = ["LAWS", "LawStep", "Level1Law", "make_law"]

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
        The law has a state the mode machine carries (``step_z``, ``step_batch_z``;
        ``state_size`` floats a row in the batched form).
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


#: The laws :func:`make_law` builds, by name (each ``(robot, ctrl, det_B_min_rel)``).
LAWS: dict[str, Callable[[RobotParams, ControllerParams, float], Level1Law]] = {
    "smc": PaperSmc,
    "baseline": VelocityBlind,
    "robust": RobustSmc,
    "super_twisting": SuperTwistingSmc,
}


def make_law(
    name: str, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float
) -> Level1Law:
    """The level-1 law called ``name`` for this robot and design.

    With an ``arm_first_q3_*`` window narrower than [-180, 180] deg, the law is wrapped
    in :class:`~wheelarm_control.arm_first.ArmFirst`.

    Raises
    ------
    ParamError
        For an unknown name, listing the known ones, or a window on a law that cannot
        swing its arm first.
    """
    try:
        factory = LAWS[name]
    except KeyError:
        raise ParamError(f"law = {name!r}: must be one of {', '.join(LAWS)}") from None
    law = factory(robot, ctrl, det_B_min_rel)
    if arm_first_enabled(ctrl):  # a start outside the window swings its arm there first
        return ArmFirst(law, robot, ctrl)
    return law
