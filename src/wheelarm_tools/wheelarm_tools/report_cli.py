"""``report BAG [-o DIR] [--force] [--start S] [--end S] [--video] [--json]``: figures
and summary of a recorded run.

The figure shows the transformation (from the start of SMC to a little after it
settles), or ``--start``/``--end`` [s from the first command]; the summary numbers
always cover the whole run, and the figure's title says which window it shows.

The last line is the recorded run's verdict (``verdict: upright at T s`` or ``fell /
fault / over-current / not upright at T s: <reason>``); the exit code says whether the
report was made (0), not how the run ended (the main job's exit code does).

Errors are one line on stderr (``report: error: ...``) and exit 1, usage errors exit 2
(``wheelarm_bag.tool``). ``DIR`` (default ``<bag>_report``) may exist; a file of the
report that is there already is refused unless ``--force``; everything is checked before
the bag is read, and a report that fails half-way leaves nothing (``preflight``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from wheelarm_bag.errors import BagError
from wheelarm_bag.series import load_run, run_robot
from wheelarm_bag.tool import OneLineParser, parse_args, run

from .preflight import Problems, check_range, plan_outputs
from .report import REPORT_FILES, report_series, summarize, window, write_report

PROG = "report"


def check_window_args(start_s: float | None, end_s: float | None) -> None:
    """--start/--end on their own (before the bag is read): finite, >= 0, start < end."""
    problems = Problems()
    for option, v in (("--start", start_s), ("--end", end_s)):
        if v is not None:
            problems.check(check_range, option, v, 0.0, unit="s")
    if not problems.lines and start_s is not None and end_s is not None and start_s >= end_s:
        problems.add(f"--start {start_s:g} --end {end_s:g}: the start must be before the end")
    problems.raise_any()


def make_report(
    bag: Path,
    out_dir: Path,
    *,
    force: bool = False,
    option: str = "--out",
    start_s: float | None = None,
    end_s: float | None = None,
    video: bool = False,
) -> tuple[dict, dict[str, Path]]:
    """Read ``bag``, write its report into ``out_dir``; return the summary and the paths.

    The figure shows ``start_s`` to ``end_s`` [s from the first command] (None: the
    default window of :func:`~wheelarm_tools.report.window`); the summary covers the
    whole run. ``video``: the pictures too (:func:`.video.draw_run`; the summary's
    ``video`` says what was drawn, or why nothing was). The outputs are checked first
    (:func:`~wheelarm_tools.preflight.plan_outputs`); on a failure what was written of
    them is removed again.
    """
    check_window_args(start_s, end_s)
    names = REPORT_FILES
    if video:
        from .video import STRIP_NAME, video_name

        movie = video_name()
        names += (movie, STRIP_NAME)
    outputs = plan_outputs(out_dir, names, force=force, option=option)
    run = load_run(bag)
    if run.state is None:
        raise BagError(f"{bag}: no controller/state messages")
    series = report_series(run.state, run.true)
    shown = window(series, start_s, end_s)
    summary = summarize(series, run.state, run_robot(run).r)
    summary["bag"] = str(bag)
    summary["figure_window_s"] = list(shown)
    name = bag.parent.name if bag.name == "bag" else bag.name
    with outputs.writing():
        if video:
            from .video import draw_run

            summary["video"] = draw_run(
                run,
                out_dir,
                start_s=start_s,
                end_s=shown[1],
                upright_s=summary["settle_time_s"],
                outcome=summary["verdict"]["outcome"],
                video=movie,
            )
        paths = write_report(
            series, summary, out_dir, title=f"wheelarm run {name}", figure_window_s=shown
        )
    paths.update({k: Path(v) for k, v in summary.get("video", {}).get("files", {}).items()})
    return summary, paths


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog=PROG, description="Report a recorded wheelarm run.")
    p.add_argument("bag", type=Path)
    p.add_argument("-o", "--out", type=Path, default=None, help="output dir (default <bag>_report)")
    p.add_argument("--force", action="store_true", help="replace report files in DIR")
    p.add_argument(
        "--start",
        type=float,
        metavar="S",
        help="the figure from S seconds after the first command (default 0: the start of SMC)",
    )
    p.add_argument(
        "--end",
        type=float,
        metavar="S",
        help="the figure up to S seconds after the first command (default: a little after "
        "the run settles, or after its last mode change and motion); the summary always "
        "covers the whole run",
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="also draw the run from sim/true_state: video.mp4 (video.gif without ffmpeg) "
        "and frames.png, its key frames (needs offscreen OpenGL: EGL)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    args = parse_args(p, argv)
    if isinstance(args, int):  # a usage error or --help
        return args
    return run(PROG, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    bag = args.bag if args.bag.name else args.bag.resolve()  # "." -> its name
    if args.out is None and not bag.name:
        raise BagError(f"{args.bag}: no default output directory here; give one with --out")
    out = args.out or bag.with_name(bag.name + "_report")
    summary, paths = make_report(
        args.bag, out, force=args.force, start_s=args.start, end_s=args.end, video=args.video
    )
    if "unavailable" in summary.get("video", {}):  # the machine cannot draw: say so, go on
        print(f"{PROG}: {summary['video']['unavailable']}", file=sys.stderr)
    if args.json:
        print(json.dumps({**summary, "files": {k: str(v) for k, v in paths.items()}}))
    else:
        for kind, path in paths.items():
            print(f"{kind}: {path}")
        print(summary["verdict"]["line"])  # what the run did (the report itself succeeded)
    return 0


if __name__ == "__main__":
    sys.exit(main())
