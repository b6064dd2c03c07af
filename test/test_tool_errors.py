"""The tools on top as a user runs them (``wheelarm``, ``report``, ``rerun``, ``demo``, as
subprocesses): every bad input is one line on stderr, a non-zero exit, no traceback,
nothing on stdout and nothing left behind; a refused or failed output leaves the
directory as it was (the style of test_bag_tools.py, whose bag builders are reused).

Read-only and full disks are real file systems here: a read-only tmpfs (root ignores
permission bits, not a read-only mount) and a tiny tmpfs that fills half-way through
the writes; where mounting is not allowed, in-process tests inject the same OSError.
"""

from __future__ import annotations

import errno
import json
import os
import random
import re
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from bag_helpers import BAD_INPUTS, a_file, env, good_bag, snapshot
from ros_helpers import demo_failure

from conftest import REPO_ROOT, Ran, next_domain_id
from wheelarm_tools.dds import PROFILES_VARIABLE, QUICK_START_PROFILE

TOOLS = {
    "wheelarm": Path(sys.prefix) / "lib" / "wheelarm_tools" / "wheelarm",
    "report": Path(sys.prefix) / "lib" / "wheelarm_tools" / "report",
    "demo": Path(sys.prefix) / "lib" / "wheelarm_tools" / "demo",
    "rerun": Path(sys.prefix) / "lib" / "wheelarm_bag" / "rerun",
}
CONFIG = REPO_ROOT / "config"
#: The exit code of a run that ended, but not upright (wheelarm_control.metrics.EXIT_CODES).
NOT_UPRIGHT = 6
SIMULATE_NPZ = "simulate_q3_-120_c1_100hz.npz"


# -- inputs: each builds what a case needs in its directory d (the tool's cwd) ------------


def yaml_file(name: str, text: str | bytes) -> Callable[[Path], None]:
    def build(d: Path) -> None:
        data = text.encode() if isinstance(text, str) else text
        (d / name).write_bytes(data)

    build.__name__ = f"yaml_{name}"
    return build


def config_with(name: str, key: str, value: str) -> str:
    """config/<name> with ``key: value`` in place of its line (keeps the indentation)."""
    lines = (CONFIG / name).read_text().splitlines()
    out = []
    for line in lines:
        if line.strip().startswith(f"{key}:"):
            line = line[: len(line) - len(line.lstrip())] + f"{key}: {value}"
        out.append(line)
    assert out != lines, (name, key)
    return "\n".join(out) + "\n"


def config_dir(**files: str | bytes) -> Callable[[Path], None]:
    """cfg/ with the three parameter files of config/, some replaced by ``files``."""

    def build(d: Path) -> None:
        cfg = d / "cfg"
        cfg.mkdir()
        for name in ("robot.yaml", "controller.yaml", "simulator.yaml"):
            text = files.get(name.replace(".yaml", ""), (CONFIG / name).read_bytes())
            (cfg / name).write_bytes(text.encode() if isinstance(text, str) else text)

    return build


def both(*builders: Callable[[Path], object]) -> Callable[[Path], None]:
    def build(d: Path) -> None:
        for b in builders:
            b(d)

    return build


def out_with(*names: str) -> Callable[[Path], None]:
    """out/ holding files of these names (an earlier run's outputs) and a note."""

    def build(d: Path) -> None:
        (d / "out").mkdir()
        (d / "out" / "notes.txt").write_text("important\n")
        for name in names:
            (d / "out" / name).write_text("old\n")

    return build


def nothing(d: Path) -> None:
    pass


RANDOM = random.Random(0).randbytes(3000)
BAD_YAML = "m1: [18.0\n"
ROBOT_WRONG_TYPE = config_with("robot.yaml", "m1", '"heavy"')
CONTROLLER_WRONG_TYPE = config_with("controller.yaml", "switch_enabled", '"yes"')

# a case: tool, what to build in the case directory, the arguments, a text the line has
Case = tuple[str, Callable[[Path], object], list[str], str]

PARAM_FILES = {
    "missing": (nothing, "cannot read"),
    "empty": (yaml_file("p.yaml", ""), "expected a mapping"),
    "syntax-error": (yaml_file("p.yaml", BAD_YAML), "invalid YAML"),
    "random-bytes": (yaml_file("p.yaml", RANDOM), "p.yaml"),
    "a-directory": (lambda d: (d / "p.yaml").mkdir(), "Is a directory"),
}

