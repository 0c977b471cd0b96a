"""``standard``: the industry's standard motion of a task (straight line + motion law)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from importlib import metadata

from pipeline.cli import common
from pipeline.errors import InputError

# --kinematics: MuJoCo's Jdot qd (the default), or a plug-in's: an entry point of this group names a
# factory robot -> bias(q, qd) -> Jdot qd (the thesis's printed terms: thesis)
KINEMATICS_GROUP = "pipeline.kinematics"
MUJOCO = "mujoco"


def kinematics_sources() -> dict[str, metadata.EntryPoint]:
    """The installed sources of ``Jdot qd`` beside MuJoCo's, by name (none imported)."""
    return {ep.name: ep for ep in metadata.entry_points(group=KINEMATICS_GROUP) if ep.name != MUJOCO}


def _bias_factory(name: str) -> Callable | None:
    """The factory of the chosen source's ``Jdot qd`` (None: MuJoCo's), its module imported now."""
    return None if name == MUJOCO else kinematics_sources()[name].load()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "standard",
        help="the industry's standard motion of a task: straight line + motion law",
        description="The standard motion of a task (thesis section 3.7): the end effector on the straight "
        "line between the workstations, driven by a motion law; objectives 1 and 2 and peak torques.",
    )
    p.add_argument("task", help="task file (TOML)")
    p.add_argument("--T", type=common.finite_float, metavar="SECONDS", help="traveling time (default: the task's)")
    p.add_argument(
        "--law",
        choices=("modified-trapezoid", "quintic-joint"),
        help="modified-trapezoid (Soni) along the line (default), or quintic-joint: a joint-space quintic, for any arm",
    )
    p.add_argument("--sweep", type=common.finite_float, nargs="+", metavar="T", help="evaluate at each traveling time")
    p.add_argument(
        "--kinematics",
        choices=(MUJOCO, *sorted(kinematics_sources())),
        default=MUJOCO,
        help="Jdot qd from MuJoCo (default) or an installed plug-in (thesis: its printed Eqs. 23 / 18)",
    )
    p.add_argument("--dynamics", help="rnea (compiled, default), mujoco (mj_inverse), or a plug-in (analytic)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", metavar="DIR", help="write the standard motion's .mcap, .rrd and figures into DIR")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.tasks import bindings
    from pipeline.tasks.experiment import prepare
    from pipeline.tasks.schema import load_task, with_overrides

    out_dir = common.check_out_dir("--out", args.out)
    task = load_task(args.task)
    if args.dynamics:
        task = with_overrides(task, dynamics=args.dynamics)
    from pipeline.tasks.schema import T_FLOOR

    if args.T is not None and not args.T >= T_FLOOR:
        raise InputError(f"--T: at least {T_FLOOR:g} s, got {args.T}")
    for T in args.sweep or ():
        if not T >= T_FLOOR:
            raise InputError(f"--sweep: every traveling time must be at least {T_FLOOR:g} s, got {T}")
        if not T > 0:
            raise InputError(f"--sweep: every traveling time must be > 0, got {T}")
    exp = prepare(task)
    if out_dir is not None:  # a FIFO or a folder where a file goes: refused before any work
        from pipeline.io.outputs import check_targets

        check_targets(out_dir, f"{exp.task.path.stem}_standard", exp.robot)
    bias, kin = _bias_factory(args.kinematics), args.kinematics
    settings = exp.task.standard
    sweep_Ts = args.sweep if args.sweep is not None else None
    if sweep_Ts is None and settings.T_sweep and args.T is None:
        sweep_Ts = list(settings.T_sweep)
    written = []
    if out_dir is not None:
        from pipeline.io.outputs import SAMPLES, write_experiment_files

        traj = bindings.standard_trajectory(exp, args.T, args.law, samples=SAMPLES, bias=bias, kinematics=kin)
        metadata = {
            "task": str(exp.task.path),
            "standard": bindings.evaluate_standard(exp, args.T, args.law, bias=bias, kinematics=kin).to_dict(),
        }
        written = write_experiment_files(out_dir, f"{exp.task.path.stem}_standard", exp.robot, [traj], metadata)
    if sweep_Ts:
        out = bindings.standard_sweep(exp, sweep_Ts, args.law, bias=bias, kinematics=kin)
        best = next(r for r in out["sweep"] if r["T"] == out["best_T"])
        out = {"task": exp.task.name, **best, **out}
    else:
        out = {
            "task": exp.task.name,
            **bindings.evaluate_standard(exp, args.T, args.law, bias=bias, kinematics=kin).to_dict(),
        }
    out["files"] = [str(p) for p in written]
    if args.json:
        common.print_json(out)
        return common.EXIT_OK
    print(f"task      {exp.task.name}  ({exp.task.path})")
    print(f"standard  straight end-effector line, {out['law']} law ({kin} kinematics)")
    rows = out.get("sweep") or [out]
    print("       T [s]   objective 1   objective 2   peak |torque| per joint [N m]")
    for r in rows:
        peaks = " ".join(f"{v:8.3f}" for v in r["peak_torque"])
        print(f"  {r['T']:10.4f} {r['objective_value']:13.3f} {r['abs_objective']:13.4f}   {peaks}")
    if "best_T" in out:
        print(f"least objective 1 at T = {out['best_T']:.4f} s")
    return common.EXIT_OK
