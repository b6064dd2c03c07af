"""The quick-discovery Fast DDS profile (wheelarm_tools.dds): written and named only where
it has a say, and loaded by Fast DDS without a parser error."""

from __future__ import annotations

import os
import subprocess
import sys

from wheelarm_tools.dds import (
    PROFILES_VARIABLE,
    QUICK_START_PROFILE,
    quick_discovery_env,
    this_process_too,
)

NODE = "import rclpy; rclpy.init(); rclpy.create_node('probe').destroy_node(); rclpy.shutdown()"


def test_the_profile_is_written_and_named_where_fast_dds_is_the_rmw(tmp_path):
    for rmw in ({}, {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}):
        env = dict(rmw)
        path = quick_discovery_env(env, tmp_path)
        assert path == tmp_path / "fastdds_profile.xml"
        assert env[PROFILES_VARIABLE] == str(path)
        assert path.read_text() == QUICK_START_PROFILE


def test_a_profile_of_the_users_or_another_rmw_is_left_alone(tmp_path):
    for env in (
        {PROFILES_VARIABLE: "/etc/mine.xml"},
        {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
    ):
        before = dict(env)
        assert quick_discovery_env(env, tmp_path) is None
        assert env == before
    assert list(tmp_path.iterdir()) == []


def _node_output(env: dict[str, str]) -> str:
    """What a process that makes one node prints (Fast DDS 2 logs its errors to stdout)."""
    proc = subprocess.run(
        [sys.executable, "-c", NODE], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout + proc.stderr


def test_fast_dds_parses_the_profile(tmp_path, ros_env):
    env = ros_env(0)
    env.pop(PROFILES_VARIABLE, None)
    env.pop("RMW_IMPLEMENTATION", None)
    quick_discovery_env(env, tmp_path)
    assert "XMLPARSER" not in _node_output(env)
    # a wrong element in the same place is reported: the check above can see a bad file
    bad = tmp_path / "bad.xml"
    bad.write_text(QUICK_START_PROFILE.replace("count>", "cont>"))
    env[PROFILES_VARIABLE] = str(bad)
    assert "XMLPARSER" in _node_output(env)


def test_the_main_jobs_own_client_reads_the_profile_it_names_and_puts_the_variable_back(
    tmp_path, ros_env
):
    """this_process_too: Fast DDS reads the named file for a participant made in the block
    (a bad file shows it: its parser error), and the variable is unset again after it."""
    bad = tmp_path / "bad.xml"
    bad.write_text(QUICK_START_PROFILE.replace("count>", "cont>"))
    env = ros_env(0)
    env.pop(PROFILES_VARIABLE, None)
    env.pop("RMW_IMPLEMENTATION", None)
    code = (
        "import os, rclpy; from wheelarm_tools.dds import this_process_too\n"
        f"with this_process_too({{{PROFILES_VARIABLE!r}: {str(bad)!r}}}):\n"
        f"    {NODE}\n"
        f"print('after:', os.environ.get({PROFILES_VARIABLE!r}))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "XMLPARSER" in proc.stdout + proc.stderr
    assert "after: None" in proc.stdout


def test_a_profile_this_process_names_already_is_kept(monkeypatch):
    monkeypatch.setenv(PROFILES_VARIABLE, "/etc/mine.xml")
    with this_process_too({PROFILES_VARIABLE: "/tmp/run/fastdds_profile.xml"}):
        assert os.environ[PROFILES_VARIABLE] == "/etc/mine.xml"
    monkeypatch.delenv(PROFILES_VARIABLE)
    with this_process_too({}):  # the children got none (another RMW): nor does this one
        assert PROFILES_VARIABLE not in os.environ
