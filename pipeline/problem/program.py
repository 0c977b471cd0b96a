"""A motion program as terms: the spec's objective, its bounds, a free T's range, and any
constraint the spec adds (:mod:`pipeline.problem.terms`). Every solver builds its problem from
:func:`program_terms`, so what a spec asks is posed once."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem.objectives import OBJECTIVES, TermSettings
from pipeline.problem.terms import Term
from pipeline.problem.terms.limits import BOUND_KINDS, JointBounds, TimeRange

if TYPE_CHECKING:
    from pipeline.problem.spec import ProgramSpec


def gauss_newton(spec: ProgramSpec) -> bool | str:
    """Objective 1's Newton matrix: Gauss-Newton when asked (True); exact when asked or with free
    T (False), where the barrier stages change the problem each time and exact Newton steps are
    far faster; else (``hessian = "auto"`` at fixed T) ``"hybrid"``: exact where that Hessian is
    positive definite, Gauss-Newton's where not, as the compiled stage
    (:func:`pipeline.solvers.engine.compiled_hessian_mode`), so that both engines take the same
    steps (Gauss-Newton's alone converge linearly: TALOS's arm took 200 steps for a stage the
    hybrid's took 147 for, and its retry fell into a worse minimum)."""
    if spec.hessian == "gauss-newton":
        return True
    if spec.hessian == "exact" or spec.free_T:
        return False
    return "hybrid"


def objective_of(spec: ProgramSpec) -> Term:
    """The term of the spec's objective."""
    return OBJECTIVES[spec.objective].term(TermSettings(gauss_newton=gauss_newton(spec), drives=spec.drives))


def program_terms(spec: ProgramSpec) -> list[Term]:
    """The spec's terms, in the order of their constraint rows: the objective, one
    :class:`~pipeline.problem.terms.limits.JointBounds` per bounded quantity (positions,
    velocities, accelerations, torques), the spec's own ``constraints``, and a free T's range."""
    terms = [objective_of(spec)]
    b = spec.bounds
    if b is not None:
        for k, kind in enumerate(BOUND_KINDS):
            if np.any(np.isfinite(b.lower[k])) or np.any(np.isfinite(b.upper[k])):
                terms.append(JointBounds(kind, b.lower[k], b.upper[k]))
    terms.extend(spec.constraints)
    if spec.free_T:
        terms.append(TimeRange(spec.T_min, spec.T_max))
    return terms


def check_program(spec: ProgramSpec) -> None:
    """Refuse (one line) a spec whose objective cannot be posed in its settings (see each
    objective's ``check``: the least time needs free T and a limit, the mechanical energy a fixed
    T, the electrical energy every drive's torque constant and resistance)."""
    check = OBJECTIVES[spec.objective].check
    if check is not None:
        check(spec)
