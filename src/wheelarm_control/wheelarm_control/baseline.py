"""A velocity-blind two-level transformation controller, the baseline of Fig. 7.

What it stands for
------------------
The paper compares its SMC with the earlier transformation methods of its refs.
[9]-[10] (Fig. 7: 867 deg and 642 deg of wheel travel against 246 deg). Those are
*two-level* methods: the body (the whole-body angle theta_g) and the arms are
brought to their targets first, and the vehicle velocity is not controlled "until
theta_g and q3 become close to 0"; only then does a velocity/position loop take
over. The paper's text does not print the laws of [9]-[10] (nor its reference
list), so this module implements the class they belong to, not either one:

* **Level 1** (``Mode.SMC``): the paper's own sliding-mode law (11) on the surfaces
  without the wheel-velocity term,

  .. math:: s_1' = \\lambda_1 \\theta_g + \\lambda_2 \\dot\\theta_g, \\qquad
            s_2 = \\lambda_3 q_3 + \\dot q_3,

  ``u = -B'^-1 (A' + K tanh(c s'))`` with ``A'_1 = A_1 - f_bar_2`` and
  ``B'_1 = B_1 - g_bar_2`` (Eq. (10) with the dq2 term of s1 removed), so that
  ``ds'/dt = -K tanh(c s')``: theta_g and q3 go to 0 and dq2 is free.
* **Level 2** (``Mode.LQR``): once ``|theta_g|`` and ``|q3|`` are below the same
  switch thresholds as the SMC (there is no ``|dq2|`` condition: the velocity is
  not watched before the body is up), the same LQR (27)-(28),
  ``u = -Klq (x - xr)``, ``xr = [0, q2(ts), 0, 0, 0, 0]``, latched.

Why it is a fair comparison
---------------------------
Everything but the one thing the paper claims is kept equal: the same model, the
same gains ``lambda1, lambda2, lambda3, K, c``, the same reaching law, the same
switch thresholds on theta_g and q3, the same LQR gain and reference, the same
current limits, sampling and faults (it takes the same :class:`ControllerConfig`).
The only difference is that dq2 enters neither the surface nor the switch, which
is exactly the difference the paper names ("the velocity of the robot cannot be
controlled until the robot body is lifted up"). [10] also regulates the position
(its q2 returns to 0 around t = 15 s); this baseline, like the SMC + LQR here,
holds q2(ts) instead.

:class:`VelocityBlind` is this law as a level-1 law of the one mode machine
(:mod:`wheelarm_control.supervisor`, ``make_config(..., law="baseline")``), which
holds the modes, faults, switch and clipping for it as for the SMC.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import model
from .params import ControllerParams, RobotParams
from .smc import SmcLean

__all__ = ["BaselineTerms", "VelocityBlind", "baseline_control", "baseline_terms"]

Array = NDArray[np.float64]


class _Design(Protocol):
    """Anything with the robot and the design (a ControllerConfig, a law)."""

    robot: RobotParams
    ctrl: ControllerParams


class BaselineTerms(NamedTuple):
    """The terms of ds'/dt = A' + B' u of the velocity-blind surfaces, for a batch.

    Attributes
    ----------
    s : ndarray (..., 2), rad/s
        [s1', s2] = [lambda1 theta_g + lambda2 dtheta_g, lambda3 q3 + dq3].
    A : ndarray (..., 2), rad/s^2
    B : ndarray (..., 2, 2), rad/(s^2 A)
    det_B : ndarray (...,), rad^2/(s^4 A^2)
    theta_g : ndarray (...,), rad
    dtheta_g : ndarray (...,), rad/s
    """

    s: Array
    A: Array
    B: Array
    det_B: Array
    theta_g: Array
    dtheta_g: Array


def baseline_terms(cfg: _Design, x: ArrayLike) -> BaselineTerms:
    """s', A', B' of the velocity-blind surfaces (Eq. (7), (10) without dq2).

    Parameters
    ----------
    cfg : ControllerConfig or VelocityBlind
        The robot and the gains.
    x : array_like (..., 6)
        [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s.

    Returns
    -------
    BaselineTerms
        ``ds'/dt = A' + B' u`` holds along the dynamics (2) for every u.
    """
    xa = model.check_array("x", x, 6)
    robot, ctrl = cfg.robot, cfg.ctrl
    q, dq = xa[..., :3], xa[..., 3:]
    fb = model.f_bar(robot, q, dq)
    gb = model.g_bar(robot, q)
    q3, dq3 = q[..., 2], dq[..., 2]
    z = model.zeta(robot, q3)
    dz = model.dzeta_dq3(robot, q3)
    th = model.theta_g(robot, q)
    dth = model.dtheta_g(robot, q, dq)
    l1, l2, l3 = ctrl.lambda1, ctrl.lambda2, ctrl.lambda3
    s = np.stack([l1 * th + l2 * dth, l3 * q3 + dq3], axis=-1)
    A = np.stack(
        [l1 * dth + l2 * (fb[..., 0] + dz * dq3**2 + z * fb[..., 2]), l3 * dq3 + fb[..., 2]],
        axis=-1,
    )
    B = np.stack([l2 * (gb[..., 0, :] + z[..., None] * gb[..., 2, :]), gb[..., 2, :]], axis=-2)
    det = B[..., 0, 0] * B[..., 1, 1] - B[..., 0, 1] * B[..., 1, 0]
    return BaselineTerms(s, A, B, det, th, dth)


def baseline_control(
    cfg: _Design, x: ArrayLike, det_B_min: float = 0.0
) -> tuple[Array, BaselineTerms, NDArray[np.bool_]]:
    """Level 1: u = -B'^-1 (A' + K phi(s')), phi = sgn (c = 0) or tanh(c s').

    Parameters
    ----------
    cfg : ControllerConfig or VelocityBlind
    x : array_like (..., 6)
    det_B_min : float, rad^2/(s^4 A^2)
        Where |det B'| <= det_B_min no command is given (u = 0, valid False).

    Returns
    -------
    u : ndarray (..., 2), A
        Before saturation.
    terms : BaselineTerms
    valid : ndarray (...,), bool
    """
    terms = baseline_terms(cfg, x)
    ctrl = cfg.ctrl
    s = terms.s
    phi = np.sign(s) if ctrl.c == 0.0 else np.tanh(ctrl.c * s)
    rhs = terms.A + np.array([ctrl.k1, ctrl.k2]) * phi
    B, det = terms.B, terms.det_B
    valid = np.abs(det) > det_B_min
    safe = np.where(valid, det, 1.0)
    u = np.empty_like(rhs)
    u[..., 0] = -(B[..., 1, 1] * rhs[..., 0] - B[..., 0, 1] * rhs[..., 1]) / safe
    u[..., 1] = -(B[..., 0, 0] * rhs[..., 1] - B[..., 1, 0] * rhs[..., 0]) / safe
    return np.where(valid[..., None], u, 0.0), terms, valid


class VelocityBlind:
    """The velocity-blind law as a level-1 law (see the module doc).

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
        The same gains, thresholds and limits as the SMC's.
    det_B_min_rel : float
        |det B'| below this fraction of its upright value gives no command (a fault).
    """

    name = "baseline"
    switch_on_dq2 = False  # the velocity is not watched before the body is up
    two_level = True  # level 2 (the LQR) always follows
    stateful = False

    def __init__(self, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float) -> None:
        self.robot = robot
        self.ctrl = ctrl
        self.consts = model.model_constants(robot)
        self.det_B_min = det_B_min_rel * abs(float(baseline_terms(self, np.zeros(6)).det_B))

    def step(self, x: tuple[float, ...]) -> SmcLean:
        u, terms, valid = baseline_control(self, np.array(x), self.det_B_min)
        th, dth = float(terms.theta_g), float(terms.dtheta_g)
        s1, s2 = float(terms.s[0]), float(terms.s[1])
        det = float(terms.det_B)
        if not bool(valid):
            return SmcLean(0.0, 0.0, s1, s2, th, dth, det, f"det B' = {det:.3g}: B' near singular")
        return SmcLean(float(u[0]), float(u[1]), s1, s2, th, dth, det, "")

    def surface(self, x: tuple[float, ...]) -> tuple[float, float, float, float]:
        th, dth, s = self.surface_batch(np.array(x[:3]), np.array(x[3:]))
        return float(th), float(dth), float(s[0]), float(s[1])

    def step_batch(self, x: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        u, terms, valid = baseline_control(self, x, self.det_B_min)
        return u, terms.theta_g, valid

    def surface_batch(self, q: Array, dq: Array) -> tuple[Array, Array, Array]:
        th, dth = model.whole_body(self.consts, q[..., 0], q[..., 2], dq[..., 0], dq[..., 2])
        ctrl = self.ctrl
        s = np.stack(
            [ctrl.lambda1 * th + ctrl.lambda2 * dth, ctrl.lambda3 * q[..., 2] + dq[..., 2]], axis=-1
        )
        return th, dth, s
