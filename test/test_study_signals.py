"""A stopped study ends cleanly: `wheelarm robustness` as a real process, stopped by a
signal while its workers run, exits with 128 + the signal, prints one line (no
traceback), and leaves no process of its own behind (workers, forkserver, resource
tracker; for dask the local cluster's processes)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from multiprocessing import popen_forkserver
from pathlib import Path

import pytest

from wheelarm_bag.tool import Stopped, stop_signals_raise
from wheelarm_sim.sweep import process_pool

WHEELARM = Path(sys.prefix) / "lib" / "wheelarm_tools" / "wheelarm"


def group_cpu_s(pgid: int) -> dict[int, float]:
    """CPU seconds (user + system) of each live (not zombie) process of the process group
    ``pgid``, by pid (a /proc scan)."""
    out = {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) "
        state, group = fields[0], int(fields[2])
        if group == pgid and state != "Z":
            out[int(entry)] = (int(fields[11]) + int(fields[12])) / tick
    return out


def group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of the process group ``pgid``."""
    return list(group_cpu_s(pgid))


def workers_computing(pgid: int, workers: int = 2, cpu_s: float = 2.0) -> bool:
    """The group's ``workers`` busiest processes besides the study itself have each used
    ``cpu_s``: past their start (about 1 CPU-s of imports), they compute tasks."""
    busy = sorted((s for p, s in group_cpu_s(pgid).items() if p != pgid), reverse=True)
    return len(busy) >= workers and busy[workers - 1] >= cpu_s


