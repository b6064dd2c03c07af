"""Choose the channel (type, offered QoS, hash) each topic of a recovered bag is listed
and stored under, so rosbags' Reader, which skips every channel that differs from
metadata.yaml's entry, reads all of its messages."""

from __future__ import annotations

from .errors import BagError
from .metadata import TopicSpec
from .recover_report import FileScan
from .typestore import make_typestore, msgdef_and_hash


def _fill_hashes(topics: dict[str, TopicSpec], old: dict[str, str]) -> dict[str, TopicSpec]:
    """Give every topic a type hash: the file's or old metadata.yaml's, else the typestore's."""
    ts = None
    out = {}
    for name, spec in topics.items():
        rihs01 = spec.rihs01 or old.get(name, "")
        if not rihs01:
            try:
                ts = ts or make_typestore((spec.msgtype,))
                rihs01 = msgdef_and_hash(ts, spec.msgtype)[1]
            except BagError:
                rihs01 = ""
        out[name] = spec._replace(rihs01=rihs01)
    return out


def _same_type(found: TopicSpec, listed: TopicSpec) -> bool:
    """Same type, serialization format and (when both have one) type hash."""
    return (
        found.msgtype == listed.msgtype
        and found.serialization_format == listed.serialization_format
        and (not found.rihs01 or not listed.rihs01 or found.rihs01 == listed.rihs01)
    )


def _readable_as(found: TopicSpec, listed: TopicSpec) -> bool:
    """True when rosbags' Reader reads a file's messages on a channel ``found`` under the
    topic entry ``listed`` of metadata.yaml: the same type (``_same_type``) and the same
    offered QoS (``rosbags.rosbag2.Reader.messages`` skips, silently, every channel that
    does not match)."""
    return _same_type(found, listed) and tuple(found.qos) == tuple(listed.qos)


def bag_topics(scans: list[FileScan], hashes: dict[str, str]) -> dict[str, TopicSpec]:
    """The topic entries of the rebuilt metadata.yaml, from the channels of ``scans``
    (in split order): for each topic the channel under which most of its messages are
    stored (the later file on a tie); a topic without messages, its last file's channel.

    Not simply the first file's: a split closed before a topic's publishers were known
    has that topic's channel without their QoS (and no message on it), and listing it
    would hide the topic's messages in every later file from rosbags' Reader.
    """
    votes: dict[str, list[tuple[TopicSpec, int]]] = {}  # topic -> [(channel, messages)]
    for scan in scans:
        for name, spec in scan.topics.items():
            n = scan.counts.get(name, 0)
            groups = votes.setdefault(name, [])
            for i, (have, m) in enumerate(groups):
                if _readable_as(spec, have) and _readable_as(have, spec):
                    groups[i] = (have, m + n)
                    break
            else:
                groups.append((spec, n))
    chosen = {}
    for name, groups in votes.items():
        # max() keeps the first of equals: scan the later files' channels first
        chosen[name] = max(reversed(groups), key=lambda g: g[1])[0]
    return _fill_hashes(chosen, hashes)


def file_channels(
    scan: FileScan, listed: dict[str, TopicSpec], hashes: dict[str, str]
) -> dict[str, TopicSpec]:
    """The channels a rewrite of ``scan`` gets: metadata.yaml's entry (``listed``) for each
    topic of the same type, the file's own channel (hash filled in) otherwise."""
    own = _fill_hashes(scan.topics, hashes)
    return {t: listed[t] if _same_type(spec, listed[t]) else own[t] for t, spec in own.items()}


def mismatched_topics(scan: FileScan, listed: dict[str, TopicSpec]) -> list[str]:
    """Topics of which ``scan`` holds messages on a channel of the listed type but other
    offered QoS: hidden from rosbags' Reader until the channel gets the listed QoS."""
    return [
        name
        for name, spec in scan.topics.items()
        if scan.counts.get(name, 0)
        and _same_type(spec, listed[name])
        and not _readable_as(spec, listed[name])
    ]
