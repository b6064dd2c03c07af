"""The simulator node: the nonlinear plant in place of the robot, over ROS 2 topics.

``ros2 run wheelarm_sim simulator --ros-args --params-file config/simulator.yaml``

It integrates the model (1)-(2) with RK4 at ``physics_rate_hz`` (1 kHz) through the
lean single-state path :func:`wheelarm_sim.plant.rk4_steps`, holds the latest
``motor_command`` (zero-order hold), and publishes what the robot's sensors would:
``imu/data``, ``gyro/data`` and ``joint_states`` at their own rates (through the
sensor models of :mod:`wheelarm_sim.sensors`), plus the true state on
``sim/true_state`` (JointState named q1, q2, q3: positions [rad], velocities [rad/s]).
The conventions are exactly the inverse of the controller's
(:mod:`wheelarm_control.node`): pure pitch quaternion ``(0, sin(q1/2), 0, cos(q1/2))``
of ``base_link``, gyro ``angular_velocity.y = dq1``, wheel joints = wheel angle
relative to the body ``q2 - q1``, arm joints = ``q3``.

Start-up. The plant is held in its initial pose (the robot resting on its four
wheels: the ground contact is what the model lacks) until the first command in
mode SMC or LQR arrives; sensors are published from t = 0 on. Plant time, the push
time and ``duration_s`` count from that first command.

Clocks (``clock_mode``):

* ``lockstep``: the simulator owns ROS time and publishes ``/clock``. Each period of
  ``controller_rate_hz`` it integrates, publishes the sensors sampled in the period
  (stamped with their sample times), then ``/clock`` at the period's end, and waits
  for the command stamped with that time before advancing again. Run the controller
  with ``use_sim_time:=true``: the loop is then deterministic and runs as fast as the
  machine allows. Before the first command (discovery, configure) it advances one
  period per wall period. A command that has not arrived within ``command_timeout_s``
  (wall) is reported (throttled log, counter) and then, per ``command_timeout_action``,
  the period is run with zero current (``zero``) or the sensors and clock are sent
  again and it keeps waiting (``wait``), never silently forever.
* ``realtime``: a wall timer; the plant follows the steady clock, stamps are the
  node's clock (system time), the command is applied when it arrives.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from wheelarm_control.errors import ParamError
from wheelarm_control.model import model_constants
from wheelarm_control.params import ROBOT_KEYS, RobotParams, load_robot_params
from wheelarm_control.qos import (
    CLOCK_PUB_QOS,
    COMMAND_QOS,
    SENSOR_PUB_QOS,
    drop_builtin_event_handlers,
    no_events_pub,
    no_events_sub,
)
from wheelarm_control.share import config_file
from wheelarm_control.spin import make_executor, parse_node_args, spin_until_signal
from wheelarm_msgs.msg import MotorCommand

from .plant import rk4_steps
from .sensors import SENSOR_KEYS, DelayLine, SensorModel, SensorParams

__all__ = ["SIM_DEFAULTS", "SimConfig", "SimulatorNode", "main", "sim_config"]

_LIVE_MODES = (MotorCommand.MODE_SMC, MotorCommand.MODE_LQR)

#: Simulator parameters and their defaults (= config/simulator.yaml).
SIM_DEFAULTS: dict[str, Any] = {
    "robot_params_file": "",
    "clock_mode": "lockstep",
    "controller_rate_hz": 100.0,
    "physics_rate_hz": 1000.0,
    "imu_rate_hz": 100.0,
    "gyro_rate_hz": 100.0,
    "joint_states_rate_hz": 100.0,
    "true_state_rate_hz": 100.0,
    "initial_q1_deg": 90.0,
    "initial_q3_deg": -120.0,
    "duration_s": 0.0,
    "command_timeout_s": 1.0,
    "command_timeout_action": "zero",
    "frame_id": "base_link",
    "wheel_joints": ["wheel_left", "wheel_right"],
    "arm_joints": ["arm_left", "arm_right"],
    "seed": 0,
    **{k: (0 if k == "encoder_counts_per_rev" else 0.0) for k in SENSOR_KEYS},
    "push_torque_nm": 0.0,
    "push_start_s": 0.0,
    "push_duration_s": 0.0,
    "plant_i_max_arm_a": 0.0,
    "plant_i_max_wheel_a": 0.0,
    **{f"plant_scale.{k}": 1.0 for k in ROBOT_KEYS},
}

_DESCRIPTIONS: dict[str, str] = {
    "robot_params_file": "robot YAML; empty = config/robot.yaml of wheelarm_control",
    "clock_mode": "lockstep (publish /clock, wait for each command) or realtime (wall timer)",
    "controller_rate_hz": "lockstep: advance one 1/controller_rate_hz per command [Hz]",
    "physics_rate_hz": "RK4 rate [Hz]; the other rates must divide it",
    "imu_rate_hz": "imu/data rate [Hz]",
    "gyro_rate_hz": "gyro/data rate [Hz]",
    "joint_states_rate_hz": "joint_states rate [Hz]",
    "true_state_rate_hz": "sim/true_state rate [Hz]",
    "initial_q1_deg": "initial body pitch q1(0) [deg] (four-wheeled mode: 90)",
    "initial_q3_deg": "initial arm angle q3(0) [deg]",
    "duration_s": "stop after this plant time from the first command [s]; 0 = never",
    "command_timeout_s": "lockstep: wall time to wait for a command before reporting [s]",
    "command_timeout_action": "lockstep, after a timeout: zero (advance, zero current) | wait",
    "frame_id": "frame_id of the IMU messages",
    "wheel_joints": "[left, right] wheel joint names (angle rel. to the body, q2 - q1)",
    "arm_joints": "[left, right] arm joint names (q3)",
    "seed": "seed of the sensor models' random generator",
    "imu_noise_std_rad": "IMU pitch white noise std [rad], 0 = off",
    "gyro_noise_std_rad_s": "gyro white noise std [rad/s], 0 = off",
    "gyro_bias_rad_s": "gyro constant bias [rad/s]",
    "encoder_counts_per_rev": "encoder quantisation [counts/rev], 0 = off",
    "imu_latency_s": "IMU sample-to-delivery delay [s]",
    "gyro_latency_s": "gyro sample-to-delivery delay [s]",
    "joint_latency_s": "joint_states sample-to-delivery delay [s]",
    "drop_probability": "probability that a sensor message is lost, in [0, 1)",
    "push_torque_nm": "external pitch torque on the body [N m] (a push)",
    "push_start_s": "push start, plant time from the first command [s]",
    "push_duration_s": "push duration [s], 0 = no push",
    "plant_i_max_arm_a": "plant arm drive current limit [A], 0 = none",
    "plant_i_max_wheel_a": "plant wheel drive current limit [A], 0 = none",
}


@dataclass(frozen=True, slots=True)
class SimConfig:
    """The simulator's validated configuration (ROS-free).

    Times are integer nanoseconds or physics steps so that lockstep is exact.
    """

    robot: RobotParams
    """The plant's robot (with the plant_scale mismatch factors applied)."""
    lockstep: bool
    dt_ns: int
    """Physics step [ns]."""
    steps_per_period: int
    """Physics steps per controller period (lockstep advance)."""
    every_imu: int
    every_gyro: int
    every_joints: int
    every_true: int
    """Physics steps between samples of each sensor / of sim/true_state."""
    x0: tuple[float, float, float, float, float, float]
    duration_steps: int
    """0 = run forever."""
    command_timeout_s: float
    timeout_zero: bool
    frame_id: str
    joint_names: tuple[str, str, str, str]
    seed: int
    sensors: SensorParams
    push_torque_nm: float
    push_start_step: int
    push_end_step: int
    i_max_arm_a: float
    i_max_wheel_a: float


