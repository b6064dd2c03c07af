"""The math never imports ROS: every module of wheelarm_control outside ``ros/`` imports
with rclpy (and the ROS message packages) made unimportable."""

from __future__ import annotations

import json
import subprocess
import sys

#: What a pure module must not need (rclpy and the message packages the nodes use).
BLOCKED = (
    "rclpy",
    "builtin_interfaces",
    "diagnostic_msgs",
    "lifecycle_msgs",
    "rcl_interfaces",
    "rosgraph_msgs",
    "sensor_msgs",
    "std_msgs",
    "wheelarm_msgs",
)

_PROBE = """
import importlib, importlib.abc, json, pkgutil, sys

BLOCKED = set(sys.argv[1].split(","))

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked (a pure module imports ROS)")
        return None

sys.meta_path.insert(0, Block())
import wheelarm_control

out = {}
for info in pkgutil.walk_packages(wheelarm_control.__path__, "wheelarm_control."):
    try:
        importlib.import_module(info.name)
        out[info.name] = ""
    except Exception as err:
        out[info.name] = repr(err)
print(json.dumps(out))
"""


def _import_all() -> dict[str, str]:
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, ",".join(BLOCKED)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(proc.stdout)


def test_every_module_outside_ros_imports_without_rclpy():
    result = _import_all()
    pure = {m: e for m, e in result.items() if not m.startswith("wheelarm_control.ros")}
    assert len(pure) >= 25, sorted(pure)  # the walk found the package's modules
    assert "wheelarm_control.sensor_decoding" in pure and "wheelarm_control.tick" in pure
    assert {m: e for m, e in pure.items() if e} == {}
    # the probe can fail: the node's modules need rclpy, and are refused under it
    assert "blocked" in result["wheelarm_control.ros.node"]
