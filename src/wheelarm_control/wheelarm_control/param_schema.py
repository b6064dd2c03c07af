"""The parameter schema: one row per controller parameter, and the checks that read it.

Every controller parameter has one row in a schema (:class:`ParamSpec`:
:data:`CONTROLLER_SCHEMA` here, the node's own keys in
``wheelarm_control.node_params.NODE_SCHEMA``): its default, meaning, unit and range.
The checks (:func:`check_value`), the ``ros2 param describe`` texts and the node's
parameter descriptors all read it. The helpers (:func:`check_keys`,
:func:`finite_float`, :func:`check_rule`, :func:`name_pair`) are the checks the
parameter dataclasses of :mod:`wheelarm_control.params` and the simulator's parameters
build on. Every failure raises a :class:`~wheelarm_control.errors.ParamError` whose
message names the key, the value and the rule, e.g.
``"controller.lambda2 = 1.5: must be >= 2 (Proposition 1); range [2, 1000]"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .errors import ParamError

if TYPE_CHECKING:
    from .params import ControllerParams

__all__ = [
    "CONTROLLER_KEYS",
    "CONTROLLER_SCHEMA",
    "ESO_WT_MAX",
    "GAIN_MAX",
    "I_RATED_ARM_A",
    "I_RATED_WHEEL_A",
    "MAX_SENSOR_TIMEOUT_S",
    "ParamSpec",
    "check_drive_limits",
    "check_keys",
    "check_rule",
    "check_value",
    "finite_float",
    "name_pair",
]

#: Rated peak output current of each arm and each wheel motor drive [A]. An assumption:
#: the reference robot (shared/spec/robot_reference.yaml, copied unchanged to
#: config/robot.yaml) gives no drive rating, so it is a controller-side bound here and not
#: a robot key (RobotParams keeps exactly the reference's 17 keys). 20 A covers the paper's
#: design (peaks 2.58 A arm, 8.57 A wheel from -120 deg; 14 A wheel from -100 deg) with
#: margin, and is a common peak rating of servo drives for DC motors of Kt = 0.03 N m/A.
I_RATED_ARM_A = 20.0
I_RATED_WHEEL_A = 20.0

#: Longest sensor timeout the watchdog may have [s] (sensor_timeout_periods / rate_hz).
MAX_SENSOR_TIMEOUT_S = 0.5

#: Largest observer bandwidth times control period of the robust law (its discrete
#: error dynamics, z^2 - (2 - 2 a - a^2) z + (1 - 2 a) with a = w T, are stable for
#: a < 2 sqrt(2) - 2 = 0.83; at 0.4 their poles are 0.79 and 0.25, and beyond it the
#: noise dominates d_hat; robust_margins.py).
ESO_WT_MAX = 0.4

#: Bound of the surface weights and reaching gains (lambda1..3, k1, k2).
GAIN_MAX = 1e3


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One row of a parameter schema: default, meaning and unit, range.

    The one home of a parameter's rules: :func:`check_value` (and so
    :meth:`ControllerParams.from_mapping` and the node's ``build_runtime``) checks
    them, ``node_params.DESCRIPTIONS`` words them, and the node puts the range in the
    parameter's ``ParameterDescriptor`` (``FloatingPointRange``/``IntegerRange``), so
    ``ros2 param describe`` shows what a refusal says. The kind follows the default:
    a float, an int, a bool, a str, a list of floats (each element in the range) or a
    list of names.

    Attributes
    ----------
    default : Any
    description : str
        Meaning and unit, e.g. ``"control rate [Hz]"``.
    lo, hi : float or None
        Bounds of a number or of each element of a list of numbers.
    lo_open, hi_open : bool
        The bound itself is excluded: ``(lo, hi]`` and so on.
    lo_note, hi_note : str
        Why the bound, added to the refusal (``"Proposition 1"``).
    read_only : bool
        Cannot change while the node runs.
    choices : tuple of str
        The values a ``str`` parameter may take (empty = any string).
    drive_bound : bool
        ``hi`` is the drive rating: checked where the controller commands drives
        (:func:`check_drive_limits`, by the node), not by
        :meth:`ControllerParams.from_mapping`, which also describes the ideal
        actuators of the Section V studies.
    """

    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    lo_note: str = ""
    hi_note: str = ""
    read_only: bool = False
    drive_bound: bool = False
    choices: tuple[str, ...] = ()

    @property
    def kind(self) -> str:
        """``float``, ``int``, ``bool``, ``str``, ``floats`` or ``names``."""
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, int):
            return "int"
        if isinstance(d, float):
            return "float"
        if isinstance(d, str):
            return "str"
        return "floats" if all(isinstance(v, float) for v in d) else "names"

    @property
    def size(self) -> int:
        """Number of elements of a list parameter (0 for a scalar)."""
        return len(self.default) if self.kind in ("floats", "names") else 0

    def range_text(self) -> str:
        """The range as an interval, e.g. ``(0, 1000]`` ('' for a non-number)."""
        if self.lo is None or self.hi is None:
            return ""
        return (
            f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        )

    def describe(self) -> str:
        """The ``ros2 param describe`` text: meaning, unit, range and its reasons."""
        text = self.description
        rng = self.range_text()
        if rng:
            each = "each element in " if self.kind == "floats" else "in "
            notes = "; ".join(n for n in (self.lo_note, self.hi_note) if n)
            text += f"; {each}{rng}" + (f" ({notes})" if notes else "")
        if self.choices:
            text += "; one of " + ", ".join(self.choices)
        if self.read_only:
            text += " (read-only)"
        return text

    def refusal(self, value: float, *, upper: bool = True) -> str:
        """Why a number is outside the range ('' if it is inside); ``upper=False``
        leaves out the upper bound."""
        if self.lo is not None and not (value > self.lo if self.lo_open else value >= self.lo):
            rule = f"must be {'>' if self.lo_open else '>='} {self.lo:g}"
            note = self.lo_note
        elif (
            upper
            and self.hi is not None
            and not (value < self.hi if self.hi_open else value <= self.hi)
        ):
            rule = f"must be {'<' if self.hi_open else '<='} {self.hi:g}"
            note = self.hi_note
        else:
            return ""
        return rule + (f" ({note})" if note else "") + f"; range {self.range_text()}"


