"""Stale-sensor faults are real: none under load in real time, one when a sensor stops.

The simulator (realtime) and the controller run as processes over Fast DDS with two
busy processes beside them. How fast a stop is caught (the 100 ms figure) is measured
by bench/bench_stale.py, not asserted here.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import next_domain_id

VENV = Path(sys.prefix)
LOADED_S = 20.0


def test_no_false_stale_fault_under_load_and_a_real_stop_is_caught(ros_env):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from wheelarm_control.qos import STATE_QOS
    from wheelarm_msgs.msg import ControllerState

    domain = next_domain_id()
    env = ros_env(domain)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    sim = subprocess.Popen(
        [str(VENV / "lib/wheelarm_sim/simulator"), "--ros-args", "-p", "clock_mode:=realtime"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ctrl = subprocess.Popen(
        [str(VENV / "lib/wheelarm_control/controller")],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("stale_watch", context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    states: list[tuple[float, int, str]] = []
    node.create_subscription(
        ControllerState,
        "controller/state",
        lambda m: states.append((time.monotonic(), m.mode, m.fault_reason)),
        STATE_QOS,
    )
    try:
        deadline = time.monotonic() + 30.0
        while not any(s[1] in (1, 2) for s in states) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert any(s[1] in (1, 2) for s in states), "the controller never commanded"
        t_end = time.monotonic() + LOADED_S
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        faults = [s for s in states if s[1] == 3]
        assert not faults, f"{len(faults)} false FAULTs under load, first: {faults[0][2]}"
        assert sum(1 for s in states if s[1] in (1, 2)) > 5 * LOADED_S  # it kept ticking

        sim.send_signal(signal.SIGSTOP)  # now the sensors really stop
        n = len(states)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not any(s[1] == 3 for s in states[n:]):
            ex.spin_once(timeout_sec=0.02)
        stale = [s for s in states[n:] if s[1] == 3]
        assert stale and "stale" in stale[0][2], "a stopped simulator gave no stale FAULT"
    finally:
        sim.send_signal(signal.SIGCONT)
        for p in (ctrl, sim):
            p.send_signal(signal.SIGINT)
        for p in (ctrl, sim, *busy):
            if p in busy:
                p.kill()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
