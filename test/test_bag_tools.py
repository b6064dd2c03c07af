"""The bag tools as a user runs them (executables in lib/wheelarm_bag/, as subprocesses):
every bad input is one line on stderr, a non-zero exit, no traceback, nothing left behind.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from bag_helpers import (
    BAD_INPUTS,
    a_dir,
    a_file,
    empty_dir,
    env,
    good_bag,
    missing,
    params_bad_yaml,
    params_binary,
    params_missing,
    params_not_a_mapping,
    random_metadata_with_storage,
    snapshot,
    under_a_file,
)

LIB = Path(sys.prefix) / "lib" / "wheelarm_bag"


Case = tuple[str, Callable[[Path], Path] | None, list[str]]  # tool, input builder, args

CASES: dict[str, Case] = {
    **{f"player-{f.__name__}": ("player", f, ["{}"]) for f in BAD_INPUTS},
    "player-random_metadata_with_storage": ("player", random_metadata_with_storage, ["{}"]),
    "player-two-clocks": ("player", good_bag, ["{}", "--clock", "--include-clock"]),
    "player-clock-and-recorded-clock": ("player", good_bag, ["{}", "--clock", "-t", "/clock"]),
    "player-rate-0": ("player", good_bag, ["{}", "--rate", "0"]),
    "player-unknown-topic": ("player", good_bag, ["{}", "--topics", "nope"]),
    "player-unknown-option": ("player", good_bag, ["{}", "--bogus"]),
    "player-bad-ros-args": ("player", good_bag, ["{}", "--ros-args", "-p"]),
    **{f"recover-{f.__name__}": ("recover", f, ["{}"]) for f in BAD_INPUTS},
    "recover-no-argument": ("recover", None, []),
    "recorder-bad-storage": ("recorder", missing, ["-o", "{}", "-s", "rosbag1"]),
    "recorder-bad-default-topic": ("recorder", missing, ["-o", "{}", "-t", "nope"]),
    "recorder-bad-type": ("recorder", missing, ["-o", "{}", "-t", "x:pkg/msg/Nope"]),
    "recorder-bad-topic-name": (  # fails after the bag directory was made: it is removed
        "recorder", missing, ["-o", "{}", "-t", "bad name:std_msgs/msg/String"]
    ),
    "recorder-bad-split-period": ("recorder", missing, ["-o", "{}", "--split-period-s", "0"]),
    "recorder-bad-flush-period": ("recorder", missing, ["-o", "{}", "--flush-period-s", "x"]),
    **{
        f"recorder-{opt.strip('-')}-{value}": ("recorder", missing, ["-o", "{}", opt, value])
        for opt in ("--flush-period-s", "--drain-idle-s")
        for value in ("1e308", "nan", "inf", "-1", "0", "61")
    },
    "recorder-missing-params-file": (
        "recorder", params_missing, ["-o", "bag", "--params-file", "{}"]
    ),
    "recorder-out-is-a-file": ("recorder", a_file, ["-o", "{}"]),
    "recorder-out-is-a-dir": ("recorder", a_dir, ["-o", "{}"]),
    "recorder-out-is-a-bag": ("recorder", good_bag, ["-o", "{}"]),
    "recorder-out-is-an-empty-dir": ("recorder", empty_dir, ["-o", "{}"]),
    "recorder-force-on-a-non-bag-dir": ("recorder", a_dir, ["-o", "{}", "--force"]),
    "recorder-out-under-a-file": ("recorder", under_a_file, ["-o", "{}"]),
    "recorder-bad-ros-args": ("recorder", missing, ["-o", "{}", "--ros-args", "-r", "__node:=1x"]),
}  # fmt: skip


def run_tool(tool: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LIB / tool), *args], cwd=cwd, env=env(), capture_output=True, timeout=60
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, tool: str) -> str:
    err = proc.stderr.decode(errors="replace")
    assert proc.returncode != 0, (proc.returncode, err)
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{tool}: error: "), err
    return lines[0]


#: One case per executable through its real exit path (a fresh interpreter, sys.exit): a
#: usage error for the player, refused inputs for the others. The rest run in process
#: through each tool's main(argv), which is what the executable calls.
EXIT_PATH = ["player-unknown-option", "recorder-bad-storage", "recover-no-argument"]


def check_case(case: str, run: Callable, d: Path) -> Any:
    """Run ``case`` in directory d with ``run(tool, args, cwd)``: one error line, nothing
    on stdout, nothing made, removed or changed in d. Returns what ran."""
    tool, build, args = CASES[case]
    path = build(d) if build is not None else None
    before = snapshot(d)
    proc = run(tool, [a.format(path) for a in args], d)
    line = assert_one_line_error(proc, tool)
    assert proc.stdout == b"", proc.stdout
    assert snapshot(d) == before, line
    return proc


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_nonzero_and_leaves_nothing(case, in_process, tmp_path):
    check_case(case, in_process, tmp_path)


@pytest.mark.parametrize("case", EXIT_PATH)
def test_the_executable_exits_with_the_code_and_the_line_of_its_main(case, in_process, tmp_path):
    (tmp_path / "exe").mkdir()
    (tmp_path / "main").mkdir()
    proc = check_case(case, run_tool, tmp_path / "exe")
    ran = check_case(case, in_process, tmp_path / "main")
    assert (proc.returncode, proc.stderr) == (ran.returncode, ran.stderr)


@pytest.mark.parametrize(
    ("build", "why"),
    [
        (params_binary, "not a text (UTF-8 YAML) file"),
        (params_bad_yaml, "invalid YAML at line 3, column 1: "),
        (params_not_a_mapping, "expected a ROS parameter file (a YAML mapping)"),
    ],
)
def test_the_recorder_names_the_params_file_it_refuses_and_why(build, why, in_process, tmp_path):
    """The demo refused these files and the recorder kept them in the bag, where rerun and
    report then failed on them: now the recorder refuses them too, before the bag."""
    path = build(tmp_path)
    before = snapshot(tmp_path)
    # a recorder that took the file would record until stopped: stopped here, it fails
    guard = threading.Timer(30.0, signal.raise_signal, (signal.SIGINT,))
    guard.start()
    try:
        proc = in_process("recorder", ["-o", "bag", "--params-file", str(path)], tmp_path)
    finally:
        guard.cancel()
    line = assert_one_line_error(proc, "recorder")
    assert line.startswith(f"recorder: error: {path}: {why}"), line
    assert snapshot(tmp_path) == before


@pytest.fixture
def read_only_dir(tmp_path):
    """A read-only file system (root ignores directory permissions): a ro tmpfs."""
    mnt = tmp_path / "ro"
    mnt.mkdir()
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k,ro", "tmpfs", str(mnt)], capture_output=True
    )
    if proc.returncode != 0:
        if os.geteuid() == 0:
            pytest.skip(f"cannot mount a read-only tmpfs: {proc.stderr.decode().strip()}")
        mnt.chmod(0o555)  # not root: permissions do it
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False, capture_output=True)
        mnt.chmod(0o755)


def test_recorder_into_a_read_only_directory(read_only_dir, tmp_path):
    before = snapshot(tmp_path)
    proc = run_tool("recorder", ["-o", str(read_only_dir / "bag")], tmp_path)
    line = assert_one_line_error(proc, "recorder")
    assert "Read-only file system" in line or "Permission denied" in line
    assert snapshot(tmp_path) == before


def start(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [str(LIB / "recorder"), *args], cwd=cwd, env=env(),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip


def stop(proc: subprocess.Popen) -> tuple[int, str]:
    proc.send_signal(signal.SIGINT)
    try:
        rc = proc.wait(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    return rc, proc.stderr.read().decode()


def wait_recording(status: Path, timeout_s: float = 30.0) -> None:
    """Until the recorder runs (it writes its status file from its timer)."""
    deadline = time.monotonic() + timeout_s
    while not status.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert status.exists()


def test_a_failed_start_leaves_nothing_so_a_retry_works(tmp_path):
    bag = tmp_path / "bag"
    proc = run_tool("recorder", ["-o", str(bag), "-t", "bad name:std_msgs/msg/String"], tmp_path)
    assert "bad name" in assert_one_line_error(proc, "recorder")
    assert not bag.exists()  # the half-made bag was removed
    status = tmp_path / "status.json"
    proc = start(["-o", str(bag), "--status-file", str(status)], tmp_path)
    wait_recording(status)
    rc, err = stop(proc)
    assert rc == 0, err
    assert (bag / "metadata.yaml").is_file()


@pytest.mark.parametrize("old", [good_bag, a_file, empty_dir])
def test_force_replaces_an_old_bag_a_file_or_an_empty_dir(tmp_path, old):
    out = old(tmp_path)
    status = tmp_path / "status.json"
    proc = start(["-o", str(out), "--force", "--status-file", str(status)], tmp_path)
    wait_recording(status)
    rc, err = stop(proc)
    assert rc == 0, err
    assert {p.name for p in out.iterdir()} == {"metadata.yaml", f"{out.name}_0.mcap"}
    assert [p.name for p in tmp_path.iterdir() if "replaced" in p.name] == []


# -- rerun --set: the values ---------------------------------------------------------------


@pytest.mark.parametrize(
    "item, value",
    [
        ("c=1e4", 10000.0),  # YAML 1.1 (PyYAML) would give the string "1e4"
        ("c=1E+2", 100.0),
        ("k1=-2.5e-1", -0.25),
        ("lambda1=3", 3),
        ("c=.inf", math.inf),
        ("q_lq=[1e4, 8, 3, 5, 1, 1]", [10000.0, 8, 3, 5, 1, 1]),
        ("switch_enabled=false", False),
        ("level1_law=robust", "robust"),
    ],
)
def test_rerun_set_values_are_yaml_with_yaml_1_2_numbers(item, value):
    from wheelarm_bag.rerun import parse_set

    ((key, got),) = parse_set([item]).items()
    assert key == item.partition("=")[0]
    assert got == value and type(got) is type(value)


def test_rerun_set_suggests_the_nearest_parameter():
    from wheelarm_bag.errors import BagError
    from wheelarm_bag.rerun import parse_set

    with pytest.raises(
        BagError, match=r"'lamda1' is not a controller parameter; did you mean 'lambda1'\?"
    ):
        parse_set(["lamda1=3"])
    with pytest.raises(BagError, match="did you mean 'switch_q3_deg'"):
        parse_set(["switch_q3=5"])
