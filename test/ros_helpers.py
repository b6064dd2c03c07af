"""Helpers for the node tests: a scripted robot (sensors + /clock) and a service caller.

The scripted robot plays the simulator's part by hand: it publishes the three
sensors stamped with a time it chooses, then /clock at that time, and records the
controller's commands and states, so a test can drive the controller tick by tick
in sim time.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from conftest import RosWorld
from wheelarm_control.conventions import (
    pitch_quaternion,
    set_stamp,
    stamp_ns,
    wheel_encoder_from_q2,
)

__all__ = [
    "PERIOD_NS",
    "FakeController",
    "ScriptedRobot",
    "call",
    "core_pipeline",
    "demo_failure",
    "make_controller",
    "run_loop",
    "stamp_ns",
]

PERIOD_NS = 10_000_000
DEG = math.pi / 180.0


def call(ros: RosWorld, node: Any, srv_type: Any, name: str, request: Any, timeout_s=10.0) -> Any:
    """Call a service through DDS, as the ros2 CLI would, spinning the test's executor."""
    client = node.create_client(srv_type, name)
    try:
        assert ros.spin_until(lambda: client.service_is_ready(), timeout_s), name
        future = client.call_async(request)
        assert ros.spin_until(future.done, timeout_s), name
        return future.result()
    finally:
        node.destroy_client(client)


class ScriptedRobot:
    """A plain node with the simulator's publishers and the controller's outputs recorded."""

    def __init__(self, ros: RosWorld, names=("wheel_left", "wheel_right", "arm_left", "arm_right")):
        import rclpy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu, JointState

        from wheelarm_control.ros.qos import CLOCK_PUB_QOS, COMMAND_QOS, SENSOR_PUB_QOS, STATE_QOS
        from wheelarm_msgs.msg import ControllerState, MotorCommand

        self.ros = ros
        self.node = ros.add(rclpy.create_node("scripted_robot", context=ros.context))
        self.imu_pub = self.node.create_publisher(Imu, "imu/data", SENSOR_PUB_QOS)
        self.gyro_pub = self.node.create_publisher(Imu, "gyro/data", SENSOR_PUB_QOS)
        self.joint_pub = self.node.create_publisher(JointState, "joint_states", SENSOR_PUB_QOS)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", CLOCK_PUB_QOS)
        self.commands: list[Any] = []
        self.states: list[Any] = []
        self.node.create_subscription(
            MotorCommand, "motor_command", self.commands.append, COMMAND_QOS
        )
        self.node.create_subscription(
            ControllerState, "controller/state", self.states.append, STATE_QOS
        )
        self.names = list(names)
        self.Imu, self.JointState, self.Clock = Imu, JointState, Clock

    # ----------------------------------------------------------- messages

    def imu(
        self, t_ns: int, q1: float, quat: tuple | None = None, rate: tuple | None = None
    ) -> None:
        m = self.Imu()
        set_stamp(m.header.stamp, t_ns)
        x, y, z, w = quat if quat is not None else pitch_quaternion(q1)
        m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = x, y, z, w
        if rate is not None:  # a combined IMU: its own angular velocity
            m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = rate
        self.imu_pub.publish(m)

    def gyro(self, t_ns: int, dq1: float) -> None:
        m = self.Imu()
        set_stamp(m.header.stamp, t_ns)
        m.orientation_covariance[0] = -1.0
        m.angular_velocity.y = dq1
        self.gyro_pub.publish(m)

    def joints(
        self, t_ns: int, wheel: float, arm: float, names=None, position=None, velocity=None
    ) -> None:
        m = self.JointState()
        set_stamp(m.header.stamp, t_ns)
        m.name = list(names) if names is not None else self.names
        m.position = position if position is not None else [wheel, wheel, arm, arm]
        if velocity is not None:
            m.velocity = list(velocity)
        self.joint_pub.publish(m)

    def clock(self, t_ns: int) -> None:
        m = self.Clock()
        set_stamp(m.clock, t_ns)
        self.clock_pub.publish(m)

    # ----------------------------------------------------------- driving

    def wait_connected(self, timeout_s: float = 10.0) -> None:
        """Until the controller subscribes to our topics and publishes its outputs."""
        pubs = (self.imu_pub, self.gyro_pub, self.joint_pub, self.clock_pub)
        assert self.ros.spin_until(
            lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout_s
        ), "controller did not subscribe"

    def tick(
        self,
        t_ns: int,
        q1: float = math.pi / 2,
        dq1: float = 0.0,
        q2: float = 0.0,
        q3: float = math.radians(-120.0),
        *,
        sensors: tuple[str, ...] = ("imu", "gyro", "joints"),
        timeout_s: float = 10.0,
    ) -> Any:
        """Publish the sensors at t_ns (model angles), then /clock; return the state of t_ns."""
        if "imu" in sensors:
            self.imu(t_ns, q1)
        if "gyro" in sensors:
            self.gyro(t_ns, dq1)
        if "joints" in sensors:
            self.joints(t_ns, wheel_encoder_from_q2(q2, q1), q3)
        return self.advance(t_ns, timeout_s)

    def advance(self, t_ns: int, timeout_s: float = 10.0) -> Any:
        """Publish /clock = t_ns and spin until the controller's state for t_ns arrives."""
        self.clock(t_ns)

        def got() -> bool:
            return any(stamp_ns(s.header.stamp) == t_ns for s in self.states[-3:])

        assert self.ros.spin_until(got, timeout_s), f"no controller/state at t = {t_ns} ns"
        return next(s for s in reversed(self.states) if stamp_ns(s.header.stamp) == t_ns)

    def last_command(self, t_ns: int) -> Any:
        assert self.ros.spin_until(
            lambda: any(stamp_ns(c.header.stamp) == t_ns for c in self.commands[-3:]), 5.0
        ), f"no motor_command at t = {t_ns} ns in 5 s"
        return next(c for c in reversed(self.commands) if stamp_ns(c.header.stamp) == t_ns)


