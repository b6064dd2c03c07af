"""Benchmark of the controller node's tick (prints figures, asserts nothing).

    .venv/bin/python bench/bench_tick.py [--calls 20000] [--pub-calls 6000] [--rounds 4]

1. The pure tick, ``wheelarm_control.tick.tick``, on realistic samples: the
   four-wheeled start (q1 = +90 deg, q3 = -120 deg, mode SMC) and an upright state in
   LQR; each call gets the previous call's state and samples one period newer (the
   encoders move a little, so the estimator differentiates). Beside it, in the same
   run and alternating with it, ``supervisor.step`` alone on the same states.
2. The rclpy publishes around it: a real rclpy node in-process (own Context, a free
   ROS domain id), publishers with the controller's QoS (COMMAND_QOS, STATE_QOS; the
   node's state publisher is a lifecycle publisher, a plain one here), filling and
   publishing a MotorCommand and a ControllerState as ``ControllerNode._publish`` does,
   with no subscriber, one subscriber in the same context and one in another process.
3. The whole ``ControllerNode._on_tick``: a ControllerNode (autostart, wall clock)
   whose ``_samples`` are fed by hand, ``_on_tick()`` called in a loop (every 100th
   tick also publishes /diagnostics); beside its wall time, the node's own figure
   ``ControllerState.compute_time_s``.

The publishing loops are paced (``--pub-rate-hz``, default 1 kHz, sleeping between
calls as between timer callbacks) so that a subscriber keeps up, as at the
controller's 100 Hz; the pure-function loops are not, except one paced tick() row for
comparison: a call after a sleep runs with cold caches and costs several times a call
in a tight loop (``--pub-rate-hz 1e6`` takes the pacing out).
Target: pure tick < 50 us median.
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
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"

# The subscriber in another process: counts what it gets until SIGINT, then prints it.
_SUBSCRIBER = textwrap.dedent(
    """
    import json, signal, sys
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from wheelarm_control.ros.qos import COMMAND_QOS, STATE_QOS
    from wheelarm_control.ros.spin import make_executor
    from wheelarm_msgs.msg import ControllerState, MotorCommand
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    rclpy.init(domain_id=int(sys.argv[1]), signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_tick_subscriber")
    n = {"cmd": 0, "state": 0}
    def on_cmd(m): n["cmd"] += 1
    def on_state(m): n["state"] += 1
    node.create_subscription(MotorCommand, "motor_command", on_cmd, COMMAND_QOS)
    node.create_subscription(ControllerState, "controller/state", on_state, STATE_QOS)
    ex = make_executor("events")
    ex.add_node(node)
    while not stop:
        ex.spin_once(timeout_sec=0.05)
    print(json.dumps(n), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    """
)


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


def stats_us(ts_s: list[float] | np.ndarray) -> tuple[float, float, int]:
    """(median, p99) in microseconds and the number of samples."""
    a = np.asarray(ts_s, dtype=float) * 1e6
    if a.size == 0:
        return math.nan, math.nan, 0
    return float(np.median(a)), float(np.percentile(a, 99)), int(a.size)


class Table:
    """Rows of (what, median us, p99 us, n, note), printed at the end."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float, int, str]] = []

    def add(self, what: str, ts_s: list[float] | np.ndarray, note: str = "") -> None:
        med, p99, n = stats_us(ts_s)
        self.rows.append((what, med, p99, n, note))

    def print(self) -> None:
        w = max(len(r[0]) for r in self.rows)
        print(f"\n{'':{w}}  {'median':>9}  {'p99':>9}  {'n':>6}")
        for what, med, p99, n, note in self.rows:
            line = f"{what:{w}}  {med:7.1f}us  {p99:7.1f}us  {n:6d}"
            print(f"{line}  {note}" if note else line)


# ------------------------------------------------------------------ 1. the pure tick


class TickCase:
    """A tick fed its own output state and samples one period newer on every call."""

    def __init__(self, name: str, tc, q1: float, q2: float, q3: float, sup) -> None:
        from wheelarm_control.conventions import wheel_encoder_from_q2
        from wheelarm_control.estimator import EstimatorState
        from wheelarm_control.tick import Samples, TickState

        self.name = name
        self.tc = tc
        self.period_ns = tc.period_ns
        self.q1, self.q2, self.q3 = q1, q2, q3
        self._enc = wheel_encoder_from_q2
        self.samples = Samples(q1_rad=q1, dq1_rad_s=0.01)
        self.t_ns = 10 * self.period_ns
        t_prev = (self.t_ns - self.period_ns) * 1e-9
        # a running estimate: angles known (the wheel encoder and q1 too, for the gyro dq2
        # and the q1 filter of the robust design), velocities zero
        est = EstimatorState(t_prev, q2, q3, 0.0, 0.0, wheel_encoder_from_q2(q2, q1), 0.0, q1)
        self.state = TickState(sup, est, True, 0)
        self.i = 0
        self.modes: set[str] = set()

    def _feed(self) -> None:
        """Samples one period newer: wheels and arm wobble by a few mrad."""
        self.i += 1
        self.t_ns += self.period_ns
        s = self.samples
        w = 0.003 * math.sin(0.05 * self.i)
        enc = self._enc(self.q2 + w, self.q1)
        s.joint_pos_rad[0] = s.joint_pos_rad[1] = enc
        s.joint_pos_rad[2] = s.joint_pos_rad[3] = self.q3 + 0.5 * w
        rx = self.t_ns - 1_000_000  # 1 ms old
        s.imu_rx_ns = s.gyro_rx_ns = s.joint_rx_ns = rx
        s.joint_stamp_ns = rx

    def run(self, n: int) -> tuple[list[float], object]:
        from wheelarm_control.tick import tick

        out = None
        ts = [0.0] * n
        pc = time.perf_counter
        for k in range(n):
            self._feed()
            t0 = pc()
            out = tick(self.tc, self.samples, self.state, self.t_ns)
            ts[k] = pc() - t0
            self.state = out.state
        assert out is not None
        self.modes.add(out.mode.name)
        return ts, out


def bench_pure(args: argparse.Namespace, table: Table):
    """Section 1; returns an SMC TickOutput (realistic values to publish)."""
    from wheelarm_control import controller_config, supervisor
    from wheelarm_control.params import ControllerParams, load_controller_params, load_robot_params
    from wheelarm_control.supervisor import Mode, SupervisorState
    from wheelarm_control.tick import tick_config

    robot = load_robot_params(CONFIG / "robot.yaml")
    cfg = controller_config.make_config(robot, ControllerParams.defaults())
    tc = tick_config(cfg)
    smc = TickCase("SMC", tc, math.pi / 2, 0.0, math.radians(-120.0), SupervisorState(Mode.SMC))
    lqr = TickCase("LQR", tc, 0.01, 3.0, -0.02, SupervisorState(Mode.LQR, 3.0, 4.0))
    # the robust design (observer, saturation-aware reaching, gyro dq2, q1 filter) in SMC
    cfg_r = controller_config.make_config(
        robot, load_controller_params(CONFIG / "controller_robust.yaml")
    )
    robust = TickCase(
        "robust", tick_config(cfg_r), math.pi / 2, 0.0, math.radians(-120.0),
        SupervisorState(Mode.SMC),
    )  # fmt: skip
    x_smc = (math.pi / 2, 0.0, math.radians(-120.0), 0.0, 0.0, 0.0)
    x_lqr = (0.01, 3.0, -0.02, 0.01, 0.02, -0.01)
    s_smc = SupervisorState(Mode.SMC)
    s_lqr = SupervisorState(Mode.LQR, 3.0, 4.0)

    def step_loop(x, s) -> Callable[[int], list[float]]:
        def run(n: int) -> list[float]:
            ts = [0.0] * n
            pc = time.perf_counter
            step = supervisor.step
            for k in range(n):
                t0 = pc()
                step(cfg, s, x, 1.0)
                ts[k] = pc() - t0
            return ts

        return run

    chunk = max(1, args.calls // args.rounds)
    res: dict[str, list[float]] = {k: [] for k in ("tS", "tL", "sS", "sL", "tR")}
    smc_out = None
    for r in range(args.rounds):
        order = ["tS", "sS", "tL", "sL", "tR"]
        for key in order if r % 2 == 0 else order[::-1]:
            if key == "tS":
                ts, smc_out = smc.run(chunk)
            elif key == "tL":
                ts, _ = lqr.run(chunk)
            elif key == "tR":
                ts, _ = robust.run(chunk)
            elif key == "sS":
                ts = step_loop(x_smc, s_smc)(chunk)
            else:
                ts = step_loop(x_lqr, s_lqr)(chunk)
            res[key] += ts
    table.add("tick() SMC, four-wheeled start", res["tS"], f"mode {'/'.join(smc.modes)}")
    table.add("supervisor.step SMC", res["sS"])
    table.add("tick() LQR, upright", res["tL"], f"mode {'/'.join(lqr.modes)}")
    table.add("supervisor.step LQR", res["sL"])
    table.add(
        "tick() robust design (controller_robust.yaml), four-wheeled start",
        res["tR"],
        f"mode {'/'.join(robust.modes)}",
    )
    paced: list[float] = []
    _paced(args.pub_calls, args.pub_rate_hz, lambda _k: paced.extend(smc.run(1)[0]))
    table.add(f"tick() SMC, paced at {args.pub_rate_hz:g} Hz", paced, "(as the rows below: colder)")
    med_t = np.median(res["tS"])
    med_s = np.median(res["sS"])
    met = max(med_t, np.median(res["tL"]), np.median(res["tR"])) < 50e-6
    print(
        f"tick/step (SMC) {med_t / med_s:.2f}x: the tick's own work beside the step "
        f"(samples, estimator, stale checks) {1e6 * (med_t - med_s):.1f} us; "
        f"target tick < 50 us median: {'met' if met else 'NOT met'}"
    )
    return smc_out


# ------------------------------------------------------------------ 2. publishes


def _spawn_subscriber(domain_id: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-c", _SUBSCRIBER, str(domain_id)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )


def _wait(pred: Callable[[], bool], timeout_s: float, spin: Callable[[], None] | None) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        if spin is not None:
            spin()
        else:
            time.sleep(0.02)
    return pred()


def _paced(n: int, rate_hz: float, body: Callable[[int], None]) -> None:
    """Call body(k) n times at rate_hz (sleeping in between, as a timer would)."""
    period = 1.0 / rate_hz
    nxt = time.perf_counter()
    for k in range(n):
        nxt += period
        body(k)
        left = nxt - time.perf_counter()
        if left > 0:
            time.sleep(left)


def bench_publish(args: argparse.Namespace, table: Table, out, children: list) -> None:
    """Sections 2 and 3 (one rclpy Context)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from wheelarm_control.conventions import set_stamp
    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_control.ros.qos import COMMAND_QOS, STATE_QOS, no_events_pub
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=args.domain_id)
    node = rclpy.create_node("bench_tick_pub", context=ctx)
    sub_node = rclpy.create_node("bench_tick_same_ctx_sub", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sub_node)
    ctrl = None
    try:
        cmd_pub = node.create_publisher(
            MotorCommand, "motor_command", COMMAND_QOS, event_callbacks=no_events_pub()
        )
        state_pub = node.create_publisher(
            ControllerState, "controller/state", STATE_QOS, event_callbacks=no_events_pub()
        )
        cmd = MotorCommand()
        st = ControllerState()
        pc = time.perf_counter
        got = {"n": 0}

        def publish(now_ns: int) -> tuple[float, float]:
            """As ControllerNode._publish; (total, the two publish() calls) [s]."""
            t0 = pc()
            set_stamp(cmd.header.stamp, now_ns)
            u1, u2 = out.u_a
            cmd.arm_current_a = u1
            cmd.wheel_current_a = u2
            cmd.mode = int(out.mode)
            ta = pc()
            cmd_pub.publish(cmd)
            tb = pc()
            st.header.stamp = cmd.header.stamp
            st.theta_g_rad = out.theta_g
            st.dtheta_g_rad_s = out.dtheta_g
            st.s1 = out.s1
            st.s2 = out.s2
            st.det_b = out.det_B
            st.saturated = out.saturated
            x = out.x
            st.mode = int(out.mode)
            st.q_rad[0], st.q_rad[1], st.q_rad[2] = x[0], x[1], x[2]
            st.dq_rad_s[0], st.dq_rad_s[1], st.dq_rad_s[2] = x[3], x[4], x[5]
            st.arm_current_a = u1
            st.wheel_current_a = u2
            st.switch_time_s = out.switch_time_s
            st.fault_reason = out.fault_reason
            st.compute_time_s = pc() - t0
            tc = pc()
            state_pub.publish(st)
            td = pc()
            return td - t0, (tb - ta) + (td - tc)

        def matched(pubs, n: int) -> Callable[[], bool]:
            return lambda: all(p.get_subscription_count() == n for p in pubs)

        cases = ("none", "same context", "other process")
        total: dict[str, list[float]] = {c: [] for c in cases}
        pub_only: dict[str, list[float]] = {c: [] for c in cases}
        received: dict[str, list[int]] = {c: [0, 0] for c in cases}
        chunk = max(1, args.pub_calls // args.rounds)
        pubs = (cmd_pub, state_pub)
        for r in range(args.rounds):
            for case in cases if r % 2 == 0 else cases[::-1]:
                proc = subs = None
                drain = None
                if case == "same context":

                    def count(_m) -> None:
                        got["n"] += 1

                    subs = [
                        sub_node.create_subscription(
                            MotorCommand, "motor_command", count, COMMAND_QOS
                        ),
                        sub_node.create_subscription(
                            ControllerState, "controller/state", count, STATE_QOS
                        ),
                    ]
                    got["n"] = 0

                    def drain() -> None:
                        # take both messages now (up to 0.5 ms), so the reader never overflows
                        deadline = pc() + 5e-4
                        want = got["n"] + 2
                        while got["n"] < want and pc() < deadline:
                            ex.spin_once(timeout_sec=0.0)

                elif case == "other process":
                    proc = _spawn_subscriber(args.domain_id)
                    children.append(proc)
                want = 0 if case == "none" else 1
                spin = (lambda: ex.spin_once(timeout_sec=0.02)) if subs else None
                if not _wait(matched(pubs, want), 30.0, spin):
                    print(f"  [{case}] publishers never matched {want} subscriber(s); skipped")
                    continue
                ts_tot = [0.0] * chunk
                ts_pub = [0.0] * chunk

                def body(k: int, ts_tot=ts_tot, ts_pub=ts_pub, drain=drain) -> None:
                    ts_tot[k], ts_pub[k] = publish(time.time_ns())
                    if drain is not None:
                        drain()

                _paced(chunk, args.pub_rate_hz, body)
                total[case] += ts_tot
                pub_only[case] += ts_pub
                if subs:
                    _wait(
                        lambda: got["n"] >= 2 * chunk, 2.0, lambda: ex.spin_once(timeout_sec=0.01)
                    )
                    received[case][0] += got["n"]
                    received[case][1] += 2 * chunk
                    for s in subs:
                        sub_node.destroy_subscription(s)
                if proc is not None:
                    time.sleep(0.2)
                    stop(proc)
                    children.remove(proc)
                    try:
                        n = json.loads((proc.stdout.read() or "{}").strip().splitlines()[-1])
                        received[case][0] += n.get("cmd", 0) + n.get("state", 0)
                    except (ValueError, IndexError):
                        pass
                    received[case][1] += 2 * chunk
        for case in cases:
            rec, sent = received[case]
            note = f"received {rec}/{sent}" if sent else ""
            table.add(f"publish cmd+state, sub: {case}", total[case], note)
            table.add("  of which the 2 publish() calls", pub_only[case])

        # ---------------------------------------------------------- 3. _on_tick
        node.destroy_publisher(cmd_pub)
        node.destroy_publisher(state_pub)
        rclpy.logging.set_logger_level("bench_tick_controller", rclpy.logging.LoggingSeverity.WARN)
        ctrl = ControllerNode(
            "bench_tick_controller",
            context=ctx,
            parameter_overrides=[Parameter("autostart", value=True)],
        )
        if ctrl.lifecycle_state() != "active":
            print(f"ControllerNode is {ctrl.lifecycle_state()}, not active; _on_tick skipped")
            return
        from wheelarm_control.conventions import wheel_encoder_from_q2

        q1, q2, q3 = math.pi / 2, 0.0, math.radians(-120.0)
        clock = ctrl.get_clock()
        tick_cases = ("none", "other process")
        wall: dict[str, list[float]] = {c: [] for c in tick_cases}
        comp: dict[str, list[float]] = {c: [] for c in tick_cases}
        diag: dict[str, list[float]] = {c: [] for c in tick_cases}
        modes: set[str] = set()
        chunk = max(1, args.pub_calls // args.rounds)
        cpubs = [
            p for p in ctrl.publishers if p.topic_name in ("/motor_command", "/controller/state")
        ]
        for r in range(args.rounds):
            for case in tick_cases if r % 2 == 0 else tick_cases[::-1]:
                proc = None
                if case == "other process":
                    proc = _spawn_subscriber(args.domain_id)
                    children.append(proc)
                want = 0 if case == "none" else 1
                if not _wait(matched(cpubs, want), 30.0, None):
                    print(f"  [_on_tick {case}] never matched {want} subscriber(s); skipped")
                    continue

                def body(k: int, case=case) -> None:
                    s = ctrl._samples
                    w = 0.003 * math.sin(0.05 * k)
                    s.q1_rad = q1
                    s.dq1_rad_s = 0.01
                    enc = wheel_encoder_from_q2(q2 + w, q1)
                    s.joint_pos_rad[0] = s.joint_pos_rad[1] = enc
                    s.joint_pos_rad[2] = s.joint_pos_rad[3] = q3 + 0.5 * w
                    rx = clock.now().nanoseconds
                    s.imu_rx_ns = s.gyro_rx_ns = s.joint_rx_ns = s.joint_stamp_ns = rx
                    t0 = pc()
                    ctrl._on_tick()
                    dt = pc() - t0
                    if ctrl._ticks % 100 == 0:
                        diag[case].append(dt)
                    else:
                        wall[case].append(dt)
                    comp[case].append(ctrl._state_msg.compute_time_s)

                _paced(chunk, args.pub_rate_hz, body)
                modes.add(ctrl.supervisor_state.mode.name)
                if proc is not None:
                    time.sleep(0.2)
                    stop(proc)
                    children.remove(proc)
        for case in tick_cases:
            table.add(
                f"ControllerNode._on_tick, sub: {case}",
                wall[case],
                f"mode {'/'.join(sorted(modes))}; without the 1 Hz diagnostics ticks",
            )
            table.add("  the diagnostics ticks (every 100th)", diag[case])
            table.add(
                "  ControllerState.compute_time_s", comp[case], "(node's own: to after cmd publish)"
            )
    finally:
        if ctrl is not None:
            ctrl.destroy_node()
        ex.shutdown()
        sub_node.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000, help="pure-function calls per case")
    ap.add_argument("--pub-calls", type=int, default=6000, help="publishes/_on_tick per case")
    ap.add_argument("--pub-rate-hz", type=float, default=1000.0, help="pace of the publishes")
    ap.add_argument("--rounds", type=int, default=4, help="alternations of the cases")
    ap.add_argument("--domain-id", type=int, default=212 + os.getpid() % 20)
    ap.add_argument("--no-ros", action="store_true", help="only the pure functions")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("RCUTILS_LOGGING_SEVERITY_THRESHOLD", "WARN")
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

    table = Table()
    print("== 1. pure tick() and supervisor.step, alternating")
    out = bench_pure(args, table)
    children: list[subprocess.Popen] = []
    if not args.no_ros:
        print(f"== 2./3. rclpy publishes and ControllerNode._on_tick (domain {args.domain_id})")
        try:
            bench_publish(args, table, out, children)
        finally:
            for proc in children:
                stop(proc)
    table.print()
    load = "/".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"(load average {load} on {os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
