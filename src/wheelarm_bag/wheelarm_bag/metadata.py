"""rosbag2 ``metadata.yaml`` (version 9) for a bag of one or more storage files.

The layout is what rosbag2 (and rosbags) write, so ``ros2 bag info``, rosbags'
Reader and ``ros2 bag play`` accept it: ``relative_file_paths`` and ``files`` list
every storage file (while recording: the open one as its last checkpoint left it),
``topics_with_message_count`` sums over them, and each topic carries rosbag2 v9's
``offered_qos_profiles`` (the publishers' QoS) and ``type_description_hash`` (RIHS01).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9

from wheelarm_control.files import write_text_atomic

METADATA_NAME = "metadata.yaml"
#: What the writer itself records in ``custom_data`` for ``recover``: its checkpoint
#: period [s], the most messages it took between two checkpoints (what a hard kill can
#: lose), and the messages it dropped after a storage error (written by ``abort``).
FLUSH_PERIOD_KEY = "wheelarm.flush_period_s"
CHECKPOINT_MESSAGES_KEY = "wheelarm.max_checkpoint_messages"
DROPPED_KEY = "wheelarm.dropped_messages"
VERSION = 9


class TopicSpec(NamedTuple):
    """One topic of a bag: what the storage and metadata.yaml need to describe it.

    ``msgdef`` is the ROS 2 ``.msg`` text with its dependencies and ``rihs01`` the type
    hash (``"RIHS01_<64 hex>"``), both as produced by ``typestore.msgdef_and_hash``.
    """

    topic: str
    msgtype: str
    msgdef: str
    rihs01: str
    qos: tuple[Qos, ...] = ()
    serialization_format: str = "cdr"


class FileInfo(NamedTuple):
    """One closed storage file of a bag; times are receive timestamps (ns)."""

    name: str
    start_ns: int
    duration_ns: int
    message_count: int


def bag_metadata(
    storage: str,
    files: Sequence[FileInfo],
    topics: Sequence[tuple[TopicSpec, int]],
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``metadata.yaml`` mapping of a bag made of ``files`` holding ``topics``.

    Parameters
    ----------
    storage : str
        ``"mcap"`` or ``"sqlite3"`` (rosbag2's storage identifier).
    files : sequence of FileInfo
        The closed files, in recording order.
    topics : sequence of (TopicSpec, int)
        Every topic and its message count over all ``files``.
    custom_data : mapping of str to str, optional
        rosbag2's free-form ``custom_data`` (the run's parameters live here).
    """
    if files:
        start = min(f.start_ns for f in files)
        end = max(f.start_ns + f.duration_ns for f in files)
    else:
        start = end = 0
    return {
        "rosbag2_bagfile_information": {
            "version": VERSION,
            "storage_identifier": storage,
            "relative_file_paths": [f.name for f in files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f.message_count for f in files),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": spec.topic,
                        "type": spec.msgtype,
                        "serialization_format": spec.serialization_format,
                        "offered_qos_profiles": dump_qos_v9(list(spec.qos)),
                        "type_description_hash": spec.rihs01,
                    },
                    "message_count": count,
                }
                for spec, count in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": f.name,
                    "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                    "duration": {"nanoseconds": f.duration_ns},
                    "message_count": f.message_count,
                }
                for f in files
            ],
            "custom_data": dict(custom_data) if custom_data else None,
            "ros_distro": "jazzy",
        }
    }


#: PyYAML's safe dumper and loader in C (libyaml), where it is built with it: the same text
#: and the same mapping as the Python ones, 6-8 times faster (the recorder writes the
#: metadata at every checkpoint: 20 ms a time in Python).
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def dump_yaml(data: Any) -> str:
    """``yaml.safe_dump(data, sort_keys=False)``, in C where PyYAML has it."""
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False)


def write_metadata(bag: Path, metadata: Mapping[str, Any]) -> Path:
    """Write ``bag/metadata.yaml`` atomically (temporary file, then rename); return its path."""
    return write_text_atomic(bag / METADATA_NAME, dump_yaml(dict(metadata)))


def read_metadata(bag: Path) -> dict[str, Any] | None:
    """``bag/metadata.yaml`` as a mapping, or None when it is missing or unreadable."""
    try:
        data = yaml.load((bag / METADATA_NAME).read_text(encoding="utf-8"), Loader=_LOADER)
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    return data if isinstance(data, dict) else None
