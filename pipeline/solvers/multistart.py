"""Many starts: multi-start over T, systematic local minima, term sequences (the thesis's tables)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem.spec import ProgramSpec
from pipeline.ritz.expansion import family_of
from pipeline.solvers import sumt
from pipeline.solvers.driver import solve
from pipeline.solvers.result import ProgramResult

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics


def solve_multistart(
    spec: ProgramSpec,
    dyn: Dynamics,
    T_starts: Sequence[float],
    options: sumt.Options | None = None,
    log: Callable[[str], None] | None = None,
) -> list[ProgramResult]:
    """Free-T solves from each starting time (weights start at 0), as Tables III, VI, VIII."""
    if not spec.free_T:
        raise ValueError("multi-start over T needs a spec with free_T")
    return [solve(spec, dyn, None, T0, options, log=log) for T0 in T_starts]


@dataclass
class LocalMinimum:
    """A distinct optimum found by :func:`find_local_minima`, with every start that reached it."""

    result: ProgramResult  # the best of the runs that reached it
    starts: list[tuple[float, str]]  # (starting T, "zeros" or "random k")

    @property
    def T(self) -> float:
        return self.result.T

    @property
    def objective_value(self) -> float:
        return self.result.objective_value


def default_T_starts(spec: ProgramSpec, count: int = 8) -> np.ndarray:
    """A spread of starting times: geometric from T/4 to 4T, inside the allowed range."""
    lo = max(spec.T / 4.0, spec.T_min * 1.01 if spec.T_min > 0 else 0.0)
    hi = 4.0 * spec.T if spec.T_max is None else min(4.0 * spec.T, spec.T_max * 0.99)
    return np.geomspace(lo, hi, count)


def find_local_minima(
    spec: ProgramSpec,
    dyn: Dynamics,
    T_starts: Sequence[float] | None = None,
    random_starts: int = 2,
    seed: int = 0,
    options: sumt.Options | None = None,
) -> list[LocalMinimum]:
    """Systematic multi-start for free T: every starting time with zero weights and with
    ``random_starts`` random weight vectors, the converged optima merged when T and the
    objective agree to 1e-4 and 1e-6 (relative). Sorted by objective."""
    if not spec.free_T:
        raise ValueError("find_local_minima needs a spec with free_T")
    Ts = default_T_starts(spec) if T_starts is None else np.asarray(T_starts, dtype=float)
    rng = np.random.default_rng(seed)
    # with automatic terms the random starts have the first count of the sequence (the solve
    # carries them on to the counts it tries)
    m = family_of(spec.terms, spec.base).first_terms if spec.auto_terms else spec.n_terms
    n = spec.boundary.n
    start_spec = replace(spec, n_terms=m) if spec.auto_terms else spec
    # random weights of a size that moves each joint by up to ~0.3 rad (or 0.3 m) per term
    probe = np.max(np.abs(start_spec.expansion().term_basis(np.linspace(0.0, 1.0, 41), spec.T).value[0]), axis=1)
    amplitude = 0.3 / np.maximum(probe, 1e-12) if m else np.zeros(0)
    minima: list[LocalMinimum] = []
    for T0 in Ts:
        starts = [("zeros", np.zeros((n, m)))] + [
            (f"random {k + 1}", rng.uniform(-1, 1, (n, m)) * amplitude / max(m, 1)) for k in range(random_starts)
        ]
        for kind, c0 in starts:
            r = solve(spec, dyn, c0, float(T0), options)
            if not r.converged:
                continue
            for lm in minima:
                if abs(lm.T - r.T) <= 1e-4 * lm.T and abs(lm.objective_value - r.objective_value) <= 1e-6 * abs(
                    lm.objective_value
                ):
                    lm.starts.append((float(T0), kind))
                    if r.objective_value < lm.result.objective_value:
                        lm.result = r
                    break
            else:
                minima.append(LocalMinimum(result=r, starts=[(float(T0), kind)]))
    return sorted(minima, key=lambda lm: lm.objective_value)


def best(results: Sequence[ProgramResult]) -> ProgramResult:
    """The converged result of least objective (or the least of all if none converged)."""
    pool = [r for r in results if r.converged] or list(results)
    return min(pool, key=lambda r: r.objective_value)


def solve_term_sequence(
    spec: ProgramSpec,
    dyn: Dynamics,
    max_terms: int,
    warm_start: bool = True,
    options: sumt.Options | None = None,
) -> list[ProgramResult]:
    """Solves with 0, 1, ..., max_terms terms (Eq. 12; Tables I, VII, IX).

    With ``warm_start`` each solve starts from the previous one's weights and T, the new term's
    weights at 0 (as Table IX's starting points); otherwise every solve starts from zero
    weights (as Tables I and VII).
    """
    out: list[ProgramResult] = []
    prev = None
    for m in range(max_terms + 1):
        s = replace(spec, n_terms=m)
        c0 = np.zeros((spec.boundary.n, m))
        T0 = spec.T
        if warm_start and prev is not None:
            c0[:, : prev.weights.shape[1]] = prev.weights
            T0 = prev.T
        prev = solve(s, dyn, c0, T0, options)
        out.append(prev)
    return out
