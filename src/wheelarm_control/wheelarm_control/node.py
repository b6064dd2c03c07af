"""The transformation controller as a managed (lifecycle) ROS 2 node.

``ros2 run wheelarm_control controller --ros-args --params-file config/controller.yaml``

The node is a thin adapter: subscription callbacks copy the fields they need and
the receive time into latest-value slots; a timer on the node clock (ROS time, so
``use_sim_time`` works) runs, once per control period, the estimator
(:func:`wheelarm_control.estimator.estimate`), the supervisor
(:func:`wheelarm_control.supervisor.step`), fills reused messages and publishes them.

Conventions (REP-103; what the simulator produces and a robot driver must produce)
--------------------------------------------------------------------------------
* Frame ``base_link`` (REP-103): x forward, y left along the wheel axle, z up along
  the body when it stands upright. Every angle is positive about +y (right-hand
  rule): q1 > 0 tips the body's z axis towards +x, q2 > 0 rolls the robot towards +x
  (its position is r q2), q3 > 0 turns the arm from the body towards +x. In the
  four-wheeled start (q1 = +90 deg, q3 = -120 deg) the body lies along +x and the
  arms point up and back, 30 deg behind the vertical.
* ``imu/data`` (sensor_msgs/Imu): ``orientation`` is the attitude of ``base_link`` in a
  gravity-aligned frame (z up). The body pitch is the rotation about +y (right-hand
  rule, so q1 > 0 tips the body's z axis towards +x):
  ``q1 = atan2(2 (x z + w y), 1 - 2 (x^2 + y^2))``, which is exact for any pitch in
  (-180, 180] deg; a pure pitch is ``(x, y, z, w) = (0, sin(q1/2), 0, cos(q1/2))``.
  The robot starts in the four-wheeled mode at q1 = +90 deg and ends upright at 0.
* ``gyro/data`` (sensor_msgs/Imu, a separate rate gyro): ``angular_velocity.y`` is dq1
  [rad/s] about the same +y axis; its orientation is unused (covariance[0] = -1).
* ``joint_states`` (sensor_msgs/JointState): the joint angles as encoders measure
  them, each relative to its parent link and positive about +y:
  the wheel joints (``wheel_joints``, default wheel_left, wheel_right) give the wheel
  angle relative to the body, q2 - q1 (the model's q2 is the wheel's absolute
  rotation, so the node adds q1); the arm joints (``arm_joints``, default arm_left,
  arm_right) give q3, the arm relative to the body. Left and right are averaged for
  control. Positions only: dq2, dq3 are difference quotients of the encoder angles
  over the message stamps, optionally low-pass filtered (``velocity_filter_tau_s``).

Safety: a sensor not received within ``sensor_timeout_periods`` control periods,
a NaN/Inf anywhere in an input, unknown/missing/duplicate joint names or
mismatched array lengths, a non-unit quaternion, |q1| > ``q1_limit_deg`` or a
near-singular B put the node in FAULT: zero current, the reason in
``controller/state`` and a throttled log, latched until ``~/reset`` or ``~/start``
(or a new activation). No exception escapes a callback.

Services (std_srvs/Trigger): ``~/start`` configures and activates as needed, or
restarts the transformation when active; ``~/stop`` deactivates (zero current);
``~/reset`` clears a fault and restarts the estimator and supervisor.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from wheelarm_msgs.msg import ControllerState, MotorCommand

from . import stability
from .errors import ParamError
from .estimator import EstimatorState, estimate, initial_estimator_state
from .params import CONTROLLER_KEYS, ControllerParams, RobotParams, load_robot_params
from .qos import (
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    SENSOR_SUB_QOS,
    STATE_QOS,
    drop_builtin_event_handlers,
    no_events_pub,
    no_events_sub,
)
from .share import config_file
from .spin import make_executor, parse_node_args, spin_until_signal
from .supervisor import ControllerConfig, Mode, SupervisorState, fault, initial_state, make_config
from .supervisor import step as supervisor_step

__all__ = [
    "ControllerNode",
    "Runtime",
    "build_runtime",
    "main",
]

#: At exit, how long the last zero-current command may wait for its acknowledgements [s].
EXIT_ACK_TIMEOUT_S = 1.0

#: |quaternion norm - 1| beyond this is "not a unit quaternion".
QUATERNION_NORM_TOL = 1e-3

#: Node-only parameters and their defaults (the math keys come from ControllerParams).
NODE_DEFAULTS: dict[str, Any] = {
    "robot_params_file": "",
    "autostart": True,
    "wheel_joints": ["wheel_left", "wheel_right"],
    "arm_joints": ["arm_left", "arm_right"],
}

_DESCRIPTIONS: dict[str, str] = {
    "robot_params_file": "robot YAML (17 keys, SI); empty = config/robot.yaml of the package",
    "autostart": "configure and activate at start-up",
    "wheel_joints": "[left, right] wheel joint names in joint_states (angle rel. to the body)",
    "arm_joints": "[left, right] arm joint names in joint_states (q3, rel. to the body)",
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

_READ_ONLY = frozenset({"rate_hz"})

_MODE_NAMES = {int(m): m.name for m in Mode}


# ------------------------------------------------------------------ the runtime config


@dataclass(frozen=True, slots=True, eq=False)
class Runtime:
    """One consistent set of everything the callbacks and the tick read (swapped whole).

    Attributes
    ----------
    cfg : ControllerConfig
        Gains (LQR solved here, never in the tick) and limits.
    robot_file : str
        The robot YAML it was built from.
    joint_slot : dict[str, int]
        Joint name -> slot 0 wheel_left, 1 wheel_right, 2 arm_left, 3 arm_right.
    joint_names : tuple of 4 str
    period_ns : int
        Control period [ns].
    timeout_ns : int
        Sensor timeout [ns] = sensor_timeout_periods x period.
    tau_s : float
        Velocity filter time constant [s].
    gamma : float
        Theorem 1's gamma (NaN if Assumption 1 cannot be evaluated).
    assumption1 : dict[str, float]
        Margins of Assumption 1 (each must be > 0).
    """

    cfg: ControllerConfig
    robot_file: str
    joint_slot: dict[str, int]
    joint_names: tuple[str, str, str, str]
    period_ns: int
    timeout_ns: int
    tau_s: float
    gamma: float
    assumption1: dict[str, float]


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
    ctrl = ControllerParams.from_mapping({k: _plain(values[k]) for k in CONTROLLER_KEYS})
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
    period_ns = round(1e9 / ctrl.rate_hz)
    sec = stability.section4(robot, ctrl)
    return Runtime(
        cfg=cfg,
        robot_file=robot_file,
        joint_slot={n: i for i, n in enumerate(names)},
        joint_names=names,  # type: ignore[arg-type]
        period_ns=period_ns,
        timeout_ns=round(ctrl.sensor_timeout_periods * period_ns),
        tau_s=ctrl.velocity_filter_tau_s,
        gamma=sec.gamma,
        assumption1=stability.assumption1_margins(sec),
    )


def _plain(value: Any) -> Any:
    """A parameter value as plain Python (arrays become lists)."""
    if isinstance(value, str | bytes | bool | int | float) or value is None:
        return value
    return list(value)


def _set_stamp(stamp: Any, t_ns: int) -> None:
    """Fill a builtin_interfaces/Time from integer nanoseconds."""
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def _stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


_isfinite = math.isfinite


def _imu_nonfinite(msg: Imu) -> str:
    """Name of the first non-finite field of an Imu message, or ''."""
    o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
    # fast path: a sum of finite values is finite unless it overflows (then look closer)
    if _isfinite(o.x + o.y + o.z + o.w + w.x + w.y + w.z + a.x + a.y + a.z):
        return ""
    for name, v in (
        ("orientation.x", o.x), ("orientation.y", o.y), ("orientation.z", o.z),
        ("orientation.w", o.w), ("angular_velocity.x", w.x), ("angular_velocity.y", w.y),
        ("angular_velocity.z", w.z), ("linear_acceleration.x", a.x),
        ("linear_acceleration.y", a.y), ("linear_acceleration.z", a.z),
    ):  # fmt: skip
        if not _isfinite(v):
            return f"{name} = {v}"
    return ""


# ------------------------------------------------------------------ the node


class ControllerNode(LifecycleNode):
    """The lifecycle controller node.

    Parameters
    ----------
    node_name : str
    **kwargs
        Forwarded to ``LifecycleNode`` (``context``, ``parameter_overrides``, ``cli_args``...).

    Lifecycle: ``on_configure`` validates the parameters (FAILURE on a ParamError,
    logged), logs Proposition 1 and Assumption 1 margins and gamma, creates the
    publishers and subscriptions; ``on_activate`` resets the estimator and supervisor
    and starts the timer (no non-zero current before fresh measurements of all three
    sensors); ``on_deactivate`` publishes one zero command and stops the timer;
    ``on_cleanup``/``on_shutdown`` undo configure (safe twice); ``on_error`` commands
    zero current.
    """

    def __init__(self, node_name: str = "controller", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._names: list[str] = []
        self._declare_parameters()
        self._rt: Runtime | None = None
        self._pending: tuple[Runtime, dict[str, Any]] | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_post_set_parameters)

        self._cmd_pub: Any = None
        self._state_pub: Any = None
        self._diag_pub: Any = None
        self._subs: list[Any] = []
        self._timer: Any = None
        self._clock = self.get_clock()
        drop_builtin_event_handlers(self)  # /parameter_events, /clock: fewer waitables per spin

        self._cmd_msg = MotorCommand()
        self._state_msg = ControllerState()
        self._diag_msg = DiagnosticArray()
        self._reset_run()

        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        self.create_service(Trigger, "~/reset", self._srv_reset)

        if (
            self.get_parameter("autostart").value is True
            and self.trigger_configure() == TransitionCallbackReturn.SUCCESS
        ):
            self.trigger_activate()

    # ---------------------------------------------------------------- parameters

    def _declare_parameters(self) -> None:
        """Declare every parameter with a descriptor (unit and rule in the description)."""
        defaults: dict[str, Any] = dict(NODE_DEFAULTS)
        defaults.update(ControllerParams.defaults().to_mapping())
        for name, default in defaults.items():
            numeric = isinstance(default, float) or (
                isinstance(default, list) and isinstance(default[0], float)
            )
            desc = ParameterDescriptor(
                name=name,
                description=_DESCRIPTIONS.get(name, ""),
                read_only=name in _READ_ONLY,
                # numbers: accept 2 as well as 2.0 (the value is checked as a whole)
                dynamic_typing=numeric,
            )
            self.declare_parameter(name, default, desc)
            self._names.append(name)

    def _values(self) -> dict[str, Any]:
        """Current values of the node's own parameters."""
        return {p.name: p.value for p in self.get_parameters(self._names)}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a batch laid over the current values; change nothing here."""
        try:
            values = self._values()
            for p in params:
                if p.name not in values:
                    continue  # use_sim_time and other Node parameters
                if p.type_ == Parameter.Type.NOT_SET:
                    raise ParamError(f"controller.{p.name}: cannot be unset")
                values[p.name] = p.value
            rt = build_runtime(values)
        except ParamError as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=f"invalid parameters: {err!r}")
        self._pending = (rt, values)
        return SetParametersResult(successful=True)

    def _on_post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply the validated candidate atomically (one assignment)."""
        pending, self._pending = self._pending, None
        if pending is None or self._rt is None:
            return  # unconfigured: configure reads the values
        rt = pending[0]
        if rt.joint_names != self._rt.joint_names:
            self._joint_names_seen = None  # re-map the next message
        self._rt = rt
        changed = ", ".join(p.name for p in params)
        self.get_logger().info(f"parameters applied: {changed}")

    # ---------------------------------------------------------------- lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build and check the config; SUCCESS -> inactive, FAILURE -> unconfigured."""
        try:
            rt = build_runtime(self._values())
        except ParamError as err:
            self.get_logger().error(f"configure failed: {err}")
            return TransitionCallbackReturn.FAILURE
        self._rt = rt
        self._log_design(rt)
        drop_builtin_event_handlers(self)  # a /clock subscription made since __init__
        self._cmd_pub = self.create_publisher(
            MotorCommand, "motor_command", COMMAND_QOS, event_callbacks=no_events_pub()
        )
        self._state_pub = self.create_lifecycle_publisher(
            ControllerState, "controller/state", STATE_QOS, event_callbacks=no_events_pub()
        )
        self._diag_pub = self.create_lifecycle_publisher(
            DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS, event_callbacks=no_events_pub()
        )
        self._subs = [
            self.create_subscription(
                Imu, "imu/data", self._on_imu, SENSOR_SUB_QOS, event_callbacks=no_events_sub()
            ),
            self.create_subscription(
                Imu, "gyro/data", self._on_gyro, SENSOR_SUB_QOS, event_callbacks=no_events_sub()
            ),
            self.create_subscription(
                JointState,
                "joint_states",
                self._on_joints,
                SENSOR_SUB_QOS,
                event_callbacks=no_events_sub(),
            ),
        ]
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Reset the run and start the timer; SUCCESS -> active."""
        assert self._rt is not None
        self._reset_run()
        self._timer = self.create_timer(self._rt.period_ns * 1e-9, self._on_tick)
        self.get_logger().info(f"active at {self._rt.cfg.ctrl.rate_hz:g} Hz")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish one zero command and stop the timer; SUCCESS -> inactive."""
        self._stop_timer()
        self.send_zero(Mode.IDLE)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Undo configure (safe twice); SUCCESS -> unconfigured."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero current, then undo configure (safe twice); SUCCESS -> finalized."""
        self._stop_timer()
        self.send_zero(Mode.IDLE)
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Command zero current; SUCCESS -> unconfigured."""
        self._stop_timer()
        self.send_zero(Mode.FAULT)
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def _teardown(self) -> None:
        """Destroy what configure created (idempotent)."""
        self._stop_timer()
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._subs = []
        if self._cmd_pub is not None:
            self.destroy_publisher(self._cmd_pub)
            self._cmd_pub = None
        for attr in ("_state_pub", "_diag_pub"):
            pub = getattr(self, attr)
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
                setattr(self, attr, None)
        self._rt = None

    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state ('unconfigured', 'inactive', 'active', ...)."""
        return self._state_machine.current_state[1]

    @property
    def supervisor_state(self) -> SupervisorState:
        """The supervisor state of the current run (mode, fault reason)."""
        return self._sup

    @property
    def runtime(self) -> Runtime | None:
        """The configuration in force (None when unconfigured)."""
        return self._rt

    def _log_design(self, rt: Runtime) -> None:
        """Log Proposition 1 and Assumption 1 margins and gamma (configure time only)."""
        log = self.get_logger()
        ctrl = rt.cfg.ctrl
        log.info(
            f"robot {rt.robot_file}; lambda = ({ctrl.lambda1:g}, {ctrl.lambda2:g}, "
            f"{ctrl.lambda3:g}), K = ({ctrl.k1:g}, {ctrl.k2:g}), c = {ctrl.c:g}"
        )
        log.info(f"Proposition 1: 2 lambda2 M22 - M11 - M13 = {rt.cfg.proposition1_margin:.6g} > 0")
        bad = [k for k, v in rt.assumption1.items() if not v > 0.0]
        margins = ", ".join(f"{k} {v:.4g}" for k, v in rt.assumption1.items())
        if bad:
            log.warn(f"Assumption 1 does NOT hold ({', '.join(bad)}): {margins}")
        else:
            log.info(f"Assumption 1 holds: {margins}")
        log.info(f"Theorem 1: gamma = {rt.gamma:.6g}; K_lq = {rt.cfg.K_lq.round(4).tolist()}")

    # ---------------------------------------------------------------- run state

    def _reset_run(self) -> None:
        """Forget the measurements and restart the estimator and supervisor."""
        self._sup: SupervisorState = initial_state()
        self._est: EstimatorState = initial_estimator_state()
        self._input_fault = ""
        self._epoch_ns: int | None = None
        self._running = False  # all sensors were fresh once since activation/reset
        # latest-value slots (None = not received since activation)
        self._imu_rx_ns: int | None = None
        self._imu_q1 = math.nan
        self._gyro_rx_ns: int | None = None
        self._gyro_dq1 = math.nan
        self._joint_rx_ns: int | None = None
        self._joint_stamp_ns = 0
        self._joint_pos = [math.nan] * 4
        self._joint_names_seen: list[str] | None = None
        self._joint_map: list[int] = []
        self._x: tuple[float, ...] = (math.nan,) * 6
        # counters (diagnostics, controller/state)
        self._ticks = 0
        self._saturated_ticks = 0
        self._compute_max_s = 0.0
        self._last_fault_logged = ""

    def _latch_input_fault(self, reason: str) -> None:
        """Remember the first bad input until the next tick latches it."""
        if not self._input_fault:
            self._input_fault = reason

    # ---------------------------------------------------------------- subscriptions

    def _on_imu(self, msg: Imu) -> None:
        """Store q1 from the orientation (pitch about +y) and the receive time."""
        try:
            bad = _imu_nonfinite(msg)
            if bad:
                self._latch_input_fault(f"imu/data: non-finite {bad}")
                return
            o = msg.orientation
            x, y, z, w = o.x, o.y, o.z, o.w
            norm2 = x * x + y * y + z * z + w * w
            if abs(norm2 - 1.0) > 2.0 * QUATERNION_NORM_TOL:
                self._latch_input_fault(
                    f"imu/data: orientation is not a unit quaternion (norm {math.sqrt(norm2):.6g})"
                )
                return
            self._imu_q1 = math.atan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y))
            self._imu_rx_ns = self._clock.now().nanoseconds
        except Exception as err:
            self._latch_input_fault(f"imu/data: bad message: {err!r}")

    def _on_gyro(self, msg: Imu) -> None:
        """Store dq1 = angular_velocity.y and the receive time."""
        try:
            bad = _imu_nonfinite(msg)
            if bad:
                self._latch_input_fault(f"gyro/data: non-finite {bad}")
                return
            self._gyro_dq1 = msg.angular_velocity.y
            self._gyro_rx_ns = self._clock.now().nanoseconds
        except Exception as err:
            self._latch_input_fault(f"gyro/data: bad message: {err!r}")

    def _on_joints(self, msg: JointState) -> None:
        """Store the four encoder angles (by name), the stamp and the receive time."""
        try:
            names = msg.name
            pos = msg.position
            n = len(names)
            if (
                len(pos) != n
                or (msg.velocity and len(msg.velocity) != n)
                or (msg.effort and len(msg.effort) != n)
            ):
                self._latch_input_fault(
                    f"joint_states: array lengths differ (name {n}, position {len(pos)}, "
                    f"velocity {len(msg.velocity)}, effort {len(msg.effort)})"
                )
                return
            if names != self._joint_names_seen and not self._map_joints(names):
                return
            for seq in (pos, msg.velocity, msg.effort):
                for v in seq:
                    if not _isfinite(v):
                        self._latch_input_fault(f"joint_states: non-finite value {v}")
                        return
            out = self._joint_pos
            for i, slot in enumerate(self._joint_map):
                out[slot] = pos[i]
            stamp = _stamp_ns(msg.header.stamp)
            rx = self._clock.now().nanoseconds
            self._joint_stamp_ns = stamp if stamp > 0 else rx
            self._joint_rx_ns = rx
        except Exception as err:
            self._latch_input_fault(f"joint_states: bad message: {err!r}")

    def _map_joints(self, names: list[str]) -> bool:
        """Map message indices to slots; latch a fault on unknown/missing/duplicate names."""
        rt = self._rt
        if rt is None:
            return False
        slot = rt.joint_slot
        unknown = [n for n in names if n not in slot]
        missing = [n for n in rt.joint_names if n not in names]
        if unknown or missing or len(set(names)) != len(names):
            self._latch_input_fault(
                f"joint_states: joint names {list(names)!r} do not match "
                f"{list(rt.joint_names)!r} (unknown {unknown}, missing {missing})"
            )
            return False
        self._joint_map = [slot[n] for n in names]
        self._joint_names_seen = list(names)
        return True

    # ---------------------------------------------------------------- the tick

    def _on_tick(self) -> None:
        """Timer callback: one control period. Never raises."""
        try:
            self._tick()
        except Exception as err:
            self._sup = fault(self._sup, f"internal error in the control step: {err!r}")
            self.send_zero(Mode.FAULT)

    def _tick(self) -> None:
        w0 = time.perf_counter()
        now_ns = self._clock.now().nanoseconds
        rt = self._rt
        if rt is None:
            return
        if self._epoch_ns is None:
            self._epoch_ns = now_ns
        t_s = (now_ns - self._epoch_ns) * 1e-9
        sup = self._sup
        out = None
        waiting = False
        if sup.mode != Mode.FAULT:
            if self._input_fault:
                sup = fault(sup, self._input_fault)
            elif not self._running:
                # start-up: IDLE (zero current) until all three sensors are fresh
                timeout = rt.timeout_ns
                waiting = not all(
                    rx is not None and now_ns - rx <= timeout
                    for rx in (self._imu_rx_ns, self._gyro_rx_ns, self._joint_rx_ns)
                )
                self._running = not waiting
            else:
                timeout = rt.timeout_ns
                for topic, rx in (
                    ("imu/data", self._imu_rx_ns),
                    ("gyro/data", self._gyro_rx_ns),
                    ("joint_states", self._joint_rx_ns),
                ):
                    if now_ns - rx > timeout:  # type: ignore[operator]
                        sup = fault(
                            sup,
                            f"{topic} stale: last received {(now_ns - rx) * 1e-9:.3f} s ago "
                            f"(timeout {timeout * 1e-9:.3f} s)",
                        )
                        break
        if sup.mode != Mode.FAULT and not waiting:
            p = self._joint_pos
            x, self._est = estimate(
                self._est,
                self._imu_q1,
                self._gyro_dq1,
                0.5 * (p[0] + p[1]) + self._imu_q1,  # wheel encoder is relative to the body
                0.5 * (p[2] + p[3]),
                (self._joint_stamp_ns - self._epoch_ns) * 1e-9,
                rt.tau_s,
            )
            self._x = x
            out = supervisor_step(rt.cfg, sup, x, t_s)
            sup = out.state
        self._sup = sup
        self._ticks += 1

        mode = Mode.IDLE if waiting else sup.mode
        cmd = self._cmd_msg
        _set_stamp(cmd.header.stamp, now_ns)
        st = self._state_msg
        st.header.stamp = cmd.header.stamp
        if out is not None and sup.mode != Mode.FAULT:
            u1, u2 = out.u_a
            st.theta_g_rad = out.theta_g
            st.dtheta_g_rad_s = out.dtheta_g
            st.s1 = out.s1
            st.s2 = out.s2
            st.det_b = out.det_B
            st.saturated = out.saturated
            if out.saturated:
                self._saturated_ticks += 1
        else:
            u1 = u2 = 0.0
            st.theta_g_rad = st.dtheta_g_rad_s = st.s1 = st.s2 = st.det_b = math.nan
            st.saturated = False
        cmd.arm_current_a = u1
        cmd.wheel_current_a = u2
        cmd.mode = int(mode)
        self._cmd_pub.publish(cmd)

        x = self._x
        st.mode = int(mode)
        st.q_rad[0], st.q_rad[1], st.q_rad[2] = x[0], x[1], x[2]
        st.dq_rad_s[0], st.dq_rad_s[1], st.dq_rad_s[2] = x[3], x[4], x[5]
        st.arm_current_a = u1
        st.wheel_current_a = u2
        st.switch_time_s = sup.switch_time_s
        st.fault_reason = sup.fault_reason
        compute = time.perf_counter() - w0
        st.compute_time_s = compute
        self._state_pub.publish(st)

        if compute > self._compute_max_s:
            self._compute_max_s = compute
        if sup.mode == Mode.FAULT and sup.fault_reason != self._last_fault_logged:
            self._last_fault_logged = sup.fault_reason
            self.get_logger().error(f"FAULT: {sup.fault_reason}", throttle_duration_sec=1.0)
        if self._ticks % max(1, round(rt.cfg.ctrl.rate_hz)) == 0:
            self._publish_diagnostics(rt, mode, now_ns)

    def send_zero(self, mode: Mode, wait_acked_s: float = 0.0) -> None:
        """Publish one zero-current command now (deactivate, error, shutdown, faults).

        With ``wait_acked_s`` > 0 (at process exit) wait up to that long [s, wall] until
        every reliable subscriber has acknowledged it, so it is not lost with the process.
        """
        pub = self._cmd_pub
        if pub is None:
            return
        try:
            cmd = self._cmd_msg
            _set_stamp(cmd.header.stamp, self._clock.now().nanoseconds)
            cmd.arm_current_a = 0.0
            cmd.wheel_current_a = 0.0
            cmd.mode = int(mode)
            pub.publish(cmd)
            if wait_acked_s > 0.0 and not pub.wait_for_all_acked(Duration(seconds=wait_acked_s)):
                self.get_logger().warn("zero current not acknowledged by every subscriber")
        except Exception as err:
            self.get_logger().warn(f"could not send zero current: {err!r}")

    def _publish_diagnostics(self, rt: Runtime, mode: Mode, now_ns: int) -> None:
        """The ~1 Hz /diagnostics status (mode, counters, per-side joints, design)."""
        sup = self._sup
        status = DiagnosticStatus()
        status.name = f"{self.get_name()}: transformation controller"
        status.hardware_id = "wheelarm"
        if mode == Mode.FAULT:
            status.level = DiagnosticStatus.ERROR
            status.message = f"FAULT: {sup.fault_reason}"
        elif mode == Mode.IDLE:
            status.level = DiagnosticStatus.WARN
            status.message = "IDLE: waiting for imu/data, gyro/data and joint_states"
        else:
            status.level = DiagnosticStatus.OK
            status.message = _MODE_NAMES[int(mode)]
        p = self._joint_pos
        x = self._x
        values = {
            "mode": _MODE_NAMES[int(mode)],
            "ticks": str(self._ticks),
            "saturated_ticks": str(self._saturated_ticks),
            "compute_time_max_s": f"{self._compute_max_s:.6f}",
            "q1_deg": f"{math.degrees(x[0]):.3f}",
            "q2_deg": f"{math.degrees(x[1]):.3f}",
            "q3_deg": f"{math.degrees(x[2]):.3f}",
            "wheel_left_rad": f"{p[0]:.6f}",
            "wheel_right_rad": f"{p[1]:.6f}",
            "arm_left_rad": f"{p[2]:.6f}",
            "arm_right_rad": f"{p[3]:.6f}",
            "wheel_left_minus_right_rad": f"{p[0] - p[1]:.6f}",
            "arm_left_minus_right_rad": f"{p[2] - p[3]:.6f}",
            "switch_time_s": f"{sup.switch_time_s:.3f}",
            "proposition1_margin": f"{rt.cfg.proposition1_margin:.6g}",
            "gamma": f"{rt.gamma:.6g}",
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        diag = self._diag_msg
        _set_stamp(diag.header.stamp, now_ns)
        diag.status = [status]
        self._diag_pub.publish(diag)
        self._compute_max_s = 0.0

    # ---------------------------------------------------------------- services

    def _srv_start(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Configure and activate as needed; when active, restart the transformation."""
        try:
            label = self.lifecycle_state()
            if label == "unconfigured":
                if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                    response.success, response.message = False, "configure failed (see log)"
                    return response
                label = self.lifecycle_state()
            if label == "inactive":
                ok = self.trigger_activate() == TransitionCallbackReturn.SUCCESS
                response.success = ok
                response.message = "activated" if ok else "activate failed"
            elif label == "active":
                self._reset_run()
                response.success, response.message = True, "restarted"
            else:
                response.success, response.message = False, f"cannot start from {label}"
        except Exception as err:
            response.success, response.message = False, f"start failed: {err!r}"
        return response

    def _srv_stop(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Deactivate (one zero command, timer stopped)."""
        try:
            if self.lifecycle_state() != "active":
                response.success, response.message = False, "not active"
                return response
            ok = self.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
            response.success, response.message = ok, "deactivated" if ok else "deactivate failed"
        except Exception as err:
            response.success, response.message = False, f"stop failed: {err!r}"
        return response

    def _srv_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Clear a fault and restart the estimator and supervisor (fresh data required)."""
        try:
            reason = self._sup.fault_reason
            self._reset_run()
            response.success = True
            response.message = f"reset (cleared fault: {reason})" if reason else "reset"
        except Exception as err:
            response.success, response.message = False, f"reset failed: {err!r}"
        return response


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_control controller``.

    ``argv`` is the whole command line (as ``sys.argv``), ROS arguments included.
    SIGINT and SIGTERM end it normally, after one zero-current command.
    """
    args = parse_node_args("controller", argv)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = ControllerNode()
        executor = make_executor(args.executor)
        executor.add_node(node)
        spin_until_signal(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.send_zero(Mode.IDLE, wait_acked_s=EXIT_ACK_TIMEOUT_S)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
