"""The thesis's analytic torque equations (Eqs. 8-9 and 10-12) as a dynamics back end.

:class:`AnalyticDynamics` runs the equations of :mod:`pipeline.thesis.equations` through the same
compiled kernels as any other back end (CasADi's AD of the equations, built into C), and keeps a
second implementation of the same lines, NumPy with complex-step differentiation
(``reference_*``), as the independent check the tests compare them with. Their parameters are
read from the compiled model (:func:`arm2r_params`, :func:`arm3r_params`), never typed here, and
the equations are refused for a model they do not describe (checked against ``mj_inverse``).

Registered as the ``"analytic"`` dynamics (entry point ``pipeline.dynamics``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model.dynamics import CompiledDynamics, MujocoDynamics, as_samples, hessian_from_jacobian
from pipeline.model.robot import Robot
from pipeline.thesis import equations

# Complex step for first derivatives (exact to round-off).
_COMPLEX_STEP = 1e-30


class AnalyticDynamics(CompiledDynamics):
    """The thesis's equations (compiled) with a complex-step NumPy reference of the same lines."""

    def __init__(self, fn: Callable, params: object, name: str, n: int):
        self.fn = fn
        self.params = params
        key = f"{fn.__name__}-{hashlib.sha256(repr(params).encode()).hexdigest()[:8]}"
        super().__init__(name, n, key, lambda q, qd, qdd: fn(params, q, qd, qdd))

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        if np.iscomplexobj(q) or np.iscomplexobj(qd) or np.iscomplexobj(qdd):
            return self.reference_torque(q, qd, qdd)
        return super().torque(q, qd, qdd)

    def reference_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self.fn(self.params, np.asarray(q), np.asarray(qd), np.asarray(qdd))

    def reference_jacobian(self, q, qd, qdd):
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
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
        q, qd, qdd = as_samples(self.n, q, qd, qdd)
        tau, D = self.reference_jacobian(q, qd, qdd)
        return tau, D, hessian_from_jacobian(self.reference_jacobian, q, qd, qdd)


# ---------------------------------------------------------------------------------------------
# The equations' parameters, read from the compiled model
# ---------------------------------------------------------------------------------------------


def _joint_body(m: mujoco.MjModel, j: int) -> int:
    return int(m.jnt_bodyid[j])


def _inertia_in_body(m: mujoco.MjModel, b: int) -> np.ndarray:
    """The body's inertia tensor about its centre of mass, in the body frame."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[b])
    R = R.reshape(3, 3)
    return R @ np.diag(m.body_inertia[b]) @ R.T


def _point_in_body(robot: Robot, b: int) -> float:
    """Distance along body ``b``'s x axis to the end-effector point (0 if it is on another body)."""
    ee = robot.end_effector
    if ee is None or ee.body != b:
        return 0.0
    return float(ee.point[0])


def arm2r_params(robot: Robot) -> equations.Arm2RParams:
    """Parameters of Eqs. 8-9 read from the compiled model (no second copy of any number)."""
    m = robot.model
    b1, b2 = _joint_body(m, 0), _joint_body(m, 1)
    I1 = _inertia_in_body(m, b1)
    I2 = _inertia_in_body(m, b2)
    return equations.Arm2RParams(
        a1=float(np.linalg.norm(m.body_pos[b2])),
        a2=_point_in_body(robot, b2),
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
        a3=_point_in_body(robot, b3),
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
_ARMS = {
    2: (equations.torques_2r, arm2r_params, "analytic Eqs. 8-9"),
    3: (equations.torques_3r, arm3r_params, "analytic Eqs. 10-12"),
}


def analytic_dynamics(robot: Robot, check: bool = True) -> AnalyticDynamics:
    """The thesis's equations for ``robot``, refused unless they are its true dynamics.

    The equations describe one kind of arm each (two hinges in a vertical plane; a vertical
    hinge carrying two parallel horizontal ones). Rather than guessing from the model's shape,
    the equations are compared with ``mj_inverse`` on random states of the compiled model; the
    comparison runs in NumPy (the reference implementation), before any kernel is built, and a
    non-finite torque (a model the formulas cannot even evaluate) is a refusal like any other.

    Raises:
        InputError: the model is not one the thesis's equations describe.
    """
    if robot.joint_kinds not in (("hinge", "hinge"), ("hinge", "hinge", "hinge")):
        raise InputError(
            f'{robot.path}: dynamics = "analytic" needs the thesis\'s 2R or 3R arm (2 or 3 hinge '
            f"joints), this model has {robot.n} joints ({', '.join(robot.joint_kinds)}); "
            'use dynamics = "rnea"'
        )
    fn, params_of, name = _ARMS[robot.n]
    dyn = AnalyticDynamics(fn, params_of(robot), name, robot.n)
    if check:
        rng = np.random.default_rng(0)
        q = rng.uniform(-np.pi, np.pi, (robot.n, 16))
        qd = rng.uniform(-3, 3, (robot.n, 16))
        qdd = rng.uniform(-20, 20, (robot.n, 16))
        try:
            with np.errstate(all="ignore"):
                ours = dyn.reference_torque(q, qd, qdd)
        except ArithmeticError as exc:  # a parameter the formulas divide by is 0 (a link's l1 = 0)
            raise InputError(
                f'{robot.path}: dynamics = "analytic": the thesis\'s {name} cannot be evaluated for this '
                f"model ({exc.__class__.__name__}: {exc}: a link length or centre of mass of 0); "
                'use dynamics = "rnea"'
            ) from None
        err = float(np.max(np.abs(ours - MujocoDynamics(robot).torque(q, qd, qdd))))
        if not err <= ANALYTIC_CHECK_TOL:
            raise InputError(
                f'{robot.path}: dynamics = "analytic": the thesis\'s {name} do not describe '
                f"this model (they differ from MuJoCo's inverse dynamics by {err:.3g} N m); "
                'use dynamics = "rnea"'
            )
    return dyn
