"""A rosbags typestore that knows the ROS 2 Jazzy types and wheelarm_msgs.

wheelarm_msgs is registered from its installed ``.msg`` files (found through the
ament index), falling back to ``src/wheelarm_msgs/msg`` of this workspace, so
the bag stores the definitions and type hashes ROS itself computes.
"""

from __future__ import annotations

from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from wheelarm_control import share
from wheelarm_control.errors import WheelarmError

from .errors import BagError

OWN_PACKAGES = ("wheelarm_msgs",)


def msg_dir(package: str) -> Path:
    """Directory holding the ``.msg`` files of ``package`` (installed share dir, else src/).

    Raises
    ------
    BagError
        The package's msg directory exists nowhere.
    """
    try:
        return share.share_path(package, "msg")
    except WheelarmError as err:
        raise BagError(str(err)) from None


def register_package(ts: Typestore, package: str) -> list[str]:
    """Register every ``.msg`` of ``package`` in ``ts``; return the type names added."""
    types = {}
    for path in sorted(msg_dir(package).glob("*.msg")):
        name = f"{package}/msg/{path.stem}"
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
    ts.register(types)
    return sorted(types)


def make_typestore(msgtypes: tuple[str, ...] | list[str] = ()) -> Typestore:
    """The Jazzy typestore plus wheelarm_msgs plus the packages of ``msgtypes`` it lacks.

    Parameters
    ----------
    msgtypes : sequence of str
        Types the caller will write or read (``"pkg/msg/Name"``); the package of any
        type missing from the Jazzy store is registered from its ``.msg`` files.

    Raises
    ------
    BagError
        A type is malformed or its package has no msg directory.
    """
    ts = get_typestore(Stores.ROS2_JAZZY)
    for package in OWN_PACKAGES:
        register_package(ts, package)
    for msgtype in msgtypes:
        if msgtype in ts.fielddefs:
            continue
        parts = msgtype.split("/")
        if len(parts) != 3 or parts[1] != "msg":
            raise BagError(f"{msgtype!r}: expected a message type 'pkg/msg/Name'")
        register_package(ts, parts[0])
        if msgtype not in ts.fielddefs:
            raise BagError(f"{msgtype}: no {parts[2]}.msg in {msg_dir(parts[0])}")
    return ts


def msgdef_and_hash(ts: Typestore, msgtype: str) -> tuple[str, str]:
    """The ROS 2 message definition text (with dependencies) and RIHS01 hash of ``msgtype``."""
    if msgtype not in ts.fielddefs:
        raise BagError(f"{msgtype}: unknown to the typestore")
    msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
    return msgdef, ts.hash_rihs01(msgtype)
