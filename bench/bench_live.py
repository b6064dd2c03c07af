"""Benchmark of ``live``: the lockstep closed loop with and without a Foxglove server and a
client subscribed to every topic, in the same run; the server's CPU share.

Each trial runs the simulator (lockstep, ``duration_s``), the controller (sim time) and
estimate_markers as processes on a ROS domain of their own, as the main job does
(without the recorder). The ``live`` trials add ``ros2 run wheelarm_tools live
--use-sim-time`` and one client (test/foxglove_client.py, the Foxglove protocol on
``websockets``) that subscribes to every advertised topic before the run starts and
reads every frame. Trials alternate (off, on, off, on, ...) so that the machine's load
falls on both alike. It prints, per variant, the median sim seconds per wall second
from the simulator's own summary (from its first command to the end), their ratio
(goal: with >= 90 % of without), the server's CPU share over the run (CPU seconds of
the live process per wall second: 1.0 = one core) and what the client received.

No assertions: figures only. Usage::

    .venv/bin/python bench/bench_live.py [--duration-s 10] [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

VENV = Path(sys.prefix)
LIB = VENV / "lib"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))  # the protocol client of the tests
sys.path.insert(0, str(ROOT / "bench"))

from bench_nodes import ros_env, stop  # noqa: E402

#: The topics the client waits for before the run starts (then it takes every channel).
TOPICS = (
    "/imu/data", "/gyro/data", "/joint_states", "/sim/true_state", "/clock",
    "/robot_markers", "/motor_command", "/controller/state",
)  # fmt: skip


def cpu_s(pid: int) -> float:
    """User + system CPU time [s] of a process so far (/proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Client(threading.Thread):
    """A Foxglove client in its own thread: subscribes to everything, counts frames."""

    def __init__(self, url: str, subscribe: bool = True) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.subscribe = subscribe
        self.ready = threading.Event()
        self.done = threading.Event()
        self.frames = 0
        self.bytes = 0
        self.error: BaseException | None = None
        self.channels = 0

    def run(self) -> None:
        try:
            asyncio.run(self._go())
        except BaseException as err:  # reported by the trial
            self.error = err
            self.ready.set()

    async def _go(self) -> None:
        from foxglove_client import FoxgloveClient

        client = await FoxgloveClient.connect(self.url)
        if not await client.pump(lambda c: set(TOPICS) <= c.topics(), 60.0):
            raise RuntimeError(f"not advertised: {set(TOPICS) - client.topics()}")
        if self.subscribe:
            await client.subscribe(sorted(client.topics()))
            self.channels = len(client.topics())
        self.ready.set()
        while not self.done.is_set():
            try:
                frame = await asyncio.wait_for(client.ws.recv(), 0.2)
            except TimeoutError:
                continue
            self.frames += 1
            self.bytes += len(frame)
        await client.close()


def trial(duration_s: float, domain_id: int, live: bool, subscribe: bool = True) -> dict:
    """One lockstep transformation; with ``live``, the server and a subscribed client."""
    from lifecycle_msgs.msg import Transition

    from wheelarm_tools.demo import change_state

    env = ros_env(domain_id)
    quiet = {"env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs: list[subprocess.Popen] = []
    status = Path(tempfile.mkdtemp()) / "live.json"
    out: dict = {"live": live}
    client = None
    try:
        sim = subprocess.Popen(
            [str(LIB / "wheelarm_sim" / "simulator"), "--ros-args", "-p", "clock_mode:=lockstep",
             "-p", f"duration_s:={duration_s}"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        procs.append(sim)
        controller = [str(LIB / "wheelarm_control" / "controller"), "--ros-args",
                      "-p", "use_sim_time:=true", "-p", "autostart:=false"]  # fmt: skip
        procs.append(subprocess.Popen(controller, **quiet))
        procs.append(subprocess.Popen([str(LIB / "wheelarm_sim" / "estimate_markers")], **quiet))
        if live:
            server = subprocess.Popen(
                [str(LIB / "wheelarm_tools" / "live"), "--use-sim-time", "--port", "0",
                 "--status-file", str(status)],
                **quiet,
            )  # fmt: skip
            procs.append(server)
        change_state(domain_id, Transition.TRANSITION_CONFIGURE)
        if live:
            deadline = time.monotonic() + 30
            while not status.exists() and time.monotonic() < deadline:
                time.sleep(0.1)
            client = Client(json.loads(status.read_text())["address"], subscribe)
            client.start()
            client.ready.wait(90)
            if client.error is not None:
                raise RuntimeError(f"client: {client.error!r}")
            cpu0, t0 = cpu_s(server.pid), time.monotonic()
        time.sleep(1.0)  # discovery settled in both variants
        change_state(domain_id, Transition.TRANSITION_ACTIVATE)
        sim_out, _ = sim.communicate(timeout=300)
        if live:
            out["server_cpu_share"] = (cpu_s(server.pid) - cpu0) / (time.monotonic() - t0)
        lines = [ln for ln in sim_out.splitlines() if ln.startswith("{")]
        if sim.returncode != 0 or not lines:
            raise RuntimeError(f"simulator failed ({sim.returncode})")
        summary = json.loads(lines[-1])
        out["sim_s_per_wall_s"] = summary["sim_s_per_wall_s"]
        out["upright"] = summary["upright"]
    finally:
        if client is not None:
            client.done.set()
            client.join(10)
            out.update(client_frames=client.frames, client_bytes=client.bytes,
                       client_channels=client.channels)  # fmt: skip
        for p in reversed(procs):
            stop(p)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration-s", type=float, default=10.0, help="lockstep plant time")
    parser.add_argument("--repeat", type=int, default=3, help="trials per variant")
    parser.add_argument("--domain-id", type=int, default=150 + os.getpid() % 50)
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument(
        "--idle-client",
        action="store_true",
        help="a diagnostic: the client connects but subscribes to nothing",
    )
    args = parser.parse_args(argv)
    trials = []
    for i in range(args.repeat):
        for live in (False, True):
            t = trial(args.duration_s, args.domain_id, live, not args.idle_client)
            trials.append(t)
            if not args.json:
                extra = (
                    f", server CPU {100 * t['server_cpu_share']:.1f} % of a core, client "
                    f"{t['client_frames']} frames ({t['client_bytes'] / 1e6:.1f} MB) on "
                    f"{t['client_channels']} channels"
                    if live
                    else ""
                )
                print(
                    f"trial {i + 1} {'with' if live else 'without'} live: "
                    f"{t['sim_s_per_wall_s']:.2f}x real time{extra}",
                    flush=True,
                )
    off = statistics.median(t["sim_s_per_wall_s"] for t in trials if not t["live"])
    on = statistics.median(t["sim_s_per_wall_s"] for t in trials if t["live"])
    cpu = statistics.median(t["server_cpu_share"] for t in trials if t["live"])
    result = {
        "duration_s": args.duration_s,
        "repeat": args.repeat,
        "without_live_sim_s_per_wall_s": off,
        "with_live_sim_s_per_wall_s": on,
        "ratio": on / off,
        "server_cpu_share": cpu,
        "trials": trials,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"lockstep closed loop: {off:.2f}x real time without live, {on:.2f}x with live and "
            f"one client on every topic ({100 * on / off:.0f} %, goal >= 90 %); the server "
            f"used {100 * cpu:.1f} % of a core (median of {args.repeat})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
