"""Controller and simulator as two OS processes over Fast DDS on loopback.

They are started through their installed console scripts, where ``ros2 run`` finds
them (``<prefix>/lib/<package>/<executable>``), on a ROS domain of their own; the
test watches them from its own rclpy context on that domain.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

LIB = Path(sys.prefix) / "lib"
CONTROLLER = LIB / "wheelarm_control" / "controller"
SIMULATOR = LIB / "wheelarm_sim" / "simulator"


def _stop(proc: subprocess.Popen, sig=signal.SIGTERM, timeout_s=10.0) -> int | None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
            return None
    return proc.returncode


def test_two_processes_complete_the_transformation_in_lockstep(ros, ros_env, tmp_path):
    import rclpy
    from sensor_msgs.msg import JointState

    from wheelarm_control.ros.qos import COMMAND_QOS, SENSOR_SUB_QOS, STATE_QOS
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    env = ros_env(ros.domain_id)
    probe = ros.add(rclpy.create_node("process_probe", context=ros.context))
    modes: set[int] = set()
    last_state: list = []

    def on_state(m: ControllerState) -> None:
        modes.add(m.mode)
        if m.mode == 2:
            last_state[:] = [m]

    true: list = []
    commands: list = []
    probe.create_subscription(ControllerState, "controller/state", on_state, STATE_QOS)
    probe.create_subscription(JointState, "sim/true_state", true.append, SENSOR_SUB_QOS)
    probe.create_subscription(MotorCommand, "motor_command", commands.append, COMMAND_QOS)

    with open(tmp_path / "controller.log", "w") as clog:
        ctrl = subprocess.Popen(
            [str(CONTROLLER), "--ros-args", "-p", "use_sim_time:=true"],
            env=env,
            stdout=clog,
            stderr=subprocess.STDOUT,
        )
        try:
            # as on a robot, the controller is up (and discovered) before the plant runs
            subs = [s for s in probe.subscriptions if s.topic_name != "/sim/true_state"]
            ros.wait_for(
                lambda: all(s.get_publisher_count() > 0 for s in subs),
                30.0,
                "the controller process to be discovered",
            )
            with open(tmp_path / "sim.out", "w") as sout, open(tmp_path / "sim.log", "w") as slog:
                sim = subprocess.Popen(
                    [
                        str(SIMULATOR),
                        "--ros-args",
                        "-p",
                        "clock_mode:=lockstep",
                        "-p",
                        "duration_s:=10.0",
                    ],
                    env=env,
                    stdout=sout,
                    stderr=slog,
                )
                try:
                    finished = ros.spin_until(lambda: sim.poll() is not None, timeout_s=150.0)
                finally:
                    _stop(sim)
            assert finished, (tmp_path / "sim.log").read_text()[-2000:]
            assert sim.returncode == 0, (tmp_path / "sim.log").read_text()[-2000:]
            summary = json.loads((tmp_path / "sim.out").read_text().strip().splitlines()[-1])
            assert summary["upright"], summary
            assert summary["plant_time_s"] == pytest.approx(10.0)
            assert abs(summary["q1_deg"]) < 1.0 and abs(summary["q3_deg"]) < 1.0
            # what the test saw on the wire: SMC then LQR, and the true state upright
            ros.wait_for(
                lambda: 2 in modes and bool(last_state),
                5.0,
                lambda: f"an LQR controller/state on the wire (modes seen: {sorted(modes)})",
            )
            assert {1, 2} <= modes
            assert abs(last_state[-1].q_rad[0]) < math.radians(1.0)
            assert abs(last_state[-1].q_rad[2]) < math.radians(1.0)
            if true:  # the simulator may end before the probe has discovered its topics
                assert abs(true[-1].position[0]) < math.radians(1.0)
            # SIGTERM ends the controller normally, with one zero-current command last
            n = len(commands)
            code = _stop(ctrl, signal.SIGTERM)
            assert code == 0, (tmp_path / "controller.log").read_text()[-2000:]
            ros.wait_for(
                lambda: len(commands) > n and commands[-1].mode == 0,
                5.0,
                lambda: (
                    f"the IDLE command sent at SIGTERM ({len(commands) - n} commands since, "
                    f"last mode {commands[-1].mode if commands else None})"
                ),
            )
            last = commands[-1]
            assert (last.arm_current_a, last.wheel_current_a, last.mode) == (0.0, 0.0, 0)
        finally:
            _stop(ctrl, signal.SIGKILL)
