"""``solve``: optimise a task's motion program (Ritz expansion + SUMT)."""

from __future__ import annotations

import argparse
import sys

from pipeline.cli import common
from pipeline.ritz.expansion import FAMILIES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve",
        help="optimise a task's motion program (Ritz expansion + SUMT)",
        description="Optimise a task's motion program. Flags override the task file.\n\nterm families:\n"
        + "\n".join(f"  {name:<9} {fam.description}" for name, fam in FAMILIES.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    common.add_task_flags(p)
    common.add_ritz_flags(p)
    p.set_defaults(func=run)


def weight_unit(family: str, m: int, base: str) -> str:
    """The unit of a family's weights: its terms are ``T**power(j)`` times a shape, so rad/s^power."""
    from pipeline.ritz.expansion import family_of

    powers = {family_of(family, base).power(j) for j in range(1, m + 1)}
    if powers == {0}:
        return "rad"
    if len(powers) == 1:
        return f"rad/s^{powers.pop()}"
    return f"rad/s^{min(powers)} ... rad/s^{max(powers)}, one power per term"


def limits_record(exp, states, T: float, jerks=None) -> tuple[dict, str]:
    """The motion's use of every limit (JSON) and the text line that says which binds."""
    from pipeline.problem.limits import usage

    u = usage(exp.limits, states, exp.dynamics, T, jerks=jerks)
    return {"enforced": exp.spec.bounds is not None, **u.to_dict()}, u.describe()


def _clearance(exp, result) -> dict:
    from pipeline.tasks.obstacles import clearance_record

    return clearance_record(exp.task, exp.robot, result.states, result.T)


def _cartesian(exp, result) -> dict:
    from pipeline.tasks.obstacles import cartesian_record

    return cartesian_record(exp, result.states, result.T)


def result_record(exp, result) -> dict:
    """What ``solve --json`` prints about a result (and ``simulate --result`` reads back)."""
    from pipeline.tasks.results import model_digest

    limits, _ = limits_record(exp, result.states, result.T, getattr(result, "jerks", None))
    return {
        "task": exp.task.name,
        "model": str(exp.task.model),
        "model_sha256": model_digest(exp.task.model),
        "dynamics": exp.dynamics.name,
        "backend": getattr(exp.dynamics, "backend", "python"),
        "joints": list(exp.robot.joint_names),
        "notes": list(exp.robot.notes),
        "end_effector": exp.robot.end_effector.describe() if exp.robot.end_effector else None,
        "payload": exp.task.payload.to_dict() if exp.task.payload is not None else None,
        **result.to_dict(),
        "limits": limits,
        **({"clearance": _clearance(exp, result)} if exp.task.obstacles else {}),
        **({"cartesian": _cartesian(exp, result)} if exp.task.cartesian else {}),
        **({"unlimited": list(common.unlimited_joints(exp))} if exp.spec.objective == "time" else {}),
    }


def run(args: argparse.Namespace) -> int:
    from pipeline.errors import InputError
    from pipeline.problem.objectives import describe
    from pipeline.status import SolveStatus
    from pipeline.tasks import bindings

    exp = common.experiment(args)
    if args.multistart and not exp.spec.free_T:
        raise InputError("--multistart: needs --free-T (or free_T = true in the task file)")
    common.warn_unlimited(exp)
    result, starts = bindings.solve_experiment(exp, args.multistart, log=common.say)
    minima = starts if args.multistart else []
    if args.multistart:
        starts = []
    if result is None:  # a multi-start none of whose starts converged
        out = {
            "task": exp.task.name,
            "converged": False,
            "status": SolveStatus.NO_START_CONVERGED.value,
            "local_minima": [],
        }
        if args.json:
            common.print_json(out)
        print("error: no start of the multi-start converged", file=sys.stderr)
        return common.EXIT_NOT_CONVERGED
    out = result_record(exp, result)
    if starts:
        out["starts"] = [
            {
                "start_T": r.start_T,
                "T": r.T,
                "objective_value": r.objective_value,
                "weights": r.weights.tolist(),
                "converged": r.converged,
                "status": r.status.value,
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
        common.print_json(out)
        return _exit(exp, result)
    s = result.spec
    print(f"task      {exp.task.name}  ({exp.task.path})")
    backend = getattr(exp.dynamics, "backend", "python")
    engine = result.extra.get("engine")
    print(f"model     {exp.task.model.name}, dynamics: {exp.dynamics.name} ({backend}); engine: {engine}")
    auto = result.extra.get("auto_terms", False)
    chosen = ""
    if auto:
        counts = ", ".join(str(h["n_terms"]) for h in result.extra["terms_history"])
        estimate = result.extra.get("terms_error_estimate")
        est = "-" if estimate is None else f"{estimate:.1e}"
        chosen = f" (automatic, tried {counts}: estimated relative error {est}, asked {s.terms_rtol:g})"
    print(f"program   {s.base} base + {s.n_terms} {s.terms} term(s) per joint{chosen}")
    print(f"objective {s.objective}: {describe(s.objective)}")
    if minima:
        print("local minima (systematic multi-start: each starting time with zero and random weights):")
        print("        T [s]     objective   starts")
        for lm in minima:
            print(f"  {lm.T:11.5f} {lm.objective_value:13.5f}   {len(lm.starts)}")
    if starts:
        print("multi-start over T (weights start at 0):")
        print("   start T      T [s]     objective  status")
        for r in starts:
            print(f"  {r.start_T:8.3f} {r.T:10.4f} {r.objective_value:13.5f}  {r.status.value}")
    print(f"T         {result.T:.5f} s ({'optimised' if s.free_T else 'fixed'})")
    print(f"value     {result.objective_value:.6f}")
    print(
        f"solver    {result.status.value}: {result.iterations} Newton iterations, "
        f"{result.outer_iterations} SUMT stage(s), {result.solve_seconds:.3f} s"
        + (f" ({result.message})" if result.message else "")
    )
    if s.n_terms:
        print(f"weights   ({weight_unit(s.terms, s.n_terms, s.base)}; m for rad on slide joints), one row per joint")
        for name, row in zip(exp.robot.joint_names, result.weights, strict=True):
            print(f"  {name:>10} {common.fmt_row(row)}")
    peaks = ", ".join(f"{n} {v:.3f}" for n, v in zip(exp.robot.joint_names, result.peak_torque, strict=True))
    print(f"peak |torque| (N m; N for slides): {peaks}")
    for note in exp.robot.notes:
        print(f"note      {note}")
    limits_line = limits_record(exp, result.states, result.T)[1]
    print(f"limits    {limits_line}" + ("" if exp.spec.bounds else " (not imposed)"))
    return _exit(exp, result, limits_line)


def _exit(exp, result, limits_line: str | None = None) -> int:
    """The exit status of a solve, after the one ``error:`` line that says why it is not 0."""
    if result.converged:
        return common.EXIT_OK
    if result.status.value == "infeasible":
        # no motion of this program keeps within the limits (phase 1's least violation may be the
        # traveling time's own range, which the limits' line cannot say)
        s = result.spec
        past_T = s.free_T and not s.T_allowed(result.T)
        where = f"T = {result.T:.4g} s" + (
            f" (outside the allowed T range {s.T_min:g} to {'inf' if s.T_max is None else f'{s.T_max:g}'} s)"
            if past_T
            else ""
        )
        if limits_line is None:
            limits_line = limits_record(exp, result.states, result.T)[1]
        line = f"no motion of this program keeps within the limits at {where}; the best found: {limits_line}"
    else:
        line = common.not_converged(result)
    print(f"error: {line}", file=sys.stderr)
    return common.EXIT_NOT_CONVERGED
