"""Robot and controller parameters: mappings (YAML) in, validated frozen dataclasses out.

Every rule failure raises a :class:`~wheelarm_control.errors.ParamError` whose message
names the key, the value and the rule, e.g.
``"controller.lambda2 = 1.5: must be >= 2 (Proposition 1); range [2, 1000]"``.

The controller's values are checked against their rows of the schema
(:data:`wheelarm_control.param_schema.CONTROLLER_SCHEMA`, the one home of every
default, meaning, unit and range).

Only the rules that need nothing but the values themselves are checked here; rules that
need the robot and the controller together (Proposition 1's inertia condition) are
checked by :func:`wheelarm_control.controller_config.make_config`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Self

import yaml

from .errors import ParamError
from .param_schema import (
    CONTROLLER_KEYS,
    CONTROLLER_SCHEMA,
    ESO_WT_MAX,
    MAX_SENSOR_TIMEOUT_S,
    check_keys,
    check_rule,
    check_value,
    finite_float,
)

__all__ = [
    "NODE_ONLY_KEYS",
    "ROBOT_KEYS",
    "ControllerParams",
    "RobotParams",
    "load_controller_params",
    "load_robot_params",
    "merge_parameters",
    "merged_ros_parameters",
    "parameters_entry",
    "params_file_sections",
    "ros_parameters",
]


ROBOT_KEYS: tuple[str, ...] = (
    "m1", "m2", "m3", "m4", "J1", "J2", "J3", "J4",
    "r", "l1", "l2", "L", "n1", "n2", "Kt1", "Kt2", "g",
)  # fmt: skip

#: Keys of ``config/controller.yaml`` that only the ROS node uses.
NODE_ONLY_KEYS: frozenset[str] = frozenset(
    {
        "robot_params_file",
        "autostart",
        "wheel_joints",
        "arm_joints",
        "command_interface",
        "command_joints",
        "rate_from_imu",
        "imu_mount_rpy_deg",
        "imu_frame_id",
        "use_encoder_velocities",
    }
)

# The paper's design (Section V) = config/controller.yaml.
_CONTROLLER_DEFAULTS: dict[str, Any] = {k: s.default for k, s in CONTROLLER_SCHEMA.items()}


@dataclass(frozen=True, slots=True)
class RobotParams:
    """Physical parameters of the wheel-arm robot (Table I), SI units.

    Build with :meth:`from_mapping` or :func:`load_robot_params`. All values are > 0.
    "Each" means one of the left/right pair; the model uses the factor 2.
    """

    m1: float
    """Main body mass [kg]."""
    m2: float
    """Rear wheel mass, each [kg]."""
    m3: float
    """Arm mass, each [kg]."""
    m4: float
    """Front wheel mass, each [kg]."""
    J1: float
    """Main body moment of inertia [kg m^2]."""
    J2: float
    """Rear wheel moment of inertia, each [kg m^2]."""
    J3: float
    """Arm moment of inertia, each [kg m^2]."""
    J4: float
    """Front wheel moment of inertia, each [kg m^2]."""
    r: float
    """Wheel radius [m]."""
    l1: float
    """Rear axle to main body COG [m]."""
    l2: float
    """Rear axle to arm COG [m]."""
    L: float
    """Arm length, rear axle to front axle [m]."""
    n1: float
    """Arm motor gear ratio [-]."""
    n2: float
    """Wheel motor gear ratio [-]."""
    Kt1: float
    """Arm motor torque constant [N m/A]."""
    Kt2: float
    """Wheel motor torque constant [N m/A]."""
    g: float
    """Gravitational acceleration [m/s^2]."""

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Self:
        """Build validated robot parameters from a mapping of the 17 keys.

        Parameters
        ----------
        values : Mapping[str, Any]
            Exactly the keys of :data:`ROBOT_KEYS`, numbers in SI units.

        Returns
        -------
        RobotParams

        Raises
        ------
        ParamError
            On an unknown or missing key, a non-number, or a value that is not > 0.
        """
        check_keys("robot", values, ROBOT_KEYS)
        out: dict[str, float] = {}
        for key in ROBOT_KEYS:
            v = finite_float("robot", key, values[key])
            check_rule(v > 0.0, "robot", key, values[key], "must be > 0")
            out[key] = v
        return cls(**out)

    def to_mapping(self) -> dict[str, float]:
        """Return the YAML form (the 17 keys, SI units)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def scaled(self, factors: Mapping[str, float]) -> RobotParams:
        """Return a copy with some parameters multiplied by factors (model mismatch).

        Parameters
        ----------
        factors : Mapping[str, float]
            Key of :data:`ROBOT_KEYS` -> multiplier (> 0), e.g. ``{"m1": 1.1}``.

        Returns
        -------
        RobotParams
            Validated like :meth:`from_mapping`.
        """
        unknown = sorted(set(factors) - set(ROBOT_KEYS))
        if unknown:
            raise ParamError(f"robot: unknown key(s) to scale {', '.join(map(str, unknown))}")
        values = self.to_mapping()
        for key, factor in factors.items():
            values[key] = values[key] * finite_float("robot.scale", key, factor)
        return RobotParams.from_mapping(values)

    @property
    def beta1(self) -> float:
        """beta1 = m1 l1 [kg m]."""
        return self.m1 * self.l1

    @property
    def beta2(self) -> float:
        """beta2 = m3 l2 + m4 L [kg m]."""
        return self.m3 * self.l2 + self.m4 * self.L


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """Design parameters of the transformation controller, SI units and radians.

    Build with :meth:`from_mapping` (the YAML form, :data:`CONTROLLER_KEYS`, with
    degree keys) or :meth:`defaults` (the paper's design, Section V).
    """

    rate_hz: float
    """Control rate [Hz], > 0."""
    lambda1: float
    """Sliding surface weight on theta_g, Eq. (7) [1/s], > 0."""
    lambda2: float
    """Sliding surface weight on dtheta_g, Eq. (7) [-], >= 2 (Proposition 1)."""
    lambda3: float
    """Sliding surface weight on q3, Eq. (7) [1/s], > 0."""
    k1: float
    """Reaching gain of s1, Eq. (11) [rad/s^2], > 0."""
    k2: float
    """Reaching gain of s2, Eq. (11) [rad/s^2], > 0."""
    c: float
    """Slope of tanh(c s) in place of sgn(s) [s/rad], >= 0; 0 means sgn."""
    p_diag: tuple[float, float]
    """Eigenvalues of the Lyapunov matrix P = R diag(p_diag) R^T (Theorem 1) [-], > 0."""
    p_rotation_rad: float
    """Rotation angle of R in P = R diag(p_diag) R^T [rad]."""
    switch_enabled: bool
    """Whether the SMC -> LQR switch (Section VI) is used."""
    switch_theta_g_rad: float
    """Switch when |theta_g| is below this [rad], > 0 (YAML: switch_theta_g_deg)."""
    switch_q3_rad: float
    """Switch when |q3| is below this [rad], > 0 (YAML: switch_q3_deg)."""
    switch_dq2_rad_s: float
    """Switch when |dq2| is below this [rad/s], > 0 (YAML: switch_dq2_deg_s)."""
    q_lq: tuple[float, float, float, float, float, float]
    """Diagonal of the LQR state weight Qlq, Eq. (28), >= 0."""
    r_lq: tuple[float, float]
    """Diagonal of the LQR input weight Rlq, Eq. (28), > 0."""
    i_max_arm_a: float
    """Arm motor current limit [A], > 0; commands are clipped and flagged."""
    i_max_wheel_a: float
    """Wheel motor current limit [A], > 0; commands are clipped and flagged."""
    velocity_filter_tau_s: float
    """Time constant of the encoder velocity filter [s], >= 0; 0 = off."""
    sensor_timeout_periods: float
    """A sensor older than this many control periods is a fault [-], > 0."""
    q1_limit_rad: float
    """|q1| beyond this is a fault [rad], in (0, pi] (YAML: q1_limit_deg)."""
    # The plausibility bounds keep the YAML's units (tick.InputLimits converts them), so
    # that their round numbers survive to_mapping.
    gyro_rate_limit_deg_s: float
    """|dq1| beyond this is a sensor fault [deg/s]."""
    arm_angle_limit_deg: float
    """|arm encoder| beyond this is a sensor fault [deg]."""
    wheel_angle_limit_turns: float
    """|wheel encoder| beyond this is a sensor fault [turns]."""
    joint_rate_limit_deg_s: float
    """Estimated |dq2|, |dq3| beyond this is a sensor fault [deg/s]."""
    stamp_future_tol_s: float
    """A sample stamped further ahead of its receive time is refused [s]."""
    dq2_source: str = "angle"
    """dq2 from the difference quotient of q2 ("angle") or of the wheel encoder plus the
    gyro's dq1 ("gyro")."""
    q1_filter_tau_s: float = 0.0
    """Complementary filter of the IMU q1 with the gyro [s], >= 0; 0 = the IMU's q1."""
    level1_law: str = "smc"
    """The level-1 law: "smc" (the paper's (11)), "robust" (docs/ROBUST_DESIGN.md) or
    "super_twisting" (docs/results/SUPER_TWISTING.md)."""
    eso_bandwidth_rad_s: float = 0.0
    """Robust law: bandwidth of the extended state observer [rad/s], >= 0; 0 = off."""
    eso_d_max_rad_s2: float = 20.0
    """Robust law: bound of each component of the estimated disturbance [rad/s^2], > 0."""
    reaching_i_frac: float = 0.0
    """Robust law: share of the current limits the reaching term may fill [-]; 0 = off."""
    lqr_q3_integral_weight: float = 0.0
    """LQR: weight of the integral of q3 in the LQR cost (integral action); 0 = off."""
    lqr_velocity_filter_tau_s: float = 0.0
    """LQR: low-pass time constant of the dq2, dq3 the LQR acts on [s], >= 0; 0 = off."""
    sta_k1: tuple[float, float] = (3.8, 3.5)
    """Super-twisting law: gains of |s_i|^(1/2) sgn(s_i) per channel [(rad/s^3)^(1/2)], > 0."""
    sta_k2: tuple[float, float] = (7.2, 6.1)
    """Super-twisting law: gains of the integral of sgn(s_i) per channel [rad/s^3], > 0."""
    sta_v_max_rad_s2: float = 40.0
    """Super-twisting law: bound of each component of its integral v [rad/s^2], > 0."""
    arm_first_q3_min_rad: float = -math.pi
    """Arm first: a start below this q3 swings the arm to it first [rad]; -pi with max pi = off."""
    arm_first_q3_max_rad: float = math.pi
    """Arm first: a start above this q3 swings the arm to it first [rad]."""
    arm_first_i_max_a: float = 1.5
    """Arm first: bound of the arm current while the arm swings [A], > 0."""
    gyro_accel_limit_deg_s2: float = 1e5
    """A change of dq1 between two gyro samples faster than this is a sensor fault [deg/s^2]."""

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Self:
        """Build validated controller parameters from the YAML form.

        Parameters
        ----------
        values : Mapping[str, Any]
            Exactly the keys of :data:`CONTROLLER_KEYS`; ``*_deg`` and ``*_deg_s``
            keys are in degrees and deg/s and become ``*_rad`` / ``*_rad_s`` fields.

        Returns
        -------
        ControllerParams

        Raises
        ------
        ParamError
            On an unknown or missing key, a wrong type or size, or a value out of range.
        """
        sec = "controller"
        check_keys(sec, values, CONTROLLER_KEYS)
        v = values
        f = {
            k: check_value(sec, k, spec, v[k], drive_bounds=False)
            for k, spec in CONTROLLER_SCHEMA.items()
        }
        timeout_s = f["sensor_timeout_periods"] / f["rate_hz"]
        check_rule(
            timeout_s <= MAX_SENSOR_TIMEOUT_S,
            sec,
            "sensor_timeout_periods",
            v["sensor_timeout_periods"],
            f"must be <= {MAX_SENSOR_TIMEOUT_S * f['rate_hz']:g} at rate_hz = "
            f"{f['rate_hz']:g} (a timeout of {timeout_s:g} s; the longest is "
            f"{MAX_SENSOR_TIMEOUT_S:g} s)",
        )
        wt = f["eso_bandwidth_rad_s"] / f["rate_hz"]
        check_rule(
            wt <= ESO_WT_MAX,
            sec,
            "eso_bandwidth_rad_s",
            v["eso_bandwidth_rad_s"],
            f"must be <= {ESO_WT_MAX * f['rate_hz']:g} at rate_hz = {f['rate_hz']:g} "
            f"(w T = {wt:g}; the cap {ESO_WT_MAX:g} keeps noise out of d_hat and the observer's "
            "poles inside 0.79, far from its stability limit w T < 0.83)",
        )
        check_rule(
            f["arm_first_q3_min_deg"] <= f["arm_first_q3_max_deg"],
            sec,
            "arm_first_q3_min_deg",
            v["arm_first_q3_min_deg"],
            f"must be <= arm_first_q3_max_deg = {f['arm_first_q3_max_deg']:g}",
        )
        # the inverse of to_mapping: *_deg / *_deg_s keys become *_rad / *_rad_s fields
        out: dict[str, Any] = {}
        for key in CONTROLLER_KEYS:
            value = f[key] if key in f else v[key]
            if key in _SAME_UNIT_FIELDS:
                out[key] = value
            elif key.endswith("_deg"):
                out[key[: -len("_deg")] + "_rad"] = math.radians(value)
            elif key.endswith("_deg_s"):
                out[key[: -len("_deg_s")] + "_rad_s"] = math.radians(value)
            else:
                out[key] = value
        return cls(**out)

    @classmethod
    def defaults(cls) -> Self:
        """Return the paper's design (Section V), the values of config/controller.yaml."""
        return cls.from_mapping(_CONTROLLER_DEFAULTS)

    def to_mapping(self) -> dict[str, Any]:
        """Return the YAML form (:data:`CONTROLLER_KEYS`, angles in degrees)."""
        out: dict[str, Any] = {}
        for key in CONTROLLER_KEYS:
            if key in _SAME_UNIT_FIELDS:
                out[key] = getattr(self, key)
            elif key.endswith("_deg"):
                out[key] = math.degrees(getattr(self, key[: -len("_deg")] + "_rad"))
            elif key.endswith("_deg_s"):
                out[key] = math.degrees(getattr(self, key[: -len("_deg_s")] + "_rad_s"))
            elif key in _NON_SCALAR and key != "switch_enabled":
                out[key] = list(getattr(self, key))
            else:
                out[key] = getattr(self, key)
        return out

    def replace(self, **changes: Any) -> ControllerParams:
        """Return a validated copy with some YAML-form keys changed (e.g. ``c=50.0``)."""
        values = self.to_mapping()
        values.update(changes)
        return ControllerParams.from_mapping(values)


