"""One simulated run without ROS: the plant, the held command and the sensor samples.

:class:`SimConfig` is the run's configuration in integer nanoseconds and physics steps
(so that lockstep is exact); :class:`SimRun` integrates the model with RK4 through the
lean single-state path :func:`wheelarm_sim.plant.rk4_steps` (or, with ``physics:
mujoco``, steps MuJoCo: :class:`wheelarm_sim.mujoco_plant.MujocoStepper`), samples the sensors
through :mod:`wheelarm_sim.sensors` (in the conventions of
:mod:`wheelarm_control.conventions`), and hands every message that falls due to the
callables it was given. The simulator node owns the clock protocol and the publishers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from wheelarm_control.conventions import wheel_encoder_from_q2
from wheelarm_control.effort import EffortMap
from wheelarm_control.errors import ParamError
from wheelarm_control.floor import FLOOR_Q1_RAD, LIFT_OFF_RAD
from wheelarm_control.metrics import UPRIGHT, Verdict, verdict_of
from wheelarm_control.model import model_constants
from wheelarm_control.params import RobotParams, load_robot_params
from wheelarm_control.share import config_file

from .arm_lift import ArmLift
from .mjcf import MjcfOptions
from .plant import rk4_steps
from .sensors import DelayLine, SensorModel, SensorParams
from .sim_params import SimulatorParams

__all__ = ["LIFT_I_MAX_A", "SUMMARY_COUNTERS", "SimConfig", "SimRun"]

#: The arm lift's current limits [A] (arm, wheel): the paper's drives (Section V).
LIFT_I_MAX_A = (4.0, 12.0)

#: The simulator node's counters, which it adds to :meth:`SimRun.summary` by these names.
SUMMARY_COUNTERS = (
    "periods",
    "command_timeouts",
    "late_commands",
    "bad_commands",
    "realtime_late",
    "realtime_overruns",
)

State = tuple[float, ...]


@dataclass(frozen=True, slots=True)
class SimConfig:
    """The simulator's validated configuration, in nanoseconds and physics steps."""

    robot: RobotParams
    """The plant's robot (with the plant_scale mismatch factors applied)."""
    lockstep: bool
    publishes_clock: bool
    """The simulator publishes /clock (lockstep always; realtime unless publish_clock is off)."""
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
    """Drive current limits [A]; inf = none."""
    effort: EffortMap | None = None
    """The command input is joint efforts (``command_interface: effort``): efforts ->
    currents with the nominal robot's n Kt (the plant's own, mismatched constants then
    make the torque, as on a robot whose driver converts with its nominal constants);
    None = ``motor_command``."""
    physics: str = "model"
    """The plant: ``model`` (RK4 of Eq. (1)-(6)), ``mujoco`` or ``mujoco_ideal``
    (:class:`wheelarm_sim.mujoco_plant.MujocoStepper`)."""
    mjcf: MjcfOptions | None = None
    """The MuJoCo model (None with ``physics: model``)."""
    arm_lift: ArmLift | None = None
    """The four-wheeled start: the arm-lift phase before the sensors start (None: the
    plant is held at x0 until the first live command)."""

    @property
    def lift_steps(self) -> int:
        """Physics steps of the arm-lift phase (0 without one): the sensors start then."""
        if self.arm_lift is None:
            return 0
        return round(self.arm_lift.duration_s * 1e9 / self.dt_ns)

    @classmethod
    def from_params(cls, p: SimulatorParams, robot: RobotParams | None = None) -> Self:
        """The run's configuration from the parameters.

        Parameters
        ----------
        p : SimulatorParams
        robot : RobotParams or None
            The nominal robot; None loads ``p.robot_params_file`` (or
            config/robot.yaml of wheelarm_control). The plant_scale factors are
            applied to it.

        Raises
        ------
        ParamError
            If the robot file cannot be read or the scaled robot breaks a rule.
        """
        if robot is None:
            robot = load_robot_params(p.robot_params_file or str(config_file("robot.yaml")))
        physics = p.physics_rate_hz
        push_start = round(p.push_start_s * physics)
        scaled = robot.scaled(p.plant_scale_factors)
        i_arm = p.plant_i_max_arm_a if p.plant_i_max_arm_a > 0 else math.inf
        i_wheel = p.plant_i_max_wheel_a if p.plant_i_max_wheel_a > 0 else math.inf
        x0 = (math.radians(p.initial_q1_deg), 0.0, math.radians(p.initial_q3_deg), 0.0, 0.0, 0.0)
        lift = None
        if p.four_wheels:
            # at rest on four wheels: the body on the floor, the arms along it (q3 = 0)
            lift = ArmLift(
                scaled,
                q3_start_rad=0.0,
                q3_target_rad=x0[2],
                ramp_s=p.arm_lift_s,
                hold_s=p.arm_lift_hold_s,
                i_max_arm_a=min(i_arm, LIFT_I_MAX_A[0]),
                i_max_wheel_a=min(i_wheel, LIFT_I_MAX_A[1]),
            )
            x0 = (math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0)
        mj = None
        if p.physics == "mujoco_ideal":
            mj = MjcfOptions.idealised(timestep_s=1.0 / physics, integrator=p.mujoco_integrator)
        elif p.physics == "mujoco":
            mj = MjcfOptions(
                timestep_s=1.0 / physics,
                integrator=p.mujoco_integrator,  # type: ignore[arg-type]
                friction=p.floor_friction,
                body_friction=p.skid_friction,
            )
        return cls(
            robot=scaled,
            lockstep=p.clock_mode == "lockstep",
            publishes_clock=p.clock_mode == "lockstep" or p.publish_clock,
            dt_ns=round(1e9 / physics),
            steps_per_period=round(physics / p.controller_rate_hz),
            every_imu=round(physics / p.imu_rate_hz),
            every_gyro=round(physics / p.gyro_rate_hz),
            every_joints=round(physics / p.joint_states_rate_hz),
            every_true=round(physics / p.true_state_rate_hz),
            x0=x0,
            duration_steps=round(p.duration_s * physics),
            command_timeout_s=p.command_timeout_s,
            timeout_zero=p.command_timeout_action == "zero",
            frame_id=p.frame_id,
            joint_names=(*p.wheel_joints, *p.arm_joints),
            seed=p.seed,
            sensors=p.sensors,
            push_torque_nm=p.push_torque_nm,
            push_start_step=push_start,
            push_end_step=push_start + round(p.push_duration_s * physics),
            i_max_arm_a=i_arm,
            i_max_wheel_a=i_wheel,
            effort=_effort_map(p, robot),
            physics=p.physics,
            mjcf=mj,
            arm_lift=lift,
        )

    @property
    def period_s(self) -> float:
        """The controller period [s]."""
        return self.steps_per_period * self.dt_ns * 1e-9


