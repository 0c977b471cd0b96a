"""Quadrature rules on the normalised interval ``0 <= s <= 1``.

A :class:`Rule` is a set of nodes and weights with ``int_0^T f(t) dt ~ T * sum_k w_k f(s_k T)``.
The solver evaluates torques only at the nodes of one rule, so a rule is plain data.

* Gauss-Legendre (default): exact for polynomials of degree 2N-1; the integrands here are
  smooth (entire functions of s), so the error falls faster than any power of N.
* Romberg, as the thesis's appendix (subroutine ``RESTNT``): trapezoid sums on 2^k panels with
  Richardson extrapolation, refined until two successive diagonal values agree to a relative
  tolerance (the appendix's ``EPSINT = 1.E-3``). The equivalent node weights of each level are
  computed, so a Romberg estimate is also a rule.
* Chebyshev-Lobatto points (with both ends) for the peak-torque constraints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

ROMBERG_MIN_LEVEL = 2  # 4 panels: the appendix's first convergence test (its J = 3)
ROMBERG_MAX_LEVEL = 14  # 16384 panels


@dataclass(frozen=True)
class Rule:
    """Nodes ``s`` in [0, 1] and weights ``w`` (summing to 1)."""

    s: np.ndarray
    w: np.ndarray
    name: str

    def integrate(self, values: np.ndarray, T: float) -> np.ndarray:
        """``int_0^T`` of a function given by its values at the nodes (last axis)."""
        return T * (np.asarray(values) @ self.w)


def _legendre(N: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P_N(x)`` and ``P_N'(x)`` by the three-term recurrence."""
    p0, p1 = np.ones_like(x), x.copy()
    for k in range(2, N + 1):
        p0, p1 = p1, ((2 * k - 1) * x * p1 - (k - 1) * p0) / k
    return p1, N * (x * p1 - p0) / (x * x - 1.0)


def legendre_gauss(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1], ascending: Newton's method on ``P_N`` from
    Tricomi's estimates ``cos(pi (i - 1/4) / (N + 1/2))``, weights ``2 / ((1 - x^2) P_N'(x)^2)``.

    Why not ``numpy.polynomial.legendre.leggauss``: it finds the nodes as eigenvalues of the
    companion matrix (LAPACK, O(N^3): 9 ms for 32 nodes and 120 ms for 200 measured on this
    machine under load, against 0.9 and 26 ms here), which made a solve's first rule cost more
    than the solve; and its weights drift with N (1e-12 relative at 200 nodes, 1e-10 at 1000,
    against 1e-15 here, measured on the integrals of x^k)."""
    # Tricomi's estimate with its 1/N^2 and 1/N^3 terms: within 1e-6 of a node, so that two or
    # three Newton steps reach round-off
    x = -(1.0 - 1.0 / (8.0 * N**2) + 1.0 / (8.0 * N**3)) * np.cos(np.pi * (np.arange(1, N + 1) - 0.25) / (N + 0.5))
    if N == 1:
        return np.zeros(1), np.array([2.0])
    for _ in range(100):
        p, dp = _legendre(N, x)
        dx = p / dp
        x = x - dx
        if np.max(np.abs(dx)) <= 1e-16:
            break
    _, dp = _legendre(N, x)
    return x, 2.0 / ((1.0 - x * x) * dp * dp)


@lru_cache(maxsize=64)
def gauss_legendre(N: int) -> Rule:
    if N < 1:
        raise ValueError(f"Gauss-Legendre needs at least 1 node, got {N}")
    x, w = legendre_gauss(N)
    return Rule(s=0.5 * (x + 1.0), w=0.5 * w, name=f"gauss-legendre-{N}")


@lru_cache(maxsize=32)
def romberg(level: int) -> Rule:
    """Romberg's estimate R(level, level) on 2**level panels, as a rule on 2**level + 1 nodes."""
    if level < 0:
        raise ValueError("Romberg level must be >= 0")
    npts = 2**level + 1
    s = np.linspace(0.0, 1.0, npts)
    # trapezoid weights of each coarser level, expressed on the finest grid
    R = []
    for j in range(level + 1):
        step = 2 ** (level - j)
        w = np.zeros(npts)
        w[::step] = 1.0 / 2**j
        w[0] *= 0.5
        w[-1] *= 0.5
        R.append([w])
        for k in range(1, j + 1):
            R[j].append(R[j][k - 1] + (R[j][k - 1] - R[j - 1][k - 1]) / (4**k - 1))
    return Rule(s=s, w=R[level][level], name=f"romberg-{level}")


