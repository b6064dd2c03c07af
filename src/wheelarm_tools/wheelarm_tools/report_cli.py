"""``report BAG [-o DIR] [--json]``: figures and summary of a recorded run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from wheelarm_bag.errors import BagError
from wheelarm_bag.series import load_run, run_robot
from wheelarm_control.errors import WheelarmError

from .report import report_series, summarize, write_report


def make_report(bag: Path, out_dir: Path) -> tuple[dict, dict[str, Path]]:
    """Read ``bag``, write its report into ``out_dir``; return the summary and the paths."""
    run = load_run(bag)
    if run.state is None:
        raise BagError(f"{bag}: no controller/state messages")
    series = report_series(run.state, run.true)
    summary = summarize(series, run.state, run_robot(run).r)
    summary["bag"] = str(bag)
    name = bag.parent.name if bag.name == "bag" else bag.name
    paths = write_report(series, summary, out_dir, title=f"wheelarm run {name}")
    return summary, paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="report", description="Report a recorded wheelarm run.")
    p.add_argument("bag", type=Path)
    p.add_argument("-o", "--out", type=Path, default=None, help="output dir (default <bag>_report)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    args = p.parse_args(argv)
    out = args.out or args.bag.with_name(args.bag.name + "_report")
    try:
        summary, paths = make_report(args.bag, out)
    except WheelarmError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({**summary, "files": {k: str(v) for k, v in paths.items()}}))
    else:
        for kind, path in paths.items():
            print(f"{kind}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
