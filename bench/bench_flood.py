"""The control period under a sensor flood: command-stamp gaps with and without it, one run.

    .venv/bin/python bench/bench_flood.py [--seconds 5] [--rates 0,10000,50000] [--flooders 2]

For each rate of ``--rates`` [messages/s] a fresh simulator (real time) and controller
(wall time) run as processes over Fast DDS, with ``--flooders`` publisher processes
started and held ready; 2 s after the controller drives (SMC/LQR) the flooders publish
valid ``imu/data`` messages at that rate in all (0: no flood) for ``--seconds``, and the
bench records the header stamps of the controller's ``motor_command`` in that window.
Printed per rate: the rate reached; the gaps between command stamps (median,
p99, max) and the count of commands in the window, overall and while the controller
still drove; when the fault came (after the flood began) and its reason; whether every
command after it was zero current. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

VENV = Path(sys.prefix)
LOGS = Path(__file__).resolve().parents[1] / "log" / "bench_flood"
LIVE = (1, 2)
FAULT = 3

# Publishes valid IMU samples at argv[2] messages/s for argv[1] s, paced in 1 ms steps
# (as fast as it can when the rate is beyond it); prints when it began and the rate
# reached. Each sample carries the simulator's true pitch (sim/true_state) and no stamp
# (received now), so the flood is consistent with the robot: what it costs the
# controller is time, not a wrong estimate that the input checks would fault on first.
FLOODER = """
import sys, time, rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Imu, JointState
from wheelarm_control.conventions import pitch_quaternion
from wheelarm_control.ros.qos import SENSOR_PUB_QOS, SENSOR_SUB_QOS
rclpy.init()
node = rclpy.create_node("flooder")
pub = node.create_publisher(Imu, "imu/data", SENSOR_PUB_QOS)
msg = Imu()
msg.header.frame_id = "base_link"
def on_truth(m):
    o = msg.orientation
    o.x, o.y, o.z, o.w = pitch_quaternion(m.position[0])
node.create_subscription(JointState, "sim/true_state", on_truth, SENSOR_SUB_QOS)
ex = SingleThreadedExecutor()
ex.add_node(node)
end = time.monotonic() + 10.0
while msg.orientation.w == 0.0 and msg.orientation.y == 0.0 and time.monotonic() < end:
    ex.spin_once(timeout_sec=0.05)  # discovery, and the first true state
rate = float(sys.argv[2])
print("ready", flush=True)
sys.stdin.readline()  # "go": the bench starts every flooder at once, its start-up done
print(time.time(), flush=True)
n, t0 = 0, time.monotonic()
end = t0 + float(sys.argv[1])
while (now := time.monotonic()) < end:
    ex.spin_once(timeout_sec=0.0)
    due = rate * (now - t0)
    if n >= due:
        time.sleep(0.001)
        continue
    for _ in range(int(due) - n):
        pub.publish(msg)
        n += 1
print(n / (time.monotonic() - t0), flush=True)
"""


def gap_line(stamps: list[float]) -> str:
    """Count, median, p99 and max of the gaps between successive command stamps."""
    if len(stamps) < 3:
        return f"{len(stamps)} commands"
    g = np.diff(np.asarray(stamps)) * 1e3
    return (
        f"{len(stamps)} commands, gaps median {np.median(g):.1f} ms, p99 "
        f"{np.percentile(g, 99):.1f} ms, max {g.max():.1f} ms"
    )


def print_faults(log_path: Path, t0: float) -> None:
    """The controller's first FAULT line (its log: the bench may miss messages under load)
    and its period watch's WARN lines (a step overdue while the whole process was held)."""
    text = log_path.read_text(errors="replace").splitlines()
    held = [line for line in text if "this watch was held up too" in line]
    if held:
        print(f"  controller log: {len(held)} held-up WARN line(s), the first: {held[0][:200]}")
    for line in text:
        m = re.match(r"\[ERROR\] \[(\d+\.\d+)\] \[\w+\]: (FAULT.*)", line)
        if m:
            print(f"  controller log, {float(m[1]) - t0:+.3f} s: {m[2][:300]}")
            return
    print(f"  controller log: no FAULT line ({log_path})")