def _every(key: str, rate: Any, physics_hz: float) -> int:
    """Physics steps per sample of a rate that must divide the physics rate."""
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate > 0:
        raise ParamError(f"simulator.{key} = {rate!r}: must be a number > 0")
    n = physics_hz / float(rate)
    if abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise ParamError(
            f"simulator.{key} = {rate!r}: must divide physics_rate_hz = {physics_hz:g}"
        )
    return round(n)


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParamError(f"simulator.{key} = {value!r}: must be a finite number")
    return float(value)


def _pair(key: str, value: Any) -> tuple[str, str]:
    if (
        isinstance(value, str)
        or len(value) != 2
        or not all(isinstance(v, str) and v for v in value)
    ):
        raise ParamError(f"simulator.{key} = {value!r}: must be 2 non-empty names [left, right]")
    return str(value[0]), str(value[1])


def sim_config(values: dict[str, Any]) -> SimConfig:
    """Validate the simulator parameters (every key of :data:`SIM_DEFAULTS`).

    Raises
    ------
    ParamError
        Naming the key, the value and the rule.
    """
    unknown = sorted(set(values) - set(SIM_DEFAULTS))
    if unknown:
        raise ParamError(f"simulator: unknown key(s) {', '.join(unknown)}")
    v = {**SIM_DEFAULTS, **values}
    path = str(v["robot_params_file"]) or str(config_file("robot.yaml"))
    robot = load_robot_params(path)
    scale = {k: _number(f"plant_scale.{k}", v[f"plant_scale.{k}"]) for k in ROBOT_KEYS}
    robot = robot.scaled({k: f for k, f in scale.items() if f != 1.0})
    mode = v["clock_mode"]
    if mode not in ("lockstep", "realtime"):
        raise ParamError(f"simulator.clock_mode = {mode!r}: must be lockstep or realtime")
    physics = _number("physics_rate_hz", v["physics_rate_hz"])
    if not physics > 0:
        raise ParamError(f"simulator.physics_rate_hz = {physics!r}: must be > 0")
    dt_ns = round(1e9 / physics)
    if abs(dt_ns - 1e9 / physics) > 1e-6:
        raise ParamError(f"simulator.physics_rate_hz = {physics!r}: 1/rate must be whole ns")
    action = v["command_timeout_action"]
    if action not in ("zero", "wait"):
        raise ParamError(f"simulator.command_timeout_action = {action!r}: must be zero or wait")
    timeout = _number("command_timeout_s", v["command_timeout_s"])
    if not timeout > 0:
        raise ParamError(f"simulator.command_timeout_s = {timeout!r}: must be > 0")
    duration = _number("duration_s", v["duration_s"])
    if duration < 0:
        raise ParamError(f"simulator.duration_s = {duration!r}: must be >= 0")
    names = (*_pair("wheel_joints", v["wheel_joints"]), *_pair("arm_joints", v["arm_joints"]))
    seed = v["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParamError(f"simulator.seed = {seed!r}: must be an integer >= 0")
    sensors = SensorParams.from_mapping({k: v[k] for k in SENSOR_KEYS})
    push_dur = _number("push_duration_s", v["push_duration_s"])
    if push_dur < 0:
        raise ParamError(f"simulator.push_duration_s = {push_dur!r}: must be >= 0")
    push_start = round(_number("push_start_s", v["push_start_s"]) * physics)
    i_arm = _number("plant_i_max_arm_a", v["plant_i_max_arm_a"])
    i_wheel = _number("plant_i_max_wheel_a", v["plant_i_max_wheel_a"])
    for key, lim in (("plant_i_max_arm_a", i_arm), ("plant_i_max_wheel_a", i_wheel)):
        if lim < 0:
            raise ParamError(f"simulator.{key} = {lim!r}: must be >= 0 (0 = no limit)")
    q1 = math.radians(_number("initial_q1_deg", v["initial_q1_deg"]))
    q3 = math.radians(_number("initial_q3_deg", v["initial_q3_deg"]))
    return SimConfig(
        robot=robot,
        lockstep=mode == "lockstep",
        dt_ns=dt_ns,
        steps_per_period=_every("controller_rate_hz", v["controller_rate_hz"], physics),
        every_imu=_every("imu_rate_hz", v["imu_rate_hz"], physics),
        every_gyro=_every("gyro_rate_hz", v["gyro_rate_hz"], physics),
        every_joints=_every("joint_states_rate_hz", v["joint_states_rate_hz"], physics),
        every_true=_every("true_state_rate_hz", v["true_state_rate_hz"], physics),
        x0=(q1, 0.0, q3, 0.0, 0.0, 0.0),
        duration_steps=round(duration * physics),
        command_timeout_s=timeout,
        timeout_zero=action == "zero",
        frame_id=str(v["frame_id"]),
        joint_names=names,  # type: ignore[arg-type]
        seed=seed,
        sensors=sensors,
        push_torque_nm=_number("push_torque_nm", v["push_torque_nm"]),
        push_start_step=push_start,
        push_end_step=push_start + round(push_dur * physics),
        i_max_arm_a=i_arm if i_arm > 0 else math.inf,
        i_max_wheel_a=i_wheel if i_wheel > 0 else math.inf,
    )


def _set_stamp(stamp: Any, t_ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


class SimulatorNode(Node):
    """The simulator node (a plain node: it is the hardware, not a controller).

    Parameters
    ----------
    node_name : str
    on_done : callable or None
        Called once with the summary dict when ``duration_s`` is reached.
    **kwargs
        Forwarded to ``Node`` (``context``, ``parameter_overrides``, ``cli_args``...).

    Raises
    ------
    ParamError
        If a parameter is invalid (the node is then not usable).
    """

    def __init__(
        self,
        node_name: str = "simulator",
        *,
        on_done: Callable[[dict[str, Any]], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        for name, default in SIM_DEFAULTS.items():
            numeric = isinstance(default, float)
            self.declare_parameter(
                name,
                default,
                ParameterDescriptor(
                    description=_DESCRIPTIONS.get(name, "plant/controller mismatch factor [-]"),
                    read_only=True,
                    dynamic_typing=numeric,
                ),
            )
        values = {p.name: p.value for p in self.get_parameters(list(SIM_DEFAULTS))}
        values = {k: (list(v) if isinstance(v, list | tuple) or hasattr(v, "tolist") else v)
                  for k, v in values.items()}  # fmt: skip
        cfg = sim_config(values)
        self.cfg = cfg
        self._on_done = on_done
        self._k = model_constants(cfg.robot)
        self._sensors = SensorModel(cfg.sensors, np.random.default_rng(cfg.seed))
        sp = cfg.sensors
        self._imu_q = DelayLine[tuple[int, float]](round(sp.imu_latency_s * 1e9))
        self._gyro_q = DelayLine[tuple[int, float]](round(sp.gyro_latency_s * 1e9))
        self._joint_q = DelayLine[tuple[int, float, float]](round(sp.joint_latency_s * 1e9))

        # plant state
        self._x: tuple[float, ...] = cfg.x0
        self._u = (0.0, 0.0)
        self._j = 0  # physics steps since t = 0
        self._live_j: int | None = None  # step of the first SMC/LQR command
        self.done = False
        self.summary: dict[str, Any] = {}
        # counters
        self.periods = 0
        self.command_timeouts = 0
        self.late_commands = 0
        self.bad_commands = 0
        self.realtime_overruns = 0
        self.max_abs_q2 = 0.0
        self._wall_live: float | None = None

        # messages, reused
        self._imu_msg = Imu()
        self._imu_msg.header.frame_id = cfg.frame_id
        self._imu_msg.angular_velocity_covariance[0] = -1.0
        self._imu_msg.linear_acceleration_covariance[0] = -1.0
        self._imu_msg.orientation_covariance[0] = sp.imu_noise_std_rad**2
        self._gyro_msg = Imu()
        self._gyro_msg.header.frame_id = cfg.frame_id
        self._gyro_msg.orientation_covariance[0] = -1.0
        self._gyro_msg.linear_acceleration_covariance[0] = -1.0
        self._gyro_msg.angular_velocity_covariance[4] = sp.gyro_noise_std_rad_s**2
        self._joint_msg = JointState()
        self._joint_msg.name = list(cfg.joint_names)
        self._joint_msg.position = [0.0, 0.0, 0.0, 0.0]  # filled in place from here on
        self._true_msg = JointState()
        self._true_msg.name = ["q1", "q2", "q3"]
        self._true_msg.position = [0.0, 0.0, 0.0]
        self._true_msg.velocity = [0.0, 0.0, 0.0]
        self._clock_msg = ClockMsg()

        self._imu_pub = self.create_publisher(
            Imu, "imu/data", SENSOR_PUB_QOS, event_callbacks=no_events_pub()
        )
        self._gyro_pub = self.create_publisher(
            Imu, "gyro/data", SENSOR_PUB_QOS, event_callbacks=no_events_pub()
        )
        self._joint_pub = self.create_publisher(
            JointState, "joint_states", SENSOR_PUB_QOS, event_callbacks=no_events_pub()
        )
        self._true_pub = self.create_publisher(
            JointState, "sim/true_state", SENSOR_PUB_QOS, event_callbacks=no_events_pub()
        )
        self._cmd_sub = self.create_subscription(
            MotorCommand,
            "motor_command",
            self._on_command,
            COMMAND_QOS,
            event_callbacks=no_events_sub(),
        )
        drop_builtin_event_handlers(self)  # /parameter_events: fewer waitables per spin
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period_s = cfg.steps_per_period * cfg.dt_ns * 1e-9
        if cfg.lockstep:
            self._t0_ns = 0
            self._clock_pub = self.create_publisher(
                ClockMsg, "/clock", CLOCK_PUB_QOS, event_callbacks=no_events_pub()
            )
            self._waiting_since = time.monotonic()
            self._watchdog = self.create_timer(period_s, self._on_watchdog, clock=steady)
        else:
            self._t0_ns = self.get_clock().now().nanoseconds
            self._wall0 = time.monotonic()
            self._rt_timer = self.create_timer(cfg.dt_ns * 1e-9, self._on_realtime, clock=steady)
        self._sample(0)
        self._deliver(0)
        self._publish_true(0)
        if cfg.lockstep:
            self._publish_clock()
        self.get_logger().info(
            f"{'lockstep' if cfg.lockstep else 'realtime'} simulation from "
            f"q1 = {math.degrees(cfg.x0[0]):g} deg, q3 = {math.degrees(cfg.x0[2]):g} deg; "
            f"RK4 at {1e9 / cfg.dt_ns:g} Hz"
        )

    # ---------------------------------------------------------------- state access

    @property
    def t_s(self) -> float:
        """Simulation time [s] since the node started (= ROS time in lockstep)."""
        return self._j * self.cfg.dt_ns * 1e-9

    @property
    def plant_time_s(self) -> float:
        """Plant time [s] since the first SMC/LQR command (0 while held)."""
        return 0.0 if self._live_j is None else (self._j - self._live_j) * self.cfg.dt_ns * 1e-9

    @property
    def live(self) -> bool:
        """Whether the plant integrates (a SMC/LQR command has arrived)."""
        return self._live_j is not None

    @property
    def x(self) -> tuple[float, ...]:
        """The true state [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s."""
        return self._x

    # ---------------------------------------------------------------- commands

    def _on_command(self, msg: MotorCommand) -> None:
        try:
            u1, u2 = msg.arm_current_a, msg.wheel_current_a
            if not (math.isfinite(u1) and math.isfinite(u2)):
                self.bad_commands += 1
                self.get_logger().warn(
                    f"non-finite command ({u1}, {u2}): applying zero", throttle_duration_sec=1.0
                )
                u1 = u2 = 0.0
            cfg = self.cfg
            u = (_clip(u1, cfg.i_max_arm_a), _clip(u2, cfg.i_max_wheel_a))
            if not cfg.lockstep:
                self._u = u
                if self._live_j is None and msg.mode in _LIVE_MODES:
                    self._go_live()
                return
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if stamp != self._t0_ns + self._j * cfg.dt_ns or self.done:
                self.late_commands += 1
                return
            if self._live_j is None and msg.mode in _LIVE_MODES:
                self._go_live()
            self._u = u
            self._advance_period()
        except Exception as err:
            self.get_logger().error(f"command handling failed: {err!r}", throttle_duration_sec=1.0)

    def _go_live(self) -> None:
        self._live_j = self._j
        self._wall_live = time.monotonic()
        self.get_logger().info(f"first command at t = {self.t_s:.3f} s: plant released")

    def _on_watchdog(self) -> None:
        """Lockstep: advance while the plant is held; report a command that is late."""
        try:
            if self.done:
                return
            waited = time.monotonic() - self._waiting_since
            if self._live_j is None:
                if waited >= 0.9 * self.cfg.steps_per_period * self.cfg.dt_ns * 1e-9:
                    self._advance_period()
                return
            if waited < self.cfg.command_timeout_s:
                return
            self.command_timeouts += 1
            self.get_logger().warn(
                f"no command for t = {self.t_s:.3f} s within {self.cfg.command_timeout_s:g} s "
                f"(wall); {'advancing with zero current' if self.cfg.timeout_zero else 'waiting'}"
                f" ({self.command_timeouts} timeouts)",
                throttle_duration_sec=1.0,
            )
            if self.cfg.timeout_zero:
                self._u = (0.0, 0.0)
                self._advance_period()
            else:
                self._waiting_since = time.monotonic()
                self._republish()
        except Exception as err:
            self.get_logger().error(f"watchdog failed: {err!r}", throttle_duration_sec=1.0)

    def _on_realtime(self) -> None:
        """Realtime: integrate up to the steady clock (at most 0.1 s per call)."""
        try:
            if self.done:
                return
            target = int((time.monotonic() - self._wall0) * 1e9) // self.cfg.dt_ns
            if target - self._j > 100:
                # fell behind (machine busy): skip wall time rather than spiral, and count it
                self.realtime_overruns += 1
                self._wall0 += (target - self._j - 100) * self.cfg.dt_ns * 1e-9
                target = self._j + 100
            if target > self._j:
                self._advance_to(target)
        except Exception as err:
            self.get_logger().error(f"realtime step failed: {err!r}", throttle_duration_sec=1.0)

    # ---------------------------------------------------------------- stepping

    def _advance_period(self) -> None:
        """Lockstep: one controller period, then /clock; start waiting for its command."""
        self._advance_to(self._j + self.cfg.steps_per_period)
        if self.cfg.lockstep and not self.done:
            self.periods += 1
            self._publish_clock()
            self._waiting_since = time.monotonic()

    def _advance_to(self, target: int) -> None:
        """Integrate to physics step `target`, sampling and delivering sensors on the way."""
        cfg = self.cfg
        j = self._j
        ev = (cfg.every_imu, cfg.every_gyro, cfg.every_joints, cfg.every_true)
        while j < target:
            # next event: a sample, a push edge, the end of the run or the target
            nxt = target
            for e in ev:
                n = (j // e + 1) * e
                if n < nxt:
                    nxt = n
            live = self._live_j
            tau = 0.0
            if live is not None:
                p = j - live
                if cfg.push_torque_nm != 0.0:
                    if p < cfg.push_start_step:
                        nxt = min(nxt, live + cfg.push_start_step)
                    elif p < cfg.push_end_step:
                        nxt = min(nxt, live + cfg.push_end_step)
                        tau = cfg.push_torque_nm
                if cfg.duration_steps:
                    nxt = min(nxt, live + cfg.duration_steps)
                self._x = rk4_steps(self._k, self._x, self._u, cfg.dt_ns * 1e-9, nxt - j, tau)
                q2 = abs(self._x[1])
                if q2 > self.max_abs_q2:
                    self.max_abs_q2 = q2
            j = nxt
            self._j = j
            self._sample(j)
            self._deliver(j)
            if j % cfg.every_true == 0:
                self._publish_true(j)
            if live is not None and cfg.duration_steps and j - live >= cfg.duration_steps:
                self._finish()
                return

    def _sample(self, j: int) -> None:
        """Take the samples due at step j (noise drawn in a fixed order) and queue them."""
        cfg = self.cfg
        x = self._x
        t_ns = self._t0_ns + j * cfg.dt_ns
        s = self._sensors
        if j % cfg.every_imu == 0:
            self._imu_q.push(t_ns, (t_ns, s.imu_pitch(x[0])))
        if j % cfg.every_gyro == 0:
            self._gyro_q.push(t_ns, (t_ns, s.gyro_rate(x[3])))
        if j % cfg.every_joints == 0:
            self._joint_q.push(t_ns, (t_ns, s.encoder(x[1] - x[0]), s.encoder(x[2])))

    def _publish_true(self, j: int) -> None:
        """Publish sim/true_state at step j (after the sensors: they are on the loop's path)."""
        x = self._x
        m = self._true_msg
        _set_stamp(m.header.stamp, self._t0_ns + j * self.cfg.dt_ns)
        p, v = m.position, m.velocity
        p[0], p[1], p[2] = x[0], x[1], x[2]
        v[0], v[1], v[2] = x[3], x[4], x[5]
        self._true_pub.publish(m)

    def _deliver(self, j: int) -> None:
        """Publish the queued samples whose latency has passed (unless dropped)."""
        now = self._t0_ns + j * self.cfg.dt_ns
        s = self._sensors
        for t_ns, q1 in self._imu_q.pop_due(now):
            if not s.dropped():
                self._publish_imu(t_ns, q1)
        for t_ns, dq1 in self._gyro_q.pop_due(now):
            if not s.dropped():
                self._publish_gyro(t_ns, dq1)
        for t_ns, wheel, arm in self._joint_q.pop_due(now):
            if not s.dropped():
                self._publish_joints(t_ns, wheel, arm)

    def _publish_imu(self, t_ns: int, q1: float) -> None:
        m = self._imu_msg
        _set_stamp(m.header.stamp, t_ns)
        o = m.orientation
        h = 0.5 * q1
        o.x, o.y, o.z, o.w = 0.0, math.sin(h), 0.0, math.cos(h)
        self._last_imu = (t_ns, q1)
        self._imu_pub.publish(m)

    def _publish_gyro(self, t_ns: int, dq1: float) -> None:
        m = self._gyro_msg
        _set_stamp(m.header.stamp, t_ns)
        m.angular_velocity.y = dq1
        self._last_gyro = (t_ns, dq1)
        self._gyro_pub.publish(m)

    def _publish_joints(self, t_ns: int, wheel: float, arm: float) -> None:
        m = self._joint_msg
        _set_stamp(m.header.stamp, t_ns)
        p = m.position
        p[0] = p[1] = wheel
        p[2] = p[3] = arm
        self._last_joints = (t_ns, wheel, arm)
        self._joint_pub.publish(m)

    def _publish_clock(self) -> None:
        _set_stamp(self._clock_msg.clock, self._t0_ns + self._j * self.cfg.dt_ns)
        self._clock_pub.publish(self._clock_msg)

    def _republish(self) -> None:
        """Lockstep 'wait': send the last sensor messages and the clock again."""
        for attr, pub in (
            ("_last_imu", self._publish_imu),
            ("_last_gyro", self._publish_gyro),
            ("_last_joints", self._publish_joints),
        ):
            last = getattr(self, attr, None)
            if last is not None:
                pub(*last)
        self._publish_clock()

    def _finish(self) -> None:
        """duration_s reached: stop, log and hand out the summary."""
        self.done = True
        x = self._x
        wall = time.monotonic() - (self._wall_live or time.monotonic())
        plant_t = self.plant_time_s
        q1, q3, dq2 = (math.degrees(v) for v in (x[0], x[2], x[4]))
        self.summary = {
            "plant_time_s": round(plant_t, 6),
            "q1_deg": q1,
            "q2_deg": math.degrees(x[1]),
            "q3_deg": q3,
            "dq2_deg_s": dq2,
            "max_abs_q2_deg": math.degrees(self.max_abs_q2),
            "upright": abs(q1) < 1.0 and abs(q3) < 1.0 and abs(dq2) < 1.0,
            "periods": self.periods,
            "command_timeouts": self.command_timeouts,
            "late_commands": self.late_commands,
            "bad_commands": self.bad_commands,
            "wall_time_s": wall,
            "sim_s_per_wall_s": plant_t / wall if wall > 0 else math.inf,
        }
        self.get_logger().info(
            f"done after {plant_t:.3f} s: q1 = {q1:.3f} deg, q3 = {q3:.3f} deg, "
            f"dq2 = {dq2:.3f} deg/s, upright = {self.summary['upright']}"
        )
        if self._on_done is not None:
            self._on_done(self.summary)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_sim simulator``.

    With ``duration_s`` > 0 it exits when the run is over and prints one JSON
    summary line on stdout (``upright``, final angles, ``sim_s_per_wall_s``...).
    SIGINT and SIGTERM end it normally.
    """
    args = parse_node_args("simulator", argv)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        node = SimulatorNode()
        executor = make_executor(args.executor)
        executor.add_node(node)
        sim = node
        if spin_until_signal(executor, done=lambda: sim.done) is None:
            print(json.dumps(node.summary), flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParamError as err:
        print(f"error: {err}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
