"""Offline re-run: a bag's recorded sensor stream through the controller core.

``rerun BAG [--set lambda1=3 --set k1=4 ...] [--closed-loop] [--json]``

It prints a few lines (deterministic or not, the switch times, the what-if, the
closed loop); ``--json`` prints every number as one JSON object.

The node's own tick (:func:`wheelarm_control.tick.tick`: start-up gating, the
estimator, the mode machine) runs once per recorded ``controller/state``
tick, on the latest sensor sample whose stamp is at or before the tick (in
lockstep the simulator publishes a period's samples before the ``/clock`` that
fires the tick). Two checks of determinism:

* ``supervisor``: the recorded estimate ``x`` of each tick through ``supervisor.step``
  must give the recorded command exactly (to rounding);
* ``pipeline``: the recorded sensors through estimator and supervisor must give the
  recorded commands within a tolerance (a sample that reached the node after its
  tick makes one tick differ).

With ``--set`` the same data is run with other parameters and the difference of the
commands is reported. That is an *open-loop* what-if: the sensor data are what the
plant did under the *recorded* commands, so the new commands are never applied and
the plant's response does not change; the numbers say what the new gains would
have commanded along the old trajectory (valid only near it). ``--closed-loop``
adds the answer to "what would the robot have done": ``closed_loop.simulate`` from the
run's initial state with the old and the new parameters.

Errors are one line on stderr (``rerun: error: ...``) and exit 1, usage errors exit 2
(:mod:`wheelarm_bag.tool`): a missing or unreadable bag, a bag without the topics a
re-run needs, a ``--set`` with an unknown key or a value its rule refuses. It writes
nothing but its result on stdout.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import re
import sys
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from wheelarm_control.controller_config import ControllerConfig, make_config
from wheelarm_control.conventions import JointMap
from wheelarm_control.node_params import sensor_setup
from wheelarm_control.param_schema import CONTROLLER_KEYS
from wheelarm_control.sensor_decoding import SensorSetup, decode_sensor
from wheelarm_control.supervisor import Mode, initial_state
from wheelarm_control.supervisor import step as supervisor_step
from wheelarm_control.tick import Samples, TickConfig, initial_tick_state, tick, tick_config

from .errors import BagError
from .series import BagRun, SensorStream, StateSeries, load_run, run_params, run_robot
from .tool import OneLineParser, parse_args, run

PROG = "rerun"


class RerunResult(NamedTuple):
    """Commands of the controller core re-run on recorded sensors, one row per tick."""

    stamp_ns: np.ndarray  # (T,) tick times [ns]
    u: np.ndarray  # (T, 2) [A]
    mode: np.ndarray  # (T,)
    x: np.ndarray  # (T, 6) estimate
    s: np.ndarray  # (T, 2)
    switch_time_s: float  # nan if no switch


def _latest(stamps: np.ndarray, ticks: np.ndarray) -> np.ndarray:
    """Index of the last sample with stamp <= tick (-1 if none), per tick."""
    return np.searchsorted(stamps, ticks, side="right") - 1


def rerun(
    tc: TickConfig,
    setup: SensorSetup,
    sensors: SensorStream,
    tick_ns: np.ndarray,
    epoch_ns: int,
) -> RerunResult:
    """Run the node's decoding and tick (:func:`wheelarm_control.tick.tick`) on the
    recorded sensors.

    Parameters
    ----------
    tc : TickConfig
        As the node builds it (``tick_config(cfg, setup.use_encoder_velocities)``).
    setup : SensorSetup
        The run's sensor setup (:func:`wheelarm_control.node_params.sensor_setup`).
    sensors : SensorStream
        The recorded messages in stamp order.
    tick_ns : ndarray (T,), ns
        Tick times (the recorded ``controller/state`` stamps).
    epoch_ns : int
        The controller's time origin (its first tick) [ns].

    Returns
    -------
    RerunResult
        Before each tick, the messages stamped at or before it go through
        :func:`wheelarm_control.sensor_decoding.decode_sensor` (the node's checks and
        conventions), received at that tick. Ticks before every sensor has a sample
        are IDLE with zero current, as in the node. Stale-sensor faults are not
        re-checked (receive times at the node are not in the bag): a sensor's last
        sample counts as received at every tick that uses it.
    """
    fed = _latest(sensors.stamp_ns, tick_ns) + 1  # messages [0, fed[k]) by tick k
    n = tick_ns.size
    u = np.zeros((n, 2))
    mode = np.zeros(n, dtype=np.int64)
    xs = np.full((n, 6), np.nan)
    s = np.full((n, 2), np.nan)
    state = initial_tick_state(epoch_ns)
    samples = Samples()
    joints = JointMap(setup.joint_names)
    i = 0
    for k in range(n):
        now = int(tick_ns[k])
        for j in range(i, int(fed[k])):
            topic = sensors.topic[j]
            bad = decode_sensor(setup, tc, joints, samples, topic, sensors.msgs[j], now)
            if bad:
                samples.refuse(f"{topic}: {bad}")
        i = max(i, int(fed[k]))
        for attr in ("imu_rx_ns", "gyro_rx_ns", "joint_rx_ns"):
            if getattr(samples, attr) is not None:
                setattr(samples, attr, now)
        was_fault = state.sup.mode == Mode.FAULT
        out = tick(tc, samples, state, now)
        state = out.state
        mode[k] = int(out.mode)
        if not was_fault and out.mode != Mode.IDLE:  # this tick made an estimate
            xs[k] = out.x
        u[k] = out.u_a
        s[k] = (out.s1, out.s2)
    return RerunResult(tick_ns, u, mode, xs, s, state.sup.switch_time_s)


def supervisor_replay(cfg: ControllerConfig, state: StateSeries) -> np.ndarray:
    """Commands of ``supervisor.step`` on the recorded estimates (T, 2) (IDLE ticks: 0)."""
    u = np.zeros_like(state.u)
    sup = initial_state()
    epoch = int(state.stamp_ns[0])
    for k in range(state.stamp_ns.size):
        if state.mode[k] == int(Mode.IDLE):
            continue
        if sup.mode == Mode.FAULT:
            continue
        out = supervisor_step(
            cfg,
            sup,
            tuple(state.q[k]) + tuple(state.dq[k]),
            (int(state.stamp_ns[k]) - epoch) * 1e-9,
        )
        sup = out.state
        if sup.mode != Mode.FAULT:
            u[k] = out.u_a
    return u


def compare_commands(
    u_a: np.ndarray, u_b: np.ndarray, mode_a: np.ndarray, mode_b: np.ndarray
) -> dict[str, Any]:
    """Differences of two command series: max and RMS |du| per motor, mode agreement."""
    du = np.abs(u_a - u_b)
    return {
        "ticks": int(du.shape[0]),
        "max_abs_du_arm_a": float(du[:, 0].max(initial=0.0)),
        "max_abs_du_wheel_a": float(du[:, 1].max(initial=0.0)),
        "rms_du_arm_a": float(np.sqrt(np.mean(du[:, 0] ** 2))) if du.size else 0.0,
        "rms_du_wheel_a": float(np.sqrt(np.mean(du[:, 1] ** 2))) if du.size else 0.0,
        "ticks_differing": int(np.count_nonzero(np.any(du > 1e-9, axis=1))),
        "mode_agreement": float(np.mean(mode_a == mode_b)) if mode_a.size else 1.0,
    }


def _switch_time(state_switch: np.ndarray) -> float | None:
    finite = state_switch[np.isfinite(state_switch)]
    return float(finite[0]) if finite.size else None


def _nan_none(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


#: A number as YAML 1.2 (the core schema) reads it. PyYAML follows YAML 1.1, whose float
#: needs a dot, so ``1e4`` would be the string "1e4" and ``c=1e4`` a type error.
_YAML12_INT = re.compile(r"[-+]?[0-9]+")
_YAML12_FLOAT = re.compile(
    r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN)"
)


def _yaml12_number(v: Any) -> Any:
    """A string that YAML 1.2 reads as a number, as that number (lists element-wise)."""
    if isinstance(v, list):
        return [_yaml12_number(x) for x in v]
    if not isinstance(v, str):
        return v
    text = v.strip()
    if _YAML12_INT.fullmatch(text):
        return int(text)
    if _YAML12_FLOAT.fullmatch(text):
        special = "inf" in text.lower() or "nan" in text.lower()
        return float(text.replace(".", "", 1) if special else text)  # ".inf" -> "inf"
    return v


def parse_value(text: str) -> Any:
    """A ``--set`` value: a YAML scalar or list, numbers read as YAML 1.2 reads them.

    Raises
    ------
    yaml.YAMLError
        Not valid YAML.
    """
    return _yaml12_number(yaml.safe_load(text))


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["lambda1=3", "c=1e4"]`` -> {"lambda1": 3, "c": 10000.0}.

    Values are YAML, with YAML 1.2's numbers (:func:`parse_value`). An unknown key is
    refused with the nearest known one (``lamda1``: did you mean 'lambda1'?).
    """
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise BagError(f"--set {item!r}: expected KEY=VALUE, e.g. lambda1=3")
        if key not in CONTROLLER_KEYS:
            near = difflib.get_close_matches(key, CONTROLLER_KEYS, n=1)
            hint = (
                f"did you mean '{near[0]}'?"
                if near
                else f"expected KEY=VALUE with KEY one of {', '.join(CONTROLLER_KEYS)}"
            )
            raise BagError(f"--set {item!r}: {key!r} is not a controller parameter; {hint}")
        try:
            out[key] = parse_value(value)
        except yaml.YAMLError:
            raise BagError(f"--set {item!r}: the value is not a YAML scalar or list") from None
    return out


