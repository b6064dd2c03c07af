"""How long the readers' integrity check of a bag takes (CRCs of every chunk and of the
data section and summary, :func:`wheelarm_bag.integrity.check_mcap`), against reading the
messages with rosbags. Prints the figures; asserts nothing.

    .venv/bin/python bench/bench_bag_check.py [steps]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))

from test_bag_writer import N_TOPICS, write_bag

from wheelarm_bag.integrity import check_mcap
from wheelarm_bag.reader import iter_raw


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 6000  # 60 s at 100 Hz
    root = Path(tempfile.mkdtemp())
    try:
        bag = root / "bag"
        write_bag(bag, steps)
        path = bag / "bag_0.mcap"
        t = time.perf_counter()
        assert not check_mcap(path)
        check_s = time.perf_counter() - t
        t = time.perf_counter()
        n = sum(1 for _ in iter_raw(bag, check=False))
        read_s = time.perf_counter() - t
        mb = path.stat().st_size / 1e6
        print(f"{mb:.1f} MB, {n} messages ({steps * N_TOPICS} written)")
        print(f"  integrity check {check_s:.3f} s, rosbags read {read_s:.3f} s")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
