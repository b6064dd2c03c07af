"""The workspace as ROS 2 sees it: packages in the ament index, executables where
`ros2 run` looks, and the stack's own interfaces over real Fast DDS."""

from __future__ import annotations

import ast
import importlib.metadata
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import REPO_ROOT

PACKAGES = sorted(p.parent.name for p in (REPO_ROOT / "src").glob("*/package.xml"))
PYTHON_PACKAGES = sorted(p.parent.name for p in (REPO_ROOT / "src").glob("*/setup.py"))


def console_scripts() -> list[tuple[str, str]]:
    """(package, executable) for every console script the Python packages declare."""
    found = []
    for pkg in PYTHON_PACKAGES:
        dist = importlib.metadata.distribution(pkg)
        found += [(pkg, ep.name) for ep in dist.entry_points if ep.group == "console_scripts"]
    return found


def test_every_package_is_format_3_with_a_build_type() -> None:
    assert {"wheelarm_msgs", "wheelarm_control", "wheelarm_sim"} <= set(PACKAGES)
    assert {"wheelarm_bag", "wheelarm_tools"} <= set(PACKAGES)
    for pkg in PACKAGES:
        root = ET.parse(REPO_ROOT / "src" / pkg / "package.xml").getroot()
        assert root.get("format") == "3", pkg
        assert root.findtext("name") == pkg
        assert root.findtext("export/build_type") in {"ament_cmake", "ament_python"}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_is_in_the_ament_index(pkg: str) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    prefix = Path(get_package_prefix(pkg))
    assert (prefix / "share/ament_index/resource_index/packages" / pkg).is_file()
    assert (Path(get_package_share_directory(pkg)) / "package.xml").is_file()


def test_python_packages_declare_console_scripts() -> None:
    names = {exe for _, exe in console_scripts()}
    assert {"wheelarm", "simulator"} <= names


def test_console_scripts_are_in_their_packages() -> None:
    # the commands that make figures or run studies live in the package on top
    found = set(console_scripts())
    assert {
        ("wheelarm_tools", "wheelarm"),
        ("wheelarm_tools", "report"),
        ("wheelarm_tools", "demo"),
        ("wheelarm_control", "controller"),
        ("wheelarm_sim", "simulator"),
        ("wheelarm_bag", "recorder"),
        ("wheelarm_bag", "player"),
        ("wheelarm_bag", "rerun"),
        ("wheelarm_bag", "recover"),
    } <= found
    moved = {"wheelarm", "report", "demo"}
    assert {(p, e) for p, e in found if e in moved} == {("wheelarm_tools", e) for e in moved}


@pytest.mark.parametrize("pkg", PYTHON_PACKAGES)
def test_lib_dir_holds_only_declared_executables(pkg: str) -> None:
    # (a script left behind by a package that no longer declares it fails on start)
    from ament_index_python.packages import get_package_prefix

    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    lib = Path(get_package_prefix(pkg)) / "lib" / pkg
    declared = {exe for p, exe in console_scripts() if p == pkg}
    assert {f.name for f in lib.iterdir() if f.is_file()} == declared


# The packages depend one way: msgs < control < sim < bag < tools. Each may import only
# the wheelarm packages listed here (besides itself), anywhere in its modules.
ALLOWED_IMPORTS = {
    "wheelarm_control": {"wheelarm_msgs"},
    "wheelarm_sim": {"wheelarm_msgs", "wheelarm_control"},
    "wheelarm_bag": {"wheelarm_msgs", "wheelarm_control", "wheelarm_sim"},
    "wheelarm_tools": {"wheelarm_msgs", "wheelarm_control", "wheelarm_sim", "wheelarm_bag"},
}


def imported_top_levels(pkg: str) -> dict[str, set[str]]:
    """Top-level module -> the files of ``pkg`` importing it (absolute imports, any depth)."""
    found: dict[str, set[str]] = {}
    for path in sorted((REPO_ROOT / "src" / pkg / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], set()).add(path.name)
    return found


def exec_depends(pkg: str) -> set[str]:
    root = ET.parse(REPO_ROOT / "src" / pkg / "package.xml").getroot()
    return {e.text.strip() for e in root.iter("exec_depend") if e.text}


def test_every_python_package_has_a_place_in_the_dependency_order() -> None:
    assert set(PYTHON_PACKAGES) == set(ALLOWED_IMPORTS)