def make_controller(ros, *, autostart=True, params=None, cli_args=None):
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode

    overrides = [Parameter("use_sim_time", value=True), Parameter("autostart", value=autostart)]
    overrides += [Parameter(k, value=v) for k, v in (params or {}).items()]
    node = ControllerNode(context=ros.context, parameter_overrides=overrides, cli_args=cli_args)
    return ros.add(node)


class FakeController:
    def __init__(self, ros):
        import rclpy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu, JointState

        from wheelarm_control.ros.qos import COMMAND_QOS
        from wheelarm_msgs.msg import MotorCommand

        self.ros = ros
        self.node = ros.add(rclpy.create_node("fake_controller", context=ros.context))
        self.imu: list = []
        self.gyro: list = []
        self.joints: list = []
        self.true: list = []
        self.clock: list = []
        self.node.create_subscription(Imu, "imu/data", self.imu.append, 100)
        self.node.create_subscription(Imu, "gyro/data", self.gyro.append, 100)
        self.node.create_subscription(JointState, "joint_states", self.joints.append, 100)
        self.node.create_subscription(JointState, "sim/true_state", self.true.append, 100)
        self.node.create_subscription(Clock, "/clock", self.clock.append, 100)
        self.pub = self.node.create_publisher(MotorCommand, "motor_command", COMMAND_QOS)
        self.MotorCommand = MotorCommand

    def now_ns(self) -> int:
        return stamp_ns(self.clock[-1].clock) if self.clock else -1

    def send(self, t_ns, arm=0.0, wheel=0.0, mode=1):
        m = self.MotorCommand()
        set_stamp(m.header.stamp, t_ns)
        m.arm_current_a, m.wheel_current_a, m.mode = arm, wheel, mode
        self.pub.publish(m)

    def release(self, sim, arm=0.0, wheel=0.0) -> int:
        """Send SMC commands stamped with the latest /clock until the plant is released;
        return the clock time once the plant is live."""
        while not sim.live:
            t = self.now_ns()
            if t >= 0:
                self.send(t, arm, wheel, mode=1)
            self.ros.spin_until(lambda t=t: sim.live or self.now_ns() > t, timeout_s=1.0)
        t_sim = round(sim.t_s * 1e9)
        self.wait_clock(t_sim)
        return t_sim

    def wait_clock(self, t_ns, timeout_s=10.0):
        assert self.ros.spin_until(lambda: self.now_ns() >= t_ns, timeout_s), f"no /clock {t_ns}"


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def run_loop(ros, duration_s=10.0, sim_params=None, ctrl_params=None):
    """Run controller + simulator until the simulator's duration; return (sim, ctrl, commands)."""
    import rclpy
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_control.ros.qos import COMMAND_QOS
    from wheelarm_msgs.msg import MotorCommand
    from wheelarm_sim.node import SimulatorNode

    ctrl = ros.add(
        ControllerNode(
            context=ros.context,
            parameter_overrides=[Parameter("use_sim_time", value=True)]
            + [Parameter(k, value=v) for k, v in (ctrl_params or {}).items()],
        )
    )
    probe = ros.add(rclpy.create_node("probe", context=ros.context))
    commands: list = []
    probe.create_subscription(MotorCommand, "motor_command", commands.append, COMMAND_QOS)
    sim = ros.add(
        SimulatorNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("clock_mode", value="lockstep"),
                Parameter("duration_s", value=duration_s),
            ]
            + [Parameter(k, value=v) for k, v in (sim_params or {}).items()],
        )
    )
    ros.wait_for(lambda: sim.done, 120.0, "the lockstep run to finish")
    # the command of the controller's last tick may still be on its way to the probe: it is
    # stamped with the controller's clock, which /clock no longer advances once the run is done
    last_tick_ns = ctrl.get_clock().now().nanoseconds
    ros.wait_for(
        lambda: bool(commands) and _stamp_ns(commands[-1]) >= last_tick_ns,
        10.0,
        lambda: (
            f"the command of the last tick (t = {last_tick_ns} ns), last received "
            f"{_stamp_ns(commands[-1]) if commands else None} ns"
        ),
    )
    # the commands the plant ran on, from the one that released it: until then the held
    # simulator moves on by itself after 0.9 periods, so a first SMC command that came later
    # was not taken, and the next tick commanded the same resting plant again
    released_ns = math.inf if sim.release_t_s is None else round(sim.release_t_s * 1e9)
    live = [
        (c.arm_current_a, c.wheel_current_a)
        for c in commands
        if c.mode in (1, 2) and _stamp_ns(c) >= released_ns
    ]
    return sim, ctrl, np.array(live)


