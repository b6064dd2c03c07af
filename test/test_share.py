"""The installed data files are found where a ROS 2 install puts them."""

from __future__ import annotations

import pytest

from conftest import CONFIG_DIR
from wheelarm_control.errors import WheelarmError
from wheelarm_control.share import config_file, share_path


@pytest.mark.parametrize(
    ("name", "package"),
    [
        ("robot.yaml", "wheelarm_control"),
        ("controller.yaml", "wheelarm_control"),
        ("simulator.yaml", "wheelarm_sim"),
    ],
)
def test_config_files_are_the_project_ones(name: str, package: str) -> None:
    found = config_file(name, package)
    assert found.read_bytes() == (CONFIG_DIR / name).read_bytes()


def test_message_definitions_are_found() -> None:
    assert (share_path("wheelarm_msgs", "msg") / "MotorCommand.msg").is_file()


def test_a_missing_file_names_what_was_looked_for() -> None:
    with pytest.raises(WheelarmError, match=r"wheelarm_control/config/nope\.yaml: not found"):
        config_file("nope.yaml")
