"""The simulator's parameters: names, defaults, descriptions and rules (no ROS import).

The mapping form is the flat one ROS gives the node (``config/simulator.yaml`` nests
``plant_scale``, which ROS flattens to ``plant_scale.m1``, ...). Every rule failure
raises a :class:`~wheelarm_control.errors.ParamError` naming the key, the value and
the rule, e.g. ``"simulator.imu_rate_hz = 300.0: must divide physics_rate_hz = 1000"``;
the sensor models' keys are checked by :class:`~wheelarm_sim.sensors.SensorParams`
(``"sensors.<key> = ..."``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

from wheelarm_control.effort import (
    COMMAND_INTERFACES,
    DEFAULT_COMMAND_JOINTS,
    check_command_interface,
    check_command_joints,
)
from wheelarm_control.errors import ParamError
from wheelarm_control.param_schema import check_keys, check_rule, finite_float, name_pair
from wheelarm_control.params import ROBOT_KEYS

from .sensors import SENSOR_KEYS, SensorParams

__all__ = [
    "DESCRIPTIONS",
    "INITIAL_ANGLE_MAX_DEG",
    "PUSH_TORQUE_MAX_NM",
    "RATE_KEYS",
    "SIMULATOR_KEYS",
    "SimulatorParams",
]

_SEC = "simulator"

#: The sample rates, each a divisor of physics_rate_hz.
RATE_KEYS: tuple[str, ...] = (
    "controller_rate_hz",
    "imu_rate_hz",
    "gyro_rate_hz",
    "joint_states_rate_hz",
    "true_state_rate_hz",
)

# Every default, once (= config/simulator.yaml); the sensor models' from SensorParams.
_DEFAULTS: dict[str, Any] = {
    "robot_params_file": "",
    "clock_mode": "realtime",
    "publish_clock": True,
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
    "imu_mount_rpy_deg": [0.0, 0.0, 0.0],
    "joint_states_style": "minimal",
    "wheel_joints": ["wheel_left", "wheel_right"],
    "arm_joints": ["arm_left", "arm_right"],
    "command_interface": COMMAND_INTERFACES[0],
    "command_joints": list(DEFAULT_COMMAND_JOINTS),
    "seed": 0,
    **SensorParams.off().to_mapping(),
    "push_torque_nm": 0.0,
    "push_start_s": 0.0,
    "push_duration_s": 0.0,
    "plant_i_max_arm_a": 0.0,
    "plant_i_max_wheel_a": 0.0,
    **{f"plant_scale.{k}": 1.0 for k in ROBOT_KEYS},
    "physics": "model",
    "start_mode": "auto",
    "arm_lift_s": 2.0,
    "arm_lift_hold_s": 0.5,
    "mujoco_integrator": "implicitfast",
    "floor_friction": 1.0,
    "skid_friction": 0.1,
}

#: Every simulator parameter, in declaration order.
SIMULATOR_KEYS: tuple[str, ...] = tuple(_DEFAULTS)

#: ``ros2 param describe`` text of each parameter (unit and rule).
DESCRIPTIONS: dict[str, str] = {
    "robot_params_file": "robot YAML; empty = config/robot.yaml of wheelarm_control",
    "clock_mode": "realtime (paced to the wall clock; the default) or lockstep (publish "
    "/clock, wait for each command; controller use_sim_time:=true)",
    "publish_clock": "realtime: publish the plant's time on /clock (from the wall time at "
    "start; it falls behind when this simulator is starved, and never jumps): a controller "
    "with use_sim_time:=true then waits for a stalled simulator instead of faulting",
    "controller_rate_hz": "lockstep: advance one 1/controller_rate_hz per command [Hz]",
    "physics_rate_hz": "RK4 rate [Hz]; the other rates must divide it",
    "imu_rate_hz": "imu/data rate [Hz]",
    "gyro_rate_hz": "gyro/data rate [Hz]",
    "joint_states_rate_hz": "joint_states rate [Hz]",
    "true_state_rate_hz": "sim/true_state rate [Hz]",
    "initial_q1_deg": "initial body pitch q1(0) [deg] (four-wheeled mode: 90), in [-180, 180]",
    "initial_q3_deg": "initial arm angle q3(0) [deg], in [-180, 180]",
    "duration_s": "stop after this plant time from the first command [s]; 0 = never",
    "command_timeout_s": "lockstep: wall time to wait for a command before reporting [s]",
    "command_timeout_action": "lockstep, after a timeout: zero (advance, zero current) | wait",
    "frame_id": "frame_id of the IMU messages",
    "imu_mount_rpy_deg": "roll, pitch, yaw of the IMU frame in base_link [deg]: imu/data is "
    "reported in the turned frame (orientation and angular velocity)",
    "joint_states_style": "minimal (the 4 joints, positions) or broadcaster (as a "
    "ros2_control joint_state_broadcaster: every joint, casters too, with velocities)",
    "wheel_joints": "[left, right] wheel joint names (angle rel. to the body, q2 - q1)",
    "arm_joints": "[left, right] arm joint names (q3)",
    "command_interface": "command input: motor_command (wheelarm_msgs/MotorCommand, currents "
    "[A]) or effort (std_msgs/Float64MultiArray on effort_controller/commands, joint efforts "
    "[N m], i = tau / (n Kt) per pair)",
    "command_joints": "effort: the joint of each of the 4 values (each wheel and arm joint once)",
    "seed": "seed of the sensor models' random generator",
    "imu_noise_std_rad": "IMU pitch white noise std [rad], 0 = off",
    "gyro_noise_std_rad_s": "gyro white noise std [rad/s], 0 = off",
    "gyro_bias_rad_s": "gyro constant bias [rad/s]",
    "encoder_counts_per_rev": "encoder quantisation [counts/rev], 0 = off",
    "imu_latency_s": "IMU sample-to-delivery delay [s]",
    "gyro_latency_s": "gyro sample-to-delivery delay [s]",
    "joint_latency_s": "joint_states sample-to-delivery delay [s]",
    "drop_probability": "probability that a sensor message is lost, in [0, 1)",
    "push_torque_nm": "external pitch torque on the body [N m] (a push), in [-1000, 1000]",
    "push_start_s": "push start, plant time from the first command [s]",
    "push_duration_s": "push duration [s], 0 = no push",
    "plant_i_max_arm_a": "plant arm drive current limit [A], 0 = none",
    "plant_i_max_wheel_a": "plant wheel drive current limit [A], 0 = none",
    **{f"plant_scale.{k}": "plant/controller mismatch factor [-]" for k in ROBOT_KEYS},
    "physics": "the plant: model (RK4 of Eq. (1)-(6), the controller's own model), mujoco "
    "(MuJoCo: the body, wheels and arms on a floor with contact and friction) or "
    "mujoco_ideal (MuJoCo where the model holds: exact rolling, no body or front-wheel "
    "contact); docs/MUJOCO.md",
    "start_mode": "auto (four_wheels with physics mujoco, else held), held (the plant held "
    "at the initial pose until the first SMC/LQR command) or four_wheels (mujoco only: at "
    "rest on four wheels, q3 = 0, the simulator lifts the arms to initial_q3_deg, then the "
    "sensors start and the controller takes over; docs/MUJOCO.md)",
    "arm_lift_s": "four_wheels: duration of the arm lift's minimum-jerk ramp [s], > 0",
    "arm_lift_hold_s": "four_wheels: arms held at initial_q3_deg after the ramp before the "
    "sensors start [s], >= 0",
    "mujoco_integrator": "MuJoCo's integrator: implicitfast (3x faster; agreement within the "
    "issue's tolerances) or RK4 (as the model's plant)",
    "floor_friction": "mujoco: the wheels' friction coefficient on the floor [-], > 0",
    "skid_friction": "mujoco: the body's (a skid plate's) friction on the floor [-], >= 0",
}

#: Bound of |initial_q1_deg| and |initial_q3_deg| [deg]: one turn either way of the
#: pose the model describes (beyond it an angle only adds whole turns).
INITIAL_ANGLE_MAX_DEG = 180.0
#: Bound of |push_torque_nm| [N m]: about 30 times the body's gravity torque
#: m1 g l1 = 35 N m of the reference robot, far beyond any push that is a test.
PUSH_TORQUE_MAX_NM = 1000.0

_CLOCK_MODES = ("lockstep", "realtime")
_JOINT_STYLES = ("minimal", "broadcaster")
_TIMEOUT_ACTIONS = ("zero", "wait")
#: The plants of ``physics`` (the MuJoCo ones need the mujoco package).
PHYSICS = ("model", "mujoco", "mujoco_ideal")
#: How a run starts (``start_mode``).
START_MODES = ("auto", "held", "four_wheels")
_INTEGRATORS = ("implicitfast", "RK4")
_NUMBER_KEYS: tuple[str, ...] = (
    "physics_rate_hz",
    *RATE_KEYS,
    "initial_q1_deg",
    "initial_q3_deg",
    "duration_s",
    "command_timeout_s",
    "push_torque_nm",
    "push_start_s",
    "push_duration_s",
    "plant_i_max_arm_a",
    "plant_i_max_wheel_a",
    *(f"plant_scale.{k}" for k in ROBOT_KEYS),
    "arm_lift_s",
    "arm_lift_hold_s",
    "floor_friction",
    "skid_friction",
)


@dataclass(frozen=True, slots=True)
class SimulatorParams:
    """The simulator node's validated parameters, in their mapping form's units.

    Build with :meth:`from_mapping` (exactly :data:`SIMULATOR_KEYS`) or :meth:`defaults`
    (= ``config/simulator.yaml``). Zero means off for the sensor effects, the push and
    the drive limits.
    """

    robot_params_file: str
    """Robot YAML of the plant; '' = config/robot.yaml of wheelarm_control."""
    clock_mode: str
    """'lockstep' (publish /clock, one period per command) or 'realtime' (wall timer)."""
    publish_clock: bool
    """Realtime: publish the plant's time on /clock (lockstep always does)."""
    controller_rate_hz: float
    """Lockstep: the plant advances 1/controller_rate_hz per command [Hz]."""
    physics_rate_hz: float
    """RK4 rate [Hz], > 0, with a period of whole nanoseconds; the other rates divide it."""
    imu_rate_hz: float
    gyro_rate_hz: float
    joint_states_rate_hz: float
    true_state_rate_hz: float
    """Publication rates [Hz] of imu/data, gyro/data, joint_states, sim/true_state."""
    initial_q1_deg: float
    initial_q3_deg: float
    """Initial pose [deg] (velocities 0)."""
    duration_s: float
    """Plant time [s] after which the run ends, >= 0; 0 = never."""
    command_timeout_s: float
    """Lockstep: wall time [s] to wait for a command before reporting it, > 0."""
    command_timeout_action: str
    """Lockstep, after a timeout: 'zero' (advance with zero current) or 'wait'."""
    frame_id: str
    """frame_id of the IMU messages."""
    imu_mount_rpy_deg: tuple[float, float, float]
    """Roll, pitch, yaw of the IMU frame in base_link [deg]."""
    joint_states_style: str
    """``minimal`` or ``broadcaster`` (every joint, with velocities)."""
    wheel_joints: tuple[str, str]
    arm_joints: tuple[str, str]
    """[left, right] joint names in joint_states."""
    command_interface: str
    """The command input: 'motor_command' or 'effort'."""
    command_joints: tuple[str, ...]
    """effort: the joint of each value of a command (checked only on 'effort')."""
    seed: int
    """Seed of the sensor models' generator, >= 0."""
    sensors: SensorParams
    """The sensor models (their keys are :data:`~wheelarm_sim.sensors.SENSOR_KEYS`)."""
    push_torque_nm: float
    push_start_s: float
    push_duration_s: float
    """External pitch torque on the body [N m], from push_start_s for push_duration_s
    (>= 0) of plant time [s]."""
    plant_i_max_arm_a: float
    plant_i_max_wheel_a: float
    """Plant drive current limits [A], >= 0; 0 = none."""
    plant_scale: tuple[float, ...]
    """Plant parameter = factor x robot parameter, in :data:`ROBOT_KEYS` order, > 0."""
    physics: str = "model"
    """The plant: one of :data:`PHYSICS` (model = RK4 of the controller's model)."""
    start_mode: str = "auto"
    """One of :data:`START_MODES`; :attr:`four_wheels` resolves ``auto``."""
    arm_lift_s: float = 2.0
    arm_lift_hold_s: float = 0.5
    """four_wheels: the arm lift's ramp and hold [s] (:mod:`wheelarm_sim.arm_lift`)."""
    mujoco_integrator: str = "implicitfast"
    floor_friction: float = 1.0
    skid_friction: float = 0.1
    """mujoco: the wheels' and the body's friction on the floor [-]."""

    @property
    def four_wheels(self) -> bool:
        """The run starts on four wheels with the arm lift (``start_mode``)."""
        if self.start_mode == "auto":
            return self.physics == "mujoco"
        return self.start_mode == "four_wheels"

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Self:
        """Build validated simulator parameters from the flat mapping form.

        Raises
        ------
        ParamError
            On an unknown or missing key, a wrong type or a value out of range.
        """
        check_keys(_SEC, values, SIMULATOR_KEYS)
        v = values
        f = {k: finite_float(_SEC, k, v[k]) for k in _NUMBER_KEYS}

        def rule(key: str, ok: bool, text: str) -> None:
            check_rule(ok, _SEC, key, v[key], text)

        for key in ("robot_params_file", "frame_id"):
            rule(key, isinstance(v[key], str), "must be a string")
        rule("clock_mode", v["clock_mode"] in _CLOCK_MODES, "must be lockstep or realtime")
        rule("publish_clock", isinstance(v["publish_clock"], bool), "must be true or false")
        style = v["joint_states_style"]
        rule("joint_states_style", style in _JOINT_STYLES, "must be minimal or broadcaster")
        rpy = v["imu_mount_rpy_deg"]
        rule(
            "imu_mount_rpy_deg",
            isinstance(rpy, list | tuple)
            and len(rpy) == 3
            and all(not isinstance(a, bool) and isinstance(a, int | float) for a in rpy)
            and all(abs(a) <= 360.0 for a in rpy),
            "must be 3 numbers in [-360, 360] deg",
        )
        interface = check_command_interface(_SEC, v["command_interface"])
        wheels = name_pair(_SEC, "wheel_joints", v["wheel_joints"])
        arms = name_pair(_SEC, "arm_joints", v["arm_joints"])
        command_joints = check_command_joints(
            _SEC, v["command_joints"], interface, (*wheels, *arms)
        )
        physics = f["physics_rate_hz"]
        rule("physics_rate_hz", physics > 0, "must be > 0")
        whole_ns = abs(round(1e9 / physics) - 1e9 / physics) <= 1e-6
        rule("physics_rate_hz", whole_ns, "1/rate must be whole ns")
        for key in RATE_KEYS:
            rule(key, f[key] > 0, "must be > 0")
            n = physics / f[key]
            divides = abs(n - round(n)) <= 1e-9 and round(n) >= 1
            rule(key, divides, f"must divide physics_rate_hz = {physics:g}")
        action = v["command_timeout_action"]
        rule("command_timeout_action", action in _TIMEOUT_ACTIONS, "must be zero or wait")
        rule("command_timeout_s", f["command_timeout_s"] > 0, "must be > 0")
        rule("physics", v["physics"] in PHYSICS, f"must be one of {', '.join(PHYSICS)}")
        rule("duration_s", f["duration_s"] >= 0, "must be >= 0")
        start = v["start_mode"]
        rule("start_mode", start in START_MODES, f"must be one of {', '.join(START_MODES)}")
        rule(
            "start_mode",
            start != "four_wheels" or v["physics"] == "mujoco",
            "needs physics mujoco (the floor the body rests on)",
        )
        rule("arm_lift_s", f["arm_lift_s"] > 0, "must be > 0")
        rule("arm_lift_hold_s", f["arm_lift_hold_s"] >= 0, "must be >= 0")
        integ = v["mujoco_integrator"]
        rule("mujoco_integrator", integ in _INTEGRATORS, "must be implicitfast or RK4")
        rule("floor_friction", f["floor_friction"] > 0, "must be > 0")
        rule("skid_friction", f["skid_friction"] >= 0, "must be >= 0")
        seed = v["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ParamError(f"{_SEC}.seed = {seed!r}: must be an integer >= 0")
        a_max = INITIAL_ANGLE_MAX_DEG
        for key in ("initial_q1_deg", "initial_q3_deg"):
            rule(key, abs(f[key]) <= a_max, f"must be in [-{a_max:g}, {a_max:g}] deg")
        rule(
            "push_torque_nm",
            abs(f["push_torque_nm"]) <= PUSH_TORQUE_MAX_NM,
            f"must be in [-{PUSH_TORQUE_MAX_NM:g}, {PUSH_TORQUE_MAX_NM:g}] N m",
        )
        rule("push_duration_s", f["push_duration_s"] >= 0, "must be >= 0")
        for key in ("plant_i_max_arm_a", "plant_i_max_wheel_a"):
            rule(key, f[key] >= 0, "must be >= 0 (0 = no limit)")
        scale = tuple(f[f"plant_scale.{k}"] for k in ROBOT_KEYS)
        for k, factor in zip(ROBOT_KEYS, scale, strict=True):
            rule(f"plant_scale.{k}", factor > 0, "must be > 0")
        return cls(
            robot_params_file=v["robot_params_file"],
            clock_mode=v["clock_mode"],
            publish_clock=v["publish_clock"],
            # the plain numbers as checked (the plant scale factors are a tuple below)
            **{k: x for k, x in f.items() if not k.startswith("plant_scale.")},
            command_timeout_action=action,
            frame_id=v["frame_id"],
            imu_mount_rpy_deg=tuple(float(a) for a in rpy),
            joint_states_style=style,
            wheel_joints=wheels,
            arm_joints=arms,
            command_interface=interface,
            command_joints=command_joints,
            seed=seed,
            sensors=SensorParams.from_mapping({k: v[k] for k in SENSOR_KEYS}),
            plant_scale=scale,
            physics=v["physics"],
            start_mode=start,
            mujoco_integrator=integ,
        )

    @classmethod
    def defaults(cls) -> Self:
        """Return the defaults (the values of config/simulator.yaml)."""
        return cls.from_mapping(_DEFAULTS)

    def to_mapping(self) -> dict[str, Any]:
        """Return the flat mapping form (:data:`SIMULATOR_KEYS`, pairs as lists)."""
        out: dict[str, Any] = {}
        for key in SIMULATOR_KEYS:
            if key in SENSOR_KEYS:
                out[key] = getattr(self.sensors, key)
            elif key.startswith("plant_scale."):
                out[key] = self.plant_scale[ROBOT_KEYS.index(key[len("plant_scale.") :])]
            elif key in ("wheel_joints", "arm_joints", "command_joints", "imu_mount_rpy_deg"):
                out[key] = list(getattr(self, key))
            else:
                out[key] = getattr(self, key)
        return out

    @property
    def plant_scale_factors(self) -> dict[str, float]:
        """The plant_scale factors that are not 1, by robot key (for RobotParams.scaled)."""
        return {k: f for k, f in zip(ROBOT_KEYS, self.plant_scale, strict=True) if f != 1.0}
