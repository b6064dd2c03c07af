"""Stale-sensor detection under load: false faults, and how fast a real stop is caught.

    .venv/bin/python bench/bench_stale.py [--duration-s 60] [--load 2] [--timeout-periods N]

Runs the simulator (realtime) and the controller as two processes over Fast DDS on a
free domain, with ``--load`` busy processes beside them, for ``--duration-s`` of wall
time, and counts FAULTs (any of them is false: the sensors never stop). Then it stops
the simulator (SIGSTOP) and measures the time from the last sensor message the bench
received to the controller's first FAULT state. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

VENV = Path(sys.prefix)


def env_for(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        PYTHONUNBUFFERED="1",
    )
    return env


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--load", type=int, default=2, help="busy processes beside the nodes")
    ap.add_argument("--timeout-periods", type=float, default=None, help="override the default")
    ap.add_argument("--domain", type=int, default=171)
    args = ap.parse_args(argv)

    env = env_for(args.domain)
    os.environ.update(env)
    import rclpy
    from sensor_msgs.msg import JointState

    from wheelarm_control.qos import SENSOR_SUB_QOS, STATE_QOS
    from wheelarm_msgs.msg import ControllerState

    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.load)]
    extra = (
        []
        if args.timeout_periods is None
        else ["-p", f"sensor_timeout_periods:={args.timeout_periods}"]
    )
    sim = subprocess.Popen(
        [str(VENV / "lib/wheelarm_sim/simulator"), "--ros-args", "-p", "clock_mode:=realtime"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ctrl = subprocess.Popen(
        [str(VENV / "lib/wheelarm_control/controller"), "--ros-args", *extra],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    rclpy.init()
    node = rclpy.create_node("bench_stale")
    states: list[tuple[float, int, str]] = []
    last_sensor = [0.0]
    node.create_subscription(
        ControllerState,
        "controller/state",
        lambda m: states.append((time.monotonic(), m.mode, m.fault_reason)),
        STATE_QOS,
    )
    node.create_subscription(
        JointState,
        "joint_states",
        lambda m: last_sensor.__setitem__(0, time.monotonic()),
        SENSOR_SUB_QOS,
    )
    try:
        t_end = time.monotonic() + args.duration_s
        while time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        n_ticks = len(states)
        faults = [s for s in states if s[1] == 3]
        active = sum(1 for s in states if s[1] in (1, 2))
        print(f"load {args.load} busy processes, {args.duration_s:g} s realtime")
        print(f"  controller states received   {n_ticks} ({active} SMC/LQR)")
        print(f"  FAULT states (all false)     {len(faults)}")
        if faults:
            print(f"  first false fault            {faults[0][2]}")
        sim.send_signal(signal.SIGSTOP)  # the sensors really stop now
        stop_t = time.monotonic()
        t_end = stop_t + 2.0
        first_fault = None
        while time.monotonic() < t_end and first_fault is None:
            rclpy.spin_once(node, timeout_sec=0.01)
            for t, mode, why in states[n_ticks:]:
                if mode == 3 and "stale" in why and t > stop_t - 0.2:
                    first_fault = (t, why)
                    break
        if first_fault is None:
            print("  real stop: no stale FAULT within 2 s")
        else:
            delay = first_fault[0] - last_sensor[0]
            print(f"  real stop caught after       {delay * 1e3:.0f} ms  ({first_fault[1]})")
    finally:
        for p in (sim, ctrl):
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.send_signal(signal.SIGINT)
        for p in (sim, ctrl):
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
        for b in busy:
            b.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
