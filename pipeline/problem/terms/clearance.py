"""The arm kept clear of the cell's obstacles: ``d_p(q(t_k)) - c > 0`` at the constraint nodes for
every obstacle ``p`` (the soft minimum over the spheres covering the arm: :mod:`pipeline.model.obstacles`),
re-checked on the continuous motion like the joint bounds. Its derivatives are CasADi's
(the positions enter linearly, so its Hessian is ``G_q^T (sum_p mu_p d2 d_p / dq2) G_q``). It has
no C kernel: a program with obstacles runs on the NumPy reference engine."""

from __future__ import annotations

import casadi as ca
import numpy as np

from pipeline.model.kernels import compiled_functions
from pipeline.problem.terms import (
    CollocationPart,
    CollocationValues,
    Curvature,
    Grid,
    NodeMotion,
    Part,
    Sample,
    Term,
)

# m: a clearance counts as kept between nodes to this distance (the exchange adds a node where
# the continuous motion comes closer than c minus this)
CLEARANCE_EXCHANGE_ATOL = 1e-5


class Clearance(Term):
    """Every row of ``distance(q) - clearance`` kept positive (see the module docstring)."""

    name = "clearance"
    constrained = True
    free_start = True
    kernel = None

    def __init__(self, distance: ca.Function, clearance: float, obstacles: list[str], key: str):
        self.symbolic = distance  # for collocation (the compiled ones have no derivatives)
        self.clearance = float(clearance)
        self.obstacles = obstacles  # the rows' obstacles, in order
        self.key = key  # what identifies the geometry (for collocation's cache)
        q = ca.SX.sym("q", distance.size1_in(0))
        m = ca.SX.sym("m", distance.size1_out(0))
        d = distance(q)
        jacobian = ca.Function("clearance_jacobian", [q], [ca.densify(ca.jacobian(d, q))])
        hessian = ca.Function("clearance_hessian", [q, m], [ca.densify(ca.hessian(ca.dot(m, d), q)[0])])
        self.distance, self._jacobian, self._hessian = compiled_functions(
            [distance, jacobian, hessian], f"clearance_{key[:16]}", "the compiled clearance"
        )

    @property
    def P(self) -> int:
        return len(self.obstacles)

    def rows(self, grid: Grid) -> int:
        return self.P * grid.Nc

    def distances(self, q: np.ndarray) -> np.ndarray:
        """``(P, N)`` distances at the positions ``q`` ``(n, N)``."""
        return np.array(self.distance.map(q.shape[1])(q)).reshape(self.P, q.shape[1])

    def evaluate(self, motion: NodeMotion, e: np.ndarray, offset: int, order: int) -> Part:
        kc = motion.kc
        q = motion.z[0][:, kc]
        Nc = len(kc)
        D = self.distances(q)  # (P, Nc), rows p * Nc + k
        part = Part(g=(D - self.clearance).ravel())
        if order < 1:
            return part
        n = q.shape[0]
        Jd = np.array(self._jacobian.map(Nc)(q)).reshape(self.P, Nc, n)  # (P, Nc, n)
        Gk = np.ascontiguousarray(motion.G[0][:, kc].transpose(1, 0, 2))  # (Nc, n, nv)
        dg = np.zeros((self.P * Nc, motion.nx))
        # per node k: d d_p / dx = (d d_p / dq) (d q / dx), one batched product over the nodes
        dg[:, : motion.nv] = np.matmul(Jd.transpose(1, 0, 2), Gk).transpose(1, 0, 2).reshape(self.P * Nc, -1)
        part.dg = dg
        if order < 2:
            return part

        def curvature(sigma: float, mu: np.ndarray) -> Curvature:
            M = mu.reshape(self.P, Nc)
            Hq = np.array(self._hessian.map(Nc)(q, M)).reshape(n, Nc, n).transpose(1, 0, 2)  # (Nc, n, n)
            H = np.zeros((motion.nx, motion.nx))
            HG = np.matmul(Hq, Gk)  # (Nc, n, nv)
            H[: motion.nv, : motion.nv] = Gk.reshape(-1, Gk.shape[2]).T @ HG.reshape(-1, Gk.shape[2])
            mu_z = np.zeros((3, *motion.tau.shape))
            mu_z[0][:, kc] = np.einsum("pk,pki->ik", M, Jd)
            return Curvature(H=H, mu_z=mu_z)

        part.curvature = curvature
        return part

    def excess(self, sample: Sample, T: float, e: np.ndarray) -> np.ndarray:
        return (self.clearance - self.distances(sample.z[0])) / CLEARANCE_EXCHANGE_ATOL

    def report(self, excess_max: float) -> dict:
        return {"clearance_excess_m": excess_max * CLEARANCE_EXCHANGE_ATOL}

    def collocation_key(self) -> tuple:
        return (self.name, self.key)

    def collocation(self, col) -> CollocationPart:
        return CollocationPart(constraints=(ca.vec(self.symbolic.map(col.M)(col.Q)),))

    def collocation_values(self, n: int, M: int, tau0: np.ndarray) -> CollocationValues:
        return CollocationValues(lbg=np.full(self.P * M, self.clearance), ubg=np.full(self.P * M, np.inf))


__all__ = ["CLEARANCE_EXCHANGE_ATOL", "Clearance"]
