"""Benchmark the working tree against an older commit, both measured in the same run.

    .venv/bin/python bench/bench_against.py [--base cbedbd9] [--rounds 3]

The old commit's ``src/`` and ``config/`` are extracted with ``git archive REV | tar -x``
into a temporary directory (nothing in the repository is touched; the directory is
removed at the end). Every figure is measured in child processes whose PYTHONPATH
puts that tree's ``src/<package>`` directories first, so each side runs its own code;
both use the wheelarm_msgs built into the venv (and its installed parameter files).
The two sides alternate (old, new, then new, old, ...) for ``--rounds`` rounds:

(i)   the Section V sweep wall time (1801 runs x 10 s) on 2 worker processes and on 1;
(ii)  the controller step median (``supervisor.step`` on the four-wheeled start, SMC,
      and on an upright LQR state), 20000 calls;
(iii) the lockstep real-time factor of the two-process closed loop (controller with
      use_sim_time + simulator publishing /clock, Fast DDS on loopback), from the
      simulator's JSON summary.

For each figure: old, new (medians over the rounds) and new/old, with the range of
the per-round ratios. The sweeps' outcome counts and final states are compared too.
API differences are bridged by getattr shims (the sweep was ``wheelarm_sim.plant.sweep``
before the refactor, ``wheelarm_sim.sweep.sweep`` after). Child processes run in
their own process groups and are stopped (SIGINT, SIGTERM, SIGKILL) on any error and
on Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)

# (i) and (ii) in one child: argv = config dir, final_x .npy path ('' = none), step calls.
_CORE = textwrap.dedent(
    """
    import importlib, json, math, sys, time
    from pathlib import Path
    import numpy as np
    import wheelarm_control, wheelarm_sim
    from wheelarm_control import supervisor
    from wheelarm_control.params import ControllerParams, load_robot_params
    from wheelarm_sim import plant
    try:
        sweep_mod = importlib.import_module("wheelarm_sim.sweep")
    except ImportError:  # before the refactor: the sweep lived in plant
        sweep_mod = plant
    section5_config = getattr(sweep_mod, "section5_config", None) or plant.section5_config
    sweep = getattr(sweep_mod, "sweep", None) or plant.sweep

    config, final_path, calls = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    robot = load_robot_params(config / "robot.yaml")
    ctrl = ControllerParams.defaults()
    cfg5 = section5_config(robot, ctrl)
    out = {
        "files": [wheelarm_control.__file__, wheelarm_sim.__file__, sweep_mod.__file__],
        "sweep_s": {},
    }
    for workers in (2, 1):
        c0 = time.process_time()
        res = sweep(cfg5, workers=workers)
        out["sweep_s"][str(workers)] = float(res.wall_s)
        out["sweep_cpu_s"] = time.process_time() - c0  # all of it, with 1 worker
        c = dict(res.counts())
        c.pop("wall_s", None)
        out["counts"] = c
    if final_path:
        np.save(final_path, np.asarray(res.final_x))

    cfg = controller_config.make_config(robot, ctrl)
    cases = {
        "SMC": (tuple(float(v) for v in plant.initial_state(math.radians(-120.0))),
                supervisor.initial_state()),
        "LQR": ((0.01, 3.0, -0.02, 0.01, 0.02, -0.01),
                supervisor.SupervisorState(supervisor.Mode.LQR, 3.0, 4.0)),
    }
    out["step_us"] = {}
    step = supervisor.step
    pc = time.perf_counter
    for name, (x, s) in cases.items():
        ts = np.empty(calls)
        for k in range(calls):
            t0 = pc()
            step(cfg, s, x, 1.0)
            ts[k] = pc() - t0
        out["step_us"][name] = [float(np.median(ts)) * 1e6, float(np.percentile(ts, 99)) * 1e6]
    print(json.dumps(out))
    """
)

_CONTROLLER = "import sys; from wheelarm_control.ros.node import main; sys.exit(main(sys.argv))"
_SIMULATOR = "import sys; from wheelarm_sim.node import main; sys.exit(main(sys.argv))"


# ------------------------------------------------------------------ child processes


class Children:
    """The child processes started here, each in its own process group."""

    def __init__(self, cwd: Path) -> None:
        self.procs: list[subprocess.Popen] = []
        self.cwd = cwd  # not the repository: '' on sys.path must not find its files

    def popen(self, cmd: list[str], env: dict[str, str], **kw) -> subprocess.Popen:
        proc = subprocess.Popen(cmd, env=env, cwd=self.cwd, start_new_session=True, **kw)
        self.procs.append(proc)
        return proc

    def stop(self, proc: subprocess.Popen) -> None:
        """SIGINT, SIGTERM, SIGKILL to its group (a sweep's pool workers with it)."""
        for sig, wait_s in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if proc.poll() is not None:  # exited and reaped: its group is not signalled
                break
            try:
                os.killpg(proc.pid, sig)  # the leader is alive, so the group id is ours
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        if proc in self.procs:
            self.procs.remove(proc)

    def stop_all(self) -> None:
        for proc in reversed(list(self.procs)):
            self.stop(proc)

    def run(self, cmd: list[str], env: dict[str, str], timeout_s: float) -> tuple[int, str, str]:
        """Run to completion (stopped on timeout or error); (returncode, stdout, stderr)."""
        proc = self.popen(cmd, env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            out, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop(proc)
            out, err = proc.communicate()
            return -1, out, f"timed out after {timeout_s:g} s\n{err}"
        finally:
            self.stop(proc)
        return proc.returncode, out, err


class Tree:
    """One side of the comparison: its root and the environment that runs its code."""

    def __init__(self, label: str, root: Path) -> None:
        self.label = label
        self.root = root.resolve()
        pkgs = sorted(
            d for d in (self.root / "src").iterdir() if (d / d.name / "__init__.py").is_file()
        )
        self.pythonpath = [str(d) for d in pkgs]

    def env(self, domain_id: int | None = None) -> dict[str, str]:
        env = dict(os.environ)
        rest = env.get("PYTHONPATH", "")
        env.update(
            PYTHONPATH=os.pathsep.join(self.pythonpath + ([rest] if rest else [])),
            AMENT_PREFIX_PATH=str(VENV),
            ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
            PYTHONUNBUFFERED="1",
            RCUTILS_LOGGING_SEVERITY_THRESHOLD="WARN",
        )
        if domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(domain_id)
        return env


def extract(rev: str, dest: Path) -> str:
    """git archive REV src config | tar -x -C dest; return the full commit id."""
    sha = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--verify", f"{rev}^{{commit}}"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    archive = subprocess.Popen(
        ["git", "-C", str(REPO), "archive", sha, "src", "config"], stdout=subprocess.PIPE
    )
    try:
        subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout, check=True)
    finally:
        assert archive.stdout is not None
        archive.stdout.close()
        if archive.wait() != 0:
            raise RuntimeError(f"git archive {sha} failed ({archive.returncode})")
    return sha