def core_pipeline(n_periods: int, q3_0_deg: float = -120.0) -> np.ndarray:
    """The node's data path rebuilt from the core alone: RK4 1 kHz, estimator, supervisor."""
    from wheelarm_control.controller_config import make_config
    from wheelarm_control.estimator import estimate, initial_estimator_state
    from wheelarm_control.model import model_constants
    from wheelarm_control.params import ControllerParams, load_robot_params
    from wheelarm_control.share import config_file
    from wheelarm_control.supervisor import initial_state, step
    from wheelarm_sim.plant import rk4_steps

    cfg = make_config(load_robot_params(config_file("robot.yaml")), ControllerParams.defaults())
    k = model_constants(cfg.robot)
    x = (math.pi / 2, 0.0, q3_0_deg * DEG, 0.0, 0.0, 0.0)
    est, st, us = initial_estimator_state(), initial_state(), []
    for i in range(n_periods):
        t = i * 0.01
        xm, est = estimate(est, x[0], x[3], x[1], x[2], t, 0.0)
        out = step(cfg, st, xm, t)
        st = out.state
        us.append(out.u_a)
        x = rk4_steps(k, x, out.u_a, 1e-3, 10)
    return np.array(us)


def demo_failure(out: subprocess.CompletedProcess, runs_dir: Path, lines: int = 15) -> str:
    """Why a ``demo`` child ended as it did: exit code, verdict, faults, the logs' tails.

    With ``--json`` the verdict goes to stdout and stderr stays empty, so an assert on
    stderr alone says nothing; the controller's log says why it faulted.
    """
    text = [f"exit code {out.returncode}", out.stderr.decode(errors="replace")[-2000:]]
    try:
        summary = json.loads(out.stdout)
        text += [summary["verdict"]["line"], f"faults: {summary.get('faults')}"]
    except (ValueError, KeyError, TypeError):
        text.append(out.stdout.decode(errors="replace")[-2000:])
    text.append(logs_tail(sorted(Path(runs_dir).glob("*/logs/*.log")), lines))
    return "\n".join(text)


def logs_tail(logs: Iterable[Path], lines: int = 15) -> str:
    """The last lines of each log (what a failure that waited in vain shows)."""
    parts = []
    for log in logs:
        text = log.read_text(errors="replace") if log.exists() else "(no log)"
        parts += [f"--- {log.name}:", *text.splitlines()[-lines:]]
    return "\n".join(parts)


#: The scheduling priority (nice) of the stack's processes in the tests. A real-time loop is
#: a wall-clock property: the controller faults on a sensor 30 ms late (3 periods, its
#: default) and a recorder killed while behind loses what it had not yet received, which a
#: busy shared machine can cause; as a robot runs its stack ahead of other work, the tests
#: run these processes ahead of the machine's other load (where they may: it needs root).
NICE = -10


def raise_priority() -> None:
    """``preexec_fn`` of a child process: run it at :data:`NICE` (a no-op without root)."""
    with contextlib.suppress(OSError):
        os.nice(NICE)
