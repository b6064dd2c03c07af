"""The controller node's parameters: names, defaults, descriptions, and the runtime.

:func:`build_runtime` validates one complete set of parameter values (the math keys
through :class:`~wheelarm_control.params.ControllerParams`, the node's own keys
here) and precomputes everything the tick reads, as one :class:`Runtime` that the
node swaps whole. No ROS import: the node declares what this module lists.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from . import stability
from .controller_config import ControllerConfig, make_config
from .conventions import ImuMount
from .effort import (
    COMMAND_INTERFACES,
    DEFAULT_COMMAND_JOINTS,
    EffortMap,
    check_command_interface,
    check_command_joints,
)
from .errors import ParamError
from .param_schema import (
    CONTROLLER_KEYS,
    CONTROLLER_SCHEMA,
    ParamSpec,
    check_drive_limits,
    check_value,
    name_pair,
)
from .params import ControllerParams, RobotParams, load_robot_params, params_file_sections
from .sensor_decoding import SensorSetup
from .share import config_file
from .tick import TickConfig, tick_config

__all__ = [
    "B_COND_MAX",
    "B_SIGMA_MIN",
    "DESCRIPTIONS",
    "NODE_DEFAULTS",
    "NODE_SCHEMA",
    "READ_ONLY",
    "SCHEMA",
    "Runtime",
    "all_defaults",
    "build_runtime",
    "check_input_matrix",
    "coerce_integers",
    "design_lines",
    "node_key_matches",
    "one_line",
    "override_problem",
    "params_file_warning",
    "params_files",
    "plain",
    "sensor_setup",
    "unknown_parameter_warning",
]

#: The node's own parameters (the math keys are param_schema.CONTROLLER_SCHEMA): one row each.
NODE_SCHEMA: dict[str, ParamSpec] = {
    "robot_params_file": ParamSpec(
        "", "robot YAML (17 keys, SI); empty = config/robot.yaml of the package"
    ),
    "autostart": ParamSpec(True, "configure and activate at start-up"),
    "wheel_joints": ParamSpec(
        ["wheel_left", "wheel_right"],
        "[left, right] wheel joint names in joint_states (angle rel. to the body)",
    ),
    "arm_joints": ParamSpec(
        ["arm_left", "arm_right"],
        "[left, right] arm joint names in joint_states (q3, rel. to the body)",
    ),
    "command_interface": ParamSpec(
        COMMAND_INTERFACES[0],
        "motor_command (wheelarm_msgs/MotorCommand, currents [A]) or effort "
        "(std_msgs/Float64MultiArray on effort_controller/commands, joint efforts [N m], "
        "tau = n Kt i per joint)",
        read_only=True,
    ),
    "rate_from_imu": ParamSpec(
        False,
        "take dq1 from imu/data's angular_velocity (one combined IMU); no gyro/data",
        read_only=True,
    ),
    "imu_mount_rpy_deg": ParamSpec(
        [0.0, 0.0, 0.0],
        "roll, pitch, yaw of the IMU frame in base_link [deg] (as a URDF joint's rpy)",
        lo=-360.0,
        hi=360.0,
    ),
    "imu_frame_id": ParamSpec("", "the frame_id imu/data must carry; empty = any (not checked)"),
    "use_encoder_velocities": ParamSpec(
        False,
        "dq2, dq3 from joint_states velocities when present (else difference quotients)",
    ),
    "command_joints": ParamSpec(
        list(DEFAULT_COMMAND_JOINTS),
        "order of the 4 joint efforts of an effort command (each wheel and arm "
        "joint once; = the JointGroupEffortController's joints)",
    ),
}

#: Every parameter of the node: its own, then the math keys (one row each).
SCHEMA: dict[str, ParamSpec] = {**NODE_SCHEMA, **CONTROLLER_SCHEMA}

#: Node-only parameters and their defaults (the math keys come from ControllerParams).
NODE_DEFAULTS: dict[str, Any] = {k: s.default for k, s in NODE_SCHEMA.items()}

#: ``ros2 param describe`` text of each parameter (meaning, unit, range and its reasons).
DESCRIPTIONS: dict[str, str] = {k: s.describe() for k, s in SCHEMA.items()}

#: Parameters that cannot change while the node runs.
READ_ONLY = frozenset(k for k, s in SCHEMA.items() if s.read_only)


# ------------------------------------------------------------------ the runtime config


@dataclass(frozen=True, slots=True, eq=False)
class Runtime:
    """One consistent set of everything the callbacks and the tick read (swapped whole).

    Attributes
    ----------
    cfg : ControllerConfig
        Gains (LQR solved here, never in the tick) and limits.
    tick : TickConfig
        What the tick reads: cfg, the period and the sensor timeout [ns], the filter.
    robot_file : str
        The robot YAML it was built from.
    joint_names : tuple of 4 str
        In the slots of :data:`wheelarm_control.conventions.JOINT_SLOTS`.
    gamma : float
        Theorem 1's gamma (NaN if Assumption 1 cannot be evaluated).
    assumption1 : dict[str, float]
        Margins of Assumption 1 (each must be > 0).
    command_interface : str
        ``motor_command`` or ``effort`` (:data:`wheelarm_control.effort.COMMAND_INTERFACES`).
    effort : EffortMap
        Currents -> joint efforts in ``command_joints`` order (on ``effort``; on
        ``motor_command`` unused, in the order of the joint names).
    sensors : SensorSetup
        How the sensors are decoded (:mod:`wheelarm_control.sensor_decoding`).
    """

    cfg: ControllerConfig
    tick: TickConfig
    robot_file: str
    joint_names: tuple[str, str, str, str]
    gamma: float
    assumption1: dict[str, float]
    command_interface: str
    effort: EffortMap
    sensors: SensorSetup


_robot_cache: dict[tuple[str, float], RobotParams] = {}


def _load_robot(path: str) -> RobotParams:
    """load_robot_params with a cache keyed by path and modification time."""
    try:
        mtime = os.stat(path).st_mtime
    except OSError as err:
        raise ParamError(f"controller.robot_params_file = {path!r}: {err.strerror}") from None
    key = (path, mtime)
    if key not in _robot_cache:
        _robot_cache[key] = load_robot_params(path)
    return _robot_cache[key]


def _make_config(robot: RobotParams, ctrl: ControllerParams) -> ControllerConfig:
    """make_config, with a Riccati equation that has no solution as a ParamError."""
    try:
        return make_config(robot, ctrl)
    except (np.linalg.LinAlgError, ValueError) as err:
        if isinstance(err, ParamError):
            raise
        raise ParamError(
            f"controller.q_lq = {list(ctrl.q_lq)!r}, r_lq = {list(ctrl.r_lq)!r}: the LQR "
            f"Riccati equation (28) has no stabilising solution ({one_line(str(err))})"
        ) from None


#: Largest condition number of B (Eq. 10) at q = 0 that configure accepts: beyond it
#: u = B^-1 (...) loses more than half of a double's 16 digits, and the relative
#: det B bound of the tick (DET_B_MIN_REL of det B at q = 0) means nothing. The
#: reference robot has about 30.
B_COND_MAX = 1e8
#: Smallest singular value of B at q = 0 that configure accepts [rad/s^2 per A]: a
#: B this small turns every command into the current limit. The reference robot's is
#: about 0.7, six orders of magnitude above.
B_SIGMA_MIN = 1e-6


def check_input_matrix(robot: RobotParams, ctrl: ControllerParams, robot_file: str) -> None:
    """Refuse drive constants (n1, Kt1, n2, Kt2) that make B of Eq. (10) singular at q = 0.

    Raises
    ------
    ParamError
        Naming the robot file, n Kt of each drive and the condition number.
    """
    from .smc import smc_terms

    with np.errstate(all="ignore"):
        terms = smc_terms(robot, ctrl, np.zeros(6))
        b_mat, det = np.asarray(terms.B), float(terms.det_B)
        finite = bool(np.all(np.isfinite(b_mat)))
        sigma = np.linalg.svd(b_mat, compute_uv=False) if finite else np.array([0.0, 0.0])
    cond = float(sigma[0] / sigma[-1]) if sigma[-1] > 0.0 else math.inf
    if math.isfinite(det) and det != 0.0 and cond <= B_COND_MAX and sigma[-1] >= B_SIGMA_MIN:
        return
    raise ParamError(
        f"robot {robot_file}: the drive constants (n1 Kt1 = {robot.n1 * robot.Kt1:.3g}, "
        f"n2 Kt2 = {robot.n2 * robot.Kt2:.3g} N m/A) make B of Eq. (10) singular at q = 0 "
        f"(det B = {det:.3g}, condition number {cond:.3g} (at most {B_COND_MAX:g}), "
        f"smallest singular value {float(sigma[-1]):.3g} (at least {B_SIGMA_MIN:g})): "
        "check n1, n2, Kt1, Kt2 and their units"
    )


def build_runtime(values: dict[str, Any]) -> Runtime:
    """Validate a complete set of the node's parameter values and precompute the gains.

    Parameters
    ----------
    values : dict
        Every key of :data:`CONTROLLER_KEYS` and :data:`NODE_DEFAULTS`.

    Returns
    -------
    Runtime

    Raises
    ------
    ParamError
        Naming the key, the value and the rule (Proposition 1, a sign, a size, a name).
    """
    ctrl = ControllerParams.from_mapping({k: plain(values[k]) for k in CONTROLLER_KEYS})
    robot_file = str(values["robot_params_file"]) or str(config_file("robot.yaml"))
    robot = _load_robot(robot_file)
    check_drive_limits(ctrl)
    check_input_matrix(robot, ctrl, robot_file)
    cfg = _make_config(robot, ctrl)
    sensors = sensor_setup(values)
    names = sensors.joint_names
    wheels, arms = names[:2], names[2:]
    if not isinstance(values["autostart"], bool):
        raise ParamError(f"controller.autostart = {values['autostart']!r}: must be a bool")
    interface = check_command_interface("controller", values["command_interface"])
    # command_joints: 4 distinct names on either interface; on effort each configured
    # joint once; a motor_command node with renamed joints may keep the default names
    joints = check_command_joints("controller", plain(values["command_joints"]), interface, names)
    order = joints if interface == "effort" else names
    effort = EffortMap.make(robot, order, wheels, arms)
    sec = stability.section4(robot, ctrl)
    return Runtime(
        cfg=cfg,
        tick=tick_config(cfg, use_encoder_velocities=sensors.use_encoder_velocities),
        robot_file=robot_file,
        joint_names=names,  # type: ignore[arg-type]
        gamma=sec.gamma,
        assumption1=stability.assumption1_margins(sec),
        command_interface=interface,
        effort=effort,
        sensors=sensors,
    )


def sensor_setup(values: Mapping[str, Any]) -> SensorSetup:
    """The sensor setup of the node's parameter values (the node's keys of
    :data:`NODE_SCHEMA` that decoding reads); ParamError naming a bad one."""
    wheels = name_pair("controller", "wheel_joints", values["wheel_joints"])
    arms = name_pair("controller", "arm_joints", values["arm_joints"])
    names = (*wheels, *arms)
    if len(set(names)) != 4:
        raise ParamError(
            f"controller.wheel_joints/arm_joints = {list(names)!r}: the 4 names must differ"
        )
    return SensorSetup(
        joint_names=names,  # type: ignore[arg-type]
        imu_mount=ImuMount(*(math.radians(v) for v in _rpy(values["imu_mount_rpy_deg"]))),
        rate_from_imu=_flag("rate_from_imu", values),
        imu_frame_id=_text("imu_frame_id", values),
        use_encoder_velocities=_flag("use_encoder_velocities", values),
    )


def _flag(key: str, values: Mapping[str, Any]) -> bool:
    if not isinstance(values[key], bool):
        raise ParamError(f"controller.{key} = {values[key]!r}: must be a bool")
    return values[key]


def _text(key: str, values: Mapping[str, Any]) -> str:
    if not isinstance(values[key], str):
        raise ParamError(f"controller.{key} = {values[key]!r}: must be a string")
    return values[key]


def _rpy(value: Any) -> tuple[float, float, float]:
    spec = NODE_SCHEMA["imu_mount_rpy_deg"]
    return tuple(check_value("controller", "imu_mount_rpy_deg", spec, plain(value)))


def plain(value: Any) -> Any:
    """A parameter value as plain Python (arrays become lists)."""
    if isinstance(value, str | bytes | bool | int | float) or value is None:
        return value
    return list(value)


def all_defaults() -> dict[str, Any]:
    """Every parameter of the node with its default (node keys, then the math keys)."""
    out: dict[str, Any] = dict(NODE_DEFAULTS)
    out.update(ControllerParams.defaults().to_mapping())
    return out


def design_lines(rt: Runtime) -> list[tuple[bool, str]]:
    """What configure logs: the gains, Proposition 1, Assumption 1 (False = a warning), gamma."""
    ctrl = rt.cfg.ctrl
    bad = [k for k, v in rt.assumption1.items() if not v > 0.0]
    margins = ", ".join(f"{k} {v:.4g}" for k, v in rt.assumption1.items())
    return [
        (
            True,
            f"robot {rt.robot_file}; lambda = ({ctrl.lambda1:g}, {ctrl.lambda2:g}, "
            f"{ctrl.lambda3:g}), K = ({ctrl.k1:g}, {ctrl.k2:g}), c = {ctrl.c:g}",
        ),
        (True, f"Proposition 1: 2 lambda2 M22 - M11 - M13 = {rt.cfg.proposition1_margin:.6g} > 0"),
        (
            not bad,
            f"Assumption 1 does NOT hold ({', '.join(bad)}): {margins}"
            if bad
            else f"Assumption 1 holds: {margins}",
        ),
        (True, f"Theorem 1: gamma = {rt.gamma:.6g}; K_lq = {rt.cfg.K_lq.round(4).tolist()}"),
    ] + (robust_lines(rt) if rt.cfg.law.name == "robust" else sta_lines(rt))


def robust_lines(rt: Runtime) -> list[tuple[bool, str]]:
    """The robust law's checkable margins (:mod:`wheelarm_control.robust_margins`)."""
    from .robust_margins import margin_lines, robust_margins

    return margin_lines(robust_margins(rt.cfg.robot, rt.cfg.ctrl))


