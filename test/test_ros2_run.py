"""`ros2 run` as a ROS user types it: the installed executables with no arguments,
a clock mismatch named in the log, and two robots under /r1 and /r2 on one domain.

Every node runs as its own process from ``<prefix>/lib/<package>/<executable>`` (where
``ros2 run`` finds it), on a ROS domain of the test's own, loopback only; the test
watches from its own rclpy context.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from ros_helpers import call, raise_priority

from conftest import CONFIG_DIR, next_domain_id
from wheelarm_control.ros.startup_watch import clock_mismatch, missing_sensors
from wheelarm_control.supervisor import Mode
from wheelarm_sim.node import REALTIME_BEHIND

LIB = Path(sys.prefix) / "lib"
CONTROLLER = LIB / "wheelarm_control" / "controller"
SIMULATOR = LIB / "wheelarm_sim" / "simulator"

#: Wall time allowed for discovery plus a real-time transformation (about 4 s to the
#: LQR switch, a few more to settle) on a busy 2-core machine.
STAND_UP_TIMEOUT_S = 90.0
#: The node topics of a domain that are global by design (not under a robot's namespace).
GLOBAL_TOPICS = {"/diagnostics", "/rosout", "/parameter_events"}


class Procs:
    """Child processes with their logs (stdout and stderr in one file each)."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env, self.log_dir = env, log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.attempt = 0

    def start(self, name: str, exe: Path, *args: str) -> subprocess.Popen:
        with open(self.log_dir / f"{name}.log", "wb") as log:
            proc = subprocess.Popen(
                [str(exe), *args], env=self.env, stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, preexec_fn=raise_priority,
            )  # fmt: skip
        self.procs[name] = proc
        return proc

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def logs(self) -> str:
        return "\n".join(f"--- {n}:\n{self.log(n)[-3000:]}" for n in self.procs)

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)

    def restart(self) -> None:
        """Stop everything; the next processes log to a new folder."""
        self.stop()
        self.procs = {}
        self.attempt += 1
        self.log_dir = self.log_dir / f"attempt{self.attempt}"
        self.log_dir.mkdir()


@pytest.fixture
def procs(ros, ros_env, tmp_path):
    p = Procs(ros_env(ros.domain_id), tmp_path)
    try:
        yield p
    finally:
        p.stop()


class Robot:
    """What the test sees of one robot: its true state and controller states."""

    def __init__(self, ros: Any, ns: str = "", tag: str = "") -> None:
        import rclpy
        from sensor_msgs.msg import JointState

        from wheelarm_control.ros.qos import SENSOR_SUB_QOS, STATE_QOS
        from wheelarm_msgs.msg import ControllerState

        self.ns = ns
        name = f"probe{ns.replace('/', '_')}{tag}"
        self.node = ros.add(rclpy.create_node(name, context=ros.context))
        self.true: list = []
        self.modes: set[int] = set()
        self.node.create_subscription(
            JointState, f"{ns}/sim/true_state", self.true.append, SENSOR_SUB_QOS
        )
        self.node.create_subscription(
            ControllerState, f"{ns}/controller/state", lambda m: self.modes.add(m.mode), STATE_QOS
        )

    def stood_up(self, n: int = 50) -> bool:
        """The last n true states (0.5 s at 100 Hz) upright and at rest, and the LQR reached."""
        last = self.true[-n:]
        return (
            len(last) == n
            and int(Mode.LQR) in self.modes
            and all(
                abs(m.position[0]) < math.radians(1.0)
                and abs(m.position[2]) < math.radians(2.0)
                and abs(m.velocity[0]) < math.radians(5.0)
                for m in last
            )
        )

    def faulted(self) -> bool:
        """The controller latched FAULT: it cannot stand up without a ~/reset."""
        return int(Mode.FAULT) in self.modes

    def state(self) -> str:
        if not self.true:
            return f"{self.ns or '/'}: no sim/true_state"
        q = [round(math.degrees(v), 2) for v in self.true[-1].position]
        return (
            f"{self.ns or '/'}: {len(self.true)} true states, last q = {q} deg, modes {self.modes}"
        )