WHEELARM: dict[str, Case] = {
    **{
        f"robot-{k}": ("wheelarm", b, ["stability", "--robot", "p.yaml"], why)
        for k, (b, why) in PARAM_FILES.items()
    },
    **{
        f"controller-{k}": ("wheelarm", b, ["simulate", "--controller", "p.yaml"], why)
        for k, (b, why) in PARAM_FILES.items()
    },
    "robot-wrong-type": (
        "wheelarm", yaml_file("p.yaml", ROBOT_WRONG_TYPE), ["stability", "--robot", "p.yaml"],
        "robot.m1 = 'heavy': must be a number",
    ),
    "controller-wrong-type": (
        "wheelarm", yaml_file("p.yaml", CONTROLLER_WRONG_TYPE),
        ["sweep", "--controller", "p.yaml"], "switch_enabled = 'yes': must be a bool",
    ),
    "simulate-memory": ("wheelarm", nothing, ["simulate", "--duration", "1e9"], "of memory"),
    "simulate-q3-above-0": ("wheelarm", nothing, ["simulate", "--q3-0", "10"], "[-180, 0] deg"),
    "simulate-q3-below-180": (
        "wheelarm", nothing, ["simulate", "--q3-0=-200"], "[-180, 0] deg"
    ),
    "simulate-q3-nan": ("wheelarm", nothing, ["simulate", "--q3-0", "nan"], "[-180, 0] deg"),
    "simulate-q3-not-a-number": ("wheelarm", nothing, ["simulate", "--q3-0", "up"], "--q3-0"),
    "simulate-duration-0": ("wheelarm", nothing, ["simulate", "--duration", "0"], "> 0 s"),
    "simulate-duration-negative": (
        "wheelarm", nothing, ["simulate", "--duration=-1"], "> 0 s"
    ),
    "simulate-duration-inf": ("wheelarm", nothing, ["simulate", "--duration", "inf"], "> 0 s"),
    "simulate-duration-off-grid": (
        "wheelarm", nothing, ["simulate", "--duration", "0.0005"], "1 ms plant step"
    ),
    "simulate-rate-negative": ("wheelarm", nothing, ["simulate", "--rate=-5"], "[0, 1000] Hz"),
    "simulate-rate-too-high": ("wheelarm", nothing, ["simulate", "--rate", "5000"], "1000"),
    "simulate-rate-off-grid": ("wheelarm", nothing, ["simulate", "--rate", "300"], "1 ms"),
    "simulate-c-0": ("wheelarm", nothing, ["simulate", "--c", "0"], "> 0"),
    "simulate-out-is-a-file": (
        "wheelarm", a_file, ["simulate", "--duration", "0.1", "--out", "out"], "not a directory"
    ),
    "simulate-out-under-a-file": (
        "wheelarm", a_file, ["simulate", "--duration", "0.1", "--out", "out/x"], "not a directory"
    ),
    "simulate-output-exists": (
        "wheelarm", out_with(SIMULATE_NPZ), ["simulate", "--duration", "0.1", "--out", "out"],
        "exists already (--force replaces it)",
    ),
    "simulate-output-is-a-dir": (
        "wheelarm", both(out_with(), lambda d: (d / "out" / SIMULATE_NPZ).mkdir()),
        ["simulate", "--duration", "0.1", "--out", "out", "--force"], "is a directory",
    ),
    "plot-out-is-a-file": ("wheelarm", a_file, ["plot", "--out", "out"], "not a directory"),
    "plot-output-exists": (
        "wheelarm", out_with("fig5_transformation.png"), ["plot", "--out", "out"], "--force"
    ),
    "robustness-n-0": ("wheelarm", nothing, ["robustness", "--n", "0"], "--n 0: must be >= 1"),
    "robustness-n-negative": ("wheelarm", nothing, ["robustness", "--n=-3"], ">= 1"),
    "robustness-n-memory": ("wheelarm", nothing, ["robustness", "--n", "10000000000"], "memory"),
    "robustness-workers-0": (
        "wheelarm", nothing, ["robustness", "--n", "2", "--workers", "0"], "--workers 0"
    ),
    "robustness-seed-negative": ("wheelarm", nothing, ["robustness", "--seed=-1"], ">= 0"),
    "robustness-mismatch-1": ("wheelarm", nothing, ["robustness", "--mismatch", "1"], "0.9"),
    "robustness-levels-garbage": ("wheelarm", nothing, ["robustness", "--levels", "a,b"], "a,b"),
    "robustness-levels-out-of-range": (
        "wheelarm", nothing, ["robustness", "--levels", "0,2"], "level 2"
    ),
    "robustness-scheduler-without-dask": (
        "wheelarm", nothing, ["robustness", "--scheduler", "tcp://x:1"], "--engine dask"
    ),
    "robustness-out-is-a-file": (
        "wheelarm", a_file, ["robustness", "--n", "1", "--out", "out"], "not a directory"
    ),
    "compare-out-is-a-file": ("wheelarm", a_file, ["compare", "--out", "out"], "not a directory"),
    "compare-output-exists": (
        "wheelarm", out_with("compare.md"), ["compare", "--out", "out"], "--force"
    ),
    "roa-out-is-a-file": ("wheelarm", a_file, ["roa", "--out", "out"], "not a directory"),
    "unknown-command": ("wheelarm", nothing, ["bogus"], "invalid choice"),
    "no-command": ("wheelarm", nothing, [], "required"),
    "unknown-option": ("wheelarm", nothing, ["simulate", "--bogus"], "--bogus"),
}  # fmt: skip

