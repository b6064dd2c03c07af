"""The Foxglove layout for a wheelarm run: ``config/foxglove_layout.json``.

A 3D panel of ``robot_markers`` (the robot, simulator truth and controller estimate,
in the fixed frame ``world``) beside six plots (θg; q1 and q3, estimate and simulator
truth; q2; the currents u1, u2; s1, s2; the controller mode) from ``controller/state``,
``motor_command`` and ``sim/true_state``, on the bag's receive time. Open the bag's one MCAP file in
Foxglove, then import this layout (Layouts → Import from file).
"""

from __future__ import annotations

from pathlib import Path

from wheelarm_control import share
from wheelarm_control.errors import WheelarmError

from .errors import BagError

__all__ = ["FOXGLOVE_LAYOUT", "foxglove_layout_path"]

FOXGLOVE_LAYOUT = "config/foxglove_layout.json"


def foxglove_layout_path() -> Path:
    """The installed Foxglove layout file (``share/wheelarm_bag/config/foxglove_layout.json``;
    in a source checkout, the project's ``config/``).

    Raises
    ------
    BagError
        It is installed nowhere.
    """
    try:
        return share.share_path("wheelarm_bag", FOXGLOVE_LAYOUT)
    except WheelarmError as err:
        raise BagError(str(err)) from None
