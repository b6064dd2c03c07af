"""Shared pytest fixtures: an isolated ROS 2 world per test, and the reference parameters.

Each test that asks for `ros` gets its own rclpy Context on a domain id of its
own, and a single-threaded executor, all torn down afterwards, so tests do not
cross-talk over DDS. Math tests never ask for it and never import rclpy.

`robot`, `ctrl`, `cfg` and `cfg_baseline` are the reference robot (config/robot.yaml),
the default controller parameters and the controller configurations made from them,
built once per session (all frozen, so sharing them is safe).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "config"

# DDS discovery on loopback only; tests never reach another host.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# One OpenBLAS thread per process, read when numpy loads (here, in each worker, and in every
# process the tests start): the suite's two workers and their stacks already fill the cores,
# and OpenBLAS's own threads spin beside them: a fifth of a study's CPU time on two cores,
# with the same results (test_figures' +-10 % study, which compares the kernels and the
# committed figure, runs on OpenBLAS's own thread count).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: The ROS domain ids the tests may use, "FIRST-LAST" (e.g. 150-179): keeps the suite off
#: other ROS work on this machine. Unset: ids 1-200, starting at a pid-dependent offset.
DOMAINS_VARIABLE = "WHEELARM_TEST_DOMAINS"


def domain_range(
    spec: str | None, pid: int, worker: tuple[int, int] | None = None
) -> tuple[range, int]:
    """The ids to cycle through and where to start, from the variable's value (or None).

    ``worker`` = (index, count) of a pytest-xdist worker: the ids are cut into ``count``
    disjoint slices and this worker cycles through slice ``index`` only, so two workers
    never share a domain (each takes its ids in turn, at its own pace).
    """
    if not spec:
        ids, start = range(1, 201), (10 + (pid % 20) * 10) % 200
    else:
        try:
            first, last = (int(part) for part in spec.split("-"))
        except ValueError:
            raise pytest.UsageError(f"{DOMAINS_VARIABLE}={spec!r}: expected FIRST-LAST") from None
        if not 0 <= first <= last <= 232:
            raise pytest.UsageError(f"{DOMAINS_VARIABLE}={spec!r}: need 0 <= FIRST <= LAST <= 232")
        ids, start = range(first, last + 1), 0
    if worker is None:
        return ids, start
    index, count = worker
    size = len(ids) // count
    if size < 1:
        raise pytest.UsageError(f"{DOMAINS_VARIABLE}: {len(ids)} ids for {count} workers")
    return ids[index * size : (index + 1) * size], 0


def xdist_worker(env: dict[str, str] | os._Environ[str]) -> tuple[int, int] | None:
    """(index, count) of this pytest-xdist worker ("gw3" of 4: (3, 4)), or None."""
    name, count = env.get("PYTEST_XDIST_WORKER"), env.get("PYTEST_XDIST_WORKER_COUNT")
    if not (name and count):
        return None
    return int(name.removeprefix("gw")), int(count)


_DOMAINS, _DOMAIN_OFFSET = domain_range(
    os.environ.get(DOMAINS_VARIABLE), os.getpid(), xdist_worker(os.environ)
)
_domain_counter = iter(range(_DOMAIN_OFFSET, _DOMAIN_OFFSET + 1_000_000))


def next_domain_id() -> int:
    """The next ROS domain id of the tests' range (it wraps: tests run one at a time)."""
    return _DOMAINS[next(_domain_counter) % len(_DOMAINS)]


