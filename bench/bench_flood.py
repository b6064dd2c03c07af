"""The control period under a sensor flood: command gaps with and without it, in one run.

    .venv/bin/python bench/bench_flood.py [--seconds 5] [--flooders 2]

The simulator (real time) and the controller (wall time) run as processes over Fast
DDS. For ``--seconds`` the bench records the controller's ``motor_command`` receive
times; then ``--flooders`` processes publish valid ``imu/data`` messages as fast as they
can (tens of thousands a second) for as long again. Printed: the publish rate reached,
the gaps between the controller's commands in each phase (median, p99, max), and what
the controller did (its fault reason: the flood detector closes the flooding topic, so
the timer keeps its period and the commands are zero). Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VENV = Path(sys.prefix)

FLOODER = """
import sys, time, rclpy
from sensor_msgs.msg import Imu
from wheelarm_control.ros.qos import SENSOR_PUB_QOS
rclpy.init()
node = rclpy.create_node("flooder")
pub = node.create_publisher(Imu, "imu/data", SENSOR_PUB_QOS)
msg = Imu()
msg.header.frame_id = "base_link"
msg.orientation.y = msg.orientation.w = 0.5 ** 0.5  # the robot lying: q1 = 90 deg
n, t0 = 0, time.monotonic()
end = t0 + float(sys.argv[1])
while time.monotonic() < end:
    pub.publish(msg)
    n += 1
print(n / (time.monotonic() - t0), flush=True)
"""


def gaps_ms(times: list[float]) -> str:
    if len(times) < 3:
        return "too few commands"
    g = np.diff(np.asarray(times)) * 1e3
    return (
        f"{len(times)} commands, gap median {np.median(g):.1f} ms, p99 "
        f"{np.percentile(g, 99):.1f} ms, max {g.max():.1f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="each phase [s]")
    ap.add_argument("--flooders", type=int, default=2)
    ap.add_argument("--domain", type=int, default=173)
    args = ap.parse_args(argv)
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(args.domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=str(VENV),
        PYTHONUNBUFFERED="1",
    )
    os.environ.update(env)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from wheelarm_control.ros.qos import COMMAND_QOS, STATE_QOS
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    procs = [
        subprocess.Popen([str(VENV / "lib/wheelarm_sim/simulator")], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        subprocess.Popen([str(VENV / "lib/wheelarm_control/controller")], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    ]  # fmt: skip
    rclpy.init()
    node = rclpy.create_node("bench_flood")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    commands: list[tuple[float, int, float]] = []
    reasons: list[str] = []
    node.create_subscription(
        MotorCommand,
        "motor_command",
        lambda m: commands.append((time.monotonic(), m.mode, m.wheel_current_a)),
        COMMAND_QOS,
    )
    node.create_subscription(
        ControllerState, "controller/state", lambda m: reasons.append(m.fault_reason), STATE_QOS
    )

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)

    flooders: list[subprocess.Popen] = []
    try:
        deadline = time.monotonic() + 30.0
        while not any(c[1] in (1, 2) for c in commands) and time.monotonic() < deadline:
            spin(0.05)
        n0 = len(commands)
        spin(args.seconds)
        quiet = [c[0] for c in commands[n0:]]
        n1 = len(commands)
        flooders = [
            subprocess.Popen(
                [sys.executable, "-c", FLOODER, str(args.seconds)],
                env=env,
                stdout=subprocess.PIPE,
                text=True,
            )
            for _ in range(args.flooders)
        ]
        spin(args.seconds)
        flooded = commands[n1:]
        rates = [float(f.communicate(timeout=30)[0] or 0.0) for f in flooders]
        print(f"without a flood: {gaps_ms(quiet)}")
        print(f"flood: {args.flooders} publisher(s), {sum(rates):.0f} imu/data messages/s in all")
        print(f"with the flood:  {gaps_ms([c[0] for c in flooded])}")
        faults = sorted({r for r in reasons if "flood" in r})
        print(f"controller: {faults[0] if faults else 'no flood fault'}")
        others = sorted({r[:120] for r in reasons if r and "flood" not in r})
        if others:
            print(f"  other fault reasons: {others[:3]}")
        live = sum(1 for c in flooded if c[1] in (1, 2))
        print(f"  commands in SMC/LQR during the flood: {live}; zero current after the fault: "
              f"{all(c[2] == 0.0 for c in flooded if c[1] == 3)}")  # fmt: skip
    finally:
        for p in (*flooders, *procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (*flooders, *procs):
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