def _gain(default: float, description: str, lo_open: bool = True) -> ParamSpec:
    return ParamSpec(default, description, 0.0, GAIN_MAX, lo_open=lo_open)


#: The math parameters of the controller (the YAML form of ControllerParams, in the
#: order of config/controller.yaml): default = the paper's design (Section V).
CONTROLLER_SCHEMA: dict[str, ParamSpec] = {
    "rate_hz": ParamSpec(
        100.0,
        "control rate [Hz]",
        10.0,
        1000.0,
        read_only=True,
    ),
    "lambda1": _gain(4.0, "sliding surface weight on theta_g, Eq. (7) [1/s]"),
    "lambda2": ParamSpec(
        2.0,
        "sliding surface weight on dtheta_g, Eq. (7) [-]",
        2.0,
        GAIN_MAX,
        lo_note="Proposition 1",
    ),
    "lambda3": _gain(1.0, "sliding surface weight on q3, Eq. (7) [1/s]"),
    "k1": _gain(2.0, "reaching gain of s1, Eq. (11) [rad/s^2]"),
    "k2": _gain(2.0, "reaching gain of s2, Eq. (11) [rad/s^2]"),
    "c": ParamSpec(1.0, "tanh(c s) slope in place of sgn(s) [s/rad]; 0 = sgn", 0.0, 1e4),
    "p_diag": ParamSpec(
        [40.0, 1.0],
        "eigenvalues of P = R diag(p_diag) R^T, Theorem 1 [2 values]",
        0.0,
        1e6,
        lo_open=True,
        lo_note="P positive definite",
    ),
    "p_rotation_rad": ParamSpec(
        math.pi / 100.0, "rotation of R in P = R diag(p_diag) R^T [rad]", -math.pi, math.pi
    ),
    "switch_enabled": ParamSpec(True, "use the SMC -> LQR switch near the target"),
    "switch_theta_g_deg": ParamSpec(
        10.0, "switch when |theta_g| below [deg]", 0.0, 180.0, lo_open=True
    ),
    "switch_q3_deg": ParamSpec(10.0, "switch when |q3| below [deg]", 0.0, 180.0, lo_open=True),
    "switch_dq2_deg_s": ParamSpec(
        10.0, "switch when |dq2| below [deg/s]", 0.0, 3600.0, lo_open=True
    ),
    "q_lq": ParamSpec(
        [5.0, 8.0, 3.0, 5.0, 1.0, 1.0],
        "diagonal of Qlq, Eq. (28) [6 values]; a change recomputes the LQR gain",
        0.0,
        1e4,
        lo_note="Qlq >= 0",
        hi_note="a well-posed Riccati equation",
    ),
    "r_lq": ParamSpec(
        [20.0, 10.0],
        "diagonal of Rlq, Eq. (28) [2 values]; a change recomputes the LQR gain",
        1e-3,
        1e4,
        lo_note="Rlq positive definite, a well-posed Riccati equation",
    ),
    "i_max_arm_a": ParamSpec(
        4.0,
        "arm motor current limit [A]; commands are clipped and flagged",
        0.0,
        I_RATED_ARM_A,
        lo_open=True,
        hi_note="the arm drive's rated current",
        drive_bound=True,
    ),
    "i_max_wheel_a": ParamSpec(
        12.0,
        "wheel motor current limit [A]; commands are clipped and flagged",
        0.0,
        I_RATED_WHEEL_A,
        lo_open=True,
        hi_note="the wheel drive's rated current",
        drive_bound=True,
    ),
    "velocity_filter_tau_s": ParamSpec(
        0.0, "first-order filter of the encoder difference quotients [s]; 0 = off", 0.0, 1.0
    ),
    "sensor_timeout_periods": ParamSpec(
        8.0,
        "a sensor with no new sample for this many control periods (ticks, and as long "
        "in time) faults [-]; 8 at 100 Hz catches a stop within 90 ms; "
        f"the timeout must also be <= {MAX_SENSOR_TIMEOUT_S:g} s",
        1.0,
        50.0,
        hi_note="the stale-sensor watchdog cannot be switched off",
    ),
    "q1_limit_deg": ParamSpec(100.0, "|q1| beyond this faults [deg]", 0.0, 180.0, lo_open=True),
    # Input plausibility (tick.InputLimits): a sample beyond a bound is a sensor fault.
    "gyro_rate_limit_deg_s": ParamSpec(
        2000.0,
        "|dq1| from the rate gyro beyond this is a sensor fault [deg/s]; 2000 = the range "
        "of a MEMS rate gyro",
        1.0,
        1e5,
    ),
    "gyro_accel_limit_deg_s2": ParamSpec(
        1e5,
        "a change of dq1 between two gyro samples faster than this is a sensor fault "
        "[deg/s^2] (the time between them at least one control period); 1e5 = about 10 "
        "times what the drives can give the body at their rated current",
        1.0,
        1e7,
    ),
    "arm_angle_limit_deg": ParamSpec(
        200.0,
        "|arm encoder| beyond this is a sensor fault [deg]; the arm works in [-180, 0] "
        "and cannot turn round",
        180.0,
        3600.0,
        lo_note="the arm's working range [-180, 0] deg",
    ),
    "wheel_angle_limit_turns": ParamSpec(
        1e5,
        "|wheel encoder| beyond this is a sensor fault [turns]; keeps the angle and its "
        "difference quotients far from float overflow",
        1.0,
        1e9,
    ),
    "joint_rate_limit_deg_s": ParamSpec(
        7200.0,
        "estimated |dq2|, |dq3| beyond this is a sensor fault [deg/s]; 7200 = 20 turns/s, "
        "25 m/s of wheel speed at r = 0.2 m",
        1.0,
        1e6,
    ),
    "stamp_future_tol_s": ParamSpec(
        0.1,
        "a sample stamped further than this ahead of its receive time is refused and counted [s]",
        0.0,
        10.0,
    ),
    # beyond the paper (docs/ROBUST_DESIGN.md): the defaults keep the paper's design
    "dq2_source": ParamSpec(
        "angle",
        "dq2 estimate: angle = difference quotient of q2 = wheel encoder + IMU q1 (the "
        "paper's); gyro = difference quotient of the wheel encoder + the gyro's dq1 (no "
        "IMU noise in dq2)",
        choices=("angle", "gyro"),
    ),
    "q1_filter_tau_s": ParamSpec(
        0.0,
        "q1 estimate: time constant of a complementary filter of the IMU angle and the "
        "gyro rate [s] (q2 adds this q1); 0 = the IMU's q1 (the paper's)",
        0.0,
        10.0,
    ),
    "level1_law": ParamSpec(
        "smc",
        "level-1 law before the LQR switch: smc = the paper's law (11); robust = (11) "
        "with an extended state observer of the sliding dynamics and "
        "saturation-aware reaching; super_twisting = the super-twisting algorithm on the "
        "surfaces (7) with anti-windup",
        choices=("smc", "robust", "super_twisting"),
    ),
    "eso_bandwidth_rad_s": ParamSpec(
        0.0,
        "robust law: bandwidth w of the extended state observer of ds/dt = A + B u + d "
        "(gains 2w, w^2) [rad/s]; 0 = no observer; also w / rate_hz <= 0.4",
        0.0,
        40.0,
        hi_note="w T <= 0.4 at 100 Hz",
    ),
    "eso_d_max_rad_s2": ParamSpec(
        20.0,
        "robust law: bound of each component of the observer's estimate d [rad/s^2]",
        0.0,
        GAIN_MAX,
        lo_open=True,
    ),
    "reaching_i_frac": ParamSpec(
        0.0,
        "robust and super-twisting laws: the reaching term is scaled down so that the "
        "command stays within this fraction of the current limits [-]; 0 = off",
        0.0,
        1.0,
    ),
    "lqr_q3_integral_weight": ParamSpec(
        0.0,
        "LQR: weight of the integral of the arm angle q3 in the LQR cost: integral action "
        "that brings the arm back in line under a constant body torque [1/(rad^2 s^2)]; 0 = off",
        0.0,
        1e6,
    ),
    "lqr_velocity_filter_tau_s": ParamSpec(
        0.0,
        "LQR: time constant of a first-order low-pass on the estimated dq2 and dq3 the LQR "
        "acts on, from the switch (sensor noise out of the balancing command) [s]; 0 = off",
        0.0,
        1.0,
    ),
    "sta_k1": ParamSpec(
        [3.8, 3.5],
        "super-twisting law: gain k1 of k1 |s_i|^(1/2) sgn(s_i) for s1, s2 "
        "[(rad/s^3)^(1/2), 2 values]",
        0.0,
        GAIN_MAX,
        lo_open=True,
    ),
    "sta_k2": ParamSpec(
        [7.2, 6.1],
        "super-twisting law: gain k2 of the integral v_i' = -k2 sgn(s_i) for s1, s2 "
        "[rad/s^3, 2 values]",
        0.0,
        GAIN_MAX,
        lo_open=True,
    ),
    "sta_v_max_rad_s2": ParamSpec(
        40.0,
        "super-twisting law: bound of each component of its integral v [rad/s^2]",
        0.0,
        GAIN_MAX,
        lo_open=True,
    ),
    "arm_first_q3_min_deg": ParamSpec(
        -180.0,
        "arm first: a start with q3 below this swings the arm up to it, the body on the "
        "floor, before the level-1 law lifts (docs/results/ARM_FIRST.md) [deg]; "
        "-180 with max 180 = off",
        -180.0,
        180.0,
    ),
    "arm_first_q3_max_deg": ParamSpec(
        180.0,
        "arm first: a start with q3 above this swings the arm down to it first [deg]",
        -180.0,
        180.0,
    ),
    "arm_first_i_max_a": ParamSpec(
        1.5,
        "arm first: the swing's bound of the arm current, below the least current that "
        "lifts the body from rest [A]",
        0.0,
        1e3,
        lo_open=True,
    ),
}

