"""Command line: ``python -m pipeline COMMAND ...``.

Exit status: 0 success; 1 a solve that did not converge (its result is still printed);
2 bad input (one line on stderr naming the file, key or flag and what is wrong).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.expansion import FAMILIES

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2 (no usage dump)."""

    def error(self, message: str):  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def _add_program_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help="task file (TOML)")
    p.add_argument("--n-terms", type=int, help="terms added to the base, per joint (0 = base only)")
    p.add_argument("--terms", metavar="FAMILY", help=f"term family: {', '.join(FAMILIES)} (described above)")
    p.add_argument("--base", help="base function: half-cosine (appendix) or cubic (Eq. 18)")
    p.add_argument("--objective", help="effort | abs | peak | energy (thesis objectives 1-4)")
    p.add_argument("--dynamics", help="analytic (Eqs. 8-12) or mujoco (mj_inverse)")
    p.add_argument("--quadrature", help="gauss-legendre (default) or romberg (the appendix's)")
    p.add_argument("--nodes", type=int, help="Gauss-Legendre nodes")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--T", type=_finite_float, metavar="SECONDS", help="fixed traveling time")
    group.add_argument("--free-T", action="store_true", help="optimise the traveling time too")
    p.add_argument(
        "--T-start",
        type=_finite_float,
        nargs="+",
        metavar="S",
        help="starting times for --free-T (multi-start)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--multistart",
        action="store_true",
        help="with --free-T: systematic multi-start (each starting time, or a spread from T/4 to 4T, "
        "with zero and random weights), distinct local minima listed",
    )


def _experiment(args: argparse.Namespace):
    from pipeline.experiment import prepare
    from pipeline.task import load_task, with_overrides

    task = load_task(args.task)
    if args.T_start is not None and not args.free_T:
        raise InputError("--T-start: needs --free-T")
    task = with_overrides(
        task,
        n_terms=args.n_terms,
        terms=args.terms,
        base=args.base,
        objective=args.objective,
        dynamics=args.dynamics,
        quadrature=args.quadrature,
        nodes=args.nodes,
        T=args.T,
        free_T=True if args.free_T else (False if args.T is not None else None),
        T_starts=args.T_start,
    )
    return prepare(task)


def _solve_experiment(exp, multistart: bool = False):
    from pipeline import program

    p = exp.task.program
    if exp.spec.free_T and multistart:
        minima = program.find_local_minima(exp.spec, exp.dynamics, p.T_starts or None)
        if not minima:
            raise InputError(f"{exp.task.path}: no start of the multi-start converged")
        return minima[0].result, minima
    if exp.spec.free_T:
        starts = p.T_starts or (p.T,)
        results = program.solve_multistart(exp.spec, exp.dynamics, starts)
        return program.best(results), results
    return program.solve(exp.spec, exp.dynamics), []


def _fmt_row(values: Sequence[float], fmt: str = "{:11.5f}") -> str:
    return " ".join(fmt.format(v) for v in values)


