"""The Ritz problem as an NLP for SUMT (:func:`pipeline.solvers.sumt.minimize`), built from the
program's terms (:mod:`pipeline.problem.terms`).

Variables ``x = (c, [T], e_1, e_2, ...)``: the Ritz weights ``c`` (joint-major, ``n * m``), the
traveling time when it is free, then each term's own variables (the peak's epigraph bound, the
absolute torques' slacks) in the order of the terms. At a point the NLP evaluates the motion at
its nodes (the expansion's states, by formula, and the torques with their derivatives from the
dynamics back end), hands it to every term as a :class:`~pipeline.problem.terms.NodeMotion` and
sums what they return: objective values, constraint rows (in term order), gradients, and
Hessian pieces, whose curvature of the torques is applied once for all terms (one call of the
dynamics' contracted second derivatives). Derivatives are exact, combined by the chain rule.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem.program import program_terms
from pipeline.problem.spec import ProgramSpec
from pipeline.problem.terms import Grid, NodeMotion, Term
from pipeline.solvers import sumt

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics


def sandwich(G: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``sum_k G_k^T S_k G_k``: ``einsum("dlka,dlemk,emkb->ab", G, S, G)`` for G (3, n, N, nv) and
    S (3, n, 3, n, N), as one batched product and one matrix product (the einsum, which plans
    its path on every call, took 2/5 of the least time's solve on the 7R arm)."""
    d, n, N, nv = G.shape
    Gk = np.ascontiguousarray(G.transpose(2, 0, 1, 3)).reshape(N, d * n, nv)
    Sk = np.ascontiguousarray(S.transpose(4, 0, 1, 2, 3)).reshape(N, d * n, d * n)
    return Gk.reshape(N * d * n, nv).T @ np.matmul(Sk, Gk).reshape(N * d * n, nv)