#: The math keys of ``config/controller.yaml`` (the YAML form of ControllerParams).
CONTROLLER_KEYS: tuple[str, ...] = tuple(CONTROLLER_SCHEMA)


def check_keys(section: str, values: Mapping[str, Any], keys: tuple[str, ...]) -> None:
    """Reject a non-mapping, unknown keys and missing keys, naming them (ParamError)."""
    if not isinstance(values, Mapping):
        kind = type(values).__name__
        raise ParamError(f"{section}: expected a mapping of parameters, got {kind}")
    unknown = sorted(set(values) - set(keys))
    if unknown:
        raise ParamError(f"{section}: unknown key(s) {', '.join(map(str, unknown))}")
    missing = [k for k in keys if k not in values]
    if missing:
        raise ParamError(f"{section}: missing key(s) {', '.join(missing)}")


def finite_float(section: str, key: str, value: Any) -> float:
    """Return value as a finite float, or raise ParamError naming ``section.key``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParamError(f"{section}.{key} = {value!r}: must be a number")
    out = float(value)
    if not math.isfinite(out):
        raise ParamError(f"{section}.{key} = {value!r}: must be finite")
    return out


def _floats(section: str, key: str, value: Any, size: int) -> tuple[float, ...]:
    """Return value as a tuple of `size` finite floats, or raise ParamError."""
    if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
        raise ParamError(f"{section}.{key} = {value!r}: must be a list of {size} numbers")
    if len(value) != size:
        raise ParamError(
            f"{section}.{key} = {list(value)!r}: must have {size} elements, got {len(value)}"
        )
    return tuple(finite_float(section, f"{key}[{i}]", v) for i, v in enumerate(value))


def check_rule(ok: bool, section: str, key: str, value: Any, rule: str) -> None:
    """Raise ParamError '<section>.<key> = <value>: <rule>' unless ok."""
    if not ok:
        raise ParamError(f"{section}.{key} = {value!r}: {rule}")


def name_pair(section: str, key: str, value: Any) -> tuple[str, str]:
    """Return value as a [left, right] pair of non-empty names, or raise ParamError."""
    if (
        isinstance(value, str | bytes)
        or not hasattr(value, "__len__")
        or len(value) != 2
        or not all(isinstance(v, str) and v for v in value)
    ):
        raise ParamError(f"{section}.{key} = {value!r}: must be 2 non-empty names [left, right]")
    return str(value[0]), str(value[1])


def check_value(
    section: str, key: str, spec: ParamSpec, value: Any, *, drive_bounds: bool = True
) -> Any:
    """Check one value against its schema row; return it in its plain form.

    Parameters
    ----------
    section, key : str
        For the message, ``"<section>.<key> = <value>: <rule>"``.
    spec : ParamSpec
    value : Any
        An int is taken for a float (and a list of ints for a list of floats).
    drive_bounds : bool
        Whether to apply a ``drive_bound`` upper bound (the drive rating).

    Returns
    -------
    float, int, bool, str, tuple of floats or tuple of 2 names

    Raises
    ------
    ParamError
        On a wrong type or size, a non-finite number or a value outside the range.
    """
    kind = spec.kind
    if kind == "bool":
        if not isinstance(value, bool):
            raise ParamError(f"{section}.{key} = {value!r}: must be a bool")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ParamError(f"{section}.{key} = {value!r}: must be a string")
        if spec.choices and value not in spec.choices:
            raise ParamError(
                f"{section}.{key} = {value!r}: must be one of {', '.join(spec.choices)}"
            )
        return value
    if kind == "names":
        if spec.size == 2:
            return name_pair(section, key, value)
        if (
            isinstance(value, str | bytes)
            or not hasattr(value, "__len__")
            or len(value) != spec.size
            or not all(isinstance(v, str) and v for v in value)
        ):
            raise ParamError(f"{section}.{key} = {value!r}: must be {spec.size} non-empty names")
        return tuple(value)
    upper = drive_bounds or not spec.drive_bound
    if kind == "floats":
        out = _floats(section, key, value, spec.size)
        for i, v in enumerate(out):
            why = spec.refusal(v, upper=upper)
            if why:
                shown = list(value) if not isinstance(value, list) else value
                raise ParamError(f"{section}.{key} = {shown!r}: element {i} = {v:g}: {why}")
        return out
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(f"{section}.{key} = {value!r}: must be an integer")
        number: float = value
    else:
        number = finite_float(section, key, value)
    why = spec.refusal(number, upper=upper)
    if why:
        raise ParamError(f"{section}.{key} = {value!r}: {why}")
    return number


def check_drive_limits(ctrl: ControllerParams) -> None:
    """Refuse current limits above the drives' rating (:data:`I_RATED_ARM_A`, ...).

    For a controller that commands drives (the node); the Section V studies run
    :class:`ControllerParams` with ideal actuators and do not call it.
    """
    for key in ("i_max_arm_a", "i_max_wheel_a"):
        check_value("controller", key, CONTROLLER_SCHEMA[key], getattr(ctrl, key))
