"""The robust level-1 law: (11) with an extended state observer and saturation-aware reaching.

Beyond the paper (its future work: "modeling error and motor torque limits"); the
design and its stability argument are in ``docs/ROBUST_DESIGN.md``. On the plant the
sliding dynamics (10) of the controller's nominal model are off by a lumped term d,

    ds/dt = A(x) + B(x) u + d,     d = (A' - A) + (B' - B) u  (model error, pushes),

which the paper's law (11) leaves to the reaching gain K. This law estimates d with
an extended state observer (ESO) of the sliding dynamics, one per channel s1, s2,
sampled at the control period T (the state is carried by the mode machine)::

    e = s_k - s_hat_k                       (s_hat_k: the prediction of the last tick)
    d_hat += w^2 T e,   s_hat += 2 w T e    (correction; |d_hat_i| <= d_max)
    u = -B^-1 (A + d_hat + alpha K phi(s))  (the law)
    s_hat_{k+1} = s_hat + T (A + B sat(u) + d_hat)   (prediction with the applied u)

and alpha in [0, 1] is the largest share of the reaching term K phi(s) that keeps
each current within ``reaching_i_frac`` of its limit (saturation-aware reaching;
alpha = 1 when the limits are far or the option is off; when even the equivalent
part -B^-1 (A + d_hat) is beyond them no alpha helps, alpha = 1 and the mode machine
clips and flags it).

With ``eso_bandwidth_rad_s = 0`` and ``reaching_i_frac = 0`` it commands exactly the
paper's law (11), bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .model import whole_body
from .paper_smc import PaperSmc
from .params import ControllerParams, RobotParams
from .robust_margins import check_robust_design, robust_margins
from .smc import SmcLean, _terms, sliding_lean

__all__ = [
    "ESO_STATE_SIZE",
    "RobustSmc",
    "StatefulReachingSmc",
    "reaching_scale",
    "reaching_scale_batch",
]

Array = NDArray[np.float64]

#: Floats of the law's state: s_hat1, s_hat2 [rad/s], d_hat1, d_hat2 [rad/s^2].
ESO_STATE_SIZE = 4


def reaching_scale(
    e1: float, e2: float, r1: float, r2: float, c1: float, c2: float
) -> float | None:
    """The largest alpha in [0, 1] with |e_i + alpha r_i| <= c_i for i = 1, 2 (None: none).

    e = the equivalent part of the command, r = the reaching part, c = the bounds [A].
    """
    if abs(e1 + r1) <= c1 and abs(e2 + r2) <= c2:  # the whole reaching term fits
        return 1.0
    lo = 0.0
    hi = 1.0
    for e, r, c in ((e1, r1, c1), (e2, r2, c2)):
        if r != 0.0:  # alpha between the two crossings of +-c, whichever way r points
            a, b = (-c - e) / r, (c - e) / r
            lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
        elif abs(e) > c:
            return None
    return hi if hi >= lo else None


def reaching_scale_batch(e: Array, r: Array, c: Array) -> tuple[Array, NDArray[np.bool_]]:
    """:func:`reaching_scale` of N rows: alpha (N,) and feasible (N,) for e, r (N, 2), c (2,)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a = (-c - e) / r
        b = (c - e) / r
    pos = r > 0.0
    neg = r < 0.0
    lo_i = np.where(pos, a, np.where(neg, b, -np.inf))
    hi_i = np.where(pos, b, np.where(neg, a, np.inf))
    zero_bad = ~pos & ~neg & (np.abs(e) > c)
    lo = np.maximum(0.0, np.max(lo_i, axis=-1))
    hi = np.minimum(1.0, np.min(hi_i, axis=-1))
    whole = np.all(np.abs(e + r) <= c, axis=-1)
    ok = whole | ((hi >= lo) & ~np.any(zero_bad, axis=-1))
    return np.where(whole, 1.0, np.where(ok, hi, 1.0)), ok


