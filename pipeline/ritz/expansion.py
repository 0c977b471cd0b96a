"""Rayleigh-Ritz expansion of joint motions (thesis Eqs. 8, 18, 20, 23 and the appendix).

Each joint ``i`` moves as ``theta_i(t) = phi_0i(t) + sum_j c_ij phi_j(t)`` on ``0 <= t <= T``: a
base ``phi_0i`` that meets the boundary conditions, plus terms that vanish with their first
derivative at both ends, so any weights keep the boundary conditions.

Everything is written in normalised time ``s = t / T`` as ``T**p * g(s)``: a term's shape ``g``
and its power of ``T``. Then, exactly,

* time derivatives: ``d^k/dt^k [T**p g(s)] = T**(p-k) g^(k)(s)``;
* at fixed ``s`` (what a quadrature on ``[0, T]`` with nodes ``s_k T`` needs):
  ``d/dT [T**(p-k) g^(k)] = (p-k) T**(p-k-1) g^(k)``;
* at fixed ``t``: ``d/dT [T**(p-k) g^(k)(t/T)] = T**(p-k-1) ((p-k) g^(k) - s g^(k+1))``.

Term families are registered in :data:`FAMILIES` by name; bases in :data:`BASES`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.polynomial import Legendre, Polynomial
from numpy.polynomial import polynomial as P

from pipeline.errors import InputError

MAX_ORDER = 3  # derivatives of g needed: 0..2 for q, qd, qdd, and 3 for d(qdd)/dT at fixed t

# shapes(m, s) -> array (MAX_ORDER + 1, m, len(s)) of g_j^(k)(s), k = 0..3, for terms j = 1..m
# (a family may depend on m as a whole, as B-splines do through their knots)
ShapesFn = Callable[[int, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TermFamily:
    """A family of Ritz terms ``phi_j = T**power(j) * shape_j(t/T)``, j = 1, 2, ..., m.

    ``breakpoints(m)``, for a family of local support (finite elements in time), gives the
    element edges in normalised time (0 and 1 included): each term is a polynomial on every
    element and nonzero on a few neighbouring ones only, so quadrature runs element by element
    and the Gauss-Newton matrix is banded. ``None`` for global families.
    ``first_terms`` and ``next_terms`` give the sequence of term counts an automatic choice
    tries (each space containing the previous one), and ``refine`` carries weights from one
    count to the next (exactly, where the spaces are nested).
    """

    name: str
    description: str
    shapes: ShapesFn
    power: Callable[[int], int]
    breakpoints: Callable[[int], np.ndarray] | None = None
    # 8: on every arm measured (the thesis's tasks, the 6R and 7R test tasks) 4 terms of the
    # global families are 1e-3 to 3e-2 from the optimum, so the automatic count never stops there
    first_terms: int = 8
    next_terms: Callable[[int], int] = lambda m: 2 * m
    refine: Callable[[np.ndarray, int], np.ndarray] | None = None

    @property
    def local(self) -> bool:
        return self.breakpoints is not None

    def refined(self, c: np.ndarray, m_new: int) -> np.ndarray:
        """Weights ``c`` (n, m) carried to ``m_new`` terms: the same motion where the space of m
        terms lies in that of ``m_new`` (default: terms 1..m are the same functions for every
        m, so the new terms start at 0)."""
        c = np.asarray(c, dtype=float)
        if self.refine is not None:
            return self.refine(c, m_new)
        out = np.zeros((c.shape[0], m_new))
        k = min(c.shape[1], m_new)
        out[:, :k] = c[:, :k]
        return out

    def derivatives(self, m: int, s: np.ndarray, T: float) -> ScaledBasis:
        """Terms 1..m at normalised times ``s``: values and derivatives, see :class:`ScaledBasis`."""
        if m == 0:
            return ScaledBasis.empty(len(s))
        s = np.asarray(s, dtype=float)
        g = cached_shapes(self.name, m, s, self.shapes)  # (4, m, N)
        p = np.array([self.power(j) for j in range(1, m + 1)], dtype=float)[:, None]
        return ScaledBasis(g, p, s, T)


_SHAPE_CACHE: dict[tuple[str, int, bytes], np.ndarray] = {}
_SHAPE_CACHE_SIZE = 256


def cached_shapes(name: str, m: int, s: np.ndarray, shapes: ShapesFn) -> np.ndarray:
    """``shapes(m, s)``, memoised: shapes depend only on the nodes, which solvers reuse."""
    key = (name, m, s.tobytes())
    g = _SHAPE_CACHE.get(key)
    if g is None:
        if len(_SHAPE_CACHE) >= _SHAPE_CACHE_SIZE:
            _SHAPE_CACHE.clear()
        g = _SHAPE_CACHE[key] = shapes(m, s)
    return g


def _per_term(shape: Callable[[int, np.ndarray], np.ndarray]) -> ShapesFn:
    return lambda m, s: np.stack([shape(j, s) for j in range(1, m + 1)], axis=1)


class ScaledBasis:
    """Functions ``T**p g(s)`` at nodes: ``value[k]`` is the k-th time derivative (k = 0, 1, 2).

    ``dT`` and ``d2T`` are first and second derivatives of ``value`` with respect to T at fixed
    ``s``; ``dT_t`` is the first derivative with respect to T at fixed ``t``. Each array has
    shape ``(3, F, N)`` for F functions at N nodes; with ``coef`` (shape ``(F, n)``) the functions
    are combined into n per-joint sums, shape ``(3, n, N)``. Each array is computed when first
    used (a fixed-T solve never needs the T derivatives).
    """

    def __init__(self, g: np.ndarray, p: np.ndarray, s: np.ndarray, T: float, coef: np.ndarray | None = None):
        self._g, self._s, self._T, self._coef = g, s, T, coef
        self._e = p[None] - np.arange(3.0)[:, None, None]  # exponent of T per derivative order

    @staticmethod
    def empty(N: int) -> ScaledBasis:
        return ScaledBasis(np.zeros((4, 0, N)), np.zeros((0, 1)), np.zeros(N), 1.0)

    def _combined(self, a: np.ndarray) -> np.ndarray:
        return a if self._coef is None else np.einsum("dpk,pi->dik", a, self._coef)

    @cached_property
    def value(self) -> np.ndarray:
        return self._combined(self._T**self._e * self._g[:3])

    @cached_property
    def dT(self) -> np.ndarray:
        e = self._e
        return self._combined(e * self._T ** (e - 1) * self._g[:3])

    @cached_property
    def d2T(self) -> np.ndarray:
        e = self._e
        return self._combined(e * (e - 1) * self._T ** (e - 2) * self._g[:3])

    @cached_property
    def dT_t(self) -> np.ndarray:
        e = self._e
        return self._combined(self._T ** (e - 1) * (e * self._g[:3] - self._s * self._g[1:4]))

    # the third time derivative (the jerk), ``T**(p-3) g'''(s)``, and its T derivatives at fixed s:
    # ``(F, N)``, or ``(n, N)`` combined; only a jerk bound reads them
    def _jerk_part(self, k: int) -> np.ndarray:
        e = self._e[0] - 3.0  # (F, 1)
        factor = {0: 1.0, 1: e, 2: e * (e - 1.0)}[k]
        a = factor * self._T ** (e - k) * self._g[3]
        return a if self._coef is None else np.einsum("pk,pi->ik", a, self._coef)

    @cached_property
    def jerk(self) -> np.ndarray:
        return self._jerk_part(0)

    @cached_property
    def jerk_dT(self) -> np.ndarray:
        return self._jerk_part(1)

    @cached_property
    def jerk_d2T(self) -> np.ndarray:
        return self._jerk_part(2)


def _trig_shape(j: int, s: np.ndarray) -> np.ndarray:
    # Eq. 23: phi_j = 1 - cos(2 j pi t / T)
    w = 2.0 * np.pi * j
    c, sn = np.cos(w * s), np.sin(w * s)
    return np.stack([1.0 - c, w * sn, w**2 * c, -(w**3) * sn])


def _poly_derivatives(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.stack([P.polyval(s, P.polyder(coef, k)) if k else P.polyval(s, coef) for k in range(4)])


def _poly_shape(j: int, s: np.ndarray) -> np.ndarray:
    # Eq. 20: phi_j = t^(1+j) (T-t)^2 = T^(3+j) s^(1+j) (1-s)^2
    coef = np.zeros(j + 4)
    coef[j + 1], coef[j + 2], coef[j + 3] = 1.0, -2.0, 1.0
    return _poly_derivatives(coef, s)


@lru_cache(maxsize=64)
def _legendre_term(j: int) -> tuple[Legendre, ...]:
    # g_j'' = sqrt(2n+1) P_n(2s-1) with n = j+1 >= 2, integrated twice from s = 0. P_n is orthogonal
    # to 1 and s, so g_j and g_j' vanish at s = 1 too; the g_j'' are orthonormal on [0, 1].
    n = j + 1
    g = Legendre.basis(n, domain=[0.0, 1.0]).integ(2, lbnd=0.0) * np.sqrt(2 * n + 1)
    return (g, *(g.deriv(k) for k in range(1, MAX_ORDER + 1)))


def _legendre_shape(j: int, s: np.ndarray) -> np.ndarray:
    return np.stack([f(s) for f in _legendre_term(j)])


BSPLINE_DEGREE = 5  # quintic: accelerations, hence torques, are C^2 across knots


def _bspline_degree(m: int) -> int:
    return min(BSPLINE_DEGREE, m + 3)


def _bspline_breakpoints(m: int) -> np.ndarray:
    """Element edges of the m-term B-spline family: uniform, ``max(1, m - 1)`` elements."""
    return np.linspace(0.0, 1.0, m + 5 - _bspline_degree(m))  # K interior knots, K = m + 3 - p


@lru_cache(maxsize=32)
def _bspline_knots(m: int) -> tuple[np.ndarray, int]:
    p = _bspline_degree(m)
    inner = _bspline_breakpoints(m)[1:-1]
    return np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)]), p


def _bspline_shapes(m: int, s: np.ndarray) -> np.ndarray:
    """m clamped B-splines on uniform knots that vanish with their slope at both ends.

    A clamped spline of degree p on K interior knots has K + p + 1 basis functions; the first two
    and last two are the only ones with a value or slope at an end, so they are dropped. All
    basis functions are evaluated at once (one design matrix per derivative order, of local
    support, so each node has at most p + 1 nonzero terms).
    """
    # here, not at the top: scipy.interpolate takes half a second to import, and the command
    # line imports this module for the family names in its help
    from scipy.interpolate import BSpline

    knots, p = _bspline_knots(m)
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    count = len(knots) - p - 1
    out = np.empty((MAX_ORDER + 1, m, len(s)))
    for k in range(MAX_ORDER + 1):
        if k > p:
            out[k] = 0.0
            continue
        # derivatives of every basis function: a spline whose coefficients are the identity
        spl = BSpline(knots, np.eye(count), p, extrapolate=False)
        out[k] = np.nan_to_num(spl(s, nu=k)).T[2 : count - 2]
    return out


@lru_cache(maxsize=32)
def _bspline_refinement(m: int, m_new: int) -> np.ndarray:
    """R with B_old = B_new R (least squares on many points; exact when the knots are nested)."""
    s = np.linspace(0.0, 1.0, 8 * max(m, m_new) + 17)
    old, new = _bspline_shapes(m, s)[0], _bspline_shapes(m_new, s)[0]
    R, *_ = np.linalg.lstsq(new.T, old.T, rcond=None)
    return R  # (m_new, m)


def _bspline_refine(c: np.ndarray, m_new: int) -> np.ndarray:
    m = c.shape[1]
    if m == 0:
        return np.zeros((c.shape[0], m_new))
    return c @ _bspline_refinement(m, m_new).T


def _harmonic_shape(j: int, s: np.ndarray) -> np.ndarray:
    # odd j: the thesis's symmetric term 1 - cos(2 k pi s), k = (j+1)/2; even j: the antisymmetric
    # sin(2 k pi s) - k sin(2 pi s), k = j/2 + 1, which also vanishes with its slope at both ends
    if j % 2:
        return _trig_shape((j + 1) // 2, s)
    k = j // 2 + 1
    out = np.zeros((MAX_ORDER + 1, len(s)))
    for freq, amp in ((2 * np.pi * k, 1.0), (2 * np.pi, -float(k))):
        sn, c = np.sin(freq * s), np.cos(freq * s)
        out += amp * np.stack([sn, freq * c, -(freq**2) * sn, -(freq**3) * c])
    return out


FAMILIES: dict[str, TermFamily] = {
    "trig": TermFamily(
        "trig",
        "thesis Eq. 23: 1 - cos(2 j pi t/T); all symmetric about T/2, so not complete",
        _per_term(_trig_shape),
        lambda j: 0,
    ),
    "poly": TermFamily(
        "poly",
        "thesis Eq. 20: t^(1+j) (T-t)^2; complete, ill-conditioned as terms grow",
        _per_term(_poly_shape),
        lambda j: 3 + j,
    ),
    "legendre": TermFamily(
        "legendre",
        "recommended: T^2 times the double integral of a Legendre polynomial; the space of Eq. 20, "
        "with orthonormal accelerations, so complete and well conditioned (weights in rad/s^2)",
        _per_term(_legendre_shape),
        lambda j: 2,
    ),
    "bspline": TermFamily(
        "bspline",
        "finite elements in time: clamped quintic B-splines on m - 1 uniform elements without the "
        "end functions; complete as terms grow, local support, so the solve is banded and its "
        "cost grows linearly with the terms (weights in rad)",
        _bspline_shapes,
        lambda j: 0,
        breakpoints=_bspline_breakpoints,
        first_terms=9,  # 8 elements
        next_terms=lambda m: 2 * m - 1,  # the elements double: each space contains the last
        refine=_bspline_refine,
    ),
    "harmonic": TermFamily(
        "harmonic",
        "the trig terms interleaved with antisymmetric sin(2 k pi t/T) - k sin(2 pi t/T); "
        "complete, but converges slowly (weights in rad)",
        _per_term(_harmonic_shape),
        lambda j: 0,
    ),
}
# ---------------------------------------------------------------------------------------------
# Families clamped to zero acceleration at both ends (the quintic base)
# ---------------------------------------------------------------------------------------------
# Term families that vanish with their velocity and acceleration at both ends, for the quintic
# base (which meets positions, velocities and accelerations): with them every weight keeps the
# boundary accelerations too, so a rest-to-rest motion starts and stops without a step in
# acceleration (what a controller on a real arm can follow).
#
# * ``legendre``: ``g_j'' = c_n s (1 - s) P_n'(2s - 1)``, n = j + 2 >= 3, integrated twice from 0:
#   ``s (1 - s) P_n'`` is orthogonal to 1 and s on [0, 1] (integrate by parts: it is
#   ``-(d/ds)[s (1 - s)] P_n`` against them, of degree 1 and 2 < n), so ``g_j`` and ``g_j'`` vanish
#   at 1; it vanishes at both ends itself. The accelerations are normalised to unit L2 norm.
#   Complete in the space of motions with those boundary values (every such polynomial motion).
# * ``bspline``: clamped quintic B-splines on ``m + 1`` uniform elements without the three end
#   functions at each end (the only ones with a value, slope or curvature at an end).
# * ``poly``: thesis Eq. 20 one order higher at each end, ``t^(2+j) (T-t)^3``.
#
# The thesis's ``trig`` and ``harmonic`` terms have accelerations at the ends and no such variant.


@lru_cache(maxsize=64)
def _clamped_legendre_term(j: int) -> tuple[Legendre, ...]:
    # in the Legendre basis throughout: a power-basis polynomial of degree 20 loses every digit
    n = j + 2
    bubble = Legendre.cast(Polynomial([0.0, 1.0, -1.0]), domain=[0.0, 1.0])  # s (1 - s)
    phi = bubble * Legendre.basis(n, domain=[0.0, 1.0]).deriv()
    x, w = np.polynomial.legendre.leggauss(2 * n + 4)
    phi = phi / np.sqrt(float(np.sum(0.5 * w * phi(0.5 * (x + 1.0)) ** 2)))
    g = phi.integ(2, lbnd=0.0)
    return (g, *(g.deriv(k) for k in range(1, MAX_ORDER + 1)))


def _clamped_legendre_shape(j: int, s: np.ndarray) -> np.ndarray:
    return np.stack([f(s) for f in _clamped_legendre_term(j)])


def _clamped_poly_shape(j: int, s: np.ndarray) -> np.ndarray:
    # t^(2+j) (T-t)^3 = T^(5+j) s^(2+j) (1-s)^3
    coef = np.zeros(j + 6)
    coef[j + 2 : j + 6] = (1.0, -3.0, 3.0, -1.0)
    return _poly_derivatives(coef, s)


def _clamped_bspline_breakpoints(m: int) -> np.ndarray:
    """Element edges of the m-term family: ``m + 1`` uniform elements."""
    return np.linspace(0.0, 1.0, m + 2)


def _clamped_bspline_shapes(m: int, s: np.ndarray) -> np.ndarray:
    from scipy.interpolate import BSpline  # half a second to import: only when used

    p = BSPLINE_DEGREE
    inner = _clamped_bspline_breakpoints(m)[1:-1]
    knots = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    count = len(knots) - p - 1  # m + 6
    out = np.empty((MAX_ORDER + 1, m, len(s)))
    spl = BSpline(knots, np.eye(count), p, extrapolate=False)
    for k in range(MAX_ORDER + 1):
        out[k] = np.nan_to_num(spl(s, nu=k)).T[3 : count - 3]
    return out


@lru_cache(maxsize=32)
def _clamped_bspline_refinement(m: int, m_new: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, 8 * max(m, m_new) + 17)
    old, new = _clamped_bspline_shapes(m, s)[0], _clamped_bspline_shapes(m_new, s)[0]
    R, *_ = np.linalg.lstsq(new.T, old.T, rcond=None)
    return R


def _clamped_bspline_refine(c: np.ndarray, m_new: int) -> np.ndarray:
    if c.shape[1] == 0:
        return np.zeros((c.shape[0], m_new))
    return c @ _clamped_bspline_refinement(c.shape[1], m_new).T


CLAMPED_FAMILIES: dict[str, TermFamily] = {
    "legendre": TermFamily(
        "legendre/clamped",
        "T^2 times the double integral of s (1 - s) P_n'(2s - 1): zero velocity and acceleration at both ends",
        _per_term(_clamped_legendre_shape),
        lambda j: 2,
    ),
    "poly": TermFamily(
        "poly/clamped",
        "t^(2+j) (T-t)^3: thesis Eq. 20 with zero acceleration at both ends",
        _per_term(_clamped_poly_shape),
        lambda j: 5 + j,
    ),
    "bspline": TermFamily(
        "bspline/clamped",
        "clamped quintic B-splines on m + 1 uniform elements without the three end functions at each end",
        _clamped_bspline_shapes,
        lambda j: 0,
        breakpoints=_clamped_bspline_breakpoints,
        first_terms=7,  # 8 elements
        next_terms=lambda m: 2 * m + 1,  # the elements double: each space contains the last
        refine=_clamped_bspline_refine,
    ),
}


RECOMMENDED_FAMILY = "legendre"

# the thesis's bases (half-cosine: the appendix's; cubic: Eq. 18) meet positions and velocities;
# the quintic also the accelerations, and its families' terms vanish with theirs (CLAMPED_FAMILIES)
BASES = ("half-cosine", "cubic", "quintic")
DEFAULT_BASE = "quintic"


@dataclass(frozen=True)
class Boundary:
    """Boundary conditions per joint, SI units (rad, rad/s, rad/s^2; m, m/s, m/s^2 for slides);
    the accelerations (zero by default) only the quintic base meets."""

    q0: np.ndarray
    qT: np.ndarray
    qd0: np.ndarray
    qdT: np.ndarray
    qdd0: np.ndarray | None = None
    qddT: np.ndarray | None = None

    def __post_init__(self) -> None:
        for key in ("qdd0", "qddT"):
            if getattr(self, key) is None:
                object.__setattr__(self, key, np.zeros(len(self.q0)))

    @property
    def n(self) -> int:
        return len(self.q0)

    @property
    def accelerations_given(self) -> bool:
        """Whether a boundary acceleration is not zero (the thesis's bases meet none)."""
        return bool(np.any(self.qdd0 != 0) or np.any(self.qddT != 0))


def family_of(name: str, base: str) -> TermFamily:
    """The term family ``name`` as the base needs it: the quintic base takes the family whose
    terms also vanish with their acceleration at both ends.

    Raises:
        InputError: an unknown family, or one with no such variant under the quintic base.
    """
    if name not in FAMILIES:
        raise InputError(f"unknown term family {name!r}: expected one of {', '.join(FAMILIES)}")
    if base != "quintic":
        return FAMILIES[name]
    if name not in CLAMPED_FAMILIES:
        raise InputError(
            f'term family {name!r} (the thesis\'s) has accelerations at the ends, which base "quintic" keeps at '
            f'their boundary values: use terms = {" or ".join(map(repr, CLAMPED_FAMILIES))}, or base = "cubic"'
        )
    return CLAMPED_FAMILIES[name]


def _half_cosine_shapes(s: np.ndarray) -> np.ndarray:
    # appendix INTERP: q0 + (qT - q0)/2 (1 - cos(pi t/T)); shapes for coefficients (q0, qT)
    w = np.pi
    c, sn = np.cos(w * s), np.sin(w * s)
    rise = 0.5 * np.stack([1.0 - c, w * sn, w**2 * c, -(w**3) * sn])
    one = np.zeros_like(rise)
    one[0] = 1.0
    return np.stack([one - rise, rise], axis=1)  # (4, 2, N)


def _quintic_shapes(s: np.ndarray) -> np.ndarray:
    # the quintic Hermite functions: q0 H0 + qT H1 + T qd0 H2 + T qdT H3 + T^2 qdd0 H4 + T^2 qddT H5
    coefs = [
        [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
        [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
        [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
        [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
        [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
        [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
    ]
    return np.stack([_poly_derivatives(np.array(c), s) for c in coefs], axis=1)  # (4, 6, N)


def _hermite_shapes(s: np.ndarray) -> np.ndarray:
    # Eq. 18 (cubic through both positions and velocities), written as Hermite functions:
    # q0 h00 + qT h01 + T qd0 h10 + T qdT h11. (The printed Eq. 17c/18 have misprints; this is
    # the cubic that Eqs. 16a-b define.)
    coefs = [
        [1.0, 0.0, -3.0, 2.0],  # h00
        [0.0, 0.0, 3.0, -2.0],  # h01
        [0.0, 1.0, -2.0, 1.0],  # h10
        [0.0, 0.0, -1.0, 1.0],  # h11
    ]
    return np.stack([_poly_derivatives(np.array(c), s) for c in coefs], axis=1)  # (4, 4, N)


class Expansion:
    """Ritz expansion of all joints: a base and ``m`` terms of one family per joint.

    Weights ``c`` have shape ``(n, m)`` (joint-major, as the appendix's ``X(NTERM*(I-1)+L)``).
    """

    def __init__(self, boundary: Boundary, base: str, family: str, m: int):
        if base not in BASES:
            raise InputError(f"unknown base {base!r}: expected one of {', '.join(BASES)}")
        fam = family_of(family, base)
        if boundary.accelerations_given and base != "quintic":
            raise InputError(
                f'base "{base}" meets positions and velocities, not the boundary accelerations given '
                '(qdd0, qddT): use base = "quintic"'
            )
        if m < 0:
            raise InputError(f"number of terms must be >= 0, got {m}")
        if base == "half-cosine" and (np.any(boundary.qd0 != 0) or np.any(boundary.qdT != 0)):
            raise InputError(
                'base "half-cosine" has zero velocity at both ends; the boundary velocities '
                'are not zero: use base = "cubic"'
            )
        self.boundary = boundary
        self.base = base
        self.family = fam
        self.m = m
        self.n = boundary.n

    @property
    def n_weights(self) -> int:
        return self.n * self.m

    def base_parts(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The base as parts ``T**p_k g_k(s)`` weighted per joint: shapes ``(4, P, N)``, powers
        ``(P,)`` and coefficients ``(P, n)`` (the plain data the compiled solver takes)."""
        b = self.boundary
        s = np.asarray(s, dtype=float)
        if self.base == "half-cosine":
            g = cached_shapes(self.base, 2, s, lambda m, s: _half_cosine_shapes(s))  # for q0, qT
            return g, np.zeros(2), np.stack([b.q0, b.qT])
        if self.base == "quintic":
            g = cached_shapes(self.base, 6, s, lambda m, s: _quintic_shapes(s))
            return g, np.array([0.0, 0.0, 1.0, 1.0, 2.0, 2.0]), np.stack([b.q0, b.qT, b.qd0, b.qdT, b.qdd0, b.qddT])
        g = cached_shapes(self.base, 4, s, lambda m, s: _hermite_shapes(s))
        return g, np.array([0.0, 0.0, 1.0, 1.0]), np.stack([b.q0, b.qT, b.qd0, b.qdT])

    def term_shapes(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The m terms as shapes ``(4, m, N)`` and powers of T ``(m,)``."""
        s = np.asarray(s, dtype=float)
        fam = self.family
        if self.m == 0:
            return np.zeros((MAX_ORDER + 1, 0, len(s))), np.zeros(0)
        g = cached_shapes(fam.name, self.m, s, fam.shapes)
        return g, np.array([fam.power(j) for j in range(1, self.m + 1)], dtype=float)

    def breakpoints(self) -> np.ndarray | None:
        """Element edges in normalised time for a family of local support, else None."""
        return None if not self.family.local else self.family.breakpoints(self.m)

    def base_basis(self, s: np.ndarray, T: float) -> ScaledBasis:
        """The base of every joint: arrays of shape ``(3, n, N)``."""
        s = np.asarray(s, dtype=float)
        g, p, coef = self.base_parts(s)
        # the parts weighted by per-joint coefficients: (3, parts, N) x (parts, n) -> (3, n, N)
        return ScaledBasis(g, p[:, None], s, T, coef)

    def term_basis(self, s: np.ndarray, T: float) -> ScaledBasis:
        """The m terms (same for every joint): arrays of shape ``(3, m, N)``."""
        return self.family.derivatives(self.m, s, T)

    def evaluate(self, c: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
        """Joint positions, velocities and accelerations at times ``t``: shape ``(3, n, N)``."""
        s = np.atleast_1d(np.asarray(t, dtype=float)) / T
        c = np.asarray(c, dtype=float).reshape(self.n, self.m)
        return self.base_basis(s, T).value + np.einsum("ij,djk->dik", c, self.term_basis(s, T).value)

    def jerk(self, c: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
        """Joint jerks (third time derivatives) at times ``t``: shape ``(n, N)``."""
        s = np.atleast_1d(np.asarray(t, dtype=float)) / T
        c = np.asarray(c, dtype=float).reshape(self.n, self.m)
        return self.base_basis(s, T).jerk + c @ self.term_basis(s, T).jerk

    def dT_fixed_t(self, c: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
        """Derivative of :meth:`evaluate` with respect to T at fixed times: ``(3, n, N)``."""
        s = np.atleast_1d(np.asarray(t, dtype=float)) / T
        c = np.asarray(c, dtype=float).reshape(self.n, self.m)
        return self.base_basis(s, T).dT_t + np.einsum("ij,djk->dik", c, self.term_basis(s, T).dT_t)
