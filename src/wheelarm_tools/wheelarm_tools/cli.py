"""The ``wheelarm`` command: the paper's analysis, simulation, sweep and figures.

Subcommands (``wheelarm <name> --help``)::

    wheelarm stability [--json]
    wheelarm simulate [--q3-0 DEG] [--c C] [--rate HZ] [--duration S] [--no-switch]
                      [--physics {model,mujoco,mujoco_ideal}] [--plant PATH] [--out DIR]
                      [--force] [--json]
    wheelarm sweep [--json]
    wheelarm plot [--out DIR] [--force]
    wheelarm robustness [--n N] [--mismatch M] [--levels M1,M2] [--seed S] [--workers W]
                        [--engine {process,dask}] [--scheduler ADDRESS] [--out DIR]
                        [--force] [--json]
    wheelarm compare [--out DIR] [--force] [--json]
    wheelarm roa [--out DIR] [--force] [--json]
    wheelarm limits [--compare PATH ...] [--step-deg DEG] [--duration S] [--out DIR]
                    [--force] [--json]
    wheelarm tune --out DIR [--n N] [--iterations I] [--popsize P] [--seed S]
                  [--holdout-seed S] [--n-final N] [--mismatch M] [--no-noise]
                  [--duration S] [--param NAME=LO:HI[:log]] [--only-params] [--workers W]
                  [--engine {process,dask}] [--scheduler ADDRESS] [--force] [--json]
    wheelarm worstcase [--mismatch M] [--params NAME,...] [--q3-0 DEG,...] [--draws R]
                       [--iterations I] [--popsize P] [--n-final R] [--n-mean N] [--seed S]
                       [--workers W] [--out DIR] [--force] [--json]
    wheelarm trajopt [--plant PATH] [--factors NAME=F,...] [--q3-deg DEG,...] [--horizon S]
                     [--i-max-arm A] [--i-max-wheel A] [--contact-s S,...] [--out DIR]
                     [--force] [--json]
    wheelarm mjcf --out FILE [--drives {paper,physical}] [--rolling {contact,constraint}]
                  [--no-body-contact] [--no-front-contact] [--friction MU]
                  [--body-friction MU] [--force]

``simulate``, ``robustness`` and ``worstcase`` also take the drive effects
(:mod:`wheelarm_tools.cli_drives`): ``--body-torque NM``, ``--current-lag-ms MS``,
``--delay-ticks N``, ``--friction AB,AC,WB,WC``.

Every subcommand takes ``--robot PATH`` and ``--controller PATH`` (default: the
installed ``config/robot.yaml`` and ``config/controller.yaml``). ``--json`` prints
exactly one JSON object on stdout; logs and the progress bar go to stderr.

``simulate`` ends with its verdict line (``verdict: upright at T s``, or ``fell`` /
``fault`` / ``over-current`` / ``not upright`` at T s with the reason) and exits with the
verdict's code: 0 only when the robot ended upright, 3 fell, 4 fault, 5 over-current, 6
not upright (:data:`wheelarm_control.metrics.EXIT_CODES`).

Errors are one line on stderr, ``wheelarm <command>: error: <what is wrong>``, and
no traceback (``wheelarm_bag.tool``): a
:class:`~wheelarm_control.errors.WheelarmError` (a bad YAML file, an argument out of
range, a refused output, too little memory) exits 1, a usage error 2. Everything is
checked before the work starts (:mod:`wheelarm_tools.preflight`): ``--out DIR`` may be
an existing directory or a new one, never a file; a file the command would replace is
refused unless ``--force``; if the command fails, the files and directories it made are
removed, and every file written is complete (written to a temporary file, renamed).

The shared helpers (``--robot``/``--controller``, ``--out``, ``--json``, output) are
:mod:`wheelarm_tools.cli_common`; the study subcommands (``robustness``, ``compare``,
``roa``, ``limits``) are :mod:`wheelarm_tools.cli_studies`, ``tune`` is
:mod:`wheelarm_tools.cli_tune`. To add a subcommand, write ``_add_<name>(parser)`` (or
reuse ``cli_common.add_json``, ``cli_studies.add_out_json``) and ``cmd_<name>(args) ->
int`` and append a :class:`Command` to :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from wheelarm_bag.tool import OneLineParser, parse_args, run, stop_signals_raise
from wheelarm_control.errors import WheelarmError
from wheelarm_control.files import write_atomic, write_text_atomic
from wheelarm_control.metrics import EXIT_CODES_HELP
from wheelarm_control.params import ControllerParams, RobotParams

from . import preflight
from .cli_common import (
    Progress,
    add_duration,
    add_json,
    add_out,
    load_robot_controller,
    log,
    plan_outputs,
    print_json,
)
from .cli_drives import add_effects, add_plant, effects_of, plant_of
from .cli_studies import (
    add_limits,
    add_out_json,
    add_robustness,
    cmd_compare,
    cmd_limits,
    cmd_roa,
    cmd_robustness,
)
from .cli_trajopt import add_trajopt, cmd_trajopt
from .cli_tune import add_tune, cmd_tune
from .cli_worstcase import add_worstcase, cmd_worstcase
from .preflight import check_range

if TYPE_CHECKING:
    from wheelarm_control.controller_config import ControllerConfig
    from wheelarm_sim.closed_loop import SimResult

__all__ = ["COMMANDS", "Command", "build_parser", "fault_of", "main"]


# ------------------------------------------------------------------ stability


def cmd_stability(args: argparse.Namespace) -> int:
    """Proposition 1, Assumption 1, gamma and the boundary of E on the q3(0) axis."""
    from wheelarm_control import smc, stability

    robot, ctrl = load_robot_controller(args)
    sec = stability.section4(robot, ctrl)
    margins = stability.assumption1_margins(sec)
    boundary = [math.degrees(v) for v in stability.boundary_q3(robot, ctrl)]
    prop1 = smc.proposition1_margin(robot, ctrl.lambda2)
    if args.json:
        print_json(
            {
                "proposition1_margin": prop1,
                "assumption1": margins,
                "gamma": sec.gamma,
                "boundary_q3_deg": boundary,
            }
        )
        return 0
    ok = "holds" if prop1 > 0 and ctrl.lambda2 >= 2 else "FAILS"
    print(f"Proposition 1 (lambda2 = {ctrl.lambda2:g} >= 2, 2 lambda2 M22 - M11 - M13 > 0): {ok}")
    print(f"  margin 2 lambda2 M22 - M11 - M13 = {prop1:.6g} kg m^2")
    print("Assumption 1:")
    for name, margin in margins.items():
        flag = "ok  " if margin > 0 else "FAIL"
        print(f"  {flag} {stability.ASSUMPTION1[name]:<45} margin {margin:.6g}")
    print(f"gamma (Theorem 1) = {sec.gamma:.6g}")
    where = ", ".join(f"{b:.2f}" for b in boundary) or "none"
    print(f"initial state on the boundary of E at q3(0) [deg]: {where}")
    return 0


# ------------------------------------------------------------------ simulate


def _add_simulate(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--q3-0",
        type=float,
        default=-120.0,
        metavar="DEG",
        help="initial arm angle [deg] (default -120)",
    )
    p.add_argument("--c", type=float, default=1.0, help="tanh slope c [s/rad] (default 1)")
    p.add_argument(
        "--rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="controller rate [Hz], held between ticks; 0 = continuous (default 100)",
    )
    add_duration(p, 10.0, "simulated time")
    p.add_argument("--no-switch", action="store_true", help="SMC only, no switch to LQR")
    p.add_argument(
        "--physics",
        choices=("model", "mujoco", "mujoco_ideal"),
        default="model",
        help="the plant: RK4 of the model (default), MuJoCo on a floor with contacts, or "
        "MuJoCo where the model holds (docs/MUJOCO.md)",
    )
    add_plant(p)
    add_effects(p)
    add_out(p, "directory for the time series npz (default ./runs)", Path("runs"))
    add_json(p)


#: The plant's RK4 step in ``simulate`` [s].
SIMULATE_DT_S = 1e-3

#: Peak memory per recorded sample of one ``simulate`` run [bytes]: measured 0.88-0.97 kB
#: (the recorder's per-step arrays, then the stacked series and the surfaces), with room
#: for the npz written from them.
SIMULATE_BYTES_PER_SAMPLE = 1536


def simulate_bytes(duration_s: float, dt_s: float = SIMULATE_DT_S, record_every: int = 1) -> float:
    """Estimated peak memory of ``closed_loop.simulate`` for one run [bytes]."""
    return (math.floor(duration_s / dt_s / record_every) + 1) * SIMULATE_BYTES_PER_SAMPLE


def _check_simulate_args(args: argparse.Namespace) -> float | None:
    """Refuse out-of-range arguments before any work; return the rate (None: continuous)."""
    from wheelarm_sim import plant

    check_range("--q3-0", args.q3_0, -180.0, 0.0, unit="deg")
    check_range("--c", args.c, 0.0, lo_open=True, unit="s/rad")
    check_range("--duration", args.duration, 0.0, lo_open=True, unit="s")
    check_range("--rate", args.rate, 0.0, 1.0 / SIMULATE_DT_S, unit="Hz")
    try:
        plant.n_steps_of("--duration", args.duration, SIMULATE_DT_S)
    except WheelarmError:
        raise WheelarmError(
            f"--duration {args.duration:g}: must be a multiple of the {SIMULATE_DT_S * 1e3:g} ms "
            "plant step"
        ) from None
    if args.rate == 0:
        return None
    try:
        plant.steps_per_period(args.rate, SIMULATE_DT_S)
    except WheelarmError:
        raise WheelarmError(
            f"--rate {args.rate:g}: the period 1/rate must be a multiple of the "
            f"{SIMULATE_DT_S * 1e3:g} ms plant step (e.g. 1000, 500, 200, 100 Hz)"
        ) from None
    return args.rate


def fault_of(cfg: ControllerConfig, res: SimResult) -> tuple[float, str]:
    """When and why the run of a one-run :class:`SimResult` faulted; (nan, '') if it never did.

    The reason is the scalar mode machine's (:func:`wheelarm_control.supervisor.step`),
    asked again at the sample where the batched one faulted, from the mode before it.
    """
    from wheelarm_control import supervisor

    hits = np.flatnonzero(res.mode == int(supervisor.Mode.FAULT))
    if hits.size == 0:
        return math.nan, ""
    k = int(hits[0])
    before = supervisor.Mode(int(res.mode[k - 1])) if k else supervisor.Mode.SMC
    q2_ref = float(res.q[k, 1])
    if before == supervisor.Mode.LQR:
        q2_ref = float(res.q[int(np.flatnonzero(res.mode == int(before))[0]), 1])
    state = supervisor.SupervisorState(before, q2_ref, float(res.switch_time_s))
    x = (*res.q[k], *res.dq[k])
    out = supervisor.step(cfg, state, x, float(res.t[k]))
    return float(res.t[k] - res.t[0]), out.state.fault_reason or "the controller faulted"


def cmd_simulate(args: argparse.Namespace) -> int:
    """One transformation from (pi/2, 0, q3(0)); writes the time series, prints metrics.

    Ends with the verdict line; the exit code is the verdict's (0 only when upright).
    """
    from wheelarm_control import controller_config, metrics
    from wheelarm_sim import plant
    from wheelarm_sim.closed_loop import simulate

    rate = _check_simulate_args(args)
    robot, ctrl = load_robot_controller(args)
    ctrl = ctrl.replace(c=args.c, switch_enabled=not args.no_switch)
    cfg = controller_config.make_config(robot, ctrl)
    if args.physics != "model" and rate is None:
        raise WheelarmError("--rate 0 (continuous control): only with --physics model")
    name = f"simulate_q3_{args.q3_0:g}_c{args.c:g}_{args.rate:g}hz"
    name += "" if args.physics == "model" else f"_{args.physics}"
    name += "_smc.npz" if args.no_switch else ".npz"
    outputs = plan_outputs(args, name)
    preflight.check_memory(
        f"--duration {args.duration:g} s ({args.duration / SIMULATE_DT_S:.3g} samples)",
        simulate_bytes(args.duration),
    )
    x0 = plant.initial_state(math.radians(args.q3_0))
    plant_robot, effects = plant_of(args), effects_of(args)
    if args.physics != "model" and (plant_robot is not None or effects is not None):
        raise WheelarmError("--plant and the disturbance options: only with --physics model")
    if args.physics == "model":
        opts = plant.PlantOptions(robot=plant_robot) if plant_robot is not None else None
        res = simulate(
            cfg, x0, args.duration, dt_s=SIMULATE_DT_S, rate_hz=rate, plant=opts, effects=effects
        )
    else:
        res = _simulate_mujoco(cfg, x0, args.duration, rate, ideal=args.physics == "mujoco_ideal")
    finite = bool(np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.dq)))
    fault_t, fault_reason = fault_of(cfg, res)
    v = metrics.verdict(
        res.t,
        res.q,
        res.dq,
        fault_time_s=fault_t,
        fault_reason=fault_reason,
        clipped=int(np.count_nonzero(res.saturated)),
    )
    if not finite:  # the metrics need finite series: up to the last finite sample
        n_ok = int(
            np.argmin(np.all(np.isfinite(res.q), axis=1) & np.all(np.isfinite(res.dq), axis=1))
        )
        res = res._replace(
            **{f: getattr(res, f)[: max(n_ok, 1)] for f in ("t", "q", "dq", "u", "mode")}
        )
    m = metrics.transformation_metrics(res.t, res.q, res.dq, res.u, res.mode, r_m=robot.r)
    with outputs.writing():
        out = write_atomic(outputs.path(name), lambda fh: np.savez(fh, **res._asdict()))
    log(f"wrote {out}")
    if args.json:
        print_json(m.to_json() | {"settle_time_s": _num(m.settle_time_s), "verdict": v.to_json()})
        return v.exit_code
    j = m.to_json()
    switch = "none" if j["switch_time_s"] is None else f"{j['switch_time_s']:.2f} s"
    settle = "not upright" if math.isnan(m.settle_time_s) else f"from {m.settle_time_s:.2f} s"
    print(
        f"transformation from q3(0) = {args.q3_0:g} deg, c = {args.c:g}, "
        f"{'continuous' if rate is None else f'{args.rate:g} Hz'}, {args.duration:g} s"
    )
    print(f"  largest wheel angle  {j['max_wheel_angle_deg']:.1f} deg ({m.max_travel_m:.3f} m)")
    print(
        f"  peak currents        arm {m.peak_arm_current_a:.2f} A, "
        f"wheel {m.peak_wheel_current_a:.2f} A"
    )
    print(f"  switch to LQR        {switch}")
    print(f"  upright ({metrics.UPRIGHT.describe()})  {settle}")
    print(
        f"  final q1 {j['final_q1_deg']:.4f} deg, q3 {j['final_q3_deg']:.4f} deg, "
        f"dq2 {j['final_dq2_deg_s']:.4f} deg/s"
    )
    print(v.line())
    return v.exit_code


def _num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def _simulate_mujoco(
    cfg: ControllerConfig, x0: np.ndarray, duration_s: float, rate_hz: float, *, ideal: bool
) -> SimResult:
    """The run on the MuJoCo plant, the paper's drives and the controller's current limits."""
    try:
        from wheelarm_sim import mujoco_plant
    except ImportError as err:
        raise WheelarmError(f"--physics mujoco: needs the mujoco package: {err}") from None
    from wheelarm_sim.mjcf import MjcfOptions

    kw = {"timestep_s": SIMULATE_DT_S}
    opts = MjcfOptions.idealised(**kw) if ideal else MjcfOptions(**kw)
    return mujoco_plant.simulate(cfg, tuple(x0), duration_s, options=opts, rate_hz=rate_hz)


# ------------------------------------------------------------------ sweep


def cmd_sweep(args: argparse.Namespace) -> int:
    """Section V: 1801 runs, q3(0) from -180 to 0 deg; does (theta_g, dtheta_g) leave E?"""
    from wheelarm_sim import sweep

    robot, ctrl = load_robot_controller(args)
    cfg = sweep.section5_config(robot, ctrl)
    workers = max(1, min(2, os.cpu_count() or 1))
    res = sweep.sweep(cfg, workers=workers, progress=Progress("sweep"))
    c = res.counts()
    if args.json:
        print_json(c)
        return 0
    print(
        "Section V sweep: q3(0) = -180 ... 0 deg in 0.1 deg, 10 s each, SMC alone, "
        "ideal drives, 1 kHz RK4, 100 Hz controller"
    )
    print(f"  runs                       {c['runs']}")
    print(f"  start in E                 {c['start_in_e']}")
    print(f"  in E at some time          {c['entered_e']}")
    print(f"  left E after entering it   {c['left_e_after_entry']}")
    print(f"  wall time                  {c['wall_s']:.2f} s")
    return 0


# ------------------------------------------------------------------ plot


def _add_plot(p: argparse.ArgumentParser) -> None:
    add_out(p, "directory for the PNG figures (default ./runs/figures)", Path("runs/figures"))


def cmd_plot(args: argparse.Namespace) -> int:
    """Fig. 4 (E and two trajectories), Fig. 5 (c = 1 and 50), and the LQR-switch run."""
    robot, ctrl = load_robot_controller(args)
    outputs = plan_outputs(args, *PLOT_FILES)
    with outputs.writing():
        figures = _plot(outputs, robot, ctrl)
    for f in figures:
        log(f"wrote {f}")
    return 0


#: The figures of ``wheelarm plot``.
PLOT_FILES = ("fig4_region_e.png", "fig5_transformation.png", "fig6_switch.png")


def _plot(outputs: preflight.OutputPlan, robot: RobotParams, ctrl: ControllerParams) -> list[Path]:
    from wheelarm_control import controller_config, stability
    from wheelarm_sim import plant
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.sweep import section5_config

    from . import plots

    sec = stability.section4(robot, ctrl)
    ideal = section5_config(robot, ctrl)
    q30 = np.radians([-76.7, 0.0])
    r4 = simulate(ideal, plant.initial_state(q30), 10.0)
    fig4 = plots.plot_region_e(
        sec,
        [(f"q3(0) = {d:g} deg", r4.theta_g[i], r4.dtheta_g[i]) for i, d in enumerate([-76.7, 0])],
        outputs.path("fig4_region_e.png"),
    )
    x0 = plant.initial_state(math.radians(-120.0))
    runs = []
    for c in (1.0, 50.0):
        cfg = section5_config(robot, ctrl.replace(c=c))
        runs.append((f"c = {c:g}", simulate(cfg, x0, 10.0)))
    fig5 = plots.plot_transformation(
        runs,
        outputs.path("fig5_transformation.png"),
        title="Fig. 5: SMC alone from q3(0) = -120 deg (simulation, 100 Hz controller)",
    )
    cfg = controller_config.make_config(robot, ctrl.replace(c=1.0, switch_enabled=True))
    fig6 = plots.plot_transformation(
        [("c = 1, switch to LQR", simulate(cfg, x0, 10.0))],
        outputs.path("fig6_switch.png"),
        title="As on the robot (Fig. 6): SMC then LQR, current limits, from q3(0) = -120 deg",
    )
    return [fig4, fig5, fig6]


# ------------------------------------------------------------------ mjcf


def _add_mjcf(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", type=Path, required=True, metavar="FILE", help="the MJCF file to write (.xml)"
    )
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.add_argument(
        "--drives",
        choices=("paper", "physical"),
        default="paper",
        help="E of Eq. (1) as printed, or each motor between the parts it joins (default paper)",
    )
    p.add_argument(
        "--rolling",
        choices=("contact", "constraint"),
        default="contact",
        help="rear wheels on the floor with friction, or exact rolling (default contact)",
    )
    p.add_argument(
        "--no-body-contact", action="store_true", help="the body never touches the floor"
    )
    p.add_argument(
        "--no-front-contact", action="store_true", help="the front wheels never touch the floor"
    )
    p.add_argument(
        "--friction", type=float, default=1.0, metavar="MU", help="wheel friction (default 1)"
    )
    p.add_argument(
        "--body-friction",
        type=float,
        default=None,
        metavar="MU",
        help="the body's friction on the floor (default: --friction; 0 = a free skid)",
    )


def cmd_mjcf(args: argparse.Namespace) -> int:
    """The robot as MuJoCo MJCF (docs/MUJOCO.md); the current limits of --controller."""
    from wheelarm_sim.mjcf import MjcfOptions, robot_mjcf

    check_range("--friction", args.friction, 0.0, lo_open=True)
    if args.body_friction is not None:
        check_range("--body-friction", args.body_friction, 0.0)
    robot, ctrl = load_robot_controller(args)
    options = MjcfOptions.from_controller(
        ctrl,
        drives=args.drives,
        rolling=args.rolling,
        body_contact=not args.no_body_contact,
        front_contact=not args.no_front_contact,
        friction=args.friction,
        body_friction=args.body_friction,
    )
    text = robot_mjcf(robot, options)
    out = Path(args.out)
    outputs = preflight.plan_outputs(out.parent, [out.name], force=args.force)
    with outputs.writing():
        path = write_text_atomic(outputs.path(out.name), text)
    log(f"wrote {path}")
    return 0


# ------------------------------------------------------------------ parser, main


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, one-line help, argument adder and handler."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    handler: Callable[[argparse.Namespace], int]
    epilog: str = ""


COMMANDS: list[Command] = [
    Command("stability", "Proposition 1, Assumption 1, gamma, E on q3(0)", add_json, cmd_stability),
    Command(
        "simulate",
        "one transformation; time series, metrics and the verdict",
        _add_simulate,
        cmd_simulate,
        "The last line is the verdict: 'verdict: upright at T s' or 'verdict: fell / fault "
        "/ over-current / not upright at T s: <reason>'; --json puts it under 'verdict'. "
        + EXIT_CODES_HELP
        + ".",
    ),
    Command("sweep", "Section V: 1801 runs, does any leave E?", add_json, cmd_sweep),
    Command("plot", "Fig. 4 and Fig. 5 as PNG", _add_plot, cmd_plot),
    Command("robustness", "Monte Carlo: mismatch, noise, q3(0)", add_robustness, cmd_robustness),
    Command("compare", "Fig. 7: wheel travel, SMC vs baseline", add_out_json, cmd_compare),
    Command("roa", "region of attraction vs E", add_out_json, cmd_roa),
    Command("limits", "the 1801 starts under the current limits", add_limits, cmd_limits),
    Command("tune", "search the design for the best Monte Carlo outcome", add_tune, cmd_tune),
    Command("worstcase", "the worst point of the mismatch box", add_worstcase, cmd_worstcase),
    Command("trajopt", "optimal control: a way up within the limits?", add_trajopt, cmd_trajopt),
    Command("mjcf", "the robot as MuJoCo MJCF (XML)", _add_mjcf, cmd_mjcf),
]


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser with one subparser per entry of :data:`COMMANDS`."""
    common = OneLineParser(add_help=False)
    for name in ("robot", "controller"):  # read by _load
        common.add_argument(
            f"--{name}",
            type=Path,
            metavar="PATH",
            help=f"{name} parameters YAML (default: config/{name}.yaml)",
        )
    parser = OneLineParser(
        prog="wheelarm",
        description="Transformation of a wheel-arm robot to the inverted pendulum mode: "
        "analysis, simulation and figures (Fukushima, Muro, Matsuno 2015).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="<command>")
    for c in COMMANDS:
        p = sub.add_parser(
            c.name, help=c.help, description=c.help, epilog=c.epilog or None, parents=[common]
        )
        c.add_arguments(p)
        p.set_defaults(handler=c.handler)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``wheelarm``; return the exit code (0 ok, 1 error, 2 usage; ``simulate``: its
    verdict's, :data:`wheelarm_control.metrics.EXIT_CODES`).

    Every error is one line on stderr, ``wheelarm <command>: error: ...``
    (``wheelarm_bag.tool.run``; ``WHEELARM_DEBUG=1`` shows the traceback of an
    internal error).
    """
    args = parse_args(build_parser(), argv)
    if isinstance(args, int):  # a usage error or --help
        return args
    with stop_signals_raise():  # a stopped study ends its workers (with blocks close)
        return run(f"wheelarm {args.command}", lambda: args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
