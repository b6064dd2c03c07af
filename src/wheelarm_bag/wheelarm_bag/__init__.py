"""wheelarm_bag: record, replay, re-run and recover runs of the wheelarm stack.

Bags are standard rosbag2 directories (metadata.yaml version 9 and MCAP files,
or sqlite3 as an option) written with rosbags. The writer starts a new file
every ``split_period_s`` of wall time and rewrites metadata.yaml at each split,
so a hard-killed recorder loses at most that much; ``recover`` rebuilds a bag
from the files present.
"""

from .errors import BagError
from .typestore import make_typestore
from .writer import SplitWriter, TopicSpec

__all__ = ["BagError", "SplitWriter", "TopicSpec", "make_typestore"]
