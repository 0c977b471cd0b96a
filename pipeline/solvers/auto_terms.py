"""Automatic term counts: solves with the family's growing counts until the optimum settles."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem.spec import AUTO_TERMS_MAX, ProgramSpec
from pipeline.ritz.expansion import family_of
from pipeline.solvers import sumt
from pipeline.solvers.result import ProgramResult
from pipeline.status import SolveStatus

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics


SolveFn = Callable[..., ProgramResult]  # (spec, dyn, c0, T0, options, engine) -> result, a fixed count


def solve_auto(
    solve: SolveFn,
    spec: ProgramSpec,
    dyn: Dynamics,
    c0: np.ndarray | None,
    T0: float | None,
    options: sumt.Options | None,
    engine: str,
    t_start: float,
    log: Callable[[str], None] | None = None,
    refusal: Callable[[ProgramSpec], str | None] | None = None,
) -> ProgramResult:
    """``n_terms = "auto"``: solves with the family's growing term counts, each warm from the
    last, until the estimated error of the last optimum (:func:`terms_error_estimate`) is at
    most ``spec.terms_rtol`` (see :func:`solve`). ``refusal``: why a count would be refused
    before it starts (its memory beyond the budget), or None: the counts stop before it, with
    the last result and ``terms_not_settled``, rather than end in that error."""
    fam = family_of(spec.terms, spec.base)
    m = fam.first_terms
    T_first = spec.T if T0 is None else float(T0)
    c_start = None if c0 is None else fam.refined(np.atleast_2d(np.asarray(c0, dtype=float)), m)
    T_start = T_first
    history: list[dict] = []
    iterations = outer = 0
    violation = math.inf  # the least violation of the last count whose limits could not be met
    seconds: list[float] = []  # each count's own solve time
    while True:
        began = time.perf_counter()
        r = solve(replace(spec, n_terms=m), dyn, c_start, T_start, options, engine)
        seconds.append(time.perf_counter() - began)
        iterations += r.iterations
        outer += r.outer_iterations
        history.append(
            {"n_terms": m, "objective_value": r.objective_value, "status": r.status.value, "seconds": seconds[-1]}
        )
        status, message = r.status, r.message
        if "least_violation" in r.extra:
            history[-1]["least_violation"] = r.extra["least_violation"]
        m_next = fam.next_terms(m)
        if _more_terms_may_meet_the_limits(r, violation) and m_next <= AUTO_TERMS_MAX:
            # the limits are not met in this space, but less badly than with fewer terms: a
            # finer space may meet them (the 2R task within torque limits at 0.45 s: 32 terms
            # 0.133 N m short, 64 terms 0.0147, 128 terms within them)
            violation = r.extra["least_violation"]
            if log is not None:
                log(
                    f"auto terms: {m} per joint cannot meet the limits (least violation {violation:.3g}); "
                    f"trying {m_next}, {time.perf_counter() - t_start:.1f} s so far"
                )
        else:
            if not r.converged:
                what = "meets no motion within the limits" if status is SolveStatus.INFEASIBLE else "did not converge"
                message = f"the solve with {m} terms {what}" + (f" ({r.message})" if r.message else "")
                break
            values = [h["objective_value"] for h in history if h["status"] == SolveStatus.CONVERGED.value]
            estimate = terms_error_estimate(values)
            history[-1]["error_estimate"] = estimate
            if log is not None:
                said = "-" if estimate is None else f"{estimate:.1e}"
                log(
                    f"auto terms: {m} per joint, value {r.objective_value:.10g}, estimated relative error {said} "
                    f"(asked {spec.terms_rtol:g}), {time.perf_counter() - t_start:.1f} s so far"
                )
            if estimate is not None and estimate <= spec.terms_rtol:
                break
            said = "not yet estimated" if estimate is None else f"estimated relative error {estimate:.2g}"
            if m_next > AUTO_TERMS_MAX:
                status = SolveStatus.TERMS_NOT_SETTLED
                message = (
                    f"the optimum does not settle to {spec.terms_rtol:g} within {AUTO_TERMS_MAX} terms "
                    f"({said} with {m})"
                )
                break
            predicted = predicted_seconds(seconds)
            elapsed = time.perf_counter() - t_start
            if spec.terms_seconds is not None and elapsed + predicted > spec.terms_seconds:
                status = SolveStatus.TERMS_NOT_SETTLED
                message = (
                    f"automatic terms stopped at {m} per joint, {said} (asked {spec.terms_rtol:g}): {m_next} terms "
                    f"would take about {predicted:.0f} s more, past the {spec.terms_seconds:g} s allowed "
                    f"(terms_seconds, --terms-seconds; or fix n_terms)"
                )
                break
            why = refusal(replace(spec, n_terms=m_next)) if refusal is not None else None
            if why is not None:  # the next count cannot run here: the last result, and why
                status = SolveStatus.TERMS_NOT_SETTLED
                message = f"automatic terms stopped at {m} per joint, {said} (asked {spec.terms_rtol:g}): {why}"
                break
        c_start = fam.refined(r.weights, m_next)
        T_start = _next_T_start(spec, r.T, T_start)
        m = m_next
    return replace(
        r,
        status=status,
        message=message,
        iterations=iterations,
        outer_iterations=outer,
        solve_seconds=time.perf_counter() - t_start,
        start_T=T_first,
        start_weights=np.zeros((spec.boundary.n, 0)) if c0 is None else np.asarray(c0, dtype=float),
        extra={
            **r.extra,
            "auto_terms": True,
            "terms_rtol": spec.terms_rtol,
            "terms_error_estimate": history[-1].get("error_estimate"),
            "terms_history": history,
        },
    )


def predicted_seconds(seconds: Sequence[float]) -> float:
    """The next (doubled) count's solve time from the counts' times so far: the last one times
    its growth over the one before, at least 4 (a doubled count doubles the nodes and the
    unknowns, so the Jacobians' cost at least fourfold) and at most 32 (measured: 2.8 from 32 to
    64 Legendre terms on the FR3 with its friction, then 30 from 64 to 128, 35 s to 1025 s: a
    prediction, not a bound)."""
    if not seconds:
        return 0.0
    growth = seconds[-1] / seconds[-2] if len(seconds) > 1 and seconds[-2] > 0 else 4.0
    return seconds[-1] * min(max(growth, 4.0), 32.0)


def _next_T_start(spec: ProgramSpec, T: float, previous: float) -> float:
    """The next term count's starting T: the last solve's (free T), where it is inside the allowed
    range (phase 1's least violation may lie past T_max), else the last start."""
    return T if spec.free_T and spec.T_allowed(T) else previous


VIOLATION_SHRINK = 0.5  # auto terms go on past counts that cannot meet the limits while this falls so


def _more_terms_may_meet_the_limits(r: ProgramResult, previous: float) -> bool:
    """Whether an automatic term count should grow past ``r``, a solve whose limits phase 1 could
    not meet: its least violation is positive and at most :data:`VIOLATION_SHRINK` of the last
    count's (``previous``, inf at the first). A problem no motion solves (a T too short for its
    limits) keeps a violation that stops falling, so it ends after a few counts, not at the
    largest."""
    v = r.extra.get("least_violation", math.nan)
    return r.status is SolveStatus.INFEASIBLE and 0.0 < v <= VIOLATION_SHRINK * previous


TERMS_RATIO_MAX = 0.25  # two successive changes shrinking at least this much per doubling: spectral
TERMS_RATIO_ONE = 0.01  # with one ratio only, it must show spectral convergence this plainly


def terms_error_estimate(values: Sequence[float]) -> float | None:
    """The relative error of the last optimum of a term-doubling sequence, estimated from the
    changes between levels so that it bounds the true error.

    With ``d`` the last change and rho the ratio of the last two changes:

    * the last change ``d``: a bound wherever the error at least halves per doubling (an
      algebraic convergence m^-p with p >= 1, as a motion riding its limits shows);
    * its geometric tail ``d rho / (1 - rho)``, larger than ``d``, where rho > 1/2 (slower than
      m^-1: m^-0.5 is rho = 0.71); inf where the changes do not shrink (rho >= 1);
    * the tail, smaller than ``d``, only where the sequence shows spectral convergence: the last
      two ratios at most TERMS_RATIO_MAX and falling, or the only ratio at most TERMS_RATIO_ONE.

    Measured where the old rule (extrapolate on one ratio <= 1/4, else ``d``) was not a bound: a
    6-joint least time within velocity and acceleration limits (B-splines: changes shrinking by
    0.25 then 0.11, estimate 3.7e-5, true error 2.0e-4 against the closed form; Legendre: ratios
    near 1/2 and above). None with one level; round-off (1e-13) counts as settled."""
    if len(values) < 2:
        return None
    f = values[-1]
    scale = max(abs(f), 1e-300)
    changes = [abs(b - a) for a, b in itertools.pairwise(values)]
    d = changes[-1]
    if d <= 1e-13 * (1.0 + abs(f)):
        return 0.0
    if len(changes) < 2:
        return d / scale
    ratios = [b / a if a > 0 else math.inf for a, b in itertools.pairwise(changes)]
    rho = ratios[-1]
    if rho >= 1.0:
        return math.inf
    tail = d * rho / (1.0 - rho) / scale
    if rho > 0.5:
        return tail
    spectral = (
        rho <= TERMS_RATIO_ONE
        if len(ratios) == 1
        else ratios[-2] <= TERMS_RATIO_MAX and rho <= TERMS_RATIO_MAX and rho <= ratios[-2]
    )
    return tail if spectral else d / scale