_NON_SCALAR = frozenset({"p_diag", "q_lq", "r_lq", "sta_k1", "sta_k2", "switch_enabled"})
#: Degree keys whose field keeps the key's name and unit.
_SAME_UNIT_FIELDS = frozenset(
    {"gyro_rate_limit_deg_s", "arm_angle_limit_deg", "joint_rate_limit_deg_s"}
)


def _read_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning I/O, encoding and syntax errors into ParamError."""
    try:
        with open(path, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except OSError as err:
        raise ParamError(f"{path}: cannot read: {err.strerror}") from err
    except UnicodeDecodeError:  # a binary file given for a YAML one
        raise ParamError(f"{path}: not a text (UTF-8 YAML) file") from None
    except yaml.YAMLError as err:
        # one line: where and what (the full text spans several lines)
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = getattr(err, "problem", None) or " ".join(str(err).split())
        raise ParamError(f"{path}: invalid YAML{where}: {what}") from err


def read_param_file(path: str | Path) -> dict[str, Any]:
    """A parameter file's YAML mapping: a ROS parameter file (``/**: ros__parameters:``)
    or a flat one (``robot.yaml``); ParamError naming the file if it cannot be read or
    parsed, or is not a mapping. Its values are the loaders' to check."""
    data = _read_yaml(path)
    if not isinstance(data, Mapping):
        raise ParamError(f"{path}: expected a ROS parameter file (a YAML mapping)")
    return dict(data)


