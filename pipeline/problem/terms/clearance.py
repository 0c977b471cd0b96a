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
# a Cartesian bound counts as kept between nodes to this (metres from a plane or a box's face; the
# cosine of a cone's angle)
CARTESIAN_EXCHANGE_ATOL = 1e-5


class PositionRows(Term):
    """Rows ``f(q) - lower > 0`` of a CasADi function ``f`` of the joint positions, at the
    constraint nodes and re-checked on the continuous motion (an excess in units of ``atol``);
    ``labels`` name the rows, ``key`` what identifies ``f`` (a cache key). The clearance and the
    end effector's Cartesian bounds are such rows."""

    name = "position rows"
    constrained = True
    free_start = True  # the base motion may violate them far: start from the optimum without
    kernel = None

    def __init__(self, function: ca.Function, lower: np.ndarray, labels: list[str], key: str, atol: float):
        self.symbolic = function  # for collocation (the compiled ones have no derivatives)
        self.lower = np.asarray(lower, dtype=float).reshape(-1)
        self.labels = labels
        self.key = key
        self.atol = atol
        q = ca.SX.sym("q", function.size1_in(0))
        m = ca.SX.sym("m", function.size1_out(0))
        d = function(q)
        stem = self.name.replace(" ", "_")
        jacobian = ca.Function(f"{stem}_jacobian", [q], [ca.densify(ca.jacobian(d, q))])
        hessian = ca.Function(f"{stem}_hessian", [q, m], [ca.densify(ca.hessian(ca.dot(m, d), q)[0])])
        self.distance, self._jacobian, self._hessian = compiled_functions(
            [function, jacobian, hessian], f"{stem}_{key[:16]}", f"the compiled {self.name}"
        )

    @property
    def P(self) -> int:
        return len(self.labels)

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
        part = Part(g=(D - self.lower[:, None]).ravel())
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
        return (self.lower[:, None] - self.distances(sample.z[0])) / self.atol

    def report(self, excess_max: float) -> dict:
        return {f"{self.name.replace(' ', '_')}_excess": excess_max * self.atol}

    def collocation_key(self) -> tuple:
        return (self.name, self.key)

    def collocation(self, col) -> CollocationPart:
        return CollocationPart(constraints=(ca.vec(self.symbolic.map(col.M)(col.Q)),))

    def collocation_values(self, n: int, M: int, tau0: np.ndarray) -> CollocationValues:
        # CasADi's map stacks each point's rows: point-major, as vec of (P, M)
        return CollocationValues(lbg=np.tile(self.lower, M), ubg=np.full(self.P * M, np.inf))


class Clearance(PositionRows):
    """Every obstacle's ``distance(q) - clearance`` kept positive (see the module docstring)."""

    name = "clearance"

    def __init__(self, distance: ca.Function, clearance: float, obstacles: list[str], key: str):
        super().__init__(distance, np.full(len(obstacles), float(clearance)), obstacles, key, CLEARANCE_EXCHANGE_ATOL)

    @property
    def clearance(self) -> float:
        return float(self.lower[0])

    @property
    def obstacles(self) -> list[str]:
        """The rows' obstacles, in order."""
        return self.labels


class CartesianBounds(PositionRows):
    """The end effector's Cartesian bounds (:mod:`pipeline.model.cartesian`): each row ``>= 0``."""

    name = "cartesian"

    def __init__(self, function: ca.Function, labels: list[str], key: str):
        super().__init__(function, np.zeros(len(labels)), labels, key, CARTESIAN_EXCHANGE_ATOL)


__all__ = ["CARTESIAN_EXCHANGE_ATOL", "CLEARANCE_EXCHANGE_ATOL", "CartesianBounds", "Clearance", "PositionRows"]
