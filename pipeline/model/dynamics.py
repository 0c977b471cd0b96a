"""Inverse dynamics of an arm along sampled joint states, with exact derivatives for the solvers.

Every back end has one interface (:class:`Dynamics`): torques and, for the solvers, their first
and second derivatives with respect to the joint state ``z = (q, qd, qdd)``. Back ends are chosen
by name (a task file's ``dynamics``) from a registry:

* ``"rnea"`` (default): the model's recursive Newton-Euler inverse dynamics with its passive
  forces, generated symbolically from the compiled model (:mod:`pipeline.model.rnea`) and
  compiled to C with exact derivatives (:mod:`pipeline.model.kernels`); any arm of hinges and
  slides;
* ``"mujoco"``: MuJoCo's own ``mj_inverse``, first derivatives by differences (slow; a reference);
* plug-ins registered with :func:`register_dynamics`, or installed under the entry-point group
  ``pipeline.dynamics`` (the thesis's analytic equations are one: ``"analytic"``).

Array conventions: joint first. ``q``, ``qd``, ``qdd`` have shape ``(n, N)`` (N samples);
torques ``(n, N)``; first derivatives ``D[i, d, l, k] = d tau_i(t_k) / d z_{d,l}(t_k)`` with
``d`` the derivative order (0: q, 1: qd, 2: qdd), shape ``(n, 3, n, N)``; second derivatives
``H[i, d, l, e, m, k]``, shape ``(n, 3, n, 3, n, N)``, which the solver uses contracted with
weights ``lam[i, k]`` as ``curvature(q, qd, qdd, lam)``, shape ``(3, n, 3, n, N)``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from importlib import metadata
from typing import Protocol

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model import friction
from pipeline.model.robot import Robot

# Real central step for second derivatives from exact first ones (truncation error ~1e-10 relative).
SECOND_STEP = 1e-5


class Dynamics(Protocol):
    """Inverse dynamics of an arm along sampled joint states."""

    n: int
    name: str

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray: ...

    def jacobian(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def curvature(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, lam: np.ndarray) -> np.ndarray: ...


def as_samples(n: int, *arrays: np.ndarray) -> list[np.ndarray]:
    """Joint arrays as ``(n, N)`` float arrays (a 1-D array is one sample)."""
    out = []
    for a in arrays:
        a = np.asarray(a, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[0] != n:
            raise ValueError(f"joint arrays must have shape ({n}, N), got {a.shape}")
        out.append(a)
    return out


def hessian_from_jacobian(
    jac: Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
) -> np.ndarray:
    """Second derivatives by central differences of exact first derivatives, one batched call.

    Torque is linear in qdd for any rigid-body system, so only the q and qd directions are
    differenced; the qdd-qdd block is exactly zero. The result is symmetrised.
    """
    n, N = q.shape
    dirs = 2 * n  # perturb q_l and qd_l
    z = np.stack([q, qd, qdd])  # (3, n, N)
    steps = SECOND_STEP * np.maximum(1.0, np.abs(z[:2]))  # (2, n, N)
    batch = np.repeat(z[:, :, None, :], 2 * dirs, axis=2)  # (3, n, 2*dirs, N)
    for b in range(dirs):
        order, joint = divmod(b, n)
        batch[order, joint, 2 * b] += steps[order, joint]
        batch[order, joint, 2 * b + 1] -= steps[order, joint]
    flat = batch.reshape(3, n, 2 * dirs * N)
    _, Db = jac(flat[0], flat[1], flat[2])
    Db = Db.reshape(n, 3, n, 2 * dirs, N)
    H = np.zeros((n, 3, n, 3, n, N))
    for b in range(dirs):
        order, joint = divmod(b, n)
        H[:, :, :, order, joint, :] = (Db[..., 2 * b, :] - Db[..., 2 * b + 1, :]) / (2 * steps[order, joint])
    # the qdd columns were not differenced: fill them from the qdd rows (d2 tau/dqdd dq = dM/dq)
    H[:, :2, :, 2] = H[:, 2, :, :2].transpose(0, 2, 3, 1, 4)
    return 0.5 * (H + H.transpose(0, 3, 4, 1, 2, 5))


_KERNELS: dict[str, object] = {}  # compiled kernels per key (a hash of what they compute)


class CompiledDynamics:
    """Dynamics from a symbolic torque function through compiled kernels with exact derivatives.

    ``torque_fn(q, qd, qdd)`` maps three lists of n CasADi scalars to n torque expressions;
    ``key`` identifies what it computes (kernels are built once per key and process, and the
    compiled library is cached on disk by its source).
    """

    def __init__(
        self,
        name: str,
        n: int,
        key: str,
        torque_fn: Callable[[list, list, list], object],
        coulomb: np.ndarray | None = None,
        label: str | None = None,
    ):
        self.name = name
        self.n = n
        self.key = key
        self.label = label  # the model file, for the first compile's notice
        self._torque_fn = torque_fn
        # the joints' dry friction f_c (N m; N), whose smooth sgn the torques include: the
        # quadrature refines where a joint with friction reverses (pipeline.solvers.settling)
        self.coulomb = np.zeros(n) if coulomb is None else np.asarray(coulomb, dtype=float)

    @property
    def kernels(self):
        if self.key not in _KERNELS:
            from pipeline.model.kernels import Kernels

            _KERNELS[self.key] = Kernels(self.key, self.n, self._torque_fn, label=self.label)
        return _KERNELS[self.key]

    @property
    def backend(self) -> str:
        """Which implementation runs: ``"c"`` (compiled) or ``"casadi-vm"`` (no C compiler)."""
        return self.kernels.backend

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        shape = np.shape(q)
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        return self.kernels.torque(q, qd, qdd).reshape(shape)

    def jacobian(self, q, qd, qdd):
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        return self.kernels.jacobian(q, qd, qdd)

    def curvature(self, q, qd, qdd, lam):
        """``sum_i lam_i d2 tau_i / dz dz`` per sample, shape ``(3, n, 3, n, N)``."""
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        return self.kernels.curvature(q, qd, qdd, np.asarray(lam, dtype=float).reshape(self.n, -1))


def rnea_dynamics(robot: Robot) -> CompiledDynamics:
    """The model's symbolic RNEA with its passive forces, compiled (any arm of hinges and slides).

    Raises:
        InputError: the model has forces the symbolic dynamics do not model.
    """
    import casadi as ca

    from pipeline.model import rnea

    fn = rnea.inverse_dynamics(robot)
    key = f"rnea-{rnea.model_fingerprint(robot)[:16]}"

    def torque(q, qd, qdd):
        return ca.vertsplit(fn(ca.vertcat(*q), ca.vertcat(*qd), ca.vertcat(*qdd)))

    return CompiledDynamics("rnea (compiled)", robot.n, key, torque, friction.coulomb(robot.model), robot.path.name)


def unconstrained_copy(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` with its constraints off (joint limits, contacts, equalities, friction
    loss): the rigid-body dynamics with the passive forces, which is what a motion program's
    torque is. A joint range still matters, as a limit the motion is checked against."""
    m = copy.copy(model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return m


class MujocoDynamics:
    """MuJoCo's recursive Newton-Euler inverse dynamics (``mj_inverse``) for any arm, on the
    model without its constraint forces (:func:`unconstrained_copy`), plus the joints' dry
    friction as the smooth Coulomb torque of :mod:`pipeline.model.friction` (MuJoCo's own is a
    constraint force, which the copy leaves out)."""

    name = "mujoco"

    def __init__(self, robot: Robot):
        self.robot = robot
        self.n = robot.n
        self._m = unconstrained_copy(robot.model)
        self._d = mujoco.MjData(self._m)  # private data: never disturbs a simulation
        self._M = np.zeros((self._m.nv, self._m.nv))
        self.coulomb = friction.coulomb(robot.model)
        self._coulomb = self.coulomb[:, None]

    def torque(self, q, qd, qdd):
        shape = np.shape(q)
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        m, d = self._m, self._d
        tau = np.empty_like(q)
        for k in range(q.shape[1]):
            d.qpos[:] = q[:, k]
            d.qvel[:] = qd[:, k]
            d.qacc[:] = qdd[:, k]
            mujoco.mj_inverse(m, d)
            tau[:, k] = d.qfrc_inverse
        if np.any(self._coulomb):
            tau += friction.torque(self._coulomb, qd)
        return tau.reshape(shape)

    def jacobian(self, q, qd, qdd):
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        n, N = q.shape
        m, d = self._m, self._d
        D = np.empty((n, 3, n, N))
        for k in range(N):
            d.qpos[:] = q[:, k]
            d.qvel[:] = qd[:, k]
            d.qacc[:] = qdd[:, k]
            mujoco.mj_inverse(m, d)
            mujoco.mj_fullM(m, d, self._M)
            D[:, 2, :, k] = self._M  # d tau / d qdd = M(q), exact
        tau = self.torque(q, qd, qdd)
        # q and qd by central differences (error ~1e-10 relative at this step)
        for order, base in ((0, q), (1, qd)):
            h = 1e-6 * np.maximum(1.0, np.abs(base))
            for j in range(n):
                plus = [q.copy(), qd.copy(), qdd]
                minus = [q.copy(), qd.copy(), qdd]
                plus[order][j] += h[j]
                minus[order][j] -= h[j]
                D[:, order, j, :] = (self.torque(*plus) - self.torque(*minus)) / (2 * h[j])
        return tau, D

    def hessian(self, q, qd, qdd):
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        tau, D = self.jacobian(q, qd, qdd)
        return tau, D, hessian_from_jacobian(self.jacobian, q, qd, qdd)

    def curvature(self, q, qd, qdd, lam):
        _, _, H = self.hessian(q, qd, qdd)
        return np.einsum("ik,idlemk->dlemk", np.asarray(lam, dtype=float).reshape(self.n, -1), H)


# ---------------------------------------------------------------------------------------------
# The registry of back ends
# ---------------------------------------------------------------------------------------------

DynamicsFactory = Callable[[Robot], Dynamics]
ENTRY_POINT_GROUP = "pipeline.dynamics"
DEFAULT_DYNAMICS = "rnea"
_BACKENDS: dict[str, DynamicsFactory] = {"rnea": rnea_dynamics, "mujoco": MujocoDynamics}


def register_dynamics(name: str, factory: DynamicsFactory) -> None:
    """Make a back end available by name (task files' ``dynamics``, ``--dynamics``)."""
    _BACKENDS[name] = factory


def _load_plugins() -> None:
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _BACKENDS:
            _BACKENDS[ep.name] = ep.load()


def dynamics_names() -> list[str]:
    """Every back end available, registered or installed."""
    _load_plugins()
    return list(_BACKENDS)


def make_dynamics(robot: Robot, kind: str) -> Dynamics:
    """The back end ``kind`` for ``robot`` (see the module docstring).

    Raises:
        InputError: an unknown name, or a back end that refuses this model.
    """
    if kind not in _BACKENDS:
        _load_plugins()
    if kind not in _BACKENDS:
        raise InputError(f"unknown dynamics {kind!r}: expected one of {', '.join(dynamics_names())}")
    return _BACKENDS[kind](robot)