def wait_for(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def start_study(tmp_path: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("WHEELARM_DEBUG", None)
    return subprocess.Popen(
        [str(WHEELARM), "robustness", "--n", "3000", "--workers", "2", *extra],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group: what it leaves is found by pgid
    )


STOPS = {
    "sigterm": (signal.SIGTERM, False),
    "sigint": (signal.SIGINT, False),
    "ctrl-c-to-the-group": (signal.SIGINT, True),
}
CASES = [("process", name) for name in STOPS] + [
    ("dask", "sigterm"),
    ("dask", "ctrl-c-to-the-group"),
]


@pytest.mark.parametrize(("engine", "stop"), CASES, ids=[f"{e}-{s}" for e, s in CASES])
def test_a_stopped_study_ends_its_workers(tmp_path, engine, stop):
    signum, to_group = STOPS[stop]
    proc = start_study(tmp_path, "--engine", engine)
    try:
        # process: main, the resource tracker, the forkserver and two workers;
        # dask: main and the local cluster's two worker processes (and its tracker)
        want = 5 if engine == "process" else 4
        assert wait_for(lambda: len(group_members(proc.pid)) >= want, 60), "no workers"
        if engine == "dask":  # the cluster is up and its workers run tasks
            assert wait_for(lambda: workers_computing(proc.pid), 60), group_cpu_s(proc.pid)
        (os.killpg if to_group else os.kill)(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = err.decode(errors="replace")
    assert proc.returncode == 128 + signum, text
    assert "Traceback" not in text, text
    assert text.count("\n") == 1 and text.startswith("wheelarm robustness: error: "), text
    left = wait_for(lambda: not group_members(proc.pid), 10)
    assert left, f"left running: {group_members(proc.pid)}"


def test_a_stop_while_the_local_cluster_starts_ends_it_with_no_traceback_at_exit(
    monkeypatch, robot, ctrl
):
    """The race a CI run hit: SIGTERM while LocalCluster() still waited for a worker. No
    cluster came back to close, and dask's own close at exit printed a traceback (an
    assertion on the worker still starting). Now the clusters started are ended at once,
    and that close at exit is dropped."""
    import atexit
    import multiprocessing

    import distributed
    from distributed.deploy.spec import SpecCluster, close_clusters

    from wheelarm_tools.robustness import StudySpec, run_study

    real_cluster, unregister = distributed.LocalCluster, atexit.unregister
    started, dropped = [], []

    def start_then_stop(*args, **kwargs):
        started.append(real_cluster(*args, **kwargs))  # dask knows it; its worker is up
        raise KeyboardInterrupt

    monkeypatch.setattr(distributed, "LocalCluster", start_then_stop)
    monkeypatch.setattr(atexit, "unregister", lambda fn: (dropped.append(fn), unregister(fn)))
    with pytest.raises(KeyboardInterrupt):
        run_study(StudySpec(robot, ctrl, n_runs=2, duration_s=0.1), engine="dask", workers=1)
    assert len(started) == 1 and started[0] in SpecCluster._instances
    assert started[0].status.name == "closed"
    assert close_clusters in dropped
    assert not multiprocessing.active_children()


def test_a_stop_while_a_worker_starts_still_ends_that_worker(monkeypatch):
    """The race CI once hit: SIGTERM lands inside Process.start(), after the forkserver
    forked the worker and before the pool had its pid. The pool must still know the
    worker (so terminate() ends it) instead of leaving it to outlive the parent."""
    launched = []
    launch = popen_forkserver.Popen._launch

    def launch_then_signal(popen, process_obj) -> None:
        launch(popen, process_obj)  # the worker is forked and has its pid
        launched.append(process_obj)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.1)  # the thread the kernel picked takes it, all before start() returns

    monkeypatch.setattr(popen_forkserver.Popen, "_launch", launch_then_signal)
    # another thread, as the pool's manager thread is when its second worker starts: the
    # kernel may hand the signal to it, so blocking the signal in this thread is no defence
    idle = threading.Event()
    other = threading.Thread(target=idle.wait, daemon=True)
    other.start()
    pool = process_pool(1)
    with pytest.raises(Stopped), stop_signals_raise():
        pool.submit(time.sleep, 0)
    idle.set()
    try:
        assert len(launched) == 1
        worker = launched[0]
        assert worker.pid in pool._processes, "the pool lost the worker it was starting"
    finally:
        pool.terminate()
    assert not worker.is_alive()


def test_a_terminated_pool_leaves_pythons_exit_hook_no_pipe_to_race_on():
    """Python 3.11's exit hook writes to each pool manager's wakeup pipe without the lock
    the manager closes it under: a stopped study printed 'OSError: Bad file descriptor'
    from threading._shutdown (a 3-worker suite run). terminate() returns once the manager
    has ended and closed its pipe, which the hook then skips."""
    from concurrent.futures import process as cf_process

    pool = process_pool(1)
    pool.submit(time.sleep, 5)  # the manager thread starts with the first task
    manager = pool._executor_manager_thread
    wakeup = cf_process._threads_wakeups[manager]
    pool.terminate()
    assert not manager.is_alive()
    assert wakeup._closed


def start_a_worker() -> None:
    pool = process_pool(1)
    try:
        assert pool.submit(abs, -3).result(timeout=60) == 3
    finally:
        pool.terminate()


def test_only_a_handler_set_on_purpose_is_swapped_while_a_worker_starts(monkeypatch):
    """One set from C (getsignal gives None) cannot be put back from Python, and Python's
    default SIGINT handler may stand for rclpy's, installed from C: the pool leaves both
    alone and swaps only a stop handler a tool set, which it puts back."""
    set_handler = signal.signal
    swapped = []
    monkeypatch.setattr(signal, "signal", lambda s, h: swapped.append(s) or set_handler(s, h))
    with monkeypatch.context() as m:
        m.setattr(signal, "getsignal", lambda s: None)
        start_a_worker()
    assert swapped == []

    def tools_handler(signum, frame):
        raise Stopped(signum)

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    set_handler(signal.SIGINT, signal.default_int_handler)
    set_handler(signal.SIGTERM, tools_handler)
    try:
        start_a_worker()
        assert signal.getsignal(signal.SIGTERM) is tools_handler  # put back
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        for s, h in saved.items():
            set_handler(s, h)
    assert swapped == [signal.SIGTERM, signal.SIGTERM]  # swapped out, then back


#: CPython's gh-107219 race made deterministic: futures cancelled as a stopped pool.map
#: cancels them, then the worker ended, so the pool's manager thread marks the cancelled
#: futures failed (InvalidStateError on Python 3.11). HOOK=0 keeps Python's own hook.
RACE = """
import os, sys, threading, time
from wheelarm_sim import sweep
pool = sweep.process_pool(1)
if os.environ["HOOK"] == "0":
    threading.excepthook = sweep._previous_excepthook  # Python's own, as before the pool
futures = [pool.submit(time.sleep, 5) for _ in range(6)]
time.sleep(1.0)  # the first task runs; the rest wait in the pool
print(sum(f.cancel() for f in futures), "cancelled", flush=True)
for p in list(pool._processes.values()):
    p.kill()
time.sleep(2.0)  # the manager thread sees the pool broken and fails what is pending
"""


@pytest.mark.parametrize("hook", ["0", "1"])
def test_a_stopped_pool_prints_no_traceback_of_pythons_cancelled_future_race(hook):
    out = subprocess.run(
        [sys.executable, "-c", RACE], env={**os.environ, "HOOK": hook},
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split()[0]) >= 1, out.stdout  # the race's precondition held
    if sys.version_info >= (3, 12) or hook == "1":  # fixed upstream; or the hook drops it
        assert "Traceback" not in out.stderr, out.stderr
    else:  # the race this guards against, on this Python
        assert "InvalidStateError" in out.stderr, out.stderr
