"""The solve driver: one Ritz solve of a fixed term count, with its rule checks and exchange
rounds; automatic term counts through :mod:`pipeline.solvers.auto_terms`."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import InputError
from pipeline.problem.program import check_program, program_terms
from pipeline.problem.spec import ProgramSpec
from pipeline.problem.terms import Term
from pipeline.ritz import quadrature
from pipeline.ritz.expansion import family_of
from pipeline.ritz.rules import RULE_ROUNDS, auto_nodes, constraint_nodes, integral_rule, settled
from pipeline.solvers import sumt
from pipeline.solvers.auto_terms import solve_auto
from pipeline.solvers.engine import CompiledNLP, blas_threads, python_reason, use_compiled, warm_up
from pipeline.solvers.exchange import EXCHANGE_ROUNDS, exchange
from pipeline.solvers.nlp import MotionNLP
from pipeline.solvers.result import ProgramResult, objective_value, peak_samples
from pipeline.solvers.settling import (
    ABS_VALUE_RTOL,
    doubled_terms,
    friction_windows,
    presettled_size,
    romberg_level,
    rule_rtol,
    rule_value,
)
from pipeline.solvers.starts import minimize
from pipeline.status import SolveStatus
from pipeline.util import budget

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics

RESTART_MARGIN = 1e-3  # a re-solve's epigraph variables start this close above their rows (nearly optimal)


def solve(
    spec: ProgramSpec,
    dyn: Dynamics,
    c0: np.ndarray | None = None,
    T0: float | None = None,
    options: sumt.Options | None = None,
    engine: str = "auto",
    log: Callable[[str], None] | None = None,
) -> ProgramResult:
    """One SUMT solve of ``spec`` from weights ``c0`` (default 0) and time ``T0`` (default spec.T).

    The program is the spec's terms (:func:`~pipeline.problem.program.program_terms`). The rule
    of an integral objective is checked at the solution by doubling it (a rule the user set as
    well as the automatic one, which is doubled until the value settles); every constraint (the
    peak's epigraph, the bounds) is checked on the continuous motion and where it is exceeded
    between nodes its times join the nodes and the problem is solved again (an exchange step),
    so the reported peak is the true one and the limits hold between nodes. A check that does
    not settle ends with ``QUADRATURE_NOT_SETTLED`` or ``EXCHANGE_NOT_SETTLED``.

    ``n_terms = "auto"``: the terms double (the family's sequence) until the estimated relative
    error of the optimum is at most ``spec.terms_rtol``: the last change between levels, or
    that change extrapolated where the changes shrink at least fourfold per doubling
    (:func:`terms_error_estimate`); the finest solve is returned, with the count it used and
    the sequence in ``extra["terms_history"]``. Each solve starts from the last one's motion
    (exact for nested spaces).

    ``engine``: ``"compiled"`` runs every SUMT stage in compiled code (the default ``"auto"``
    does where the dynamics have compiled kernels and every term has a C kernel);
    ``"python"`` runs the NumPy reference (:class:`MotionNLP` with :func:`sumt.minimize`'s own
    Newton loop). Both solve the same NLP: the tests compare them.

    ``log``: called with one line per term count tried (``n_terms = "auto"``: progress).

    The compiled libraries the solve runs on load (or, the first time for a model, compile)
    before its clock starts (:func:`~pipeline.solvers.engine.warm_up`): ``solve_seconds`` is the
    solve's, the same in a fresh process as in one that has solved before.
    """
    check_program(spec)  # a program that cannot be posed is refused before anything compiles
    warm_up(dyn)
    _first_rules(spec)
    if not spec.auto_terms:
        _first_problem(spec, dyn, c0, T0, engine)
    t_start = time.perf_counter()
    if spec.auto_terms:
        with blas_threads(spec.boundary.n * family_of(spec.terms, spec.base).first_terms + 2):
            return solve_auto(solve, spec, dyn, c0, T0, options, engine, t_start, log, _refusal)
    with blas_threads(spec.boundary.n * spec.n_terms + 2):
        return _solve(spec, dyn, c0, T0, options, engine, t_start)


def _first_rules(spec: ProgramSpec) -> None:
    """Build the Gauss-Legendre rules the first solve starts with and checks by doubling: problem
    data, cached per node count (as collocation builds its NLP outside its solve time), so that a
    fresh process's solve time is its steady state's."""
    first = spec if not spec.auto_terms else replace(spec, n_terms=family_of(spec.terms, spec.base).first_terms)
    terms = program_terms(first)
    if spec.quadrature != "gauss-legendre" or not any(t.integral for t in terms):
        return
    size = auto_nodes(first, max(t.fixed_nodes for t in terms))
    for nodes in (size, 2 * size):
        quadrature.gauss_legendre(nodes)


def _first_problem(spec: ProgramSpec, dyn, c0, T0, engine: str) -> None:
    """Set up the NLP the solve starts with (the shapes at its nodes, the compiled problem of its
    structure: both cached, as collocation builds its NLP outside its solve time), so that a
    fresh process's solve time is its steady state's (task A': 1.25 ms in a fresh process
    against 0.43 ms warm before). Only the data are built; a problem that cannot be is left to the solve to refuse."""
    try:
        budget.check(memory_need(spec))
        run_spec = spec if (T0 is None or spec.free_T or float(T0) == spec.T) else replace(spec, T=float(T0))
        terms = program_terms(run_spec)
        integral = any(t.integral for t in terms)
        if not integral and run_spec.quadrature != "gauss-legendre":
            run_spec = replace(run_spec, quadrature="gauss-legendre")
        if integral and run_spec.quadrature == "romberg":
            return  # its level comes from evaluations of the start: the solve's own work
        compiled = use_compiled(run_spec, dyn, engine, terms)
        NLP = CompiledNLP if compiled else MotionNLP
        fixed = max(t.fixed_nodes for t in terms)
        extra = constraint_nodes(run_spec) if any(t.constrained for t in terms) else np.zeros(0)
        if integral:
            windowed = bool(doubled_terms(terms)) and bool(np.any(getattr(dyn, "coulomb", 0.0)))
            c = np.zeros((spec.boundary.n, spec.n_terms)) if c0 is None else np.asarray(c0, dtype=float)
            windows = friction_windows(run_spec, dyn, c, T0 if T0 is not None else spec.T)[0] if windowed else ()
            size = auto_nodes(run_spec, fixed)
            rule = integral_rule(run_spec, size, fixed, windows)
            doubled = doubled_terms(terms)
            if doubled:  # the check by doubling the rule: its problem too
                rule_value(run_spec, dyn, doubled, c, T0 if T0 is not None else spec.T, 2 * size, compiled, windows)
            if not extra.size:  # the very arrays the solve passes: the compiled cache keys by them
                NLP(run_spec, dyn, rule.s, rule.w, terms=terms)
            else:
                nodes = np.concatenate([rule.s, extra])
                NLP(run_spec, dyn, nodes, np.concatenate([rule.w, np.zeros(extra.size)]), terms=terms)
        else:
            NLP(run_spec, dyn, extra, None, terms=terms)
    except InputError:
        return


def _refusal(spec: ProgramSpec) -> str | None:
    """Why a solve of ``spec`` would be refused before it starts (its memory), or None."""
    try:
        budget.check(memory_need(spec))
    except InputError as exc:
        return str(exc)
    return None


def memory_need(spec: ProgramSpec) -> budget.Need:
    """The memory a solve of ``spec`` (an integer term count) holds at once (pipeline.util.budget)."""
    terms = program_terms(spec)
    edges = spec.expansion().breakpoints()
    fixed = max(t.fixed_nodes for t in terms)
    nodes = auto_nodes(spec, fixed) * (len(edges) - 1 if edges is not None else 1)
    if any(t.constrained for t in terms):  # the constraint nodes, and the peak grid
        nodes += peak_samples(spec)
    what = f"{spec.n_terms} {spec.terms} terms per joint with {nodes} nodes"
    return budget.ritz(spec.boundary.n, spec.n_terms, nodes, what)


def _exceeded(terms: list[Term], worst: list[float]) -> str:
    names = [t.name for t, w in zip(terms, worst, strict=True) if w > 1.0]
    return ", ".join(names) or "a constraint"


def _solve(spec, dyn, c0, T0, options, engine, t_start) -> ProgramResult:
    check_program(spec)
    budget.check(memory_need(spec))
    free = tuple(t for t in spec.constraints if not t.free_start)
    if c0 is None and len(free) < len(spec.constraints):
        # a constraint the base motion may violate badly (an obstacle it runs through): start
        # from the optimum without it, which often keeps it already (phase 1 from the base took
        # 460 Newton steps of a 580-step solve, and none from there)
        first = _solve(replace(spec, constraints=free), dyn, None, T0, options, engine, t_start)
        if first.converged:
            c0, T0 = first.weights, first.T
    n, m = spec.boundary.n, spec.n_terms
    c0 = np.zeros((n, m)) if c0 is None else np.asarray(c0, dtype=float).reshape(n, m)
    T0 = spec.T if T0 is None else float(T0)
    if spec.free_T and not spec.T_allowed(T0):
        raise InputError(f"starting time {T0} s is outside the allowed range of T")
    run_spec = spec if (spec.free_T or T0 == spec.T) else replace(spec, T=T0)
    terms = program_terms(run_spec)
    integral = any(t.integral for t in terms)
    if not integral and run_spec.quadrature != "gauss-legendre":
        # no integral: the nodes only carry the constraints (Romberg's levels refine an
        # integral's value, of which the least time has none)
        run_spec = replace(run_spec, quadrature="gauss-legendre")
    compiled = use_compiled(run_spec, dyn, engine, terms)
    note = "" if compiled or engine == "python" else python_reason(run_spec, dyn, terms)
    NLP = CompiledNLP if compiled else MotionNLP
    constrained = any(t.constrained for t in terms)
    checks = {t.rule_check for t in terms if t.objective and t.rule_check}
    doubled = doubled_terms(terms)
    fixed = max(t.fixed_nodes for t in terms)
    samples = peak_samples(run_spec) if constrained else 0
    romberg = integral and run_spec.quadrature == "romberg"

    rule, size, windows = None, 0, ()
    # joints with dry friction turn their torque over within a speed band of rest: the rule gets a
    # window there, placed again after every solve (the reversals move with the motion)
    windowed = integral and not romberg and doubled and bool(np.any(getattr(dyn, "coulomb", 0.0)))
    if integral:
        size = romberg_level(run_spec, dyn, terms, c0, T0) if romberg else auto_nodes(run_spec, fixed)
        if not romberg and not run_spec.nodes and run_spec.expansion().breakpoints() is not None:
            size = presettled_size(run_spec, dyn, terms, c0, T0, size, compiled)
        windows = friction_windows(run_spec, dyn, c0, T0)[0] if windowed else ()
        rule = integral_rule(run_spec, size, fixed, windows)
    extra_nodes = constraint_nodes(run_spec) if constrained else np.zeros(0)

    def build(rule, extra_nodes) -> MotionNLP:
        if rule is None:  # constraints only (the peak, the least time): every node carries them
            return NLP(run_spec, dyn, extra_nodes, None, terms=terms)
        if not extra_nodes.size:
            return NLP(run_spec, dyn, rule.s, rule.w, terms=terms)
        nodes = np.concatenate([rule.s, extra_nodes])
        return NLP(run_spec, dyn, nodes, np.concatenate([rule.w, np.zeros(extra_nodes.size)]), terms=terms)

    nlp = build(rule, extra_nodes)
    res = minimize(nlp, nlp.start(c0, T0), options)
    iterations, outer = res.newton_iterations, res.outer_iterations
    # The appendix's Romberg refines per evaluation; here a rule is fixed during a solve (so the
    # objective is smooth) and the solve is repeated, warm, until the rule the optimum needs is
    # the one it used. Gauss-Legendre rules are checked by doubling: an automatic rule grows
    # until doubling no longer changes the value, a rule the user set is kept and reported as
    # not settled if doubling changes the value. Constraints are checked between nodes; where
    # one is exceeded, its times join the constraint nodes.
    check = SolveStatus.QUADRATURE_NOT_SETTLED if checks else SolveStatus.EXCHANGE_NOT_SETTLED
    message = ""
    reports: dict = {}
    for round_ in range(max(RULE_ROUNDS, EXCHANGE_ROUNDS) + 1):
        if res.status is SolveStatus.INFEASIBLE:
            break  # a finer rule or more nodes only add to a problem phase 1 could not meet
        c, T, _e = nlp.split(res.x)
        needed, next_windows = size, windows
        if romberg:
            needed = romberg_level(run_spec, dyn, terms, c, T)
        elif "accurate" in checks:
            # |tau| has kinks: the node value is compared with the accurate integral instead
            accurate = objective_value(run_spec, dyn, c, T)
            needed = size if settled(float(res.f), accurate, ABS_VALUE_RTOL) else 2 * size
        elif doubled:
            # the coarse value is the one just minimised where the objective is these integrals
            only = all(not t.objective or t in doubled for t in terms)
            coarse = (
                float(res.f)
                if (res.converged and only)
                else rule_value(run_spec, dyn, doubled, c, T, size, compiled, windows)
            )
            next_windows, smoothing = friction_windows(run_spec, dyn, c, T) if windowed else ((), 0.0)
            fine = rule_value(run_spec, dyn, doubled, c, T, 2 * size, compiled, next_windows)
            rtol = rule_rtol(doubled, T, fine, smoothing)
            if not settled(coarse, fine, rtol):
                # the windows moved with the reversals, or the rule is too coarse: a finer one only
                # where the rule of this size on the new windows is not yet the doubled one's value
                moved = next_windows != windows
                same = moved and settled(
                    rule_value(run_spec, dyn, doubled, c, T, size, compiled, next_windows), fine, rtol
                )
                needed = size if same else 2 * size
            else:
                next_windows = windows
        new = np.zeros(0)
        if constrained:
            variables = [res.x[sl] for sl in nlp.var_slices]
            new, worst = exchange(run_spec, dyn, terms, variables, c, T, samples)
            reports = {}
            for term, w in zip(terms, worst, strict=True):
                reports.update(term.report(w) if term.constrained else {})
        if needed == size and next_windows == windows and not new.size:
            check = SolveStatus.CONVERGED
            break
        moved = next_windows != windows  # the reversals moved: a rule of the same size elsewhere
        if (needed != size and (run_spec.nodes or round_ >= RULE_ROUNDS)) or (moved and round_ >= RULE_ROUNDS):
            check = SolveStatus.QUADRATURE_NOT_SETTLED
            message = f"the quadrature rule ({rule.name}) does not settle: doubling it changes the value"
            break
        if new.size and round_ >= EXCHANGE_ROUNDS:
            check = SolveStatus.EXCHANGE_NOT_SETTLED
            message = (
                f"after {EXCHANGE_ROUNDS} exchange rounds {_exceeded(terms, worst)} is still exceeded between nodes"
            )
            break
        if integral:
            size, windows = needed, next_windows
            rule = integral_rule(run_spec, size, fixed, windows)
        extra_nodes = np.unique(np.concatenate([extra_nodes, new / T]))
        nlp = build(rule, extra_nodes)
        res = minimize(nlp, nlp.start(c, T, RESTART_MARGIN), options, previous=res)
        iterations += res.newton_iterations
        outer += res.outer_iterations
    if rule is not None:
        rule_name = rule.name
    else:
        rule_name = "chebyshev-lobatto" if run_spec.expansion().breakpoints() is None else "element-lobatto"

    c, T, _e = nlp.split(res.x)
    # an integral on a rule that settled (and the least time): exactly what was minimised; abs
    # and peak: re-evaluated (|tau| on panels split at its kinks, the peak between nodes)
    # with dry friction the rule's value is off by up to 1e-3 (its windows settle the optimum, not
    # the value to 1e-8): re-evaluated on friction's fine panels
    exact = all(t.exact_value for t in terms if t.objective) and not windowed
    value = float(res.f) if exact else objective_value(run_spec, dyn, c, T)
    status = res.status if not res.converged else check
    extra_info = dict(reports)
    if note:  # the compiled stage could not run it: say why (a term without a C kernel)
        extra_info["engine_note"] = f"the NumPy reference ran: {note}"
    if res.status is SolveStatus.INFEASIBLE:  # in SI units (N m, rad, ...; s for T's own range)
        extra_info["least_violation"] = res.least_violation
    final_spec = run_spec if T == run_spec.T else replace(run_spec, T=T)
    return ProgramResult(
        spec=final_spec,
        status=status,
        objective_value=value,
        T=T,
        weights=c.copy(),
        iterations=iterations,
        outer_iterations=outer,
        solve_seconds=time.perf_counter() - t_start,
        start_T=T0,
        start_weights=c0,
        message="; ".join(x for x in (res.message, message) if x),
        extra={"nodes": len(nlp.s), "rule": rule_name, "engine": "compiled" if compiled else "python", **extra_info},
        dynamics=dyn,
    )