class MotionNLP:
    """The Ritz problem of a spec as an NLP: ``terms`` (default the spec's,
    :func:`~pipeline.problem.program.program_terms`) at the normalised times ``nodes`` with
    quadrature ``weights`` (None: no integral; zeros at nodes that carry constraints only) and
    constraints at the nodes ``constrained`` (a mask; default all)."""

    def __init__(
        self,
        spec: ProgramSpec,
        dyn: Dynamics,
        nodes: np.ndarray,
        weights: np.ndarray | None,
        constrained: np.ndarray | None = None,
        terms: list[Term] | None = None,
    ):
        self.spec = spec
        self.dyn = dyn
        self.terms = program_terms(spec) if terms is None else list(terms)
        self.exp = spec.expansion()
        self.s = np.asarray(nodes, dtype=float)
        N = len(self.s)
        self.w = np.zeros(N) if weights is None else np.asarray(weights, dtype=float)
        self.n_joints = self.exp.n
        self.m = spec.n_terms
        self.nc = self.n_joints * self.m
        self.iT = self.nc if spec.free_T else None
        self.nv = self.nc + (1 if spec.free_T else 0)  # core variables: weights and T
        self.cmask = np.ones(N, dtype=bool) if constrained is None else np.asarray(constrained, dtype=bool)
        self.kc = np.nonzero(self.cmask)[0]
        grid = Grid(self.n_joints, N, len(self.kc))
        # each term's variables (after the core ones) and rows, in term order
        self.var_slices, self.row_slices = [], []
        offset, row = self.nv, 0
        for term in self.terms:
            k, r = term.variables(grid), term.rows(grid)
            self.var_slices.append(slice(offset, offset + k))
            self.row_slices.append(slice(row, row + r))
            offset, row = offset + k, row + r
        self.n = offset
        self.n_extra = self.n - self.nv
        self.ng = row

    @property
    def constrained_terms(self) -> bool:
        """Whether any term reads the constraint nodes (the peak's epigraph, a bound)."""
        return any(t.constrained for t in self.terms)

    @property
    def slowable(self) -> bool:
        """Whether a slower replay of the same path eases some constraint (a bound on speeds,
        accelerations or torques): then a free-T start outside the limits may be slowed down."""
        return any(t.slowed for t in self.terms)

    @cached_property
    def _fixed_basis(self):
        """The basis at the nodes for a fixed T (computed on first use: the compiled path
        evaluates the derivatives in C and needs it only for a phase-1 search)."""
        return None if self.spec.free_T else self._basis(self.spec.T)

    # -- layout ------------------------------------------------------------------------------
    def split(self, x: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        c = x[: self.nc].reshape(self.n_joints, self.m)
        T = float(x[self.iT]) if self.iT is not None else self.spec.T
        return c, T, x[self.nv :]

    def pack(self, c: np.ndarray, T: float, extra: np.ndarray | None = None) -> np.ndarray:
        parts = [np.asarray(c, dtype=float).ravel()]
        if self.iT is not None:
            parts.append([T])
        if self.n_extra:
            parts.append(np.zeros(self.n_extra) if extra is None else extra)
        return np.concatenate(parts)

    def start(self, c0: np.ndarray, T0: float, margin: float = 0.05) -> np.ndarray:
        """An interior start: each term's variables clear of its rows by a relative ``margin``."""
        x = self.pack(c0, T0)
        if self.n_extra:
            motion = self._motion(c0, T0, 0)[0]
            for term, sl in zip(self.terms, self.var_slices, strict=True):
                if sl.stop > sl.start:
                    x[sl] = term.start(motion, margin)
        return x

    # -- pieces ------------------------------------------------------------------------------
    def _basis(self, T: float):
        return self.exp.base_basis(self.s, T), self.exp.term_basis(self.s, T)

    def _states(self, c: np.ndarray, T: float):
        basis = self._fixed_basis if self._fixed_basis is not None else self._basis(T)
        base, terms = basis
        Z = base.value + np.einsum("ij,djk->dik", c, terms.value)
        return Z, basis

    def _J(self, c: np.ndarray, basis, D: np.ndarray) -> np.ndarray:
        """d tau / dx over the core variables, (n, N, nv), from D = d tau / dz (n, 3, n, N)."""
        base, terms = basis
        n, N = self.n_joints, len(self.s)
        Jc = np.einsum("idlk,djk->iklj", D, terms.value).reshape(n, N, self.nc)
        if self.iT is None:
            return Jc
        dZ = base.dT + np.einsum("ij,djk->dik", c, terms.dT)
        JT = np.einsum("idlk,dlk->ik", D, dZ)
        return np.concatenate([Jc, JT[:, :, None]], axis=2)

    def _G(self, c: np.ndarray, basis) -> np.ndarray:
        """dZ/dx over the core variables: (3, n, N, nv)."""
        base, terms = basis
        n, m, N = self.n_joints, self.m, len(self.s)
        G = np.zeros((3, n, N, self.nv))
        for l in range(n):
            G[:, l, :, l * m : (l + 1) * m] = terms.value.transpose(0, 2, 1)
        if self.iT is not None:
            G[:, :, :, self.iT] = base.dT + np.einsum("ij,djk->dik", c, terms.dT)
        return G

    def _z_second(self, c: np.ndarray, basis, mu: np.ndarray) -> np.ndarray:
        """sum_{d,l,k} mu[d,l,k] d2Z[d,l,k]/dx dx over core variables (only T enters)."""
        H = np.zeros((self.nv, self.nv))
        if self.iT is None:
            return H
        base, terms = basis
        m = self.m
        cross = np.einsum("dlk,djk->lj", mu, terms.dT)  # d2Z/dc_lj dT
        for l in range(self.n_joints):
            H[l * m : (l + 1) * m, self.iT] = cross[l]
            H[self.iT, l * m : (l + 1) * m] = cross[l]
        d2 = base.d2T + np.einsum("ij,djk->dik", c, terms.d2T)
        H[self.iT, self.iT] = float(np.sum(mu * d2))
        return H

    def _motion(self, c: np.ndarray, T: float, order: int) -> tuple[NodeMotion, np.ndarray | None, tuple]:
        """The motion at the nodes, ``d tau / dz`` (order >= 1) and the basis it came from."""
        Z, basis = self._states(c, T)
        if order == 0:
            tau, D = self.dyn.torque(Z[0], Z[1], Z[2]), None
        else:
            tau, D = self.dyn.jacobian(Z[0], Z[1], Z[2])
        motion = NodeMotion(
            s=self.s,
            w=self.w,
            kc=self.kc,
            T=T,
            iT=self.iT,
            nv=self.nv,
            nx=self.n,
            z=Z,
            tau=tau,
            J=self._J(c, basis, D) if order >= 1 else None,
            G=lambda: self._G(c, basis),
            jerk=lambda: self._jerk(c, basis),
        )
        return motion, D, basis

    def _jerk(self, c: np.ndarray, basis) -> tuple[np.ndarray, np.ndarray]:
        """The jerks at the nodes ``(n, N)`` and their derivative over the core variables
        ``(n, N, nv)`` (linear in the weights; T enters through the powers of T)."""
        base, terms = basis
        n, m, N = self.n_joints, self.m, len(self.s)
        value = base.jerk + c @ terms.jerk
        X = np.zeros((n, N, self.nv))
        for l in range(n):
            X[l, :, l * m : (l + 1) * m] = terms.jerk.T
        if self.iT is not None:
            X[:, :, self.iT] = base.jerk_dT + c @ terms.jerk_dT
        return value, X

    def _jerk_second(self, c: np.ndarray, basis, mu: np.ndarray) -> np.ndarray:
        """``sum_lk mu[l,k] d2 jerk[l,k] / dx dx`` over the core variables (only T enters)."""
        H = np.zeros((self.nv, self.nv))
        if self.iT is None:
            return H
        base, terms = basis
        m = self.m
        cross = mu @ terms.jerk_dT.T  # (n, m): d2 jerk / dc_lj dT
        for l in range(self.n_joints):
            H[l * m : (l + 1) * m, self.iT] = cross[l]
            H[self.iT, l * m : (l + 1) * m] = cross[l]
        H[self.iT, self.iT] = float(np.sum(mu * (base.jerk_d2T + c @ terms.jerk_d2T)))
        return H

    def _tau_hess(self, motion: NodeMotion, D, basis, c, lam: np.ndarray | None, mu_z: np.ndarray | None) -> np.ndarray:
        """``sum_ik lam_ik d2 tau_ik / dx dx + sum mu_z . d2 Z / dx dx`` over the core variables."""
        Z = motion.z
        H = np.zeros((self.nv, self.nv))
        mu = np.zeros_like(Z) if mu_z is None else mu_z
        if lam is not None:
            S = self.dyn.curvature(Z[0], Z[1], Z[2], lam)  # (3, n, 3, n, N)
            H += sandwich(motion.G, S)
            mu = mu + np.einsum("ik,idlk->dlk", lam, D)
        return H + self._z_second(c, basis, mu)

    # -- evaluation --------------------------------------------------------------------------
    def evaluate(self, x: np.ndarray, order: int) -> sumt.Evaluation:
        c, T, _extra = self.split(x)
        if not T > 0:
            # no motion: every constraint infinitely violated, so that no search (phase 1's,
            # whose slack would offset a finite violation) accepts a point with T <= 0
            return sumt.Evaluation(f=math.inf, g=np.full(self.ng, -math.inf), h=np.zeros(0))
        motion, D, basis = self._motion(c, T, order)
        parts = [
            term.evaluate(motion, x[sl], sl.start, order) for term, sl in zip(self.terms, self.var_slices, strict=True)
        ]
        ev = sumt.Evaluation(
            f=float(sum(p.f for p in parts)),
            g=np.concatenate([p.g for p in parts]) if self.ng else np.zeros(0),
            h=np.zeros(0),
        )
        if order >= 1:
            ev.df = np.zeros(self.n)
            for p in parts:
                if p.df is not None:
                    ev.df += p.df
            rows = [p.dg for p in parts if p.g.size]
            ev.dg = np.vstack(rows) if rows else np.zeros((0, self.n))
            ev.dh = np.zeros((0, self.n))
        if order >= 2:

            def split(sigma: float, mu_g: np.ndarray, mu_h: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
                H = np.zeros((self.n, self.n))
                lam = mu_z = own = None
                for p, rows in zip(parts, self.row_slices, strict=True):
                    if p.curvature is None:
                        continue
                    cv = p.curvature(sigma, mu_g[rows])
                    if cv.H is not None:
                        H += cv.H
                    if cv.lam is not None:
                        lam = cv.lam if lam is None else lam + cv.lam
                    if cv.lam_objective is not None:
                        own = cv.lam_objective if own is None else own + cv.lam_objective
                    if cv.mu_z is not None:
                        mu_z = cv.mu_z if mu_z is None else mu_z + cv.mu_z
                    if cv.mu_jerk is not None:
                        H[: self.nv, : self.nv] += self._jerk_second(c, basis, cv.mu_jerk)
                if lam is not None or mu_z is not None:
                    H[: self.nv, : self.nv] += self._tau_hess(motion, D, basis, c, lam, mu_z)
                extra = None
                if own is not None:  # the sum of squares' own curvature, apart (hybrid steps)
                    extra = np.zeros((self.n, self.n))
                    extra[: self.nv, : self.nv] = self._tau_hess(motion, D, basis, c, own, None)
                return H, extra

            def hess(sigma: float, mu_g: np.ndarray, mu_h: np.ndarray) -> np.ndarray:
                H, extra = split(sigma, mu_g, mu_h)
                return H if extra is None else H + extra

            ev.hess = hess
            if any(getattr(t, "gauss_newton", False) == "hybrid" for t in self.terms):
                ev.hess_split = split
        return ev