def _effort_map(p: SimulatorParams, robot: RobotParams) -> EffortMap | None:
    """The effort input's map with the nominal robot's n Kt; None on motor_command."""
    if p.command_interface != "effort":
        return None
    return EffortMap.make(robot, p.command_joints, p.wheel_joints, p.arm_joints, "simulator")


def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


class SimRun:
    """The plant and its sensors over one run, stepped by whole physics steps.

    Times are ``t0_ns + j * dt_ns`` at physics step j. The plant is held in its
    initial pose until :meth:`release` (the first live command); plant time, the push
    and the duration count from there.

    Parameters
    ----------
    cfg : SimConfig
    t0_ns : int
        The time of step 0 [ns] (0 in lockstep, the node's clock in real time).
    on_imu, on_gyro, on_joints : callable
        Called with ``(sample time [ns], measured q1)``, ``(..., measured dq1)`` and
        ``(..., wheel encoder q2 - q1, arm encoder q3)`` when a sample is delivered
        (after its latency, unless dropped).
    on_true : callable
        Called with ``(t [ns], true state)`` at every sim/true_state sample.
    """

    __slots__ = (
        "_gyro_q",
        "_imu_q",
        "_joint_q",
        "_k",
        "_lift_end",
        "_lifted",
        "_on_gyro",
        "_on_imu",
        "_on_joints",
        "_on_true",
        "_sensors",
        "_stepper",
        "cfg",
        "clipped",
        "diverged",
        "diverged_s",
        "fault_reason",
        "fault_s",
        "fell_s",
        "j",
        "lift_peak_a",
        "live_j",
        "max_abs_q2",
        "t0_ns",
        "u",
        "upright_since_s",
        "x",
    )  # fmt: skip

    def __init__(
        self,
        cfg: SimConfig,
        t0_ns: int,
        *,
        on_imu: Callable[[int, float, float], None],
        on_gyro: Callable[[int, float], None],
        on_joints: Callable[[int, float, float, float, float], None],
        on_true: Callable[[int, State], None],
    ) -> None:
        self.cfg = cfg
        self.t0_ns = t0_ns
        self._on_imu, self._on_gyro, self._on_joints = on_imu, on_gyro, on_joints
        self._on_true = on_true
        self._k = model_constants(cfg.robot)
        sp = cfg.sensors
        self._sensors = SensorModel(sp, np.random.default_rng(cfg.seed))
        self._imu_q = DelayLine[tuple[int, float, float]](round(sp.imu_latency_s * 1e9))
        self._gyro_q = DelayLine[tuple[int, float]](round(sp.gyro_latency_s * 1e9))
        self._joint_q = DelayLine[tuple[int, float, float, float, float]](
            round(sp.joint_latency_s * 1e9)
        )
        self.x: State = cfg.x0  # the true state: q1, q2, q3 [rad], dq1, dq2, dq3 [rad/s]
        self.u = (0.0, 0.0)  # the held drive currents (arm, wheel) [A]
        self.j = 0  # physics steps since t0
        self.live_j: int | None = None  # step of the first live command (None: held)
        self.max_abs_q2 = 0.0
        self.diverged = ""  # why the plant stopped: its state would have become non-finite
        # what the verdict needs (plant times [s]; nan = not yet)
        self.diverged_s = math.nan
        self._lifted = False  # the body has left the floor (wheelarm_control.floor)
        self.fell_s = math.nan  # ... and came back to it
        self.fault_s = math.nan  # the controller's first FAULT command (note_fault)
        self.fault_reason = ""
        self.upright_since_s: float | None = None  # inside metrics.UPRIGHT since
        self.clipped = 0  # commands the plant's drive limits clipped
        self._stepper = None  # the MuJoCo plant, or None: RK4 of the model
        self._lift_end = cfg.lift_steps  # the sensors start at this step (arm lift before)
        self.lift_peak_a = (0.0, 0.0)  # the arm lift's largest |currents| (arm, wheel) [A]
        if cfg.physics != "model":
            try:  # only here: nothing else needs mujoco
                from .mujoco_plant import MujocoStepper
            except ImportError as err:
                raise ParamError(
                    f"simulator.physics = {cfg.physics!r}: needs the mujoco package "
                    f"(requirements/requirements.txt): {err}"
                ) from None
            self._stepper = MujocoStepper(
                cfg.robot, cfg.x0, cfg.mjcf, watch=cfg.physics == "mujoco"
            )

    def start(self) -> None:
        """Take and deliver the samples of step 0 and the true state (the first messages)."""
        self._sample(0)
        self._deliver(0)
        self._on_true(self.t0_ns, self.x)

    @property
    def now_ns(self) -> int:
        """The time of the current step [ns]."""
        return self.t0_ns + self.j * self.cfg.dt_ns

    @property
    def t_s(self) -> float:
        """Time [s] since t0."""
        return self.j * self.cfg.dt_ns * 1e-9

    @property
    def plant_time_s(self) -> float:
        """Plant time [s] since the first live command (0 while held)."""
        return 0.0 if self.live_j is None else (self.j - self.live_j) * self.cfg.dt_ns * 1e-9

    @property
    def live(self) -> bool:
        """Whether the plant integrates (released by a live command)."""
        return self.live_j is not None

    def release(self) -> None:
        """Release the plant at the current step (the first live command)."""
        self.live_j = self.j

    def currents(self, u1: float, u2: float) -> tuple[float, float] | None:
        """A command's drive currents clipped to the plant's limits; None if not finite.

        A command that the limits clip counts in ``clipped`` once the plant is live.
        """
        if not (math.isfinite(u1) and math.isfinite(u2)):
            return None
        c = _clip(u1, self.cfg.i_max_arm_a), _clip(u2, self.cfg.i_max_wheel_a)
        if self.live_j is not None and c != (u1, u2):
            self.clipped += 1
        return c

    def note_fault(self, reason: str) -> None:
        """The controller reported FAULT (its command's mode): the first one is kept."""
        if self.live_j is not None and math.isnan(self.fault_s):
            self.fault_s = self.plant_time_s
            self.fault_reason = reason

    def _watch(self, t_s: float) -> None:
        """After a stretch of integration: the floor, the upright band, at plant time t_s."""
        x = self.x
        q1 = abs(x[0])
        if q1 < FLOOR_Q1_RAD - LIFT_OFF_RAD:
            self._lifted = True
        elif self._lifted and q1 >= FLOOR_Q1_RAD - 1e-9 and math.isnan(self.fell_s):
            self.fell_s = t_s
        if UPRIGHT.contains(x[0], x[2], x[4]):
            if self.upright_since_s is None:
                self.upright_since_s = t_s
        else:
            self.upright_since_s = None

    def verdict(self) -> Verdict:
        """The run's verdict so far (:func:`wheelarm_control.metrics.verdict_of`)."""
        fault_s, reason = self.fault_s, self.fault_reason
        if self.diverged and not fault_s <= self.diverged_s:
            fault_s, reason = self.diverged_s, self.diverged
        settled = self.upright_since_s
        return verdict_of(
            fell_s=self.fell_s,
            fault_s=fault_s,
            fault_reason=reason,
            settled_s=math.nan if settled is None or self.diverged else settled,
            end_s=self.plant_time_s,
            final=(self.x[0], self.x[2], self.x[4]),
            clipped=self.clipped,
        )

    def advance_to(self, target: int) -> bool:
        """Integrate to step `target`, delivering the sensors on the way.

        Returns
        -------
        bool
            True if the run reached its duration (it stops there, before target).
        """
        cfg = self.cfg
        j = self.j
        ev = (cfg.every_imu, cfg.every_gyro, cfg.every_joints, cfg.every_true)
        while j < target:
            # next event: a sample, a push edge, the end of the run or the target
            nxt = target
            for e in ev:
                n = (j // e + 1) * e
                if n < nxt:
                    nxt = n
            live = self.live_j
            tau = 0.0
            lift = cfg.arm_lift if live is None else None
            if lift is not None:
                # the arm lift (and its hold until the first live command), one law
                # output per controller period on the true state
                per = cfg.steps_per_period
                if j % per == 0:
                    self.u = lift.currents(j * cfg.dt_ns * 1e-9, self.x)
                    pa, pw = self.lift_peak_a
                    self.lift_peak_a = (max(pa, abs(self.u[0])), max(pw, abs(self.u[1])))
                nxt = min(nxt, (j // per + 1) * per)
                if not self.diverged:
                    x = self._stepper.advance(self.u, nxt - j)  # type: ignore[union-attr]
                    if all(math.isfinite(v) for v in x):
                        self.x = x
                    else:
                        self.diverged_s = 0.0
                        self.diverged = "the plant state became non-finite in the arm lift"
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
                if not self.diverged:
                    if self._stepper is None:
                        x = rk4_steps(self._k, self.x, self.u, cfg.dt_ns * 1e-9, nxt - j, tau)
                    else:
                        x = self._stepper.advance(self.u, nxt - j, tau)
                    if all(math.isfinite(v) for v in x):
                        self.x = x
                        self._watch((nxt - live) * cfg.dt_ns * 1e-9)
                    else:  # an absurd command: hold the last finite state, never NaN out
                        self.diverged_s = (nxt - live) * cfg.dt_ns * 1e-9
                        self.diverged = (
                            f"the plant state became non-finite at t = "
                            f"{(nxt - live) * cfg.dt_ns * 1e-9:.3f} s under the currents "
                            f"{self.u} A; it is held at its last finite state"
                        )
                q2 = abs(self.x[1])
                if q2 > self.max_abs_q2:
                    self.max_abs_q2 = q2
            j = nxt
            self.j = j
            self._sample(j)
            self._deliver(j)
            if j % cfg.every_true == 0:
                self._on_true(self.t0_ns + j * cfg.dt_ns, self.x)
            if live is not None and cfg.duration_steps and j - live >= cfg.duration_steps:
                return True
        return False

    def _sample(self, j: int) -> None:
        """Take the samples due at step j (noise drawn in a fixed order) and queue them.

        None during the arm lift: the controller starts when the arms are up.
        """
        cfg = self.cfg
        if j < self._lift_end:
            return
        x = self.x
        t_ns = self.t0_ns + j * cfg.dt_ns
        s = self._sensors
        if j % cfg.every_imu == 0:
            # a combined IMU's own rate: the true rate plus the gyro bias (no extra draw)
            self._imu_q.push(t_ns, (t_ns, s.imu_pitch(x[0]), x[3] + s.params.gyro_bias_rad_s))
        if j % cfg.every_gyro == 0:
            self._gyro_q.push(t_ns, (t_ns, s.gyro_rate(x[3])))
        if j % cfg.every_joints == 0:
            wheel = s.encoder(wheel_encoder_from_q2(x[1], x[0]))
            # encoder velocities: the joints' true rates (the wheel's relative to the body)
            self._joint_q.push(t_ns, (t_ns, wheel, s.encoder(x[2]), x[4] - x[3], x[5]))

    def _deliver(self, j: int) -> None:
        """Hand out the queued samples whose latency has passed (unless dropped)."""
        now = self.t0_ns + j * self.cfg.dt_ns
        s = self._sensors
        for t_ns, q1, rate in self._imu_q.pop_due(now):
            if not s.dropped():
                self._on_imu(t_ns, q1, rate)
        for t_ns, dq1 in self._gyro_q.pop_due(now):
            if not s.dropped():
                self._on_gyro(t_ns, dq1)
        for t_ns, wheel, arm, wheel_rate, arm_rate in self._joint_q.pop_due(now):
            if not s.dropped():
                self._on_joints(t_ns, wheel, arm, wheel_rate, arm_rate)

    def floor_summary(self) -> dict[str, Any]:
        """The four-wheeled start and the floor (``physics: mujoco``), {} otherwise.

        ``arm_lift``: its length [s], where q3 ended [deg], its peak currents [A];
        ``body_left_floor_s``: the plant time [s] (from the controller's first command)
        the body's last contact with the floor ended (None: it never left);
        ``body_touched_floor_s``: its first contact again after that (None: none);
        ``slip``: the rear wheels' largest slip speed ``|dx - r dq2|`` [m/s] and largest
        drift ``|x - r q2|`` from the start [m] over the run, and whether that speed
        passed :data:`~wheelarm_sim.mujoco_plant.SLIP_SPEED_M_S` or that drift
        :data:`~wheelarm_sim.mujoco_plant.SLIP_DRIFT_M`.
        """
        st = self._stepper
        fw = getattr(st, "floor", None)
        out: dict[str, Any] = {}
        lift = self.cfg.arm_lift
        if lift is not None:
            out["arm_lift"] = {
                "duration_s": lift.duration_s,
                "q3_target_deg": math.degrees(lift.q3_target_rad),
                "peak_arm_current_a": self.lift_peak_a[0],
                "peak_wheel_current_a": self.lift_peak_a[1],
            }
        if fw is None:
            return out
        from .mujoco_plant import SLIP_DRIFT_M, SLIP_SPEED_M_S

        live_s = 0.0 if self.live_j is None else self.live_j * self.cfg.dt_ns * 1e-9

        def plant_s(t: float) -> float | None:
            return None if math.isnan(t) else round(t - live_s, 6)

        out["body_left_floor_s"] = plant_s(fw.left_s)
        out["body_touched_floor_s"] = plant_s(fw.landed_s)
        out["slip"] = {
            "max_speed_m_s": fw.max_slip_m_s,
            "max_drift_m": fw.max_drift_m,
            "slipped": fw.max_slip_m_s > SLIP_SPEED_M_S or fw.max_drift_m > SLIP_DRIFT_M,
        }
        return out

    def summary(self, wall_s: float, **counters: int) -> dict[str, Any]:
        """The run's summary: final state [deg], max |q2|, the verdict, counters, speed.

        ``upright`` is the verdict's (:data:`wheelarm_control.metrics.UPRIGHT` from
        ``upright_since_s`` to the end, no fall, no fault); ``verdict`` is
        :meth:`Verdict.to_json`.
        """
        x = self.x
        plant_t = self.plant_time_s
        q1, q3, dq2 = (math.degrees(v) for v in (x[0], x[2], x[4]))
        v = self.verdict()
        return {
            "plant_time_s": round(plant_t, 6),
            "q1_deg": q1,
            "q2_deg": math.degrees(x[1]),
            "q3_deg": q3,
            "dq2_deg_s": dq2,
            "max_abs_q2_deg": math.degrees(self.max_abs_q2),
            "upright": v.upright,
            "upright_since_s": self.upright_since_s if v.upright else None,
            "fell_s": None if math.isnan(self.fell_s) else self.fell_s,
            "fault_s": None if math.isnan(self.fault_s) else self.fault_s,
            "plant_clipped_commands": self.clipped,
            "verdict": v.to_json(),
            "diverged": self.diverged,
            **self.floor_summary(),
            **counters,
            "wall_time_s": wall_s,
            "sim_s_per_wall_s": plant_t / wall_s if wall_s > 0 else math.inf,
        }
