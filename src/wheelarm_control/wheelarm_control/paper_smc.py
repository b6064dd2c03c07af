"""The paper's level-1 law (11) on the surfaces (7), as a law of :mod:`wheelarm_control.laws`.

:class:`PaperSmc` is the law ``"smc"`` of the registry (:data:`wheelarm_control.laws.LAWS`);
:class:`wheelarm_control.robust.RobustSmc` builds on it. :func:`paper_surface` gives
theta_g and the sliding variables of time series (the simulations' records).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .model import ModelConstants, model_constants, whole_body
from .params import ControllerParams, RobotParams
from .smc import SmcGains, SmcLean, det_B_eq13, sliding_lean, smc_control, smc_gains, smc_lean

__all__ = ["PaperSmc", "paper_surface"]

Array = NDArray[np.float64]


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

    def step(self, x: tuple[float, ...]) -> SmcLean:
        return smc_lean(self.consts, self.gains, x, self.det_B_min)

    def surface(self, x: tuple[float, ...]) -> tuple[float, float, float, float]:
        c = self.ctrl
        sl = sliding_lean(self.consts, c.lambda1, c.lambda2, c.lambda3, x)
        return sl.theta_g, sl.dtheta_g, sl.s1, sl.s2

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
