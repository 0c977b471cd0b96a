"""Integral objectives: ``int_0^T sum_i phi(tau_i, q_i, qd_i, qdd_i) dt`` (thesis Eqs. 3, 4, 6 and the
drives' electrical energy), as ``T sum_k W_k sum_i phi_ik`` on the quadrature nodes.

An :class:`Integrand` is per joint: each joint's ``phi`` reads that joint's torque and states
only, so its second derivatives are per-joint blocks over the four channels (the Hessian is then
a few matrix products, and the compiled stage can carry it). :class:`Expression` derives the
derivatives of any such integrand written with plain arithmetic by CasADi's AD, so a new integral
objective is one line.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.problem.terms import (
    CHANNELS,
    CollocationPart,
    Curvature,
    NodeMotion,
    Part,
    StatesFn,
    Term,
    sum_rows,
    weighted_product,
)

Pair = tuple[int, int]  # two channels (a <= b) of a second derivative


@dataclass
class Local:
    """An integrand at the nodes: ``phi`` ``(n, N)``; ``d1`` channel -> ``d phi / d y^a`` ``(n, N)``
    (nonzero channels only); ``d2`` ``(a, b)`` with ``a <= b`` -> ``d2 phi / dy^a dy^b``."""

    phi: np.ndarray
    d1: dict[int, np.ndarray]
    d2: dict[Pair, np.ndarray]


class Integrand:
    """``phi`` per joint and node, with its derivatives (see :class:`Local`)."""

    channels: tuple[int, ...] = (0,)  # the channels phi reads

    def local(self, tau: np.ndarray, z: np.ndarray, order: int) -> Local:
        raise NotImplementedError

    def symbolic(self, tau, q, qd, qdd):
        """``phi`` per joint of CasADi symbols (column vectors): the collocation form."""
        raise NotImplementedError

    def key(self) -> tuple:
        return (type(self).__name__,)

    def smoothing_bound(self, T: float) -> float:
        """An upper bound on what a smoothing of a kink of ``phi`` adds to the integral of any
        motion of duration T (0: none): a rule need not resolve the integral much finer."""
        return 0.0


class SquaredTorque(Integrand):
    """``tau^2`` (objective 1, Eq. 3): a sum of squares, whose Gauss-Newton matrix needs no
    curvature of the torques."""

    def local(self, tau, z, order):
        ones = np.full_like(tau, 2.0)
        return Local(tau * tau, {0: 2.0 * tau} if order else {}, {(0, 0): ones} if order > 1 else {})

    def symbolic(self, tau, q, qd, qdd):
        return tau * tau


class MechanicalPower(Integrand):
    """``tau qd`` (objective 4, Eq. 6)."""

    channels = (0, 2)

    def local(self, tau, z, order):
        qd = z[1]
        d1 = {0: qd, 2: tau} if order else {}
        return Local(tau * qd, d1, {(0, 2): np.ones_like(tau)} if order > 1 else {})

    def symbolic(self, tau, q, qd, qdd):
        return tau * qd


class ElectricalPower(Integrand):
    """The drives' electrical power (:meth:`pipeline.problem.actuators.Drives.power`)."""

    channels = (0, 2)

    def __init__(self, drives):
        self.drives = drives

    def local(self, tau, z, order):
        d = self.drives.power_derivatives(tau, z[1])
        return Local(
            d["P"],
            {0: d["P_tau"], 2: d["P_qd"]},
            {(0, 0): d["P_tau_tau"], (0, 2): d["P_tau_qd"], (2, 2): d["P_qd_qd"]},
        )

    def symbolic(self, tau, q, qd, qdd):
        import casadi as ca

        return self.drives.power(tau, qd, ca)

    def key(self) -> tuple:
        return ("electrical", repr(self.drives.to_dict()))

    def smoothing_bound(self, T: float) -> float:
        return self.drives.smoothing_bound(T)


class Expression(Integrand):
    """An integrand from a function ``phi(tau, q, qd, qdd)`` of one joint's values written with
    plain arithmetic (``+ - * / **``, or ``casadi``'s functions): its derivatives come from
    CasADi's AD, evaluated over every joint and node at once."""

    channels = (0, 1, 2, 3)

    def __init__(self, name: str, phi: Callable[[Any, Any, Any, Any], Any]):
        import casadi as ca

        self.name = name
        self.phi = phi
        y = ca.SX.sym("y", 4)
        value = phi(y[0], y[1], y[2], y[3])
        grad = ca.gradient(value, y)
        hess = ca.hessian(value, y)[0]
        self._fn = ca.Function(name, [y], [value, grad, ca.densify(hess)])
        self._maps: dict[int, Any] = {}

    def local(self, tau, z, order):
        n, N = tau.shape
        Y = np.stack([tau, z[0], z[1], z[2]]).reshape(4, n * N)
        f = self._maps.get(n * N)
        if f is None:
            f = self._maps[n * N] = self._fn.map(n * N)
        value, grad, hess = (np.asarray(a) for a in f(Y))
        grad = grad.reshape(4, n, N)
        hess = hess.reshape(4, n * N, 4).transpose(0, 2, 1).reshape(4, 4, n, N)
        d1 = {a: grad[a] for a in range(4) if np.any(grad[a])} if order else {}
        d2 = {(a, b): hess[a, b] for a in range(4) for b in range(a, 4) if np.any(hess[a, b])} if order > 1 else {}
        return Local(value.reshape(n, N), d1, d2)

    def symbolic(self, tau, q, qd, qdd):
        return self.phi(tau, q, qd, qdd)

    def key(self) -> tuple:
        return ("expression", self.name, id(self.phi))


