"""Benchmark of the ROS 2 nodes: lockstep speed, real-time jitter and latency.

Runs the installed console scripts as separate OS processes over Fast DDS on
loopback (as ``ros2 run`` would), on a ROS domain of their own, and prints:

1. lockstep closed loop (controller with use_sim_time + simulator publishing
   /clock): simulated seconds per wall second of a full 10 s transformation, from the
   simulator's own summary (target >= 20), for each executor;
2. real time (wall timers): the controller's period jitter (mean |error|, p99, max),
   measured from the stamps of its motor_command messages (the node clock at each
   tick), and the sensor-to-command latency (median, p99) = command stamp minus the
   stamp of the newest joint_states sample published before it, plus the control
   step's own compute time (ControllerState.compute_time_s);
3. beside it, a bare rclpy 100 Hz wall timer in its own process, measured the same way
   in the same run (the machine's baseline).

No assertions: figures only. Usage::

    .venv/bin/python bench/bench_nodes.py [--duration-s 10] [--realtime-s 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

VENV = Path(sys.prefix)
CONTROLLER = VENV / "lib" / "wheelarm_control" / "controller"
SIMULATOR = VENV / "lib" / "wheelarm_sim" / "simulator"


def ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        PYTHONUNBUFFERED="1",
        RCUTILS_LOGGING_SEVERITY_THRESHOLD="WARN",
    )
    return env


def stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGTERM, then SIGKILL: end a child we started."""
    for sig, wait_s in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        if proc.poll() is not None:
            return
        proc.send_signal(sig)
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue


