"""SUMT: the Sequential Unconstrained Minimization Technique of Fiacco and McCormick (1968).

A general small nonlinear-programming solver; it knows nothing about robots. It solves

    minimise f(x)  subject to  g_j(x) > 0 (j = 1..m),  h_j(x) = 0 (j = 1..p)

(thesis Eq. 26) through a decreasing sequence r_1 > r_2 > ... > 0 of unconstrained minimisations
of the mixed penalty function (thesis Eq. 27)

    P(x, r) = f(x) - r sum_j ln g_j(x) + sum_j h_j(x)^2 / r,

each by Newton's method with a line search (thesis Eq. 28) that keeps every g_j positive. The
steps of the thesis's flow chart (section 2.5) map as follows:

1. an interior starting point; if ``x0`` violates some g_j, SUMT itself finds one (phase 1:
   minimise an auxiliary variable ``a`` subject to ``g_j(x) + a > 0`` until ``a < -delta``,
   a margin of 1e-3 of the largest ``|g_j(x0)|``; ``a`` starts just above the worst violation
   and the barrier weight is a tenth of it, so a nearly feasible start (a warm start with new
   constraints) is moved little); when phase 1 cannot get below 0, the least violation
   ``max_j -g_j`` it reached is the status INFEASIBLE's message;
2. ``r_1`` such that the duality-gap bound ``m r_1`` is 1 % of ``|f(x0)|`` (larger where the
   equalities' penalty at x0 would dwarf f), or as given;
3. minimise ``P(., r_k)`` (modified Newton: the Hessian's eigenvalues are kept positive);
4. extrapolation: the minimisers ``x(r)`` lie on a trajectory ``x* + a r + O(r^2)``, so two
   successive minimisers give the estimate ``x* ~ (c x(r_k+1) - x(r_k)) / (c - 1)`` with
   ``c = r_k / r_k+1``; it is used as the next stage's start when it is interior;
5. stop when the duality gap bound ``f(x(r)) - dual(r) = m r + 2 sum h_j^2 / r`` (Lagrange
   multipliers ``u_j = r / g_j`` and ``v_j = -2 h_j / r``) is below the tolerance;
6. ``r_k+1 = r_k / c``.

Problems are given as an :class:`NLP`: one ``evaluate(x, order)`` call returns the values and,
for ``order >= 1``, the derivatives, and for ``order == 2`` a function returning the Hessian of
the Lagrangian-like sum ``sigma * f + sum mu_g g + sum mu_h h``. :class:`FunctionNLP` builds one
from plain Python functions, with finite-difference derivatives where none are given.

An NLP may also solve step 3 itself: a method ``minimize_penalty(x, r, options, shift)`` returning
``(x, evaluation at x (order 0), Newton iterations, status)`` replaces the Newton loop here
(:func:`_minimise_penalty`, which is its specification), for example with compiled code that
keeps the problem's structure; the outer loop (r sequence, extrapolation, stopping rule, phase
1) stays this module's.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pipeline.status import SolveStatus

HessFn = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class Evaluation:
    """Values (and derivatives) of an NLP at one point."""

    f: float
    g: np.ndarray
    h: np.ndarray
    df: np.ndarray | None = None
    dg: np.ndarray | None = None  # (m, n)
    dh: np.ndarray | None = None  # (p, n)
    hess: HessFn | None = None  # (sigma, mu_g, mu_h) -> sigma H_f + sum mu_g H_g + sum mu_h H_h
    # a hybrid Newton matrix: (sigma, mu_g, mu_h) -> (hess's matrix, what the exact Hessian adds
    # to it, or None): the sum is taken where positive definite, hess's alone where not
    hess_split: Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray | None]] | None = None


class NLP(Protocol):
    n: int

    def evaluate(self, x: np.ndarray, order: int) -> Evaluation: ...


# SUMT's outcomes in the shared vocabulary: an exhausted r sequence or Newton loop is
# MAX_ITERATIONS, no descent step LINE_SEARCH_STALLED, no interior point found INFEASIBLE.
Status = SolveStatus


# a failed first stage is retried with this much larger r: its r is step 2's rule of thumb, and a
# larger one smooths the barrier and moves its minimiser towards the analytic centre, within
# Newton's reach (the 2R least time with 32 terms: 200 steps without converging, then 41)
FIRST_RETRY_R = 10.0
STAGE_RETRIES = 4  # a failed SUMT stage is retried (shifted Hessian, the square root of the last reduction)


@dataclass(frozen=True)
class Options:
    r0: float | None = None  # first penalty parameter; None: balancing rule (step 2)
    r_factor: float = 10.0  # c: r_k+1 = r_k / c
    tol: float = 1e-9  # relative tolerance of the stopping rule (duality gap and change of f)
    newton_tol: float = 1e-13  # relative Newton decrement that ends one minimisation
    max_outer: int = 40
    max_newton: int = 200
    # a re-solve from a nearly optimal start: where x0 is interior (no phase 1), r1 makes the gap
    # bound m r1 this share of 1 + |f(x0)| instead of step 2's 1 % (None: step 2; r0 wins)
    warm_gap: float | None = None
    extrapolate: bool = True


@dataclass
class Stage:
    r: float
    f: float
    P: float
    newton_iterations: int
    gap: float


@dataclass
class Result:
    x: np.ndarray
    f: float
    status: Status
    outer_iterations: int
    newton_iterations: int
    seconds: float
    r: float
    gap: float  # duality-gap bound at the last stage
    multipliers_g: np.ndarray
    multipliers_h: np.ndarray
    x_extrapolated: np.ndarray | None = None
    history: list[Stage] = field(default_factory=list)
    message: str = ""
    least_violation: float = math.nan  # INFEASIBLE: the least max_j -g_j phase 1 reached

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED


def _finite(*arrays: float | np.ndarray) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays)


def _derivatives_finite(ev: Evaluation) -> bool:
    """The first derivatives are finite and every inequality strictly positive (the barrier's
    derivatives divide by them)."""
    arrays = [a for a in (ev.df, ev.dg, ev.dh) if a is not None]
    return _finite(*arrays) and not (ev.g.size and np.any(ev.g <= 0))


def _penalty(ev: Evaluation, r: float) -> float:
    if ev.g.size and np.any(ev.g <= 0):
        return math.inf
    return ev.f - r * float(np.sum(np.log(ev.g))) + float(ev.h @ ev.h) / r


def _cholesky_solve(H: np.ndarray, grad: np.ndarray) -> np.ndarray | None:
    try:
        L = np.linalg.cholesky(0.5 * (H + H.T))
    except np.linalg.LinAlgError:
        return None
    return -np.linalg.solve(L.T, np.linalg.solve(L, grad))


def _newton_direction(H: np.ndarray, grad: np.ndarray, shift: bool = False) -> np.ndarray:
    """Newton step; where the Hessian is not positive definite, the Hessian with its
    eigenvalues replaced by their absolute values, floored at 1e-10 of the largest (the compiled
    stage does the same for small problems, pipeline/solvers/compiled); or, with ``shift``, the
    Hessian plus the smallest multiple of the identity in 1e-10 s, 1e-8 s, ... (s its largest
    diagonal element, at least 1) that makes it so, as IPOPT's inertia correction does. The
    floor keeps directions that no constraint bounds at tiny curvature: huge steps, cut back by
    the fraction to the boundary, and on problems whose f is linear (the least time) the
    iterates jam against the constraints; a stage that fails is retried with the shift
    (:func:`minimize`)."""
    d = _cholesky_solve(H, grad)
    if d is not None:
        return d
    if shift:
        scale = max(1.0, float(np.max(np.diag(H))))
        eye = np.eye(H.shape[0])
        delta = 1e-10 * scale
        for _ in range(13):
            d = _cholesky_solve(H + delta * eye, grad)
            if d is not None:
                return d
            delta *= 100.0
    lam, V = np.linalg.eigh(0.5 * (H + H.T))
    floor = 1e-10 * max(1.0, float(np.max(np.abs(lam))))
    lam = np.maximum(np.abs(lam), floor)
    return -(V @ ((V.T @ grad) / lam))


def _minimise_penalty(
    nlp: NLP,
    x: np.ndarray,
    r: float,
    opts: Options,
    stop: Callable[[np.ndarray], bool] | None = None,
    shift: bool = False,
) -> tuple[np.ndarray, Evaluation, int, Status]:
    """Step 3: minimise P(., r) from an interior x by damped, modified Newton iterations. A
    gradient, Hessian or direction that is not finite ends the stage as NOT_FINITE (a NaN
    direction would otherwise wander off)."""
    ev = nlp.evaluate(x, 2)
    P0 = _penalty(ev, r)
    if not math.isfinite(P0) or not _derivatives_finite(ev):
        return x, ev, 0, Status.NOT_FINITE
    for it in range(1, opts.max_newton + 1):
        g, h = ev.g, ev.h
        grad = ev.df.copy()
        m_g = np.zeros(0)
        if g.size:
            m_g = -r / g
            grad += ev.dg.T @ m_g
        if h.size:
            grad += (2.0 / r) * (ev.dh.T @ h)
        first = np.zeros((x.size, x.size))  # the constraints' first-derivative part
        if g.size:
            first += ev.dg.T @ ((r / g**2)[:, None] * ev.dg)
        if h.size:
            first += (2.0 / r) * (ev.dh.T @ ev.dh)
        exact = None
        if ev.hess_split is not None:  # the exact Hessian where positive definite (hybrid)
            H, extra = ev.hess_split(1.0, m_g, (2.0 / r) * h)
            H = H + first
            if extra is not None and _finite(extra):
                exact = _cholesky_solve(H + extra, grad)
        else:
            H = ev.hess(1.0, m_g, (2.0 / r) * h) + first
        if not _finite(H, grad):
            return x, ev, it - 1, Status.NOT_FINITE
        d = exact if exact is not None else _newton_direction(H, grad, shift)
        slope = float(grad @ d)
        if slope >= 0:  # numerical: the modified Hessian gave no descent; use steepest descent
            d = -grad
            slope = -float(grad @ grad)
        if -slope <= 2.0 * opts.newton_tol * (1.0 + abs(P0)):
            return x, ev, it - 1, Status.CONVERGED
        # fraction to the boundary of the linearised constraints, then backtracking (Armijo)
        alpha, alpha_max = 1.0, math.inf
        if g.size:
            rate = ev.dg @ d
            shrinking = rate < 0
            if np.any(shrinking):
                alpha_max = 0.995 * float(np.min(-g[shrinking] / rate[shrinking]))
                alpha = min(1.0, alpha_max)
        while True:
            x_new = x + alpha * d
            ev_new = nlp.evaluate(x_new, 0)
            P_new = _penalty(ev_new, r) if _finite(ev_new.f, ev_new.g, ev_new.h) else math.inf
            if P_new <= P0 + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
            if alpha < 1e-14:
                # no decrease: at a minimum to round-off, or a failure
                near = -slope <= 1e-8 * (1.0 + abs(P0))
                return x, ev, it, Status.ROUND_OFF if near else Status.LINE_SEARCH_STALLED
        if shift and alpha == 1.0:
            # along negative curvature the shifted step is a cautious one: longer steps while
            # they keep lowering P (up to the fraction to the boundary)
            x_new, P_new = _extend(nlp, r, x, d, x_new, P_new, alpha_max)
        x, P_prev, P0 = x_new, P0, P_new
        ev = nlp.evaluate(x, 2)
        if not _derivatives_finite(ev):
            return x, ev, it, Status.NOT_FINITE
        if stop is not None and stop(x):
            return x, ev, it, Status.CONVERGED
        if P_prev - P0 <= 1e-16 * (1.0 + abs(P0)) and alpha * np.max(np.abs(d)) <= 1e-15 * (1.0 + np.max(np.abs(x))):
            return x, ev, it, Status.CONVERGED
    return x, ev, opts.max_newton, Status.MAX_ITERATIONS


def _extend(
    nlp: NLP, r: float, x: np.ndarray, d: np.ndarray, x_new: np.ndarray, P_new: float, alpha_max: float
) -> tuple[np.ndarray, float]:
    """Double a full step while P keeps falling (at most 2^20 times, and below ``alpha_max``)."""
    alpha = 1.0
    for _ in range(20):
        alpha *= 2.0
        if alpha > alpha_max:
            break
        x_try = x + alpha * d
        ev_try = nlp.evaluate(x_try, 0)
        P_try = _penalty(ev_try, r) if _finite(ev_try.f, ev_try.g, ev_try.h) else math.inf
        if not P_try < P_new:
            break
        x_new, P_new = x_try, P_try
    return x_new, P_new


class _Phase1:
    """Step 1's auxiliary problem: minimise a subject to g_j(x) + a > 0 (equalities ignored),
    plus a proximal term ``rho/2 sum ((x_i - x0_i) / (1 + |x0_i|))^2`` with rho = the stage's r:
    without it a direction the constraints do not bound runs off to infinity (the barrier
    pushes along it for ever), and its positive Hessian steadies Newton where the constraints'
    Hessians are indefinite. It fades with r, so the limit is still min a."""

    def __init__(self, nlp: NLP, x0: np.ndarray):
        self.nlp = nlp
        self.n = nlp.n + 1
        self.x0 = np.array(x0, dtype=float)
        self.w = 1.0 / (1.0 + np.abs(self.x0)) ** 2
        self.rho = 1.0

    def evaluate(self, y: np.ndarray, order: int) -> Evaluation:
        x, a = y[:-1], y[-1]
        ev = self.nlp.evaluate(x, order)
        dx = x - self.x0
        prox = 0.5 * self.rho * float(np.sum(self.w * dx * dx))
        out = Evaluation(f=float(a) + prox, g=ev.g + a, h=np.zeros(0))
        if order >= 1:
            out.df = np.zeros(self.n)
            out.df[:-1] = self.rho * self.w * dx
            out.df[-1] = 1.0
            out.dg = np.hstack([ev.dg, np.ones((ev.g.size, 1))])
            out.dh = np.zeros((0, self.n))
        if order >= 2:

            def hess(sigma: float, mu_g: np.ndarray, mu_h: np.ndarray) -> np.ndarray:
                H = np.zeros((self.n, self.n))
                H[:-1, :-1] = ev.hess(0.0, mu_g, np.zeros(ev.h.size))
                H[np.arange(self.n - 1), np.arange(self.n - 1)] += sigma * self.rho * self.w
                return H

            out.hess = hess
        return out


def _initial_r(ev: Evaluation) -> float:
    """Step 2: the r whose duality-gap bound m r is 1 % of |f(x0)| (at least 1e-6).

    (Fiacco and McCormick also balance the gradients of f and of the barrier at x0; on these
    problems that rule gives r far too small when the gradients are nearly orthogonal, which
    sends the first minimisation hugging the constraints, or far too large when T is free.)
    """
    r = max(1e-6, 1e-2 * (1.0 + abs(ev.f)) / max(1, ev.g.size + ev.h.size))
    # equalities far from met: a penalty h.h / r much larger than f makes the first minimisation
    # a stiff, curved valley (HS71 from near its bounds: 200 Newton steps without converging)
    return max(r, float(ev.h @ ev.h) / (1.0 + abs(ev.f)))


def minimize(nlp: NLP, x0: Sequence[float] | np.ndarray, options: Options | None = None) -> Result:
    """Solve the NLP from ``x0`` by SUMT; see the module docstring for the steps."""
    opts = options or Options()
    t_start = time.perf_counter()
    x = np.array(x0, dtype=float)
    history: list[Stage] = []
    newton_total = 0

    compiled = getattr(nlp, "minimize_penalty", None)

    def inner(x: np.ndarray, r: float, o: Options, shift: bool) -> tuple[np.ndarray, Evaluation, int, Status]:
        if compiled is not None:  # the compiled stage, with the same two modifications
            return compiled(x, r, o, shift)
        return _minimise_penalty(nlp, x, r, o, shift=shift)

    ev = nlp.evaluate(x, 0)
    if not _finite(ev.f, ev.g, ev.h):
        return _result(x, ev, Status.NOT_FINITE, 0, 0, t_start, math.nan, history, "f, g or h not finite at x0")

    # Step 1: an interior point
    interior = not (ev.g.size and np.any(ev.g <= 0))
    if not interior:
        # values and derivatives from one path: an NLP whose values come from compiled code
        # offers its reference (values of the one and derivatives of the other differ at
        # round-off, and next to the boundary that gave NaN directions)
        aux = _Phase1(getattr(nlp, "reference", nlp), x)
        # a starts just above the worst violation, and the barrier's weight r1 m is a fraction of
        # it: with r1 = 1 and thousands of constraints (bounds at every node) the barrier's centre
        # dominates and the iterates leave the start's neighbourhood. Phase 1 ends at a margin
        # delta inside (a point on the boundary, g = 1e-12, would start the barrier where its
        # Newton steps are tiny).
        # ... and no deeper than the start's own violation: a start a hair outside (a warm start
        # at nodes it was not solved on) then ends a hair inside, at once (with the margin of
        # the largest |g| alone, phase 1 of such a start took hundreds of Newton steps)
        scale = 1e-12 + float(np.max(np.abs(ev.g)))
        delta = min(1e-3 * scale, max(float(-np.min(ev.g)), 1e-6 * scale))
        a0 = float(-np.min(ev.g)) + 2.0 * delta
        y = np.append(x, a0)
        r1 = 0.1 * a0 / ev.g.size
        a_prev, shift = math.inf, False
        for _ in range(opts.max_outer):
            aux.rho = r1
            y_new, _, its, status = _minimise_penalty(aux, y, r1, opts, stop=lambda yy: yy[-1] < -delta, shift=shift)
            newton_total += its
            if status is not Status.CONVERGED and not shift:
                shift = True  # once more with the shifted Hessian (see _newton_direction)
                continue
            y = y_new
            if y[-1] < -delta or status is not Status.CONVERGED:
                break
            # a no longer falls as r1 does: above 0, no interior point found (the duality bound
            # a - m r1 would prove it only for convex constraints, which these are not); below 0,
            # an interior point with the largest margin the constraints allow, which may be less
            # than delta (a bound met with little room beside others of large values: the margin
            # of 1e-3 of the largest |g| could not be reached, and phase 1 ran on for hundreds of
            # Newton steps at ever smaller r)
            if a_prev - y[-1] <= 1e-6 * (abs(y[-1]) + delta):
                break
            a_prev = y[-1]
            r1 /= opts.r_factor
        x = y[:-1]
        ev = nlp.evaluate(x, 0)
        if np.any(ev.g <= 0):
            worst = float(-np.min(ev.g))
            res = _result(
                x,
                ev,
                Status.INFEASIBLE,
                0,
                newton_total,
                t_start,
                math.nan,
                history,
                f"least violation found max_j -g_j = {worst:.3g} (phase 1)",
            )
            res.least_violation = worst
            return res

    m, p = ev.g.size, ev.h.size
    if opts.r0 is not None:
        r = opts.r0
    elif opts.warm_gap is not None and interior and m:
        r = opts.warm_gap * (1.0 + abs(float(ev.f))) / m
    else:
        r = _initial_r(ev)
    if m == 0 and p == 0:
        r = 1.0  # unconstrained: one Newton minimisation, r plays no part

    x_prev: np.ndarray | None = None
    f_prev = math.nan
    x_ext = None
    status = Status.MAX_ITERATIONS
    factor = opts.r_factor  # this stage's reduction of r (smaller after a stage fails)
    retries = 0
    shift = False  # the Hessian's modification (see _newton_direction): the shift after a failure
    for _ in range(opts.max_outer):
        start = x
        if opts.extrapolate and x_ext is not None:
            ev_ext = nlp.evaluate(x_ext, 0)
            if _finite(ev_ext.f, ev_ext.g, ev_ext.h) and _penalty(ev_ext, r) < _penalty(nlp.evaluate(x, 0), r):
                start = x_ext
        x_new, ev, its, st = inner(start, r, opts, shift)
        newton_total += its
        if st is Status.NOT_FINITE or (st is not Status.CONVERGED and its == 0):
            status = st
            break
        if st is not Status.CONVERGED and retries < STAGE_RETRIES:
            # the stage failed (Newton jammed against the constraints): again with the shifted
            # Hessian, from the last stage's minimiser with a smaller step along the barrier
            # trajectory (or from this stage's start, at the first)
            retries += 1
            shift = True
            x_ext = None
            if x_prev is not None:
                factor = math.sqrt(factor)
                r = history[-1].r / factor
                x = x_prev.copy()
            else:
                r *= FIRST_RETRY_R
            continue
        x = x_new
        gap = m * r + 2.0 * float(ev.h @ ev.h) / r
        history.append(Stage(r=r, f=ev.f, P=_penalty(ev, r), newton_iterations=its, gap=gap))
        if st is not Status.CONVERGED:
            status = st
            break
        if m == 0 and p == 0:
            status = Status.CONVERGED
            break
        scale = opts.tol * (1.0 + abs(ev.f))
        if x_prev is not None:
            c = factor
            x_ext = (c * x - x_prev) / (c - 1.0)
        if gap <= scale and (x_prev is not None and abs(ev.f - f_prev) <= scale):
            status = Status.CONVERGED
            break
        x_prev, f_prev = x.copy(), ev.f
        r /= factor
    return _result(x, nlp.evaluate(x, 0), status, len(history), newton_total, t_start, r, history, "", x_ext)


def _result(x, ev, status, outer, newton, t_start, r, history, message="", x_ext=None) -> Result:
    mu_g = r / ev.g if (ev.g.size and math.isfinite(r) and np.all(ev.g > 0)) else np.zeros(ev.g.size)
    mu_h = -2.0 * ev.h / r if (ev.h.size and math.isfinite(r)) else np.zeros(ev.h.size)
    gap = history[-1].gap if history else math.nan
    return Result(
        x=x,
        f=float(ev.f),
        status=status,
        outer_iterations=outer,
        newton_iterations=newton,
        seconds=time.perf_counter() - t_start,
        r=r,
        gap=gap,
        multipliers_g=mu_g,
        multipliers_h=mu_h,
        x_extrapolated=x_ext,
        history=history,
        message=message,
    )


# ---------------------------------------------------------------------------------------------
# Plain-function problems (textbook tests, small user problems)
# ---------------------------------------------------------------------------------------------


def _fd_gradient(fun: Callable[[np.ndarray], float], x: np.ndarray) -> np.ndarray:
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    out = np.empty_like(x)
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h[i]
        out[i] = (fun(x + e) - fun(x - e)) / (2 * h[i])
    return out


def _fd_hessian(grad: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    h = 1e-5 * np.maximum(1.0, np.abs(x))
    H = np.empty((len(x), len(x)))
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h[i]
        H[:, i] = (grad(x + e) - grad(x - e)) / (2 * h[i])
    return 0.5 * (H + H.T)


@dataclass
class FunctionNLP:
    """An NLP from plain functions; gradients and Hessians by central differences if not given."""

    n: int
    f: Callable[[np.ndarray], float]
    g: Sequence[Callable[[np.ndarray], float]] = ()
    h: Sequence[Callable[[np.ndarray], float]] = ()
    grad: Callable[[np.ndarray], np.ndarray] | None = None

    def _grad_of(self, fun: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], np.ndarray]:
        if fun is self.f and self.grad is not None:
            return self.grad
        return lambda x: _fd_gradient(fun, x)

    def evaluate(self, x: np.ndarray, order: int) -> Evaluation:
        ev = Evaluation(
            f=float(self.f(x)),
            g=np.array([gj(x) for gj in self.g], dtype=float),
            h=np.array([hj(x) for hj in self.h], dtype=float),
        )
        if order >= 1:
            ev.df = self._grad_of(self.f)(x)
            ev.dg = np.array([self._grad_of(gj)(x) for gj in self.g]).reshape(len(self.g), self.n)
            ev.dh = np.array([self._grad_of(hj)(x) for hj in self.h]).reshape(len(self.h), self.n)
        if order >= 2:
            Hf = _fd_hessian(self._grad_of(self.f), x)
            Hg = [_fd_hessian(self._grad_of(gj), x) for gj in self.g]
            Hh = [_fd_hessian(self._grad_of(hj), x) for hj in self.h]

            def hess(sigma: float, mu_g: np.ndarray, mu_h: np.ndarray) -> np.ndarray:
                H = sigma * Hf
                for mu, Hj in zip(mu_g, Hg, strict=True):
                    H = H + mu * Hj
                for mu, Hj in zip(mu_h, Hh, strict=True):
                    H = H + mu * Hj
                return H

            ev.hess = hess
        return ev
