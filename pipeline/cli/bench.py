"""``bench``: time the Ritz solve against collocation at equal accuracy on the benchmark's cases."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.cli import common

_ROOT = Path(__file__).resolve().parents[2]
LAYOUT_TASK = _ROOT / "tasks" / "task_a.toml"  # the layout study's rates: the 2R task's placements
# and a six-joint gallery arm's (on pipeline.bench.layout.GALLERY_GRID)
LAYOUT_GALLERY_TASK = _ROOT / "tasks" / "task_puma560.toml"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="time the Ritz solve against collocation at equal accuracy on the benchmark cases",
        description="For each case: the refined collocation optimum, the Ritz solve (recommended family, automatic "
        "terms), collocation at the smallest mesh as accurate as the Ritz value, optionally Crocoddyl's FDDP at the "
        "smallest horizon as accurate; all timed single-threaded, interleaved. Takes minutes to tens of minutes: "
        "the estimate is printed before it starts.",
    )
    p.add_argument(
        "--task",
        action="append",
        metavar="FILE",
        help="benchmark this task file (at its [program] T; repeatable) instead of the default cases",
    )
    p.add_argument("--peers", action="store_true", help="also run Crocoddyl's FDDP (pip install .[peers])")
    scaling = p.add_mutually_exclusive_group()
    scaling.add_argument(
        "--scaling", action="store_true", help="with --task: also time the solve against terms per joint"
    )
    scaling.add_argument("--no-scaling", action="store_true", help="skip the solve time against terms per joint")
    p.add_argument(
        "--no-limits", action="store_true", help="skip the solves within limits (constrained effort, least time)"
    )
    p.add_argument(
        "--no-layout",
        action="store_true",
        help="skip the layout study's rates (placements per second: serial, 1 and 2 Dask workers)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline import bench
    from pipeline.errors import InputError

    if args.peers and not bench.peers_available():
        raise InputError("--peers: needs crocoddyl and pin (pip install .[peers])")
    cases = bench.task_cases(args.task, bool(args.scaling)) if args.task else bench.default_cases()
    layout: list[Path] = []
    if not args.no_layout and LAYOUT_TASK.is_file():
        layout = [LAYOUT_TASK] + ([LAYOUT_GALLERY_TASK] if LAYOUT_GALLERY_TASK.is_file() else [])
    with_scaling, with_limits = not args.no_scaling, not args.no_limits
    from pipeline.util.waits import check_wait

    estimate = bench.estimate(cases, args.peers, with_scaling, with_limits, len(layout))
    check_wait("bench", estimate.seconds, "from the parts' times measured on a 2-core machine")
    common.say(estimate.line())
    result = bench.run(cases, log=common.say, peers=args.peers, with_scaling=with_scaling, with_limits=with_limits)
    if layout:
        from pipeline.bench import layout as layout_bench

        result["layout"] = layout_bench.layout_rates(layout[0], log=common.say)
        if len(layout) > 1:
            result["layout_gallery"] = layout_bench.layout_rates(
                layout[1], grid=layout_bench.GALLERY_GRID, log=common.say
            )
    if args.json:
        common.print_json(result)
    else:
        print(bench.format_table(result))
        for key in ("layout", "layout_gallery"):
            if key in result:
                print(bench.layout_line(result[key]))
    return common.EXIT_OK
