"""The live server in whole runs: the main job with ``--live``, and a stalled client beside a
lockstep run. Each test starts its own processes (test_live.py shares one stack between
its tests, and ends it with that module).
"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from bag_helpers import env as child_env
from foxglove_client import FoxgloveClient, connected, run, server_address
from ros_helpers import logs_tail

from wheelarm_tools.demo import stop

LIB = Path(sys.prefix) / "lib"
LIVE = LIB / "wheelarm_tools" / "live"


def test_main_job_live_serves_the_whole_run_and_stays_up_until_ctrl_c(tmp_path):
    """run_demo.sh --live: the address first; a client that subscribes starts the run and
    receives robot_markers and controller/state that decode; after the verdict the
    server stays up until Ctrl-C, and the exit code is the verdict's."""
    import threading

    from conftest import next_domain_id

    cmd = [
        str(LIB / "wheelarm_tools" / "demo"), "--duration-s", "8", "--runs-dir", str(tmp_path),
        "--domain-id", str(next_domain_id()), "--json", "--live", "--live-port", "0",
        "--live-wait-s", "120", "--keep-failed",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err_lines: list[str] = []
    out_lines: list[str] = []
    readers = [
        threading.Thread(target=lambda: err_lines.extend(proc.stderr), daemon=True),
        threading.Thread(target=lambda: out_lines.extend(proc.stdout), daemon=True),
    ]
    for r in readers:
        r.start()

    def wait_line(lines: list[str], text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(lines):
                if text in line:
                    return line
            assert proc.poll() is None, "".join(err_lines)[-3000:]
            time.sleep(0.1)
        raise AssertionError(f"no {text!r} within {timeout_s} s: {''.join(err_lines)[-3000:]}")

    topics = ("/robot_markers", "/controller/state", "/sim/true_state", "/motor_command")
    try:
        line = wait_line(err_lines, "live: Foxglove WebSocket server on ws://127.0.0.1:", 120)
        url = line.split(" on ")[1].split()[0]

        async def go():
            client = await connected(url, topics)  # configured: its topics are up
            await client.subscribe(list(topics))
            await client.pump(lambda c: c.count("/controller/state") >= 500, 120.0)  # to 5 s
            await client.close()
            return client

        client = run(go())
        summary = json.loads(wait_line(out_lines, '"verdict"', 120))
        wait_line(err_lines, "stays up", 60)
        assert proc.poll() is None  # up after the run, until Ctrl-C
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0, "".join(err_lines)[-3000:]
    finally:
        stop(proc)
    assert summary["verdict"]["outcome"] == "upright"
    states = [m for _, m in client.decoded("/controller/state")]
    assert {m.mode for m in states} >= {1, 2}  # the client saw SMC and the LQR
    markers = [m for _, m in client.decoded("/robot_markers")]
    assert {m.markers[0].ns for m in markers} == {"true", "estimate"}
    assert summary["recorded_topics"]["/robot_markers"] > 0
    print(f"lockstep speed with a live client: {summary['sim_s_per_wall_s']:.2f}x real time")


def test_a_stalled_client_never_holds_the_loop_back(tmp_path):
    """A client subscribed to every topic that never reads: its queue fills and is
    dropped from, the lockstep run still goes to its end upright, and the server still
    answers a new client afterwards."""
    from rclpy.serialization import serialize_message
    from std_srvs.srv import Trigger

    env = child_env()  # a domain of its own
    logs = [tmp_path / f"{name}.log" for name in ("live", "controller", "simulator")]

    def start(cmd: list[str], log: Path, **kw) -> subprocess.Popen:
        with log.open("w") as f:  # the child keeps its own fd
            return subprocess.Popen(cmd, env=env, stdout=kw.pop("stdout", f), stderr=f, **kw)

    live = [str(LIVE), "--use-sim-time", "--port", "0", "--status-file", str(tmp_path / "s"),
            "--backlog", "16"]  # fmt: skip
    controller = [str(LIB / "wheelarm_control" / "controller"), "--ros-args",
                  "-p", "use_sim_time:=true", "-p", "autostart:=false"]  # fmt: skip
    simulator = [str(LIB / "wheelarm_sim" / "simulator"), "--ros-args",
                 "-p", "clock_mode:=lockstep", "-p", "duration_s:=8.0"]  # fmt: skip
    procs = [start(live, logs[0]), start(controller, logs[1])]
    sim = start(simulator, logs[2], stdout=subprocess.PIPE, text=True)
    procs.append(sim)

    empty = serialize_message(Trigger.Request())
    try:
        url = server_address(tmp_path / "s", procs)

        async def go():
            stalled = await connected(url, ("/imu/data", "/sim/true_state", "/robot_markers"))
            assert await stalled.pump(lambda c: "/controller/start" in c.services, 15.0)
            await stalled.subscribe(sorted(stalled.topics()))
            await stalled.call_service("/controller/start", 1, empty)
            # from here on it reads nothing while the run goes
            try:
                out, _ = await asyncio.to_thread(sim.communicate, timeout=240)
            except subprocess.TimeoutExpired:
                why = logs_tail(logs)
                raise AssertionError(f"the 8 s run did not end in 240 s{why}") from None
            fresh = await FoxgloveClient.connect(url)  # the server still answers
            await fresh.close()
            stalled.ws.transport.abort()
            return out, fresh

        out, fresh = run(go())
    finally:
        for p in reversed(procs):
            stop(p)
    summary = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
    assert summary["upright"] is True, (summary["verdict"], logs_tail(logs))
    assert fresh.server_info["name"] == "wheelarm live"
