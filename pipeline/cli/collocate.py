"""``collocate``: the reference optimum by direct collocation (CasADi + IPOPT)."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

import numpy as np

from pipeline.cli import common
from pipeline.errors import InputError

if TYPE_CHECKING:
    from pipeline.solvers.collocation import Guess
    from pipeline.tasks.experiment import Experiment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "collocate",
        help="the reference optimum by direct collocation (CasADi + IPOPT)",
        description="Solve a task's problem (its objective, boundary conditions, T fixed or free) by "
        "Hermite-Simpson direct collocation: the true optimum the Ritz solves are measured against. "
        "Only the problem applies: the Ritz settings (terms, base, quadrature) do not.",
    )
    common.add_task_flags(p)
    p.add_argument("--mesh", dest="nodes_col", type=int, default=100, metavar="N", help="mesh points (default 100)")
    p.add_argument(
        "--refine", action="store_true", help="also solve on 50, 100, 200, 400 points and report the mesh convergence"
    )
    p.add_argument(
        "--start",
        metavar="FILE",
        help="start from a saved `solve --json` motion instead of the task's base motion (the problem may "
        "have several local optima: this finds the one nearest the Ritz solution, to compare the two)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.solvers import collocation, refinement

    if args.nodes_col < 2:
        raise InputError(f"--mesh: must be >= 2, got {args.nodes_col}")
    exp = common.experiment(args)
    common.warn_unlimited(exp)
    start = _start(args.start, exp) if args.start else None
    if args.refine:
        nodes = tuple(sorted({args.nodes_col, *refinement.REFINE_NODES}))
        results = refinement.refine(exp.spec, exp.robot, nodes, log=common.say, initial=start)
        conv = refinement.mesh_convergence(results)
        result = results[list(conv.nodes).index(args.nodes_col)]
    else:
        result, conv = collocation.collocate(exp.spec, exp.robot, args.nodes_col, initial=start), None
        results = [result]
    from pipeline.problem.limits import usage_of_samples

    order = np.argsort(np.concatenate([result.t, result.t_mid]))
    points = [
        np.concatenate([a, b], axis=-1)[..., order]
        for a, b in (
            (result.t, result.t_mid),
            (result.q, result.q_mid),
            (result.qd, result.qd_mid),
            (result.qdd, result.qdd_mid),
            (result.tau, result.tau_mid),
        )
    ]
    use = usage_of_samples(exp.limits, *points, jerk=_jerks(result) if np.any(exp.limits.limited("jerk")) else None)
    out = {
        "task": exp.task.name,
        "joints": list(exp.robot.joint_names),
        "start": str(args.start) if args.start else "base motion",
        **result.to_dict(),
        "limits": {"enforced": exp.spec.bounds is not None, "checked_at": "collocation points", **use.to_dict()},
        **({"unlimited": list(common.unlimited_joints(exp))} if exp.spec.objective == "time" else {}),
    }
    if conv is not None:
        out["mesh_refinement"] = conv.to_dict()
    if args.json:
        common.print_json(out)
    else:
        print(f"task        {exp.task.name}  ({exp.task.path})")
        print(
            f"collocation Hermite-Simpson, {result.nodes} mesh points, objective {result.objective}, "
            f"T = {result.T:.5f} s ({'optimised' if result.free_T else 'fixed'})"
        )
        print(f"start       {args.start or 'the base motion'}")
        print(f"value       {result.objective_value:.8f}")
        print(
            f"IPOPT       {result.status.value} ({result.ipopt_status}): {result.iterations} iterations, "
            f"solve {result.solve_seconds:.3f} s (build {result.build_seconds:.3f} s)"
        )
        print(f"limits      {use.describe()} (at the collocation points)")
        if conv is not None:
            print("mesh        " + ", ".join(f"N={n}: {v:.8f}" for n, v in zip(conv.nodes, conv.values, strict=True)))
            print(
                f"converged   {conv.converged} (observed order {conv.observed_order}, extrapolated {conv.extrapolated})"
            )
    failure = _failure(result, results, conv)
    if failure is None:
        return common.EXIT_OK
    print(f"error: {failure}", file=sys.stderr)
    return common.EXIT_NOT_CONVERGED


def _jerks(result) -> np.ndarray:
    """The jerks of a collocation motion at its points in time order (nodes, midpoints): the
    acceleration is quadratic on each interval, so its slope is exact at the midpoint and, at a
    node, the larger of the two intervals' end slopes."""
    a0, am, a1 = result.qdd[:, :-1], result.qdd_mid, result.qdd[:, 1:]
    h = np.diff(result.t)
    left, right, mid = (4 * am - 3 * a0 - a1) / h, (a0 - 4 * am + 3 * a1) / h, (a1 - a0) / h
    at_node = np.zeros_like(result.qdd)
    at_node[:, :-1], at_node[:, -1] = left, right[:, -1]
    inner = np.abs(right[:, :-1]) > np.abs(left[:, 1:])
    at_node[:, 1:-1] = np.where(inner, right[:, :-1], left[:, 1:])
    out = np.empty((result.qdd.shape[0], 2 * result.qdd.shape[1] - 1))
    out[:, 0::2], out[:, 1::2] = at_node, mid
    return out


def _failure(result, results, conv) -> str | None:
    """Why the command exits 1, in one line (None: it does not): the mesh asked for did not
    converge, another mesh of the refinement did not, or the refinement did not settle."""

    def ipopt(r) -> str:
        return f"{r.status.value} (IPOPT: {r.ipopt_status}) after {r.iterations} iterations"

    if not result.converged:
        return f"the collocation on {result.nodes} mesh points did not converge: {ipopt(result)}"
    if conv is None or conv.converged:
        return None
    failed = [r for r in results if not r.converged]
    if failed:
        return "the mesh refinement did not settle: " + "; ".join(
            f"the collocation on {r.nodes} mesh points did not converge: {ipopt(r)}" for r in failed
        )
    return f"the mesh refinement did not settle: {conv.why_not()}"


START_SAMPLES = 401  # samples of the saved motion the collocation start is interpolated from


def _start(path: str, exp: Experiment) -> Guess:
    """The collocation start from a saved ``solve --json``: its motion sampled densely."""
    from dataclasses import replace

    from pipeline.solvers.collocation import guess_from_weights
    from pipeline.tasks.results import load_result

    saved = load_result(path, exp.task.model, exp.robot.joint_names)
    if not exp.spec.free_T and abs(saved.T - exp.spec.T) > 1e-9 * exp.spec.T:
        raise InputError(f"{path}: T: the saved motion takes {saved.T:g} s, the problem {exp.spec.T:g} s (fixed)")
    spec = replace(exp.spec, terms=saved.terms, base=saved.base, n_terms=saved.weights.shape[1], T=saved.T)
    return guess_from_weights(spec, saved.weights, saved.T, START_SAMPLES)