def sta_lines(rt: Runtime) -> list[tuple[bool, str]]:
    """The super-twisting law's gain conditions (none for the other laws)."""
    if rt.cfg.law.name != "super_twisting":
        return []
    from .super_twisting import sta_margin_lines

    return sta_margin_lines(rt.cfg.ctrl)


# ------------------------------------------------------------------ start-up checks


def one_line(text: str) -> str:
    """text on one line (a YAML error's line breaks become '; '), for a single log line."""
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())


def coerce_integers(name: str, value: Any) -> Any:
    """An integer (or a list of integers) given for a float parameter, as float(s).

    ``ros2 param set /controller lambda2 2`` and ``k2: 3`` in a params file send an
    INTEGER; every float parameter takes it as the same double. Anything else is
    returned unchanged (and checked as it is).
    """
    spec = SCHEMA.get(name)
    if spec is None:
        return value
    if spec.kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if (
        spec.kind == "floats"
        and not isinstance(value, str | bytes)
        and hasattr(value, "__len__")
        and len(value) > 0
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    ):
        return [float(v) for v in value]
    return value


def override_problem(name: str, value: Any) -> str:
    """Why a start-up value (params file, ``-p``) cannot even be declared ('' if it can).

    That is a value of the wrong type, or a number outside its declared range (rclpy
    refuses both when it declares the parameter). Other rules are left to
    :func:`build_runtime` at configure time. ``value`` after :func:`coerce_integers`.
    """
    spec = SCHEMA[name]
    kind = spec.kind
    if kind in ("float", "int", "bool", "str"):
        try:
            check_value("controller", name, spec, value)
        except ParamError as err:
            return str(err)
        return ""
    ok_type = (
        not isinstance(value, str | bytes)
        and hasattr(value, "__len__")
        and len(value) > 0
        and all(isinstance(v, float) if kind == "floats" else isinstance(v, str) for v in value)
    )
    if not ok_type:
        what = "numbers" if kind == "floats" else "names"
        return f"controller.{name} = {value!r}: must be a list of {spec.size} {what}"
    return ""


