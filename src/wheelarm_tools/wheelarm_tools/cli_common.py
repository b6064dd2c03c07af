"""What the ``wheelarm`` subcommands share: the parameters, ``--out``, ``--json``, output.

Every subcommand reads ``--robot`` and ``--controller`` through
:func:`load_robot_controller`; one that writes files takes ``--out DIR`` and
``--force`` (:func:`add_out`) and checks them before the work
(:func:`plan_outputs`, :mod:`wheelarm_tools.preflight`); ``--json`` (:func:`add_json`)
prints exactly one JSON object on stdout (:func:`print_json`), everything for the
person at the terminal goes to stderr (:func:`log`, :class:`Progress`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wheelarm_control.errors import WheelarmError
from wheelarm_control.files import write_text_atomic
from wheelarm_control.params import (
    ControllerParams,
    RobotParams,
    load_controller_params,
    load_robot_params,
)
from wheelarm_control.share import config_file

from . import preflight

__all__ = [
    "Progress",
    "add_json",
    "add_out",
    "finite_or_null",
    "load_params",
    "load_robot_controller",
    "log",
    "plan_outputs",
    "print_json",
    "write_figure_and_text",
]


def load_params(load: Callable[[Path], Any], path: Path) -> Any:
    """``load(path)``; a file that is not UTF-8 text is a WheelarmError too."""
    try:
        return load(path)
    except UnicodeDecodeError:
        raise WheelarmError(f"{path}: not a text (UTF-8 YAML) file") from None


def load_robot_controller(args: argparse.Namespace) -> tuple[RobotParams, ControllerParams]:
    """Robot and controller parameters from --robot and --controller."""
    robot = load_params(load_robot_params, args.robot or config_file("robot.yaml"))
    ctrl = load_params(load_controller_params, args.controller or config_file("controller.yaml"))
    return robot, ctrl


def plan_outputs(args: argparse.Namespace, *names: str) -> preflight.OutputPlan:
    """The files this command writes into --out, checked now (see preflight)."""
    return preflight.plan_outputs(args.out, names, force=args.force)


def write_figure_and_text(
    outputs: preflight.OutputPlan,
    figure: tuple[str, Callable[[Path], Path]],
    text: tuple[str, Callable[[], str]],
) -> None:
    """Draw ``figure = (name, draw)`` and write ``text = (name, make)`` into the planned
    outputs, as one write (see preflight), and log each file written."""
    with outputs.writing():
        png = figure[1](outputs.path(figure[0]))
        out = write_text_atomic(outputs.path(text[0]), text[1]())
    log(f"wrote {png}")
    log(f"wrote {out}")


def print_json(obj: dict[str, Any]) -> None:
    """Exactly one JSON object on stdout; a NaN or infinite number is ``null`` (valid
    JSON, which has no such numbers: an absurd robot can make a margin or gamma NaN)."""
    print(json.dumps(finite_or_null(obj), allow_nan=False))


def finite_or_null(obj: Any) -> Any:
    """``obj`` with every non-finite float (at any depth of dicts, lists, tuples) as None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_or_null(v) for v in obj]
    if hasattr(obj, "dtype") and hasattr(obj, "tolist"):  # numpy scalars and arrays
        return finite_or_null(obj.tolist())
    return obj


def log(msg: str) -> None:
    """A line for the person at the terminal (stderr)."""
    print(msg, file=sys.stderr)


def add_json(p: argparse.ArgumentParser) -> None:
    """--json: print one JSON object in place of the text."""
    p.add_argument("--json", action="store_true", help="print one JSON object")


def add_duration(p: argparse.ArgumentParser, default_s: float, what: str) -> None:
    """--duration S: the simulated time of each run [s] (checked by the subcommand)."""
    help = f"{what} [s] (default {default_s:g})"
    p.add_argument("--duration", type=float, default=default_s, metavar="S", help=help)


def add_workers(p: argparse.ArgumentParser) -> None:
    """--workers N: processes of the pool (None: one per CPU)."""
    p.add_argument("--workers", type=int, default=None, help="parallel workers (default: CPUs)")


def add_out(p: argparse.ArgumentParser, help: str, default: Path | None = None) -> None:
    """--out DIR: where the subcommand writes its files (None: nothing written); --force."""
    p.add_argument("--out", type=Path, default=default, metavar="DIR", help=help)
    p.add_argument(
        "--force", action="store_true", help="replace output files that exist already in DIR"
    )


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, label: str, width: int = 40) -> None:
        self.label = label
        self.width = width
        self.enabled = sys.stderr.isatty()

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        n = round(self.width * fraction)
        bar = "#" * n + "-" * (self.width - n)
        sys.stderr.write(f"\r{self.label} [{bar}] {100.0 * fraction:5.1f}%")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()
