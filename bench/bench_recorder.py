"""Recorder throughput: messages/s it sustains without loss vs the rate the stack needs.

Runs the installed recorder as a process and publishes bursts of N messages on the
five 100 Hz topics (imu, gyro, joints, command, state) at increasing target rates;
reports, per rate, how many the bag holds and the sustained rate. The stack needs
about 500 msg/s per sim-second (plus /clock, 100/s) times the lockstep speed-up
(about 5x measured by the demo): ~3000 msg/s.

    .venv/bin/python bench/bench_recorder.py
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from wheelarm_bag.reader import iter_raw
from wheelarm_bag.topics import DEFAULT_TOPICS, message_class

TOPICS = [t for t in DEFAULT_TOPICS if t.name in ("imu/data", "gyro/data", "joint_states",
                                                  "motor_command", "controller/state")]  # fmt: skip
LOCKSTEP_TARGET = 20  # sim s per wall s: the lockstep target of the nodes (bench_nodes.py)
NEEDED = 600 * LOCKSTEP_TARGET  # msg/s: (5 topics x 100 Hz + /clock 100 Hz) x speed-up


def run(rate_msgs_s: float, seconds: float, domain: int) -> tuple[int, int, float]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), AMENT_PREFIX_PATH=sys.prefix)
    tmp = Path(tempfile.mkdtemp())
    bag = tmp / "bag"
    topics = [f"{t.name}:{t.msgtype}" for t in TOPICS]
    rec = subprocess.Popen(
        [str(Path(sys.prefix) / "lib/wheelarm_bag/recorder"), "-o", str(bag), "-t", *topics],
        env=env, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_pub", context=ctx)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [
        (node.create_publisher(message_class(t.msgtype), t.name, qos), message_class(t.msgtype)())
        for t in TOPICS
    ]
    while not all(p.get_subscription_count() for p, _ in pubs):
        time.sleep(0.05)
    time.sleep(0.5)
    steps = int(seconds * rate_msgs_s / len(pubs))
    t0 = time.monotonic()
    for i in range(steps):
        for p, m in pubs:
            p.publish(m)
        delay = t0 + (i + 1) * len(pubs) / rate_msgs_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    elapsed = time.monotonic() - t0
    rec.send_signal(signal.SIGINT)
    rec.wait(timeout=120)
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    got = sum(Counter(r.topic for r in iter_raw(bag)).values())
    return steps * len(pubs), got, elapsed


def main() -> int:
    domain = 150 + os.getpid() % 50
    print(f"needed: ~{NEEDED} msg/s (600 msg per sim-second x {LOCKSTEP_TARGET}x lockstep)")
    print(f"{'target msg/s':>12} {'published':>10} {'in bag':>8} {'achieved msg/s':>15} lost")
    for rate in (1000, 3000, 6000, 10000, 20000):
        sent, got, elapsed = run(rate, 3.0, domain)
        print(f"{rate:>12} {sent:>10} {got:>8} {sent / elapsed:>15.0f} {sent - got}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