def load_robot_params(path: str | Path) -> RobotParams:
    """Load robot parameters from a YAML file (e.g. ``config/robot.yaml``) with the 17 keys
    at the top level; ParamError if it cannot be read or parsed, or a value breaks a rule.
    """
    data = _read_yaml(path)
    if not isinstance(data, Mapping):  # a garbage file: name it, not only the section
        raise ParamError(f"{path}: expected a mapping of robot parameters")
    return RobotParams.from_mapping(data)


def load_controller_params(path: str | Path) -> ControllerParams:
    """Load controller parameters from a ROS params file or a flat YAML mapping.

    ``path`` holds either ``{<node>: {ros__parameters: {...}}}`` (as
    ``config/controller.yaml``) or a flat mapping; the node-only keys
    (:data:`NODE_ONLY_KEYS`) are ignored. ParamError if the file cannot be read or
    parsed, or a value breaks a rule.
    """
    data = ros_parameters(_read_yaml(path))
    if not isinstance(data, Mapping):
        raise ParamError(f"{path}: expected a mapping of controller parameters")
    return ControllerParams.from_mapping({k: v for k, v in data.items() if k not in NODE_ONLY_KEYS})


def parameters_entry(data: Any) -> tuple[str, Any]:
    """(node key, parameters) of a parameter file's YAML: its one node entry
    (``{"/**": {"ros__parameters": {...}}}``), else ``"/**"`` and the data as it is (a
    flat mapping of parameters, or something a caller refuses)."""
    if isinstance(data, Mapping) and len(data) == 1:
        ((key, inner),) = data.items()
        if isinstance(inner, Mapping) and "ros__parameters" in inner:
            return str(key), inner["ros__parameters"]
    return "/**", data


def ros_parameters(data: Any) -> Any:
    """The parameters of a parameter file's YAML (:func:`parameters_entry`)."""
    return parameters_entry(data)[1]


def merged_ros_parameters(data: Mapping[str, Any]) -> dict[str, Any]:
    """Every node section's ``ros__parameters`` of a parameter file's YAML merged in file
    order (``/**`` and named nodes alike, :func:`merge_parameters`); a mapping without
    sections is the parameters themselves."""
    sections = [p for _, p in params_file_sections(data)]
    if not sections:
        return dict(data)
    out: dict[str, Any] = {}
    for params in sections:
        out = merge_parameters(out, params or {})
    return out


def merge_parameters(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``, nested mappings (``plant_scale:``) key by key."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_parameters(out[key], value)
        else:
            out[key] = value
    return out


def params_file_sections(data: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(node key, its ros__parameters) of each node section of a params file's YAML
    (nested namespaces' keys joined with '/')."""
    if not isinstance(data, Mapping):
        return
    for key, value in data.items():
        name = f"{prefix}/{str(key).strip('/')}" if prefix else str(key)
        if isinstance(value, Mapping):
            if "ros__parameters" in value:
                yield name, value["ros__parameters"]
            else:
                yield from params_file_sections(value, name)
