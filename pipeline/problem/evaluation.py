"""Accurate evaluation of torque integrals and peaks along any motion.

The evaluators take a motion as a function ``states(t) -> (q, qd, qdd)`` (shape ``(3, n, N)``)
and the torques as a :class:`~pipeline.model.dynamics.Dynamics`. Integrals use Gauss-Legendre
panels that end where the motion is not analytic (``edges``) and, for ``|tau|``, where a torque
changes sign, so every panel's integrand is analytic and the rule converges spectrally; peaks
are local maxima on a grid refined by successive parabolic interpolation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.ritz.quadrature import legendre_gauss

StatesFn = Callable[[np.ndarray], np.ndarray]  # times (N,) -> (q, qd, qdd), shape (3, n, N)

NODES_PER_PANEL = 16  # Gauss-Legendre nodes per smooth panel (the tests show 1e-10 convergence)
SIGN_SAMPLES = 64  # per panel (on average): where to look for sign changes of a torque (kinks of |tau|)
PEAK_SAMPLES = 401  # grid for the peak torques before golden-section refinement
PARABOLA_STEPS = 6  # successive parabolic interpolation rounds per peak (superlinear)
PEAK_CANDIDATE_RTOL = 0.02  # local maxima on the grid within this of a joint's largest are refined


def panel_rule(edges: np.ndarray, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre on panels ``edges`` (absolute times): nodes and weights."""
    x, w = legendre_gauss(nodes)
    edges = np.asarray(edges, dtype=float)
    lo, hi = edges[:-1, None], edges[1:, None]
    return (lo + 0.5 * (hi - lo) * (x + 1.0)).ravel(), (0.5 * (hi - lo) * w).ravel()


def _torque(states: StatesFn, dyn, t: np.ndarray) -> np.ndarray:
    z = states(np.asarray(t, dtype=float))
    return dyn.torque(z[0], z[1], z[2])


NOISE_RTOL = 1e-9  # a torque below this fraction of the largest one is round-off: its sign changes do not count
ROOT_STEPS = 40  # Illinois iterations locating a sign change (it converges in about 8)