# ------------------------------------------------------------------ measurements


def core(kids: Children, tree: Tree, final_path: str, calls: int) -> dict:
    """(i) and (ii) in one child process running tree's code."""
    rc, out, err = kids.run(
        [sys.executable, "-c", _CORE, str(tree.root / "config"), final_path, str(calls)],
        tree.env(),
        timeout_s=600.0,
    )
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if rc != 0 or not lines:
        raise RuntimeError(f"[{tree.label}] core benchmark failed ({rc}):\n{err[-3000:]}")
    res = json.loads(lines[-1])
    for f in res["files"]:
        if not Path(f).resolve().is_relative_to(tree.root):
            raise RuntimeError(f"[{tree.label}] imported {f}, not from {tree.root}")
    return res


def lockstep(kids: Children, tree: Tree, duration_s: float, domain_id: int) -> dict:
    """(iii): controller + simulator of tree, one lockstep run; the simulator's summary."""
    env = tree.env(domain_id)
    ctrl = kids.popen(
        [sys.executable, "-c", _CONTROLLER, "--ros-args", "-p", "use_sim_time:=true"],
        env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        rc, out, err = kids.run(
            [
                sys.executable,
                "-c",
                _SIMULATOR,
                "--ros-args",
                "-p",
                "clock_mode:=lockstep",  # explicit: the default is now realtime
                "-p",
                f"duration_s:={duration_s}",
            ],
            env,
            timeout_s=180.0,
        )
    finally:
        kids.stop(ctrl)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if rc != 0 or not lines:
        raise RuntimeError(f"[{tree.label}] simulator failed ({rc}):\n{err[-3000:]}")
    return json.loads(lines[-1])


# ------------------------------------------------------------------ report


def row(what: str, old: list[float], new: list[float], unit: str, better: str) -> str:
    """old and new medians, new/old, and the range of the per-round ratios."""
    mo, mn = statistics.median(old), statistics.median(new)
    ratios = [n / o for o, n in zip(old, new, strict=True) if o]
    rng = f"{min(ratios):.2f}-{max(ratios):.2f}" if ratios else "-"
    return (
        f"{what:40s} {mo:9.2f} {mn:9.2f} {unit:5s} {mn / mo:7.3f}  {rng:11s}  ({better} is better)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="cbedbd9", help="the old revision (default cbedbd9)")
    ap.add_argument("--rounds", type=int, default=3, help="measurements of each side")
    ap.add_argument("--duration-s", type=float, default=10.0, help="lockstep plant time")
    ap.add_argument("--step-calls", type=int, default=20000, help="supervisor.step calls")
    ap.add_argument("--no-sweep", action="store_true", help="skip (i) and (ii)")
    ap.add_argument("--no-lockstep", action="store_true", help="skip (iii)")
    ap.add_argument("--domain-id", type=int, default=212 + os.getpid() % 10)
    args = ap.parse_args(argv)

    def on_term(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even if started with it ignored
    tmp = Path(tempfile.mkdtemp(prefix="wheelarm_against_"))
    kids = Children(tmp)
    try:
        sha = extract(args.base, tmp)
        old, new = Tree(f"old {sha[:9]}", tmp), Tree("new (working tree)", REPO)
        print(f"old: {args.base} = {sha[:12]}, extracted to {tmp}")
        print(f"new: the working tree {REPO}")
        load0 = "/".join(f"{v:.1f}" for v in os.getloadavg())
        core_res: dict[str, list[dict]] = {"old": [], "new": []}
        lock_res: dict[str, list[dict]] = {"old": [], "new": []}
        sides = (("old", old), ("new", new))
        for r in range(args.rounds):
            order = sides if r % 2 == 0 else sides[::-1]
            if not args.no_sweep:
                for key, tree in order:
                    final = str(tmp / f"final_{key}.npy") if r == 0 else ""
                    t0 = time.perf_counter()
                    res = core(kids, tree, final, args.step_calls)
                    core_res[key].append(res)
                    print(
                        f"round {r + 1} {key}: sweep {res['sweep_s']['2']:.2f} s (2 workers), "
                        f"{res['sweep_s']['1']:.2f} s (1); step SMC "
                        f"{res['step_us']['SMC'][0]:.2f} us  [{time.perf_counter() - t0:.0f} s]",
                        flush=True,
                    )
            if not args.no_lockstep:
                for i, (key, tree) in enumerate(order):
                    dom = args.domain_id + (2 * r + i) % 10
                    s = lockstep(kids, tree, args.duration_s, dom)
                    lock_res[key].append(s)
                    print(
                        f"round {r + 1} {key}: lockstep {s['sim_s_per_wall_s']:.1f}x real time "
                        f"(upright={s.get('upright')}, timeouts={s.get('command_timeouts')})",
                        flush=True,
                    )

        load = "/".join(f"{v:.1f}" for v in os.getloadavg())
        print(f"\n== {old.label} vs {new.label}, {args.rounds} rounds each, alternating")
        print(f"(load average at the start {load0}, at the end {load}, on {os.cpu_count()} CPUs)")
        print(f"{'':40s} {'old':>9s} {'new':>9s} {'':5s} {'new/old':>7s}  per-round")
        if core_res["old"]:
            for w in ("2", "1"):
                print(
                    row(
                        f"Section V sweep, {w} worker{'s' if w == '2' else ''}",
                        [c["sweep_s"][w] for c in core_res["old"]],
                        [c["sweep_s"][w] for c in core_res["new"]],
                        "s",
                        "lower",
                    )
                )
            print(
                row(
                    "  1 worker, CPU time (less load-bound)",
                    [c["sweep_cpu_s"] for c in core_res["old"]],
                    [c["sweep_cpu_s"] for c in core_res["new"]],
                    "s",
                    "lower",
                )
            )
            for mode in ("SMC", "LQR"):
                for j, stat in enumerate(("median", "p99")):
                    print(
                        row(
                            f"supervisor.step {mode} {stat}",
                            [c["step_us"][mode][j] for c in core_res["old"]],
                            [c["step_us"][mode][j] for c in core_res["new"]],
                            "us",
                            "lower",
                        )
                    )
        if lock_res["old"]:
            print(
                row(
                    "lockstep, simulated s per wall s",
                    [s["sim_s_per_wall_s"] for s in lock_res["old"]],
                    [s["sim_s_per_wall_s"] for s in lock_res["new"]],
                    "x",
                    "higher",
                )
            )
            for key in ("old", "new"):
                ups = {s.get("upright") for s in lock_res[key]}
                tos = [s.get("command_timeouts") for s in lock_res[key]]
                print(f"  lockstep {key}: upright {ups}, command timeouts {tos}")
        if core_res["old"]:
            co, cn = core_res["old"][0]["counts"], core_res["new"][0]["counts"]
            same = "same" if co == cn else "DIFFERENT"
            print(f"sweep outcome counts: {same}; old {co}, new {cn}")
            fo, fn = tmp / "final_old.npy", tmp / "final_new.npy"
            if fo.is_file() and fn.is_file():
                import numpy as np

                a, b = np.load(fo), np.load(fn)
                dev = float(np.max(np.abs(a - b))) if a.shape == b.shape else float("nan")
                print(f"sweep final states: max |new - old| = {dev:.3g} (shapes {a.shape})")
    except KeyboardInterrupt:
        print("\ninterrupted: stopping the child processes", file=sys.stderr)
        return 130
    finally:
        kids.stop_all()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
