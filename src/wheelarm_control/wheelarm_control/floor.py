"""The floor: where the body touches it, and when a run has fallen.

The robot file (config/robot.yaml) gives the wheel radius r and the arm length L but no
outline of the body, so the floor contact is taken from the start pose that every tool
uses: ``q1 = pi/2`` is the body lying on the floor (the four-wheeled mode with the arms
lifted, MODEL.md). The rear axle is at height r and the body's underside lies on the floor
there, so the body is a slab of half-thickness r about its axis; its lowest point is on
the floor when ``|q1| = pi/2`` and below it beyond, forward (q1 > 0) and backward
(q1 < 0) alike. The contact angles are therefore ``q1 = +-pi/2`` whatever r, l1 and L
are (:func:`floor_q1_rad` takes the robot to say that it was checked against it).

The front wheels have the rear wheels' radius r (one r in the robot file), so they touch
the floor when the arm is horizontal, ``|q1 + q3| = pi/2``. That contact is not
modelled (the arm may pass the floor): it is the four-wheeled mode, which the
transformation leaves and the upright robot never reaches without its body falling
first.

A run has **fallen** when the body, once lifted off the floor (``|q1| < pi/2 -
LIFT_OFF_RAD``), touches it again (``|q1| >= pi/2``). The plant
(:mod:`wheelarm_sim.plant`) stops the body there (an inelastic contact), so a fall
ends with ``|q1| = pi/2`` exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .params import RobotParams

__all__ = ["FLOOR_Q1_RAD", "LIFT_OFF_RAD", "fell_index", "floor_q1_rad"]

#: |q1| at which the body lies on the floor [rad] (the start pose, see the module doc).
FLOOR_Q1_RAD = math.pi / 2.0

#: The body has lifted off once |q1| is this far inside the floor angle [rad] (2 deg):
#: enough that a body which never lifts (a start that stalls on the floor) is not a fall.
LIFT_OFF_RAD = math.radians(2.0)


def floor_q1_rad(robot: RobotParams) -> float:
    """The body's floor contact angle |q1| [rad] of a robot: pi/2 (see the module doc).

    The robot's r, l1 and L do not move it: the body's underside is at the axle height
    minus r, tangent to the floor when the body is horizontal.
    """
    if not robot.r > 0.0:  # RobotParams checks it; the derivation needs it
        raise ValueError(f"r = {robot.r!r}: must be > 0")
    return FLOOR_Q1_RAD


def fell_index(q1_rad: ArrayLike, floor_rad: float = FLOOR_Q1_RAD) -> int | None:
    """The first sample at which a body that had lifted off is on the floor again.

    Parameters
    ----------
    q1_rad : array_like (T,), rad
        Body pitch (the true state); NaN samples count as neither lifted nor on the floor.
    floor_rad : float
        The floor contact angle |q1| [rad].

    Returns
    -------
    int or None
        The index, or None if the body never came back to the floor after lift-off.
    """
    q1 = np.abs(np.asarray(q1_rad, dtype=np.float64))
    lifted = np.flatnonzero(q1 < floor_rad - LIFT_OFF_RAD)
    if lifted.size == 0:
        return None
    # the plant stops the body at the floor angle exactly; 1e-9 rad absorbs a recorder's
    # rounding (degrees and back)
    down = np.flatnonzero(q1[lifted[0] :] >= floor_rad - 1e-9)
    return int(lifted[0] + down[0]) if down.size else None
