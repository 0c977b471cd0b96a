"""Mesh refinement of collocation: solves on successively finer meshes, and what they say about
the continuous optimum (the observed order, Richardson's extrapolation, an error estimate)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from scipy.optimize import brentq

from pipeline.problem.spec import ProgramSpec
from pipeline.solvers.collocation import SCHEME_ORDER, CollocationResult, Guess, collocate

REFINE_NODES = (50, 100, 200, 400)
CONVERGENCE_RTOL = 1e-6  # relative change between the two finest meshes that counts as converged
# or: the finest value's estimated relative error at most this (the order the meshes show, or the
# first order of a motion whose limits switch on and off, never the scheme's fourth alone)
SETTLE_RTOL = 1e-5
SLOWEST_ORDER = 1.0  # where the three finest values show no order: a kink's (a limit switching)


def refine(
    spec: ProgramSpec,
    robot,
    nodes_list: Sequence[int] = REFINE_NODES,
    warm_start: bool = True,
    log: Callable[[str], None] | None = None,
    initial: CollocationResult | Guess | None = None,
) -> list[CollocationResult]:
    """Solves on successively finer meshes (a mesh-refinement check).

    Args:
        spec: the problem.
        robot: the arm.
        nodes_list: mesh points of each solve, coarse to fine.
        warm_start: start each solve from the previous mesh's solution (so every mesh
            follows the same local optimum); otherwise (and after a failed mesh) from ``initial``.
        log: called with one line before each solve (progress).
        initial: the motion the first mesh starts from (e.g. a Ritz solution, so the
            refinement follows its local optimum); None: the base motion.

    Returns:
        One result per mesh, in the order of ``nodes_list``.
    """
    out: list[CollocationResult] = []
    for i, N in enumerate(nodes_list, 1):
        if log is not None:
            log(f"[{i}/{len(nodes_list)}] collocation on {N} mesh points")
        start = out[-1] if warm_start and out and out[-1].converged else initial
        out.append(collocate(spec, robot, N, initial=start))
    return out


@dataclass(frozen=True)
class MeshConvergence:
    """What a mesh refinement says about the continuous optimum.

    ``relative_change`` compares the two finest meshes; ``observed_order`` is the order p with
    which the differences of the three finest values shrink (``None`` if they do not shrink
    monotonically); ``extrapolated`` is Richardson's estimate of the continuous optimum with the
    scheme's order, and ``error_estimate`` its distance from the finest value. ``settle_estimate``
    is the finest value's error by the order the meshes show (clipped to 0.5 ... the scheme's), or by
    the first order where they show none (a limit that switches on and off puts kinks in the
    motion, and the observed order falls to 1-2): what ``converged`` judges by, beside the
    relative change (``order_used``: the order it took).
    """

    nodes: tuple[int, ...]
    values: tuple[float, ...]
    relative_change: float
    converged: bool
    observed_order: float | None
    extrapolated: float
    error_estimate: float
    settle_estimate: float = math.nan
    order_used: float = math.nan

    def to_dict(self) -> dict:
        """A JSON-ready copy."""
        return {
            "nodes": list(self.nodes),
            "values": list(self.values),
            "relative_change": self.relative_change,
            "converged": self.converged,
            "observed_order": self.observed_order,
            "extrapolated": self.extrapolated,
            "error_estimate": self.error_estimate,
            "settle_estimate": self.settle_estimate,
            "order_used": self.order_used,
        }

    def why_not(self) -> str:
        """Why it did not settle (one clause), for a refinement whose every mesh converged."""
        coarse, fine = self.nodes[-2:]
        shown = (
            f"the order the meshes show, {self.observed_order:.2f}"
            if self.observed_order is not None
            else f"order {self.order_used:g} assumed: the three finest values show none"
        )
        return (
            f"between N = {coarse} and {fine} the value changes by {self.relative_change:.3g} (relative), an "
            f"estimated error of {self.settle_estimate / max(abs(self.values[-1]), math.ulp(1.0)):.3g} by "
            f"{shown}, above the tolerance {SETTLE_RTOL:g}"
        )


def observed_order(h: Sequence[float], values: Sequence[float]) -> float | None:
    """The order p with ``J(h) = J* + C h^p`` through three (h, J) pairs, h decreasing.

    With mesh ratios that are not exactly equal, p solves
    ``(J1 - J2) / (J2 - J3) = (h1^p - h2^p) / (h2^p - h3^p)``. ``None`` if the differences do not
    shrink with one sign (no asymptotic regime yet, or round-off dominates).
    """
    h1, h2, h3 = h
    J1, J2, J3 = values
    d12, d23 = J1 - J2, J2 - J3
    if d23 == 0 or d12 * d23 <= 0 or abs(d12) <= abs(d23):
        return None
    ratio = d12 / d23

    def residual(p: float) -> float:
        return (h1**p - h2**p) / (h2**p - h3**p) - ratio

    lo, hi = 0.05, 20.0
    if residual(lo) * residual(hi) > 0:
        return None
    return float(brentq(residual, lo, hi, xtol=1e-10))


def mesh_convergence(
    results: Sequence[CollocationResult], rtol: float = CONVERGENCE_RTOL, order: float = SCHEME_ORDER
) -> MeshConvergence:
    """Whether a refinement has converged, and the continuous optimum it points to.

    Args:
        results: solves of one problem on at least two meshes (any order).
        rtol: largest relative change between the two finest meshes that counts as converged.
        order: the order used for Richardson extrapolation (the scheme's; the peak objective,
            whose optimum has kinks, converges more slowly, so its estimate is rougher).

    Returns:
        The verdict; ``converged`` also needs every solve to have converged.
    """
    if len(results) < 2:
        raise ValueError("mesh convergence needs at least two meshes")
    ordered = sorted(results, key=lambda r: r.nodes)
    nodes = tuple(r.nodes for r in ordered)
    values = tuple(r.objective_value for r in ordered)
    h = [1.0 / (N - 1) for N in nodes]
    coarse, fine = values[-2], values[-1]
    change = abs(fine - coarse) / max(abs(fine), math.ulp(1.0))
    # J* = J_f + (J_f - J_c) h_f^p / (h_c^p - h_f^p): exact for J = J* + C h^p
    extrapolated = fine + (fine - coarse) * h[-1] ** order / (h[-2] ** order - h[-1] ** order)
    p = observed_order(h[-3:], values[-3:]) if len(values) >= 3 else None
    used = min(max(p, 0.5), order) if p is not None else SLOWEST_ORDER
    settle = abs(fine - coarse) * h[-1] ** used / (h[-2] ** used - h[-1] ** used)
    settled = change < rtol or settle <= SETTLE_RTOL * max(abs(fine), math.ulp(1.0))
    return MeshConvergence(
        nodes=nodes,
        values=values,
        relative_change=change,
        converged=settled and all(r.converged for r in ordered),
        observed_order=p,
        extrapolated=extrapolated,
        error_estimate=abs(extrapolated - fine),
        settle_estimate=settle,
        order_used=used,
    )
