"""The installed executables over Fast DDS with standard sensor streams: the robot stands up.

A joint_state_broadcaster-shaped joint_states (every joint, casters too, in another
order, with velocities), one combined IMU on imu/data (no gyro/data), and an IMU turned
in base_link: the simulator emits each, the controller is told by parameters.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import next_domain_id

VENV = Path(sys.prefix)

CASES = {
    "broadcaster joints, encoder velocities": (
        ["-p", "joint_states_style:=broadcaster"],
        ["-p", "use_encoder_velocities:=true"],
    ),
    "one combined IMU, turned 180 deg about z": (
        ["-p", "imu_mount_rpy_deg:=[0.0, 0.0, 180.0]"],
        ["-p", "rate_from_imu:=true", "-p", "imu_mount_rpy_deg:=[0.0, 0.0, 180.0]"],
    ),
    "combined IMU upside down (roll 180 deg), broadcaster joints": (
        ["-p", "imu_mount_rpy_deg:=[180.0, 0.0, 0.0]", "-p", "joint_states_style:=broadcaster"],
        ["-p", "rate_from_imu:=true", "-p", "imu_mount_rpy_deg:=[180.0, 0.0, 0.0]"],
    ),
}


def run_pair(ros_env, sim_args: list[str], ctrl_args: list[str]) -> dict:
    env = ros_env(next_domain_id())
    ctrl = subprocess.Popen(
        [
            str(VENV / "lib/wheelarm_control/controller"),
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            *ctrl_args,
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        sim = subprocess.run(
            [
                str(VENV / "lib/wheelarm_sim/simulator"),
                "--ros-args",
                "-p",
                "clock_mode:=lockstep",
                "-p",
                "duration_s:=10.0",
                *sim_args,
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        ctrl.send_signal(signal.SIGINT)
        try:
            _, err = ctrl.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            ctrl.kill()
            _, err = ctrl.communicate()
    lines = [ln for ln in sim.stdout.splitlines() if ln.startswith("{")]
    assert sim.returncode == 0 and lines, (
        f"simulator: {sim.stderr[-1500:]}\ncontroller: {err[-1500:]}"
    )
    return json.loads(lines[-1]) | {"controller_log": err}


@pytest.mark.parametrize("case", list(CASES))
def test_standard_streams_close_the_loop(ros_env, case):
    sim_args, ctrl_args = CASES[case]
    summary = run_pair(ros_env, sim_args, ctrl_args)
    assert summary["upright"] is True, summary
    # the standard streams were decoded without a refusal; a "clock stopped" FAULT is the
    # controller seeing the lockstep /clock end with the simulator (issue 20) before the
    # test's SIGINT reaches it, which on a loaded machine can take over a second
    faults = [
        line
        for line in summary["controller_log"].splitlines()
        if "FAULT" in line and "FAULT: clock stopped" not in line
    ]
    assert faults == [], summary["controller_log"][-1500:]


def test_a_turned_imu_not_declared_does_not_stand_up(ros_env):
    """The mounting matters: the same stream without the controller told is wrong."""
    summary = run_pair(
        ros_env, ["-p", "imu_mount_rpy_deg:=[0.0, 0.0, 180.0]"], ["-p", "rate_from_imu:=true"]
    )
    assert summary["upright"] is False