REPORT: dict[str, Case] = {
    **{f"{f.__name__}": ("report", f, ["{}"], "") for f in BAD_INPUTS},
    "fake-bag": ("report", good_bag, ["bag"], "expected 3 each"),
    "out-is-a-file": ("report", both(good_bag, a_file), ["bag", "-o", "out"], "not a directory"),
    "out-under-a-file": ("report", both(good_bag, a_file), ["bag", "-o", "out/r"], "directory"),
    "output-exists": (
        "report", both(good_bag, out_with("summary.json")), ["bag", "-o", "out"], "--force"
    ),
    "output-is-a-dir": (
        "report", both(good_bag, out_with(), lambda d: (d / "out" / "summary.md").mkdir()),
        ["bag", "-o", "out", "--force"], "is a directory",
    ),
    "no-bag": ("report", nothing, [], "required"),
    "unknown-option": ("report", good_bag, ["bag", "--bogus"], "--bogus"),
    # the window is checked before the bag is read (good_bag is no real run)
    "start-negative": ("report", good_bag, ["bag", "--start=-1"], "--start -1: must be >= 0 s"),
    "end-before-start": (
        "report", good_bag, ["bag", "--start", "5", "--end", "2"], "start must be before the end"
    ),
    "start-and-end-bad": (
        "report", good_bag, ["bag", "--start=-1", "--end", "nan"],
        "2 problems: --start -1: must be >= 0 s; --end nan: must be >= 0 s",
    ),
    "end-not-a-number": ("report", good_bag, ["bag", "--end", "soon"], "invalid float value"),
}  # fmt: skip

RERUN: dict[str, Case] = {
    **{f"{f.__name__}": ("rerun", f, ["{}"], "") for f in BAD_INPUTS},
    "fake-bag": ("rerun", good_bag, ["bag"], "expected 3 each"),
    "set-unknown-key": ("rerun", good_bag, ["bag", "--set", "bogus=1"], "KEY=VALUE"),
    "set-no-value": ("rerun", good_bag, ["bag", "--set", "k1"], "KEY=VALUE"),
    "set-bad-yaml": ("rerun", good_bag, ["bag", "--set", "k1=["], "not a YAML"),
    "set-misspelt-key": (
        "rerun", good_bag, ["bag", "--set", "lamda1=3"],
        "'lamda1' is not a controller parameter; did you mean 'lambda1'?",
    ),
    "tolerance-negative": ("rerun", good_bag, ["bag", "--tolerance-a=-1"], ">= 0"),
    "no-bag": ("rerun", nothing, [], "required"),
}  # fmt: skip