@pytest.mark.parametrize("pkg", sorted(ALLOWED_IMPORTS))
def test_packages_import_only_the_packages_below_them(pkg: str) -> None:
    imported = imported_top_levels(pkg)
    wheelarm = {m for m in imported if m.startswith("wheelarm_") and m != pkg}
    upward = wheelarm - ALLOWED_IMPORTS[pkg]
    assert not upward, {m: sorted(imported[m]) for m in upward}


@pytest.mark.parametrize("pkg", sorted(ALLOWED_IMPORTS))
def test_package_xml_declares_the_wheelarm_packages_it_imports(pkg: str) -> None:
    imported = {m for m in imported_top_levels(pkg) if m.startswith("wheelarm_") and m != pkg}
    deps = exec_depends(pkg)
    assert imported <= deps, sorted(imported - deps)
    assert {d for d in deps if d.startswith("wheelarm_")} <= ALLOWED_IMPORTS[pkg]


def test_tools_depend_on_the_whole_stack_and_matplotlib_only_where_imported() -> None:
    assert {"wheelarm_control", "wheelarm_sim", "wheelarm_bag"} <= exec_depends("wheelarm_tools")
    for pkg in ALLOWED_IMPORTS:
        uses = "matplotlib" in imported_top_levels(pkg)
        assert uses == ("python3-matplotlib" in exec_depends(pkg)), pkg
    assert "matplotlib" not in imported_top_levels("wheelarm_control")


@pytest.mark.parametrize(("pkg", "exe"), console_scripts())
def test_ros2_run_finds_the_executable(pkg: str, exe: str) -> None:
    # `ros2 run PKG EXE` resolves get_package_prefix(PKG)/lib/PKG/EXE and runs it.
    from ament_index_python.packages import get_package_prefix

    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
    assert path.is_file(), path
    assert os.access(path, os.X_OK), path
    shebang = path.read_text().splitlines()[0]
    assert shebang.startswith("#!") and "python" in shebang


# The node executables take --ros-args, not --help; every other tool has an argparse CLI.
NODE_EXECUTABLES = {"controller", "simulator"}


@pytest.mark.parametrize(
    ("pkg", "exe"), [(p, e) for p, e in console_scripts() if e not in NODE_EXECUTABLES]
)
def test_tool_help_runs_from_lib_dir(pkg: str, exe: str) -> None:
    from ament_index_python.packages import get_package_prefix

    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
    done = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "usage" in done.stdout.lower()


def test_message_definitions_carry_units_and_modes() -> None:
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    assert [MotorCommand.MODE_IDLE, MotorCommand.MODE_SMC, MotorCommand.MODE_LQR] == [0, 1, 2]
    assert MotorCommand.MODE_FAULT == ControllerState.MODE_FAULT == 3
    fields = ControllerState.get_fields_and_field_types()
    for name in (
        "q_rad",
        "dq_rad_s",
        "theta_g_rad",
        "s1",
        "s2",
        "det_b",
        "saturated",
        "compute_time_s",
        "fault_reason",
    ):
        assert name in fields


def test_motor_command_crosses_fast_dds_intact(ros) -> None:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from wheelarm_msgs.msg import MotorCommand

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    talker = ros.add(Node("talker", context=ros.context))
    listener = ros.add(Node("listener", context=ros.context))
    received: list[MotorCommand] = []
    listener.create_subscription(MotorCommand, "motor_command", received.append, qos)
    pub = talker.create_publisher(MotorCommand, "motor_command", qos)
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 10.0, "the listener to match")

    sent = MotorCommand()
    sent.header.stamp.sec = 1234
    sent.header.stamp.nanosec = 567_890_123
    sent.header.frame_id = "base_link"
    sent.arm_current_a = -3.25
    sent.wheel_current_a = math.pi
    sent.mode = MotorCommand.MODE_LQR
    pub.publish(sent)
    ros.wait_for(lambda: len(received) >= 1, 10.0, "the MotorCommand to arrive")
    assert len(received) == 1
    got = received[0]
    assert got is not sent
    assert got == sent  # rosidl messages compare field by field
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1234, 567_890_123)
    assert got.header.frame_id == "base_link"
    assert got.arm_current_a == -3.25 and got.wheel_current_a == math.pi
    assert got.mode == MotorCommand.MODE_LQR
