"""The main job end to end: ``demo [--duration-s 10] [--runs-dir runs] [--physics P]
[--video] [--json]``.

Starts the recorder, the simulator (lockstep ``/clock``, ``duration_s``), the
controller (``use_sim_time``) and ``estimate_markers`` (the controller's estimate drawn
on ``robot_markers`` beside the simulator's truth) as separate processes, through their
installed console scripts, on a fresh ``ROS_DOMAIN_ID`` with loopback discovery, and writes
``runs/<timestamp>/`` with the bag, its parameters, the figure and the summary.

Order, so that the bag holds the whole transformation: a lockstep run goes several
times faster than real time, and discovery between two processes takes up to about
a second (3 s with Fast DDS's own start-up announcements: :mod:`.dds`), so the recorder
must have matched every publisher before the run starts.
The controller is started unconfigured (``autostart:=false``); the simulator then
idles (one period per wall period, sensors and ``/clock`` published, plant held), and
from configure on waits for the controller's commands (or ``command_timeout_s``).
The demo reads the recorder's status file until it has matched the simulator's
publishers, configures the controller (which creates its publishers), waits for
those to be matched too, and activates it: the first command releases the plant.
When the simulator exits (``duration_s`` reached), the recorder gets SIGINT, drains
what DDS still holds and closes the bag; then the controller is stopped. The simulator
waits for each command (``command_timeout_action:=wait``), so that a loaded machine
(a command later than ``command_timeout_s``) cannot change the run; a controller that
stops commanding fails it after ``--timeout-s`` plus ten times ``--duration-s`` (wall).

What a run directory holds: ``bag/`` (with the parameter files in ``bag/params/``),
``params/`` (the three parameter files of the run, and ``fastdds_profile.xml``, the
quick discovery of :mod:`.dds` the children used, where the RMW is Fast DDS and no profile
file of the user's is set), ``transformation.png``,
``summary.json``, ``summary.md`` (the report, :func:`report_cli.make_report`),
``run.json`` (the summary with paths, message counts and speed), ``simulator.json``
(the simulator's own summary line), ``recorder_status.json`` and ``logs/`` (each
process's stdout and stderr).

``--physics mujoco`` (or ``mujoco_ideal``: the simulator's ``physics``, put in the
run's simulator.yaml so that params/ and the bag record it) runs the plant in MuJoCo,
and the run directory also holds ``video.mp4`` (``video.gif`` where no ffmpeg is
installed) and ``frames.png``, the key frames (:mod:`.video`); ``--video`` draws them
for the numpy plant too. A machine without offscreen OpenGL (EGL) gets one
line on stderr that says so; the run goes on without the pictures.

The last line it prints is the run's verdict (:func:`wheelarm_control.metrics.verdict`):
``verdict: upright at T s``, or ``verdict: fell / fault / over-current / not upright at
T s: <reason>``; the exit code is the verdict's (:data:`~wheelarm_control.metrics.EXIT_CODES`:
0 only when the robot ended upright).

``--params-file F`` and ``--sim-params-file F`` may be partial: F's parameters go on top
of the shipped file (:func:`merged_params`), as the nodes take a partial file on top of
their defaults; the run's params/ holds the merged, complete file.

``--live`` serves the run to Foxglove (:mod:`wheelarm_tools.live`, started first, on
sim time): it prints the address, starts the run when a client has subscribed to a
topic (or after ``--live-wait-s``), and after the report leaves the server and the
controller up (parameters, ~/start, ~/stop, ~/reset) until Ctrl-C; the exit code is
still the verdict's.

The ROS domain is ``--domain-id``, else ``ROS_DOMAIN_ID`` when it is set, else one of
its own (100 + pid % 100).

Errors are one line on stderr (``demo: error: ...``), exit 1, usage errors exit 2
(``wheelarm_bag.tool``). The arguments, the parameter files and the runs directory
(not a file, writable, enough disk and memory for the run's length) are checked before
any process starts. A run that fails later (a process that dies, a timeout, Ctrl-C)
stops every process and removes its run directory, and the runs directory if the demo
made it; the line names the process and its log's last line. ``--keep-failed`` keeps
the run directory for a look at the logs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from wheelarm_bag.errors import BagError
from wheelarm_bag.layout import foxglove_layout_path
from wheelarm_bag.tool import Interrupts, OneLineParser, parse_args, run
from wheelarm_control import share
from wheelarm_control.errors import ParamError, WheelarmError
from wheelarm_control.files import write_text_atomic
from wheelarm_control.metrics import EXIT_CODES, EXIT_CODES_HELP
from wheelarm_control.params import (
    NODE_ONLY_KEYS,
    ControllerParams,
    load_controller_params,
    load_robot_params,
    merge_parameters,
    merged_ros_parameters,
    read_param_file,
)
from wheelarm_sim.robot_markers import ESTIMATE_MATCHED_LINE
from wheelarm_sim.sim_params import PHYSICS

from . import preflight
from .dds import quick_discovery_env, this_process_too
from .report_cli import make_report

PROG = "demo"
#: The demo's stop signals (installed by main; a child is never started half).
INTERRUPTS = Interrupts()

SIM_TOPICS = (
    "/imu/data", "/gyro/data", "/joint_states", "/sim/true_state", "/clock", "/robot_markers",
)  # fmt: skip
#: robot_markers' publishers: the simulator (true state) and estimate_markers (estimate).
MARKER_PUBLISHERS = 2
CONTROLLER_TOPICS = ("/motor_command", "/controller/state", "/diagnostics")
PARAM_FILES = {
    "controller.yaml": "wheelarm_control",
    "robot.yaml": "wheelarm_control",
    "simulator.yaml": "wheelarm_sim",
}

#: Valid ROS domain ids (rcl's limit; Fast DDS maps each to its own ports).
DOMAIN_ID_MAX = 232

#: Disk per second of sim time: the bag (measured: 440 kB/s, 900 messages per sim
#: second, 260 kB/s of it robot_markers), rounded up; plus the figure, the logs and the
#: summaries.
BAG_BYTES_PER_SIM_S = 640e3
RUN_FIXED_BYTES = 4e6

#: Memory per second of sim time for the report, which reads the whole bag (measured
#: 1.34 MB/s), rounded up.
REPORT_BYTES_PER_SIM_S = 2e6


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, where ``ros2 run`` finds it."""
    try:
        from ament_index_python.packages import get_package_prefix

        prefix = Path(get_package_prefix(package))
    except (ImportError, LookupError, OSError):
        prefix = Path(sys.prefix)
    path = prefix / "lib" / package / name
    if not path.is_file():
        raise BagError(f"{package} {name}: no executable {path} (run scripts/setup.sh)")
    return path