DEMO_ARGS = ["--runs-dir", "runs", "--timeout-s", "30"]
DEMO: dict[str, Case] = {
    "duration-negative": ("demo", nothing, ["--duration-s=-1"], "> 0 s"),
    "duration-0": ("demo", nothing, ["--duration-s", "0"], "> 0 s"),
    "duration-nan": ("demo", nothing, ["--duration-s", "nan"], "> 0 s"),
    "duration-disk": ("demo", nothing, ["--duration-s", "1e9"], "not started"),
    "domain-id-too-large": ("demo", nothing, ["--domain-id", "500"], "[0, 232]"),
    "domain-id-negative": ("demo", nothing, ["--domain-id=-1"], "[0, 232]"),
    "timeout-0": ("demo", nothing, ["--timeout-s", "0"], "> 0 s"),
    "params-file-missing": ("demo", nothing, ["--params-file", "nope.yaml"], "no such"),
    "sim-params-file-missing": ("demo", nothing, ["--sim-params-file", "nope.yaml"], "no such"),
    "runs-dir-is-a-file": ("demo", a_file, ["--runs-dir", "out"], "not a directory"),
    "runs-dir-under-a-file": ("demo", a_file, ["--runs-dir", "out/runs"], "not a directory"),
    "config-dir-missing": ("demo", nothing, ["--config-dir", "cfg"], "no such parameter file"),
    "config-dir-empty": (
        "demo", lambda d: (d / "cfg").mkdir(), ["--config-dir", "cfg"], "no such parameter file"
    ),
    "config-syntax-error": (
        "demo", config_dir(controller=BAD_YAML), ["--config-dir", "cfg"], "invalid YAML"
    ),
    "config-random-bytes": (
        "demo", config_dir(simulator=RANDOM), ["--config-dir", "cfg"], "simulator.yaml"
    ),
    "config-wrong-type": (
        "demo", config_dir(robot=ROBOT_WRONG_TYPE), ["--config-dir", "cfg"], "must be a number"
    ),
    "config-not-a-mapping": (
        "demo", config_dir(simulator="- 1\n- 2\n"), ["--config-dir", "cfg"], "mapping"
    ),
    # the processes start, the simulator refuses its parameters: its line, nothing left
    "simulator-refuses-its-parameters": (
        "demo", config_dir(simulator=config_with("simulator.yaml", "physics_rate_hz", "-5.0")),
        ["--config-dir", "cfg", "--duration-s", "1"], "simulator exited",
    ),
    "unknown-option": ("demo", nothing, ["--bogus"], "--bogus"),
}  # fmt: skip

CASES: dict[str, Case] = {
    **{f"wheelarm-{k}": v for k, v in WHEELARM.items()},
    **{f"report-{k}": v for k, v in REPORT.items()},
    **{f"rerun-{k}": v for k, v in RERUN.items()},
    **{f"demo-{k}": v for k, v in DEMO.items()},
}


def run_tool(
    tool: str, args: list[str], cwd: Path, timeout: float = 120, environ: dict | None = None
) -> subprocess.CompletedProcess:
    """The tool's executable as a user runs it (a fresh interpreter: the exit path)."""
    return subprocess.run(
        [str(TOOLS[tool]), *args], cwd=cwd, env=environ or env(), capture_output=True,
        timeout=timeout,
    )  # fmt: skip


def case_args(case: str, path: object) -> list[str]:
    tool, _, args, _ = CASES[case]
    args = [a.format(path) for a in args]
    if tool == "demo" and "--runs-dir" not in args:
        args = [*DEMO_ARGS, *args]
    elif tool == "demo":
        args = ["--timeout-s", "30", *args]
    return args


def assert_one_line_error(proc: Ran | subprocess.CompletedProcess, tool: str) -> str:
    """Non-zero exit, one stderr line ``<tool>[ <command>]: error: ...``, no traceback."""
    err = proc.stderr.decode(errors="replace")
    assert proc.returncode != 0, (proc.returncode, err)
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert re.match(rf"{tool}( [a-z]+)?: error: ", lines[0]), err
    assert "internal error" not in lines[0], err
    return lines[0]


def check_case(case: str, proc: Ran | subprocess.CompletedProcess, before, after) -> None:
    tool, _, args, why = CASES[case]
    line = assert_one_line_error(proc, tool)
    if tool == "wheelarm" and proc.returncode == 1:
        assert line.startswith(f"wheelarm {args[0]}: error: "), line  # the command is named
    assert why in line, line
    assert proc.stdout == b"", proc.stdout
    assert after == before, line  # nothing made, removed or changed


