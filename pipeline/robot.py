"""Compiling an MJCF arm: joints, the analytic equations' parameters, and inverse dynamics.

A :class:`Robot` wraps a ``dm_control.mujoco.Physics`` (named access, simulator warnings as
errors) built from one MJCF file. Two inverse-dynamics back ends share one interface
(:class:`Dynamics`): MuJoCo's ``mj_inverse`` for any arm of hinge and slide joints, and the
thesis's Eqs. 8-9 / 10-12 for the two- and three-axis arms, with their parameters read from the
compiled model. Each returns torques and, for the solver, their first and second derivatives
with respect to the joint state ``z = (q, qd, qdd)``.

Array conventions: joint first. ``q``, ``qd``, ``qdd`` have shape ``(n, N)`` (N samples);
torques ``(n, N)``; first derivatives ``D[i, d, l, k] = d tau_i(t_k) / d z_{d,l}(t_k)`` with
``d`` the derivative order (0: q, 1: qd, 2: qdd), shape ``(n, 3, n, N)``; second derivatives
``H[i, d, l, e, m, k]``, shape ``(n, 3, n, 3, n, N)``, which the solver uses contracted with
weights ``lam[i, k]`` as ``curvature(q, qd, qdd, lam)``, shape ``(3, n, 3, n, N)``.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")  # no display is needed to compute dynamics

import mujoco
from dm_control import mujoco as dm_mujoco

from pipeline import equations
from pipeline.errors import InputError

JOINT_KINDS = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}
END_EFFECTOR_SITE = "end_effector"  # the site the standard motion and the logs follow

# Complex step for first derivatives (exact to round-off); real central step on top of it for
# second derivatives (truncation error ~1e-10 relative).
_COMPLEX_STEP = 1e-30
_SECOND_STEP = 1e-5


@dataclass
class Robot:
    """A compiled MJCF arm. Joint order is the MJCF order; angles in radians, slides in metres."""

    path: Path
    physics: dm_mujoco.Physics
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    site: str | None

    @property
    def model(self) -> mujoco.MjModel:
        return self.physics.model.ptr

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data.ptr

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def name(self) -> str:
        return self.model.names[: self.model.names.index(b"\0")].decode() or self.path.stem


def load_robot(path: str | Path) -> Robot:
    """Compile an MJCF file into a :class:`Robot`; refuse what the pipeline cannot model.

    Raises:
        InputError: the file is missing or does not compile, or it has a joint that is not a
            hinge or a slide, or no joint at all.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: model file does not exist")
    try:
        physics = dm_mujoco.Physics.from_xml_path(str(path))
    except Exception as exc:  # mujoco raises ValueError; dm_control may wrap it
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: MJCF does not compile: {first}") from None
    m = physics.model.ptr
    if m.njnt == 0:
        raise InputError(f"{path}: the model has no joints")
    names, kinds = [], []
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        kind = JOINT_KINDS.get(int(m.jnt_type[j]))
        if kind is None:
            jtype = mujoco.mjtJoint(int(m.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise InputError(
                f"{path}: joint '{name}' is a {jtype} joint; only hinge and slide joints "
                "(revolute and prismatic pairs) are supported"
            )
        names.append(name)
        kinds.append(kind)
    site = None
    if m.nsite:
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, END_EFFECTOR_SITE)
        site = END_EFFECTOR_SITE if sid >= 0 else mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite - 1)
    return Robot(path=path, physics=physics, joint_names=tuple(names), joint_kinds=tuple(kinds), site=site)


def state_scale(robot: Robot) -> np.ndarray:
    """Conversion of task-file units to SI per joint: degrees to radians for hinges, 1 for slides."""
    return np.array([np.pi / 180.0 if k == "hinge" else 1.0 for k in robot.joint_kinds])


# ---------------------------------------------------------------------------------------------
# Inverse dynamics
# ---------------------------------------------------------------------------------------------