class Integral(Term):
    """``f = T sum_k W_k sum_i phi_ik`` over the quadrature nodes: an integral objective.

    ``gauss_newton``: the Hessian leaves out the torques' own curvature (for a sum of squares,
    Gauss-Newton steps: no second derivatives of the torques, a few more but cheaper iterations);
    ``"hybrid"``: it offers that curvature apart (:attr:`Curvature.lam_objective`), for a Newton
    step that takes it where the Hessian with it is positive definite, as the compiled stage's
    ``exact = 2`` does.
    ``kernel``: the compiled stage's kernel of this integrand, if it has one.
    """

    objective = True
    integral = True
    rule_check = "double"

    def __init__(self, name: str, integrand: Integrand, gauss_newton: bool | str = False, kernel: str | None = None):
        self.name = name
        self.integrand = integrand
        self.gauss_newton = gauss_newton
        self.kernel = kernel

    def smoothing_bound(self, T: float) -> float:
        return self.integrand.smoothing_bound(T)

    def pointwise(self, z: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``sum_i phi`` at each sample: ``(N,)``."""
        return np.sum(self.integrand.local(tau, z, 0).phi, axis=0)

    def evaluate(self, motion: NodeMotion, e: np.ndarray, offset: int, order: int) -> Part:
        w, T, iT = motion.w, motion.T, motion.iT
        loc = self.integrand.local(motion.tau, motion.z, order)
        S = float(np.sum(w * np.sum(loc.phi, axis=0)))
        part = Part(f=T * S)
        if order < 1:
            return part
        dS = np.zeros(motion.nv)
        for a, d in loc.d1.items():
            dS += sum_rows(motion, w * d, a)
        df = np.zeros(motion.nx)
        df[: motion.nv] = T * dS
        if iT is not None:
            df[iT] += S
        part.df = df
        if order < 2:
            return part

        def curvature(sigma: float, mu: np.ndarray) -> Curvature:
            H = np.zeros((motion.nx, motion.nx))
            core = np.zeros((motion.nv, motion.nv))
            for (a, b), d2 in loc.d2.items():
                block = weighted_product(motion, w * d2, a, b)
                core += block if a == b else block + block.T
            H[: motion.nv, : motion.nv] = sigma * T * core
            if iT is not None:
                H[iT, : motion.nv] += sigma * dS
                H[: motion.nv, iT] += sigma * dS
            lam = own = None
            if 0 in loc.d1 and self.gauss_newton == "hybrid":
                own = sigma * T * w * loc.d1[0]
            elif 0 in loc.d1 and not self.gauss_newton:
                lam = sigma * T * w * loc.d1[0]
            mu_z = None
            if any(a > 0 for a in loc.d1):
                mu_z = np.zeros((3, *motion.tau.shape))
                for a, d in loc.d1.items():
                    if a > 0:
                        mu_z[a - 1] = sigma * T * w * d
            return Curvature(H=H, lam=lam, mu_z=mu_z, lam_objective=own)

        part.curvature = curvature
        return part

    def value(self, states: StatesFn, dyn, T: float, edges: np.ndarray, nodes: int) -> float:
        from pipeline.problem.evaluation import panel_rule

        t, wt = panel_rule(np.asarray(edges, dtype=float), nodes)
        z = states(t)
        tau = dyn.torque(z[0], z[1], z[2])
        return float(self.pointwise(z, tau) @ wt)

    def collocation_key(self) -> tuple:
        return (self.name, *self.integrand.key())

    def collocation(self, col) -> CollocationPart:
        import casadi as ca

        values = col.pointwise(lambda tau, q, qd, qdd: ca.sum1(self.integrand.symbolic(tau, q, qd, qdd)), self.name)
        return CollocationPart(objective=col.T * ca.sum2(col.w * values))


class Energy(Integral):
    """Objective 4 (Eq. 6), ``int tau . qd dt``. In collocation it is the work-energy identity
    ``E(T) - E(0) + int P_damping dt`` (exact for every motion; Simpson's rule on ``tau . qd``
    itself is not bounded below on a mesh: IPOPT drives its quadrature error to -1e22)."""

    def __init__(self):
        super().__init__("energy", MechanicalPower(), kernel="energy")

    def collocation(self, col) -> CollocationPart:
        import casadi as ca

        energy = col.functions["energy"]
        J = energy(col.Q[:, -1], col.V[:, -1], col.T) - energy(col.Q[:, 0], col.V[:, 0], col.T)
        J += col.T * ca.sum2(col.w * col.functions["dissipation"].map(col.M)(col.V, col.T))
        return CollocationPart(objective=J)


def effort(gauss_newton: bool | str = False) -> Integral:
    """Objective 1 (Eq. 3): ``int sum_i tau_i^2 dt``."""
    return Integral("effort", SquaredTorque(), gauss_newton=gauss_newton, kernel="effort")


def electrical_energy(drives) -> Integral:
    """The drives' electrical energy ``int sum_i P_i dt`` (copper losses and mechanical power)."""
    return Integral("electrical-energy", ElectricalPower(drives))


__all__ = [
    "CHANNELS",
    "ElectricalPower",
    "Energy",
    "Expression",
    "Integral",
    "Integrand",
    "Local",
    "MechanicalPower",
    "SquaredTorque",
    "effort",
    "electrical_energy",
]