#: What a stalled machine does to a real-time loop: a controller faults on a stale sensor
#: (this shared VM at times stops a process for seconds). A real-time run is tried again,
#: up to twice, on that fault alone; any other failure, or a third one, fails the test.
STALE_FAULT = "stale: last received"
#: The wait before a real-time run is tried again [s, wall].
RETRY_PAUSE_S = 5.0
#: What the logs say when the machine, not the stack, stalled a real-time run: a
#: controller's stale-sensor fault, or the simulator behind the wall clock.
MACHINE_STALLED = (STALE_FAULT, REALTIME_BEHIND)


#: How long a controller's log may lag behind the FAULT its mode topic showed [s, wall]:
#: the mode is seen at once, the process's log line is flushed later.
FAULT_LOG_WAIT_S = 5.0


def logs_with_the_fault(procs: Procs, robots: list[Robot]) -> str:
    """The processes' logs, once they hold the FAULT line of each robot that faulted."""
    faulted = sum(r.faulted() for r in robots)
    deadline = time.monotonic() + FAULT_LOG_WAIT_S
    logs = procs.logs()
    while logs.count("FAULT at t = ") < faulted and time.monotonic() < deadline:
        time.sleep(0.1)
        logs = procs.logs()
    return logs


def run_until_standing(
    ros: Any, procs: Procs, start: Callable[[str], list[Robot]], attempts: int = 3
) -> list[Robot]:
    """start(tag) starts the processes and returns the robots to watch; wait until all stand."""
    for attempt in range(attempts):
        robots = start(f"_{attempt}")
        # a latched FAULT ends the wait at once: the robot cannot stand up from it, and
        # waiting out the timeout cost 90 s of a stalled CI run before its second attempt
        ros.spin_until(
            lambda rs=robots: all(r.stood_up() for r in rs) or any(r.faulted() for r in rs),
            STAND_UP_TIMEOUT_S,
        )
        if all(r.stood_up() for r in robots):
            return robots
        states = "\n".join(r.state() for r in robots)
        report = states + "\n" + logs_with_the_fault(procs, robots)
        # the lines that name a stall: whether to try again, and what the warning quotes
        stalled = [line for line in report.splitlines() if any(m in line for m in MACHINE_STALLED)]
        if attempt + 1 == attempts or not stalled:
            raise AssertionError(report)
        warnings.warn(
            f"real-time run tried again after the machine stalled it:\n{states}\n"
            + "\n".join(stalled[:5]),
            stacklevel=2,
        )
        procs.restart()
        # a pause before the next try: the load that stalled this one (the other worker's
        # study, say) often lasts seconds, and a try at once met it again in CI
        time.sleep(RETRY_PAUSE_S)
    raise AssertionError("unreachable")