class StatefulReachingSmc(PaperSmc):
    """What the stateful laws on (11) share: a state z carried by the mode machine (at
    most :data:`ESO_STATE_SIZE` values, NaN rows = fresh), the control period T and the
    saturation-aware share of the reaching term (``reaching_i_frac`` of each current
    limit: c, and the limits i). Subclasses give ``step_z(x, z)`` and ``step_batch_z(x, z)``,
    which :meth:`step` and :meth:`step_batch` call with a fresh state."""

    stateful = True
    state_size = ESO_STATE_SIZE

    def __init__(self, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float) -> None:
        super().__init__(robot, ctrl, det_B_min_rel)
        self.T = 1.0 / ctrl.rate_hz
        self.sat_aware = ctrl.reaching_i_frac > 0.0
        self.c1 = ctrl.reaching_i_frac * ctrl.i_max_arm_a
        self.c2 = ctrl.reaching_i_frac * ctrl.i_max_wheel_a
        self.i1 = ctrl.i_max_arm_a
        self.i2 = ctrl.i_max_wheel_a
        self._c = np.array([self.c1, self.c2])
        self._i = np.array([self.i1, self.i2])

    def step(self, x: tuple[float, ...]) -> SmcLean:
        """The command with a fresh state (as at mode entry)."""
        return self.step_z(x, ())[0]

    def step_batch(self, x: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
        """As :meth:`PaperSmc.step_batch` with fresh states."""
        z = np.full((x.shape[0], ESO_STATE_SIZE), math.nan)
        u, th, valid, _ = self.step_batch_z(x, z)
        return u, th, valid


class RobustSmc(StatefulReachingSmc):
    """The paper's law (11) with an ESO of the sliding dynamics and saturation-aware reaching.

    Parameters
    ----------
    robot : RobotParams
        The controller's (nominal) model.
    ctrl : ControllerParams
        The surfaces and gains of (7), (11), and the robust terms:
        ``eso_bandwidth_rad_s`` (w), ``eso_d_max_rad_s2``, ``reaching_i_frac`` and the
        current limits; the observer's period is 1 / ``rate_hz``.
    det_B_min_rel : float
        As :class:`PaperSmc`.
    """

    name = "robust"

    def __init__(self, robot: RobotParams, ctrl: ControllerParams, det_B_min_rel: float) -> None:
        super().__init__(robot, ctrl, det_B_min_rel)
        # refuse an observer that is certainly unstable (the other margins are logged)
        check_robust_design(robust_margins(robot, ctrl))
        w = ctrl.eso_bandwidth_rad_s
        self.eso_on = w > 0.0
        self.l_s = 2.0 * w * self.T  # gains 2 w, w^2: a double pole at w (continuous limit)
        self.l_d = w * w * self.T
        self.d_max = ctrl.eso_d_max_rad_s2

    # ---------------------------------------------------------------- scalar (the tick)

    def step_z(self, x: tuple[float, ...], z: tuple[float, ...]) -> tuple[SmcLean, tuple]:
        """The command for one state and the observer state for the next tick.

        Parameters
        ----------
        x : tuple of 6 floats
        z : tuple
            ``()`` (fresh: at mode entry) or the previous tick's
            (s_hat1, s_hat2, d_hat1, d_hat2).

        Returns
        -------
        SmcLean, tuple
            The next z (``()`` while the observer is off; unchanged on a fault).
        """
        l1, l2, l3, k1, k2, c = self.gains  # SmcGains: lambda1, lambda2, lambda3, k1, k2, c
        s1, s2, th, dth, A1, A2, B11, B12, g31, g32, det = sliding_lean(self.consts, l1, l2, l3, x)
        if not abs(det) > self.det_B_min:
            reason = f"det B = {det:.3g} below {self.det_B_min:.3g}: B near singular, no command"
            return SmcLean(0.0, 0.0, s1, s2, th, dth, det, reason), z
        d1 = d2 = 0.0
        if self.eso_on:
            if z:
                sh1, sh2, d1, d2 = z
                e1 = s1 - sh1
                e2 = s2 - sh2
                dm = self.d_max
                d1 = min(dm, max(-dm, d1 + self.l_d * e1))
                d2 = min(dm, max(-dm, d2 + self.l_d * e2))
                sh1 += self.l_s * e1
                sh2 += self.l_s * e2
            else:
                sh1, sh2 = s1, s2
        if c == 0.0:
            p1 = k1 * ((s1 > 0.0) - (s1 < 0.0))
            p2 = k2 * ((s2 > 0.0) - (s2 < 0.0))
        else:
            p1 = k1 * math.tanh(c * s1)
            p2 = k2 * math.tanh(c * s2)
        alpha = None
        if self.sat_aware:
            a1 = A1 + d1
            a2 = A2 + d2
            e1 = -(g32 * a1 - B12 * a2) / det
            e2 = -(B11 * a2 - g31 * a1) / det
            v1 = -(g32 * p1 - B12 * p2) / det
            v2 = -(B11 * p2 - g31 * p1) / det
            alpha = reaching_scale(e1, e2, v1, v2, self.c1, self.c2)
        if alpha is None:  # the law (11), with d_hat
            r1 = A1 + d1 + p1
            r2 = A2 + d2 + p2
            u1 = -(g32 * r1 - B12 * r2) / det
            u2 = -(B11 * r2 - g31 * r1) / det
        else:  # inside the bounds by construction (min/max only remove rounding)
            u1 = min(self.c1, max(-self.c1, e1 + alpha * v1))
            u2 = min(self.c2, max(-self.c2, e2 + alpha * v2))
        if not self.eso_on:
            return SmcLean(u1, u2, s1, s2, th, dth, det, ""), ()
        # prediction with the current the drives get (the mode machine's clip)
        ua1 = min(self.i1, max(-self.i1, u1))
        ua2 = min(self.i2, max(-self.i2, u2))
        T = self.T
        sh1 += T * (A1 + B11 * ua1 + B12 * ua2 + d1)
        sh2 += T * (A2 + g31 * ua1 + g32 * ua2 + d2)
        return SmcLean(u1, u2, s1, s2, th, dth, det, ""), (sh1, sh2, d1, d2)

    # ---------------------------------------------------------------- batched (simulation)

    def step_batch_z(self, x: Array, z: Array) -> tuple[Array, Array, NDArray[np.bool_], Array]:
        """:meth:`step_z` for N states: u (N, 2), theta_g (N,), valid (N,), next z (N, 4).

        A row of z that is NaN is a fresh observer (``()`` of the scalar form).
        """
        t = _terms(self.consts, self.ctrl, x)
        s, A, B = t.s, t.A, t.B
        det = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
        valid = np.abs(det) > self.det_B_min
        safe = np.where(valid, det, 1.0)
        z_new = z.copy()
        d = np.zeros_like(s)
        if self.eso_on:
            fresh = np.isnan(z[:, 0])
            e = s - z[:, :2]
            d = np.where(
                fresh[:, None], 0.0, np.clip(z[:, 2:] + self.l_d * e, -self.d_max, self.d_max)
            )
            sh = np.where(fresh[:, None], s, z[:, :2] + self.l_s * e)
        g = self.ctrl
        K = np.array([g.k1, g.k2])
        p = K * (np.sign(s) if g.c == 0.0 else np.tanh(g.c * s))

        def solve(r: Array) -> Array:  # -B^-1 r
            out = np.empty_like(r)
            out[:, 0] = -(B[:, 1, 1] * r[:, 0] - B[:, 0, 1] * r[:, 1]) / safe
            out[:, 1] = -(B[:, 0, 0] * r[:, 1] - B[:, 1, 0] * r[:, 0]) / safe
            return out

        u = solve(A + d + p)
        if self.sat_aware:
            e_u = solve(A + d)
            v_u = solve(p)
            alpha, ok = reaching_scale_batch(e_u, v_u, self._c)
            scaled = np.clip(e_u + alpha[:, None] * v_u, -self._c, self._c)
            u = np.where(ok[:, None], scaled, u)
        u = np.where(valid[:, None], u, 0.0)
        if self.eso_on:
            ua = np.clip(u, -self._i, self._i)
            sh = sh + self.T * (A + np.einsum("nij,nj->ni", B, ua) + d)
            z_new = np.where(valid[:, None], np.concatenate([sh, d], axis=-1), z)
        th = whole_body(self.consts, x[:, 0], x[:, 2], x[:, 3], x[:, 5])[0]
        return u, th, valid, z_new
