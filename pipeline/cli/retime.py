"""``retime``: the fastest timing of a given joint path within the task's limits (TOPP-RA)."""

from __future__ import annotations

import argparse
import csv
import math
import sys

import numpy as np

from pipeline.cli import common
from pipeline.errors import InputError

MAX_WAYPOINTS = 100_000  # rows of a --path CSV (a path, not a recording)


def register(sub: argparse._SubParsersAction) -> None:
    from pipeline.io.export import FORMATS
    from pipeline.solvers.retime import GRID_POINTS

    p = sub.add_parser(
        "retime",
        help="the fastest timing of a joint path within the task's limits (TOPP-RA)",
        description="Time a fixed joint path as fast as the task's velocity, acceleration and torque limits "
        "allow, rest to rest (TOPP-RA, then stretched until the continuous motion keeps every limit): the "
        "path of a saved `solve --json` result (--result), waypoints from a CSV (--path), or the straight "
        "joint-space line from q0 to qT. Jerk limits cannot be imposed by TOPP-RA and are refused.",
    )
    p.add_argument("task", help="task file (TOML): the model, its limits and, without --result/--path, q0 and qT")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--result", metavar="FILE", help="the path of a saved `solve --json` motion")
    source.add_argument(
        "--path",
        metavar="CSV",
        help="waypoints: a header naming every optimised joint (other columns, such as time, ignored), one row "
        "per waypoint in SI units (rad, m); the path is a spline through them in their order",
    )
    p.add_argument(
        "--grid",
        type=int,
        metavar="N",
        help=f"TOPP-RA's grid intervals along the path (default {GRID_POINTS})",
    )
    p.add_argument("--dynamics", help="rnea (compiled, default), mujoco (mj_inverse), or a plug-in")
    p.add_argument("--out", metavar="FILE", help="also write the retimed motion, as `export` writes a motion")
    p.add_argument("--format", choices=FORMATS, help="of --out (default: from its suffix)")
    p.add_argument("--rate", type=common.finite_float, metavar="HZ", help="of --out, as for `export`")
    p.add_argument("--tolerance", type=common.finite_float, metavar="RAD", help="of --out, as for `export`")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def _waypoints(path: str, joints: tuple[str, ...]) -> np.ndarray:
    """The waypoints of a CSV: ``(n, K)`` in the task's joint order, SI units."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError(f"--path: {path}: no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"--path: {path}: cannot be read ({e})") from None
    if not rows:
        raise InputError(f"--path: {path}: empty (expected a header naming the joints, then one row per waypoint)")
    header = [h.strip().split(" [")[0].removesuffix(".position") for h in rows[0]]
    missing = [j for j in joints if j not in header]
    if missing:
        raise InputError(f"--path: {path}: no column for {', '.join(missing)} (the header: {', '.join(header)})")
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    if not 2 <= len(body) <= MAX_WAYPOINTS:
        raise InputError(f"--path: {path}: {len(body)} waypoint(s): expected 2 to {MAX_WAYPOINTS}")
    cols = [header.index(j) for j in joints]
    out = np.empty((len(joints), len(body)))
    for k, row in enumerate(body, start=2):
        for i, c in enumerate(cols):
            try:
                out[i, k - 2] = float(row[c])
            except (ValueError, IndexError):
                raise InputError(f"--path: {path}: line {k}, {joints[i]}: not a number") from None
            if not math.isfinite(out[i, k - 2]):
                raise InputError(f"--path: {path}: line {k}, {joints[i]}: not a finite number")
    return out


def _path_of_waypoints(q: np.ndarray, where: str):
    """A path ``s -> q`` through the waypoints, ``s`` their normalised cumulative chord length."""
    from scipy.interpolate import CubicSpline

    step = np.linalg.norm(np.diff(q, axis=1), axis=0)
    keep = np.concatenate([[True], step > 0])  # a repeated waypoint is one point of the path
    q = q[:, keep]
    if q.shape[1] < 2:
        raise InputError(f"{where}: every waypoint is the same configuration: there is no path to time")
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=1), axis=0))])
    spline = CubicSpline(chord / chord[-1], q, axis=1, bc_type="natural")
    return lambda s: spline(np.asarray(s, dtype=float)), q.shape[1]


def run(args: argparse.Namespace) -> int:
    from pipeline.solvers import retime as toppra
    from pipeline.tasks.schema import load_task, with_overrides

    if args.grid is not None and not 10 <= args.grid <= 100_000:
        raise InputError(f"--grid: expected 10 to 100000 intervals, got {args.grid}")
    out_file = common.check_out_file("--out", args.out)
    task = load_task(args.task)
    if args.dynamics:
        task = with_overrides(task, dynamics=args.dynamics)
    from pipeline.tasks.experiment import prepare

    exp = prepare(task)
    b, limits = exp.spec.boundary, exp.limits
    if np.any(b.qd0) or np.any(b.qdT) or b.accelerations_given:
        raise InputError(f"{task.path}: [boundary]: retime moves rest to rest (qd0, qdT, qdd0, qddT must be 0)")
    jerk = [j for j, lim in zip(exp.robot.joint_names, limits.limited("jerk"), strict=True) if lim]
    if jerk:
        raise InputError(
            f"{task.where('limits', 'jerk')}: TOPP-RA times a path within velocity, acceleration and torque "
            f"limits, not jerk ({', '.join(jerk)}): remove them for retime, or use solve, which imposes them"
        )
    if args.result:
        from pipeline.tasks.results import load_result, saved_program

        program = saved_program(load_result(args.result, exp.task.model, exp.robot.joint_names), exp)
        q_of_s = lambda s: program.states(np.asarray(s, dtype=float) * program.T)[0]  # noqa: E731
        source = {"kind": "result", "file": str(args.result), "T": program.T}
    elif args.path:
        q_of_s, count = _path_of_waypoints(_waypoints(args.path, exp.robot.joint_names), f"--path: {args.path}")
        source = {"kind": "waypoints", "file": str(args.path), "count": count}
    else:
        q_of_s = lambda s: b.q0[:, None] + (b.qT - b.q0)[:, None] * np.asarray(s, dtype=float)  # noqa: E731
        source = {"kind": "straight joint-space line", "q0": b.q0.tolist(), "qT": b.qT.tolist()}
    grid = toppra.GRID_POINTS if args.grid is None else args.grid
    try:
        motion, use = toppra.retime_within(
            q_of_s, limits, exp.dynamics, exp.robot.model.dof_damping, samples=max(401, grid + 1), grid_points=grid
        )
    except ValueError as exc:
        raise InputError(f"{task.path}: retime: {exc}") from None
    r = motion.retimed
    out = {
        "task": exp.task.name,
        "joints": list(exp.robot.joint_names),
        "path": source,
        "T": motion.T,
        "toppra_T": r.duration,
        "stretch": motion.stretch,
        "constraints": list(r.constraints),
        "grid_intervals": int(r.grid.size - 1),
        "damping_passes": r.passes,
        "limits": {"enforced": True, **use.to_dict()},
        "files": [],
    }
    if out_file is not None:
        from pipeline.io.export import export_motion

        meta = {"task": str(exp.task.path), "retimed": {k: out[k] for k in ("path", "T", "toppra_T", "stretch")}}
        written = export_motion(
            motion.states, exp.dynamics, motion.T, exp.robot, out_file, args.format, args.rate, meta, args.tolerance
        )
        out["files"] = [str(written)]
    if args.json:
        common.print_json(out)
    else:
        print(f"task      {exp.task.name}  ({exp.task.path})")
        print(f"path      {source['kind']}" + (f" ({source['file']})" if "file" in source else ""))
        print(
            f"T         {motion.T:.6f} s (TOPP-RA {r.duration:.6f} s on {r.grid.size - 1} intervals, "
            f"stretched {motion.stretch:.6f} to keep the continuous motion within its limits)"
        )
        print(f"bounds    {', '.join(r.constraints)} limits" + (f"; {r.passes} damping passes" if r.passes > 1 else ""))
        print(f"limits    {use.describe()}")
        for f in out["files"]:
            print(f"wrote     {f}")
    if not use.within_limits:  # stretched until within: only NaN can leave it beyond
        print(f"error: the retimed motion is {use.describe()}", file=sys.stderr)
        return common.EXIT_NOT_CONVERGED
    return common.EXIT_OK
