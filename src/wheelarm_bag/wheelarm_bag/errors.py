"""Errors of wheelarm_bag: one class for everything that goes wrong with a bag."""

from wheelarm_control.errors import WheelarmError


class BagError(WheelarmError):
    """A bag cannot be written, read, recovered or interpreted.

    The message names the path (or topic, or type) and what is wrong, e.g.
    ``"runs/x/bag: exists already, not overwriting"``. Errors of rosbags and of
    the ``mcap`` package are translated into this class at the boundary.
    """


class DiskFullError(BagError):
    """The file system holding the bag has no space left (ENOSPC, EDQUOT, SQLITE_FULL)."""
