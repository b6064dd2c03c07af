"""The super-twisting level-1 law on the paper's surfaces (7) (issue 24, an alternative).

Beyond the paper. On the plant the sliding dynamics (10) of the nominal model are off by
a lumped term d (``robust.py``), ds/dt = A + B u + d. The super-twisting algorithm
(Levant 1993) replaces the reaching term K phi(s) of (11) by a continuous term with an
integral part, per channel i = 1, 2 (T the control period)::

    p_i = k1_i |s_i|^(1/2) sgn(s_i)
    u   = -B^-1 (A + alpha p - v)                 (v: the law's state z, 0 at activation)
    v_i <- clip(v_i - T k2_i sgn(s_i), +-v_max)   (unless the current clips, see below)

so that, where the command is not clipped, s_i' = -alpha k1_i |s_i|^(1/2) sgn(s_i) + v_i + d_i
and (v_i + d_i)' = -k2_i sgn(s_i) + d_i': with |d_i'| <= L_i, k2_i > L_i and k1_i large
enough (docs/results/SUPER_TWISTING.md), s and s' reach 0 in finite time whatever d_i, and
v tends to -d: the integral of sgn(s) is the estimate of the lumped error that the
extended state observer of the robust law obtains by a model.

Saturation: alpha in [0, 1] scales the continuous term so that the command stays within
``reaching_i_frac`` of each current limit (the robust law's saturation-aware reaching,
:func:`wheelarm_control.robust.reaching_scale`; alpha = 1 with the option off), and v is
held (conditional integration, an anti-windup) in each channel whose step would push a
current that the mode machine clips further beyond its limit: there the plant does not
get the command and the integral would wind up against the limit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .model import whole_body
from .params import ControllerParams, RobotParams
from .robust import StatefulReachingSmc, reaching_scale, reaching_scale_batch
from .smc import SmcLean, _terms, sliding_lean

__all__ = [
    "STA_L_ASSUMED",
    "STA_STATE_SIZE",
    "SuperTwistingSmc",
    "levant_k1_min",
    "levant_rule",
    "sta_margin_lines",
]

Array = NDArray[np.float64]

#: Floats of the scalar state z: v1, v2 [rad/s^2]. The batched state has the mode
#: machine's width (:data:`wheelarm_control.robust.ESO_STATE_SIZE`); columns 2, 3 are unused.
STA_STATE_SIZE = 2


#: The rate bound L of the lumped error assumed for the gains, channels s1, s2 [rad/s^3]:
#: 95 % of the SMC ticks of 40 runs at +-10 % (seed 11) with the robust design
#: (docs/ROBUST_DESIGN.md, A1). An a-posteriori figure of another closed loop, not a bound.
STA_L_ASSUMED = (6.5, 5.5)


def levant_rule(L: float) -> tuple[float, float]:
    """Levant's (2003) practical choice k1 = 1.5 sqrt(L), k2 = 1.1 L for a rate bound L.

    L : float, rad/s^3 -- the bound of |d'| (the Lipschitz constant of the perturbation).
    """
    return 1.5 * math.sqrt(L), 1.1 * L


def levant_k1_min(k2: float, L: float, mu: float = 1.0) -> float:
    """The k1 above which Levant's (1998) sufficient condition holds, inf if none does.

    The condition for s' = -k1 |s|^(1/2) sgn s + v + d, v' = -k2 sgn s, |d'| <= L is
    k2 > L and k1^2 >= 4 L (k2 + L) / (k2 - L). A plant drive scaled by mu (the
    eigenvalue of B' B^-1 of docs/ROBUST_DESIGN.md) scales both gains: the condition
    is then on mu k1, mu k2, and the returned k1 is divided by mu.
    """
    k2e = mu * k2
    if not k2e > L:
        return math.inf
    return math.sqrt(4.0 * L * (k2e + L) / (k2e - L)) / mu


def sta_margin_lines(
    ctrl: ControllerParams, L: tuple[float, float] = STA_L_ASSUMED
) -> list[tuple[bool, str]]:
    """The gain conditions of the super-twisting law for the node's configure log.

    Per channel: k2 > L (necessary; False = a warning) and Levant's (1998) sufficient
    k1 (informative: the practical gains are below it, docs/results/SUPER_TWISTING.md).
    """
    out = []
    for i in range(2):
        k1, k2, li = ctrl.sta_k1[i], ctrl.sta_k2[i], L[i]
        k1_min = levant_k1_min(k2, li)
        out.append(
            (
                k2 > li,
                f"super-twisting s{i + 1}: k2 = {k2:g} {'>' if k2 > li else '<='} L = {li:g} "
                f"rad/s^3 (assumed); k1 = {k1:g}, Levant's sufficient k1 >= {k1_min:.4g}",
            )
        )
    return out


def _sgn(v: float) -> float:
    return float((v > 0.0) - (v < 0.0))


class SuperTwistingSmc(StatefulReachingSmc):
    """The super-twisting law on the paper's surfaces (7), with anti-windup of its integral.

    Parameters
    ----------
    robot : RobotParams
        The controller's (nominal) model.
    ctrl : ControllerParams
        The surfaces (7) and ``sta_k1`` [(rad/s^3)^(1/2)], ``sta_k2`` [rad/s^3] (per
        channel s1, s2), ``sta_v_max_rad_s2``, ``reaching_i_frac`` and the current limits;
        the integral's period is 1 / ``rate_hz``.
    det_B_min_rel : float
        As :class:`PaperSmc`.
    """

    name = "super_twisting"

    def __init__(self, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float) -> None:
        super().__init__(robot, ctrl, det_B_min_rel)
        self.a1, self.a2 = ctrl.sta_k1
        self.b1, self.b2 = ctrl.sta_k2
        self.v_max = ctrl.sta_v_max_rad_s2
        self._a = np.array([self.a1, self.a2])
        self._b = np.array([self.b1, self.b2])

    # ---------------------------------------------------------------- scalar (the tick)

    def step_z(self, x: tuple[float, ...], z: tuple[float, ...]) -> tuple[SmcLean, tuple]:
        """The command for one state and the integral v for the next tick.

        Parameters
        ----------
        x : tuple of 6 floats
        z : tuple
            ``()`` (fresh: at mode entry) or the previous tick's (v1, v2).

        Returns
        -------
        SmcLean, tuple
            The next z = (v1, v2) (unchanged on a fault).
        """
        g = self.gains
        s1, s2, th, dth, A1, A2, B11, B12, g31, g32, det = sliding_lean(
            self.consts, g.lambda1, g.lambda2, g.lambda3, x
        )
        if not abs(det) > self.det_B_min:
            reason = f"det B = {det:.3g} below {self.det_B_min:.3g}: B near singular, no command"
            return SmcLean(0.0, 0.0, s1, s2, th, dth, det, reason), z
        v1, v2 = z if z else (0.0, 0.0)
        sg1 = _sgn(s1)
        sg2 = _sgn(s2)
        p1 = self.a1 * math.sqrt(abs(s1)) * sg1
        p2 = self.a2 * math.sqrt(abs(s2)) * sg2
        # -B^-1 r = -(adj B) r / det
        a1 = A1 - v1
        a2 = A2 - v2
        e1 = -(g32 * a1 - B12 * a2) / det
        e2 = -(B11 * a2 - g31 * a1) / det
        r1 = -(g32 * p1 - B12 * p2) / det
        r2 = -(B11 * p2 - g31 * p1) / det
        alpha = 1.0
        if self.sat_aware:
            alpha = reaching_scale(e1, e2, r1, r2, self.c1, self.c2)
            if alpha is None:  # no share fits: the whole term, the mode machine clips
                alpha = 1.0
        u1 = e1 + alpha * r1
        u2 = e2 + alpha * r2
        # anti-windup: how far each current is beyond the limit the mode machine clips at
        x1 = u1 - min(self.i1, max(-self.i1, u1))
        x2 = u2 - min(self.i2, max(-self.i2, u2))
        dv1 = -self.T * self.b1 * sg1
        dv2 = -self.T * self.b2 * sg2
        # du = B^-1 dv: column i of B^-1 = (g32, -g31) / det, (-B12, B11) / det
        if dv1 * (x1 * g32 - x2 * g31) / det > 0.0:
            dv1 = 0.0
        if dv2 * (-x1 * B12 + x2 * B11) / det > 0.0:
            dv2 = 0.0
        vm = self.v_max
        v1 = min(vm, max(-vm, v1 + dv1))
        v2 = min(vm, max(-vm, v2 + dv2))
        return SmcLean(u1, u2, s1, s2, th, dth, det, ""), (v1, v2)

    # ---------------------------------------------------------------- batched (simulation)

    def step_batch_z(self, x: Array, z: Array) -> tuple[Array, Array, NDArray[np.bool_], Array]:
        """:meth:`step_z` for N states: u (N, 2), theta_g (N,), valid (N,), next z (N, 4).

        A row of z whose column 0 is NaN is fresh (``()`` of the scalar form); columns
        0, 1 hold v1, v2, columns 2, 3 are passed through.
        """
        t = _terms(self.consts, self.ctrl, x)
        s, A, B = t.s, t.A, t.B
        det = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
        valid = np.abs(det) > self.det_B_min
        safe = np.where(valid, det, 1.0)
        v = np.where(np.isnan(z[:, :1]), 0.0, z[:, :2])
        sg = np.sign(s)
        p = self._a * np.sqrt(np.abs(s)) * sg

        def solve(r: Array) -> Array:  # -B^-1 r
            out = np.empty_like(r)
            out[:, 0] = -(B[:, 1, 1] * r[:, 0] - B[:, 0, 1] * r[:, 1]) / safe
            out[:, 1] = -(B[:, 0, 0] * r[:, 1] - B[:, 1, 0] * r[:, 0]) / safe
            return out

        e_u = solve(A - v)
        r_u = solve(p)
        if self.sat_aware:
            alpha, _ = reaching_scale_batch(e_u, r_u, self._c)  # 1 where none fits
        else:
            alpha = np.ones(x.shape[0])
        u = e_u + alpha[:, None] * r_u
        xs = u - np.clip(u, -self._i, self._i)
        dv = -self.T * self._b * sg
        # (B^-1)^T xs: the change of the excess per unit of v_i
        w = np.empty_like(xs)
        w[:, 0] = (xs[:, 0] * B[:, 1, 1] - xs[:, 1] * B[:, 1, 0]) / safe
        w[:, 1] = (-xs[:, 0] * B[:, 0, 1] + xs[:, 1] * B[:, 0, 0]) / safe
        dv = np.where(dv * w > 0.0, 0.0, dv)
        v_new = np.clip(v + dv, -self.v_max, self.v_max)
        u = np.where(valid[:, None], u, 0.0)
        z_new = z.copy()
        z_new[:, :2] = np.where(valid[:, None], v_new, z[:, :2])
        th = whole_body(self.consts, x[:, 0], x[:, 2], x[:, 3], x[:, 5])[0]
        return u, th, valid, z_new
