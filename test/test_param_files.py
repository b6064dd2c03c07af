"""The shipped parameter files apply under any namespace and node name (the "/**" form),
in rclpy and in the project's own readers of them (the tools, and the re-run of a bag,
which reads the controller.yaml stored with it)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from conftest import CONFIG_DIR, REPO_ROOT
from wheelarm_bag.series import BagRun, run_params
from wheelarm_control.params import ControllerParams, load_controller_params

#: The ROS parameter files of the stack's nodes (robot.yaml is a plain mapping, read by
#: the controller and the simulator through robot_params_file).
NODE_PARAM_FILES = ("controller.yaml", "simulator.yaml")


def _with(source: str, key: str = "/**", **changes) -> str:
    data = yaml.safe_load((CONFIG_DIR / source).read_text())
    (params,) = data.values()
    params["ros__parameters"].update(changes)
    return yaml.safe_dump({key: params})


@pytest.mark.parametrize("name", NODE_PARAM_FILES)
def test_shipped_files_are_for_any_node(name):
    data = yaml.safe_load((CONFIG_DIR / name).read_text())
    assert list(data) == ["/**"] and list(data["/**"]) == ["ros__parameters"]
    # the packages install the same files (src/<pkg>/config links to config/)
    for pkg in ("wheelarm_control", "wheelarm_sim"):
        copy = REPO_ROOT / "src" / pkg / "config" / name
        if copy.exists():
            assert copy.read_text() == (CONFIG_DIR / name).read_text(), copy


@pytest.mark.parametrize("key", ["/**", "controller", "/controller", "/**/controller"])
def test_load_controller_params_reads_every_node_key(tmp_path, key):
    path = tmp_path / "c.yaml"
    path.write_text(_with("controller.yaml", key, k1=3.0))
    assert load_controller_params(path).k1 == 3.0
    assert load_controller_params(CONFIG_DIR / "controller.yaml") == ControllerParams.defaults()


def test_rerun_reads_the_stored_controller_yaml_in_the_any_node_form():
    run = BagRun(0, None, None, None, None, {"controller.yaml": _with("controller.yaml", k1=3.5)})
    params, extra = run_params(run)
    assert params.k1 == 3.5 and params.lambda1 == ControllerParams.defaults().lambda1
    assert "autostart" in extra  # the node-only keys are read too, not taken for the law


def test_rclpy_applies_the_files_under_a_namespace_and_another_name(ros, tmp_path: Path):
    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_sim.node import SimulatorNode

    ctl, sim = tmp_path / "ctl.yaml", tmp_path / "sim.yaml"
    ctl.write_text(_with("controller.yaml", k1=3.25, autostart=False))
    sim.write_text(_with("simulator.yaml", initial_q3_deg=-111.0, seed=7))

    def cli(node: str, path: Path) -> list[str]:
        return [
            "--ros-args",
            "-r",
            "__ns:=/r7",
            "-r",
            f"__node:={node}",
            "--params-file",
            str(path),
        ]

    c = ros.add(ControllerNode(context=ros.context, cli_args=cli("ctl7", ctl)))
    s = ros.add(SimulatorNode(context=ros.context, cli_args=cli("sim7", sim)))
    assert c.get_fully_qualified_name() == "/r7/ctl7"
    assert (c.get_parameter("k1").value, c.get_parameter("autostart").value) == (3.25, False)
    assert c.lifecycle_state() == "unconfigured"
    assert s.get_fully_qualified_name() == "/r7/sim7"
    assert (s.params.initial_q3_deg, s.params.seed) == (-111.0, 7)


def test_one_home_unwraps_a_parameter_file_for_the_node_the_demo_and_tune():
    from wheelarm_control.params import (
        merge_parameters,
        merged_ros_parameters,
        parameters_entry,
        ros_parameters,
    )

    one = {"controller": {"ros__parameters": {"k1": 2.0}}}
    assert parameters_entry(one) == ("controller", {"k1": 2.0})
    assert ros_parameters(one) == {"k1": 2.0}
    assert parameters_entry({"k1": 2.0}) == ("/**", {"k1": 2.0})  # a flat file
    two = {"/**": {"ros__parameters": {"k1": 1.0, "plant_scale": {"m1": 1.0, "m2": 1.0}}},
           "/r1": {"simulator": {"ros__parameters": {"plant_scale": {"m2": 1.2}}}}}  # fmt: skip
    assert ros_parameters(two) is two  # two sections: no one node's, the caller refuses
    # the demo merges a file's sections in file order, nested mappings key by key
    assert merged_ros_parameters(two) == {"k1": 1.0, "plant_scale": {"m1": 1.0, "m2": 1.2}}
    assert merged_ros_parameters({"k1": 3.0}) == {"k1": 3.0}
    assert merge_parameters({"a": {"b": 1, "c": 2}}, {"a": {"c": 3}, "d": 4}) == {
        "a": {"b": 1, "c": 3},
        "d": 4,
    }
