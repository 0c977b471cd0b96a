"""``bench``: time the Ritz solve against collocation at equal accuracy on registered cases."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from pipeline.cli import common

# providers of benchmark cases (each returns a list of pipeline.bench.BenchCase); applications
# register theirs (the command line registers the thesis's tasks)
CASE_PROVIDERS: list[Callable[[], list]] = []

_ROOT = Path(__file__).resolve().parents[2]
LAYOUT_TASK = _ROOT / "tasks" / "task_a.toml"  # the layout study's rates: the 2R task's placements
# and a six-joint gallery arm's (on pipeline.layout.bench.GALLERY_GRID)
LAYOUT_GALLERY_TASK = _ROOT / "tasks" / "task_puma560.toml"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="time the Ritz solve against collocation at equal accuracy on the benchmark cases",
        description="For each case: the refined collocation optimum, the Ritz solve (recommended family, automatic "
        "terms), collocation at the smallest mesh as accurate as the Ritz value, optionally Crocoddyl's FDDP at the "
        "smallest horizon as accurate; all timed single-threaded, interleaved. Takes minutes to tens of minutes.",
    )
    p.add_argument(
        "--task",
        action="append",
        metavar="FILE",
        help="benchmark this task file (at its [program] T; repeatable) instead of the default cases",
    )
    p.add_argument("--peers", action="store_true", help="also run Crocoddyl's FDDP (pip install .[peers])")
    p.add_argument("--scaling", action="store_true", help="with --task: also time the solve against terms per joint")
    p.add_argument("--no-scaling", action="store_true", help="skip the solve time against terms per joint")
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
    if args.task:
        cases = bench.task_cases(args.task, bool(args.scaling))
    else:
        cases = [case for provider in CASE_PROVIDERS for case in provider()]
        cases += bench.generic_cases()
    result = bench.run(
        cases, log=common.say, peers=args.peers, with_scaling=not args.no_scaling, with_limits=not args.no_limits
    )
    if not args.no_layout and LAYOUT_TASK.is_file():
        from pipeline.layout.bench import GALLERY_GRID, layout_rates

        result["layout"] = layout_rates(LAYOUT_TASK, log=common.say)
        if LAYOUT_GALLERY_TASK.is_file():
            result["layout_gallery"] = layout_rates(LAYOUT_GALLERY_TASK, grid=GALLERY_GRID, log=common.say)
    if args.json:
        common.print_json(result)
    else:
        print(bench.format_table(result))
        for key in ("layout", "layout_gallery"):
            if key in result:
                print(_layout_line(result[key]))
    return common.EXIT_OK


def _layout_line(rates: dict) -> str:
    runs = ", ".join(f"{r['workers']} worker(s) {r['placements_per_second']:.3g}/s" for r in rates["dask"])
    ratio, overhead = rates.get("ratio_2_to_1"), rates.get("dask_overhead")
    return (
        f"layout study ({rates['task']}, {rates['placements']} placements): serial "
        f"{rates['serial']['placements_per_second']:.3g}/s, {runs}; 2 workers / 1 worker: "
        + ("-" if ratio is None else f"{ratio:.2f}")
        + "; Dask's overhead per placement: "
        + ("-" if overhead is None else f"{100 * overhead:.1f} % of the serial time")
    )