@dataclass
class RosWorld:
    """An isolated rclpy context with its executor; nodes made here are cleaned up."""

    context: Any
    domain_id: int
    executor: Any
    nodes: list[Any] = field(default_factory=list)

    def add(self, node: Any) -> Any:
        """Register a node with the executor (and for teardown); return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(
        self, predicate: Callable[[], bool], timeout_s: float = 10.0, step_s: float = 0.01
    ) -> bool:
        """Spin the executor until predicate() is true or timeout_s (wall) passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step_s)
        return predicate()

    def wait_for(
        self,
        predicate: Callable[[], bool],
        timeout_s: float,
        what: str | Callable[[], str],
        step_s: float = 0.01,
    ) -> None:
        """Spin until predicate() is true; else fail naming `what` and the timeout.

        `what` may be a callable, evaluated at the timeout, to report what did arrive
        (e.g. ``lambda: f"3 commands (got {len(cmds)})"``).
        """
        if not self.spin_until(predicate, timeout_s, step_s):
            text = what() if callable(what) else what
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {text}")

    def settle(self, count: Callable[[], int], quiet_s: float, timeout_s: float, what: str) -> int:
        """Spin until count() has not changed for quiet_s (wall); return it.

        For a stream with no known last message (a replay that may skip ticks): waits on
        "nothing new for quiet_s", bounded by timeout_s, and fails if it never goes quiet.
        """
        deadline = time.monotonic() + timeout_s
        last, since = count(), time.monotonic()
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
            now = count()
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet_s:
                return now
        raise AssertionError(
            f"{what} still arriving after {timeout_s:g} s (no {quiet_s:g} s without one)"
        )

    def spin_for(self, window_s: float) -> None:
        """Spin for a fixed window. Only for asserting that nothing arrives within it:
        to wait for something, use wait_for."""
        deadline = time.monotonic() + window_s
        while (left := deadline - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(0.01, left))


#: The quick-discovery profile (wheelarm_tools.dds) this session made, to remove at its end.
_DDS_PROFILE_DIR: list[Path] = []


def pytest_configure(config: pytest.Config) -> None:
    """The tests start their processes together, as the main job does: they get the main
    job's Fast DDS start-up profile (unless the environment names one), in-process
    contexts and children alike (xdist's workers inherit it from the controller)."""
    import tempfile

    from wheelarm_tools.dds import quick_discovery_env

    directory = Path(tempfile.mkdtemp(prefix="wheelarm-dds-"))
    if quick_discovery_env(os.environ, directory) is None:
        directory.rmdir()
    else:
        _DDS_PROFILE_DIR.append(directory)


def pytest_unconfigure(config: pytest.Config) -> None:
    import shutil

    for directory in _DDS_PROFILE_DIR:
        shutil.rmtree(directory, ignore_errors=True)


# ------------------------------------------------------------ the slow tests

#: Slow tests of modules that carry no marks of their own (test_figures.py holds the README's
#: figures and is edited by hand only): each study there runs the whole command.
SLOW_ELSEWHERE = {
    "test_figures.py": {
        "test_simulate_from_minus_120",
        "test_section5_sweep",
        "test_comparison_with_the_baseline",
        "test_monte_carlo_at_ten_percent_mismatch",
        "test_blas_kernels_agree_within_the_tolerance",
    },
}