#: Cases that start the main job's processes (the simulator then refuses its parameters).
SLOW_CASES = {"demo-simulator-refuses-its-parameters"}


@pytest.mark.parametrize(
    "case", [pytest.param(c, marks=[pytest.mark.slow] if c in SLOW_CASES else []) for c in CASES]
)
def test_bad_input_is_one_line_nonzero_and_leaves_nothing(case, in_process, tmp_path):
    tool, build, _, _ = CASES[case]
    path = build(tmp_path)
    before = snapshot(tmp_path)
    proc = in_process(tool, case_args(case, path), tmp_path)
    check_case(case, proc, before, snapshot(tmp_path))


#: One case per executable through its real exit path (a fresh interpreter, sys.exit):
#: a usage error (argparse) for one, a refused input (the tool's own check) for the others.
EXIT_PATH = [
    "wheelarm-robot-syntax-error",
    "report-no-bag",
    "rerun-set-misspelt-key",
    "demo-config-syntax-error",
]


@pytest.mark.parametrize("case", EXIT_PATH)
def test_the_executable_exits_with_the_code_and_the_line_of_its_main(case, in_process, tmp_path):
    tool, build, _, _ = CASES[case]
    (tmp_path / "exe").mkdir()
    (tmp_path / "main").mkdir()
    path = build(tmp_path / "exe")
    before = snapshot(tmp_path / "exe")
    proc = run_tool(tool, case_args(case, path), tmp_path / "exe")
    check_case(case, proc, before, snapshot(tmp_path / "exe"))
    ran = in_process(tool, case_args(case, build(tmp_path / "main")), tmp_path / "main")
    assert (proc.returncode, proc.stderr) == (ran.returncode, ran.stderr)


# -- read-only and full file systems ------------------------------------------------------


def mount_tmpfs(mnt: Path, options: str) -> bool:
    """Mount a tmpfs at mnt (False if this process may not mount)."""
    mnt.mkdir()
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mnt)], capture_output=True
    )
    return proc.returncode == 0


@pytest.fixture
def read_only_dir(tmp_path):
    """A read-only file system (root ignores directory permissions): a ro tmpfs."""
    mnt = tmp_path / "ro"
    if not mount_tmpfs(mnt, "size=64k,ro"):
        if os.geteuid() == 0:
            pytest.skip("cannot mount a read-only tmpfs (see the in-process tests below)")
        mnt.chmod(0o555)  # not root: permissions do it
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False, capture_output=True)
        mnt.chmod(0o755)


@pytest.fixture
def small_disk(tmp_path):
    """small_disk(kb): a tmpfs of that size, to fill half-way through the writes."""
    mounted = []

    def make(kb: int) -> Path:
        mnt = tmp_path / f"disk{len(mounted)}"
        if not mount_tmpfs(mnt, f"size={kb}k"):
            pytest.skip("cannot mount a tmpfs (see the in-process tests below)")
        mounted.append(mnt)
        return mnt

    try:
        yield make
    finally:
        for mnt in mounted:
            subprocess.run(["umount", "-l", str(mnt)], check=False, capture_output=True)


def listing(root: Path) -> dict[str, tuple[int, ...]]:
    """Like snapshot(), but a directory by its mode only: making and removing a file in it
    changes its mtime, so after a failure half-way only this can be the same."""
    return {k: v[:1] if stat.S_ISDIR(v[0]) else v for k, v in snapshot(root).items()}


@pytest.fixture(scope="module")
def recorded_bag(tmp_path_factory):
    """A real run's bag: the main job for 2 s of sim time, in a user's environment (no
    Fast DDS profile named: the demo gives its children its own, in the run's params/)."""
    runs = tmp_path_factory.mktemp("recorded")
    user = env()
    user.pop(PROFILES_VARIABLE, None)
    args = ["--duration-s", "2", "--runs-dir", str(runs), "--json", "--keep-failed"]
    proc = run_tool("demo", args, runs, 240, environ=user)
    # 2 s is a whole run but too short to end upright: the demo says so in its exit code
    assert proc.returncode == NOT_UPRIGHT, demo_failure(proc, runs, lines=40)
    return Path(json.loads(proc.stdout)["files"]["bag"])


