"""The controller node's parameters: names, defaults, descriptions, and the runtime.

:func:`build_runtime` validates one complete set of parameter values (the math keys
through :class:`~wheelarm_control.params.ControllerParams`, the node's own keys
here) and precomputes everything the tick reads, as one :class:`Runtime` that the
node swaps whole. No ROS import: the node declares what this module lists.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from . import stability
from .effort import COMMAND_INTERFACES, DEFAULT_COMMAND_JOINTS, EffortMap, check_command_interface
from .errors import ParamError
from .params import CONTROLLER_KEYS, ControllerParams, RobotParams, load_robot_params
from .share import config_file
from .supervisor import ControllerConfig, make_config
from .tick import TickConfig, tick_config

__all__ = [
    "DESCRIPTIONS",
    "NODE_DEFAULTS",
    "READ_ONLY",
    "Runtime",
    "all_defaults",
    "build_runtime",
    "design_lines",
    "plain",
]

#: Node-only parameters and their defaults (the math keys come from ControllerParams).
NODE_DEFAULTS: dict[str, Any] = {
    "robot_params_file": "",
    "autostart": True,
    "wheel_joints": ["wheel_left", "wheel_right"],
    "arm_joints": ["arm_left", "arm_right"],
    "command_interface": COMMAND_INTERFACES[0],
    "command_joints": list(DEFAULT_COMMAND_JOINTS),
}

#: ``ros2 param describe`` text of each parameter (unit and rule).
DESCRIPTIONS: dict[str, str] = {
    "robot_params_file": "robot YAML (17 keys, SI); empty = config/robot.yaml of the package",
    "autostart": "configure and activate at start-up",
    "wheel_joints": "[left, right] wheel joint names in joint_states (angle rel. to the body)",
    "arm_joints": "[left, right] arm joint names in joint_states (q3, rel. to the body)",
    "command_interface": "motor_command (wheelarm_msgs/MotorCommand, currents [A]) or effort "
    "(std_msgs/Float64MultiArray on effort_controller/commands, joint efforts [N m], "
    "tau = n Kt i per joint) (read-only)",
    "command_joints": "order of the 4 joint efforts of an effort command (each wheel and arm "
    "joint once; = the JointGroupEffortController's joints)",
    "rate_hz": "control rate [Hz], > 0 (read-only)",
    "lambda1": "sliding surface weight on theta_g, Eq. (7) [1/s], > 0",
    "lambda2": "sliding surface weight on dtheta_g, Eq. (7) [-], >= 2 (Proposition 1)",
    "lambda3": "sliding surface weight on q3, Eq. (7) [1/s], > 0",
    "k1": "reaching gain of s1, Eq. (11) [rad/s^2], > 0",
    "k2": "reaching gain of s2, Eq. (11) [rad/s^2], > 0",
    "c": "tanh(c s) slope in place of sgn(s) [s/rad], >= 0; 0 = sgn",
    "p_diag": "eigenvalues of P = R diag(p_diag) R^T, Theorem 1 [2 values > 0]",
    "p_rotation_rad": "rotation of R in P = R diag(p_diag) R^T [rad]",
    "switch_enabled": "use the SMC -> LQR switch near the target",
    "switch_theta_g_deg": "switch when |theta_g| below [deg], > 0",
    "switch_q3_deg": "switch when |q3| below [deg], > 0",
    "switch_dq2_deg_s": "switch when |dq2| below [deg/s], > 0",
    "q_lq": "diagonal of Qlq, Eq. (28) [6 values >= 0]; a change recomputes the LQR gain",
    "r_lq": "diagonal of Rlq, Eq. (28) [2 values > 0]; a change recomputes the LQR gain",
    "i_max_arm_a": "arm motor current limit [A], > 0",
    "i_max_wheel_a": "wheel motor current limit [A], > 0",
    "velocity_filter_tau_s": "first-order filter of the encoder difference quotients [s], 0 = off",
    "sensor_timeout_periods": "a sensor not received for this many control periods faults [-], > 0",
    "q1_limit_deg": "|q1| beyond this faults [deg], in (0, 180]",
}

#: Parameters that cannot change while the node runs.
READ_ONLY = frozenset({"rate_hz", "command_interface"})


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
    """

    cfg: ControllerConfig
    tick: TickConfig
    robot_file: str
    joint_names: tuple[str, str, str, str]
    gamma: float
    assumption1: dict[str, float]
    command_interface: str
    effort: EffortMap


def _joint_pair(key: str, value: Any) -> tuple[str, str]:
    """Check a [left, right] pair of joint names."""
    if (
        isinstance(value, str | bytes)
        or not hasattr(value, "__len__")
        or len(value) != 2
        or not all(isinstance(v, str) and v for v in value)
    ):
        raise ParamError(f"controller.{key} = {value!r}: must be 2 non-empty names [left, right]")
    return str(value[0]), str(value[1])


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
    cfg = make_config(robot, ctrl)
    wheels = _joint_pair("wheel_joints", values["wheel_joints"])
    arms = _joint_pair("arm_joints", values["arm_joints"])
    names = (*wheels, *arms)
    if len(set(names)) != 4:
        raise ParamError(
            f"controller.wheel_joints/arm_joints = {list(names)!r}: the 4 names must differ"
        )
    if not isinstance(values["autostart"], bool):
        raise ParamError(f"controller.autostart = {values['autostart']!r}: must be a bool")
    interface = check_command_interface("controller", values["command_interface"])
    # command_joints is checked where it is used (a motor_command node with renamed
    # joints needs no command_joints)
    order = values["command_joints"] if interface == "effort" else names
    effort = EffortMap.make(robot, order, wheels, arms)
    sec = stability.section4(robot, ctrl)
    return Runtime(
        cfg=cfg,
        tick=tick_config(cfg),
        robot_file=robot_file,
        joint_names=names,  # type: ignore[arg-type]
        gamma=sec.gamma,
        assumption1=stability.assumption1_margins(sec),
        command_interface=interface,
        effort=effort,
    )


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
    ]
