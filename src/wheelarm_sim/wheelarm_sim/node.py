"""The simulator node: the nonlinear plant in place of the robot, over ROS 2 topics.

``ros2 run wheelarm_sim simulator --ros-args --params-file config/simulator.yaml``

A thin adapter: the parameters are declared from :mod:`wheelarm_sim.sim_params`
(schema, defaults, rules), the run is stepped by :class:`wheelarm_sim.sim_run.SimRun`
(RK4 of the model (1)-(2) at ``physics_rate_hz``, 1 kHz, with the latest
``motor_command`` held, and the sensor models of :mod:`wheelarm_sim.sensors`); this
node holds the ROS objects and the clock protocol. It publishes what the robot's
sensors would, ``imu/data``, ``gyro/data`` and ``joint_states`` at their own rates,
in the conventions of :mod:`wheelarm_control.conventions` (pure pitch quaternion of
``base_link``, gyro ``angular_velocity.y = dq1``, wheel joints = wheel angle relative
to the body ``q2 - q1``, arm joints = ``q3``), plus the true state on
``sim/true_state`` (JointState named q1, q2, q3: positions [rad], velocities [rad/s]).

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
  machine allows. Until a controller can command (a ``motor_command`` publisher is
  matched; efforts: until they flow) the plant is held and the clock advances one period
  per wall period; from then on only commands advance it, IDLE ones too, so the period
  of the plant's release is the controller's first SMC tick, whatever the machine's
  load (``/clock`` is sent again while it waits). A held plant's clock moves on after
  ``command_timeout_s`` without a command. Once live, a command that has not arrived
  within ``command_timeout_s`` (wall) is reported (throttled log, counter) and then, per
  ``command_timeout_action``, the period is run with zero current (``zero``) or the
  sensors and clock are sent again and it keeps waiting (``wait``), never silently
  forever.
* ``realtime``: a wall timer; the plant follows the steady clock, the command is applied
  when it arrives, and stamps count from the node's clock (system time) at start. With
  ``publish_clock`` (the default) the plant's time goes out on ``/clock`` at each
  controller period, after that period's sensors: a controller with
  ``use_sim_time:=true`` then runs on it, so when the machine starves this simulator
  the world slows down and nothing goes stale (Gazebo's way); a controller on wall time
  (its default, as on a robot) still works, and faults on a stall as it would on a
  robot whose drivers stall. Lagging the wall clock is logged and counted
  (:data:`REALTIME_LATE_S`); a lag beyond one controller period is dropped (the plant
  waits) rather than caught up open-loop.

Command input (``command_interface``): ``motor_command`` (wheelarm_msgs/MotorCommand,
the currents, stamped, with the mode), or ``effort``: ``std_msgs/Float64MultiArray`` on
``effort_controller/commands``, the four joint efforts [N m] in ``command_joints``
order, as a ros2_control JointGroupEffortController takes them (converted to currents
by :class:`wheelarm_control.effort.EffortMap`, with the nominal robot's n Kt). An effort
command has no stamp and no mode: the first non-zero one releases the plant, and in
lockstep each one is the command of the period whose ``/clock`` was published last.
Once effort commands flow, only they (or a ``command_timeout_s`` without one) advance
the periods. A command that arrives after its period was run on a timeout
(``command_timeout_action: zero``) counts for the next period; ``wait`` keeps the
stream aligned.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from wheelarm_control.conventions import ImuMount, pitch_quaternion, set_stamp, stamp_ns
from wheelarm_control.effort import EFFORT_TOPIC
from wheelarm_control.log_text import values_text
from wheelarm_control.ros.node_guard import guard_services
from wheelarm_control.ros.qos import (
    CLOCK_PUB_QOS,
    COMMAND_QOS,
    SENSOR_PUB_QOS,
    drop_builtin_event_handlers,
    no_events_pub,
    no_events_sub,
)
from wheelarm_control.ros.spin import run_node
from wheelarm_msgs.msg import MotorCommand

from .marker_pub import MarkerPublisher
from .sim_params import DESCRIPTIONS, SimulatorParams
from .sim_run import SUMMARY_COUNTERS, SimConfig, SimRun

__all__ = ["REALTIME_BEHIND", "REALTIME_LATE_S", "SimulatorNode", "main"]

#: Realtime: a lag behind the wall clock over this (two 100 Hz periods) while the plant
#: runs is logged, starting with REALTIME_BEHIND, and counted (``realtime_late``) [s].
REALTIME_LATE_S = 0.02
REALTIME_BEHIND = "realtime: behind the wall clock"

_LIVE_MODES = (MotorCommand.MODE_SMC, MotorCommand.MODE_LQR)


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
        defaults = SimulatorParams.defaults().to_mapping()
        for name, default in defaults.items():
            self.declare_parameter(
                name,
                default,
                ParameterDescriptor(
                    description=DESCRIPTIONS[name],
                    read_only=True,
                    dynamic_typing=isinstance(default, float),
                ),
            )
        values = {p.name: p.value for p in self.get_parameters(list(defaults))}
        self.params = SimulatorParams.from_mapping(values)
        cfg = SimConfig.from_params(self.params)
        self.cfg = cfg
        self._on_done = on_done
        self.done = False
        self.summary: dict[str, Any] = {}
        # counters
        self.periods = 0
        self.command_timeouts = 0
        self.late_commands = 0
        self._last_late_ns: int | None = None  # the stamp of the last command not taken
        self.bad_commands = 0
        self.realtime_late = 0
        self.realtime_overruns = 0
        self._wall_live: float | None = None
        #: plant time [s] of the first command, which released the plant (None: held)
        self.release_t_s: float | None = None
        self._last_imu: tuple[int, float, float] | None = None
        self._diverged_logged = False
        self._fell_logged = False
        self._last_gyro: tuple[int, float] | None = None
        self._last_joints: tuple[int, float, float, float, float] | None = None

        # messages, reused
        sp = cfg.sensors
        self._imu_msg = Imu()
        self._imu_msg.header.frame_id = cfg.frame_id
        self._imu_msg.angular_velocity_covariance[4] = sp.gyro_noise_std_rad_s**2
        p = self.params
        self._mount = ImuMount(*(math.radians(a) for a in p.imu_mount_rpy_deg))
        self._imu_msg.linear_acceleration_covariance[0] = -1.0
        self._imu_msg.orientation_covariance[0] = sp.imu_noise_std_rad**2
        self._gyro_msg = Imu()
        self._gyro_msg.header.frame_id = cfg.frame_id
        self._gyro_msg.orientation_covariance[0] = -1.0
        self._gyro_msg.linear_acceleration_covariance[0] = -1.0
        self._gyro_msg.angular_velocity_covariance[4] = sp.gyro_noise_std_rad_s**2
        self._joint_msg = JointState()
        # broadcaster style: every joint of the robot, in its own order, with velocities
        names = list(cfg.joint_names)
        if p.joint_states_style == "broadcaster":
            names = ["caster_left", names[0], names[3], names[1], "caster_right", names[2]]
            self._joint_msg.velocity = [0.0] * len(names)
        self._joint_slots = [names.index(n) for n in cfg.joint_names]
        self._joint_msg.name = names
        self._joint_msg.position = [0.0] * len(names)  # filled in place from here on
        self._true_msg = JointState()
        self._true_msg.name = ["q1", "q2", "q3"]
        self._true_msg.position = [0.0, 0.0, 0.0]
        self._true_msg.velocity = [0.0, 0.0, 0.0]
        self._clock_msg = ClockMsg()

        def publisher(msg_type: Any, topic: str) -> Any:
            return self.create_publisher(
                msg_type, topic, SENSOR_PUB_QOS, event_callbacks=no_events_pub()
            )

        self._imu_pub = publisher(Imu, "imu/data")
        self._gyro_pub = publisher(Imu, "gyro/data")
        self._joint_pub = publisher(JointState, "joint_states")
        self._true_pub = publisher(JointState, "sim/true_state")
        self._markers = MarkerPublisher(self, cfg.robot, ns="true")  # robot_markers, 30 Hz
        self._effort_seen = False  # an effort command has arrived (command_interface effort)
        self._cmd_sub = self.create_subscription(
            *(
                (Float64MultiArray, EFFORT_TOPIC, self._on_effort)
                if cfg.effort is not None
                else (MotorCommand, "motor_command", self._on_command)
            ),
            COMMAND_QOS,
            event_callbacks=no_events_sub(),
        )
        drop_builtin_event_handlers(self)  # /parameter_events: fewer waitables per spin
        guard_services(self)  # every request answered, never fatal
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg.publishes_clock:
            self._clock_pub = self.create_publisher(
                ClockMsg, "/clock", CLOCK_PUB_QOS, event_callbacks=no_events_pub()
            )
        if cfg.lockstep:
            t0_ns = 0
            self._waiting_since = time.monotonic()
            self._watchdog = self.create_timer(cfg.period_s, self._on_watchdog, clock=steady)
        else:
            t0_ns = self.get_clock().now().nanoseconds
            self._wall0 = time.monotonic()
            self._rt_timer = self.create_timer(cfg.dt_ns * 1e-9, self._on_realtime, clock=steady)
        self._run = SimRun(
            cfg,
            t0_ns,
            on_imu=self._publish_imu,
            on_gyro=self._publish_gyro,
            on_joints=self._publish_joints,
            on_true=self._publish_true,
        )
        self._run.start()
        if cfg.publishes_clock:
            self._publish_clock()
        p = self.params
        # the plant named as it is: a MuJoCo run is not the model's RK4
        engine = {"model": "RK4", "mujoco": "MuJoCo", "mujoco_ideal": "idealised MuJoCo"}[p.physics]
        if p.physics != "model":
            engine += f" ({p.mujoco_integrator})"
        self.get_logger().info(
            f"{'lockstep' if cfg.lockstep else 'realtime'} simulation, {engine} at "
            f"{1e9 / cfg.dt_ns:g} Hz, from q1 = {math.degrees(cfg.x0[0]):g} deg, "
            f"q3 = {math.degrees(cfg.x0[2]):g} deg; publishing "
            f"{self._imu_pub.topic_name} ({p.imu_rate_hz:g} Hz), "
            f"{self._gyro_pub.topic_name} ({p.gyro_rate_hz:g} Hz), "
            f"{self._joint_pub.topic_name} ({p.joint_states_rate_hz:g} Hz), "
            f"{self._true_pub.topic_name} ({p.true_state_rate_hz:g} Hz)"
            + (
                f" and {self._clock_pub.topic_name} (run the controller with use_sim_time:=true)"
                if cfg.lockstep
                else f" and {self._clock_pub.topic_name}, paced to the wall clock (a controller "
                "with use_sim_time:=true waits when this simulator is starved; one on wall "
                "time, its default, faults then, as on a robot)"
                if cfg.publishes_clock
                else " on wall time (run the controller with use_sim_time:=false, its default)"
            )
            + "; the plant rests on its four wheels until the first SMC/LQR (effort: "
            f"non-zero) command on {self._cmd_sub.topic_name}"
        )

    # ---------------------------------------------------------------- state access

    @property
    def t_s(self) -> float:
        """Simulation time [s] since the node started (= ROS time in lockstep)."""
        return self._run.t_s

    @property
    def plant_time_s(self) -> float:
        """Plant time [s] since the first SMC/LQR command (0 while held)."""
        return self._run.plant_time_s

    @property
    def live(self) -> bool:
        """Whether the plant integrates (a SMC/LQR command has arrived)."""
        return self._run.live

    @property
    def x(self) -> tuple[float, ...]:
        """The true state [q1, q2, q3] rad, [dq1, dq2, dq3] rad/s."""
        return self._run.x

    # ---------------------------------------------------------------- commands

    def _on_command(self, msg: MotorCommand) -> None:
        try:
            run = self._run
            u = run.currents(msg.arm_current_a, msg.wheel_current_a)
            if u is None:
                self.bad_commands += 1
                self.get_logger().warn(
                    f"non-finite command ({msg.arm_current_a}, {msg.wheel_current_a}): "
                    "applying zero",
                    throttle_duration_sec=1.0,
                )
                u = (0.0, 0.0)
            if msg.mode == MotorCommand.MODE_FAULT:
                self._note_fault()
            if not self.cfg.lockstep:
                run.u = u
                if not run.live and msg.mode in _LIVE_MODES:
                    self._go_live()
                return
            if stamp_ns(msg.header.stamp) != run.now_ns or self.done:
                self.late_commands += 1
                self._last_late_ns = stamp_ns(msg.header.stamp)
                return
            if not run.live and msg.mode in _LIVE_MODES:
                self._go_live()
            run.u = u
            self._advance_period()
        except Exception as err:
            self.get_logger().error(f"command handling failed: {err!r}", throttle_duration_sec=1.0)

    def _on_effort(self, msg: Float64MultiArray) -> None:
        """Joint efforts (``command_interface: effort``): no stamp and no mode.

        Efforts -> currents with the nominal n Kt (:class:`wheelarm_control.effort.EffortMap`);
        the first non-zero command releases the plant. Lockstep: each message is the
        command of the period whose /clock was published last (it advances one period).
        """
        try:
            run = self._run
            i = self.cfg.effort.currents(msg.data)
            u = None if i is None else run.currents(*i)
            if u is None:
                self.bad_commands += 1
                self.get_logger().warn(
                    f"bad effort command {values_text(msg.data)} (need 4 finite values): "
                    "applying zero",
                    throttle_duration_sec=1.0,
                )
                u = (0.0, 0.0)
            self._effort_seen = True
            if self.done:
                self.late_commands += 1
                return
            if not run.live and u != (0.0, 0.0):
                self._go_live()
            run.u = u
            if self.cfg.lockstep:
                self._advance_period()
        except Exception as err:
            self.get_logger().error(f"command handling failed: {err!r}", throttle_duration_sec=1.0)

    def _note_fault(self) -> None:
        """The controller's command says FAULT: the first one goes into the verdict."""
        run = self._run
        if run.live and math.isnan(run.fault_s):
            run.note_fault(
                "the controller reported FAULT (its reason is in its log and on controller/state)"
            )
            self.get_logger().warn(
                f"the controller reported FAULT at t = {run.plant_time_s:.3f} s (plant time): "
                "it commands zero current"
            )

    def _go_live(self) -> None:
        self._run.release()
        self._wall_live = time.monotonic()
        self.release_t_s = self.t_s
        self.get_logger().info(f"first command at t = {self.t_s:.3f} s: plant released")

    def _commanded(self) -> bool:
        """Lockstep, plant held: a controller can command (efforts: once they flow, as they
        carry no stamp that tells a late one from the next period's)."""
        if self.cfg.effort is not None:
            return self._effort_seen
        return self._cmd_sub.get_publisher_count() > 0

    def _on_watchdog(self) -> None:
        """Lockstep: advance a held plant (by itself until a controller can command, then
        after ``command_timeout_s`` without a command, named); report a command that is
        late once live."""
        try:
            if self.done:
                return
            cfg = self.cfg
            waited = time.monotonic() - self._waiting_since
            if not self._run.live:
                # once a controller can command, only its commands pace the held plant's
                # clock (command_timeout_s at most): a hold that ran on beside them let a
                # loaded machine decide which period the plant was released in. The clock
                # is sent again meanwhile, for a controller that has none yet.
                commanded = self._commanded()
                if waited >= (cfg.command_timeout_s if commanded else 0.9 * cfg.period_s):
                    if commanded:  # a publisher that sends nothing the loop can take
                        self.get_logger().warn(
                            f"plant held: no command for t = {self.t_s:.3f} s within "
                            f"{cfg.command_timeout_s:g} s (wall) from the "
                            f"{self._cmd_sub.topic_name} publisher(s); the clock moves on "
                            f"one period ({self.late_commands} command(s) not taken)",
                            throttle_duration_sec=10.0,
                        )
                    self._advance_period()
                elif commanded and waited >= 0.9 * cfg.period_s:
                    self._publish_clock()
                return
            if waited < cfg.command_timeout_s:
                return
            self.command_timeouts += 1
            late = self._last_late_ns
            self.get_logger().warn(
                f"no command for t = {self.t_s:.3f} s within {cfg.command_timeout_s:g} s "
                f"(wall); {'advancing with zero current' if cfg.timeout_zero else 'waiting'}"
                f" ({self.command_timeouts} timeouts; {self.late_commands} command(s) not "
                "taken" + ("" if late is None else f", the last stamped {late * 1e-9:.3f} s") + ")",
                throttle_duration_sec=1.0,
            )
            if cfg.timeout_zero:
                self._run.u = (0.0, 0.0)
                self._advance_period()
            else:
                self._waiting_since = time.monotonic()
                self._republish()
        except Exception as err:
            self.get_logger().error(f"watchdog failed: {err!r}", throttle_duration_sec=1.0)

    def _on_realtime(self) -> None:
        """Realtime: integrate up to the steady clock, at most one controller period behind.

        A simulator that falls further behind (the machine starved it) drops the excess
        wall time: the world slows down instead of running the plant open-loop in a burst.
        /clock is published at each controller period, after that period's sensors (as in
        lockstep), so a controller on sim time ticks once per period on fresh samples.
        """
        try:
            if self.done:
                return
            run, cfg = self._run, self.cfg
            dt_ns, period = cfg.dt_ns, cfg.steps_per_period
            target = int((time.monotonic() - self._wall0) * 1e9) // dt_ns
            behind_s = (target - run.j) * dt_ns * 1e-9
            if run.live and behind_s > REALTIME_LATE_S:
                self.realtime_late += 1
                self.get_logger().warn(
                    f"{REALTIME_BEHIND}: {1e3 * behind_s:.0f} ms at t = {run.t_s:.3f} s (the "
                    f"machine is busy; {self.realtime_late} time(s) so far): the plant waits, "
                    + (
                        "and so does a controller with use_sim_time:=true"
                        if cfg.publishes_clock
                        else "and a controller on wall time may fault on stale sensors"
                    ),
                    throttle_duration_sec=1.0,
                )
            if target - run.j > period:
                # the world slows down by the excess rather than catching up open-loop
                self.realtime_overruns += 1
                self._wall0 += (target - run.j - period) * dt_ns * 1e-9
                target = run.j + period
            while run.j < target and not self.done:
                if run.advance_to(min(target, (run.j // period + 1) * period)):
                    self._finish()
                if cfg.publishes_clock and run.j % period == 0:
                    self._publish_clock()
            self._log_divergence()
        except Exception as err:
            self.get_logger().error(f"realtime step failed: {err!r}", throttle_duration_sec=1.0)

    # ---------------------------------------------------------------- stepping

    def _log_divergence(self) -> None:
        """One ERROR line when an absurd command has stopped the plant; one WARN at a fall."""
        if self._run.diverged and not self._diverged_logged:
            self._diverged_logged = True
            self.get_logger().error(self._run.diverged)
        if not self._fell_logged and not math.isnan(self._run.fell_s):
            self._fell_logged = True
            self.get_logger().warn(
                f"the body fell back to the floor at t = {self._run.fell_s:.3f} s (plant time)"
            )

    def _advance_period(self) -> None:
        """Lockstep: one controller period, then /clock; start waiting for its command."""
        if self._run.advance_to(self._run.j + self.cfg.steps_per_period):
            self._finish()
        self._log_divergence()
        if self.cfg.lockstep and not self.done:
            self.periods += 1
            self._publish_clock()
            self._waiting_since = time.monotonic()

    # ---------------------------------------------------------------- messages

    def _publish_imu(self, t_ns: int, q1: float, dq1: float) -> None:
        m = self._imu_msg
        set_stamp(m.header.stamp, t_ns)
        o = m.orientation
        o.x, o.y, o.z, o.w = self._mount.imu_quaternion(*pitch_quaternion(q1))
        w = m.angular_velocity
        w.x, w.y, w.z = self._mount.imu_rate(dq1)
        self._last_imu = (t_ns, q1, dq1)
        self._imu_pub.publish(m)

    def _publish_gyro(self, t_ns: int, dq1: float) -> None:
        m = self._gyro_msg
        set_stamp(m.header.stamp, t_ns)
        m.angular_velocity.y = dq1
        self._last_gyro = (t_ns, dq1)
        self._gyro_pub.publish(m)

    def _publish_joints(
        self, t_ns: int, wheel: float, arm: float, wheel_rate: float, arm_rate: float
    ) -> None:
        m = self._joint_msg
        set_stamp(m.header.stamp, t_ns)
        wl, wr, al, ar = self._joint_slots
        p = m.position
        p[wl] = p[wr] = wheel
        p[al] = p[ar] = arm
        if m.velocity:
            v = m.velocity
            v[wl] = v[wr] = wheel_rate
            v[al] = v[ar] = arm_rate
        self._last_joints = (t_ns, wheel, arm, wheel_rate, arm_rate)
        self._joint_pub.publish(m)

    def _publish_true(self, t_ns: int, x: tuple[float, ...]) -> None:
        """sim/true_state (after the sensors: they are on the loop's path)."""
        m = self._true_msg
        set_stamp(m.header.stamp, t_ns)
        p, v = m.position, m.velocity
        p[0], p[1], p[2] = x[0], x[1], x[2]
        v[0], v[1], v[2] = x[3], x[4], x[5]
        self._true_pub.publish(m)
        self._markers.update(t_ns, x[0], x[1], x[2])

    def _publish_clock(self) -> None:
        set_stamp(self._clock_msg.clock, self._run.now_ns)
        self._clock_pub.publish(self._clock_msg)

    def _republish(self) -> None:
        """Lockstep 'wait': send the last sensor messages and the clock again."""
        if self._last_imu is not None:
            self._publish_imu(*self._last_imu)
        if self._last_gyro is not None:
            self._publish_gyro(*self._last_gyro)
        if self._last_joints is not None:
            self._publish_joints(*self._last_joints)
        self._publish_clock()

    def _finish(self) -> None:
        """duration_s reached: stop, log and hand out the summary."""
        self.done = True
        wall = time.monotonic() - (self._wall_live or time.monotonic())
        counters = {name: getattr(self, name) for name in SUMMARY_COUNTERS}
        s = self.summary = self._run.summary(wall, **counters)
        self.get_logger().info(
            f"done after {self.plant_time_s:.3f} s: q1 = {s['q1_deg']:.3f} deg, "
            f"q3 = {s['q3_deg']:.3f} deg, dq2 = {s['dq2_deg_s']:.3f} deg/s"
        )
        line = s["verdict"]["line"]
        log = self.get_logger().info if s["upright"] else self.get_logger().warn
        log(line)
        if self._on_done is not None:
            self._on_done(self.summary)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run wheelarm_sim simulator``.

    With ``duration_s`` > 0 it exits when the run is over and prints one JSON
    summary line on stdout (``upright``, final angles, ``sim_s_per_wall_s``...).
    SIGINT and SIGTERM end it normally.
    """
    return run_node(
        "simulator",
        argv,
        SimulatorNode,
        done=lambda sim: sim.done,
        on_done=lambda sim: print(json.dumps(sim.summary), flush=True),
    )


if __name__ == "__main__":
    sys.exit(main())
