"""The torque objectives, defined once, and their accurate evaluation along any motion.

Every solver and evaluator reads the objectives from here: the Ritz problem
(:mod:`pipeline.solvers.nlp`), direct collocation (:mod:`pipeline.solvers.collocation`) and the
standard motion (:mod:`pipeline.motion.standard`).

* ``effort`` (thesis objective 1, Eq. 3): ``int_0^T sum_i tau_i^2 dt``, N^2 m^2 s;
* ``abs`` (objective 2, Eq. 4): ``int_0^T sum_i |tau_i| dt``, N m s;
* ``peak`` (objective 3, Eq. 5): ``max_{i, t} |tau_i(t)|``, N m;
* ``energy`` (objective 4, Eq. 6): ``int_0^T sum_i tau_i qd_i dt``, J.

Each :class:`Objective` names the :class:`~pipeline.problem.terms.Term` that poses it in a
program (:mod:`pipeline.problem.program`); :func:`register_objective` adds one.

The evaluators take a motion as a function ``states(t) -> (q, qd, qdd)`` (shape ``(3, n, N)``)
and the torques as a :class:`~pipeline.model.dynamics.Dynamics`. Integrals use Gauss-Legendre
panels that end where the motion is not analytic (``edges``) and, for ``|tau|``, where a torque
changes sign, so every panel's integrand is analytic and the rule converges spectrally; peaks
are local maxima on a grid refined by successive parabolic interpolation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import InputError
from pipeline.problem.evaluation import (  # noqa: F401  (the accurate evaluation, re-exported)
    NODES_PER_PANEL,
    Peaks,
    StatesFn,
    abs_integral,
    maxima,
    panel_rule,
    peaks,
)

if TYPE_CHECKING:
    from pipeline.problem.terms import Term


@dataclass(frozen=True)
class Objective:
    """One objective a task may name: the thesis's number (0 beyond the thesis), what it is, its
    unit, the :class:`~pipeline.problem.terms.Term` that poses it for a program
    (``term(spec)``) and the refusal of settings where it has no minimum (``check(spec)``, one
    :class:`~pipeline.errors.InputError` line)."""

    name: str
    number: int
    description: str
    unit: str
    term: Callable[[TermSettings], Term]
    check: Callable[[Any], None] | None = None
    needs_drives: bool = False


@dataclass(frozen=True)
class TermSettings:
    """What an objective's term may depend on beside the motion: Newton steps of the Gauss-Newton
    kind where the objective is a sum of squares, and the drives' model."""

    gauss_newton: bool | str = False  # True, False or "hybrid" (Integral)
    drives: Any = None


def _check_time(spec) -> None:
    if not spec.free_T:
        raise InputError("objective time: the traveling time is what it minimises; use --free-T (free_T = true)")
    b = spec.bounds
    if b is None or not (np.any(np.isfinite(b.lower[1:])) or np.any(np.isfinite(b.upper[1:]))):
        raise InputError(
            "objective time: without a velocity, acceleration or torque limit any time will do "
            "(position ranges alone do not bound it)"
        )


def _check_energy(spec) -> None:
    refuse_unbounded("energy", spec.free_T)


def _check_drives(spec) -> None:
    if spec.drives is None:
        raise InputError(f"objective {spec.objective}: needs the drives' model ([actuators])")
    spec.drives.require(f"objective {spec.objective}")


