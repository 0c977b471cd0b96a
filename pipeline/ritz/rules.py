"""The quadrature-rule policy of a Ritz solve: which rule an integral starts on, where the
constraints are imposed before any exchange, and when two values count as the same.

A global family is integrated by one Gauss-Legendre rule (or the appendix's Romberg); a family
of local support (B-splines: finite elements in time) element by element, so every panel's
integrand is a polynomial of the element and the rule converges spectrally."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from pipeline.ritz import quadrature
from pipeline.ritz.expansion import Expansion


class ProgramSpec(Protocol):
    """What the policy reads of a program (:class:`pipeline.problem.spec.ProgramSpec`)."""

    terms: str
    n_terms: int
    nodes: int
    peak_nodes: int
    quadrature: str

    def expansion(self) -> Expansion: ...


AUTO_NODES_RTOL = 1e-10  # automatic Gauss-Legendre nodes: doubling them changes f by less
# Families of local support are integrated element by element, from 4 nodes per element (exact
# for degree 7 on each), doubled until the value settles as a global rule is (first on the
# starting motion, then at the optimum): with quintic B-splines the 3R task needs 8 per element
# up to about 33 terms and 4 beyond (measured).
ELEMENT_NODES = 4
ELEMENT_NODES_MAX = 64  # nodes per element beyond which the starting motion's rule is not refined
ELEMENT_CONSTRAINT_POINTS = 4  # Chebyshev-Lobatto points per element (at least) for peak / bounds
RULE_ROUNDS = 6  # times a solve is repeated on a finer rule before the rule counts as not settled
# A window is a short stretch where the integrand changes fast (a joint with dry friction passing
# through rest: its smooth Coulomb torque turns over within a velocity band, see
# pipeline.model.friction): its own panel of at least this many Gauss-Legendre nodes
WINDOW_NODES = 12
Windows = tuple[tuple[float, float], ...]  # (start, end) in normalised time, disjoint and sorted


def auto_nodes(spec: ProgramSpec, fixed: int = 0) -> int:
    """The first rule tried: Gauss-Legendre nodes (spec.nodes, or growing with the terms) for a
    global family, nodes per element for one of local support (spec.nodes shared out). ``fixed``:
    a term's own rule (the absolute torques' kinks: a fixed, generous rule) unless spec.nodes."""
    edges = spec.expansion().breakpoints()
    if edges is not None:
        elements = len(edges) - 1
        if spec.nodes:
            return max(1, math.ceil(spec.nodes / elements))
        if fixed:
            return max(ELEMENT_NODES, math.ceil(fixed / elements))
        return ELEMENT_NODES
    if spec.nodes:
        return spec.nodes
    if fixed:
        return fixed
    per_term = 4 if spec.terms in ("trig", "harmonic") else 2  # oscillating terms need more
    return 24 + per_term * spec.n_terms


def integral_rule(spec: ProgramSpec, size: int | None = None, fixed: int = 0, windows: Windows = ()) -> quadrature.Rule:
    """The rule of an integral objective: Romberg at a level, Gauss-Legendre with N nodes, or
    (families of local support) Gauss-Legendre with N nodes on each element; with ``windows``,
    a composite rule whose panels end at the elements' and the windows' edges: a window gets a
    panel of its own (at least :data:`WINDOW_NODES` nodes, growing with the size), every other
    panel the rule's density (N per unit of normalised time, or per element)."""
    if spec.quadrature == "romberg":
        return quadrature.romberg(size if size is not None else quadrature.ROMBERG_MIN_LEVEL)
    size = size if size is not None else auto_nodes(spec, fixed)
    edges = spec.expansion().breakpoints()
    if not windows:
        if edges is not None:
            return quadrature.element_gauss(edges, size)
        return quadrature.gauss_legendre(size)
    base = np.array([0.0, 1.0]) if edges is None else np.asarray(edges, dtype=float)
    cuts = np.unique(np.clip(np.concatenate([base, np.ravel(windows)]), 0.0, 1.0))
    lo, hi = cuts[:-1], cuts[1:]
    mid = 0.5 * (lo + hi)
    inside = np.zeros(len(mid), dtype=bool)
    for a, b in windows:
        inside |= (mid > a) & (mid < b)
    # per unit length: N for a global rule, N per element for a local family
    element = np.diff(base)[np.clip(np.searchsorted(base, mid) - 1, 0, len(base) - 2)]
    density = size / element
    window = max(WINDOW_NODES, size if edges is not None else size // 2)
    orders = np.where(inside, window, np.maximum(2, np.ceil(density * (hi - lo)))).astype(int)
    return quadrature.panel_gauss(cuts, orders, f"{'element' if edges is not None else 'gauss'}-{size}+{len(windows)}w")


def constraint_nodes(spec: ProgramSpec) -> np.ndarray:
    """Where the peak's epigraph and the bounds are imposed before any exchange: ``peak_nodes``
    Chebyshev-Lobatto points, or for a family of local support as many spread over the elements
    (at least ELEMENT_CONSTRAINT_POINTS each)."""
    edges = spec.expansion().breakpoints()
    if edges is None or len(edges) == 2:
        return quadrature.chebyshev_lobatto(spec.peak_nodes)
    elements = len(edges) - 1
    per = max(ELEMENT_CONSTRAINT_POINTS, math.ceil((spec.peak_nodes - 1) / elements) + 1)
    return quadrature.element_lobatto(edges, per)


def settled(a: float, b: float, rtol: float = AUTO_NODES_RTOL) -> bool:
    """Whether ``a`` and ``b`` agree to ``rtol`` (relative to ``1 + |b|``)."""
    return abs(b - a) <= rtol * (1.0 + abs(b))