def params_files(args: Sequence[str] | None) -> list[str]:
    """The ``--params-file`` paths among the ROS arguments of a command line."""
    out: list[str] = []
    in_ros = False
    items = list(args or ())
    for i, arg in enumerate(items):
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--" and in_ros:
            in_ros = False
        elif in_ros and arg == "--params-file" and i + 1 < len(items):
            out.append(items[i + 1])
    return out


def node_key_matches(key: str, fqn: str) -> bool:
    """Whether a params-file node key (``controller``, ``/ns/controller``, ``/**``,
    ``/*/controller``...) applies to the node of fully qualified name fqn (as rcl does:
    a missing leading '/' is added, ``*`` is one name, ``**`` any number of them)."""
    key = key if key.startswith("/") else "/" + key
    parts = []
    for token in key.strip("/").split("/"):
        if token == "**":
            parts.append(r"(/\w+)*")
        elif token == "*":
            parts.append(r"(/\w+)")
        else:
            parts.append("/" + re.escape(token))
    return re.fullmatch("".join(parts), fqn) is not None


def _flat_names(params: Any, prefix: str = "") -> list[str]:
    """Parameter names of a ros__parameters mapping (nested keys joined with '.')."""
    if not isinstance(params, Mapping):
        return []
    out: list[str] = []
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out += _flat_names(value, name + ".")
        else:
            out.append(name)
    return out


