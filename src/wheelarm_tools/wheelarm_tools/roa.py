"""Region of attraction of the transformation, beyond Theorem 1.

Theorem 1 guarantees convergence on the sliding surface inside the region E. This
module asks the simulator the wider question: from a grid of initial states of the
transformation, ``x0 = (pi/2, 0, q3(0), dq1(0), 0, 0)`` (the four-wheeled start with
the arms lifted, and an initial body rate, e.g. from a bump), which ones does the
controller bring upright and to rest by the deadline? Three variants:

* ``smc``: the SMC alone (no switch to LQR), no current limits;
* ``smc+switch``: SMC and the latched LQR switch, no current limits;
* ``smc+switch+limits``: the same with the configured current limits (commands
  are clipped; clipping is allowed here, the question is only whether it gets up).

Success is :class:`wheelarm_control.outcome.SuccessCriterion` on the true state with
``allow_clipping=True``. The initial state is compared with E through
:func:`wheelarm_control.stability.in_E` at ``(theta_g(0), dtheta_g(0))``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wheelarm_control import model, stability
from wheelarm_control.controller_config import make_config
from wheelarm_control.errors import ParamError
from wheelarm_control.outcome import Outcome, SuccessCriterion, evaluate
from wheelarm_control.params import ControllerParams, RobotParams
from wheelarm_sim.closed_loop import closed_loop

__all__ = ["VARIANTS", "RoaResult", "initial_states", "plot_roa", "region_of_attraction"]

Array = NDArray[np.float64]

#: The controller variants of the study, in plotting order.
VARIANTS: tuple[str, ...] = ("smc", "smc+switch", "smc+switch+limits")

_NO_LIMIT_A = 1e6


class RoaResult(NamedTuple):
    """Outcome over the grid of initial states, per variant.

    Attributes
    ----------
    q3_0_rad : ndarray (A,), rad
    dq1_0_rad_s : ndarray (B,), rad/s
    success : dict variant -> ndarray (B, A) of bool
    outcome : dict variant -> ndarray (B, A) of int8 (Outcome values)
    start_in_e : ndarray (B, A), bool
        (theta_g(0), dtheta_g(0)) lies in E.
    theta_g0_rad, dtheta_g0_rad_s : ndarray (B, A)
    """

    q3_0_rad: Array
    dq1_0_rad_s: Array
    success: dict[str, NDArray[np.bool_]]
    outcome: dict[str, NDArray[np.int8]]
    start_in_e: NDArray[np.bool_]
    theta_g0_rad: Array
    dtheta_g0_rad_s: Array

    def summary(self) -> dict[str, Any]:
        """The JSON form of ``wheelarm roa --json``."""
        inside = self.start_in_e
        out: dict[str, Any] = {
            "grid_q3_0_deg": [math.degrees(self.q3_0_rad[0]), math.degrees(self.q3_0_rad[-1])],
            "grid_dq1_0_deg_s": [
                math.degrees(self.dq1_0_rad_s[0]),
                math.degrees(self.dq1_0_rad_s[-1]),
            ],
            "points": int(inside.size),
            "start_in_e": int(np.count_nonzero(inside)),
            "variants": {},
        }
        for v, ok in self.success.items():
            out["variants"][v] = {
                "success": int(np.count_nonzero(ok)),
                "success_in_e": int(np.count_nonzero(ok & inside)),
                "success_outside_e": int(np.count_nonzero(ok & ~inside)),
                "fail_in_e": int(np.count_nonzero(~ok & inside)),
            }
        return out


def initial_states(q3_0_rad: Array, dq1_0_rad_s: Array) -> Array:
    """x0 (B, A, 6) = (pi/2, 0, q3(0), dq1(0), 0, 0) on the grid dq1 x q3."""
    dq1, q3 = np.meshgrid(dq1_0_rad_s, q3_0_rad, indexing="ij")
    x0 = np.zeros((*q3.shape, 6))
    x0[..., 0] = math.pi / 2.0
    x0[..., 2] = q3
    x0[..., 3] = dq1
    return x0


def _variant_ctrl(ctrl: ControllerParams, variant: str) -> ControllerParams:
    """The controller parameters of one variant."""
    if variant == "smc":
        return ctrl.replace(
            switch_enabled=False, i_max_arm_a=_NO_LIMIT_A, i_max_wheel_a=_NO_LIMIT_A
        )
    if variant == "smc+switch":
        return ctrl.replace(switch_enabled=True, i_max_arm_a=_NO_LIMIT_A, i_max_wheel_a=_NO_LIMIT_A)
    if variant == "smc+switch+limits":
        return ctrl.replace(switch_enabled=True)
    raise ParamError(f"roa variant = {variant!r}: must be one of {', '.join(VARIANTS)}")


def region_of_attraction(
    robot: RobotParams,
    ctrl: ControllerParams,
    q3_0_rad: Sequence[float] | Array | None = None,
    dq1_0_rad_s: Sequence[float] | Array | None = None,
    *,
    duration_s: float = 15.0,
    variants: Sequence[str] = VARIANTS,
    criterion: SuccessCriterion | None = None,
) -> RoaResult:
    """Simulate the grid of initial states for each variant (true state, nominal plant).

    Parameters
    ----------
    robot : RobotParams
    ctrl : ControllerParams
        The design; each variant changes only the switch and the current limits.
    q3_0_rad : array_like (A,), rad
        Default -180 deg to 0 in 5 deg steps.
    dq1_0_rad_s : array_like (B,), rad/s
        Default -4 to 4 rad/s in 0.5 rad/s steps.
    duration_s : float
        Deadline [s].
    variants : sequence of str
        Subset of :data:`VARIANTS`.
    criterion : SuccessCriterion, optional
        Default: 1 deg, 1 deg/s, clipping allowed.

    Returns
    -------
    RoaResult
    """
    q3 = np.radians(np.arange(-180.0, 0.1, 5.0)) if q3_0_rad is None else np.asarray(q3_0_rad)
    dq1 = np.arange(-4.0, 4.01, 0.5) if dq1_0_rad_s is None else np.asarray(dq1_0_rad_s)
    crit = criterion or SuccessCriterion(allow_clipping=True)
    x0 = initial_states(q3, dq1)
    flat = x0.reshape(-1, 6)
    sec = stability.section4(robot, ctrl)
    th0 = model.theta_g(robot, flat[:, :3]).reshape(x0.shape[:-1])
    dth0 = model.dtheta_g(robot, flat[:, :3], flat[:, 3:]).reshape(x0.shape[:-1])
    success: dict[str, NDArray[np.bool_]] = {}
    outcome: dict[str, NDArray[np.int8]] = {}
    for v in variants:
        cfg = make_config(robot, _variant_ctrl(ctrl, v))
        res = closed_loop(cfg, flat, duration_s)
        out = evaluate(res.final_x, res.clipped_ticks, res.faulted, crit, res.nonfinite, res.fell)
        outcome[v] = out.reshape(x0.shape[:-1])
        success[v] = outcome[v] == Outcome.SUCCESS
    return RoaResult(
        q3_0_rad=q3,
        dq1_0_rad_s=dq1,
        success=success,
        outcome=outcome,
        start_in_e=np.asarray(stability.in_E(sec, th0, dth0)),
        theta_g0_rad=th0,
        dtheta_g0_rad_s=dth0,
    )


def plot_roa(res: RoaResult, robot: RobotParams, ctrl: ControllerParams, path: str | Path) -> Path:
    """Draw the grid outcome of each variant against the boundary of E (PNG, Agg).

    Parameters
    ----------
    res : RoaResult
    robot, ctrl : the design (for the E boundary on a fine grid)
    path : str or Path
        Written through a temporary file, then renamed.

    Returns
    -------
    Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from .plots import save_png

    sec = stability.section4(robot, ctrl)
    q3d = np.degrees(res.q3_0_rad)
    dq1d = np.degrees(res.dq1_0_rad_s)
    fq3 = np.linspace(res.q3_0_rad[0], res.q3_0_rad[-1], 400)
    fdq = np.linspace(res.dq1_0_rad_s[0], res.dq1_0_rad_s[-1], 300)
    fx = initial_states(fq3, fdq).reshape(-1, 6)
    v_fine = stability.V(
        sec, model.theta_g(robot, fx[:, :3]), model.dtheta_g(robot, fx[:, :3], fx[:, 3:])
    ).reshape(fdq.size, fq3.size)
    variants = list(res.success)
    fig, axes = plt.subplots(
        1, len(variants), figsize=(4.2 * len(variants), 3.9), sharey=True, squeeze=False
    )
    cmap = ListedColormap(["#d9d9d9", "#4daf4a"])
    titles = {
        "smc": "SMC alone, no current limit",
        "smc+switch": "SMC + LQR switch, no limit",
        "smc+switch+limits": "SMC + switch + current limits",
    }
    for ax, v in zip(axes[0], variants, strict=True):
        ok = res.success[v]
        ax.pcolormesh(q3d, dq1d, ok.astype(float), cmap=cmap, vmin=0, vmax=1, shading="nearest")
        ax.contour(np.degrees(fq3), np.degrees(fdq), v_fine, levels=[sec.gamma], colors="k")
        ax.plot([-120.0], [0.0], marker="*", color="#e41a1c", ms=11, ls="none")
        n_ok = int(np.count_nonzero(ok))
        ax.set_title(f"{titles.get(v, v)}\n{n_ok}/{ok.size} upright at rest", fontsize=9.5)
        ax.set_xlabel("q3(0) [deg]")
    axes[0, 0].set_ylabel("dq1(0) [deg/s]")
    handles = [
        Patch(color="#4daf4a", label="upright and at rest by the deadline"),
        Patch(color="#d9d9d9", label="not"),
        plt.Line2D([], [], color="k", label="boundary of E (V = gamma), Theorem 1"),
        plt.Line2D([], [], color="#e41a1c", marker="*", ls="none", label="paper's start"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8.5, frameon=False)
    fig.suptitle("Region of attraction from x0 = (90 deg, 0, q3(0), dq1(0), 0, 0)", fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    return save_png(fig, path, dpi=110)