def romberg_level(integrand: Callable[[np.ndarray], np.ndarray], rtol: float = 1e-3) -> tuple[int, float]:
    """The appendix's adaptive Romberg: the first level whose diagonal value agrees with the
    previous one to ``rtol`` (relative), and that value. ``integrand`` maps nodes s to values."""
    values = integrand(romberg(ROMBERG_MAX_LEVEL).s[:: 2 ** (ROMBERG_MAX_LEVEL - 1)])  # 3 points
    cache = {1: values}
    prev = float(romberg(1).w @ values)
    for level in range(ROMBERG_MIN_LEVEL, ROMBERG_MAX_LEVEL + 1):
        rule = romberg(level)
        old = cache[level - 1]
        new = np.empty(len(rule.s))
        new[::2] = old
        new[1::2] = integrand(rule.s[1::2])
        cache[level] = new
        value = float(rule.w @ new)
        if abs(value - prev) <= rtol * abs(value):
            return level, value
        prev = value
    return ROMBERG_MAX_LEVEL, prev


@lru_cache(maxsize=32)
def chebyshev_lobatto(N: int) -> np.ndarray:
    """N points in [0, 1] including both ends, clustered towards the ends."""
    if N < 2:
        raise ValueError("Chebyshev-Lobatto needs at least 2 points")
    return 0.5 * (1.0 - np.cos(np.pi * np.arange(N) / (N - 1)))


def composite_gauss(panels: int, order: int = 8) -> Rule:
    """Composite Gauss-Legendre (for integrands with kinks, such as |tau|)."""
    return element_gauss(np.linspace(0.0, 1.0, panels + 1), order)


def element_gauss(edges: np.ndarray, order: int) -> Rule:
    """Gauss-Legendre with ``order`` nodes on each element ``[edges[i], edges[i+1]]`` of [0, 1].

    The rule for motions that are piecewise polynomials (finite elements in time): on each
    element the integrand is analytic, so the rule converges spectrally in ``order``, where one
    global rule would converge only algebraically across the elements' joins."""
    if order < 1:
        raise ValueError(f"Gauss-Legendre needs at least 1 node per element, got {order}")
    return _element_gauss(tuple(np.asarray(edges, dtype=float).tolist()), order)


@lru_cache(maxsize=64)
def _element_gauss(edges: tuple[float, ...], order: int) -> Rule:
    edges = np.array(edges)
    x, w = legendre_gauss(order)
    h = np.diff(edges)[:, None]
    s = (edges[:-1, None] + 0.5 * h * (x + 1.0)).ravel()
    ww = (0.5 * h * w).ravel()
    return Rule(s=s, w=ww, name=f"element-gauss-{len(edges) - 1}x{order}")


def panel_gauss(edges: np.ndarray, orders: np.ndarray, name: str) -> Rule:
    """Gauss-Legendre with ``orders[i]`` nodes on each panel ``[edges[i], edges[i+1]]`` of [0, 1]:
    a composite rule whose panels follow the integrand (finer where it changes fast)."""
    edges = np.asarray(edges, dtype=float)
    s, w = [], []
    for a, b, k in zip(edges[:-1], edges[1:], np.asarray(orders, dtype=int), strict=True):
        x, wx = legendre_gauss(int(k))
        s.append(a + 0.5 * (b - a) * (x + 1.0))
        w.append(0.5 * (b - a) * wx)
    return Rule(s=np.concatenate(s), w=np.concatenate(w), name=name)


def element_lobatto(edges: np.ndarray, per_element: int) -> np.ndarray:
    """``per_element`` Chebyshev-Lobatto points on every element (shared edges once): the
    constraint nodes of a motion of local support."""
    edges = np.asarray(edges, dtype=float)
    pts = chebyshev_lobatto(max(2, per_element))[:-1]  # each element's right edge is the next's left
    s = (edges[:-1, None] + np.diff(edges)[:, None] * pts[None, :]).ravel()
    return np.append(s, edges[-1])