def cmd_solve(args: argparse.Namespace) -> int:
    from pipeline.program import OBJECTIVES

    exp = _experiment(args)
    if args.multistart and not exp.spec.free_T:
        raise InputError("--multistart: needs --free-T (or free_T = true in the task file)")
    result, starts = _solve_experiment(exp, args.multistart)
    minima = starts if args.multistart else []
    if minima:
        starts = []
    out = {
        "task": exp.task.name,
        "model": str(exp.task.model),
        "dynamics": exp.dynamics.name,
        "joints": list(exp.robot.joint_names),
        **result.to_dict(),
    }
    if starts:
        out["starts"] = [
            {
                "start_T": r.start_T,
                "T": r.T,
                "objective_value": r.objective_value,
                "weights": r.weights.tolist(),
                "converged": r.converged,
                "iterations": r.iterations,
            }
            for r in starts
        ]
    if minima:
        out["local_minima"] = [
            {
                "T": lm.T,
                "objective_value": lm.objective_value,
                "weights": lm.result.weights.tolist(),
                "starts": [{"start_T": t, "weights": kind} for t, kind in lm.starts],
            }
            for lm in minima
        ]
    if args.json:
        print(json.dumps(out))
    else:
        s = result.spec
        print(f"task      {exp.task.name}  ({exp.task.path})")
        print(f"model     {exp.task.model.name}, dynamics: {exp.dynamics.name}")
        print(f"program   {s.base} base + {s.n_terms} {s.terms} term(s) per joint")
        print(f"objective {s.objective}: {OBJECTIVES[s.objective]}")
        if minima:
            print("local minima (systematic multi-start: each starting time with zero and random weights):")
            print("        T [s]     objective   starts")
            for lm in minima:
                print(f"  {lm.T:11.5f} {lm.objective_value:13.5f}   {len(lm.starts)}")
        if starts:
            print("multi-start over T (weights start at 0):")
            print("   start T      T [s]     objective  converged")
            for r in starts:
                print(f"  {r.start_T:8.3f} {r.T:10.4f} {r.objective_value:13.5f}  {r.converged}")
        print(f"T         {result.T:.5f} s ({'optimised' if s.free_T else 'fixed'})")
        print(f"value     {result.objective_value:.6f}")
        print(
            f"solver    {result.solver_status}: {result.iterations} Newton iterations, "
            f"{result.outer_iterations} SUMT stage(s), {result.solve_seconds:.3f} s"
        )
        if s.n_terms:
            print("weights   (rad; m for slide joints), one row per joint")
            for name, row in zip(exp.robot.joint_names, result.weights, strict=True):
                print(f"  {name:>10} {_fmt_row(row)}")
        peaks = ", ".join(f"{n} {v:.3f}" for n, v in zip(exp.robot.joint_names, result.peak_torque, strict=True))
        print(f"peak |torque| (N m; N for slides): {peaks}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def _load_result(path: str, exp) -> tuple[np.ndarray, float, dict]:
    """Weights, T and program settings from a saved ``solve --json`` output."""
    try:
        with open(path, encoding="utf-8") as f:
            saved = json.load(f)
    except FileNotFoundError:
        raise InputError(f"{path}: result file does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a JSON result of `solve --json`: {exc}") from None
    if not isinstance(saved, dict):
        raise InputError(f"{path}: not a JSON result of `solve --json` (expected an object)")
    for key in ("weights", "T", "terms", "base"):
        if key not in saved:
            raise InputError(f"{path}: {key}: missing key (expected the output of `solve --json`)")
    try:
        weights = np.array(saved["weights"], dtype=float).reshape(exp.robot.n, -1)
        T = float(saved["T"])
    except (TypeError, ValueError):
        raise InputError(
            f"{path}: weights: expected {exp.robot.n} lists of numbers (one per joint) and a number T"
        ) from None
    if not (math.isfinite(T) and T > 0) or not np.all(np.isfinite(weights)):
        raise InputError(f"{path}: T and weights must be finite, T > 0")
    if saved["terms"] not in FAMILIES:
        raise InputError(f"{path}: terms: unknown value {saved['terms']!r}")
    return weights, T, {"terms": saved["terms"], "base": saved["base"], "n_terms": weights.shape[1]}


def cmd_simulate(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from pipeline import simulate
    from pipeline.task import simulation_settings

    exp = _experiment(args)
    settings = simulation_settings(exp.task)
    controller = args.controller or settings.get("controller", "feedforward")
    dt = args.dt if args.dt is not None else settings.get("dt", simulate.DEFAULT_DT)
    kp = args.kp if args.kp is not None else settings.get("kp", simulate.DEFAULT_KP)
    kd = args.kd if args.kd is not None else settings.get("kd", simulate.DEFAULT_KD)
    for flag, value in (("--dt", dt), ("--kp", kp), ("--kd", kd)):
        if not value > 0:
            raise InputError(f"{flag}: must be > 0, got {value}")
    simulate.check_simulatable(exp.robot)
    if args.result:
        weights, T, prog = _load_result(args.result, exp)
        exp.spec = replace(exp.spec, **prog, T=T, free_T=False)
        plan_info = {"source": args.result, "T": T, "weights": weights.tolist()}
        converged = True
    else:
        result, _ = _solve_experiment(exp)
        weights, T = result.weights, result.T
        exp.spec = result.spec
        plan_info = {
            "objective": result.objective,
            "objective_value": result.objective_value,
            "T": T,
            "weights": weights.tolist(),
            "converged": result.converged,
        }
        converged = result.converged
    sim = simulate.simulate_experiment(exp, weights, T, controller, dt, kp, kd)
    written = []
    if args.out:
        from pipeline import program
        from pipeline.report_outputs import SAMPLES, write_experiment_files
        from pipeline.trajectory import from_states

        t = np.linspace(0.0, T, SAMPLES)
        plan = from_states("optimal", exp.robot, exp.dynamics, t, program.states(exp.spec, weights, T, t))
        metadata = {"task": str(exp.task.path), "plan": plan_info, "simulation": sim.to_dict()}
        written = write_experiment_files(
            Path(args.out), exp.task.path.stem, exp.robot, [plan, sim.to_trajectory(exp.robot)], metadata
        )
    out = {
        "task": exp.task.name,
        "joints": list(exp.robot.joint_names),
        **sim.to_dict(),
        "kp": kp,
        "kd": kd,
        "analytic": sim.analytic_name,
        "plan": plan_info,
        "files": [str(p) for p in written],
    }
    if args.json:
        print(json.dumps(out))
    else:
        unit = ["rad" if k == "hinge" else "m" for k in exp.robot.joint_kinds]
        print(f"task       {exp.task.name}  ({exp.task.path})")
        print(f"plan       T = {T:.5f} s, weights from {args.result or 'a fresh solve'}")
        print(f"controller {controller}, RK4, dt = {sim.dt:g} s (kp = {kp:g}, kd = {kd:g})")
        print(f"torques    applied vs {sim.analytic_name} of the plan")
        print("              joint  max |torque diff|  max |q err|   rms |q err|   end q err    end qd err")
        for i, name in enumerate(exp.robot.joint_names):
            print(
                f"  {name:>17}  {sim.max_torque_error[i]:15.3e}  {sim.max_tracking_error[i]:11.3e}  "
                f"{sim.rms_tracking_error[i]:11.3e}  {sim.end_position_error[i]:11.3e}  "
                f"{sim.end_velocity_error[i]:11.3e}  ({unit[i]})"
            )
    return EXIT_OK if converged else EXIT_NOT_CONVERGED


def cmd_standard(args: argparse.Namespace) -> int:
    from pipeline import standard
    from pipeline.experiment import prepare
    from pipeline.task import load_task, with_overrides

    task = load_task(args.task)
    if args.dynamics:
        task = with_overrides(task, dynamics=args.dynamics)
    if args.T is not None and not args.T > 0:
        raise InputError(f"--T: must be a positive number, got {args.T}")
    for T in args.sweep or ():
        if not T > 0:
            raise InputError(f"--sweep: every traveling time must be > 0, got {T}")
    exp = prepare(task)
    settings = standard.settings(exp.task)
    sweep_Ts = args.sweep if args.sweep is not None else None
    if sweep_Ts is None and settings.T_sweep and args.T is None:
        sweep_Ts = list(settings.T_sweep)
    written = []
    if args.out:
        from pipeline.report_outputs import SAMPLES, write_experiment_files

        T_out = args.T if args.T is not None else None
        traj = standard.to_trajectory(exp, T_out, args.law, samples=SAMPLES, kinematics=args.kinematics)
        metadata = {
            "task": str(exp.task.path),
            "standard": standard.evaluate_standard(exp, T_out, args.law, kinematics=args.kinematics).to_dict(),
        }
        written = write_experiment_files(Path(args.out), f"{exp.task.path.stem}_standard", exp.robot, [traj], metadata)
    if sweep_Ts:
        out = standard.sweep(exp, sweep_Ts, args.law, kinematics=args.kinematics)
        best = next(r for r in out["sweep"] if r["T"] == out["best_T"])
        out = {"task": exp.task.name, **best, **out}
    else:
        out = {
            "task": exp.task.name,
            **standard.evaluate_standard(exp, args.T, args.law, kinematics=args.kinematics).to_dict(),
        }
    out["files"] = [str(p) for p in written]
    if args.json:
        print(json.dumps(out))
        return EXIT_OK
    print(f"task      {exp.task.name}  ({exp.task.path})")
    print(f"standard  straight end-effector line, {out['law']} law ({args.kinematics} kinematics)")
    rows = out.get("sweep") or [out]
    print("       T [s]   objective 1   objective 2   peak |torque| per joint [N m]")
    for r in rows:
        peaks = " ".join(f"{v:8.3f}" for v in r["peak_torque"])
        print(f"  {r['T']:10.4f} {r['objective_value']:13.3f} {r['abs_objective']:13.4f}   {peaks}")
    if "best_T" in out:
        print(f"least objective 1 at T = {out['best_T']:.4f} s")
    return EXIT_OK


def cmd_collocate(args: argparse.Namespace) -> int:
    from pipeline import collocation

    exp = _experiment(args)
    if args.nodes_col < 2:
        raise InputError(f"--mesh: must be >= 2, got {args.nodes_col}")
    if args.refine:
        results = collocation.refine(exp.spec, exp.robot, tuple(sorted({args.nodes_col, *collocation.REFINE_NODES})))
        conv = collocation.mesh_convergence(results)
        result = results[-1] if args.nodes_col not in conv.nodes else results[list(conv.nodes).index(args.nodes_col)]
    else:
        result, conv = collocation.collocate(exp.spec, exp.robot, args.nodes_col), None
    out = {"task": exp.task.name, **result.to_dict()}
    if conv is not None:
        out["mesh_refinement"] = conv.to_dict()
    if args.json:
        print(json.dumps(out))
    else:
        print(f"task        {exp.task.name}  ({exp.task.path})")
        print(
            f"collocation Hermite-Simpson, {result.nodes} mesh points, objective {result.objective}, "
            f"T = {result.T:.5f} s ({'optimised' if result.free_T else 'fixed'})"
        )
        print(f"value       {result.objective_value:.8f}")
        print(
            f"IPOPT       {result.status}: {result.iterations} iterations, solve {result.solve_seconds:.3f} s "
            f"(build {result.build_seconds:.3f} s)"
        )
        if conv is not None:
            print("mesh        " + ", ".join(f"N={n}: {v:.8f}" for n, v in zip(conv.nodes, conv.values, strict=True)))
            print(
                f"converged   {conv.converged} (observed order {conv.observed_order}, extrapolated {conv.extrapolated})"
            )
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def cmd_bench(args: argparse.Namespace) -> int:
    from pipeline import bench

    result = bench.run(log=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(json.dumps(result) if args.json else bench.format_table(result))
    return EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    from pipeline import reproduce

    return reproduce.main(out_dir=args.out, quick=args.quick)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pipeline", description="Optimal motion programming of robot arms")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser(
        "solve",
        help="optimise a task's motion program (Ritz expansion + SUMT)",
        description="Optimise a task's motion program. Flags override the task file.\n\nterm families:\n"
        + "\n".join(f"  {name:<9} {fam.description}" for name, fam in FAMILIES.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_program_flags(p)
    p.set_defaults(func=cmd_solve)
    p = sub.add_parser(
        "simulate",
        help="solve a task (or take a saved result) and replay it in MuJoCo",
        description="Replay a motion program in MuJoCo (RK4) under inverse-dynamics torque control and "
        "compare the applied torques with the analytic ones (Eqs. 8-12 for the thesis's arms).",
    )
    _add_program_flags(p)
    p.add_argument(
        "--controller",
        choices=("feedforward", "computed-torque"),
        help="feedforward: mj_inverse of the plan, open loop (default); computed-torque: "
        "M(q)(qdd + Kd e' + Kp e) + bias",
    )
    p.add_argument("--dt", type=_finite_float, metavar="SECONDS", help="time step (default 0.0005 s)")
    p.add_argument("--kp", type=_finite_float, help="computed-torque position gain, 1/s^2 (default 1e4)")
    p.add_argument("--kd", type=_finite_float, help="computed-torque velocity gain, 1/s (default 200)")
    p.add_argument("--result", metavar="FILE", help="a saved `solve --json` output instead of a fresh solve")
    p.add_argument("--out", metavar="DIR", help="write the experiment's .mcap, .rrd and figures into DIR")
    p.set_defaults(func=cmd_simulate)
    p = sub.add_parser(
        "standard",
        help="the industry's standard motion of a task: straight line + motion law",
        description="The standard motion of a task (thesis section 3.7): the end effector on the straight "
        "line between the workstations, driven by a motion law; objectives 1 and 2 and peak torques.",
    )
    p.add_argument("task", help="task file (TOML)")
    p.add_argument("--T", type=_finite_float, metavar="SECONDS", help="traveling time (default: the task's)")
    p.add_argument(
        "--law",
        choices=("modified-trapezoid", "quintic-joint"),
        help="modified-trapezoid (Soni) along the line (default), or quintic-joint: a joint-space quintic, for any arm",
    )
    p.add_argument("--sweep", type=_finite_float, nargs="+", metavar="T", help="evaluate at each traveling time")
    p.add_argument(
        "--kinematics",
        choices=("mujoco", "thesis"),
        default="mujoco",
        help="Jdot qd from MuJoCo (default) or the thesis's printed Eqs. 23 / 18",
    )
    p.add_argument("--dynamics", help="analytic (Eqs. 8-12) or mujoco (mj_inverse)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", metavar="DIR", help="write the standard motion's .mcap, .rrd and figures into DIR")
    p.set_defaults(func=cmd_standard)
    p = sub.add_parser(
        "collocate",
        help="the reference optimum by direct collocation (CasADi + IPOPT)",
        description="Solve a task's problem (its objective, boundary conditions, T fixed or free) by "
        "Hermite-Simpson direct collocation: the true optimum the Ritz solves are measured against.",
    )
    _add_program_flags(p)
    p.add_argument("--mesh", dest="nodes_col", type=int, default=100, metavar="N", help="mesh points (default 100)")
    p.add_argument(
        "--refine", action="store_true", help="also solve on 50, 100, 200, 400 points and report the mesh convergence"
    )
    p.set_defaults(func=cmd_collocate)
    p = sub.add_parser("bench", help="time the Ritz solve against collocation on the thesis's tasks")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_bench)
    p = sub.add_parser("reproduce", help="run the thesis's experiments and write the report")
    p.add_argument("--out", default="outputs", help="output folder (default: outputs)")
    p.add_argument("--quick", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    np.seterr(all="ignore")  # non-finite values are detected and reported, not warned about
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