def analyse(run: BagRun, changes: dict[str, Any], closed_loop: bool = False) -> dict[str, Any]:
    """Determinism check and (with ``changes``) the what-if of a run; a JSON-able dict."""
    if run.state is None or run.sensors is None:
        raise BagError(
            "the bag needs controller/state, imu/data and joint_states (and gyro/data "
            "unless rate_from_imu) for a re-run"
        )
    if "gyro/data" not in run.sensors.topic and not run_params(run)[1].get("rate_from_imu"):
        raise BagError("the bag has no gyro/data, and the run's rate_from_imu is false")
    robot = run_robot(run)
    ctrl, node = run_params(run)
    setup = sensor_setup(node)  # the robot's sensors as the node decoded them
    cfg = make_config(robot, ctrl)
    new_ctrl = ctrl.replace(**changes) if changes else ctrl  # a refused value: before any work
    state = run.state
    live = state.mode != int(Mode.IDLE)
    epoch = int(state.stamp_ns[0])
    use_vel = setup.use_encoder_velocities
    tc = tick_config(cfg, use_encoder_velocities=use_vel)
    base = rerun(tc, setup, run.sensors, state.stamp_ns, epoch)
    out: dict[str, Any] = {
        "supervisor": compare_commands(
            supervisor_replay(cfg, state)[live], state.u[live], state.mode[live], state.mode[live]
        ),
        "pipeline": compare_commands(
            base.u[live], state.u[live], base.mode[live], state.mode[live]
        ),
        "recorded_switch_time_s": _switch_time(state.switch_time_s),
        "rerun_switch_time_s": _nan_none(base.switch_time_s),
    }
    if changes:
        new_tc = tick_config(make_config(robot, new_ctrl), use_encoder_velocities=use_vel)
        new = rerun(new_tc, setup, run.sensors, state.stamp_ns, epoch)
        diff = compare_commands(new.u[live], base.u[live], new.mode[live], base.mode[live])
        diff["changes"] = changes
        diff["switch_time_s"] = _nan_none(new.switch_time_s)
        diff["s1_rms_rad_s"] = {
            "recorded_gains": float(np.sqrt(np.nanmean(base.s[live, 0] ** 2))),
            "new_gains": float(np.sqrt(np.nanmean(new.s[live, 0] ** 2))),
        }
        diff["note"] = (
            "open loop: the new commands were computed on the sensor data the plant produced "
            "under the recorded commands and were never applied, so the plant's response is "
            "unchanged; they show what the new gains would have commanded along the old "
            "trajectory. Use --closed-loop (a simulation) for the response to the new gains."
        )
        out["what_if"] = diff
        if closed_loop:
            out["closed_loop"] = _closed_loop(run, cfg, make_config(robot, new_ctrl), robot.r)
    return out


