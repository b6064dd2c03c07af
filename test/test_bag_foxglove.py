"""The Foxglove layout for a run (config/foxglove_layout.json): every plotted path names a
topic the stack records and a numeric field of that topic's message type."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from wheelarm_bag.layout import foxglove_layout_path
from wheelarm_bag.topics import RECORDED_TOPICS
from wheelarm_bag.typestore import make_typestore

LAYOUT = REPO_ROOT / "config" / "foxglove_layout.json"
TOPIC_TYPES = {"/" + t.name.lstrip("/"): t.msgtype for t in RECORDED_TOPICS}
NUMERIC = {
    "bool", "byte", "char", "float32", "float64",
    "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
}  # fmt: skip
_TOKEN = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def layout() -> dict:
    return json.loads(LAYOUT.read_text(encoding="utf-8"))


def plot_paths() -> list[tuple[str, str]]:
    """(panel id, path) of every series of every Plot panel."""
    return [
        (panel, p["value"])
        for panel, cfg in layout()["configById"].items()
        if panel.startswith("Plot!")
        for p in cfg["paths"]
    ]


def resolve(ts, msgtype: str, fields: str) -> str:
    """The ROS type of ``fields`` (``a.b[2].c``) in ``msgtype``; AssertionError if none."""
    current: tuple = (2, msgtype)  # (Nodetype.NAME, type)
    for token in fields.split("."):
        m = _TOKEN.match(token)
        assert m, f"{token!r}: not a field name (optionally [index])"
        name, index = m.group(1), m.group(2)
        assert current[0] == 2, f"{token!r}: {current} has no fields"
        _, defs = ts.fielddefs[current[1]]
        by_name = dict(defs)
        assert name in by_name, f"{current[1]} has no field {name!r} ({', '.join(by_name)})"
        kind, spec = by_name[name]
        if kind.value in (3, 4):  # ARRAY (fixed size) or SEQUENCE
            assert index is not None, f"{name}: an array, needs [index]"
            elem, size = spec
            if kind.value == 3:
                assert int(index) < size, f"{name}[{index}]: the array has {size} elements"
            kind, spec = elem
        else:
            assert index is None, f"{name}: not an array"
        current = (kind.value, spec)
    assert current[0] == 1, f"{fields}: ends in a message ({current[1]}), not a number"
    return current[1][0]


@pytest.mark.parametrize(("panel", "path"), plot_paths())
def test_every_plotted_path_is_a_real_topic_and_numeric_field(panel, path):
    assert path.startswith("/") and "." in path, path
    topic, _, fields = path.partition(".")
    assert topic in TOPIC_TYPES, f"{panel}: {topic} is not a topic the stack records"
    ros_type = resolve(make_typestore(), TOPIC_TYPES[topic], fields)
    assert ros_type in NUMERIC, f"{panel}: {path} is a {ros_type}, not plottable"


def test_layout_is_a_foxglove_layout_with_the_run_quantities():
    data = layout()
    ids = set(data["configById"])

    def leaves(node):
        return (
            [node] if isinstance(node, str) else [*leaves(node["first"]), *leaves(node["second"])]
        )

    assert sorted(leaves(data["layout"])) == sorted(ids)  # every panel placed, once
    for panel, cfg in data["configById"].items():
        if not panel.startswith("Plot!"):
            continue
        assert cfg["title"] and cfg["paths"]
        for p in cfg["paths"]:
            assert p["enabled"] is True and p["timestampMethod"] == "receiveTime"
    paths = {path for _, path in plot_paths()}
    wanted = {
        "/controller/state.theta_g_rad",  # theta_g
        "/controller/state.q_rad[0]", "/controller/state.q_rad[1]", "/controller/state.q_rad[2]",
        "/sim/true_state.position[0]", "/sim/true_state.position[1]",
        "/sim/true_state.position[2]",  # q1-q3, estimate and truth
        "/motor_command.arm_current_a", "/motor_command.wheel_current_a",  # u1, u2
        "/controller/state.s1", "/controller/state.s2", "/controller/state.mode",
    }  # fmt: skip
    assert wanted <= paths, wanted - paths
    # sim/true_state is a JointState named q1, q2, q3 in that order (wheelarm_sim.node)
    for cfg in data["configById"].values():
        for p in cfg.get("paths", ()):
            if p["value"].startswith("/sim/true_state.position["):
                k = int(p["value"][len("/sim/true_state.position[") : -1])
                assert p["label"].startswith(f"q{k + 1}"), p


def test_layout_opens_a_3d_panel_on_the_recorded_robot_markers_beside_the_plots():
    from wheelarm_sim.robot_markers import FRAME_ID

    data = layout()
    panels = [k for k in data["configById"] if k.startswith("3D!")]
    assert len(panels) == 1, panels
    cfg = data["configById"][panels[0]]
    assert TOPIC_TYPES["/robot_markers"] == "visualization_msgs/msg/MarkerArray"
    shown = [t for t, c in cfg["topics"].items() if c.get("visible")]
    assert shown == ["/robot_markers"]
    assert cfg["followTf"] == FRAME_ID  # the markers' one frame: no TF needed
    top = data["layout"]
    assert top["direction"] == "row" and top["first"] == panels[0]  # beside the plots
    assert all(k.startswith("Plot!") for k in data["configById"] if k != panels[0])


def test_the_simulator_names_true_state_joints_q1_q2_q3():
    source = (REPO_ROOT / "src/wheelarm_sim/wheelarm_sim/node.py").read_text(encoding="utf-8")
    assert 'self._true_msg.name = ["q1", "q2", "q3"]' in source


def test_layout_is_installed_and_found():
    path = foxglove_layout_path()
    assert path.is_file()
    assert json.loads(path.read_text(encoding="utf-8")) == layout()
    installed = Path(sys.prefix) / "share" / "wheelarm_bag" / "config" / "foxglove_layout.json"
    assert installed.is_file(), "not installed (setup.py data_files)"
    assert path == installed