def config_file(name: str, config_dir: Path | None) -> Path:
    """A parameter file: from ``config_dir`` if given, else the installed package's config/."""
    if config_dir is not None:
        path = config_dir / name
        if not path.is_file():
            raise BagError(f"{path}: no such parameter file")
        return path
    return share.config_file(name, PARAM_FILES[name])


def child_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def read_status(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def matched(status: dict[str, Any], topics: tuple[str, ...], at_least: int = 1) -> bool:
    """True when the recorder has ``at_least`` matched publishers on each of ``topics``."""
    t = status.get("topics", {})
    return all(t.get(name, {}).get("publishers", 0) >= at_least for name in topics)


def last_line(path: Path, limit: int = 300) -> str:
    """The last non-empty line of a log file ('' if none), at most ``limit`` characters."""
    try:
        with path.open("rb") as fh:
            fh.seek(max(0, fh.seek(0, os.SEEK_END) - 8192))
            lines = fh.read().decode("utf-8", errors="replace").splitlines()
    except OSError:
        return ""
    for line in reversed(lines):
        if line.strip():
            return " ".join(line.split())[:limit]
    return ""


def log_text(path: Path) -> str:
    """A log file's text so far ('' if it cannot be read)."""
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ""


def exited(name: str, proc: subprocess.Popen, logs: Path | None, what: str) -> BagError:
    """The error for a child that ended: its name, exit code and its log's last line."""
    tail = last_line(logs / f"{name}.log") if logs is not None else ""
    return BagError(f"{name} exited ({proc.returncode}) {what}" + (f": {tail}" if tail else ""))


def wait_for(
    what: str,
    predicate: Callable[[], bool],
    timeout_s: float,
    procs: dict,
    logs: Path | None = None,
) -> None:
    """Poll ``predicate`` (wall clock) until true; a dead child or the timeout is a BagError."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        for name, proc in procs.items():
            if proc.poll() is not None:
                raise exited(name, proc, logs, f"while waiting for {what}")
        if time.monotonic() > deadline:
            raise BagError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.05)


class Lifecycle:
    """A client of /controller/change_state: one ROS context and node for every transition
    of a run (discovery once, not per call). Close it with :meth:`close`."""

    def __init__(self, domain_id: int, timeout_s: float = 20.0) -> None:
        import rclpy
        from lifecycle_msgs.srv import ChangeState
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.timeout_s = timeout_s
        self.context = rclpy.Context()
        # the demo handles SIGINT/SIGTERM itself (stop the children, remove the run)
        no_handlers = SignalHandlerOptions.NO
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=no_handlers)
        try:
            self.node = rclpy.create_node("wheelarm_demo", context=self.context)
            self.client = self.node.create_client(ChangeState, "/controller/change_state")
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise

    def change(self, transition: int) -> None:
        """Ask for a lifecycle transition; BagError unless it succeeds."""
        from lifecycle_msgs.srv import ChangeState

        if not self.client.wait_for_service(timeout_sec=self.timeout_s):
            raise BagError("/controller/change_state: service not available")
        req = ChangeState.Request()
        req.transition.id = transition
        future = self.client.call_async(req)
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout_s)
        if not future.done() or not future.result().success:
            raise BagError(f"controller: lifecycle transition {transition} failed")

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGINT, wait, then SIGKILL if it does not end; return the exit code."""
    stop_all([proc], timeout_s)
    return proc.returncode


def stop_all(procs: Iterable[subprocess.Popen], timeout_s: float = 10.0) -> None:
    """:func:`stop` of each, at once: SIGINT to all, then wait for all, then SIGKILL any left."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def new_run_dir(runs_dir: Path) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    for i in range(100):
        path = runs_dir / (stamp if i == 0 else f"{stamp}-{i}")
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            continue
    raise BagError(f"{runs_dir}: cannot create a new run directory")


def check_arguments(duration_s: float, domain_id: int, timeout_s: float) -> None:
    """Refuse out-of-range arguments (ParamError naming the option and the rule)."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ParamError(f"--duration-s {duration_s:g}: must be > 0 s")
    if not (0 <= domain_id <= DOMAIN_ID_MAX):
        raise ParamError(f"--domain-id {domain_id}: must be in [0, {DOMAIN_ID_MAX}]")
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ParamError(f"--timeout-s {timeout_s:g}: must be > 0 s")


def merged_params(base: Path, partial: Path) -> dict[str, Any]:
    """The shipped file ``base`` with the (possibly partial) file ``partial`` on top.

    Returns
    -------
    dict
        ``{"/**": {"ros__parameters": {...}}}``: the complete file the node is given.
    """
    base_params = merged_ros_parameters(read_param_file(base))
    params = merge_parameters(base_params, merged_ros_parameters(read_param_file(partial)))
    return {"/**": {"ros__parameters": params}}


def check_param_files(
    sources: dict[str, Path], merged: dict[str, dict[str, Any]] | None = None
) -> None:
    """Refuse parameter files that cannot be read or are refused by their loaders.

    robot.yaml and controller.yaml go through the stack's loaders; simulator.yaml must
    be a YAML mapping here (the simulator validates its values, and a refusal ends the
    run with its log's line). ``merged`` (by name): a partial file on top of the shipped
    one (:func:`merged_params`), checked as the node will get it.
    """
    for name, data in (merged or {}).items():
        if name == "controller.yaml":
            params = data["/**"]["ros__parameters"]
            ControllerParams.from_mapping(
                {k: v for k, v in params.items() if k not in NODE_ONLY_KEYS}
            )
    loaders = {"robot.yaml": load_robot_params, "controller.yaml": load_controller_params}
    for name, path in sources.items():
        if name in (merged or {}):
            continue
        loaders.get(name, read_param_file)(path)


def run_demo(
    duration_s: float,
    runs_dir: Path,
    domain_id: int,
    config_dir: Path | None = None,
    timeout_s: float = 60.0,
    keep_failed: bool = False,
    files: dict[str, Path] | None = None,
    physics: str | None = None,
    video: bool = False,
    live: LiveRun | None = None,
) -> dict[str, Any]:
    """Run one transformation; return the summary with the paths (see module doc).

    ``physics``: the simulator's plant (None: its parameter file's); ``video``: draw
    the run (:func:`.video.draw_run`) beside its plots.

    ``files`` goes on top of single parameter files by name (``{"controller.yaml":
    path}``: ``--params-file``; ``"simulator.yaml"``: ``--sim-params-file``): a partial
    file is enough (:func:`merged_params`). Everything is checked before a process
    starts; a run that fails leaves nothing behind (``keep_failed``: its run directory
    stays, and the error names it). ``live``: a Foxglove server runs beside the run
    (:class:`LiveRun`); after a run that went through it is left up with the controller.
    """
    check_arguments(duration_s, domain_id, timeout_s)
    sources = {name: config_file(name, config_dir) for name in PARAM_FILES}
    merged: dict[str, dict[str, Any]] = {}
    for name, path in (files or {}).items():
        if not Path(path).is_file():
            raise BagError(f"{path}: no such parameter file")
        merged[name] = merged_params(sources[name], Path(path))
    if physics is not None:  # in the run's simulator.yaml, as a partial file would be
        sim = merged.get("simulator.yaml") or {
            "/**": {
                "ros__parameters": merged_ros_parameters(read_param_file(sources["simulator.yaml"]))
            }
        }
        sim["/**"]["ros__parameters"]["physics"] = physics
        merged["simulator.yaml"] = sim
    check_param_files(sources, merged)
    outputs = preflight.plan_outputs(runs_dir, option="--runs-dir")
    preflight.check_disk(
        f"--duration-s {duration_s:g}", runs_dir, RUN_FIXED_BYTES + BAG_BYTES_PER_SIM_S * duration_s
    )
    preflight.check_memory(
        f"the report of --duration-s {duration_s:g}", REPORT_BYTES_PER_SIM_S * duration_s
    )
    with outputs.writing():
        run_dir = new_run_dir(runs_dir)
        try:
            return _run(run_dir, sources, duration_s, domain_id, timeout_s, merged, video, live)
        except BaseException as err:
            if not keep_failed:
                shutil.rmtree(run_dir, ignore_errors=True)
            elif isinstance(err, WheelarmError | OSError):
                raise WheelarmError(f"{err} (run directory kept: {run_dir})") from None
            raise


def _run(
    run: Path,
    sources: dict[str, Path],
    duration_s: float,
    domain_id: int,
    timeout_s: float,
    merged: dict[str, dict[str, Any]] | None = None,
    video: bool = False,
    live: LiveRun | None = None,
) -> dict[str, Any]:
    from lifecycle_msgs.msg import Transition

    params = run / "params"
    params.mkdir()
    files: dict[str, Path] = {}
    for name, src in sources.items():
        if name in (merged or {}):
            header = f"# {name} of this run: {src} with the parameters of the given file on top\n"
            text = header + yaml.safe_dump(merged[name], sort_keys=False)
            files[name] = write_text_atomic(params / name, text)
        else:
            files[name] = Path(shutil.copyfile(src, params / name))
    logs = run / "logs"
    logs.mkdir()
    env = child_env(domain_id)
    quick_discovery_env(env, params)  # the four children start together
    bag = run / "bag"
    status = run / "recorder_status.json"
    procs: dict[str, subprocess.Popen] = {}
    handles: list[Any] = []

    def start(name: str, cmd: list[str], stdout: Any = None) -> None:
        log = (logs / f"{name}.log").open("wb")
        handles.append(log)
        with INTERRUPTS.held():  # every child that exists is in procs, so it is stopped
            procs[name] = subprocess.Popen(
                cmd, env=env, stdout=stdout or log, stderr=log, stdin=subprocess.DEVNULL
            )

    went_through = False
    lifecycle: Lifecycle | None = None
    try:
        # up before the children, announcing itself as they do: each is found at once
        with this_process_too(env):
            lifecycle = Lifecycle(domain_id)
        if live is not None:
            live_status = run / "live_status.json"
            start(
                "live",
                [str(executable("wheelarm_tools", "live")), "--use-sim-time",
                 "--host", live.host, "--port", str(live.port),
                 "--status-file", str(live_status)],
            )  # fmt: skip
            wait_for(
                "the live server",
                lambda: bool(read_status(live_status).get("address")),
                timeout_s,
                procs,
                logs,
            )
            live.address = read_status(live_status)["address"]
            live.say(
                f"live: Foxglove WebSocket server on {live.address} (Foxglove: Open connection, "
                f"Foxglove WebSocket); the run starts when a client subscribes to a topic, or "
                f"in {live.wait_s:g} s"
            )
        rec_cmd = [str(executable("wheelarm_bag", "recorder")), "-o", str(bag), "--use-sim-time"]
        rec_cmd += ["--status-file", str(status)]
        for path in files.values():
            rec_cmd += ["--params-file", str(path)]
        start("recorder", rec_cmd)
        sim_out = (run / "simulator.json").open("wb")
        handles.append(sim_out)
        start(
            "simulator",
            [str(executable("wheelarm_sim", "simulator")), "--ros-args",
             "--params-file", str(files["simulator.yaml"]), "-p", "clock_mode:=lockstep",
             "-p", "command_timeout_action:=wait", "-p", f"duration_s:={duration_s}"],
            stdout=sim_out,
        )  # fmt: skip
        start(
            "controller",
            [str(executable("wheelarm_control", "controller")), "--ros-args",
             "--params-file", str(files["controller.yaml"]),
             "-p", "use_sim_time:=true", "-p", "autostart:=false"],
        )  # fmt: skip
        start(  # the controller's estimate drawn; its robot file is the controller's
            "estimate_markers",
            [str(executable("wheelarm_sim", "estimate_markers")), "--ros-args",
             "--params-file", str(files["controller.yaml"])],
        )  # fmt: skip
        wait_for(
            "the recorder to match the simulator and estimate_markers",
            lambda: (
                matched(read_status(status), SIM_TOPICS)
                and matched(read_status(status), ("/robot_markers",), MARKER_PUBLISHERS)
            ),
            timeout_s,
            procs,
            logs,
        )
        lifecycle.change(Transition.TRANSITION_CONFIGURE)
        wait_for(
            "the recorder and estimate_markers to match the controller",
            lambda: (
                matched(read_status(status), CONTROLLER_TOPICS)
                and ESTIMATE_MATCHED_LINE in log_text(logs / "estimate_markers.log")
            ),
            timeout_s,
            procs,
            logs,
        )
        if live is not None:
            _wait_for_client(run / "live_status.json", live.wait_s, procs, logs)
        t0 = time.monotonic()
        lifecycle.change(Transition.TRANSITION_ACTIVATE)
        lifecycle.close()
        lifecycle = None
        sim = procs["simulator"]
        try:
            sim.wait(timeout=timeout_s + 10 * duration_s)
        except subprocess.TimeoutExpired:
            raise BagError(f"simulator did not finish {duration_s} s of sim time") from None
        wall_s = time.monotonic() - t0
        if sim.returncode != 0:
            raise exited("simulator", sim, logs, "before the end of the run")
        rec = procs["recorder"]
        if stop(rec, 30.0) != 0:  # SIGINT: drains, then closes the bag
            raise exited("recorder", rec, logs, "when stopped")
        went_through = True
    finally:
        with INTERRUPTS.held():  # a second Ctrl-C does not cut the stopping short
            if lifecycle is not None:
                lifecycle.close()
            ending = []
            for name, proc in procs.items():
                if live is not None and went_through and name in LIVE_KEEPS:
                    live.kept[name] = proc  # the caller stops them (Ctrl-C)
                else:
                    ending.append(proc)
            stop_all(ending)
            for fh in handles:
                fh.close()
    summary, paths = make_report(bag, run, video=video)
    rec = read_status(status)
    summary["run_dir"] = str(run)
    summary["physics"] = merged_ros_parameters(read_param_file(files["simulator.yaml"])).get(
        "physics", "model"
    )
    summary["files"] = {k: str(v) for k, v in paths.items()} | {"bag": str(bag)}
    mcap = sorted(bag.glob("*.mcap"))
    if mcap:  # the one file Foxglove and PlotJuggler open, and a layout for it
        summary["files"]["bag_file"] = str(mcap[0])
    summary["files"]["foxglove_layout"] = str(foxglove_layout_path())
    summary["recorded_messages"] = rec.get("messages")
    summary["recorded_topics"] = {k: v["messages"] for k, v in rec.get("topics", {}).items()}
    summary["wall_time_s"] = wall_s
    summary["sim_s_per_wall_s"] = duration_s / wall_s if wall_s > 0 else None
    try:
        summary["simulator"] = json.loads(
            (run / "simulator.json").read_text().strip().splitlines()[-1]
        )
    except (OSError, ValueError, IndexError):
        summary["simulator"] = None
    write_text_atomic(run / "run.json", json.dumps(summary, indent=2) + "\n")
    return summary


#: What ``--live`` leaves up after the run, until Ctrl-C: the server, and the controller
#: (its parameters and ~/start, ~/stop, ~/reset stay reachable).
LIVE_KEEPS = ("live", "controller")


@dataclass
class LiveRun:
    """``--live``: the Foxglove server of a run (``wheelarm_tools.live``).

    Attributes
    ----------
    host, port : listen address (127.0.0.1 unless ``--live-host``)
    wait_s : the run starts when a client subscribes to a topic, or after this [s]
    say : where the address line goes (stdout; stderr with ``--json``)
    address : ``ws://...``, once serving
    kept : the processes left up after the run (:data:`LIVE_KEEPS`)
    """

    host: str = "127.0.0.1"
    port: int = 8765
    wait_s: float = 60.0
    say: Callable[[str], None] = print
    address: str = ""
    kept: dict[str, subprocess.Popen] = field(default_factory=dict)

    def hold(self) -> None:
        """Keep the server up until Ctrl-C (SIGINT/SIGTERM) or it ends; then stop the rest."""
        if not self.kept:
            return
        self.say(
            f"live: the run is over; {self.address} stays up with the controller's parameters "
            "and services until Ctrl-C"
        )
        try:
            while self.kept["live"].poll() is None:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            with INTERRUPTS.held():
                stop_all(self.kept.values())


def _wait_for_client(status: Path, wait_s: float, procs: dict, logs: Path) -> None:
    """Until the live server has a client subscribed to a topic, or ``wait_s`` passed."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if read_status(status).get("client_subscriptions", 0) > 0:
            return
        for name, proc in procs.items():
            if proc.poll() is not None:
                raise exited(name, proc, logs, "while waiting for a Foxglove client")
        time.sleep(0.1)


def _seconds(value: float | None) -> str:
    """A time for the terminal line: '3.30 s', or 'n/a' when it never happened."""
    return "n/a" if value is None else f"{value:.2f} s"


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(
        prog=PROG,
        description="Run controller, simulator and recorder for one transformation; report it.",
        epilog="The last line is the verdict: 'verdict: upright at T s' or 'verdict: fell / "
        "fault / over-current / not upright at T s: <reason>' (--json: under 'verdict'). "
        + EXIT_CODES_HELP
        + ".",
    )
    p.add_argument("--duration-s", type=float, default=10.0, help="sim time of the run [s]")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"))
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS domain of the run (default: $ROS_DOMAIN_ID if set, else 100 + pid %% 100)",
    )
    p.add_argument("--config-dir", type=Path, default=None, help="controller/robot/simulator.yaml")
    p.add_argument(
        "--params-file",
        type=Path,
        default=None,
        help="controller parameters on top of the shipped controller.yaml; a partial file "
        "is enough (e.g. config/controller_robust.yaml)",
    )
    p.add_argument(
        "--sim-params-file",
        type=Path,
        default=None,
        help="simulator parameters on top of the shipped simulator.yaml; a partial file is "
        "enough (e.g. config/simulator_mismatch.yaml)",
    )
    p.add_argument(
        "--physics",
        choices=PHYSICS,
        default=None,
        help="the simulator's plant (default: its parameter file's, model); mujoco starts on "
        "four wheels with the arm lift (docs/MUJOCO.md); mujoco and mujoco_ideal also write "
        "video.mp4 (or .gif) and frames.png",
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="draw the run (video and key frames) for any --physics (needs EGL)",
    )
    p.add_argument("--timeout-s", type=float, default=60.0, help="wall time per start-up step")
    p.add_argument(
        "--keep-failed", action="store_true", help="keep the run directory of a failed run"
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--live",
        action="store_true",
        help="serve the run to Foxglove (ros2 run wheelarm_tools live): the address is printed, "
        "the run starts when a client subscribes (or after --live-wait-s), and the server "
        "and the controller stay up after it until Ctrl-C",
    )
    p.add_argument("--live-host", default="127.0.0.1", help="--live: address to listen on")
    p.add_argument("--live-port", type=int, default=8765, help="--live: TCP port (0: any)")
    p.add_argument(
        "--live-wait-s", type=float, default=60.0, help="--live: wait this long for a client [s]"
    )
    args = parse_args(p, argv)
    if isinstance(args, int):  # a usage error or --help
        return args
    with contextlib.suppress(ValueError):  # ValueError: not the main thread (a test)
        INTERRUPTS.install()  # SIGTERM as Ctrl-C: stop the children, clean up
    return run(PROG, lambda: _main(args))


def domain_id_of(option: int | None, env: dict[str, str] | os._Environ[str]) -> int:
    """The run's ROS domain: ``--domain-id``, else ``ROS_DOMAIN_ID`` if set, else 100 + pid % 100.

    Raises ParamError if ``ROS_DOMAIN_ID`` is set but not an integer in [0, DOMAIN_ID_MAX].
    """
    if option is not None:
        return option
    value = env.get("ROS_DOMAIN_ID", "").strip()
    if value:
        try:
            domain = int(value)
        except ValueError:
            raise ParamError(f"ROS_DOMAIN_ID={value!r}: not an integer domain id") from None
        if not 0 <= domain <= DOMAIN_ID_MAX:
            raise ParamError(f"ROS_DOMAIN_ID={domain}: must be in [0, {DOMAIN_ID_MAX}]")
        return domain
    return 100 + os.getpid() % 100


def _main(args: argparse.Namespace) -> int:
    domain = domain_id_of(args.domain_id, os.environ)
    files = {
        name: path
        for name, path in (
            ("controller.yaml", args.params_file),
            ("simulator.yaml", args.sim_params_file),
        )
        if path is not None
    }
    live = None
    if args.live:
        if not (math.isfinite(args.live_wait_s) and args.live_wait_s >= 0):
            raise ParamError(f"--live-wait-s {args.live_wait_s:g}: must be >= 0 s")
        live = LiveRun(
            args.live_host,
            args.live_port,
            args.live_wait_s,
            say=(lambda line: print(line, file=sys.stderr, flush=True))
            if args.json
            else (lambda line: print(line, flush=True)),
        )
    try:
        summary = run_demo(
            args.duration_s,
            args.runs_dir,
            domain,
            args.config_dir,
            args.timeout_s,
            args.keep_failed,
            files,
            args.physics,
            args.video or args.physics in ("mujoco", "mujoco_ideal"),
            live,
        )
    except BaseException:
        if live is not None:
            stop_all(live.kept.values())
        raise
    if "unavailable" in summary.get("video", {}):  # the machine cannot draw: say so, go on
        print(f"{PROG}: {summary['video']['unavailable']}", file=sys.stderr)
    code = _print_summary(summary, args.json)
    if live is not None:
        live.hold()
    return code


def _print_summary(summary: dict[str, Any], as_json: bool) -> int:
    """Print the run (one JSON object, or the terminal lines); return the verdict's code."""
    verdict = summary["verdict"]
    code = EXIT_CODES[verdict["outcome"]]
    if as_json:
        print(json.dumps(summary), flush=True)
        return code
    f = summary["final_state"]
    print(f"run: {summary['run_dir']}")
    for kind, path in summary["files"].items():
        print(f"  {kind}: {path}")
    print(
        f"max wheel angle {summary['max_wheel_angle_deg']:.1f} deg "
        f"({summary['max_travel_m']:.3f} m), final distance {summary['distance_m']:.3f} m; "
        f"peak currents arm {summary['peak_arm_current_a']:.2f} A, wheel "
        f"{summary['peak_wheel_current_a']:.2f} A; switch to LQR at "
        f"{_seconds(summary['switch_time_s'])}; "
        f"upright from {_seconds(summary['settle_time_s'])}; final q1 {f['q1_deg']:.2f} deg, "
        f"q3 {f['q3_deg']:.2f} deg; faults: {len(summary['faults'])}; "
        f"{summary['recorded_messages']} messages recorded"
    )
    print(verdict["line"], flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