def _closed_loop(
    run: BagRun, cfg_old: ControllerConfig, cfg_new: ControllerConfig, r_m: float
) -> dict[str, Any]:
    """closed_loop.simulate from the run's initial state with the old and the new config."""
    from wheelarm_control.metrics import transformation_metrics
    from wheelarm_sim.closed_loop import simulate

    if run.true is not None:
        x0 = np.concatenate([run.true.q[0], run.true.dq[0]])
    else:
        x0 = np.concatenate([run.state.q[0], np.zeros(3)])
    duration = max(1.0, round(float(run.state.t[-1] - run.state.t[0]), 2))
    res = {}
    for name, cfg in (("recorded_gains", cfg_old), ("new_gains", cfg_new)):
        sim = simulate(cfg, x0, duration, rate_hz=cfg.ctrl.rate_hz, record_every=10)
        res[name] = transformation_metrics(sim.t, sim.q, sim.dq, sim.u, sim.mode, r_m=r_m).to_json()
    res["x0"] = [float(v) for v in x0]
    res["duration_s"] = duration
    return res


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog=PROG, description="Re-run a bag's sensors through the controller core.")
    p.add_argument("bag", type=Path)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="changed controller parameter",
    )
    p.add_argument("--closed-loop", action="store_true", help="also simulate old vs new gains")
    p.add_argument("--tolerance-a", type=float, default=1e-6, help="pipeline check: max |du| [A]")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (default: a short summary)"
    )
    args = parse_args(p, argv)
    if isinstance(args, int):  # a usage error or --help
        return args
    return run(PROG, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.tolerance_a) and args.tolerance_a >= 0):
        raise BagError(f"--tolerance-a {args.tolerance_a:g}: must be a finite number >= 0 A")
    changes = parse_set(args.set)  # before the bag is read: a typo costs nothing
    result = analyse(load_run(args.bag), changes, args.closed_loop)
    pipe = result["pipeline"]
    result["deterministic"] = (
        max(pipe["max_abs_du_arm_a"], pipe["max_abs_du_wheel_a"]) <= args.tolerance_a
    )
    if args.json:
        print(json.dumps(result))
    else:
        print("\n".join(summary_lines(result, args.tolerance_a)))
    return 0


