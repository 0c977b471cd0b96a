"""``layout``: a layout study: the task's optimal motion at every placement of its workstations
over a grid, on Dask (see :mod:`pipeline.layout`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.cli import common
from pipeline.errors import InputError, quote
from pipeline.ritz.expansion import FAMILIES

DEFAULT_OUT = Path("outputs") / "layout"  # + the task file's stem, under the working directory


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "layout",
        help="a layout study: the optimal motion at every placement of the workstations over a grid (Dask)",
        description="Move both workstations of a task together (an offset in the world frame, a rotation about "
        "the vertical through the robot's base) over a grid of placements; at each, the inverse kinematics on "
        "the task's branch, the optimal motion, its use of the limits and the standard motion beside it. Each "
        "axis is an inclusive evenly spaced grid (FIRST LAST COUNT); axes not given stay at 0 (or come from the "
        "task file's [layout] table). Runs on a Dask LocalCluster (one single-threaded worker per core) or on "
        "the cluster at --scheduler; each finished chunk is saved, and --resume continues a run.\n\nterm families:\n"
        + "\n".join(f"  {name:<9} {fam.description}" for name, fam in FAMILIES.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    common.add_task_flags(p)
    common.add_ritz_flags(p)
    for axis, unit in (("x", "m"), ("y", "m"), ("z", "m"), ("yaw", "deg")):
        p.add_argument(
            f"--{axis}",
            nargs=3,
            metavar=(f"{axis.upper()}0", f"{axis.upper()}1", f"N{axis.upper()}"),
            help=f"offsets along world {axis} ({unit})" if axis != "yaw" else "rotations about the vertical (deg)",
        )
    p.add_argument("--out", metavar="DIR", help=f"results folder (default: {DEFAULT_OUT}/<task file name>)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, metavar="N", help="LocalCluster worker processes (default: one per core; 0: no Dask)"
    )
    where.add_argument("--scheduler", metavar="ADDRESS", help="use the Dask cluster at ADDRESS (tcp://HOST:PORT)")
    p.add_argument("--resume", action="store_true", help="keep the chunks DIR already holds for this study")
    p.add_argument("--chunk", type=int, metavar="N", help="placements per Dask task at most (default 32)")
    p.add_argument("--no-standard", action="store_true", help="skip the standard motion at each placement")
    p.set_defaults(func=run)


def _number(flag: str, text: str) -> float:
    try:
        return common.finite_float(text)
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"{flag}: {exc}") from None


def _axis(flag: str, values: list[str] | None):
    from pipeline.layout.study import make_axis

    if values is None:
        return None
    first, last = (_number(flag, v) for v in values[:2])
    try:
        count = int(values[2])
    except ValueError:
        raise InputError(f"{flag}: the count must be a positive integer, got {quote(values[2])}") from None
    return make_axis(flag, first, last, count)


def _overrides(args: argparse.Namespace) -> dict:
    if args.T_start is not None and not args.free_T:
        raise InputError("--T-start: needs --free-T")
    if args.multistart:
        raise InputError("--multistart: not used by layout (each placement starts from its neighbour)")
    values = {
        "n_terms": args.n_terms,
        "terms": args.terms,
        "base": args.base,
        "objective": args.objective,
        "dynamics": args.dynamics,
        "quadrature": args.quadrature,
        "nodes": args.nodes,
        "T": args.T,
        "free_T": True if args.free_T else (False if args.T is not None else None),
        "T_starts": tuple(args.T_start) if args.T_start is not None else None,
    }
    return {k: v for k, v in values.items() if v is not None}


ESTIMATE_FROM = 8  # placements from which a study is timed before it starts (below: its progress lines)


def _check_duration(study, exp, client) -> None:
    """A study's duration estimated from one placement (the nominal one, after the kernels are
    loaded) times the placements over the workers: said in one line, and refused beyond the
    bound unless --long (pipeline.util.waits)."""
    import time

    import numpy as np

    from pipeline.layout.evaluate import bind, evaluate_placement
    from pipeline.layout.runner import describe_client
    from pipeline.solvers.engine import warm_up
    from pipeline.util.waits import check_wait, duration

    if study.size < ESTIMATE_FROM:
        return
    warm_up(exp.dynamics)  # a first compile is not a placement's time
    bound = bind(study, exp)
    t0 = time.perf_counter()
    evaluate_placement(bound, -1, None, np.zeros(4))
    each = time.perf_counter() - t0
    workers = max(1, len(client.scheduler_info()["workers"])) if client is not None else 1
    seconds = each * study.size / workers
    how = f"one placement took {each:.3g} s, on {describe_client(client)}"
    check_wait(f"layout of {study.size} placements", seconds, how)
    common.say(f"layout: about {duration(seconds)} for {study.size} placements ({how})")


def run(args: argparse.Namespace) -> int:
    from pipeline.layout import outputs, runner
    from pipeline.layout.study import DEFAULT_CHUNK, Study, file_sha256, layout_table, make_grid
    from pipeline.tasks.experiment import prepare
    from pipeline.tasks.schema import load_task, with_overrides

    axes = {a: _axis(f"--{a}", getattr(args, a)) for a in ("x", "y", "z", "yaw")}
    if args.workers is not None and args.workers < 0:
        raise InputError(f"--workers: must be >= 0, got {args.workers}")
    if args.chunk is not None and args.chunk < 1:
        raise InputError(f"--chunk: must be >= 1, got {args.chunk}")
    path = Path(args.task)
    if not path.is_file():
        raise InputError(f"{path}: task file does not exist")
    table = layout_table(path)
    grid = make_grid(table, axes)
    overrides = _overrides(args)
    task = with_overrides(load_task(path), **overrides)
    if task.obstacles:  # moved stations beside obstacles that stay: not a study anyone asked for
        raise InputError(f"{path}: [[obstacles]]: a layout study does not take obstacles yet")
    out_dir = common.check_out_dir("--out", args.out) or DEFAULT_OUT / path.stem
    standard = not args.no_standard and (table.standard if table.standard is not None else True)
    study = Study(
        task_path=str(path.resolve()),
        task_sha256=file_sha256(path),
        overrides=overrides,
        grid=grid,
        chunk=args.chunk or table.chunk or DEFAULT_CHUNK,
        standard=standard,
    )
    common.say(f"layout: preparing {task.name} ({path})")
    exp = prepare(task)
    if not args.scheduler and args.workers != 0:
        common.say(
            f"layout: starting a LocalCluster of {args.workers or 'one worker per core,'} single-threaded workers"
        )
    with runner.open_client(args.workers, args.scheduler) as client:
        _check_duration(study, exp, client)
        result = runner.run_study(study, exp, out_dir, client, args.resume, say=common.say)
    common.say(f"layout: writing {out_dir}")
    summary, _ = outputs.write_outputs(result, out_dir)
    summary["out"] = str(out_dir)
    if args.json:
        common.print_json(summary)
        return common.EXIT_OK
    _print(summary, out_dir)
    return common.EXIT_OK


def _placement(rec: dict) -> str:
    p = rec["placement"]
    parts = [f"{k} {p[k]:+.4g} m" for k in ("dx", "dy", "dz") if p[k]] + (
        [f"dyaw {p['dyaw']:+.4g} deg"] if p["dyaw"] else []
    )
    return ", ".join(parts) or "nominal"


def _motion(rec: dict, unit: str) -> str:
    if rec["objective_value"] is None:
        return f"{rec['outcome']}" + (f" ({rec['note']})" if rec.get("note") else "")
    text = f"objective {rec['objective_value']:.6g} {unit}, T {rec['T']:.4g} s"
    if rec["standard_value"] is not None:
        text += f", standard motion {rec['standard_value']:.6g}"
    margin = rec.get("margin")
    if margin:
        text += f", the nearest limit ({margin['binding']}) {100 * (1 - margin['nearest']):.3g} % used"
    return text + ("" if rec["within_limits"] else ", BEYOND its limits")


def _print(summary: dict, out_dir: Path) -> None:
    unit = summary["objective"]["unit"]
    grid = ", ".join(f"{'d' + a} {v[0]:g}..{v[1]:g} ({v[2]})" for a, v in summary["grid"].items() if v[2] > 1)
    print(f"task      {summary['task']}  ({summary['task_file']})")
    print(f"grid      {grid or 'the nominal placement only'}: {summary['placements']} placements")
    print(
        "outcomes  "
        + ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items() if v)
        + f"; {summary['feasible']} feasible"
    )
    print(f"nominal   {_motion(summary['nominal'], unit)}")
    best = summary["best"]
    if best is None:
        print("best      no feasible placement")
    else:
        edge = best.get("on_grid_edge")
        print(f"best      {_placement(best)}: {_motion(best, unit)}")
        if edge:
            print(f"          on the grid's edge in {', '.join(edge)}: a better placement may lie beyond it")
    rate = summary["placements_per_second"]
    if rate:
        print(f"ran       {summary['placements_run']} placements in {summary['seconds']:.1f} s ({rate:.3g} per second)")
    print(f"files     {out_dir}/: {', '.join(summary['files'])}")
