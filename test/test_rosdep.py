"""Every dependency key of the package.xml files resolves with rosdep on Ubuntu 24.04 /
Jazzy (``rosdep install --from-paths src --ignore-src -y``), and every module the
packages import comes from a declared key.

rosdep resolves a key from two places: the rosdistro index (a ROS package released
into Jazzy: ``jazzy/distribution.yaml``) and the rosdep database (``rosdep/base.yaml``,
``rosdep/python.yaml``). :data:`KEYS` says where each key used here is defined, read
from github.com/ros/rosdistro at the commit below; a key in no list fails the test.
Re-check with the real tool (see docs/INSTALL.md, "Building on a normal ROS 2 Jazzy
install"):
``rosdep resolve --os=ubuntu:noble --rosdistro=jazzy <key>``.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import REPO_ROOT

#: The rosdistro commit the definitions below were read from (2026-08-22).
ROSDISTRO_COMMIT = "8468e88ccd523427f9131e39d2af0938f1c298b2"

#: Dependency tags of package.xml format 3 whose content is a rosdep key.
DEPEND_TAGS = (
    "depend",
    "build_depend",
    "build_export_depend",
    "buildtool_depend",
    "buildtool_export_depend",
    "exec_depend",
    "test_depend",
    "doc_depend",
)

_DIST = "jazzy/distribution.yaml"
_PY = "rosdep/python.yaml"
#: The project's own rosdep source file, for the keys rosdistro lacks.
_OWN = "rosdep/wheelarm.yaml"

#: key -> (where rosdistro defines it, what it resolves to on Ubuntu 24.04 / Jazzy).
KEYS: dict[str, tuple[str, str]] = {
    # ROS packages released into Jazzy (repository, release version at the commit)
    "ament_cmake": (f"{_DIST}: repository ament_cmake 2.5.6-2", "apt ros-jazzy-ament-cmake"),
    "ament_index_python": (
        f"{_DIST}: repository ament_index 1.8.4-1",
        "apt ros-jazzy-ament-index-python",
    ),
    "rclpy": (f"{_DIST}: repository rclpy 7.1.11-1", "apt ros-jazzy-rclpy"),
    "rcl_interfaces": (
        f"{_DIST}: repository rcl_interfaces 2.0.4-1",
        "apt ros-jazzy-rcl-interfaces",
    ),
    "lifecycle_msgs": (
        f"{_DIST}: repository rcl_interfaces 2.0.4-1",
        "apt ros-jazzy-lifecycle-msgs",
    ),
    "rosgraph_msgs": (
        f"{_DIST}: repository rcl_interfaces 2.0.4-1",
        "apt ros-jazzy-rosgraph-msgs",
    ),
    "std_msgs": (f"{_DIST}: repository common_interfaces 5.3.8-1", "apt ros-jazzy-std-msgs"),
    "sensor_msgs": (
        f"{_DIST}: repository common_interfaces 5.3.8-1",
        "apt ros-jazzy-sensor-msgs",
    ),
    "diagnostic_msgs": (
        f"{_DIST}: repository common_interfaces 5.3.8-1",
        "apt ros-jazzy-diagnostic-msgs",
    ),
    "std_srvs": (f"{_DIST}: repository common_interfaces 5.3.8-1", "apt ros-jazzy-std-srvs"),
    "geometry_msgs": (
        f"{_DIST}: repository common_interfaces 5.3.8-1",
        "apt ros-jazzy-geometry-msgs",
    ),
    "visualization_msgs": (
        f"{_DIST}: repository common_interfaces 5.3.8-1",
        "apt ros-jazzy-visualization-msgs",
    ),
    "rosidl_default_generators": (
        f"{_DIST}: repository rosidl_defaults 1.6.1-1",
        "apt ros-jazzy-rosidl-default-generators",
    ),
    "rosidl_default_runtime": (
        f"{_DIST}: repository rosidl_defaults 1.6.1-1",
        "apt ros-jazzy-rosidl-default-runtime",
    ),
    # the rosdep database
    "python3-numba": (f"{_PY}:5920", "apt python3-numba"),
    "python3-numpy": (f"{_PY}:5923", "apt python3-numpy"),
    "python3-scipy": (f"{_PY}:8194", "apt python3-scipy"),
    "python3-yaml": (f"{_PY}:9553", "apt python3-yaml"),
    "python3-matplotlib": (f"{_PY}:5437", "apt python3-matplotlib"),
    "python3-pytest": (f"{_PY}:7446", "apt python3-pytest"),
    "python3-rosbags-pip": (f"{_PY}:7996", "pip rosbags"),
    "mcap-ros2-support": (f"{_PY}:328", "pip mcap-ros2-support (which requires mcap)"),
    "python3-mujoco-pip": (f"{_PY}:5708", "pip mujoco"),
    "casadi-pip": (f"{_PY}:149", "pip casadi"),
    "python3-pil": (f"{_PY}:6405", "apt python3-pil"),
    "ffmpeg": ("rosdep/base.yaml:1152", "apt ffmpeg (the run's MP4; without it a GIF)"),
    # this project's rosdep source (rosdistro has no key for foxglove-sdk)
    "python3-foxglove-sdk-pip": (f"{_OWN}: (docs/FOXGLOVE.md)", "pip foxglove-sdk"),
}

#: Keys that are no longer used because rosdistro does not define them (the old names).
UNDEFINED = ("python3-rosbags", "python3-mcap", "python3-mcap-ros2-support")

PACKAGES = sorted(p.parent.name for p in (REPO_ROOT / "src").glob("*/package.xml"))

#: Imported top-level module -> the key that provides it (ROS Python packages: their name).
MODULE_KEYS = {
    "numpy": "python3-numpy",
    "numba": "python3-numba",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "rosbags": "python3-rosbags-pip",
    "mcap": "mcap-ros2-support",
    "mujoco": "python3-mujoco-pip",
    "casadi": "casadi-pip",
    "PIL": "python3-pil",
    "foxglove": "python3-foxglove-sdk-pip",
}
#: Imported only where a feature is asked for, with an error naming what to install.
OPTIONAL_MODULES = {
    "distributed": "wheelarm robustness --engine dask (dask[distributed])",
    # the pinned wheel bundles ffmpeg; a rosdep install has the ffmpeg key's executable
    "imageio_ffmpeg": "the run's video as MP4 (else ffmpeg on the PATH, else a GIF)",
}


def dependency_keys(pkg: str | Path) -> dict[str, set[str]]:
    """key -> the dependency tags naming it in src/<pkg>/package.xml (or a package.xml)."""
    path = pkg if isinstance(pkg, Path) else REPO_ROOT / "src" / pkg / "package.xml"
    root = ET.parse(path).getroot()
    out: dict[str, set[str]] = {}
    for tag in DEPEND_TAGS:
        for e in root.iter(tag):
            out.setdefault((e.text or "").strip(), set()).add(tag)
    return out


def test_the_packages_are_found():
    assert {"wheelarm_msgs", "wheelarm_control", "wheelarm_sim", "wheelarm_bag"} <= set(PACKAGES)


def undefined_keys(pkg: str | Path) -> dict[str, list[str]]:
    """The keys of a package.xml in no list (the workspace's own packages are skipped by
    ``--ignore-src``), with the tags naming them."""
    return {
        key: sorted(tags)
        for key, tags in dependency_keys(pkg).items()
        if key not in KEYS and key not in PACKAGES
    }


def test_a_key_in_no_list_is_caught(tmp_path):
    xml = tmp_path / "package.xml"
    xml.write_text(
        '<package format="3"><name>x</name><exec_depend>rclpy</exec_depend>'
        "<exec_depend>python3-rosbags</exec_depend><test_depend>wheelarm_msgs</test_depend>"
        "<depend>no_such_key</depend></package>"
    )
    assert undefined_keys(xml) == {"python3-rosbags": ["exec_depend"], "no_such_key": ["depend"]}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_dependency_key_is_defined(pkg):
    unknown = undefined_keys(pkg)
    assert not unknown, (
        f"{pkg}/package.xml: keys rosdep may not resolve (add each to KEYS with where "
        f"rosdistro defines it, or use a key it does define): {unknown}"
    )
    assert not set(dependency_keys(pkg)) & set(UNDEFINED)


def test_every_listed_key_is_used():
    used = set().union(*(dependency_keys(p) for p in PACKAGES))
    assert set(KEYS) <= used, sorted(set(KEYS) - used)


def test_the_own_rosdep_source_defines_its_keys_as_pip_packages_pinned_in_requirements():
    """Every key KEYS places in rosdep/wheelarm.yaml is there, for debian and ubuntu, as a
    pip package that requirements/requirements.txt pins; docs/FOXGLOVE.md gives the line
    that makes rosdep read the file."""
    import yaml

    own = yaml.safe_load((REPO_ROOT / _OWN).read_text(encoding="utf-8"))
    keys = [k for k, (where, _) in KEYS.items() if where.startswith(_OWN)]
    assert keys and sorted(own) == sorted(keys)
    pins = {
        line.split("==")[0].strip()
        for line in (REPO_ROOT / "requirements" / "requirements.txt").read_text().splitlines()
        if "==" in line and not line.startswith("#")
    }
    for key in keys:
        for distro in ("debian", "ubuntu"):
            (package,) = own[key][distro]["pip"]["packages"]
            assert package in pins, (key, package)
            assert KEYS[key][1] == f"pip {package}"
    doc = (REPO_ROOT / "docs" / "FOXGLOVE.md").read_text(encoding="utf-8")
    assert f"yaml file://$PWD/{_OWN}" in doc


def _imports(pkg: str) -> set[str]:
    found: set[str] = set()
    for path in (REPO_ROOT / "src" / pkg / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != pkg}


@pytest.mark.parametrize("pkg", [p for p in PACKAGES if (REPO_ROOT / "src" / p / p).is_dir()])
def test_every_import_comes_from_a_declared_key(pkg):
    keys = set(dependency_keys(pkg))
    missing = {}
    for module in _imports(pkg) - set(OPTIONAL_MODULES):
        key = MODULE_KEYS.get(module, module)  # a ROS package is imported by its name
        if key not in keys:
            missing[module] = key
    assert not missing, f"{pkg}/package.xml: imported, not declared (module: key): {missing}"
