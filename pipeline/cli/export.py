"""``export``: a task's optimal motion (or a saved result) sampled at a controller's rate."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.cli import common
from pipeline.errors import InputError, NotConvergedError


def register(sub: argparse._SubParsersAction) -> None:
    from pipeline.io.export import DEFAULT_RATE, DEFAULT_TOLERANCE, FORMATS

    p = sub.add_parser(
        "export",
        help="sample a task's optimal motion (or a saved result) at a controller's rate and write it",
        description="Solve a task (or take a saved `solve --json` result with --task) and write time, "
        "positions, velocities, accelerations and torques per joint: csv, npz and json uniformly at --rate "
        "from t = 0, with t = T as the last sample (the last step is shorter when T is not a whole number "
        "of steps); joint-trajectory at waypoints whose quintic interpolation (a joint trajectory "
        "controller's, through positions, velocities and accelerations) stays within --tolerance of the "
        "motion, or uniformly at --rate if given. "
        "SI units: s, rad, rad/s, rad/s^2, N m (m, m/s, m/s^2, N for slide joints).",
    )
    p.add_argument("source", metavar="TASK_OR_RESULT", help="a task file (TOML), or a saved `solve --json` output")
    p.add_argument("--task", metavar="TASK", help="the task a saved result was solved for (needed with a result)")
    p.add_argument(
        "--rate",
        type=common.finite_float,
        metavar="HZ",
        help=f"samples per second (default {DEFAULT_RATE:g}); joint-trajectory: uniform samples at this rate "
        "instead of waypoints",
    )
    p.add_argument(
        "--tolerance",
        type=common.finite_float,
        metavar="RAD",
        help="joint-trajectory: the largest position error (rad; m for slide joints) of the waypoints' quintic "
        f"interpolation (default {DEFAULT_TOLERANCE:g})",
    )
    p.add_argument(
        "--format",
        choices=FORMATS,
        help="csv, npz, json, or joint-trajectory (a ROS JointTrajectory as JSON); "
        "default: from the --out suffix, csv without --out",
    )
    p.add_argument("--out", metavar="FILE", help="the file to write (default: standard output; npz needs a file)")
    p.add_argument("--objective", help=common.OBJECTIVE_HELP)
    p.add_argument("--dynamics", help="rnea (compiled, default), mujoco (mj_inverse), or a plug-in (analytic)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--T", type=common.finite_float, metavar="SECONDS", help="fixed traveling time")
    group.add_argument("--free-T", action="store_true", help="optimise the traveling time too")
    common.add_ritz_flags(p)
    p.set_defaults(func=run)


def _is_saved_result(path: Path) -> bool:
    """A saved result is a JSON object; a TOML task file cannot start with ``{``."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096).lstrip()
    except OSError:
        return False
    return head.startswith(b"{")


def _out_file(value: str | None) -> Path | None:
    """``--out FILE``, checked before any computation (:func:`common.check_out_file`): a regular
    file or none yet (a link is followed), in a folder that exists or can be created and is
    writable; never a device node, FIFO or socket."""
    return common.check_out_file("--out", value)


def _check_sampling(args: argparse.Namespace, fmt: str) -> None:
    """--rate and --tolerance, checked before any computation."""
    from pipeline.io import export

    if args.rate is not None and not args.rate > 0:
        raise InputError(f"--rate: must be > 0, got {args.rate:g}")
    if args.tolerance is None:
        return
    if fmt != "joint-trajectory":
        raise InputError(f"--tolerance: sets the waypoints of --format joint-trajectory; {fmt} has uniform samples")
    if args.rate is not None:
        raise InputError("--tolerance: goes with waypoints; --rate asks for uniform samples instead (give one)")
    if not args.tolerance >= export.MIN_TOLERANCE:
        raise InputError(
            f"--tolerance: must be >= {export.MIN_TOLERANCE:g} rad (below it the check measures round-off), "
            f"got {args.tolerance:g}"
        )


def run(args: argparse.Namespace) -> int:
    from pipeline.io import export

    out = _out_file(args.out)
    fmt = export.resolve_format(out, args.format)
    if fmt == "npz" and out is None:
        raise InputError("--format npz: a binary format, needs --out FILE")
    _check_sampling(args, fmt)
    source = Path(args.source)
    if not source.exists():
        raise InputError(f"{source}: file does not exist")
    if _is_saved_result(source):
        if args.task is None:
            raise InputError(f"{source}: a saved result; --task TASK names the task it was solved for")
        for attr, flag in common.FIXED_BY_A_RESULT:  # --dynamics still applies: its torques
            if getattr(args, attr, None) not in (None, False):
                raise InputError(f"{flag}: does not apply to a saved result (its program is fixed)")
        program, robot, meta, failure = _from_result(args, source, fmt)
    else:
        if args.task is not None:
            raise InputError(f"--task: {source} is itself a task file; --task goes with a saved result")
        program, robot, meta, failure = _from_task(args, source, fmt)
    samples = export.sample_for(program, robot, fmt, args.rate, args.tolerance)
    data = export.render(samples, fmt, meta)
    if out is None:
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
    else:
        try:
            export.write_samples(out, samples, fmt, meta)
        except OSError as exc:
            raise InputError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    common.say(f"{'wrote ' + str(out) if out else fmt + ' on stdout'}: {_describe(samples)}")
    if samples.waypoints is not None and not samples.waypoints.within:  # round-off: a tolerance near its floor
        common.say("warning: the waypoints' interpolation is beyond the tolerance (no interval is halved below 0.1 ms)")
    if failure is not None:
        print(f"error: {failure}; the motion is still exported", file=sys.stderr)
        return common.EXIT_NOT_CONVERGED
    return common.EXIT_OK


def _describe(samples) -> str:
    """What was written: the samples' count and rate, or the waypoints and their errors."""
    t = samples.time
    report = samples.waypoints
    if report is not None:
        h, (dp, dv, da) = report.spacing, report.max_error.max(axis=1)
        return (
            f"{report.count} waypoints over t = 0 ... {samples.duration_s:.6g} s ({report.count / t[-1]:.3g} per "
            f"second, {1e3 * h.min():.3g} to {1e3 * h.max():.3g} ms apart); their quintic interpolation is within "
            f"{dp:.2g} of the motion (asked {report.tolerance:g}), velocities {dv:.2g}, accelerations {da:.2g} "
            "(rad, rad/s, rad/s^2; m for slides)"
        )
    last = t[-1] - t[-2] if t.size > 1 else 0.0
    step = 1.0 / samples.rate_hz
    note = "" if abs(last - step) <= 1e-9 * step else f"; the last step is {last:.6g} s so that t = T is a sample"
    return f"{t.size} samples at {samples.rate_hz:g} Hz, t = 0 ... {samples.duration_s:.6g} s{note}"


def _uniform(args: argparse.Namespace, fmt: str) -> bool:
    """Whether the export holds uniform samples (a rate), not waypoints."""
    return args.rate is not None or fmt != "joint-trajectory"


def _from_task(args: argparse.Namespace, source: Path, fmt: str):
    """The task's solved program, the arm, the export's metadata, and why it failed (None: converged)."""
    from pipeline.io import export
    from pipeline.tasks import bindings

    args.task = str(source)
    exp = common.experiment(args)
    if args.multistart and not exp.spec.free_T:
        raise InputError("--multistart: needs --free-T (or free_T = true in the task file)")
    if _uniform(args, fmt):  # the size check comes before the solve; free T is checked again after it
        export.check_size(exp.spec.T, args.rate or export.DEFAULT_RATE, exp.robot.n)
    result, _ = bindings.solve_experiment(exp, args.multistart, log=common.say)
    if result is None:
        raise NotConvergedError("no start of the multi-start converged: nothing to export")
    meta = {
        "source": str(source),
        "task": exp.task.name,
        "objective": result.objective,
        "objective_value": result.objective_value,
        "status": result.status.value,
        "dynamics": exp.dynamics.name,
    }
    return result, exp.robot, meta, None if result.converged else common.not_converged(result)


def _from_result(args: argparse.Namespace, source: Path, fmt: str):
    """A saved result's program, the arm, the export's metadata, and why it failed (None: converged)."""
    from pipeline.io import export
    from pipeline.tasks.experiment import prepare
    from pipeline.tasks.results import load_result, saved_program
    from pipeline.tasks.schema import load_task, with_overrides

    task = load_task(args.task)
    if args.dynamics is not None:
        task = with_overrides(task, dynamics=args.dynamics)
    exp = prepare(task)
    common.name_kernels(exp)
    saved = load_result(source, exp.task.model, exp.robot.joint_names)
    if _uniform(args, fmt):
        export.check_size(saved.T, args.rate or export.DEFAULT_RATE, exp.robot.n)
    program = saved_program(saved, exp)
    meta = {
        "source": str(source),
        "task": exp.task.name,
        "status": program.status.value,
        "dynamics": exp.dynamics.name,
    }
    failure = None if program.converged else f"the saved result did not converge (status {program.status.value})"
    return program, exp.robot, meta, failure
