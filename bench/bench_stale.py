"""Stale-sensor faults under load: none for a simulated robot, and a real stop still caught.

    .venv/bin/python bench/bench_stale.py [--duration-s 60] [--load 2] [--demo-runs 3]

Three measurements, each with ``--load`` busy processes beside the nodes (processes over
Fast DDS on free domains, loopback discovery). Prints figures; asserts nothing.

1. **Simulated robot, real time.** The simulator (``clock_mode: realtime``, publishing
   its paced ``/clock``) and the controller on ``use_sim_time:=true`` for
   ``--duration-s`` of wall time: every FAULT is false (the simulator never stops), and
   the simulator's lines "behind the wall clock" say how often the machine starved it.
2. **The main job,** ``python -m wheelarm_tools.demo`` (lockstep), ``--demo-runs`` times:
   FAULTs in its summaries (all false: the nominal robot stands up).
3. **A real stop.** The controller on wall time (as on a robot) beside the real-time
   simulator; the simulator is stopped (SIGSTOP: its sensors really stop). The time
   from the last sensor message the bench received to the controller's first stale
   FAULT (the target is 100 ms: the 80 ms timeout and one period).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VENV = Path(sys.prefix)
SIMULATOR = VENV / "lib/wheelarm_sim/simulator"
CONTROLLER = VENV / "lib/wheelarm_control/controller"
FAULT = 3
LIVE = (1, 2)


def env_for(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        PYTHONUNBUFFERED="1",
    )
    return env


class Watch:
    """The controller's states and the last sensor message, seen from a bench node."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        from wheelarm_control.ros.qos import SENSOR_SUB_QOS, STATE_QOS
        from wheelarm_msgs.msg import ControllerState

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("bench_stale", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states: list[tuple[float, int, str]] = []
        self.last_sensor = 0.0
        self.node.create_subscription(
            ControllerState,
            "controller/state",
            lambda m: self.states.append((time.monotonic(), m.mode, m.fault_reason)),
            STATE_QOS,
        )

        def on_joints(_msg: object) -> None:
            self.last_sensor = time.monotonic()

        self.node.create_subscription(JointState, "joint_states", on_joints, SENSOR_SUB_QOS)

    def spin_for(self, seconds: float, step_s: float = 0.05) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=step_s)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_pair(domain: int, use_sim_time: bool, log: Path) -> list[subprocess.Popen]:
    env = env_for(domain)
    out = log.open("w")
    sim = subprocess.Popen([str(SIMULATOR)], env=env, stdout=out, stderr=subprocess.STDOUT)
    ctrl = subprocess.Popen(
        [str(CONTROLLER), "--ros-args", "-p", f"use_sim_time:={str(use_sim_time).lower()}"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return [sim, ctrl]


def stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGCONT)
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()


def simulated_robot(domain: int, duration_s: float, tmp: Path) -> None:
    log = tmp / "simulator.log"
    procs = start_pair(domain, True, log)
    watch = Watch(domain)
    try:
        watch.spin_for(duration_s)
    finally:
        stop(procs)
        watch.close()
    faults = [s for s in watch.states if s[1] == FAULT]
    live = sum(1 for s in watch.states if s[1] in LIVE)
    behind = sum(1 for line in log.read_text().splitlines() if "behind the wall clock" in line)
    print(f"1. simulated robot, real time with /clock, controller on sim time, {duration_s:g} s")
    print(f"   controller states received    {len(watch.states)} ({live} SMC/LQR)")
    print(f"   FAULT states (all false)      {len(faults)}")
    if faults:
        print(f"   first false fault             {faults[0][2]}")
    print(f"   simulator behind the wall     {behind} line(s) (throttled, 1/s)")


def main_job(domain: int, runs: int, tmp: Path) -> None:
    print(f"2. the main job (lockstep), {runs} run(s)")
    faults = failed = 0
    for i in range(runs):
        argv = ["--json", "--runs-dir", str(tmp / "runs"), "--domain-id", str(domain + i)]
        proc = subprocess.run(
            [sys.executable, "-m", "wheelarm_tools.demo", *argv],
            env=env_for(domain + i),
            capture_output=True,
            text=True,
            check=False,
        )
        try:
            summary = json.loads(proc.stdout.strip().splitlines()[-1])
            n = len(summary.get("faults", []))
        except (ValueError, IndexError):
            n = -1
        faults += max(n, 0)
        failed += proc.returncode != 0
        print(f"   run {i + 1}: exit {proc.returncode}, faults {n}")
    print(f"   FAULTs (all false)            {faults}; runs that failed {failed}")


def real_stop(domain: int, tmp: Path) -> None:
    procs = start_pair(domain, False, tmp / "simulator_wall.log")
    watch = Watch(domain)
    try:
        deadline = time.monotonic() + 30.0
        while not any(s[1] in LIVE for s in watch.states) and time.monotonic() < deadline:
            watch.spin_for(0.05, 0.01)
        watch.spin_for(1.0, 0.01)
        n = len(watch.states)
        procs[0].send_signal(signal.SIGSTOP)  # the sensors really stop now
        stop_t = time.monotonic()
        first = None
        while time.monotonic() < stop_t + 2.0 and first is None:
            watch.spin_for(0.01, 0.01)
            first = next((s for s in watch.states[n:] if s[1] == FAULT and "stale" in s[2]), None)
    finally:
        stop(procs)
        watch.close()
    print("3. a real stop (controller on wall time, simulator SIGSTOPped)")
    if first is None:
        print("   no stale FAULT within 2 s")
    else:
        delay_ms = (first[0] - watch.last_sensor) * 1e3
        print(f"   caught after                  {delay_ms:.0f} ms  ({first[2]})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--load", type=int, default=2, help="busy processes beside the nodes")
    ap.add_argument("--demo-runs", type=int, default=3)
    ap.add_argument("--domain", type=int, default=171, help="first of the domains used")
    args = ap.parse_args(argv)
    os.environ.update(env_for(args.domain))
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.load)]
    print(f"load: {args.load} busy processes on {os.cpu_count()} cores")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            simulated_robot(args.domain, args.duration_s, Path(tmp))
            main_job(args.domain + 1, args.demo_runs, Path(tmp))
            real_stop(args.domain + 1 + args.demo_runs, Path(tmp))
            print(f"   load average {os.getloadavg()[0]:.1f}")
    finally:
        for b in busy:
            b.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