def run_rate(args: argparse.Namespace, env: dict[str, str], rate: float) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from wheelarm_control.ros.qos import COMMAND_QOS, STATE_QOS
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    ctrl_cmd = [str(VENV / "lib/wheelarm_control/controller")]
    if args.executor:
        ctrl_cmd += ["--executor", args.executor]
    LOGS.mkdir(parents=True, exist_ok=True)
    log_path = LOGS / f"controller_{rate:.0f}.log"
    with open(log_path, "w") as log:  # (the children keep their own copy of the descriptor)
        procs = [
            subprocess.Popen([str(VENV / "lib/wheelarm_sim/simulator")], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
            subprocess.Popen(ctrl_cmd, env=env, stdout=log, stderr=subprocess.STDOUT),
        ]  # fmt: skip
    node = rclpy.create_node("bench_flood")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    # (stamp [s], mode, arm, wheel current) of each command; the fault reasons seen
    commands: list[tuple[float, int, float, float]] = []
    reasons: list[str] = []

    def on_command(m: MotorCommand) -> None:
        t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        commands.append((t, m.mode, m.arm_current_a, m.wheel_current_a))

    node.create_subscription(MotorCommand, "motor_command", on_command, COMMAND_QOS)
    node.create_subscription(
        ControllerState, "controller/state", lambda m: reasons.append(m.fault_reason), STATE_QOS
    )

    paused = [0.0, 0.0]  # the bench's own longest pause between two spins [s], last spin

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while (now := time.monotonic()) < end:
            if paused[1]:
                paused[0] = max(paused[0], now - paused[1])
            ex.spin_once(timeout_sec=0.01)
            paused[1] = time.monotonic()

    flooders: list[subprocess.Popen] = []
    readers: list[threading.Thread] = []
    lines: list[list[str]] = []
    label = f"{rate:.0f} msg/s" if rate else "no flood"
    try:
        if rate:  # started first and held: their start-up is not the flood's
            flooders = [
                subprocess.Popen(
                    [sys.executable, "-c", FLOODER, str(args.seconds), str(rate / args.flooders)],
                    env=env,
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    text=True,
                )
                for _ in range(args.flooders)
            ]
            lines = [[] for _ in flooders]
            readers = [
                threading.Thread(target=lambda f=f, out=out: out.extend(f.stdout), daemon=True)
                for f, out in zip(flooders, lines, strict=True)
            ]
            for r in readers:
                r.start()
        # the bench spins all the while: its reader keeps only the last 10 commands
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and (
            sum(c[1] in LIVE for c in commands) < 50 or not all(lines)
        ):
            spin(0.05)
        if not any(c[1] in LIVE for c in commands) or not all(lines):
            print(f"{label}: the controller never drove, or a flooder never got ready, in 90 s")
            return
        spin(2.0)  # settle: every process has started
        if any(c[1] == FAULT for c in commands):
            print(f"{label}: the controller faulted before the window (see {log_path})")
        n0 = len(commands)
        paused[0] = 0.0
        if rate:
            for f in flooders:
                f.stdin.write("go\n")
                f.stdin.flush()
            while time.monotonic() < deadline + 30.0 and not all(len(o) > 1 for o in lines):
                spin(0.01)
            t0 = min((float(o[1]) for o in lines if len(o) > 1), default=time.time())
            spin(max(0.0, t0 + args.seconds - time.time()))
        else:
            t0 = time.time()
            spin(args.seconds)
        spin(0.3)  # the commands still in flight
        window = [c for c in commands[n0:] if t0 <= c[0] <= t0 + args.seconds]
        reached = 0.0
        for f, r, out in zip(flooders, readers, lines, strict=True):
            f.wait(timeout=30)
            r.join(timeout=5)
            reached += float(out[-1]) if len(out) > 2 else 0.0
        stamps = [c[0] for c in window]
        print(f"{label}:" + (f" reached {reached:.0f} imu/data messages/s in all" if rate else ""))
        print(f"  all commands in the {args.seconds:g} s window: {gap_line(stamps)}")
        before = [c[0] for c in commands if c[0] < t0]
        if stamps and before:
            print(
                f"  gap from the last command before the window to the first in it: "
                f"{(stamps[0] - max(before)) * 1e3:.1f} ms"
            )
        fault = next((c for c in window if c[1] == FAULT), None)
        live = [c[0] for c in window if fault is None or c[0] < fault[0]]
        print(f"  while driving (until the fault):  {gap_line(live)}")
        if fault is None:
            print("  no fault")
        else:
            later = [c for c in window if c[0] >= fault[0]]
            zero = all(c[2] == 0.0 and c[3] == 0.0 and c[1] not in LIVE for c in later)
            print(
                f"  FAULT {fault[0] - t0:.3f} s after the flood began; every command after it "
                f"zero current: {zero}; after it: {gap_line([c[0] for c in later])}"
            )
            reason = next((r for r in reasons if r), "")
            print(f"  reason (controller/state): {reason[:300]}")
        print_faults(log_path, t0)
        # (its reader keeps 10 commands: a pause of the bench over 100 ms may lose some)
        print(f"  the bench's own longest pause in the window: {paused[0] * 1e3:.0f} ms")
    finally:
        for p in (*flooders, *procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (*flooders, *procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        ex.shutdown()
        node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="the window of each rate [s]")
    ap.add_argument("--rates", default="0,10000,50000", help="flood rates [messages/s], 0 = none")
    ap.add_argument("--flooders", type=int, default=2, help="publisher processes of a flood")
    ap.add_argument("--executor", choices=("events", "single"), default=None,
                    help="the controller's executor (default: its own default)")  # fmt: skip
    ap.add_argument("--domain", type=int, default=173)
    args = ap.parse_args(argv)
    try:
        rates = [float(r) for r in args.rates.split(",")]
    except ValueError:
        print(f"bench_flood: error: --rates {args.rates!r}: not numbers", file=sys.stderr)
        return 2
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(args.domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        PYTHONUNBUFFERED="1",
    )
    os.environ.update(env)
    import rclpy

    rclpy.init()
    try:
        for rate in rates:
            run_rate(args, env, rate)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
