"""Constraints on the motion and the time: bounds on a joint quantity at the constraint nodes
(:class:`JointBounds`), the range of a free traveling time (:class:`TimeRange`), and the least
traveling time as an objective (:class:`TravelTime`)."""

from __future__ import annotations

import math

import numpy as np

from pipeline.problem.terms import (
    CHANNELS,
    JERK,
    CollocationPart,
    CollocationValues,
    Curvature,
    Grid,
    NodeMotion,
    Part,
    Sample,
    StatesFn,
    Term,
)

# a bound counts as met between nodes to this fraction of |bound|: half the tolerance of the limits'
# own check (pipeline.problem.limits.WITHIN_RTOL), so a solve reported within limits also is by it
BOUND_EXCHANGE_RTOL = 0.5e-4
# the bounded quantities, in the order of ProgramSpec's Bounds rows, and their channel
BOUND_KINDS = ("q", "qd", "qdd", "tau", "qddd")
KIND_CHANNEL = {"q": 1, "qd": 2, "qdd": 3, "tau": 0, "qddd": JERK}


class JointBounds(Term):
    """``lower_i < y_i(t_k) < upper_i`` for one quantity ``y`` (``kind``: positions, velocities,
    accelerations, torques or jerks) at the constraint nodes, per joint ``upper - y > 0`` then
    ``y - lower > 0`` where finite; re-checked on the continuous motion (:meth:`excess`).

    Jerks have no C kernel (a program that bounds them runs on the NumPy reference engine); in
    collocation they are the derivative of the acceleration, quadratic on each interval of the
    Hermite-Simpson mesh, bounded at both ends of every interval, which bounds it everywhere."""

    constrained = True
    slowed = True
    kernel = "bounds"

    def __init__(self, kind: str, lower: np.ndarray, upper: np.ndarray):
        if kind not in KIND_CHANNEL:
            raise ValueError(f"unknown bound kind {kind!r}: expected one of {', '.join(KIND_CHANNEL)}")
        self.kind = kind
        self.name = f"bounds {kind}"
        self.channel = KIND_CHANNEL[kind]
        if self.channel == JERK:
            self.kernel = None
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        # (joint, side, value): side +1 an upper bound (value - y > 0), -1 a lower one
        self.sides = [
            (i, side, float(v))
            for i in range(len(self.lower))
            for side, v in ((1, self.upper[i]), (-1, self.lower[i]))
            if math.isfinite(v)
        ]

    def rows(self, grid: Grid) -> int:
        return len(self.sides) * grid.Nc

    def evaluate(self, motion: NodeMotion, e: np.ndarray, offset: int, order: int) -> Part:
        kc, y = motion.kc, motion.channel(self.channel)
        g = [side * (v - y[i, kc]) for i, side, v in self.sides]
        part = Part(g=np.concatenate(g) if g else np.zeros(0))
        if order < 1:
            return part
        X, Nc = motion.X(self.channel), len(kc)
        dg = np.zeros((len(self.sides) * Nc, motion.nx))
        for b, (i, side, _v) in enumerate(self.sides):
            dg[b * Nc : (b + 1) * Nc, : motion.nv] = -side * X[i, kc]
        part.dg = dg
        if order < 2:
            return part

        def curvature(sigma: float, mu: np.ndarray) -> Curvature:
            coef = np.zeros(motion.tau.shape)
            for b, (i, side, _v) in enumerate(self.sides):
                coef[i, kc] -= side * mu[b * Nc : (b + 1) * Nc]
            if self.channel == 0:
                return Curvature(lam=coef)
            if self.channel == JERK:
                return Curvature(mu_jerk=coef)
            mu_z = np.zeros((3, *coef.shape))
            mu_z[self.channel - 1] = coef
            return Curvature(mu_z=mu_z)

        part.curvature = curvature
        return part

    def excess(self, sample: Sample, T: float, e: np.ndarray) -> np.ndarray:
        y = sample.tau if self.channel == 0 else sample.jerk if self.channel == JERK else sample.z[self.channel - 1]
        rows = [side * (y[i] - v) / self._scale(i, v) for i, side, v in self.sides]
        return np.array(rows).reshape(len(rows), -1) / BOUND_EXCHANGE_RTOL

    def _scale(self, i: int, v: float) -> float:
        """What an excess over the bound ``v`` of joint ``i`` is relative to: as the limits' usage
        measures it (pipeline.problem.limits), so that a motion the exchange accepts is within
        them by that check too: a position range's half-span (one-sided: ``1 + |v|``), else ``|v|``."""
        if self.kind == "q":
            lo, hi = self.lower[i], self.upper[i]
            return 0.5 * (hi - lo) if math.isfinite(lo) and math.isfinite(hi) else 1.0 + abs(v)
        return abs(v) if v != 0 else 1.0

    def collocation_key(self) -> tuple:
        return (self.name,)

    def collocation(self, col) -> CollocationPart:
        import casadi as ca

        if self.kind == "q":  # positions are bounded as variables (collocation_values)
            return CollocationPart()
        if self.kind == "qddd":
            # A is quadratic on each interval (nodes 2k, 2k+2, midpoint 2k+1): its slope at both ends
            a0, am, a1, h = col.A[:, 0:-1:2], col.A[:, 1::2], col.A[:, 2::2], 1.0 / ((col.M - 1) // 2)
            left, right = (4 * am - 3 * a0 - a1) / h, (a0 - 4 * am + 3 * a1) / h
            return CollocationPart(constraints=(ca.vec(left / col.T**3), ca.vec(right / col.T**3)))
        y = {"qd": col.V / col.T, "qdd": col.A / col.T**2, "tau": col.tau}[self.kind]
        return CollocationPart(constraints=(ca.vec(y),))

    def collocation_values(self, n: int, M: int, tau0: np.ndarray) -> CollocationValues:
        if self.kind == "q":
            return CollocationValues(q=(self.lower, self.upper))
        rows = M - 1 if self.kind == "qddd" else M  # the jerk: both ends of each of (M - 1) / 2 intervals
        return CollocationValues(lbg=np.tile(self.lower, rows), ubg=np.tile(self.upper, rows))

    def kernel_data(self, n: int) -> np.ndarray:
        return np.concatenate([[BOUND_KINDS.index(self.kind)], self.lower, self.upper])


class TimeRange(Term):
    """A free traveling time's range: ``T - T_min > 0`` and, if given, ``T_max - T > 0``."""

    name = "time range"
    kernel = "time-range"

    def __init__(self, T_min: float, T_max: float | None):
        self.T_min = float(T_min)
        self.T_max = None if T_max is None else float(T_max)

    def rows(self, grid: Grid) -> int:
        return 1 if self.T_max is None else 2

    def evaluate(self, motion: NodeMotion, e: np.ndarray, offset: int, order: int) -> Part:
        T, iT = motion.T, motion.iT
        g = [T - self.T_min] + ([] if self.T_max is None else [self.T_max - T])
        part = Part(g=np.array(g))
        if order >= 1:
            part.dg = np.zeros((len(g), motion.nx))
            part.dg[0, iT] = 1.0
            if len(g) > 1:
                part.dg[1, iT] = -1.0
        if order >= 2:
            part.curvature = lambda sigma, mu: Curvature()
        return part

    def collocation(self, col) -> CollocationPart:
        return CollocationPart()

    def collocation_values(self, n: int, M: int, tau0: np.ndarray) -> CollocationValues:
        return CollocationValues(T=(self.T_min, math.inf if self.T_max is None else self.T_max))

    def kernel_data(self, n: int) -> np.ndarray:
        return np.array([self.T_min, math.inf if self.T_max is None else self.T_max])


class TravelTime(Term):
    """The least traveling time: ``f = T`` (free T; the limits are other terms)."""

    name = "time"
    objective = True
    kernel = "time"

    def evaluate(self, motion: NodeMotion, e: np.ndarray, offset: int, order: int) -> Part:
        part = Part(f=motion.T)
        if order >= 1:
            part.df = np.zeros(motion.nx)
            part.df[motion.iT] = 1.0
        if order >= 2:
            part.curvature = lambda sigma, mu: Curvature()
        return part

    def value(self, states: StatesFn, dyn, T: float, edges: np.ndarray, nodes: int) -> float:
        return float(T)

    def collocation(self, col) -> CollocationPart:
        return CollocationPart(objective=col.T)


__all__ = ["BOUND_EXCHANGE_RTOL", "BOUND_KINDS", "CHANNELS", "JointBounds", "TimeRange", "TravelTime"]
