"""The outcome of a Ritz solve (:class:`ProgramResult`) and the accurate value of its objective."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem import objectives
from pipeline.problem.program import objective_of
from pipeline.problem.spec import ProgramSpec, jerks, states
from pipeline.problem.terms import epigraph
from pipeline.ritz.rules import auto_nodes
from pipeline.status import SolveStatus

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics


VALUE_NODES = 96  # Gauss-Legendre nodes (at least) for the accurate value of an integral objective
# dry friction's tanh (0.05 rad/s wide) turns a torque over within milliseconds of each reversal:
# a composite rule of this many panels (and the elements' edges) resolves it (TIAGo's effort:
# 142.14754 on 200, 1000 and 4000 panels; 142.195 on one 96-node rule, 142.029 on the solver's)
FRICTION_PANELS = 256


@dataclass
class ProgramResult:
    """The outcome of one solve. ``weights`` has one row per joint (radians, SI).

    ``status`` is the shared :class:`~pipeline.status.SolveStatus`; :meth:`states` and
    :meth:`torques` sample the motion at any times in ``[0, T]``.
    """

    spec: ProgramSpec
    status: SolveStatus
    objective_value: float
    T: float
    weights: np.ndarray
    iterations: int
    outer_iterations: int
    solve_seconds: float
    start_T: float
    start_weights: np.ndarray
    message: str = ""
    extra: dict = field(default_factory=dict)
    dynamics: Dynamics | None = field(default=None, repr=False, compare=False)

    def states(self, t: np.ndarray | float) -> np.ndarray:
        """Positions, velocities and accelerations at times ``t`` (s): ``(3, n, N)``, SI units."""
        return states(self.spec, self.weights, self.T, np.atleast_1d(np.asarray(t, dtype=float)))

    def positions(self, t: np.ndarray | float) -> np.ndarray:
        return self.states(t)[0]

    def velocities(self, t: np.ndarray | float) -> np.ndarray:
        return self.states(t)[1]

    def accelerations(self, t: np.ndarray | float) -> np.ndarray:
        return self.states(t)[2]

    def jerks(self, t: np.ndarray | float) -> np.ndarray:
        """Joint jerks (rad/s^3; m/s^3 for slides) at times ``t``: ``(n, N)``."""
        return jerks(self.spec, self.weights, self.T, np.atleast_1d(np.asarray(t, dtype=float)))

    def torques(self, t: np.ndarray | float) -> np.ndarray:
        """Joint torques (N m; N for slides) at times ``t``: ``(n, N)``."""
        z = self.states(t)
        return self.dynamics.torque(z[0], z[1], z[2])

    @cached_property
    def peaks(self) -> objectives.Peaks:
        """Per joint, the largest |tau_i(t)| over the motion and when (found between samples too).

        Computed on first use: a solve does not need it."""
        return objectives.peaks(self.states, self.dynamics, self.T, peak_samples(self.spec))

    @property
    def peak_torque(self) -> np.ndarray:
        return self.peaks.value

    @property
    def converged(self) -> bool:
        return self.status is SolveStatus.CONVERGED

    @property
    def objective(self) -> str:
        return self.spec.objective

    def to_dict(self) -> dict:
        s = self.spec
        return {
            "objective": s.objective,
            "objective_value": self.objective_value,
            "T": self.T,
            "free_T": s.free_T,
            "weights": self.weights.tolist(),
            "n_terms": s.n_terms,
            "terms": s.terms,
            "base": s.base,
            "converged": self.converged,
            "status": self.status.value,
            "iterations": self.iterations,
            "outer_iterations": self.outer_iterations,
            "solve_seconds": self.solve_seconds,
            "peak_torque": self.peak_torque.tolist(),
            "peak_time": self.peaks.time.tolist(),
            "start_T": self.start_T,
            "start_weights": self.start_weights.tolist(),
            "quadrature": s.quadrature,
            **{
                k: self.extra[k]
                for k in ("nodes", "peak_gap", "engine", "engine_note", "least_violation")
                if k in self.extra
            },
            "auto_terms": bool(self.extra.get("auto_terms", False)),
            **{k: self.extra[k] for k in ("terms_rtol", "terms_error_estimate", "terms_history") if k in self.extra},
            **({"message": self.message} if self.message else {}),
        }


def objective_value(
    spec: ProgramSpec, dyn: Dynamics, weights: np.ndarray, T: float, objective: str | None = None
) -> float:
    """An objective of a program (default the spec's), on an accurate rule independent of the
    solver's nodes: each element of a family of local support a Gauss-Legendre panel."""
    term = objective_of(spec) if objective is None else objectives.objective_term(objective, spec.drives)

    def motion(t: np.ndarray) -> np.ndarray:
        return states(spec, weights, T, t)

    edges = spec.expansion().breakpoints()
    if np.any(getattr(dyn, "coulomb", 0.0)):  # dry friction: panels fine enough for its reversals
        grid = np.linspace(0.0, T, FRICTION_PANELS + 1)
        panels = np.union1d(grid, T * np.asarray(edges)) if edges is not None else grid
        return term.value(motion, dyn, T, panels, objectives.NODES_PER_PANEL)
    if edges is not None:  # piecewise polynomials: a Gauss-Legendre panel on every element
        return term.value(motion, dyn, T, T * edges, objectives.NODES_PER_PANEL)
    return term.value(motion, dyn, T, np.array([0.0, T]), max(auto_nodes(spec, term.fixed_nodes), VALUE_NODES))


def peak_samples(spec: ProgramSpec) -> int:
    """Grid points on which peaks are sought: PEAK_SAMPLES, or 8 per element if more."""
    edges = None if spec.auto_terms else spec.expansion().breakpoints()
    return epigraph.peak_samples(np.array([0.0, 1.0]) if edges is None else edges)