class Dynamics(Protocol):
    """Inverse dynamics of an arm along sampled joint states."""

    n: int
    name: str

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray: ...

    def jacobian(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def curvature(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, lam: np.ndarray) -> np.ndarray: ...


def _as_samples(n: int, *arrays: np.ndarray) -> list[np.ndarray]:
    out = []
    for a in arrays:
        a = np.asarray(a, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[0] != n:
            raise ValueError(f"joint arrays must have shape ({n}, N), got {a.shape}")
        out.append(a)
    return out


def _hessian_from_jacobian(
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
    steps = _SECOND_STEP * np.maximum(1.0, np.abs(z[:2]))  # (2, n, N)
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


_KERNELS: dict[tuple, object] = {}  # compiled kernels per (equations, parameters)


class AnalyticDynamics:
    """The thesis's equations (:mod:`pipeline.equations`) and their exact derivatives.

    Two implementations of the same lines: compiled kernels (:mod:`pipeline.compiled`: CasADi's
    AD of the equations, built into C), used by the solver; and NumPy with complex-step
    differentiation (``reference_*``), an independent check the tests compare them with.
    """

    def __init__(self, fn: Callable, params: object, name: str, n: int):
        self.fn = fn
        self.params = params
        self.name = name
        self.n = n

    @property
    def kernels(self):
        key = (self.fn.__qualname__, self.params)
        if key not in _KERNELS:
            from pipeline.compiled import Kernels

            name = f"{self.fn.__name__}-{hashlib.sha256(repr(self.params).encode()).hexdigest()[:8]}"
            _KERNELS[key] = Kernels(name, self.n, lambda q, qd, qdd: self.fn(self.params, q, qd, qdd))
        return _KERNELS[key]

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        shape = np.shape(q)
        if np.iscomplexobj(q) or np.iscomplexobj(qd) or np.iscomplexobj(qdd):
            return self.reference_torque(q, qd, qdd)
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        return self.kernels.torque(q, qd, qdd).reshape(shape)

    def jacobian(self, q, qd, qdd):
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        return self.kernels.jacobian(q, qd, qdd)

    def curvature(self, q, qd, qdd, lam):
        """``sum_i lam_i d2 tau_i / dz dz`` per sample, shape ``(3, n, 3, n, N)``."""
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        return self.kernels.curvature(q, qd, qdd, np.asarray(lam, dtype=float).reshape(self.n, -1))

    def reference_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self.fn(self.params, np.asarray(q), np.asarray(qd), np.asarray(qdd))

    def reference_jacobian(self, q, qd, qdd):
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        n, N = q.shape
        z = np.stack([q, qd, qdd]).astype(complex)  # (3, n, N)
        batch = np.repeat(z[:, :, None, :], 3 * n + 1, axis=2)  # last slot: unperturbed
        for b in range(3 * n):
            order, joint = divmod(b, n)
            batch[order, joint, b] += 1j * _COMPLEX_STEP
        tau = self.fn(self.params, batch[0], batch[1], batch[2])  # (n, 3n+1, N)
        D = (tau[:, : 3 * n].imag / _COMPLEX_STEP).reshape(n, 3, n, N)
        return tau[:, -1].real, D

    def hessian(self, q, qd, qdd):
        """Full second derivatives (reference: differences of the complex-step Jacobian)."""
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        tau, D = self.reference_jacobian(q, qd, qdd)
        return tau, D, _hessian_from_jacobian(self.reference_jacobian, q, qd, qdd)


class MujocoDynamics:
    """MuJoCo's recursive Newton-Euler inverse dynamics (``mj_inverse``) for any arm."""

    name = "mujoco"

    def __init__(self, robot: Robot):
        self.robot = robot
        self.n = robot.n
        self._m = robot.model
        self._d = mujoco.MjData(self._m)  # private data: never disturbs a simulation
        self._M = np.zeros((self._m.nv, self._m.nv))

    def torque(self, q, qd, qdd):
        shape = np.shape(q)
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        m, d = self._m, self._d
        tau = np.empty_like(q)
        for k in range(q.shape[1]):
            d.qpos[:] = q[:, k]
            d.qvel[:] = qd[:, k]
            d.qacc[:] = qdd[:, k]
            mujoco.mj_inverse(m, d)
            tau[:, k] = d.qfrc_inverse
        return tau.reshape(shape)

    def jacobian(self, q, qd, qdd):
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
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
        q, qd, qdd = _as_samples(self.n, q, qd, qdd)
        tau, D = self.jacobian(q, qd, qdd)
        return tau, D, _hessian_from_jacobian(self.jacobian, q, qd, qdd)

    def curvature(self, q, qd, qdd, lam):
        _, _, H = self.hessian(q, qd, qdd)
        return np.einsum("ik,idlemk->dlemk", np.asarray(lam, dtype=float).reshape(self.n, -1), H)


# ---------------------------------------------------------------------------------------------
# The thesis's analytic equations, parameters from the compiled model
# ---------------------------------------------------------------------------------------------


def _joint_body(m: mujoco.MjModel, j: int) -> int:
    return int(m.jnt_bodyid[j])


def _inertia_in_body(m: mujoco.MjModel, b: int) -> np.ndarray:
    """The body's inertia tensor about its centre of mass, in the body frame."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    return R @ np.diag(m.body_inertia[b]) @ R.T


def _site_in_body(m: mujoco.MjModel, site: str | None, b: int) -> float:
    """Distance along the body's x axis to the end-effector site (0 if none on that body)."""
    if site is None:
        return 0.0
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
    return float(m.site_pos[sid][0]) if int(m.site_bodyid[sid]) == b else 0.0


def arm2r_params(robot: Robot) -> equations.Arm2RParams:
    """Parameters of Eqs. 8-9 read from the compiled model (no second copy of any number)."""
    m = robot.model
    b1, b2 = _joint_body(m, 0), _joint_body(m, 1)
    I1 = _inertia_in_body(m, b1)
    I2 = _inertia_in_body(m, b2)
    return equations.Arm2RParams(
        a1=float(np.linalg.norm(m.body_pos[b2])),
        a2=_site_in_body(m, robot.site, b2),
        l1=float(m.body_ipos[b1][0]),
        l2=float(m.body_ipos[b2][0]),
        m1=float(m.body_mass[b1]),
        m2=float(m.body_mass[b2]),
        I1=float(I1[1, 1]),  # about the hinge axis y
        I2=float(I2[1, 1]),
        g=float(-m.opt.gravity[2]),
    )


def arm3r_params(robot: Robot) -> equations.Arm3RParams:
    """Parameters of Eqs. 10-12 read from the compiled model (no second copy of any number)."""
    m = robot.model
    b1, b2, b3 = (_joint_body(m, j) for j in range(3))
    I1, I2, I3 = (_inertia_in_body(m, b) for b in (b1, b2, b3))
    return equations.Arm3RParams(
        a1=float(m.body_pos[b2][2]),
        a2=float(m.body_pos[b3][0]),
        a3=_site_in_body(m, robot.site, b3),
        l2=float(m.body_ipos[b2][0]),
        l3=float(m.body_ipos[b3][0]),
        m2=float(m.body_mass[b2]),
        m3=float(m.body_mass[b3]),
        I33_1=float(I1[2, 2]),  # about the vertical axis of joint 1
        # thesis (I11, I22, I33) = MJCF body-frame (xx, zz, yy) for links 2 and 3
        I11_2=float(I2[0, 0]),
        I22_2=float(I2[2, 2]),
        I33_2=float(I2[1, 1]),
        I11_3=float(I3[0, 0]),
        I22_3=float(I3[2, 2]),
        I33_3=float(I3[1, 1]),
        g=float(-m.opt.gravity[2]),
    )


# Agreement the analytic equations must show with mj_inverse before they are trusted for a model.
ANALYTIC_CHECK_TOL = 1e-8  # N m, on torques of order 10-1000 N m


def analytic_dynamics(robot: Robot, check: bool = True) -> AnalyticDynamics:
    """The thesis's equations for ``robot``, refused unless they are its true dynamics.

    The equations describe one kind of arm each (two hinges in a vertical plane; a vertical
    hinge carrying two parallel horizontal ones). Rather than guessing from the model's shape,
    the equations are compared with ``mj_inverse`` on random states of the compiled model.

    Raises:
        InputError: the model is not one the thesis's equations describe.
    """
    if robot.joint_kinds == ("hinge", "hinge"):
        dyn = AnalyticDynamics(equations.torques_2r, arm2r_params(robot), "analytic Eqs. 8-9", 2)
    elif robot.joint_kinds == ("hinge", "hinge", "hinge"):
        dyn = AnalyticDynamics(equations.torques_3r, arm3r_params(robot), "analytic Eqs. 10-12", 3)
    else:
        raise InputError(
            f'{robot.path}: dynamics = "analytic" needs the thesis\'s 2R or 3R arm (2 or 3 hinge '
            f"joints), this model has {robot.n} joints ({', '.join(robot.joint_kinds)}); "
            'use dynamics = "mujoco"'
        )
    if check:
        rng = np.random.default_rng(0)
        q = rng.uniform(-np.pi, np.pi, (robot.n, 16))
        qd = rng.uniform(-3, 3, (robot.n, 16))
        qdd = rng.uniform(-20, 20, (robot.n, 16))
        err = np.max(np.abs(dyn.torque(q, qd, qdd) - MujocoDynamics(robot).torque(q, qd, qdd)))
        if not err <= ANALYTIC_CHECK_TOL:
            raise InputError(
                f'{robot.path}: dynamics = "analytic": the thesis\'s {dyn.name} do not describe '
                f"this model (they differ from MuJoCo's inverse dynamics by {err:.3g} N m); "
                'use dynamics = "mujoco"'
            )
    return dyn


def make_dynamics(robot: Robot, kind: str) -> Dynamics:
    """``kind`` is ``"analytic"`` (the thesis's equations) or ``"mujoco"`` (``mj_inverse``)."""
    if kind == "analytic":
        return analytic_dynamics(robot)
    if kind == "mujoco":
        return MujocoDynamics(robot)
    raise InputError(f'unknown dynamics {kind!r}: expected "analytic" or "mujoco"')