READ_ONLY: dict[str, tuple[str, Callable[[Path, Path], list[str]]]] = {
    "simulate": ("wheelarm", lambda ro, bag: ["simulate", "--duration", "0.1", "--out", f"{ro}/x"]),
    "plot": ("wheelarm", lambda ro, bag: ["plot", "--out", str(ro)]),
    "compare": ("wheelarm", lambda ro, bag: ["compare", "--out", f"{ro}/c"]),
    "report": ("report", lambda ro, bag: [str(bag), "-o", f"{ro}/report"]),
    "report-default-out": ("report", lambda ro, bag: [str(bag)]),
    "demo": ("demo", lambda ro, bag: ["--runs-dir", f"{ro}/runs"]),
}  # fmt: skip


@pytest.mark.parametrize("case", list(READ_ONLY))
def test_a_read_only_output_is_one_line_and_nothing_is_made(
    case, read_only_dir, tmp_path, in_process
):
    tool, argv = READ_ONLY[case]
    bag = read_only_dir / "bag"  # report refuses the output before it reads the bag
    before = snapshot(tmp_path)
    proc = in_process(tool, argv(read_only_dir, bag), tmp_path)
    line = assert_one_line_error(proc, tool)
    assert "read-only file system" in line or "permission denied" in line, line
    assert snapshot(tmp_path) == before


@pytest.mark.slow  # five 10 s simulations before the writes
def test_plot_on_a_disk_that_fills_half_way_leaves_nothing(small_disk, tmp_path, in_process):
    disk = small_disk(200)  # fig4 (84 kB) fits, fig5 (156 kB) does not
    before = listing(tmp_path)
    proc = in_process("wheelarm", ["plot", "--out", f"{disk}/figs"], tmp_path)
    line = assert_one_line_error(proc, "wheelarm")
    assert line == f"wheelarm plot: error: {disk}/figs: No space left on device", line
    assert listing(tmp_path) == before  # fig4 was written, then removed; figs/ too


@pytest.mark.slow  # recorded_bag: a real main-job run
def test_report_on_a_full_disk_leaves_nothing(small_disk, recorded_bag, tmp_path, in_process):
    disk = small_disk(100)  # the figure is 160 kB
    before = listing(tmp_path)
    proc = in_process("report", [str(recorded_bag), "-o", f"{disk}/a/b"], tmp_path)
    line = assert_one_line_error(proc, "report")
    assert line == f"report: error: {disk}/a/b: No space left on device", line
    assert listing(tmp_path) == before  # a/ and a/b/ were made, then removed


# -- the same failures injected in-process (where a mount is not allowed, too) ------------


def enospc_on_call(n: int):
    """A write_atomic stand-in that fails with ENOSPC on its n-th call (1-based)."""
    from wheelarm_control.files import write_atomic

    calls = []

    def fake(path, write):
        calls.append(path)
        if len(calls) == n:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write_atomic(path, write)

    return fake


