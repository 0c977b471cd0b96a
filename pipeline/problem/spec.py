"""The motion-program specification: the problem a solver is asked to solve, as plain data.

A :class:`ProgramSpec` holds the boundary conditions, the traveling time (fixed, or free within
bounds), the objective, and how the Ritz expansion represents the motion (base, term family,
number of terms, quadrature). Collocation reads only the problem part (boundary, T, objective).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.errors import InputError
from pipeline.problem.actuators import Drives
from pipeline.problem.objectives import OBJECTIVES
from pipeline.problem.terms.limits import BOUND_KINDS  # rows of Bounds.lower / Bounds.upper
from pipeline.ritz.expansion import DEFAULT_BASE, FAMILIES, RECOMMENDED_FAMILY, Boundary, Expansion, family_of
from pipeline.ritz.via import ViaExpansion, check_via

QUADRATURES = ("gauss-legendre", "romberg")
HESSIANS = ("auto", "exact", "gauss-newton")
AUTO = "auto"  # n_terms: chosen by the solver, see pipeline.solvers.ritz.solve
# The default term count: automatic, so that a task file that names no count gets a motion
# within AUTO_TERMS_RTOL of the continuous optimum whatever the arm and the motion (a fixed
# count is either wasteful for a small motion or too coarse for a large one: the 6R test task
# needs about 3 times the terms of the thesis's 2R tasks for the same accuracy).
DEFAULT_TERMS: int | str = AUTO
# Automatic term count: the terms double (the family's sequence, each space containing the
# last) until the estimated error of the optimum is at most this fraction: the last change
# between doublings (which bounds the error of the finer one where each doubling at least
# halves it), or that change extrapolated where the changes shrink geometrically (see
# pipeline.solvers.ritz.solve). The benchmark asks for 5e-4 of the refined optimum.
AUTO_TERMS_RTOL = 1e-4
# the longest traveling time accepted (s): a motion of more than a day is no motion program, and
# beyond it the scaled derivatives (1/T^2 ...) and quadrature lose every digit or overflow
T_LIMIT = 1e5
AUTO_TERMS_MAX = 1024  # terms per joint beyond which the automatic count gives up
# s: the automatic terms do not start a count predicted to end past this (from the start of the
# solve); a newcomer's default solve then ends in minutes with its estimated error, not in hours
AUTO_TERMS_SECONDS = 300.0


@dataclass(frozen=True, eq=False)
class Bounds:
    """Pointwise bounds on the motion, enforced at the solver's constraint nodes (SUMT
    inequalities ``upper - y > 0`` and ``y - lower > 0``): rows ``BOUND_KINDS`` (positions,
    velocities, accelerations, torques), one column per joint, SI units; ``-inf`` / ``inf``
    where there is no bound."""

    lower: np.ndarray
    upper: np.ndarray

    def __eq__(self, other: object) -> bool:  # by content: equal bounds, equal problems
        return isinstance(other, Bounds) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def _key(self) -> tuple:
        return (self.lower.shape, self.lower.tobytes(), self.upper.tobytes())

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.lower, dtype=float), np.asarray(self.upper, dtype=float)
        if lo.ndim == 2 and lo.shape == hi.shape and lo.shape[0] == len(BOUND_KINDS) - 1:
            # the rows before jerks had a row of their own: no jerk bound
            lo = np.vstack([lo, np.full((1, lo.shape[1]), -np.inf)])
            hi = np.vstack([hi, np.full((1, hi.shape[1]), np.inf)])
        if lo.ndim != 2 or lo.shape[0] != len(BOUND_KINDS) or lo.shape != hi.shape:
            raise InputError(f"bounds must have shape ({len(BOUND_KINDS)}, joints), got {lo.shape} and {hi.shape}")
        if np.any(lo >= hi):
            raise InputError("every lower bound must be below its upper bound")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @staticmethod
    def none(n: int) -> Bounds:
        return Bounds(np.full((len(BOUND_KINDS), n), -np.inf), np.full((len(BOUND_KINDS), n), np.inf))

    @property
    def active(self) -> bool:
        return bool(np.any(np.isfinite(self.lower)) or np.any(np.isfinite(self.upper)))


@dataclass(frozen=True)
class ProgramSpec:
    """Everything that defines one motion-program optimisation (plain data)."""

    boundary: Boundary
    T: float
    base: str = DEFAULT_BASE
    terms: str = RECOMMENDED_FAMILY
    n_terms: int | str = DEFAULT_TERMS  # or "auto"
    objective: str = "effort"
    free_T: bool = False
    T_min: float = 0.0  # free T: T > T_min
    T_max: float | None = None  # free T: T < T_max
    quadrature: str = "gauss-legendre"
    nodes: int = 0  # Gauss-Legendre nodes (objectives effort, abs, energy); 0: automatic
    romberg_rtol: float = 1e-3  # the appendix's EPSINT
    peak_nodes: int = 101  # Chebyshev-Lobatto nodes for the peak objective's constraints
    hessian: str = "auto"  # Newton steps: "exact", "gauss-newton" (objective 1 only), "auto" (see MotionNLP)
    terms_rtol: float = AUTO_TERMS_RTOL  # n_terms = "auto": the relative change that ends the doubling
    terms_seconds: float | None = AUTO_TERMS_SECONDS  # n_terms = "auto": the time allowed (None: no bound)
    bounds: Bounds | None = None  # pointwise bounds on the motion (None: none); see Limits.bounds()
    drives: Drives | None = None  # the drives' model (the electrical-energy objective needs it)
    constraints: tuple = ()  # further constraint terms (pipeline.problem.terms), after the bounds
    via: tuple = ()  # pipeline.ritz.via.ViaPoints: configurations passed without stopping (s_k, Q_k)

    def __post_init__(self) -> None:
        if self.hessian not in HESSIANS:
            raise InputError(f"unknown hessian {self.hessian!r}: expected one of {', '.join(HESSIANS)}")
        if self.objective not in OBJECTIVES:
            raise InputError(f"unknown objective {self.objective!r}: expected one of {', '.join(OBJECTIVES)}")
        if self.terms not in FAMILIES:
            raise InputError(f"unknown term family {self.terms!r}: expected one of {', '.join(FAMILIES)}")
        family_of(self.terms, self.base)  # a family the base can take (the quintic: clamped ones)
        if self.quadrature not in QUADRATURES:
            raise InputError(f"unknown quadrature {self.quadrature!r}: expected one of {', '.join(QUADRATURES)}")
        if not (math.isfinite(self.T) and self.T > 0):
            raise InputError(f"traveling time T must be a positive number of seconds, got {self.T}")
        if self.n_terms != AUTO and (
            isinstance(self.n_terms, bool) or not isinstance(self.n_terms, int | np.integer) or self.n_terms < 0
        ):
            raise InputError(f'number of terms must be an integer >= 0 or "auto", got {self.n_terms!r}')
        if self.via:
            check_via(self.via, self.boundary)
        if self.bounds is not None and self.bounds.lower.shape[1] != self.boundary.n:
            raise InputError(
                f"bounds have {self.bounds.lower.shape[1]} joints, the boundary conditions {self.boundary.n}"
            )

    def T_allowed(self, T: float) -> bool:
        """Whether ``T`` lies in the open range (T_min, T_max) a free T may take."""
        return self.T_min < T and (self.T_max is None or self.T_max > T)

    @property
    def auto_terms(self) -> bool:
        return self.n_terms == AUTO

    def expansion(self) -> Expansion:
        """The spec's expansion (built once per spec: solvers ask for it often)."""
        exp = self.__dict__.get("_expansion")
        if exp is None:
            if self.auto_terms:
                raise ValueError('n_terms = "auto" has no expansion until the solver picks the count')
            args = (self.boundary, self.base, self.terms, self.n_terms)
            exp = ViaExpansion(*args, self.via) if self.via else Expansion(*args)
            object.__setattr__(self, "_expansion", exp)  # a cache, not a field: frozen all the same
        return exp


def states(spec: ProgramSpec, weights: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
    """Joint positions, velocities, accelerations of a program at times t: ``(3, n, N)``."""
    return spec.expansion().evaluate(weights, T, t)


def jerks(spec: ProgramSpec, weights: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
    """Joint jerks (third time derivatives) of a program at times t: ``(n, N)``."""
    return spec.expansion().jerk(weights, T, t)