def params_file_warning(path: str, fqn: str, declared: set[str] | frozenset[str]) -> str:
    """Why a params file gives this node nothing ('' if it names one of its parameters).

    Parameters
    ----------
    path : str
        The ``--params-file`` (rcl has parsed it already: an unreadable file is '').
    fqn : str
        The node's fully qualified name, e.g. ``/controller``.
    declared : set of str
        The node's parameter names.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except (OSError, yaml.YAMLError):
        return ""
    sections = list(params_file_sections(data))
    matching = [(k, p) for k, p in sections if node_key_matches(k, fqn)]
    if not matching:
        keys = ", ".join(repr(k) for k, _ in sections) or "none"
        return (
            f"params file {path}: no section for this node {fqn} (node sections: {keys}; "
            f"use '{fqn}:' or '/**:'): none of its values apply"
        )
    names = {n for _, p in matching for n in _flat_names(p)}
    if not names & set(declared):
        return (
            f"params file {path}: the section(s) for {fqn} "
            f"({', '.join(repr(k) for k, _ in matching)}) name no parameter of this node"
        )
    return ""


def unknown_parameter_warning(name: str, declared: set[str] | frozenset[str]) -> str:
    """The warning for a start-up value (params file, ``-p``) of no parameter of the node."""
    close = difflib.get_close_matches(name, sorted(declared), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"parameter {name!r} is not a parameter of this node and is ignored{hint}"
