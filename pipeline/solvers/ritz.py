"""Motion-program solves: the thesis's Ritz problem posed as an NLP and solved by SUMT.

Variables ``x = (c, [T], [extra])``: the Ritz weights ``c`` (joint-major, ``n * m``), the
traveling time ``T`` when it is free, and the objective's epigraph variables:

* ``effort`` (objective 1, Eq. 3): ``int_0^T sum_i tau_i^2 dt``; no extra variables.
* ``abs`` (objective 2, Eq. 4): ``int_0^T sum_i |tau_i| dt`` as ``sum_k W_k sum_i s_ik`` with
  slacks ``s_ik - tau_i(t_k) >= 0`` and ``s_ik + tau_i(t_k) >= 0`` (exact at the nodes; smooth).
* ``peak`` (objective 3, Eq. 5): ``max_{i,t} |tau_i(t)|`` as ``z`` with ``z - tau_i(t_k) >= 0``
  and ``z + tau_i(t_k) >= 0`` at nodes that include both ends; after a solve the true peak is
  found on a dense grid and, if it lies above ``z``, its times join the nodes and the problem
  is solved again (an exchange method), so the reported peak is the true one.
* ``energy`` (objective 4, Eq. 6): ``int_0^T sum_i tau_i qd_i dt``. For a conservative arm
  this equals the change of kinetic plus potential energy, whatever the motion (thesis 3.6).

``T > 0`` (or ``T >= T_min``) and ``T <= T_max`` are inequality constraints when T is free.
Derivatives are exact: the expansion's (``pipeline.ritz.expansion``) by formula, the torques' from
the dynamics back end (compiled AD kernels, or differences of ``mj_inverse``), combined by
the chain rule; the Hessian is the full second derivative, not an approximation.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from pipeline import budget
from pipeline.errors import InputError
from pipeline.problem import objectives
from pipeline.problem.spec import AUTO_TERMS_MAX, BOUND_KINDS, ProgramSpec, states
from pipeline.ritz import quadrature
from pipeline.ritz.expansion import FAMILIES
from pipeline.solvers import sumt
from pipeline.status import SolveStatus

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics

PEAK_EXCHANGE_ROUNDS = 8
# The epigraph bound z of a converged solve is a lower bound on the continuous minimax optimum (it
# constrains the torques at the nodes only) and the true peak of its motion an upper bound, so
# their relative gap bounds how far the reported peak is from optimal; the exchange ends when the
# gap is below this. (At 1e-6 the thesis's 3-term 3R problem needs more than 8 rounds: each round's
# new nodes move the peak into a neighbouring gap.)
PEAK_EXCHANGE_RTOL = 1e-4
PEAK_SAMPLES = 1001  # grid on which the true peak torques are sought (then refined)
VALUE_NODES = 96  # Gauss-Legendre nodes (at least) for the accurate value of an integral objective


@dataclass
class ProgramResult:
    """The outcome of one solve. ``weights`` has one row per joint (radians, SI).

    ``status`` is the shared :class:`~pipeline.status.SolveStatus`; :meth:`states` and
    :meth:`torques` sample the motion at any times in ``[0, T]``.
    """

    spec: ProgramSpec
    status: SolveStatus
    objective_value: float
    T: float
    weights: np.ndarray
    iterations: int
    outer_iterations: int
    solve_seconds: float
    start_T: float
    start_weights: np.ndarray
    message: str = ""
    extra: dict = field(default_factory=dict)
    dynamics: Dynamics | None = field(default=None, repr=False, compare=False)

    def states(self, t: np.ndarray | float) -> np.ndarray:
        """Positions, velocities and accelerations at times ``t`` (s): ``(3, n, N)``, SI units."""
        return states(self.spec, self.weights, self.T, np.atleast_1d(np.asarray(t, dtype=float)))

    def positions(self, t: np.ndarray | float) -> np.ndarray:
        return self.states(t)[0]

    def velocities(self, t: np.ndarray | float) -> np.ndarray:
        return self.states(t)[1]

    def accelerations(self, t: np.ndarray | float) -> np.ndarray:
        return self.states(t)[2]

    def torques(self, t: np.ndarray | float) -> np.ndarray:
        """Joint torques (N m; N for slides) at times ``t``: ``(n, N)``."""
        z = self.states(t)
        return self.dynamics.torque(z[0], z[1], z[2])

    @cached_property
    def peaks(self) -> objectives.Peaks:
        """Per joint, the largest |tau_i(t)| over the motion and when (found between samples too).

        Computed on first use: a solve does not need it."""
        return objectives.peaks(self.states, self.dynamics, self.T, peak_samples(self.spec))

    @property
    def peak_torque(self) -> np.ndarray:
        return self.peaks.value

    @property
    def converged(self) -> bool:
        return self.status is SolveStatus.CONVERGED

    @property
    def objective(self) -> str:
        return self.spec.objective

    def to_dict(self) -> dict:
        s = self.spec
        return {
            "objective": s.objective,
            "objective_value": self.objective_value,
            "T": self.T,
            "free_T": s.free_T,
            "weights": self.weights.tolist(),
            "n_terms": s.n_terms,
            "terms": s.terms,
            "base": s.base,
            "converged": self.converged,
            "status": self.status.value,
            "iterations": self.iterations,
            "outer_iterations": self.outer_iterations,
            "solve_seconds": self.solve_seconds,
            "peak_torque": self.peak_torque.tolist(),
            "peak_time": self.peaks.time.tolist(),
            "start_T": self.start_T,
            "start_weights": self.start_weights.tolist(),
            "quadrature": s.quadrature,
            **{k: self.extra[k] for k in ("nodes", "peak_gap", "engine", "least_violation") if k in self.extra},
            "auto_terms": bool(self.extra.get("auto_terms", False)),
            **{k: self.extra[k] for k in ("terms_rtol", "terms_error_estimate", "terms_history") if k in self.extra},
            **({"message": self.message} if self.message else {}),
        }


def objective_value(
    spec: ProgramSpec, dyn: Dynamics, weights: np.ndarray, T: float, objective: str | None = None
) -> float:
    """An objective of a program, on an accurate rule (independent of the solver's nodes)."""
    objective = objective or spec.objective

    def motion(t: np.ndarray) -> np.ndarray:
        return states(spec, weights, T, t)

    if objective == "time":
        return float(T)
    if objective == "peak":
        return objectives.peaks(motion, dyn, T, peak_samples(spec)).peak
    edges = spec.expansion().breakpoints()
    drives = spec.drives
    if edges is not None:  # piecewise polynomials: a Gauss-Legendre panel on every element
        return objectives.integral(objective, motion, dyn, T * edges, objectives.NODES_PER_PANEL, drives)
    return objectives.integral(objective, motion, dyn, [0.0, T], max(auto_nodes(spec), VALUE_NODES), drives)


def peak_samples(spec: ProgramSpec) -> int:
    """Grid points on which peaks are sought: PEAK_SAMPLES, or 8 per element if more."""
    edges = None if spec.auto_terms else spec.expansion().breakpoints()
    return PEAK_SAMPLES if edges is None else max(PEAK_SAMPLES, 8 * (len(edges) - 1) + 1)


# ---------------------------------------------------------------------------------------------
# The NLP
# ---------------------------------------------------------------------------------------------


def _bound_list(spec: ProgramSpec) -> list[tuple[int, int, int, float]]:
    """The finite bounds as (kind, joint, side, value), side 0 upper and 1 lower, in the order
    of the constraints: per kind, per joint, upper then lower."""
    b = spec.bounds
    if b is None:
        return []
    out = []
    for kind in range(len(BOUND_KINDS)):
        for i in range(b.lower.shape[1]):
            if math.isfinite(b.upper[kind, i]):
                out.append((kind, i, 0, float(b.upper[kind, i])))
            if math.isfinite(b.lower[kind, i]):
                out.append((kind, i, 1, float(b.lower[kind, i])))
    return out


def _sandwich(G: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``sum_k G_k^T S_k G_k``: ``einsum("dlka,dlemk,emkb->ab", G, S, G)`` for G (3, n, N, nv) and
    S (3, n, 3, n, N), as one batched product and one matrix product (the einsum, which plans
    its path on every call, took 2/5 of the least time's solve on the 7R arm)."""
    d, n, N, nv = G.shape
    Gk = np.ascontiguousarray(G.transpose(2, 0, 1, 3)).reshape(N, d * n, nv)
    Sk = np.ascontiguousarray(S.transpose(4, 0, 1, 2, 3)).reshape(N, d * n, d * n)
    return Gk.reshape(N * d * n, nv).T @ np.matmul(Sk, Gk).reshape(N * d * n, nv)


class MotionNLP:
    """The Ritz problem of a spec as an NLP for :func:`pipeline.solvers.sumt.minimize`.

    ``nodes`` are normalised times; ``weights`` their quadrature weights (integral objectives).
    """

    def __init__(
        self,
        spec: ProgramSpec,
        dyn: Dynamics,
        nodes: np.ndarray,
        weights: np.ndarray | None,
        constrained: np.ndarray | None = None,
    ):
        self.spec = spec
        # objective 1 is a sum of squares: Gauss-Newton steps need no second derivatives of the
        # torques and converge in a few more, much cheaper, iterations (spec.hessian = "auto")
        # Gauss-Newton for objective 1 when nothing else shapes the problem (fixed T); with free T
        # the barrier stages change the problem each time, where exact Newton steps are far faster
        self.gauss_newton = spec.hessian == "gauss-newton" or (spec.hessian == "auto" and not spec.free_T)
        self.dyn = dyn
        self.exp = spec.expansion()
        self.s = np.asarray(nodes, dtype=float)
        self.w = None if weights is None else np.asarray(weights, dtype=float)
        self.n_joints = self.exp.n
        self.m = spec.n_terms
        self.nc = self.n_joints * self.m
        self.iT = self.nc if spec.free_T else None
        self.nv = self.nc + (1 if spec.free_T else 0)  # core variables: weights and T
        N = len(self.s)
        self.n_extra = {"peak": 1, "abs": self.n_joints * N}.get(spec.objective, 0)
        self.n = self.nv + self.n_extra
        # the nodes where the peak's epigraph and the bounds apply (default: all of them)
        self.cmask = np.ones(N, dtype=bool) if constrained is None else np.asarray(constrained, dtype=bool)
        self.kc = np.nonzero(self.cmask)[0]
        self.bounds = _bound_list(spec)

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
        """An interior start: epigraph variables a relative ``margin`` above the start's |torque|."""
        x = self.pack(c0, T0)
        if self.n_extra:
            Z, _ = self._states(c0, T0)
            a = np.abs(self.dyn.torque(Z[0], Z[1], Z[2]))
            margin = margin * float(np.max(a)) + 1e-9
            x[self.nv :] = np.max(a) + margin if self.spec.objective == "peak" else (a + margin).ravel()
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

    # -- evaluation --------------------------------------------------------------------------
    def evaluate(self, x: np.ndarray, order: int) -> sumt.Evaluation:
        spec = self.spec
        c, T, extra = self.split(x)
        if not T > 0:
            # no motion: every constraint infinitely violated, so that no search (phase 1's,
            # whose slack would offset a finite violation) accepts a point with T <= 0
            nan = np.full(self._n_constraints(), -math.inf)
            return sumt.Evaluation(f=math.inf, g=nan, h=np.zeros(0))
        Z, basis = self._states(c, T)
        if order == 0:
            tau = self.dyn.torque(Z[0], Z[1], Z[2])
            D = None
        else:
            tau, D = self.dyn.jacobian(Z[0], Z[1], Z[2])
        J = self._J(c, basis, D) if order >= 1 else None  # (n, N, nv)
        exact = order >= 2 and not (self.gauss_newton and spec.objective == "effort")
        needs_G = exact or spec.objective in ("energy", "electrical-energy") or bool(self.bounds)
        G = self._G(c, basis) if order >= 1 and needs_G else None

        def tau_hess(lam: np.ndarray, mu_extra: np.ndarray | None = None) -> np.ndarray:
            """sum_ik lam_ik d2 tau_ik / dx dx (+ mu_extra . d2Z) over core variables."""
            S = self.dyn.curvature(Z[0], Z[1], Z[2], lam)  # (3, n, 3, n, N)
            out = _sandwich(G, S)
            mu = np.einsum("ik,idlk->dlk", lam, D)
            if mu_extra is not None:
                mu = mu + mu_extra
            return out + self._z_second(c, basis, mu)

        g_T = self._T_constraints(T)
        ev = getattr(self, f"_eval_{spec.objective.replace('-', '_')}")(order, c, T, extra, Z, tau, J, G, tau_hess)
        n_obj_g = ev.g.size
        if self.bounds:
            self._add_bounds(ev, order, Z, tau, J, G, tau_hess)
        n_bound_g = ev.g.size - n_obj_g
        if g_T.size:
            ev.g = np.concatenate([ev.g, g_T])
            if order >= 1:
                dgT = np.zeros((g_T.size, self.n))
                dgT[0, self.iT] = 1.0
                if g_T.size > 1:
                    dgT[1, self.iT] = -1.0
                ev.dg = np.vstack([ev.dg, dgT])
        if order >= 2:
            inner, bound_hess = ev.hess, getattr(ev, "bound_hess", None)

            def hess(sigma, mu_g, mu_h, inner=inner):
                H = inner(sigma, mu_g[:n_obj_g], mu_h)  # T bounds are linear
                if bound_hess is not None:
                    H = H + bound_hess(mu_g[n_obj_g : n_obj_g + n_bound_g])
                return H

            ev.hess = hess
        return ev

    def _add_bounds(self, ev, order, Z, tau, J, G, tau_hess) -> None:
        """The bounds' constraints at the constrained nodes, in the compiled solver's order:
        per kind (q, qd, qdd, tau) and joint, ``upper - y`` then ``y - lower``."""
        kc = self.kc
        gs, rows = [], []
        for kind, i, side, value in self.bounds:
            y = tau[i, kc] if kind == 3 else Z[kind, i, kc]
            gs.append(value - y if side == 0 else y - value)
            if order >= 1:
                dy = J[i, kc] if kind == 3 else G[kind, i, kc]  # (Nc, nv)
                rows.append(-dy if side == 0 else dy)
        ev.g = np.concatenate([ev.g, *gs])
        if order >= 1:
            dg = np.zeros((sum(len(g) for g in gs), self.n))
            dg[:, : self.nv] = np.concatenate(rows)
            ev.dg = np.vstack([ev.dg, dg])
        if order >= 2:
            n_t, N = tau.shape

            def bound_hess(mu: np.ndarray) -> np.ndarray:
                lam = np.zeros((n_t, N))
                mu_z = np.zeros((3, n_t, N))
                for b, (kind, i, side, _v) in enumerate(self.bounds):
                    part = (-1.0 if side == 0 else 1.0) * mu[b * len(kc) : (b + 1) * len(kc)]
                    if kind == 3:
                        lam[i, kc] += part
                    else:
                        mu_z[kind, i, kc] += part
                return self._embed(tau_hess(lam, mu_z))

            ev.bound_hess = bound_hess

    def _n_constraints(self) -> int:
        N = len(self.s)
        per = {"peak": 2 * self.n_joints * len(self.kc), "abs": 2 * self.n_joints * N}.get(self.spec.objective, 0)
        return per + len(self.bounds) * len(self.kc) + len(self._T_constraints(self.spec.T))

    def _T_constraints(self, T: float) -> np.ndarray:
        if self.iT is None:
            return np.zeros(0)
        g = [T - self.spec.T_min]
        if self.spec.T_max is not None:
            g.append(self.spec.T_max - T)
        return np.array(g)

    def _embed(self, H_core: np.ndarray) -> np.ndarray:
        H = np.zeros((self.n, self.n))
        H[: self.nv, : self.nv] = H_core
        return H

    def _eval_effort(self, order, c, T, extra, Z, tau, J, G, tau_hess):
        w = self.w
        S = float(np.sum(w * np.sum(tau**2, axis=0)))
        dS = 2.0 * np.einsum("k,ik,ika->a", w, tau, J) if order >= 1 else None
        exact = not self.gauss_newton

        def hess_S() -> np.ndarray:
            Jw = (J * np.sqrt(w)[None, :, None]).reshape(tau.size, self.nv)
            H = 2.0 * (Jw.T @ Jw)  # Gauss-Newton part; the rest is the torques' curvature
            return H + tau_hess(2.0 * w * tau) if exact else H

        return self._integral(order, T, S, dS, hess_S)

    def _integral(self, order: int, T: float, S: float, dS: np.ndarray | None, hess_S) -> sumt.Evaluation:
        """An integral objective f = T S(x) from S, its gradient and a function giving its Hessian
        (T enters both explicitly, as the length of the interval, and through S)."""
        ev = sumt.Evaluation(f=T * S, g=np.zeros(0), h=np.zeros(0))
        if order >= 1:
            ev.df = T * dS
            if self.iT is not None:
                ev.df[self.iT] += S
            ev.dg = np.zeros((0, self.n))
            ev.dh = np.zeros((0, self.n))
        if order >= 2:

            def hess(sigma, mu_g, mu_h):
                H = T * hess_S()
                if self.iT is not None:
                    H[self.iT, :] += dS
                    H[:, self.iT] += dS
                return sigma * H

            ev.hess = hess
        return ev

    def _eval_energy(self, order, c, T, extra, Z, tau, J, G, tau_hess):
        w = self.w
        qd = Z[1]
        S = float(np.sum(w * np.sum(tau * qd, axis=0)))
        dS = None
        if order >= 1:
            Gqd = G[1]  # (n, N, nv)
            dS = np.einsum("k,ik,ika->a", w, qd, J) + np.einsum("k,ik,ika->a", w, tau, Gqd)

        def hess_S() -> np.ndarray:
            cross = np.einsum("k,ika,ikb->ab", w, J, Gqd)
            mu_extra = np.zeros((3, *tau.shape))
            mu_extra[1] = w * tau
            return cross + cross.T + tau_hess(w * qd, mu_extra)

        return self._integral(order, T, S, dS, hess_S)

    def _eval_electrical_energy(self, order, c, T, extra, Z, tau, J, G, tau_hess):
        """The drives' electrical energy: ``int sum_i P_i(tau_i, qd_i) dt`` (pipeline.problem.actuators);
        the energy objective's structure with the power's own derivatives."""
        w = self.w
        qd = Z[1]
        d = self.spec.drives.power_derivatives(tau, qd)
        S = float(np.sum(w * np.sum(d["P"], axis=0)))
        dS = None
        if order >= 1:
            Gqd = G[1]  # (n, N, nv)
            dS = np.einsum("k,ik,ika->a", w, d["P_tau"], J) + np.einsum("k,ik,ika->a", w, d["P_qd"], Gqd)

        def hess_S() -> np.ndarray:
            H = np.einsum("k,ik,ika,ikb->ab", w, d["P_tau_tau"], J, J, optimize=True)
            H += np.einsum("k,ik,ika,ikb->ab", w, d["P_qd_qd"], Gqd, Gqd, optimize=True)
            cross = np.einsum("k,ik,ika,ikb->ab", w, d["P_tau_qd"], J, Gqd, optimize=True)
            mu_extra = np.zeros((3, *tau.shape))
            mu_extra[1] = w * d["P_qd"]
            return H + cross + cross.T + tau_hess(w * d["P_tau"], mu_extra)

        return self._integral(order, T, S, dS, hess_S)

    def _eval_time(self, order, c, T, extra, Z, tau, J, G, tau_hess):
        """The least traveling time: ``f = T`` (the limits are the bounds, added by evaluate)."""
        ev = sumt.Evaluation(f=T, g=np.zeros(0), h=np.zeros(0))
        if order >= 1:
            ev.df = np.zeros(self.n)
            ev.df[self.iT] = 1.0
            ev.dg = np.zeros((0, self.n))
            ev.dh = np.zeros((0, self.n))
        if order >= 2:
            ev.hess = lambda sigma, mu_g, mu_h: np.zeros((self.n, self.n))
        return ev

    def _eval_peak(self, order, c, T, extra, Z, tau, J, G, tau_hess):
        z = float(extra[0])
        kc = self.kc
        t = tau[:, kc].ravel()
        ev = sumt.Evaluation(f=z, g=np.concatenate([z - t, z + t]), h=np.zeros(0))
        if order >= 1:
            n, Nc = tau.shape[0], len(kc)
            ev.df = np.zeros(self.n)
            ev.df[self.nv] = 1.0
            Jf = J[:, kc].reshape(n * Nc, self.nv)
            dg = np.zeros((2 * n * Nc, self.n))
            dg[: n * Nc, : self.nv] = -Jf
            dg[n * Nc :, : self.nv] = Jf
            dg[:, self.nv] = 1.0
            ev.dg = dg
            ev.dh = np.zeros((0, self.n))
        if order >= 2:

            def hess(sigma, mu_g, mu_h):
                k = t.size
                lam = np.zeros(tau.shape)
                lam[:, kc] = (mu_g[k:] - mu_g[:k]).reshape(tau.shape[0], len(kc))
                return self._embed(tau_hess(lam))

            ev.hess = hess
        return ev

    def _eval_abs(self, order, c, T, extra, Z, tau, J, G, tau_hess):
        n, N = tau.shape
        sl = extra.reshape(n, N)
        w = self.w
        S = float(np.sum(w * sl))
        t = tau.ravel()
        s_flat = sl.ravel()
        ev = sumt.Evaluation(f=T * S, g=np.concatenate([s_flat - t, s_flat + t]), h=np.zeros(0))
        if order >= 1:
            ev.df = np.zeros(self.n)
            ev.df[self.nv :] = T * np.tile(w, n)
            if self.iT is not None:
                ev.df[self.iT] = S
            Jf = J.reshape(n * N, self.nv)
            dg = np.zeros((2 * n * N, self.n))
            dg[: n * N, : self.nv] = -Jf
            dg[n * N :, : self.nv] = Jf
            eye = np.arange(n * N)
            dg[eye, self.nv + eye] = 1.0
            dg[n * N + eye, self.nv + eye] = 1.0
            ev.dg = dg
            ev.dh = np.zeros((0, self.n))
        if order >= 2:

            def hess(sigma, mu_g, mu_h):
                k = tau.size
                lam = (mu_g[k:] - mu_g[:k]).reshape(tau.shape)
                H = self._embed(tau_hess(lam))
                if self.iT is not None:
                    wt = sigma * np.tile(w, n)
                    H[self.iT, self.nv :] += wt
                    H[self.nv :, self.iT] += wt
                return H

            ev.hess = hess
        return ev


# ---------------------------------------------------------------------------------------------
# Solves
# ---------------------------------------------------------------------------------------------


AUTO_NODES_RTOL = 1e-10  # automatic Gauss-Legendre nodes: doubling them changes f by less
ABS_NODES = 64  # |tau| has kinks: a fixed, generous rule (the value is re-integrated anyway)
# Families of local support are integrated element by element, from 4 nodes per element (exact
# for degree 7 on each), doubled until the value settles as a global rule is (first on the
# starting motion, then at the optimum): with quintic B-splines the 3R task needs 8 per element
# up to about 33 terms and 4 beyond (measured).
ELEMENT_NODES = 4
ELEMENT_CONSTRAINT_POINTS = 4  # Chebyshev-Lobatto points per element (at least) for peak / bounds
# a bound counts as met between nodes to this fraction of |bound|: half the tolerance of the limits'
# own check (pipeline.problem.limits.WITHIN_RTOL), so a solve reported within limits also is by it
BOUND_EXCHANGE_RTOL = 0.5e-4


def auto_nodes(spec: ProgramSpec) -> int:
    """The first rule tried: Gauss-Legendre nodes (spec.nodes, or growing with the terms) for a
    global family, nodes per element for one of local support (spec.nodes shared out)."""
    edges = spec.expansion().breakpoints()
    if edges is not None:
        elements = len(edges) - 1
        if spec.nodes:
            return max(1, math.ceil(spec.nodes / elements))
        if spec.objective == "abs":
            return max(ELEMENT_NODES, math.ceil(ABS_NODES / elements))
        return ELEMENT_NODES
    if spec.nodes:
        return spec.nodes
    if spec.objective == "abs":
        return ABS_NODES
    per_term = 4 if spec.terms in ("trig", "harmonic") else 2  # oscillating terms need more
    return 24 + per_term * spec.n_terms


def _integral_rule(spec: ProgramSpec, size: int | None = None) -> quadrature.Rule:
    """The rule of an integral objective: Romberg at a level, Gauss-Legendre with N nodes, or
    (families of local support) Gauss-Legendre with N nodes on each element."""
    if spec.quadrature == "romberg":
        return quadrature.romberg(size if size is not None else quadrature.ROMBERG_MIN_LEVEL)
    size = size if size is not None else auto_nodes(spec)
    edges = spec.expansion().breakpoints()
    if edges is not None:
        return quadrature.element_gauss(edges, size)
    return quadrature.gauss_legendre(size)


def constraint_nodes(spec: ProgramSpec) -> np.ndarray:
    """Where the peak's epigraph and the bounds are imposed before any exchange: ``peak_nodes``
    Chebyshev-Lobatto points, or for a family of local support as many spread over the elements
    (at least ELEMENT_CONSTRAINT_POINTS each)."""
    edges = spec.expansion().breakpoints()
    if edges is None or len(edges) == 2:
        return quadrature.chebyshev_lobatto(spec.peak_nodes)
    elements = len(edges) - 1
    per = max(ELEMENT_CONSTRAINT_POINTS, math.ceil((spec.peak_nodes - 1) / elements) + 1)
    return quadrature.element_lobatto(edges, per)


def _rule_value(spec: ProgramSpec, dyn: Dynamics, c: np.ndarray, T: float, size: int, compiled: bool = False) -> float:
    """The integral objective of the program (c, T) on the rule of the given size (in compiled
    code where the solve is, for effort and energy: the same sum, without NumPy's overhead)."""
    rule = _integral_rule(spec, size)
    if compiled and spec.objective in ("effort", "energy"):
        exp = spec.expansion()
        g, p = exp.term_shapes(rule.s)
        gb, pb, cb = exp.base_parts(rule.s)
        prob = dyn.kernels.problem(
            terms=g,
            term_powers=p,
            base=gb,
            base_powers=pb,
            base_coef=cb,
            weights=rule.w,
            objective=spec.objective,
            T=T,
        )
        code, f, _P, _g = prob.evaluate(np.asarray(c, dtype=float).ravel())
        return f if code == 0 else math.nan
    z = spec.expansion().evaluate(c, T, rule.s * T)
    tau = dyn.torque(z[0], z[1], z[2])
    return float(rule.integrate(objectives.integrand_values(spec.objective, tau, z[1], spec.drives), T))


ELEMENT_NODES_MAX = 64


def _presettled_size(
    spec: ProgramSpec, dyn: Dynamics, c: np.ndarray, T: float, size: int, compiled: bool = False
) -> int:
    """Nodes per element doubled until the rule settles on the starting motion: the check after
    the solve then rarely asks for a second solve (how many nodes an element needs depends on
    how much the motion bends across it, so on the terms, the arm and the motion)."""
    if spec.objective == "time":  # no integral to settle: the nodes carry the bounds only
        return size
    while size < ELEMENT_NODES_MAX:
        fine = _rule_value(spec, dyn, c, T, 2 * size, compiled)
        if _settled(_rule_value(spec, dyn, c, T, size, compiled), fine, _rule_rtol(spec, T, fine)):
            break
        size = math.ceil(1.5 * size)  # finer steps than doubling: nodes are the solve's cost
    return size


def _settled(a: float, b: float, rtol: float = AUTO_NODES_RTOL) -> bool:
    return abs(b - a) <= rtol * (1.0 + abs(b))


# The electrical energy of a non-recovering drive integrates the smooth max(P, 0), whose kink
# has the width of its eps; the optimum rides P = 0 (braking costs energy it cannot recover), so
# settling the rule to AUTO_NODES_RTOL resolves the kink itself: 2304-4608 nodes per element,
# 25 s on the 2R task and 260 s on the PUMA (measured). The rule need not be much finer than the
# smoothing's own error: it settles within this share of the bound on it (Drives.smoothing_bound).
SMOOTHING_RULE_SHARE = 1e-2


def _rule_rtol(spec: ProgramSpec, T: float, value: float) -> float:
    """The relative change between a rule and its doubling that counts as settled."""
    if spec.objective in objectives.DRIVE_OBJECTIVES and spec.drives is not None:
        bound = SMOOTHING_RULE_SHARE * spec.drives.smoothing_bound(T)
        return max(AUTO_NODES_RTOL, bound / (1.0 + abs(value)))
    return AUTO_NODES_RTOL


def _romberg_level_at(spec: ProgramSpec, dyn: Dynamics, c: np.ndarray, T: float) -> int:
    exp = spec.expansion()

    def integrand(s: np.ndarray) -> np.ndarray:
        z = exp.evaluate(c, T, s * T)
        tau = dyn.torque(z[0], z[1], z[2])
        return objectives.integrand_values(spec.objective, tau, z[1])

    level, _ = quadrature.romberg_level(integrand, spec.romberg_rtol)
    return level


# Dense linear algebra of the Python path (and NumPy's part of the compiled one) runs on one
# BLAS thread below this many variables. Measured on the 2-core development machine (J^T J with
# 4 nv rows, Cholesky and eigh of nv = 16 to 1024): idle, a second OpenBLAS thread gains from
# about 128-256 variables (1.3-1.8 times at 256-1024); with the cores busy with other jobs it
# was slower at every size, 3 to 100 times (its threads spin waiting for a core). The loss
# under contention outweighs the gain when idle, so the threshold sits at the largest size
# measured. The compiled stages use no BLAS.
BLAS_THREADS_MIN_VARIABLES = 1024

_THREADPOOLS = None
_LIMITED = False  # inside a blas_threads block (nested ones cost nothing)


@contextlib.contextmanager
def blas_threads(variables: int):
    """One BLAS thread for a problem of fewer than BLAS_THREADS_MIN_VARIABLES variables."""
    global _THREADPOOLS, _LIMITED
    if variables >= BLAS_THREADS_MIN_VARIABLES or _LIMITED:
        yield
        return
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # an optional speed-up: without it, the BLAS's own default
        yield
        return
    if _THREADPOOLS is None:  # found once: scanning the loaded libraries takes milliseconds
        _THREADPOOLS = [lc for lc in ThreadpoolController().lib_controllers if lc.user_api == "blas"]
    previous = [lc.get_num_threads() for lc in _THREADPOOLS]
    for lc in _THREADPOOLS:
        lc.set_num_threads(1)
    _LIMITED = True
    try:
        yield
    finally:
        _LIMITED = False
        for lc, k in zip(_THREADPOOLS, previous, strict=True):
            lc.set_num_threads(k)


RULE_ROUNDS = 6  # times a solve is repeated on a finer rule before the rule counts as not settled
ABS_VALUE_RTOL = 1e-3  # abs: the solver's node value and the accurate integral may differ this much
ENGINES = ("auto", "compiled", "python")


# ---------------------------------------------------------------------------------------------
# The compiled stages
# ---------------------------------------------------------------------------------------------

# the compiled stage's return codes (pipeline.model.kernels) in the shared vocabulary
_COMPILED_STATUS = {
    0: SolveStatus.CONVERGED,
    1: SolveStatus.MAX_ITERATIONS,
    2: SolveStatus.LINE_SEARCH_STALLED,
    3: SolveStatus.NOT_FINITE,
    5: SolveStatus.NOT_FINITE,
}


# objectives whose stages run on the Python path only: abs (its slack variables), and the
# drives' electrical energy (beyond the thesis; not in the compiled stage yet)
PYTHON_OBJECTIVES = ("abs", "electrical-energy")


def compiled_available(spec: ProgramSpec, dyn: Dynamics) -> bool:
    """Whether ``spec`` can run on the compiled path: dynamics with compiled kernels (and a C
    compiler), and an objective the compiled stage has (all but ``abs``, whose slack variables
    stay with the Python reference)."""
    kernels = getattr(dyn, "kernels", None)
    return spec.objective not in PYTHON_OBJECTIVES and kernels is not None and kernels.has_solver


def _use_compiled(spec: ProgramSpec, dyn: Dynamics, engine: str) -> bool:
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "python":
        return False
    ok = compiled_available(spec, dyn)
    if engine == "compiled" and not ok:
        raise ValueError("the compiled path needs compiled dynamics kernels and an objective other than abs")
    return ok


def compiled_hessian_mode(spec: ProgramSpec) -> int:
    """The compiled stages' Newton matrix for objective 1: 0 Gauss-Newton, 1 exact (where not
    positive definite: the reference's modification), 2 exact where positive definite and
    Gauss-Newton where not.

    ``"auto"``: 2 at fixed T, 1 with free T (as the Python path, whose multi-start results the
    thesis's tables report). Exact steps converge quadratically where Gauss-Newton's converge
    linearly at the rate of the residual; the torques' curvature costs about as much per node
    as their Jacobian (measured on the 6R test task: about 8 iterations against 46)."""
    if spec.hessian == "gauss-newton":
        return 0
    if spec.hessian == "exact" or spec.free_T:
        return 1
    return 2


class CompiledNLP(MotionNLP):
    """The same NLP whose order-0 evaluations and whole SUMT stages run in compiled code
    (:class:`pipeline.model.kernels.RitzProblem`); first and second derivatives, which SUMT's
    outer loop needs only for a phase-1 search, come from the Python reference."""

    def __init__(self, spec, dyn, nodes, weights, constrained=None):
        super().__init__(spec, dyn, nodes, weights, constrained)
        g, p = self.exp.term_shapes(self.s)
        gb, pb, cb = self.exp.base_parts(self.s)
        N = len(self.s)
        b = spec.bounds
        constrained_nodes = self.cmask if (spec.objective == "peak" or self.bounds) else np.zeros(N, dtype=bool)
        self.problem = dyn.kernels.problem(
            terms=g,
            term_powers=p,
            base=gb,
            base_powers=pb,
            base_coef=cb,
            weights=np.zeros(N) if self.w is None else self.w,
            constrained=constrained_nodes,
            lower=None if b is None else b.lower,
            upper=None if b is None else b.upper,
            objective=spec.objective,
            free_T=spec.free_T,
            T=spec.T,
            T_min=spec.T_min,
            T_max=spec.T_max,
            exact=compiled_hessian_mode(spec),
        )

    def evaluate(self, x: np.ndarray, order: int) -> sumt.Evaluation:
        if order > 0:
            return super().evaluate(x, order)
        T = x[self.iT] if self.iT is not None else self.spec.T
        if not T > 0:
            return sumt.Evaluation(f=math.inf, g=np.full(self._n_constraints(), -math.inf), h=np.zeros(0))
        code, f, _P, g = self.problem.evaluate(x, 0.0)
        if code not in (0, 1):
            f = math.nan
        return sumt.Evaluation(f=f, g=g, h=np.zeros(0))

    def minimize_penalty(self, x: np.ndarray, r: float, opts: sumt.Options, shift: bool = False):
        """One SUMT stage in compiled code: (x, evaluation at x, iterations, status); ``shift``: a
        retried stage's modification (sumt._newton_direction)."""
        x, _f, _P, its, code = self.problem.minimize(x, r, opts.max_newton, opts.newton_tol, shift)
        return x, self.evaluate(x, 0), its, _COMPILED_STATUS.get(code, SolveStatus.NOT_FINITE)


# ---------------------------------------------------------------------------------------------
# Solves
# ---------------------------------------------------------------------------------------------


SLOW_DOUBLINGS = 10  # a start outside the limits is slowed down at most 2^10 times
SLOW_BISECTIONS = 8  # then brought back towards the limits (in log T) this many times
SLOW_MARGIN = 0.05  # and started this share of the slowing down above the least feasible T found
SLOW_INSIDE = 1e-3  # where doubling passes T_max, T_max less this share of the way from the last T


def slowed_start(nlp: MotionNLP, x0: np.ndarray) -> np.ndarray:
    """A start within the limits for a free-T problem: the start motion slowed down.

    Stretching T at fixed weights replays the same path slower, so velocities fall as 1/T,
    accelerations and the inertial torques as 1/T^2, towards the static torques: where those are
    within the limits, a slow enough replay is too. T is doubled until every constraint holds,
    then bisected (in log T) back towards the limits and the start taken :data:`SLOW_MARGIN` of
    the slowing down above the least feasible T found: near the limits, where the least time's
    optimum is, and for a start that was nearly feasible (an exchange round's) nearly unmoved.
    Where doubling would pass T_max, the last try is just inside it. SUMT's phase 1 (an auxiliary
    problem of a Newton solve each stage, on the Python path) is needed only where no slower
    replay (within T_max) is within the limits; ``x0`` is returned unchanged then, or when it is
    already interior, or when T is fixed or the problem has epigraph variables."""
    if nlp.iT is None or nlp.n_extra or not nlp.bounds:
        return x0

    def feasible(T: float) -> bool:
        x = x0.copy()
        x[nlp.iT] = T
        ev = nlp.evaluate(x, 0)
        return bool(ev.g.size and np.all(ev.g > 0)) and math.isfinite(ev.f)

    T0 = float(x0[nlp.iT])
    if not T0 > 0 or feasible(T0):
        return x0
    longest = nlp.spec.T_max if nlp.spec.T_max is not None else math.inf
    lo, hi = T0, None
    for _ in range(SLOW_DOUBLINGS):
        slower = 2.0 * lo
        last = slower >= longest
        if last:  # the last try: just inside the longest time allowed
            slower = longest - SLOW_INSIDE * (longest - lo)
        if feasible(slower):
            hi = slower
            break
        if last:
            break
        lo = slower
    if hi is None:
        return x0
    for _ in range(SLOW_BISECTIONS):
        mid = math.sqrt(lo * hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    start = hi + SLOW_MARGIN * (hi - T0)
    x = x0.copy()
    x[nlp.iT] = start if start < longest and feasible(start) else hi
    return x


WARM_GAP = 1e-5  # a warm re-solve's first barrier stage: its duality-gap bound relative to |f|


def _warm(options: sumt.Options | None, previous: sumt.Result | None) -> sumt.Options | None:
    """The options of a re-solve (a finer rule, or nodes where a bound was exceeded) started from
    the ``previous`` optimum: it is nearly optimal again, so where it is interior SUMT starts the
    barrier with its gap bound at :data:`WARM_GAP` of the value instead of 1 % (sumt's
    ``warm_gap``), skipping the stages that would pull it back towards the centre first. A start
    phase 1 must move is not near the barrier's trajectory (from it, small r jams: the 2R effort
    within a torque limit took 1086 Newton steps without converging, against 163 cold), so sumt
    keeps step 2's rule there; and so after an unconverged previous solve."""
    if previous is None or not previous.converged:
        return options
    return replace(options or sumt.Options(), warm_gap=WARM_GAP)


def _minimize(
    nlp: MotionNLP, x0: np.ndarray, options: sumt.Options | None, previous: sumt.Result | None = None
) -> sumt.Result:
    """SUMT on the NLP (a free-T start outside the limits slowed down first: :func:`slowed_start`;
    a re-solve from the ``previous`` optimum warm: :func:`_warm`); with no constraint (objective 1
    or 4 at fixed T, no bounds) SUMT is one unconstrained Newton minimisation, which the
    compiled path runs directly."""
    if not (isinstance(nlp, CompiledNLP) and nlp.problem.ng == 0 and nlp.n_extra == 0):
        x0 = slowed_start(nlp, x0)
        return sumt.minimize(nlp, x0, _warm(options, previous))
    opts = options or sumt.Options()
    t0 = time.perf_counter()
    x, f, _P, its, code = nlp.problem.minimize(x0, 1.0, opts.max_newton, opts.newton_tol)
    status = _COMPILED_STATUS.get(code, SolveStatus.NOT_FINITE)
    if code == 3:  # as sumt: a start that is not finite is reported, not raised
        f = math.nan
    empty = np.zeros(0)
    return sumt.Result(
        x=x,
        f=f,
        status=status,
        outer_iterations=1,
        newton_iterations=its,
        seconds=time.perf_counter() - t0,
        r=1.0,
        gap=0.0,
        multipliers_g=empty,
        multipliers_h=empty,
    )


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


def _bound_violations(spec: ProgramSpec, dyn: Dynamics, c: np.ndarray, T: float, samples: int) -> np.ndarray:
    """Times (s) of the local maxima of every bound's violation over the continuous motion
    that exceed BOUND_EXCHANGE_RTOL (of |bound|; of 1 for a bound at 0)."""
    bounds = _bound_list(spec)
    if not bounds:
        return np.zeros(0)
    needs_tau = any(k == 3 for k, *_ in bounds)

    def excess(t: np.ndarray) -> np.ndarray:
        z = states(spec, c, T, t)
        tau = dyn.torque(z[0], z[1], z[2]) if needs_tau else None
        rows = []
        for kind, i, side, v in bounds:
            y = tau[i] if kind == 3 else z[kind, i]
            rows.append(((y - v) if side == 0 else (v - y)) / (abs(v) if v != 0 else 1.0))
        return np.array(rows)

    _row, at, value = local_maxima(excess, T, samples)
    return np.unique(at[value > BOUND_EXCHANGE_RTOL])


def solve(
    spec: ProgramSpec,
    dyn: Dynamics,
    c0: np.ndarray | None = None,
    T0: float | None = None,
    options: sumt.Options | None = None,
    engine: str = "auto",
    log: Callable[[str], None] | None = None,
) -> ProgramResult:
    """One SUMT solve of ``spec`` from weights ``c0`` (default 0) and time ``T0`` (default spec.T).

    The rule of an integral objective is checked at the solution by doubling it (a rule the
    user set as well as the automatic one, which is doubled until the value settles); the peak
    objective's exchange step runs until no peak between nodes exceeds the bound, and bounds
    (``spec.bounds``) are checked between nodes the same way. A check that does not settle ends
    with ``QUADRATURE_NOT_SETTLED`` or ``EXCHANGE_NOT_SETTLED``.

    ``n_terms = "auto"``: the terms double (the family's sequence) until the estimated relative
    error of the optimum is at most ``spec.terms_rtol``: the last change between levels, or
    that change extrapolated where the changes shrink at least fourfold per doubling
    (:func:`_terms_error_estimate`); the finest solve is returned, with the count it used and
    the sequence in ``extra["terms_history"]``. Each solve starts from the last one's motion
    (exact for nested spaces).

    ``engine``: ``"compiled"`` runs every SUMT stage in compiled code (the default ``"auto"``
    does where the dynamics have compiled kernels and the objective is not ``abs``);
    ``"python"`` runs the NumPy reference (:class:`MotionNLP` with :func:`sumt.minimize`'s own
    Newton loop). Both solve the same NLP: the tests compare them.

    ``log``: called with one line per term count tried (``n_terms = "auto"``: progress).
    """
    t_start = time.perf_counter()
    if spec.auto_terms:
        with blas_threads(spec.boundary.n * FAMILIES[spec.terms].first_terms + 2):
            return _solve_auto_terms(spec, dyn, c0, T0, options, engine, t_start, log)
    with blas_threads(spec.boundary.n * spec.n_terms + 2):
        return _solve(spec, dyn, c0, T0, options, engine, t_start)


def check_objective(spec: ProgramSpec) -> None:
    """Refuse (one line) an objective the spec cannot pose: the least time needs free T and a
    limit to bound it; the electrical energy needs every drive's torque constant and resistance."""
    if spec.objective == "time":
        if not spec.free_T:
            raise InputError("objective time: the traveling time is what it minimises; use --free-T (free_T = true)")
        b = spec.bounds
        if b is None or not (np.any(np.isfinite(b.lower[1:])) or np.any(np.isfinite(b.upper[1:]))):
            raise InputError(
                "objective time: without a velocity, acceleration or torque limit any time will do "
                "(position ranges alone do not bound it)"
            )
    objectives.refuse_unbounded(spec.objective, spec.free_T)
    if spec.objective in objectives.DRIVE_OBJECTIVES:
        if spec.drives is None:
            raise InputError(f"objective {spec.objective}: needs the drives' model ([actuators])")
        spec.drives.require(f"objective {spec.objective}")


def memory_need(spec: ProgramSpec) -> budget.Need:
    """The memory a solve of ``spec`` (an integer term count) holds at once (pipeline.budget)."""
    edges = spec.expansion().breakpoints()
    nodes = auto_nodes(spec) * (len(edges) - 1 if edges is not None else 1)
    if spec.objective == "peak" or spec.bounds is not None:  # the constraint nodes, and the peak grid
        nodes += peak_samples(spec)
    what = f"{spec.n_terms} {spec.terms} terms per joint with {nodes} nodes"
    return budget.ritz(spec.boundary.n, spec.n_terms, nodes, what)


def _solve(spec, dyn, c0, T0, options, engine, t_start) -> ProgramResult:
    check_objective(spec)
    budget.check(memory_need(spec))
    n, m = spec.boundary.n, spec.n_terms
    c0 = np.zeros((n, m)) if c0 is None else np.asarray(c0, dtype=float).reshape(n, m)
    T0 = spec.T if T0 is None else float(T0)
    if spec.free_T and not spec.T_allowed(T0):
        raise InputError(f"starting time {T0} s is outside the allowed range of T")
    run_spec = spec if (spec.free_T or T0 == spec.T) else replace(spec, T=T0)
    if run_spec.objective == "time" and run_spec.quadrature != "gauss-legendre":
        # no integral: the rule only places the nodes that carry the limits (Romberg's levels
        # refine an integral's value, of which the least time has none)
        run_spec = replace(run_spec, quadrature="gauss-legendre")
    compiled = _use_compiled(run_spec, dyn, engine)
    NLP = CompiledNLP if compiled else MotionNLP
    iterations = outer = 0
    message = ""
    bounded = bool(_bound_list(run_spec))
    samples = peak_samples(run_spec) if (bounded or run_spec.objective == "peak") else 0

    if run_spec.objective == "peak":
        nodes = constraint_nodes(run_spec)
        nlp = NLP(run_spec, dyn, nodes, None)
        res = sumt.minimize(nlp, nlp.start(c0, T0), options)
        iterations, outer = res.newton_iterations, res.outer_iterations
        check = SolveStatus.EXCHANGE_NOT_SETTLED
        gap = math.nan  # the last exchange's peak gap (none when phase 1 met no interior point)
        for _ in range(PEAK_EXCHANGE_ROUNDS + 1):
            if res.status is SolveStatus.INFEASIBLE:
                break  # more nodes only add constraints to a problem phase 1 could not meet
            c, T, extra = nlp.split(res.x)

            def abs_torque(t, c=c, T=T):
                z = states(run_spec, c, T, t)
                return np.abs(dyn.torque(z[0], z[1], z[2]))

            _rows, times, values = local_maxima(abs_torque, T, samples)
            above = values > extra[0] * (1 + PEAK_EXCHANGE_RTOL)
            gap = (float(np.max(values)) - extra[0]) / max(abs(extra[0]), 1e-300)
            new = times[above]
            if bounded:
                new = np.concatenate([new, _bound_violations(run_spec, dyn, c, T, samples)])
            if not new.size:
                check = SolveStatus.CONVERGED
                break
            if _ == PEAK_EXCHANGE_ROUNDS:
                message = f"after {PEAK_EXCHANGE_ROUNDS} exchange rounds a peak still exceeds the bound"
                break
            nodes = np.unique(np.concatenate([nodes, new / T]))
            nlp = NLP(run_spec, dyn, nodes, None)
            # warm: the previous optimum is nearly optimal for the enlarged node set, so start
            # close to it on the barrier trajectory (small margin, small r)
            x0 = nlp.start(c, T, margin=1e-3)
            warm = replace(options or sumt.Options(), r0=1e-5 * float(x0[nlp.nv]) / (2 * len(nodes)))
            res = sumt.minimize(nlp, x0, warm)
            iterations += res.newton_iterations
            outer += res.outer_iterations
        rule_name = "chebyshev-lobatto" if run_spec.expansion().breakpoints() is None else "element-lobatto"
        extra_info = {"peak_gap": max(0.0, gap)} if math.isfinite(gap) else {}
    else:
        extra_info = {}
        romberg = run_spec.quadrature == "romberg"
        size = _romberg_level_at(run_spec, dyn, c0, T0) if romberg else auto_nodes(run_spec)
        if not romberg and not run_spec.nodes and run_spec.expansion().breakpoints() is not None:
            size = _presettled_size(run_spec, dyn, c0, T0, size, compiled)
        rule = _integral_rule(run_spec, size)
        extra_nodes = constraint_nodes(run_spec) if bounded else np.zeros(0)

        def build(rule, extra_nodes):
            if not extra_nodes.size:
                return NLP(run_spec, dyn, rule.s, rule.w)
            return NLP(
                run_spec,
                dyn,
                np.concatenate([rule.s, extra_nodes]),
                np.concatenate([rule.w, np.zeros(extra_nodes.size)]),
            )

        nlp = build(rule, extra_nodes)
        res = _minimize(nlp, nlp.start(c0, T0), options)
        iterations, outer = res.newton_iterations, res.outer_iterations
        # The appendix's Romberg refines per evaluation; here a rule is fixed during a solve (so
        # the objective is smooth) and the solve is repeated, warm, until the rule the optimum
        # needs is the one it used. Gauss-Legendre rules are checked by doubling: an automatic
        # rule grows until doubling no longer changes the value, a rule the user set is kept and
        # reported as not settled if doubling changes the value. Bounds are checked between
        # nodes; where one is exceeded, its times join the constraint nodes.
        check = SolveStatus.QUADRATURE_NOT_SETTLED
        for _ in range(max(RULE_ROUNDS, PEAK_EXCHANGE_ROUNDS) + 1):
            if res.status is SolveStatus.INFEASIBLE:
                break  # a finer rule or more nodes only add to a problem phase 1 could not meet
            c, T, _x = nlp.split(res.x)
            if romberg:
                needed = _romberg_level_at(run_spec, dyn, c, T)
            elif run_spec.objective == "time":  # no integral: only the bounds between nodes to check
                needed = size
            elif run_spec.objective == "abs":
                # |tau| has kinks: the node value is compared with the accurate integral instead
                accurate = objective_value(run_spec, dyn, c, T)
                needed = size if _settled(float(res.f), accurate, ABS_VALUE_RTOL) else 2 * size
            else:
                # the coarse value is the one just minimised (effort, energy: f on this very rule)
                coarse = float(res.f) if res.converged else _rule_value(run_spec, dyn, c, T, size, compiled)
                fine = _rule_value(run_spec, dyn, c, T, 2 * size, compiled)
                needed = size if _settled(coarse, fine, _rule_rtol(run_spec, T, fine)) else 2 * size
            new = _bound_violations(run_spec, dyn, c, T, samples) if bounded else np.zeros(0)
            if needed == size and not new.size:
                check = SolveStatus.CONVERGED
                break
            if needed != size and (run_spec.nodes or _ >= RULE_ROUNDS):
                message = f"the quadrature rule ({rule.name}) does not settle: doubling it changes the value"
                break
            if new.size and _ >= PEAK_EXCHANGE_ROUNDS:
                check = SolveStatus.EXCHANGE_NOT_SETTLED
                message = f"after {PEAK_EXCHANGE_ROUNDS} exchange rounds a bound is still exceeded between nodes"
                break
            size = needed
            rule = _integral_rule(run_spec, size)
            extra_nodes = np.unique(np.concatenate([extra_nodes, new / T]))
            nlp = build(rule, extra_nodes)
            res = _minimize(nlp, nlp.start(c, T), options, previous=res)
            iterations += res.newton_iterations
            outer += res.outer_iterations
        rule_name = rule.name

    c, T, extra = nlp.split(res.x)
    # effort and energy: exactly what was minimised, on the chosen rule; abs and peak: re-evaluated
    # (|tau| on panels split at its kinks, the peak between nodes)
    exact_value = run_spec.objective in ("effort", "energy", "electrical-energy", "time")
    if run_spec.objective == "peak":
        value = objective_value(run_spec, dyn, c, T)  # the accurate peak (objectives.peaks)
    else:
        value = float(res.f) if exact_value else objective_value(run_spec, dyn, c, T)
    status = res.status if not res.converged else check
    if res.status is SolveStatus.INFEASIBLE:  # in SI units (N m, rad, ...; s for T's own range)
        extra_info["least_violation"] = res.least_violation
    final_spec = run_spec if T == run_spec.T else replace(run_spec, T=T)
    return ProgramResult(
        spec=final_spec,
        status=status,
        objective_value=value,
        T=T,
        weights=c.copy(),
        iterations=iterations,
        outer_iterations=outer,
        solve_seconds=time.perf_counter() - t_start,
        start_T=T0,
        start_weights=c0,
        message="; ".join(x for x in (res.message, message) if x),
        extra={"nodes": len(nlp.s), "rule": rule_name, "engine": "compiled" if compiled else "python", **extra_info},
        dynamics=dyn,
    )


def _solve_auto_terms(
    spec: ProgramSpec,
    dyn: Dynamics,
    c0: np.ndarray | None,
    T0: float | None,
    options: sumt.Options | None,
    engine: str,
    t_start: float,
    log: Callable[[str], None] | None = None,
) -> ProgramResult:
    """``n_terms = "auto"``: solves with the family's growing term counts, each warm from the
    last, until the estimated error of the last optimum (:func:`_terms_error_estimate`) is at
    most ``spec.terms_rtol`` (see :func:`solve`)."""
    fam = FAMILIES[spec.terms]
    m = fam.first_terms
    T_first = spec.T if T0 is None else float(T0)
    c_start = None if c0 is None else fam.refined(np.atleast_2d(np.asarray(c0, dtype=float)), m)
    T_start = T_first
    history: list[dict] = []
    iterations = outer = 0
    violation = math.inf  # the least violation of the last count whose limits could not be met
    while True:
        r = solve(replace(spec, n_terms=m), dyn, c_start, T_start, options, engine)
        iterations += r.iterations
        outer += r.outer_iterations
        history.append({"n_terms": m, "objective_value": r.objective_value, "status": r.status.value})
        status, message = r.status, r.message
        if "least_violation" in r.extra:
            history[-1]["least_violation"] = r.extra["least_violation"]
        m_next = fam.next_terms(m)
        if _more_terms_may_meet_the_limits(r, violation) and m_next <= AUTO_TERMS_MAX:
            # the limits are not met in this space, but less badly than with fewer terms: a
            # finer space may meet them (the 2R task within torque limits at 0.45 s: 32 terms
            # 0.133 N m short, 64 terms 0.0147, 128 terms within them)
            violation = r.extra["least_violation"]
            if log is not None:
                log(
                    f"auto terms: {m} per joint cannot meet the limits (least violation {violation:.3g}); "
                    f"trying {m_next}, {time.perf_counter() - t_start:.1f} s so far"
                )
        else:
            if not r.converged:
                what = "meets no motion within the limits" if status is SolveStatus.INFEASIBLE else "did not converge"
                message = f"the solve with {m} terms {what}" + (f" ({r.message})" if r.message else "")
                break
            values = [h["objective_value"] for h in history if h["status"] == SolveStatus.CONVERGED.value]
            estimate = _terms_error_estimate(values)
            history[-1]["error_estimate"] = estimate
            if log is not None:
                said = "-" if estimate is None else f"{estimate:.1e}"
                log(
                    f"auto terms: {m} per joint, value {r.objective_value:.10g}, estimated relative error {said} "
                    f"(asked {spec.terms_rtol:g}), {time.perf_counter() - t_start:.1f} s so far"
                )
            if estimate is not None and estimate <= spec.terms_rtol:
                break
            if m_next > AUTO_TERMS_MAX:
                status = SolveStatus.MAX_ITERATIONS
                message = f"the optimum does not settle to {spec.terms_rtol:g} within {AUTO_TERMS_MAX} terms"
                break
        c_start = fam.refined(r.weights, m_next)
        T_start = _next_T_start(spec, r.T, T_start)
        m = m_next
    return replace(
        r,
        status=status,
        message=message,
        iterations=iterations,
        outer_iterations=outer,
        solve_seconds=time.perf_counter() - t_start,
        start_T=T_first,
        start_weights=np.zeros((spec.boundary.n, 0)) if c0 is None else np.asarray(c0, dtype=float),
        extra={
            **r.extra,
            "auto_terms": True,
            "terms_rtol": spec.terms_rtol,
            "terms_error_estimate": history[-1].get("error_estimate"),
            "terms_history": history,
        },
    )


def _next_T_start(spec: ProgramSpec, T: float, previous: float) -> float:
    """The next term count's starting T: the last solve's (free T), where it is inside the allowed
    range (phase 1's least violation may lie past T_max), else the last start."""
    return T if spec.free_T and spec.T_allowed(T) else previous


VIOLATION_SHRINK = 0.5  # auto terms go on past counts that cannot meet the limits while this falls so


def _more_terms_may_meet_the_limits(r: ProgramResult, previous: float) -> bool:
    """Whether an automatic term count should grow past ``r``, a solve whose limits phase 1 could
    not meet: its least violation is positive and at most :data:`VIOLATION_SHRINK` of the last
    count's (``previous``, inf at the first). A problem no motion solves (a T too short for its
    limits) keeps a violation that stops falling, so it ends after a few counts, not at the
    largest."""
    v = r.extra.get("least_violation", math.nan)
    return r.status is SolveStatus.INFEASIBLE and 0.0 < v <= VIOLATION_SHRINK * previous


TERMS_RATIO_MAX = 0.25  # the changes must shrink this much per doubling to be extrapolated


def _terms_error_estimate(values: Sequence[float]) -> float | None:
    """The relative error of the last optimum of a term-doubling sequence, estimated from the
    changes between levels: the last change (an upper bound where each doubling at least halves
    the error), or, when the last two changes shrink by a ratio rho <= TERMS_RATIO_MAX (the
    sequence converges geometrically), that change extrapolated: ``d rho / (1 - rho)``. None
    with one level. Round-off (1e-13) counts as settled."""
    if len(values) < 2:
        return None
    f = values[-1]
    scale = max(abs(f), 1e-300)
    d2 = abs(values[-1] - values[-2])
    if d2 <= 1e-13 * (1.0 + abs(f)):
        return 0.0
    estimate = d2 / scale
    if len(values) >= 3:
        d1 = abs(values[-2] - values[-3])
        rho = d2 / d1 if d1 > 0 else math.inf
        if rho <= TERMS_RATIO_MAX:
            estimate = min(estimate, d2 * rho / (1.0 - rho) / scale)
    return estimate


def solve_multistart(
    spec: ProgramSpec,
    dyn: Dynamics,
    T_starts: Sequence[float],
    options: sumt.Options | None = None,
    log: Callable[[str], None] | None = None,
) -> list[ProgramResult]:
    """Free-T solves from each starting time (weights start at 0), as Tables III, VI, VIII."""
    if not spec.free_T:
        raise ValueError("multi-start over T needs a spec with free_T")
    return [solve(spec, dyn, None, T0, options, log=log) for T0 in T_starts]


@dataclass
class LocalMinimum:
    """A distinct optimum found by :func:`find_local_minima`, with every start that reached it."""

    result: ProgramResult  # the best of the runs that reached it
    starts: list[tuple[float, str]]  # (starting T, "zeros" or "random k")

    @property
    def T(self) -> float:
        return self.result.T

    @property
    def objective_value(self) -> float:
        return self.result.objective_value


def default_T_starts(spec: ProgramSpec, count: int = 8) -> np.ndarray:
    """A spread of starting times: geometric from T/4 to 4T, inside the allowed range."""
    lo = max(spec.T / 4.0, spec.T_min * 1.01 if spec.T_min > 0 else 0.0)
    hi = 4.0 * spec.T if spec.T_max is None else min(4.0 * spec.T, spec.T_max * 0.99)
    return np.geomspace(lo, hi, count)


def find_local_minima(
    spec: ProgramSpec,
    dyn: Dynamics,
    T_starts: Sequence[float] | None = None,
    random_starts: int = 2,
    seed: int = 0,
    options: sumt.Options | None = None,
) -> list[LocalMinimum]:
    """Systematic multi-start for free T: every starting time with zero weights and with
    ``random_starts`` random weight vectors, the converged optima merged when T and the
    objective agree to 1e-4 and 1e-6 (relative). Sorted by objective."""
    if not spec.free_T:
        raise ValueError("find_local_minima needs a spec with free_T")
    Ts = default_T_starts(spec) if T_starts is None else np.asarray(T_starts, dtype=float)
    rng = np.random.default_rng(seed)
    # with automatic terms the random starts have the first count of the sequence (the solve
    # carries them on to the counts it tries)
    m = FAMILIES[spec.terms].first_terms if spec.auto_terms else spec.n_terms
    n = spec.boundary.n
    start_spec = replace(spec, n_terms=m) if spec.auto_terms else spec
    # random weights of a size that moves each joint by up to ~0.3 rad (or 0.3 m) per term
    probe = np.max(np.abs(start_spec.expansion().term_basis(np.linspace(0.0, 1.0, 41), spec.T).value[0]), axis=1)
    amplitude = 0.3 / np.maximum(probe, 1e-12) if m else np.zeros(0)
    minima: list[LocalMinimum] = []
    for T0 in Ts:
        starts = [("zeros", np.zeros((n, m)))] + [
            (f"random {k + 1}", rng.uniform(-1, 1, (n, m)) * amplitude / max(m, 1)) for k in range(random_starts)
        ]
        for kind, c0 in starts:
            r = solve(spec, dyn, c0, float(T0), options)
            if not r.converged:
                continue
            for lm in minima:
                if abs(lm.T - r.T) <= 1e-4 * lm.T and abs(lm.objective_value - r.objective_value) <= 1e-6 * abs(
                    lm.objective_value
                ):
                    lm.starts.append((float(T0), kind))
                    if r.objective_value < lm.result.objective_value:
                        lm.result = r
                    break
            else:
                minima.append(LocalMinimum(result=r, starts=[(float(T0), kind)]))
    return sorted(minima, key=lambda lm: lm.objective_value)


def best(results: Sequence[ProgramResult]) -> ProgramResult:
    """The converged result of least objective (or the least of all if none converged)."""
    pool = [r for r in results if r.converged] or list(results)
    return min(pool, key=lambda r: r.objective_value)


def solve_term_sequence(
    spec: ProgramSpec,
    dyn: Dynamics,
    max_terms: int,
    warm_start: bool = True,
    options: sumt.Options | None = None,
) -> list[ProgramResult]:
    """Solves with 0, 1, ..., max_terms terms (Eq. 12; Tables I, VII, IX).

    With ``warm_start`` each solve starts from the previous one's weights and T, the new term's
    weights at 0 (as Table IX's starting points); otherwise every solve starts from zero
    weights (as Tables I and VII).
    """
    out: list[ProgramResult] = []
    prev = None
    for m in range(max_terms + 1):
        s = replace(spec, n_terms=m)
        c0 = np.zeros((spec.boundary.n, m))
        T0 = spec.T
        if warm_start and prev is not None:
            c0[:, : prev.weights.shape[1]] = prev.weights
            T0 = prev.T
        prev = solve(s, dyn, c0, T0, options)
        out.append(prev)
    return out