def test_plot_failing_half_way_removes_what_it_made_in_process(tmp_path, capsys, monkeypatch):
    from wheelarm_tools import cli, plots

    monkeypatch.setattr(plots, "write_atomic", enospc_on_call(2))
    # the runs drawn are 0.5 s long, not 10 s: what is tested is the writing (the whole
    # command is test_cli.py's and, on a real full disk, the test above)
    from wheelarm_sim import closed_loop

    simulate = closed_loop.simulate
    monkeypatch.setattr(
        closed_loop, "simulate", lambda cfg, x0, t, **kw: simulate(cfg, x0, 0.5, **kw)
    )
    (tmp_path / "keep.txt").write_text("mine\n")
    before = listing(tmp_path)
    assert cli.main(["plot", "--out", str(tmp_path / "new" / "figs")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("wheelarm plot: error: "), err
    assert f"{tmp_path / 'new' / 'figs'}: No space left on device" in err
    assert listing(tmp_path) == before


@pytest.mark.slow  # recorded_bag
def test_report_failing_half_way_keeps_an_existing_dir_as_it_was(
    tmp_path, capsys, monkeypatch, recorded_bag
):
    from wheelarm_tools import report, report_cli

    monkeypatch.setattr(report, "write_text_atomic", lambda *a: (_ for _ in ()).throw(
        PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "out" / "summary.json"))
    ))  # fmt: skip
    out_with()(tmp_path)
    before = listing(tmp_path)
    assert report_cli.main([str(recorded_bag), "-o", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err == f"report: error: {tmp_path / 'out' / 'summary.json'}: Permission denied\n"
    assert listing(tmp_path) == before  # the figure written before was removed


# -- what works: an existing directory, --force, and the main job's run directory --------


def test_an_existing_out_dir_is_fine_and_force_replaces_only_the_outputs(tmp_path, in_process):
    out_with()(tmp_path)
    args = ["simulate", "--duration", "0.1", "--out", "out"]
    # 0.1 s: the run is written, and its exit code says it did not end upright
    assert in_process("wheelarm", args, tmp_path).returncode == NOT_UPRIGHT
    npz = tmp_path / "out" / SIMULATE_NPZ
    first = npz.stat().st_mtime_ns
    proc = in_process("wheelarm", args, tmp_path)
    assert_one_line_error(proc, "wheelarm")
    assert npz.stat().st_mtime_ns == first
    assert in_process("wheelarm", [*args, "--force"], tmp_path).returncode == NOT_UPRIGHT
    assert npz.stat().st_mtime_ns != first
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["notes.txt", SIMULATE_NPZ]


@pytest.mark.slow  # recorded_bag
def test_report_force_replaces_an_old_report(tmp_path, recorded_bag, in_process):
    out_with("summary.json")(tmp_path)
    proc = in_process("report", [str(recorded_bag), "-o", "out", "--force"], tmp_path)
    assert proc.returncode == 0, proc.stderr.decode()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "notes.txt", "summary.json", "summary.md", "transformation.png",
    ]  # fmt: skip
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["samples"] > 100


@pytest.mark.slow  # recorded_bag
def test_report_start_end_window_the_figure_and_the_summary_covers_the_run(
    tmp_path, recorded_bag, in_process
):
    proc = in_process(
        "report", [str(recorded_bag), "-o", "w", "--start", "0.5", "--end", "1.5"], tmp_path
    )
    assert proc.returncode == 0, proc.stderr.decode()
    whole = json.loads((tmp_path / "w" / "summary.json").read_text())
    assert whole["figure_window_s"] == [0.5, 1.5]
    assert whole["duration_s"] > 1.9  # the summary: the whole 2 s run, not the window
    assert in_process("report", [str(recorded_bag), "-o", "d"], tmp_path).returncode == 0
    default = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert default["figure_window_s"][0] == 0.0
    assert {k: v for k, v in default.items() if k not in ("bag", "figure_window_s")} == {
        k: v for k, v in whole.items() if k not in ("bag", "figure_window_s")
    }


@pytest.mark.slow  # recorded_bag
@pytest.mark.parametrize(
    "args, why",
    [
        (["--start", "100"], "--start 100: outside the run, which lasts "),
        (["--start", "100", "--end", "200"], "2 problems: --start 100: outside the run"),
        (["--start", "1.0", "--end", "1.005"], "fewer than two control periods"),
    ],
)
def test_report_a_window_outside_the_run_is_one_line(tmp_path, recorded_bag, args, why, in_process):
    proc = in_process("report", [str(recorded_bag), "-o", "out", *args], tmp_path)
    line = assert_one_line_error(proc, "report")
    assert why in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # recorded_bag
def test_rerun_prints_a_few_lines_and_json_only_when_asked(tmp_path, recorded_bag, in_process):
    proc = in_process("rerun", [str(recorded_bag), "--set", "lambda1=3", "--closed-loop"], tmp_path)
    assert proc.returncode == 0, proc.stderr.decode()
    lines = proc.stdout.decode().splitlines()
    assert 4 <= len(lines) <= 7, lines
    assert lines[0].startswith("deterministic: yes (recorded sensors -> commands: max |du| ")
    assert lines[1].startswith("switch to LQR: recorded ")
    assert lines[2].startswith("what-if lambda1=3 (open loop, along the recorded trajectory)")
    assert lines[-1] == "(--json prints every number)"
    proc = in_process("rerun", [str(recorded_bag), "--json"], tmp_path)
    assert proc.returncode == 0 and proc.stdout.count(b"\n") == 1, proc.stdout
    assert json.loads(proc.stdout)["deterministic"] is True


@pytest.mark.slow  # recorded_bag
def test_rerun_set_reads_1e4_as_the_number_yaml_1_2_makes_it(tmp_path, recorded_bag, in_process):
    proc = in_process("rerun", [str(recorded_bag), "--set", "c=1e4", "--json"], tmp_path)
    assert proc.returncode == 0, proc.stderr.decode()
    assert json.loads(proc.stdout)["what_if"]["changes"] == {"c": 10000.0}


@pytest.mark.slow  # recorded_bag
def test_the_run_directory_holds_what_the_readme_says(recorded_bag):
    run = recorded_bag.parent
    assert sorted(p.name for p in run.iterdir()) == [
        "bag", "logs", "params", "recorder_status.json", "run.json", "simulator.json",
        "summary.json", "summary.md", "transformation.png",
    ]  # fmt: skip
    assert sorted(p.name for p in (run / "logs").iterdir()) == [
        "controller.log", "estimate_markers.log", "recorder.log", "simulator.log",
    ]  # fmt: skip
    assert sorted(p.name for p in (run / "params").iterdir()) == [
        "controller.yaml", "fastdds_profile.xml", "robot.yaml", "simulator.yaml",
    ]  # fmt: skip
    assert (run / "params" / "fastdds_profile.xml").read_text() == QUICK_START_PROFILE


@pytest.mark.slow  # the main job's processes
def test_demo_interrupted_stops_its_processes_and_leaves_nothing(tmp_path):
    runs = tmp_path / "runs"
    proc = subprocess.Popen(
        [str(TOOLS["demo"]), "--duration-s", "300", "--runs-dir", str(runs)],
        cwd=tmp_path, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not list(runs.glob("*/logs/controller.log")) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert list(runs.glob("*/logs/controller.log")), "the demo never started"
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err.decode()
    assert err.decode() == "demo: error: interrupted\n"
    assert out == b""
    assert not runs.exists()


@pytest.fixture
def interrupts():
    """A fresh Interrupts installed for the test; the old handlers come back after it."""
    from wheelarm_bag.tool import Interrupts

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    it = Interrupts()
    it.install()
    try:
        yield it
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def test_a_stop_signal_is_held_back_to_the_end_of_the_block(interrupts):
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)  # the handler raises at once; never reached
    done = []
    with pytest.raises(KeyboardInterrupt), interrupts.held():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        done.append("after the signal")
    assert done == ["after the signal"]
    with interrupts.held():  # nothing pending any more
        done.append("again")
    assert done == ["after the signal", "again"]


def test_a_stop_signal_while_the_demo_starts_a_child_still_stops_that_child(
    interrupts, tmp_path, monkeypatch
):
    """SIGTERM inside Popen (found: an orphaned controller after the interrupted demo)."""
    from conftest import CONFIG_DIR
    from wheelarm_tools import demo

    monkeypatch.setattr(demo, "INTERRUPTS", interrupts)
    started: list[subprocess.Popen] = []
    real_popen = subprocess.Popen

    def popen_then_signal(*args, **kwargs):
        proc = real_popen(*args, **kwargs)
        started.append(proc)
        os.kill(os.getpid(), signal.SIGTERM)  # handled before this Popen returns
        time.sleep(0.05)
        return proc

    monkeypatch.setattr(demo.subprocess, "Popen", popen_then_signal)
    sources = {name: CONFIG_DIR / name for name in demo.PARAM_FILES}
    (tmp_path / "run").mkdir()
    try:
        with pytest.raises(KeyboardInterrupt):
            demo._run(tmp_path / "run", sources, 1.0, next_domain_id(), 10.0)
        assert len(started) == 1  # the recorder; nothing after the signal
        assert started[0].returncode is not None, "the child started under the signal runs on"
    finally:
        for proc in started:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.mark.slow  # the main job's processes
def test_demo_keep_failed_keeps_the_run_directory_and_names_it(tmp_path):
    config_dir(simulator=config_with("simulator.yaml", "physics_rate_hz", "-5.0"))(tmp_path)
    args = ["--config-dir", "cfg", "--runs-dir", "runs", "--keep-failed", "--timeout-s", "30"]
    proc = run_tool("demo", args, tmp_path)
    line = assert_one_line_error(proc, "demo")
    (run,) = (tmp_path / "runs").iterdir()
    assert f"(run directory kept: runs/{run.name})" in line, line
    assert "physics_rate_hz" in (run / "logs" / "simulator.log").read_text()
