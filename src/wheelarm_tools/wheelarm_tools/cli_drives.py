"""The options of the unmatched disturbances and drive effects, shared by the subcommands.

``--body-torque NM``, ``--current-lag-ms MS``, ``--delay-ticks N``, ``--friction
ARM_B,ARM_C,WHEEL_B,WHEEL_C`` (viscous N m s/rad and Coulomb N m at the arm and the wheel
joints) build a :class:`wheelarm_sim.drives.DriveEffects`; ``--plant PATH`` reads the
plant's own robot file (its parameters, not the controller's model).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wheelarm_control.errors import WheelarmError
from wheelarm_control.params import RobotParams, load_robot_params
from wheelarm_sim.drives import DriveEffects

from .cli_common import load_params
from .preflight import check_range

__all__ = ["add_effects", "add_plant", "effects_of", "plant_of"]


def add_effects(p: argparse.ArgumentParser) -> None:
    """The four disturbance options (all off by default)."""
    g = p.add_argument_group("unmatched disturbances and drive effects (default: none)")
    g.add_argument("--body-torque", type=float, default=0.0, metavar="NM",
                   help="constant pitch torque on the body [N m] (a slope)")  # fmt: skip
    g.add_argument("--current-lag-ms", type=float, default=0.0, metavar="MS",
                   help="first-order lag of the current loops [ms]")  # fmt: skip
    g.add_argument("--delay-ticks", type=int, default=0, metavar="N",
                   help="computation delay: the drives get the command of N ticks ago")  # fmt: skip
    g.add_argument("--friction", default=None, metavar="AB,AC,WB,WC",
                   help="joint friction: arm viscous [N m s/rad], arm Coulomb [N m], "
                   "wheel viscous, wheel Coulomb")  # fmt: skip


def effects_of(args: argparse.Namespace) -> DriveEffects | None:
    """The DriveEffects of the options (None: none on); a bad value is a WheelarmError."""
    check_range("--current-lag-ms", args.current_lag_ms, 0.0, 1000.0, unit="ms")
    check_range("--delay-ticks", args.delay_ticks, 0, 100)
    check_range("--body-torque", args.body_torque, -100.0, 100.0, unit="N m")
    fr = (0.0, 0.0, 0.0, 0.0)
    if args.friction is not None:
        try:
            fr = tuple(float(v) for v in args.friction.split(","))
        except ValueError:
            fr = ()
        if len(fr) != 4 or not all(0.0 <= v < 1e3 for v in fr):
            raise WheelarmError(
                f"--friction {args.friction!r}: expected 4 numbers >= 0, "
                "arm viscous, arm Coulomb, wheel viscous, wheel Coulomb"
            )
    e = DriveEffects(
        body_torque_nm=args.body_torque,
        current_lag_s=args.current_lag_ms * 1e-3,
        delay_ticks=args.delay_ticks,
        friction_arm_viscous_nm_s=fr[0],
        friction_arm_coulomb_nm=fr[1],
        friction_wheel_viscous_nm_s=fr[2],
        friction_wheel_coulomb_nm=fr[3],
    )
    return e if e.any else None


def add_plant(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", type=Path, default=None, metavar="PATH",
                   help="the plant's robot file (default: the controller's --robot)")  # fmt: skip


def plant_of(args: argparse.Namespace) -> RobotParams | None:
    """The plant's robot parameters of --plant (None: the controller's model)."""
    return None if args.plant is None else load_params(load_robot_params, args.plant)
