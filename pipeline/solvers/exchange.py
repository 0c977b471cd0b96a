"""The exchange step: where the continuous motion exceeds a constraint between the nodes it was
imposed at (a peak above the epigraph bound, a limit exceeded), found as local maxima of every
constraint's excess, refined between grid points; those times join the nodes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.problem.spec import ProgramSpec, jerks, states
from pipeline.problem.terms import Sample, Term

EXCHANGE_ROUNDS = 8  # rounds of new nodes before a constraint counts as not settled between nodes
PARABOLA_STEPS = 8  # refinements of each grid maximum (the step shrinks fourfold each time)


def local_maxima(values: Callable[[np.ndarray], np.ndarray], T: float, samples: int):
    """Every local maximum of each row of ``values(t)`` (rows, N) over [0, T]: grid search, then
    each maximum refined by successive parabolic interpolation through it and its neighbours
    (the best of the tried points kept, so a step never loses height): (rows, times, values).

    The exchange steps' search; :func:`pipeline.problem.objectives.peaks` (grid and golden
    section, 40 steps) stays the accurate evaluation of a result's peaks. Twelve times fewer
    evaluations of the motion for the same precision on smooth maxima."""
    t = np.linspace(0.0, T, samples)
    a = values(t)
    K, N = a.shape
    pad = np.full((K, 1), -np.inf)
    row, k = np.nonzero((a >= np.hstack([pad, a[:, :-1]])) & (a >= np.hstack([a[:, 1:], pad])))
    x, f = t[k], a[row, k]
    lo, hi = t[np.maximum(k - 1, 0)], t[np.minimum(k + 1, N - 1)]
    h = np.full(len(k), T / (samples - 1))
    idx = np.arange(len(k))
    for _ in range(PARABOLA_STEPS):
        if not len(k):
            break
        xm, xp = np.maximum(x - h, lo), np.minimum(x + h, hi)
        both = values(np.concatenate([xm, xp]))
        fm, fp = both[row, idx], both[row, len(k) + idx]
        denom = fm - 2.0 * f + fp
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(denom < 0, 0.5 * h * (fm - fp) / denom, 0.0)
        xv = np.clip(x + np.clip(step, -h, h), lo, hi)
        fv = values(xv)[row, idx]
        cand_x = np.stack([x, xm, xp, xv])
        cand_f = np.stack([f, fm, fp, fv])
        b = np.argmax(cand_f, axis=0)
        x, f = cand_x[b, idx], cand_f[b, idx]
        h = h / 4.0
    return row, x, f


def exchange(
    spec: ProgramSpec,
    dyn,
    terms: list[Term],
    variables: list[np.ndarray],
    c: np.ndarray,
    T: float,
    samples: int,
) -> tuple[np.ndarray, list[float]]:
    """Times (s) where the motion ``(c, T)`` exceeds a constraint of ``terms`` (their own variables
    ``variables``) beyond its tolerance (:meth:`~pipeline.problem.terms.Term.excess` above 1),
    found among the local maxima of every constraint's excess over a grid of ``samples`` times
    (all terms at once: one evaluation of the motion per refinement); and per term the largest
    excess (-inf for a term without constraints)."""
    parts = [(k, t) for k, t in enumerate(terms) if t.constrained]
    worst = [-np.inf] * len(terms)
    if not parts:
        return np.zeros(0), worst
    sizes: list[int] = []

    def excess(t: np.ndarray) -> np.ndarray:
        sample = Sample(states(spec, c, T, t), lambda z: dyn.torque(z[0], z[1], z[2]), lambda: jerks(spec, c, T, t))
        rows = [term.excess(sample, T, variables[k]) for k, term in parts]
        sizes[:] = [len(r) for r in rows]
        return np.concatenate(rows)

    row, at, value = local_maxima(excess, T, samples)
    owner = np.repeat(np.arange(len(parts)), sizes)
    for j, (k, _term) in enumerate(parts):
        mine = value[owner[row] == j]
        worst[k] = float(np.max(mine)) if mine.size else -np.inf
    return np.unique(at[value > 1.0]), worst
