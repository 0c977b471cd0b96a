"""A Ritz expansion through via points: a motion that passes given configurations at given
fractions of its traveling time without stopping there (a work cycle's pass-through stations).

With via points ``q(s_k) = Q_k`` at normalised times ``0 < s_1 < ... < s_K < 1`` the expansion
stays linear in its weights and every via point holds exactly, whatever the weights:

* every term is the family's term times ``P(s) = prod_k (s - s_k)``, which vanishes at every via
  point (and keeps the term's own zeros at both ends), while its velocity and acceleration there
  stay free: the motion passes through, continuous in all its derivatives;
* the base gains one part per via point, ``L_k(s) = (s (1 - s))^a prod_{j != k} (s - s_j)``
  scaled to ``L_k(s_k) = 1`` (``a`` = 2 under the cubic and half-cosine bases, 3 under the quintic,
  so that it leaves the base's boundary velocities and accelerations alone), weighted by
  ``Q_k - base(s_k)``: the base then passes every via point.

The base at a via point must not depend on T, so the motion starts and ends at rest.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import Polynomial

from pipeline.errors import InputError
from pipeline.ritz.expansion import MAX_ORDER, Boundary, Expansion, ScaledBasis, cached_shapes

ViaPoints = tuple[tuple[float, tuple[float, ...]], ...]  # (s_k, Q_k in SI units), s_k increasing


def _derivatives(p: Polynomial, s: np.ndarray) -> np.ndarray:
    """``p`` and its first three derivatives at ``s``: ``(4, N)``."""
    return np.stack([p.deriv(k)(s) if k else p(s) for k in range(MAX_ORDER + 1)])


def check_via(via: ViaPoints, boundary: Boundary) -> None:
    """Refuse via points out of order or outside (0, 1), of the wrong size, or with a boundary
    that is not at rest (the base at a via point would depend on T)."""
    s = [v[0] for v in via]
    if not all(a < b for a, b in zip([0.0, *s], [*s, 1.0], strict=True)):
        raise InputError(f"via points: their times must increase strictly inside the motion, got fractions {s}")
    if any(len(v[1]) != boundary.n for v in via):
        raise InputError(f"via points: expected {boundary.n} values each (one per joint)")
    if np.any(boundary.qd0) or np.any(boundary.qdT) or boundary.accelerations_given:
        raise InputError("via points: the motion through them must start and end at rest")


class ViaExpansion(Expansion):
    """:class:`Expansion` through ``via`` (see the module docstring)."""

    def __init__(self, boundary: Boundary, base: str, family: str, m: int, via: ViaPoints):
        super().__init__(boundary, base, family, m)
        check_via(via, boundary)
        self.via = via
        self.s_via = np.array([v[0] for v in via])
        self.Q = np.array([v[1] for v in via], dtype=float)  # (K, n)
        self._key = self.s_via.tobytes()
        self._P = Polynomial.fromroots(self.s_via)
        ends = Polynomial([0.0, 1.0, -1.0]) ** (3 if base == "quintic" else 2)  # (s (1 - s))^a
        self._L = []
        for k, sk in enumerate(self.s_via):
            others = Polynomial.fromroots(np.delete(self.s_via, k)) if len(self.s_via) > 1 else Polynomial([1.0])
            L = ends * others
            self._L.append(L / L(sk))

    def base_parts(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g, p, coef = super().base_parts(s)
        at = super().base_parts(self.s_via)  # the base at the via points (T-free: rest at both ends)
        base_via = np.einsum("pk,pi->ki", at[0][0], at[2])  # (K, n)
        s = np.asarray(s, dtype=float)
        extra = cached_shapes(
            f"{self.base}-via-{self._key.hex()}",
            len(self._L),
            s,
            lambda m, s: np.stack([_derivatives(L, s) for L in self._L], axis=1),
        )
        return (
            np.concatenate([g, extra], axis=1),
            np.concatenate([p, np.zeros(len(self._L))]),
            np.vstack([coef, self.Q - base_via]),
        )

    def term_shapes(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g, p = super().term_shapes(s)
        if self.m == 0:
            return g, p
        s = np.asarray(s, dtype=float)

        def shapes(m: int, s: np.ndarray) -> np.ndarray:
            P = _derivatives(self._P, s)[:, None, :]  # (4, 1, N)
            # (phi P)^(k) by Leibniz: sum_j C(k, j) phi^(j) P^(k - j)
            binom = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1))
            return np.stack([sum(c * g[j] * P[k - j] for j, c in enumerate(binom[k])) for k in range(MAX_ORDER + 1)])

        return cached_shapes(f"{self.family.name}-via-{self._key.hex()}", self.m, s, shapes), p

    def term_basis(self, s: np.ndarray, T: float) -> ScaledBasis:
        if self.m == 0:
            return ScaledBasis.empty(len(np.atleast_1d(s)))
        g, p = self.term_shapes(s)
        return ScaledBasis(g, p[:, None], np.asarray(s, dtype=float), T)