def abs_integral(states: StatesFn, dyn, edges: Sequence[float], nodes: int = NODES_PER_PANEL) -> float:
    """``int sum_i |tau_i| dt``: panels also end at every sign change of each torque (found on a
    grid, then by regula falsi, all at once), so ``|tau_i|`` is smooth on each panel. A joint whose
    torque is round-off next to the others' (a wrist that carries nothing) has its sign changes
    ignored: they are noise, and its contribution is negligible either way."""
    edges = np.asarray(edges, dtype=float)
    grid = np.unique(np.concatenate([edges, np.linspace(edges[0], edges[-1], SIGN_SAMPLES * (len(edges) - 1) + 1)]))
    tau = _torque(states, dyn, grid)
    noise = NOISE_RTOL * float(np.max(np.abs(tau), initial=0.0))
    a, b = tau[:, :-1], tau[:, 1:]
    flip = (np.sign(a) * np.sign(b) < 0) & (np.maximum(np.abs(a), np.abs(b)) > noise)
    joint, k = np.nonzero(flip)
    # regula falsi with the Illinois modification, all sign changes at once: superlinear, and
    # the root stays bracketed
    lo, hi = grid[k], grid[k + 1]
    f_lo, f_hi = tau[joint, k], tau[joint, k + 1]
    rows = np.arange(len(k))
    side = np.zeros(len(k), dtype=int)
    for _ in range(ROOT_STEPS if len(k) else 0):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        f = _torque(states, dyn, x)[joint, rows]
        left = np.sign(f) == np.sign(f_lo)  # the root is between x and hi
        f_hi = np.where(left & (side == 1), 0.5 * f_hi, f_hi)
        f_lo = np.where(~left & (side == -1), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(left, x, lo), np.where(left, f, f_lo)
        hi, f_hi = np.where(left, hi, x), np.where(left, f_hi, f)
        side = np.where(left, 1, -1)
        if np.all(hi - lo <= 1e-15 * (1.0 + np.abs(hi))) or np.all(f == 0):
            break
    roots = np.where(np.abs(f_lo) < np.abs(f_hi), lo, hi) if len(k) else lo
    total = 0.0
    for i in range(tau.shape[0]):
        t, w = panel_rule(np.unique(np.concatenate([edges, roots[joint == i]])), nodes)
        total += float(np.abs(_torque(states, dyn, t)[i]) @ w)
    return total


@dataclass(frozen=True)
class Peaks:
    """Local maxima of ``|tau_i(t)|``: per joint the largest (``value``, at ``time``), and every
    one within :data:`PEAK_CANDIDATE_RTOL` of its joint's largest (``joints``, ``times``,
    ``values``), for exchange steps."""

    value: np.ndarray
    time: np.ndarray
    joints: np.ndarray
    times: np.ndarray
    values: np.ndarray

    @property
    def peak(self) -> float:
        return float(np.max(self.value))


def peaks(states: StatesFn, dyn, T: float, samples: int = PEAK_SAMPLES) -> Peaks:
    """Every local maximum of each ``|tau_i|`` near its joint's largest (see :func:`maxima`)."""
    return maxima(lambda t: np.abs(_torque(states, dyn, t)), T, samples)


def maxima(signal: Callable[[np.ndarray], np.ndarray], T: float, samples: int = PEAK_SAMPLES) -> Peaks:
    """The local maxima of each row of ``signal(t)`` (shape ``(n, N)`` for N times) over
    ``[0, T]``: found on a uniform grid, those near each row's largest refined by successive
    parabolic interpolation (one vectorised search for all)."""
    t = np.linspace(0.0, T, samples)
    a = np.asarray(signal(t), dtype=float)
    n, N = a.shape
    pad = np.full((n, 1), -np.inf)
    local = (a >= np.hstack([pad, a[:, :-1]])) & (a >= np.hstack([a[:, 1:], pad]))
    # refinement moves a grid maximum by a tiny fraction of it: only the maxima near each joint's
    # largest can become it (this keeps the refinement cheap on a joint that carries round-off)
    top = np.max(a, axis=1, keepdims=True)
    joint, k = np.nonzero(local & (a >= (1.0 - PEAK_CANDIDATE_RTOL) * top))
    # successive parabolic interpolation from the grid maximum and its neighbours: each round puts
    # a parabola through the three best points, evaluates its vertex and drops the worst point,
    # converging superlinearly on a smooth peak (kept inside the grid cell pair around it)
    rows = np.arange(len(k))
    x = np.stack([t[np.maximum(k - 1, 0)], t[k], t[np.minimum(k + 1, N - 1)]])  # (3, M)
    y = np.stack([a[joint, np.maximum(k - 1, 0)], a[joint, k], a[joint, np.minimum(k + 1, N - 1)]])
    lo, hi = x[0].copy(), x[2].copy()
    for _ in range(PARABOLA_STEPS if len(k) else 0):
        (x0, x1, x2), (y0, y1, y2) = x, y
        num = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
        den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
        ok = np.abs(den) > 0
        vertex = np.where(ok, x1 - 0.5 * num / np.where(ok, den, 1.0), x1)
        vertex = np.clip(vertex, lo, hi)
        v = np.asarray(signal(vertex), dtype=float)[joint, rows]
        # replace the lowest of the three by the vertex
        worst = np.argmin(y, axis=0)
        x[worst, rows], y[worst, rows] = vertex, v
        order = np.argsort(x, axis=0)
        x, y = np.take_along_axis(x, order, 0), np.take_along_axis(y, order, 0)
    pick = np.argmax(y, axis=0)
    value, at = y[pick, rows], x[pick, rows]
    best, when = np.full(n, np.nan), np.zeros(n)
    for i in range(n):
        mine = np.nonzero(joint == i)[0]
        if mine.size:
            b = mine[np.argmax(value[mine])]
            best[i], when[i] = value[b], at[b]
    # a signal that is not a number somewhere (or nowhere a maximum: all NaN) has no maximum
    bad = np.isnan(a).any(axis=1) | np.isnan(best)
    best[bad] = np.nan
    when[bad] = t[np.argmax(np.isnan(a[bad]), axis=1)] if np.any(bad) else when[bad]
    return Peaks(best, when, joint, at, value)