def wait_for_log(procs: Procs, name: str, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in procs.log(name):
            return
        time.sleep(0.1)
    raise AssertionError(f"{name} did not log {text!r} within {timeout_s:g} s:\n{procs.logs()}")


# ---------------------------------------------------------------- no arguments


def test_plain_ros2_run_of_both_nodes_stands_the_robot_up(ros, procs):
    def start(tag: str) -> list[Robot]:
        robot = Robot(ros, tag=tag)
        procs.start("simulator", SIMULATOR)
        procs.start("controller", CONTROLLER)
        return [robot]

    run_until_standing(ros, procs, start)
    for name in procs.procs:
        assert procs.procs[name].poll() is None, procs.logs()
    # the log says what each node does, and names no mismatch
    sim, ctrl = procs.log("simulator"), procs.log("controller")
    assert "realtime simulation, RK4 at 1000 Hz" in sim, sim
    assert "publishing /imu/data (100 Hz), /gyro/data (100 Hz), /joint_states (100 Hz)" in sim
    assert "on /motor_command" in sim
    assert "on wall time; waiting for /imu/data, /gyro/data, /joint_states" in ctrl, ctrl
    assert "every sensor received" in ctrl, ctrl
    assert "clock mismatch" not in ctrl and "still waiting" not in ctrl, ctrl
    # the simulator's /clock follows the wall clock: the controller says how to ride it
    assert "/clock follows the wall clock" in ctrl and "use_sim_time:=true" in ctrl, ctrl


# ---------------------------------------------------------------- mismatches named


def test_a_wall_time_controller_beside_a_lockstep_simulator_is_named_once(ros, procs):
    procs.start("simulator", SIMULATOR, "--ros-args", "-p", "clock_mode:=lockstep")
    procs.start("controller", CONTROLLER)
    line = "clock mismatch: use_sim_time is false (wall time) but /clock has 1 publisher(s)"
    wait_for_log(procs, "controller", line, 60.0)
    time.sleep(2.5)  # two more checks: the condition still holds, and is not named again
    log = procs.log("controller")
    assert log.count("clock mismatch") == 1, log
    assert "[WARN]" in next(ln for ln in log.splitlines() if "clock mismatch" in ln)


def test_sim_time_without_clock_and_a_missing_sensor_are_named(ros_env, tmp_path):
    # a domain with nothing else on it: no /clock, no sensors under /lonely
    procs = Procs(ros_env(next_domain_id()), tmp_path)
    try:
        procs.start(
            "controller",
            CONTROLLER,
            "--ros-args",
            "-r",
            "__ns:=/lonely",
            "-p",
            "use_sim_time:=true",
        )
        wait_for_log(
            procs, "controller", "clock mismatch: use_sim_time is true but ROS time has not", 60.0
        )
        wait_for_log(
            procs,
            "controller",
            "still waiting for /lonely/imu/data (0 publisher(s)), /lonely/gyro/data "
            "(0 publisher(s)), /lonely/joint_states (0 publisher(s))",
            30.0,
        )
        time.sleep(2.5)
        log = procs.log("controller")
        assert log.count("clock mismatch") == 1 and log.count("still waiting") == 1, log
    finally:
        procs.stop()


def test_mismatch_lines_pure():
    assert clock_mismatch(False, 0, 100.0) == ""
    # a wall-time controller beside a real-time simulator's /clock (near the wall clock):
    # no mismatch; beside a lockstep one (sim time from 0): named; before a sample: wait
    assert clock_mismatch(False, 1, 0.0, clock_offset_s=-0.3) == ""
    assert clock_mismatch(False, 1, 0.0, clock_offset_s=None) == ""
    assert "use_sim_time is false" in clock_mismatch(False, 1, 0.0, clock_offset_s=-1.7e9)
    assert clock_mismatch(True, 1, 0.5) == ""
    assert "use_sim_time is false" in clock_mismatch(False, 1, 0.0)
    assert "/r1/clock has 2" in clock_mismatch(False, 2, 0.0, clock="/r1/clock")
    assert "has not advanced for 4 s" in clock_mismatch(True, 0, 4.0, silence_s=3.0)
    assert clock_mismatch(True, 0, 2.9, silence_s=3.0) == ""
    assert missing_sensors([("/imu/data", True, 1), ("/gyro/data", True, 1)]) == ""
    line = missing_sensors([("/imu/data", True, 1), ("/r1/gyro/data", False, 0)])
    assert line.startswith("still waiting for /r1/gyro/data (0 publisher(s)):"), line


# ---------------------------------------------------------------- namespaces


def _params_file(path: Path, source: str, **changes: Any) -> Path:
    """A copy of a shipped parameter file ("/**" form) with some values changed."""
    data = yaml.safe_load((CONFIG_DIR / source).read_text())
    assert list(data) == ["/**"], f"{source}: not in the /** form"
    data["/**"]["ros__parameters"].update(changes)
    path.write_text(yaml.safe_dump(data))
    return path


def _topics_outside(node: Any, namespaces: tuple[str, ...]) -> set[str]:
    names = {name for name, _ in node.get_topic_names_and_types()}
    return {n for n in names if not n.startswith(tuple(f"{ns}/" for ns in namespaces))}


@pytest.mark.slow  # two robots' processes over DDS
def test_two_robots_under_r1_and_r2_on_one_domain(ros, procs, tmp_path):
    """Realtime (the default): every robot topic under its namespace, /clock remapped too."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import GetParameters

    from wheelarm_control.ros.qos import DIAGNOSTICS_QOS

    shipped = {name: str(CONFIG_DIR / name) for name in ("simulator.yaml", "controller.yaml")}
    sim2 = _params_file(tmp_path / "sim2.yaml", "simulator.yaml", initial_q3_deg=-110.0)
    ctl2 = _params_file(tmp_path / "ctl2.yaml", "controller.yaml", switch_q3_deg=9.0)
    statuses: set[str] = set()

    def start(tag: str) -> list[Robot]:
        r1, r2 = Robot(ros, "/r1", tag), Robot(ros, "/r2", tag)
        statuses.clear()
        r1.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: statuses.update(s.name for s in m.status), DIAGNOSTICS_QOS,
        )  # fmt: skip
        procs.start("sim1", SIMULATOR, "--ros-args", "-r", "__ns:=/r1",
                    "-r", "/clock:=/r1/clock",
                    "--params-file", shipped["simulator.yaml"])  # fmt: skip
        procs.start("ctl1", CONTROLLER, "--ros-args", "-r", "__ns:=/r1",
                    "--params-file", shipped["controller.yaml"])  # fmt: skip
        # the second robot's nodes renamed too: a "/**" file applies to any name
        procs.start("sim2", SIMULATOR, "--ros-args", "-r", "__ns:=/r2", "-r", "__node:=sim2",
                    "-r", "/clock:=/r2/clock", "--params-file", str(sim2))  # fmt: skip
        procs.start("ctl2", CONTROLLER, "--ros-args", "-r", "__ns:=/r2", "-r", "__node:=ctl2",
                    "--params-file", str(ctl2))  # fmt: skip
        return [r1, r2]

    r1, r2 = run_until_standing(ros, procs, start)
    # each simulator started from its own file's pose
    assert "from q1 = 90 deg, q3 = -120 deg" in procs.log("sim1"), procs.log("sim1")
    assert "from q1 = 90 deg, q3 = -110 deg" in procs.log("sim2"), procs.log("sim2")
    # the renamed controller has its file's values
    req = GetParameters.Request(names=["switch_q3_deg", "lambda1"])
    res = call(ros, r2.node, GetParameters, "/r2/ctl2/get_parameters", req)
    assert [v.double_value for v in res.values] == [9.0, 4.0]
    # no crosstalk: one publisher and one subscriber per robot topic, nothing else shared
    node = r1.node
    for ns in ("/r1", "/r2"):
        for topic in ("imu/data", "gyro/data", "joint_states", "motor_command"):
            name = f"{ns}/{topic}"
            assert (node.count_publishers(name), node.count_subscribers(name)) == (1, 1), name
    assert _topics_outside(node, ("/r1", "/r2")) <= GLOBAL_TOPICS  # no /clock, no bare names
    ros.wait_for(
        lambda: {"/r1/controller: transformation controller",
                 "/r2/ctl2: transformation controller"} <= statuses,
        5.0, lambda: f"both controllers' /diagnostics statuses (got {statuses})",
    )  # fmt: skip
    for name in procs.procs:
        assert "clock mismatch" not in procs.log(name) and "still waiting" not in procs.log(name)


#: Plant time of each lockstep robot [s]: upright (within the band to the end) from 6.29 s.
LOCKSTEP_S = 8.0


def test_two_lockstep_robots_on_one_domain_each_on_its_own_clock(ros, procs, tmp_path):
    """Lockstep needs /clock per robot: remapped to /rN/clock for all of its nodes."""
    outs = {}
    for ns in ("/r1", "/r2"):
        procs.start(f"ctl{ns[-1]}", CONTROLLER, "--ros-args", "-r", f"__ns:={ns}",
                    "-r", f"/clock:={ns}/clock", "-p", "use_sim_time:=true")  # fmt: skip
    for ns in ("/r1", "/r2"):
        name = f"sim{ns[-1]}"
        outs[name] = tmp_path / f"{name}.json"
        with open(outs[name], "wb") as out, open(tmp_path / f"{name}.log", "wb") as log:
            procs.procs[name] = subprocess.Popen(
                [str(SIMULATOR), "--ros-args", "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock",
                 "-p", "clock_mode:=lockstep", "-p", f"duration_s:={LOCKSTEP_S}"],
                env=procs.env, stdout=out, stderr=log, stdin=subprocess.DEVNULL,
            )  # fmt: skip
    sims = [procs.procs["sim1"], procs.procs["sim2"]]
    graph = ros.add(__import__("rclpy").create_node("graph", context=ros.context))
    seen: set[str] = set()

    def finished() -> bool:
        seen.update(_topics_outside(graph, ("/r1", "/r2")))
        return all(p.poll() is not None for p in sims)

    assert ros.spin_until(finished, timeout_s=150.0), procs.logs()
    for name, path in outs.items():
        assert procs.procs[name].returncode == 0, procs.logs()
        summary = json.loads(path.read_text().strip().splitlines()[-1])
        assert summary["upright"], (name, summary)
        assert summary["plant_time_s"] == pytest.approx(LOCKSTEP_S)
    assert "/clock" not in seen and seen <= GLOBAL_TOPICS, seen