def _s(v: float | None) -> str:
    return "none" if v is None else f"{v:.2f} s"


def _du(c: dict[str, Any]) -> str:
    return f"max |du| arm {c['max_abs_du_arm_a']:.3g} A, wheel {c['max_abs_du_wheel_a']:.3g} A"


def summary_lines(result: dict[str, Any], tolerance_a: float) -> list[str]:
    """The result of :func:`analyse` for a person: a few lines (``--json`` has it all)."""
    pipe, sup = result["pipeline"], result["supervisor"]
    verdict = "yes" if result["deterministic"] else "NO"
    lines = [
        f"deterministic: {verdict} (recorded sensors -> commands: {_du(pipe)} over "
        f"{pipe['ticks']} ticks, tolerance {tolerance_a:g} A; recorded estimate -> "
        f"command: {_du(sup)})",
        f"switch to LQR: recorded {_s(result['recorded_switch_time_s'])}, "
        f"re-run {_s(result['rerun_switch_time_s'])}",
    ]
    if (w := result.get("what_if")) is not None:
        changes = ", ".join(f"{k}={v}" for k, v in w["changes"].items())
        rms = w["s1_rms_rad_s"]
        lines += [
            f"what-if {changes} (open loop, along the recorded trajectory): {_du(w)}, "
            f"{w['ticks_differing']} of {w['ticks']} ticks differ, "
            f"switch {_s(w['switch_time_s'])}, "
            f"rms s1 {rms['recorded_gains']:.3g} -> {rms['new_gains']:.3g} rad/s",
        ]
    if (c := result.get("closed_loop")) is not None:
        for name in ("recorded_gains", "new_gains"):
            m = c[name]
            lines.append(
                f"closed loop ({name.replace('_', ' ')}, simulated {c['duration_s']:g} s): "
                f"largest wheel angle {m['max_wheel_angle_deg']:.1f} deg, peak arm / wheel "
                f"{m['peak_arm_current_a']:.2f} / {m['peak_wheel_current_a']:.2f} A, "
                f"switch {_s(m['switch_time_s'])}"
            )
    lines.append("(--json prints every number)")
    return lines


if __name__ == "__main__":
    sys.exit(main())