def _register_builtins() -> dict[str, Objective]:
    from pipeline.problem.terms import epigraph, integral, limits

    return {
        "effort": Objective(
            "effort",
            1,
            "integral of the sum of squared torques",
            "N^2 m^2 s",
            lambda settings: integral.effort(settings.gauss_newton),
        ),
        "abs": Objective(
            "abs", 2, "integral of the sum of absolute torques", "N m s", lambda settings: epigraph.AbsoluteTorque()
        ),
        "peak": Objective(
            "peak", 3, "largest absolute torque at any joint and time", "N m", lambda settings: epigraph.Peak()
        ),
        "energy": Objective(
            "energy",
            4,
            "integral of the sum of torque times joint speed",
            "J",
            lambda settings: integral.Energy(),
            _check_energy,
        ),
        # beyond the thesis: the least traveling time within the limits (pipeline.problem.limits),
        # and the drives' electrical energy (pipeline.problem.actuators)
        "time": Objective(
            "time", 5, "traveling time, within every limit", "s", lambda settings: limits.TravelTime(), _check_time
        ),
        "electrical-energy": Objective(
            "electrical-energy",
            6,
            "electrical energy of the drives (copper losses and mechanical power)",
            "J",
            lambda settings: integral.electrical_energy(settings.drives),
            _check_drives,
            needs_drives=True,
        ),
    }


OBJECTIVES: dict[str, Objective] = _register_builtins()
DRIVE_OBJECTIVES = tuple(name for name, o in OBJECTIVES.items() if o.needs_drives)  # they need the drives' model


def register_objective(objective: Objective) -> None:
    """Make ``objective`` available by its name to task files, flags and every solver (the
    entry-point group ``pipeline.objectives`` registers installed ones the same way)."""
    if objective.name in OBJECTIVES and OBJECTIVES[objective.name] is not objective:
        raise ValueError(f"objective {objective.name!r} is already registered")
    OBJECTIVES[objective.name] = objective


def refuse_unbounded(name: str, free_T: bool) -> None:
    """Refuse (one line) an objective that has no minimum in this setting: the mechanical energy
    with free T is the change of potential energy plus what the dampers take, and that falls
    toward the first as T grows, so the iterates would run T to infinity."""
    if name == "energy" and free_T:
        raise InputError(
            "objective energy with free T (--free-T, free_T = true): it has no minimum (it falls toward the "
            "change of potential energy as T grows without bound); fix T (--T) or minimise the electrical energy"
        )


def describe(name: str) -> str:
    """``objective N (Eq. K): description, unit`` for messages and help texts."""
    o = OBJECTIVES[name]
    if not 1 <= o.number <= 4:  # not one of the thesis's Eqs. 3-6
        return f"{o.description}, {o.unit}"
    return f"objective {o.number} (Eq. {o.number + 2}): {o.description}, {o.unit}"


def objective_term(name: str, drives=None) -> Term:
    """The term of objective ``name`` for an accurate evaluation of a given motion (the settings
    of a program's Newton steps play no part there)."""
    return OBJECTIVES[name].term(TermSettings(drives=drives))


def integrand_values(
    name: str, tau: np.ndarray, qd: np.ndarray, drives=None, z: np.ndarray | None = None
) -> np.ndarray:
    """An integral objective's integrand summed over joints at each sample: ``(N,)``."""
    if z is None:
        z = np.stack([np.zeros_like(qd), qd, np.zeros_like(qd)])
    return objective_term(name, drives).pointwise(z, tau)


def integral(
    name: str, states: StatesFn, dyn, edges: Sequence[float], nodes: int = NODES_PER_PANEL, drives=None
) -> float:
    """An integral objective over ``[edges[0], edges[-1]]``, Gauss-Legendre on the panels
    ``edges`` (``abs`` also splits panels at the torques' sign changes, see :func:`abs_integral`)."""
    edges = np.asarray(edges, dtype=float)
    return objective_term(name, drives).value(states, dyn, float(edges[-1] - edges[0]), edges, nodes)


def evaluate(
    name: str,
    states: StatesFn,
    dyn,
    T: float,
    edges: Sequence[float] | None = None,
    nodes: int = NODES_PER_PANEL,
    drives=None,
) -> float:
    """Objective ``name`` of the motion ``states`` over ``[0, T]`` (``edges``: where the motion is
    not analytic, default ``[0, T]``)."""
    edges = np.array([0.0, T]) if edges is None else np.asarray(edges, dtype=float)
    return objective_term(name, drives).value(states, dyn, T, edges, nodes)