#: The modules that take longest (seconds of a worker, measured with --durations on two
#: workers), longest first. They run first, so that the two workers finish together (6 s
#: apart, measured): xdist's own order puts the modules with the most tests first, and so
#: a long module with few tests, such as test_figures.py, near the end.
LONG_MODULES = (
    "test_figures.py",
    "test_tool_errors.py",
    "test_bag_demo.py",
    "test_video.py",
    "test_ros2_run.py",
    "test_bag_recorder.py",
    "test_study_signals.py",
    "test_tune.py",
    "test_rerun_setups.py",
    "test_live_main_job.py",
    "test_trajopt.py",
    "test_reliability.py",
    "test_bag_player.py",
    "test_standard_streams.py",
    "test_bag_writer.py",
    "test_bag_integrity.py",
    "test_live.py",
    "test_robustness.py",
    "test_limits_sweep.py",
    "test_reliability_property.py",
    "test_plant.py",
    "test_roa.py",
    "test_demo_outcome.py",
    "test_cli.py",
    "test_bag_tools.py",
    "test_mujoco.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.originalname in SLOW_ELSEWHERE.get(item.path.name, ()):
            item.add_marker(pytest.mark.slow)
    rank = {name: i for i, name in enumerate(LONG_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: module order kept


# ------------------------------------------------------------ reference parameters


def reference_robot() -> Any:
    """The robot of config/robot.yaml (for module-level use, e.g. parametrize lists)."""
    from wheelarm_control.params import load_robot_params

    return load_robot_params(CONFIG_DIR / "robot.yaml")


@pytest.fixture(scope="session")
def robot() -> Any:
    """wheelarm_control.params.RobotParams of config/robot.yaml."""
    return reference_robot()


@pytest.fixture(scope="session")
def ctrl() -> Any:
    """wheelarm_control.params.ControllerParams.defaults() (= config/controller.yaml)."""
    from wheelarm_control.params import ControllerParams

    return ControllerParams.defaults()


@pytest.fixture(scope="session")
def cfg(robot: Any, ctrl: Any) -> Any:
    """The SMC + LQR controller configuration: make_config(robot, ctrl)."""
    from wheelarm_control.controller_config import make_config

    return make_config(robot, ctrl)


@pytest.fixture(scope="session")
def cfg_baseline(robot: Any, ctrl: Any) -> Any:
    """The baseline law with the same design: make_config(robot, ctrl, law="baseline")."""
    from wheelarm_control.controller_config import make_config

    return make_config(robot, ctrl, law="baseline")


def random_states(n: int, seed: int = 1) -> Any:
    """n states (q1, q2, q3, dq1, dq2, dq3) spread over the working range, reproducibly."""
    import numpy as np

    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 6))
    x[:, 0] *= 1.4
    x[:, 2] *= 3.0
    x[:, 3:] *= 3.0
    return x


#: ``--n-final`` of the worst-case commands of docs/results/ALTERNATIVES.md: fresh draws per
#: start at the worst point, beside the ``draws`` per start of the corner search (in the JSON).
WORSTCASE_N_FINAL = 10


def pooled_worst(w: dict[str, Any], n_final: int = WORSTCASE_N_FINAL) -> tuple[int, int]:
    """(runs won, runs) at a ``wheelarm worstcase`` JSON's worst point: the search's and the
    fresh draws together."""
    starts = len(w["q3_0_deg"])
    assert w["worst"]["factors"] == w["worst_fresh_noise"]["factors"]
    won = w["worst"]["success"] * w["draws"] * starts
    won += w["worst_fresh_noise"]["success"] * n_final * starts
    return round(won), (w["draws"] + n_final) * starts


# ------------------------------------------------------------ ROS


@pytest.fixture
def ros() -> Iterator[RosWorld]:
    import rclpy

    from wheelarm_control.ros.spin import default_executor, make_executor

    context = rclpy.Context()
    domain_id = next_domain_id()
    rclpy.init(context=context, domain_id=domain_id)
    # the executor the node executables use ($WHEELARM_EXECUTOR, else their default)
    executor = make_executor(default_executor(), context=context)
    world = RosWorld(context=context, domain_id=domain_id, executor=executor)
    try:
        yield world
    finally:
        for node in reversed(world.nodes):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_env() -> Callable[[int], dict[str, str]]:
    """Environment for child processes: this venv, loopback discovery, a given domain."""

    def make(domain_id: int) -> dict[str, str]:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["AMENT_PREFIX_PATH"] = sys.prefix
        env["PYTHONUNBUFFERED"] = "1"
        return env

    return make


# ------------------------------------------------------------ tools in process

#: Each tool's main(argv): its executable calls sys.exit(main()) and nothing else.
TOOL_MAINS = {
    "wheelarm": "wheelarm_tools.cli",
    "report": "wheelarm_tools.report_cli",
    "demo": "wheelarm_tools.demo",
    "rerun": "wheelarm_bag.rerun",
    "player": "wheelarm_bag.player",
    "recorder": "wheelarm_bag.recorder",
    "recover": "wheelarm_bag.recover",
}


@dataclass
class Ran:
    """What a main(argv) run in this process did, shaped like a CompletedProcess."""

    returncode: int
    stdout: bytes
    stderr: bytes


@pytest.fixture
def in_process(monkeypatch, capfd) -> Iterator[Callable[[str, list[str], Path], Ran]]:
    """in_process(tool, args, cwd): the tool's main(args) in this process, in cwd, with the
    environment its executable gets (a domain of its own, no WHEELARM_DEBUG); what reached
    file descriptors 1 and 2 (C code's writes too) and the exit code it returned. A main
    that raises SystemExit fails the test: main returns the code, its executable exits.
    A fresh interpreter per case cost about 1.5 s of CPU each (rclpy's imports)."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.delenv("WHEELARM_DEBUG", raising=False)

    def run(tool: str, args: list[str], cwd: Path) -> Ran:
        main = importlib.import_module(TOOL_MAINS[tool]).main
        monkeypatch.chdir(cwd)
        monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
        capfd.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exc:
            pytest.fail(f"{tool}: main({args}) raised SystemExit({exc.code!r})")
        out, err = capfd.readouterr()
        assert isinstance(code, int), code
        return Ran(code, out.encode(), err.encode())

    try:
        yield run
    finally:
        for s, handler in saved.items():  # the tools' mains install their stop handlers
            signal.signal(s, handler)