def lockstep(duration_s: float, executor: str, domain_id: int) -> dict:
    """One lockstep transformation over two processes; the simulator's JSON summary."""
    env = ros_env(domain_id)
    ctrl = subprocess.Popen(
        [str(CONTROLLER), "--executor", executor, "--ros-args", "-p", "use_sim_time:=true"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        sim = subprocess.run(
            [
                str(SIMULATOR),
                "--executor",
                executor,
                "--ros-args",
                "-p",
                "clock_mode:=lockstep",
                "-p",
                f"duration_s:={duration_s}",
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        stop(ctrl)
    lines = [ln for ln in sim.stdout.splitlines() if ln.startswith("{")]
    if sim.returncode != 0 or not lines:
        raise RuntimeError(f"simulator failed ({sim.returncode}): {sim.stderr[-2000:]}")
    return json.loads(lines[-1])


_BASELINE = textwrap.dedent(
    """
    import json, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    rclpy.init()
    node = rclpy.create_node("baseline_timer")
    stamps = []
    clock = node.get_clock()
    n = int(sys.argv[1])
    node.create_timer(0.01, lambda: stamps.append(clock.now().nanoseconds))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    while len(stamps) < n:
        ex.spin_once(timeout_sec=0.1)
    print(json.dumps(stamps))
    node.destroy_node()
    rclpy.try_shutdown()
    """
)


def period_stats(stamps_ns: np.ndarray, period_s: float) -> dict:
    """Period error of successive stamps [ms]: mean |error|, p99 |error|, max |error|."""
    err = np.abs(np.diff(stamps_ns) * 1e-9 - period_s) * 1e3
    if err.size == 0:
        return {
            "n": 0,
            "mean_ms": math.nan,
            "p50_ms": math.nan,
            "p99_ms": math.nan,
            "max_ms": math.nan,
        }
    return {
        "n": int(err.size),
        "mean_ms": float(err.mean()),
        "p50_ms": float(np.percentile(err, 50)),
        "p99_ms": float(np.percentile(err, 99)),
        "max_ms": float(err.max()),
    }


def realtime(duration_s: float, executor: str, domain_id: int) -> dict:
    """Real-time run: controller jitter and latency from stamps, and the bare baseline."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from wheelarm_control.ros.qos import SENSOR_SUB_QOS, STATE_QOS
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    env = ros_env(domain_id)
    n_base = int(duration_s * 100)
    base = subprocess.Popen(
        [sys.executable, "-c", _BASELINE, str(n_base)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    ctrl = subprocess.Popen(
        [str(CONTROLLER), "--executor", executor],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("bench_probe", context=ctx)
    cmd_stamps: list[int] = []
    joint_stamps: list[int] = []
    compute: list[float] = []

    def on_cmd(m: MotorCommand) -> None:
        if m.mode in (1, 2):
            cmd_stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)

    def on_joints(m: JointState) -> None:
        joint_stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)

    node.create_subscription(MotorCommand, "motor_command", on_cmd, 100)
    node.create_subscription(JointState, "joint_states", on_joints, SENSOR_SUB_QOS)
    node.create_subscription(
        ControllerState, "controller/state", lambda m: compute.append(m.compute_time_s), STATE_QOS
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    subs = list(node.subscriptions)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not all(
        sb.get_publisher_count() > 0 for sb in subs if sb.topic_name != "/joint_states"
    ):
        ex.spin_once(timeout_sec=0.05)
    sim = subprocess.Popen(
        [
            str(SIMULATOR),
            "--executor",
            executor,
            "--ros-args",
            "-p",
            "clock_mode:=realtime",
            "-p",
            f"duration_s:={duration_s + 30.0}",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    deadline = time.monotonic() + 60.0  # discovery and start-up
    try:
        while time.monotonic() < deadline and not cmd_stamps:
            ex.spin_once(timeout_sec=0.05)
        deadline = time.monotonic() + duration_s  # then a fixed window of commanding
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        stop(sim)
        stop(ctrl)
        base_out, _ = base.communicate(timeout=60)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    cmd = np.array(cmd_stamps, dtype=np.int64)
    js = np.sort(np.array(joint_stamps, dtype=np.int64))
    idx = np.searchsorted(js, cmd, side="right") - 1
    ok = idx >= 0
    latency_ms = (cmd[ok] - js[idx[ok]]) * 1e-6
    if latency_ms.size == 0:
        latency_ms = np.array([math.nan])
    base_stamps = np.array(json.loads(base_out.strip().splitlines()[-1]), dtype=np.int64)
    comp = np.array(compute or [math.nan]) * 1e3
    return {
        "controller_period": period_stats(cmd, 0.01),
        "baseline_period": period_stats(base_stamps, 0.01),
        "latency_ms": {
            "median": float(np.median(latency_ms)),
            "p99": float(np.percentile(latency_ms, 99)),
            "max": float(latency_ms.max()),
        },
        "compute_ms": {
            "median": float(np.median(comp)),
            "p99": float(np.percentile(comp, 99)),
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration-s", type=float, default=10.0, help="lockstep plant time")
    parser.add_argument(
        "--realtime-s", type=float, default=5.0, help="real-time run length (0 = skip)"
    )
    parser.add_argument(
        "--executors", default="events,single", help="comma-separated, compared in one run"
    )
    parser.add_argument("--repeat", type=int, default=1, help="lockstep runs per executor")
    parser.add_argument("--domain-id", type=int, default=150 + os.getpid() % 50)
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out: dict = {"lockstep": {}, "realtime": {}}
    for i, ex in enumerate(args.executors.split(",") * args.repeat):
        s = lockstep(args.duration_s, ex, args.domain_id + i % 10)
        out["lockstep"][ex] = {
            "sim_s_per_wall_s": s["sim_s_per_wall_s"],
            "wall_time_s": s["wall_time_s"],
            "upright": s["upright"],
            "command_timeouts": s["command_timeouts"],
        }
        if not args.json:
            print(
                f"lockstep [{ex:6s}]: {s['sim_s_per_wall_s']:.1f} simulated s per wall s "
                f"({args.duration_s:g} s in {s['wall_time_s']:.2f} s; upright={s['upright']}, "
                f"timeouts={s['command_timeouts']})"
            )
    for i, ex in enumerate(args.executors.split(",") if args.realtime_s > 0 else []):
        r = realtime(args.realtime_s, ex, args.domain_id + 10 + i)
        out["realtime"][ex] = r
        if not args.json:
            c, b, lat, comp = (
                r["controller_period"],
                r["baseline_period"],
                r["latency_ms"],
                r["compute_ms"],
            )
            print(
                f"realtime [{ex:6s}]: controller period error mean {c['mean_ms']:.3f} ms, "
                f"p99 {c['p99_ms']:.3f} ms, max {c['max_ms']:.3f} ms (n={c['n']}); "
                f"bare 100 Hz timer mean {b['mean_ms']:.3f} ms, p99 {b['p99_ms']:.3f} ms, "
                f"max {b['max_ms']:.3f} ms"
            )
            print(
                f"realtime [{ex:6s}]: sensor-to-command latency median {lat['median']:.2f} ms, "
                f"p99 {lat['p99']:.2f} ms (unsynchronised 100 Hz timers: 0-10 ms phase); "
                f"control step compute median {comp['median']:.3f} ms, p99 {comp['p99']:.3f} ms"
            )
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
