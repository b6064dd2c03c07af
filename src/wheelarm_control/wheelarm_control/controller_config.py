"""The controller's configuration: the design checked against the robot, gains precomputed.

:func:`make_config` runs once at configure time (Proposition 1, the LQR solve, the
level-1 law); the mode machine (:mod:`wheelarm_control.supervisor`) reads the
:class:`ControllerConfig` it returns on every step. Re-exported by the supervisor.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .laws import Level1Law, make_law
from .lqr_integral import lqr_integral_gain
from .model import ModelConstants
from .paper_smc import PaperSmc
from .params import ControllerParams, RobotParams
from .smc import SmcGains, check_proposition1

__all__ = ["DET_B_MIN_REL", "ControllerConfig", "make_config", "with_law"]

#: Default threshold of |det B| relative to det B at the upright state.
DET_B_MIN_REL = 1e-2


@dataclass(frozen=True, slots=True, eq=False)
class ControllerConfig:
    """Everything the tick needs, computed once from the parameters by :func:`make_config`.

    Attributes
    ----------
    robot : RobotParams
    ctrl : ControllerParams
    K_lq : ndarray (2, 6), read-only
        LQR gain of Eq. (27)-(28) [A/rad, A s/rad].
    consts : ModelConstants
        Model constants for the lean path.
    gains : SmcGains
        SMC design parameters for the lean path.
    det_B_min : float, rad^2/(s^4 A^2)
        In SMC, |det B| below this is a fault (B near singular).
    proposition1_margin : float, kg m^2
        2 lambda2 M22 - M11 - M13 (> 0).
    law : Level1Law
        What mode SMC commands (:mod:`wheelarm_control.laws`).
    i_max : ndarray (2,), A, read-only
        (arm, wheel) current limits.
    K_rows : 2 tuples of 6 floats
        The rows of K_lq as floats (the scalar tick's LQR, no numpy).
    K_z : (float, float), A/(rad s)
        Gain of the integral of q3 in the LQR phase (:mod:`wheelarm_control.lqr_integral`);
        (0, 0) = none.
    """

    robot: RobotParams
    ctrl: ControllerParams
    K_lq: NDArray[np.float64]
    consts: ModelConstants
    gains: SmcGains
    det_B_min: float
    proposition1_margin: float
    law: Level1Law
    i_max: NDArray[np.float64]
    K_rows: tuple[tuple[float, ...], tuple[float, ...]]
    K_z: tuple[float, float] = (0.0, 0.0)


def make_config(
    robot: RobotParams,
    ctrl: ControllerParams,
    det_B_min_rel: float = DET_B_MIN_REL,
    law: str | None = None,
) -> ControllerConfig:
    """Check the design against the robot and precompute the gains (not for the tick).

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
    det_B_min_rel : float
        Fault threshold of |det B| as a fraction of det B at the upright state, in (0, 1).
    law : str or None
        The level-1 law, a name of :data:`wheelarm_control.laws.LAWS`; None =
        ``ctrl.level1_law``.

    Returns
    -------
    ControllerConfig

    Raises
    ------
    ParamError
        If Proposition 1 fails for this robot (naming lambda2), or for an unknown law.
    """
    margin = check_proposition1(robot, ctrl)
    law = ctrl.level1_law if law is None else law
    K, K_z = lqr_integral_gain(
        robot, np.diag(ctrl.q_lq), np.diag(ctrl.r_lq), ctrl.lqr_q3_integral_weight
    )
    K.setflags(write=False)
    level1 = make_law(law, robot, ctrl, det_B_min_rel)
    smc_law = level1 if type(level1) is PaperSmc else PaperSmc(robot, ctrl, det_B_min_rel)
    i_max = np.array([ctrl.i_max_arm_a, ctrl.i_max_wheel_a])
    i_max.setflags(write=False)
    return ControllerConfig(
        robot=robot,
        ctrl=ctrl,
        K_lq=K,
        consts=smc_law.consts,
        gains=smc_law.gains,
        det_B_min=smc_law.det_B_min,
        proposition1_margin=margin,
        law=level1,
        i_max=i_max,
        K_rows=(tuple(float(v) for v in K[0]), tuple(float(v) for v in K[1])),
        K_z=(float(K_z[0]), float(K_z[1])),
    )


def with_law(
    cfg: ControllerConfig, law: str, det_B_min_rel: float = DET_B_MIN_REL
) -> ControllerConfig:
    """cfg with another level-1 law (the same gains, LQR, thresholds and limits).

    Raises
    ------
    ParamError
        For an unknown law.
    """
    if law == cfg.law.name:
        return cfg
    return dataclasses.replace(cfg, law=make_law(law, cfg.robot, cfg.ctrl, det_B_min_rel))
