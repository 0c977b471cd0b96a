"""When the rule of a Ritz solve has settled: the program's integral objective on rules of
growing size, on the starting motion (before a solve) and at its optimum (after it)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem.spec import ProgramSpec, states
from pipeline.problem.terms import Term
from pipeline.ritz import quadrature
from pipeline.ritz.rules import AUTO_NODES_RTOL, ELEMENT_NODES_MAX, Windows, integral_rule, settled

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics

ABS_VALUE_RTOL = 1e-3  # abs: the solver's node value and the accurate integral may differ this much
# The electrical energy of a non-recovering drive integrates the smooth max(P, 0), whose kink
# has the width of its eps; the optimum rides P = 0 (braking costs energy it cannot recover), so
# settling the rule to AUTO_NODES_RTOL resolves the kink itself: 2304-4608 nodes per element,
# 25 s on the 2R task and 260 s on the PUMA (measured). The rule need not be much finer than the
# smoothing's own error: it settles within this share of the bound on it (Drives.smoothing_bound).
SMOOTHING_RULE_SHARE = 1e-2


WINDOW_WIDTHS = 6.0  # a window reaches this many smoothing widths of speed either side of rest (tanh(6) = 1 - 1e-5)
WINDOW_SAMPLES = 4001  # grid on which the reversals are sought
WINDOW_MAX = 0.05  # a window's half-width at most, in normalised time (a slow, tangential reversal)


def friction_windows(spec: ProgramSpec, dyn: Dynamics, c: np.ndarray, T: float) -> tuple[Windows, float]:
    """Where the motion ``(c, T)`` of a joint with dry friction passes through rest (a reversal,
    or a start or end at rest): there its smooth Coulomb torque ``f_c tanh(qd / W)`` turns over
    within ``|qd| < W``, in a time ``W / |qdd|``, and the quadrature needs a window of its own
    (:func:`pipeline.ritz.rules.integral_rule`). Returns the windows (normalised time, merged)
    and a bound on what the smoothing changes in the effort along this motion,
    ``sum f_c (2 |tau| + f_c) W / |qdd| SMOOTHING_WORK`` over the reversals (a rule need not be
    much finer than that)."""
    from pipeline.model import friction

    f_c = np.asarray(getattr(dyn, "coulomb", np.zeros(spec.boundary.n)), dtype=float)
    if not np.any(f_c > 0):
        return (), 0.0
    W = friction.FRICTION_SMOOTHING
    t = np.linspace(0.0, T, WINDOW_SAMPLES)
    z = states(spec, np.asarray(c, dtype=float).reshape(spec.boundary.n, -1), T, t)
    qd, qdd = z[1], z[2]
    spans, at, joint = [], [], []
    for i in np.nonzero(f_c > 0)[0]:
        v = qd[i]
        k = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
        times = list(t[k] - v[k] * (t[k + 1] - t[k]) / (v[k + 1] - v[k]))  # linear roots
        idx = list(k)
        if abs(v[0]) < W:  # starts at rest: the torque turns over as it sets off
            times.insert(0, 0.0), idx.insert(0, 0)
        if abs(v[-1]) < W:
            times.append(T), idx.append(len(t) - 1)
        for tc, kk in zip(times, idx, strict=True):
            half = min(WINDOW_WIDTHS * W / max(abs(float(qdd[i, kk])), 1e-300), WINDOW_MAX * T)
            spans.append((max(0.0, (tc - half) / T), min(1.0, (tc + half) / T)))
            at.append(tc)
            joint.append(int(i))
    if not spans:
        return (), 0.0
    tau = dyn.torque(*states(spec, np.asarray(c, dtype=float).reshape(spec.boundary.n, -1), T, np.array(at)))
    a = np.abs(states(spec, np.asarray(c, dtype=float).reshape(spec.boundary.n, -1), T, np.array(at))[2])
    bound = 0.0
    for col, i in enumerate(joint):
        band = min(W / max(float(a[i, col]), 1e-300), WINDOW_MAX * T)
        bound += f_c[i] * (2.0 * abs(float(tau[i, col])) + f_c[i]) * band * friction.SMOOTHING_WORK
    merged: list[list[float]] = []
    for lo, hi in sorted(spans):
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return tuple((lo, hi) for lo, hi in merged), bound


def doubled_terms(terms: list[Term]) -> list[Term]:
    """The integral objectives whose rule is checked by doubling it."""
    return [t for t in terms if t.objective and t.rule_check == "double"]


def rule_value(
    spec: ProgramSpec,
    dyn: Dynamics,
    terms: list[Term],
    c: np.ndarray,
    T: float,
    size: int,
    compiled: bool = False,
    windows: Windows = (),
) -> float:
    """The integral objectives ``terms`` of the program (c, T) on the rule of the given size and
    windows (in compiled code where the solve is: the same sum, without NumPy's overhead)."""
    from pipeline.solvers.engine import CompiledNLP, compiled_terms
    from pipeline.solvers.nlp import MotionNLP

    rule = integral_rule(spec, size, windows=windows)
    NLP = CompiledNLP if compiled and compiled_terms(terms) else MotionNLP
    nlp = NLP(spec, dyn, rule.s, rule.w, np.zeros(len(rule.s), dtype=bool), terms=terms)
    f = nlp.evaluate(nlp.pack(np.asarray(c, dtype=float), T), 0).f
    return f if math.isfinite(f) else math.nan


def presettled_size(
    spec: ProgramSpec, dyn: Dynamics, terms: list[Term], c: np.ndarray, T: float, size: int, compiled: bool = False
) -> int:
    """Nodes per element doubled until the rule settles on the starting motion: the check after
    the solve then rarely asks for a second solve (how many nodes an element needs depends on
    how much the motion bends across it, so on the terms, the arm and the motion)."""
    doubled = doubled_terms(terms)
    if not doubled:  # no integral to settle (the least time: the nodes carry the bounds only)
        return size
    windows, smoothing = friction_windows(spec, dyn, c, T)
    while size < ELEMENT_NODES_MAX:
        fine = rule_value(spec, dyn, doubled, c, T, 2 * size, compiled, windows)
        coarse = rule_value(spec, dyn, doubled, c, T, size, compiled, windows)
        if settled(coarse, fine, rule_rtol(doubled, T, fine, smoothing)):
            break
        size = math.ceil(1.5 * size)  # finer steps than doubling: nodes are the solve's cost
    return size


def rule_rtol(terms: list[Term], T: float, value: float, dynamics_smoothing: float = 0.0) -> float:
    """The relative change between a rule and its doubling that counts as settled: round-off, or
    a share of the smoothing error where the integrands or the dynamics (dry friction,
    :func:`friction_windows`) smooth a kink."""
    bound = sum(t.smoothing_bound(T) for t in terms) + dynamics_smoothing
    if bound > 0:
        return max(AUTO_NODES_RTOL, SMOOTHING_RULE_SHARE * bound / (1.0 + abs(value)))
    return AUTO_NODES_RTOL


def romberg_level(spec: ProgramSpec, dyn: Dynamics, terms: list[Term], c: np.ndarray, T: float) -> int:
    """The appendix's Romberg level at which the integrals ``terms`` of (c, T) settle."""
    exp = spec.expansion()
    doubled = doubled_terms(terms)

    def integrand(s: np.ndarray) -> np.ndarray:
        z = exp.evaluate(c, T, s * T)
        tau = dyn.torque(z[0], z[1], z[2])
        return sum(t.pointwise(z, tau) for t in doubled)

    level, _ = quadrature.romberg_level(integrand, spec.romberg_rtol)
    return level
