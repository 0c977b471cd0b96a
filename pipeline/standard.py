"""The industry's standard motion (thesis sections 3.7 and 4.4) and its evaluation.

The thesis compares its optimal programs with the motion industry used in 1983: the end-effector
point P moves on the straight line between the two workstations, its distance along the line
following the modified trapezoidal motion law (Soni, thesis ref. 28), and the joint motions
follow by inverse kinematics through the Jacobian (chapter III Eqs. 11-23, chapter IV Eqs. 15-18).

* Motion laws (:data:`LAWS`): a unit rise in unit time, ``u(s)``, ``u'(s)``, ``u''(s)`` in closed
  form, vectorised. ``modified-trapezoid`` drives the distance along the line; ``quintic-joint``
  (``10 s^3 - 15 s^4 + 6 s^5``) drives every joint from q0 to qT directly and works for any arm.
* Straight-line inverse kinematics for any arm of hinges and slides, through MuJoCo: the
  task space is the span of the site Jacobian (``mj_jacSite``), 2-D for the planar 2R arm and
  3-D for the 3R arm. Joint positions come from a Newton continuation along the line (from the
  previous knot, tangent predictor, adaptive steps); velocities and accelerations in closed form,
  ``qd = J^+ xd`` and ``qdd = J^+ (xdd - Jdot qd)`` with ``Jdot qd`` exact from ``mj_jacDot``.
  The continuation's knots make the motion available at any time, in any order.
* Refusals (:class:`StandardMotionError`, an :class:`~pipeline.errors.InputError`, so the command
  line exits with status 2): a redundant arm, a line that leaves the workspace, passes a
  singularity, or ends on another branch of the inverse kinematics than the task's qT.
* Evaluation: objective 1 (integral of the sum of squared torques), objective 2 (integral of the
  sum of absolute torques) and the peak torques, integrated on Gauss-Legendre panels that end
  where the law is not analytic (and, for |tau|, where a torque changes sign), so the
  integrands are analytic on every panel and the rule converges spectrally.
* The thesis's explicit Jacobians and acceleration corrections (:func:`jacobian_2r`,
  :func:`correction_2r`, :func:`jacobian_3r`, :func:`correction_3r`), as printed, in the thesis's
  frames: the 2R's (x, y) is MJCF (x, z); the 3R's (x, y, z) is MJCF (x, z, -y). Eq. 20 and
  Eq. 15 equal ``mj_jacSite``; Eq. 23's terms equal ``-Jdot qd``; Eq. 18 as printed has the sign
  of its x and y terms flipped. ``kinematics="thesis"`` evaluates the standard motion with the
  printed terms (for the 3R it reproduces the thesis's standard value far better than the exact
  kinematics do), ``"mujoco"`` (the default) with the exact ones.

Arrays are joint first, as in :mod:`pipeline.robot`: states ``(3, n, N)`` = (q, qd, qdd).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from scipy.optimize import brentq, least_squares

from pipeline import equations
from pipeline.errors import InputError
from pipeline.robot import Dynamics, Robot, arm2r_params, arm3r_params, state_scale
from pipeline.trajectory import Trajectory, end_effector_path, from_states

if TYPE_CHECKING:
    from pipeline.experiment import Experiment
    from pipeline.task import Task


class StandardMotionError(InputError):
    """The standard motion cannot perform the task (one line: which check failed and where)."""


# ---------------------------------------------------------------------------------------------
# Motion laws
# ---------------------------------------------------------------------------------------------

# Peak acceleration of the modified trapezoid for a unit rise in unit time. With peak A, the
# displacement at mid-stroke is A (pi + 2) / (16 pi) (see modified_trapezoid), and it must be 1/2.
MODIFIED_TRAPEZOID_PEAK = 8.0 * math.pi / (math.pi + 2.0)  # 4.8881...


def modified_trapezoid(s: np.ndarray) -> np.ndarray:
    """The modified trapezoidal law (Soni): ``u, u', u''`` at ``s`` in [0, 1], shape ``(3, N)``.

    Acceleration, with peak ``A`` = :data:`MODIFIED_TRAPEZOID_PEAK` and ``w = 4 pi``: a quarter
    sine ``A sin(w s)`` up to s = 1/8, constant ``A`` to 3/8, a half cosine ``A cos(w (s - 3/8))``
    through zero at 1/2 to ``-A`` at 5/8, then the mirror image (the acceleration is
    antisymmetric about s = 1/2, so ``u(s) = 1 - u(1 - s)``). Integrating twice from rest on the
    first half (continuity of ``u'`` and ``u`` at 1/8 and 3/8):

    * ``0 <= s <= 1/8``: ``u' = A/w (1 - cos w s)``, ``u = A/w (s - sin(w s)/w)``;
    * ``1/8 <= s <= 3/8``: ``u' = A/w + A (s - 1/8)``, ``u = u(1/8) + A/w (s - 1/8) + A/2 (s - 1/8)^2``;
    * ``3/8 <= s <= 1/2``: ``u' = u'(3/8) + A/w sin(w (s - 3/8))``,
      ``u = u(3/8) + u'(3/8) (s - 3/8) + A/w^2 (1 - cos(w (s - 3/8)))``;

    which gives ``u(1/2) = A (1/16 + 1/(8 pi))``; ``u(1) = 2 u(1/2) = 1`` fixes ``A = 8 pi/(pi + 2)``.
    """
    s = np.asarray(s, dtype=float)
    A, w = MODIFIED_TRAPEZOID_PEAK, 4.0 * math.pi
    h = np.minimum(s, 1.0 - s)  # the mirrored first-half argument
    b, c = 0.125, 0.375
    u_b, v_b = A / w * (b - 1.0 / w), A / w
    u_c, v_c = u_b + v_b * (c - b) + 0.5 * A * (c - b) ** 2, v_b + A * (c - b)
    hb, hc = h - b, h - c
    ramp, flat = h <= b, h <= c
    u = np.select(
        [ramp, flat],
        [A / w * (h - np.sin(w * h) / w), u_b + v_b * hb + 0.5 * A * hb**2],
        u_c + v_c * hc + A / w**2 * (1.0 - np.cos(w * hc)),
    )
    v = np.select([ramp, flat], [A / w * (1.0 - np.cos(w * h)), v_b + A * hb], v_c + A / w * np.sin(w * hc))
    a = np.select([ramp, flat], [A * np.sin(w * h), np.full_like(h, A)], A * np.cos(w * hc))
    second = s > 0.5
    return np.stack([np.where(second, 1.0 - u, u), v, np.where(second, -a, a)])


def quintic(s: np.ndarray) -> np.ndarray:
    """``10 s^3 - 15 s^4 + 6 s^5`` and its two derivatives (rest to rest, zero end accelerations)."""
    s = np.asarray(s, dtype=float)
    return np.stack(
        [
            s**3 * (10.0 - 15.0 * s + 6.0 * s**2),
            30.0 * s**2 * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
        ]
    )


@dataclass(frozen=True)
class MotionLaw:
    """A rise law ``u(s)`` on [0, 1] with ``u(0) = 0``, ``u(1) = 1``, nondecreasing.

    ``space`` is what it drives: ``"line"``, the end effector's distance along the straight line
    (inverse kinematics needed), or ``"joint"``, every joint from q0 to qT. ``breakpoints`` are
    the interior points where the law is not analytic (the modified trapezoid's acceleration is
    continuously differentiable, its next derivative jumps); quadrature panels end there.
    """

    name: str
    description: str
    space: str
    breakpoints: tuple[float, ...]
    profile: Callable[[np.ndarray], np.ndarray]

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """``(u, u', u'')`` at ``s``, shape ``(3, N)``."""
        return self.profile(np.atleast_1d(np.asarray(s, dtype=float)))

    def scaled(self, t: np.ndarray, T: float) -> np.ndarray:
        """``(u, du/dt, d2u/dt2)`` at times ``t`` of a rise in time ``T``, shape ``(3, N)``."""
        u = self(np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0))
        return u * np.array([1.0, 1.0 / T, 1.0 / T**2])[:, None]

    def time_of(self, fraction: float, T: float) -> float:
        """The first time at which the rise reaches ``fraction`` (for messages)."""
        if fraction <= 0.0:
            return 0.0
        if fraction >= 1.0:
            return T
        return T * brentq(lambda s: float(self(s)[0, 0]) - fraction, 0.0, 1.0, xtol=1e-12)

    @property
    def panels(self) -> np.ndarray:
        return np.array([0.0, *self.breakpoints, 1.0])


LAWS: dict[str, MotionLaw] = {
    "modified-trapezoid": MotionLaw(
        "modified-trapezoid",
        "straight end-effector line, modified trapezoidal law (thesis 3.7, Soni)",
        "line",
        (0.125, 0.375, 0.625, 0.875),
        modified_trapezoid,
    ),
    "quintic-joint": MotionLaw(
        "quintic-joint",
        "joint-space quintic q0 + (qT - q0)(10 s^3 - 15 s^4 + 6 s^5), any arm",
        "joint",
        (),
        quintic,
    ),
}
DEFAULT_LAW = "modified-trapezoid"


def get_law(law: str | MotionLaw) -> MotionLaw:
    """A law by name (or the law itself). Raises InputError for an unknown name."""
    if isinstance(law, MotionLaw):
        return law
    if law not in LAWS:
        raise InputError(f"unknown standard-motion law {law!r} (expected one of {', '.join(LAWS)})")
    return LAWS[law]


# ---------------------------------------------------------------------------------------------
# End-effector kinematics through MuJoCo
# ---------------------------------------------------------------------------------------------


class SiteKinematics:
    """Position, Jacobian and ``Jdot qd`` of the robot's end-effector site, on private MjData."""

    def __init__(self, robot: Robot):
        if robot.site is None:
            raise StandardMotionError(
                f"{robot.path}: the model has no site: the standard motion follows the end-effector site"
            )
        self.robot = robot
        self._m = robot.model
        self._d = mujoco.MjData(self._m)  # never disturbs the robot's own data
        self.site = mujoco.mj_name2id(self._m, mujoco.mjtObj.mjOBJ_SITE, robot.site)
        self._body = int(self._m.site_bodyid[self.site])
        self._jac = np.zeros((3, self._m.nv))
        self._jdot = np.zeros((3, self._m.nv))

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position (3,) and positional Jacobian (3, n) at configuration ``q`` (n,)."""
        m, d = self._m, self._d
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # mj_jacSite's documented prerequisites
        mujoco.mj_jacSite(m, d, self._jac, None, self.site)
        return d.site_xpos[self.site].copy(), self._jac.copy()

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``Jdot(q, qd) qd`` (3,): the site's acceleration when ``qdd = 0``."""
        m, d = self._m, self._d
        d.qpos[:] = q
        d.qvel[:] = qd
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)  # mj_jacDot also needs the velocities
        mujoco.mj_jacDot(m, d, self._jdot, None, d.site_xpos[self.site], self._body)
        return self._jdot @ qd


def site_jacobian(robot: Robot, q: np.ndarray) -> np.ndarray:
    """MuJoCo's positional site Jacobian at each column of ``q`` (n, N): shape ``(3, n, N)``."""
    kin = SiteKinematics(robot)
    q = np.atleast_2d(np.asarray(q, dtype=float).T).T
    return np.stack([kin.jacobian(q[:, k])[1] for k in range(q.shape[1])], axis=-1)


def site_bias(robot: Robot, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """``Jdot qd`` at each column of ``q``, ``qd`` (n, N), from ``mj_jacDot``: shape ``(3, N)``."""
    kin = SiteKinematics(robot)
    q = np.atleast_2d(np.asarray(q, dtype=float).T).T
    qd = np.atleast_2d(np.asarray(qd, dtype=float).T).T
    return np.stack([kin.bias(q[:, k], qd[:, k]) for k in range(q.shape[1])], axis=-1)


# ---------------------------------------------------------------------------------------------
# The thesis's explicit kinematics (as printed), for comparison with MuJoCo
# ---------------------------------------------------------------------------------------------


def jacobian_2r(p: equations.Arm2RParams, q: np.ndarray) -> np.ndarray:
    """Chapter III Eq. 20, the 2R Jacobian of P, rows (x, y) of the thesis = MJCF (x, z): (2, 2, N)."""
    t1, t12 = q[0], q[0] + q[1]
    return np.array(
        [
            [-(p.a1 * np.sin(t1) + p.a2 * np.sin(t12)), -p.a2 * np.sin(t12)],
            [p.a1 * np.cos(t1) + p.a2 * np.cos(t12), p.a2 * np.cos(t12)],
        ]
    )


def correction_2r(p: equations.Arm2RParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Eq. 23's terms: ``xdd* = xdd + correction`` with ``J qdd = xdd*`` (thesis frame), (2, N)."""
    t1, t12 = q[0], q[0] + q[1]
    d1, d2 = qd[0], qd[1]
    quad = 2.0 * p.a2 * d1 * d2 + p.a2 * d2**2
    return np.array(
        [
            (p.a1 * np.cos(t1) + p.a2 * np.cos(t12)) * d1**2 + np.cos(t12) * quad,
            (p.a1 * np.sin(t1) + p.a2 * np.sin(t12)) * d1**2 + np.sin(t12) * quad,
        ]
    )


def jacobian_3r(p: equations.Arm3RParams, q: np.ndarray) -> np.ndarray:
    """Chapter IV Eq. 15, the 3R Jacobian of P, thesis frame (x, y up, z = -MJCF y): (3, 3, N)."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s2, c2 = np.sin(q[1]), np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    a2, a3 = p.a2, p.a3
    zero = np.zeros_like(s1)
    return np.array(
        [
            [-a2 * s1 * c2 - a3 * s1 * c23, -a2 * c1 * s2 - a3 * c1 * s23, -a3 * c1 * s23],
            [zero, a2 * c2 + a3 * c23, a3 * c23],
            [-a2 * c1 * c2 - a3 * c1 * c23, a2 * s1 * s2 + a3 * s1 * s23, a3 * s1 * s23],
        ]
    )


def correction_3r(p: equations.Arm3RParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Chapter IV Eq. 18's terms as printed: ``xdd* = xdd + correction`` (thesis frame), (3, N).

    As printed, the x and y rows add the velocity terms of Eqs. 7-8 where they should subtract
    them (they equal ``+Jdot qd``); the z row is right (``-Jdot qd``). The tests show it.
    """
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s2, c2 = np.sin(q[1]), np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    d1, d2, d3 = qd[0], qd[1], qd[2]
    a2, a3 = p.a2, p.a3
    x = (
        (-a2 * c1 * c2 - a3 * c1 * c23) * d1**2
        + (2 * a2 * s1 * s2 + 2 * a3 * s1 * s23) * d1 * d2
        + (-a2 * c1 * c2 - a3 * c1 * c23) * d2**2
        + (2 * a3 * s1 * s23) * d1 * d3
        + (-2 * a3 * c1 * c23) * d2 * d3
        + (-a3 * c1 * c23) * d3**2
    )
    y = (-a2 * s2 - a3 * s23) * d2**2 + (-2 * a3 * s23) * d2 * d3 + (-a3 * s23) * d3**2
    z = (
        (-a2 * s1 * c2 - a3 * s1 * c23) * d1**2
        + (-2 * a2 * c1 * s2 - 2 * a3 * c1 * s23) * d1 * d2
        + (-2 * a3 * c1 * s23) * d1 * d3
        + (-a2 * s1 * c2 - a3 * s1 * c23) * d2**2
        + (-2 * a3 * s1 * c23) * d2 * d3
        + (-a3 * s1 * c23) * d3**2
    )
    return np.array([x, y, z])


# World (MJCF) coordinates to the thesis's: the 2R's (x, y) are MJCF (x, z); the 3R's (x, y, z)
# are MJCF (x, z, -y) (y up in the thesis, z up in the models).
THESIS_FRAME_2R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
THESIS_FRAME_3R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
KINEMATICS = ("mujoco", "thesis")


def thesis_bias(robot: Robot) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``Jdot qd`` (world frame) as the thesis computes it: minus Eq. 23's terms (2R) or minus
    Eq. 18's terms as printed (3R), whose x and y rows have the wrong sign.

    Raises:
        InputError: the model is not the thesis's 2R or 3R arm (its Jacobian differs from Eq. 20
            or Eq. 15 on random configurations).
    """
    kinds = robot.joint_kinds
    if kinds == ("hinge", "hinge"):
        p, jac, corr, frame = arm2r_params(robot), jacobian_2r, correction_2r, THESIS_FRAME_2R
    elif kinds == ("hinge", "hinge", "hinge"):
        p, jac, corr, frame = arm3r_params(robot), jacobian_3r, correction_3r, THESIS_FRAME_3R
    else:
        raise InputError(f'{robot.path}: kinematics = "thesis" needs the thesis\'s 2R or 3R arm')
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (robot.n, 8))
    err = np.max(np.abs(jac(p, q) - np.einsum("ij,jkn->ikn", frame, site_jacobian(robot, q))))
    if not err <= 1e-9:
        raise InputError(
            f'{robot.path}: kinematics = "thesis": the thesis\'s Jacobian does not describe this '
            f"model (it differs from mj_jacSite by {err:.3g} m)"
        )

    def bias(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return -frame.T @ corr(p, q[:, None], qd[:, None])[:, 0]

    return bias


# ---------------------------------------------------------------------------------------------
# Straight-line inverse kinematics
# ---------------------------------------------------------------------------------------------

# A Jacobian condition number above this counts as passing a singularity. For the thesis's 2R
# arm (a1 = a2) it is reached about 0.3 degrees from the stretched or folded posture; the joint
# rates needed there exceed the end-effector speed by ~700 rad/s per m/s: the torques are then
# dominated by the near-singular blow-up, not by the task, and mean nothing for a comparison.
# Along the thesis's own tasks it stays below 12 (A->B 6.1, A'->B' 11.3, C->D 6.1).
COND_MAX = 1e3
NEWTON_TOL = 1e-12  # m: position residual at which a Newton solve has converged
ARRIVAL_TOL = 1e-6  # rad (m for slides): the continuation must end this close to qT
REACH_TOL = 1e-6  # m: a point of the line farther than this from the reachable set is out of reach
RANK_RTOL = 1e-9  # singular values below this fraction of the largest do not span the task space
MAX_JOINT_STEP = 0.05  # rad between continuation knots: small enough never to jump a branch
COND_RATIO = 2.0  # largest change of the condition number between knots
STEP_MAX = 1.0 / 64  # largest knot spacing, as a fraction of the line
STEP_MIN = 1e-10
CONTINUATION_ITERATIONS = 6  # a step whose Newton needs more is halved
DENSE_ITERATIONS = 30
LOOKAHEAD_POINTS = 400  # diagnosis grid: is the rest of the line reachable?


def task_space(robot: Robot, q: Sequence[np.ndarray], seed: int = 0) -> np.ndarray:
    """Orthonormal basis ``(3, k)`` of the directions the end-effector site can move in.

    The span of the site Jacobian's columns over the given configurations and a few random
    ones (a single configuration may be singular). When the span is a set of world axes (the
    2R arm's x-z plane) those axes are returned, so task coordinates read as world coordinates.
    """
    kin = SiteKinematics(robot)
    rng = np.random.default_rng(seed)
    samples = [np.asarray(x, dtype=float) for x in q]
    lo = np.where(robot.model.jnt_limited, robot.model.jnt_range[:, 0], -np.pi)
    hi = np.where(robot.model.jnt_limited, robot.model.jnt_range[:, 1], np.pi)
    samples += list(rng.uniform(lo, hi, (8, robot.n)))
    cols = np.concatenate([kin.jacobian(x)[1] for x in samples], axis=1)
    U, sv, _ = np.linalg.svd(cols)
    k = int(np.sum(sv > RANK_RTOL * sv[0])) if sv[0] > 0 else 0
    basis = U[:, :k]
    on_axis = np.abs(np.linalg.norm(basis, axis=1) - 1.0) < 1e-9  # world axes inside the span
    if np.sum(on_axis) == k:
        return np.eye(3)[:, on_axis]
    return basis


def _fmt(values: np.ndarray, digits: int = 4) -> str:
    return "(" + ", ".join(f"{v:.{digits}g}" for v in np.asarray(values, dtype=float)) + ")"


class LinePath:
    """Joint configurations along the straight end-effector line from ``q0``'s point to ``qT``'s.

    Construction runs the continuation over the whole line and refuses (raising
    :class:`StandardMotionError`) what the standard motion cannot do. Afterwards
    :meth:`states` gives exact joint states at any line fraction, in any order, by Newton from
    the nearest knot below. ``law`` and ``T`` serve only to say in messages *when* a problem
    occurs (the path itself does not depend on them). ``bias`` computes ``Jdot qd`` for the
    accelerations (default: MuJoCo's ``mj_jacDot``; :func:`thesis_bias` for the thesis's terms).
    """

    def __init__(
        self,
        robot: Robot,
        q0: np.ndarray,
        qT: np.ndarray,
        law: MotionLaw,
        T: float,
        where: str,
        bias: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    ):
        self.robot = robot
        self.kin = SiteKinematics(robot)
        self.bias = bias or self.kin.bias
        self.q0 = np.asarray(q0, dtype=float)
        self.qT = np.asarray(qT, dtype=float)
        self._law, self._T, self._where = law, T, where
        self.p0 = self.kin.jacobian(self.q0)[0]
        self.p1 = self.kin.jacobian(self.qT)[0]
        self.length = float(np.linalg.norm(self.p1 - self.p0))
        self.basis = task_space(robot, [self.q0, self.qT])
        self.dim = self.basis.shape[1]
        if robot.n > self.dim:
            self._refuse(
                f"the arm has {robot.n} joints but its end-effector point moves in {self.dim} "
                "dimensions, so a straight line does not determine the joint motion (a redundant "
                'arm); use law = "quintic-joint"'
            )
        self.square = robot.n == self.dim
        self._hinge = np.array([k == "hinge" for k in robot.joint_kinds])
        self.max_condition = 0.0
        self._march()

    # -- geometry ------------------------------------------------------------------------------

    def point(self, fraction: float) -> np.ndarray:
        return self.p0 + fraction * (self.p1 - self.p0)

    def _reduced(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, J = self.kin.jacobian(q)
        return p, self.basis.T @ J

    def _solve(self, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.linalg.lstsq(A, b, rcond=None)[0]

    def _newton(self, q: np.ndarray, target: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray, bool, int]:
        """Newton's method on the position: (q, reduced Jacobian at q, converged, iterations)."""
        for it in range(iterations + 1):
            p, Jr = self._reduced(q)
            r = target - p
            if np.linalg.norm(r) <= NEWTON_TOL or it == iterations:
                break
            q = q + self._solve(Jr, self.basis.T @ r)
        return q, Jr, bool(np.linalg.norm(r) <= NEWTON_TOL), it

    def _tangent(self, Jr: np.ndarray) -> np.ndarray:
        """dq / d(fraction) along the line."""
        return self._solve(Jr, self.basis.T @ (self.p1 - self.p0))

    def _condition(self, Jr: np.ndarray) -> tuple[float, float]:
        sv = np.linalg.svd(Jr, compute_uv=False)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
        return cond, float(np.linalg.det(Jr)) if self.square else math.nan

    # -- the continuation ----------------------------------------------------------------------

    def _march(self) -> None:
        q = self.q0.copy()
        _, Jr = self._reduced(q)
        cond, det = self._condition(Jr)
        self.max_condition = cond
        if cond > COND_MAX:
            self._singular(0.0, cond)
        fractions, knots, tangents = [0.0], [q], [self._tangent(Jr)]
        if self.length > 0.0:
            f, h = 0.0, STEP_MAX / 4
            while f < 1.0:
                h = min(h, 1.0 - f)
                if h < STEP_MIN:
                    self._diagnose(f, q, f"the continuation stalls (Jacobian condition number {cond:.3g})")
                pred = q + tangents[-1] * h
                q_new, Jr, ok, iters = self._newton(pred, self.point(f + h), CONTINUATION_ITERATIONS)
                if not ok or np.max(np.abs(q_new - q)) > MAX_JOINT_STEP:
                    h /= 2
                    continue
                cond_new, det_new = self._condition(Jr)
                if not cond / COND_RATIO <= cond_new <= cond * COND_RATIO and h > STEP_MIN:
                    h /= 2  # track the condition number closely: a near miss is not stepped over
                    continue
                if cond_new > COND_MAX:
                    self._diagnose(f, q, None, singular=(f + h, cond_new))
                if self.square and np.sign(det_new) != np.sign(det):
                    self._diagnose(f, q, None, crossing=(f, f + h, max(cond, cond_new)))
                f, q, cond, det = f + h, q_new, cond_new, det_new
                self.max_condition = max(self.max_condition, cond)
                fractions.append(f)
                knots.append(q)
                tangents.append(self._tangent(Jr))
                if iters <= 2:
                    h = min(2 * h, STEP_MAX)
        self.fractions = np.array(fractions)
        self.knots = np.array(knots)
        self.tangents = np.array(tangents)
        self._check_arrival(q)

    def _check_arrival(self, q_end: np.ndarray) -> None:
        diff = q_end - self.qT
        diff = np.where(self._hinge, (diff + np.pi) % (2 * np.pi) - np.pi, diff)
        if np.max(np.abs(diff)) <= ARRIVAL_TOL:
            return
        k = state_scale(self.robot)
        posture = ""
        if self.square:
            d_end = self._condition(self._reduced(q_end)[1])[1]
            d_T = self._condition(self._reduced(self.qT)[1])[1]
            if np.sign(d_end) != np.sign(d_T):
                posture = (
                    f"; the Jacobian's determinant is {d_end:+.3g} there and {d_T:+.3g} at qT: "
                    "the other posture (e.g. elbow up instead of down), which the line cannot "
                    "reach without passing a singularity"
                )
        self._refuse(
            "the straight line arrives on another branch of the inverse kinematics than the task's "
            f"final configuration: continued from q0 = {_fmt(self.q0 / k)} it ends at "
            f"q = {_fmt(q_end / k)}, but qT = {_fmt(self.qT / k)} (task units; the same "
            f"end-effector point {_fmt(self.p1)} m){posture}"
        )

    # -- refusals ------------------------------------------------------------------------------

    def _refuse(self, reason: str) -> None:
        raise StandardMotionError(f"{self._where}: standard motion ({self._law.name} law): {reason}")

    def _when(self, fraction: float, until: float | None = None) -> str:
        """``t = ... s (... m along the ... m line; T = ... s)``, or a range of both."""
        t, S = f"{self._law.time_of(fraction, self._T):.4g}", f"{fraction * self.length:.4g}"
        if until is not None:
            t += f" and {self._law.time_of(until, self._T):.4g}"
            S += f"-{until * self.length:.4g}"
        return f"t = {t} s ({S} m along the {self.length:.4g} m line; T = {self._T:g} s)"

    def _singular(self, fraction: float, cond: float) -> None:
        self._refuse(
            f"the straight line passes a singularity at {self._when(fraction)}: the Jacobian's "
            f"condition number reaches {cond:.3g} (limit {COND_MAX:.0e})"
        )

    def _diagnose(
        self,
        fraction: float,
        q: np.ndarray,
        stalled: str | None,
        singular: tuple[float, float] | None = None,
        crossing: tuple[float, float, float] | None = None,
    ) -> None:
        """Refuse at a trouble spot: out of reach if some later point of the line is
        unreachable (a line that leaves the workspace meets its singular boundary first),
        otherwise a singularity. Reach is measured by damped least squares (Levenberg-Marquardt)
        continued along the rest of the line: it finds the nearest reachable point."""
        grid = np.linspace(fraction, 1.0, LOOKAHEAD_POINTS + 1)[1:]
        dist = np.empty(len(grid))
        starts = np.empty((len(grid), len(q)))
        for j, f in enumerate(grid):
            starts[j] = q
            q, dist[j] = self._nearest(q, f)
        out = np.nonzero(dist > REACH_TOL)[0]
        if len(out):
            j = out[0]
            lo, hi, q_lo = (grid[j - 1] if j else fraction), grid[j], starts[j]
            for _ in range(30):  # bisect the exit point to ~1e-9 of the line
                mid = 0.5 * (lo + hi)
                q_mid, d_mid = self._nearest(q_lo, mid)
                if d_mid > REACH_TOL:
                    hi = mid
                else:
                    lo, q_lo = mid, q_mid
            first, worst = hi, int(np.argmax(dist))
            self._refuse(
                f"the straight line leaves the workspace at {self._when(first)}: the end effector "
                f"cannot follow it; the line passes up to {dist[worst]:.4g} m from every reachable "
                f"point (at t = {self._law.time_of(grid[worst], self._T):.4g} s)"
            )
        if singular is not None:
            self._singular(*singular)
        if crossing is not None:
            a, b, cond = crossing
            self._refuse(
                f"the straight line crosses a singularity between {self._when(a, b)}: the "
                f"Jacobian's determinant changes sign (condition number up to {cond:.3g})"
            )
        self._refuse(f"the straight line cannot be followed at {self._when(fraction)}: {stalled}")

    def _nearest(self, q: np.ndarray, fraction: float) -> tuple[np.ndarray, float]:
        """The configuration nearest (locally, from ``q``) to the line's point, and its distance."""
        kin, target = self.kin, self.point(fraction)
        sol = least_squares(
            lambda x: kin.jacobian(x)[0] - target,
            q,
            jac=lambda x: kin.jacobian(x)[1],
            method="lm",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
        )
        return sol.x, float(np.linalg.norm(sol.fun))

    # -- dense output --------------------------------------------------------------------------

    def states(self, rise: np.ndarray) -> np.ndarray:
        """Joint states ``(3, n, N)`` for line fractions and their time derivatives
        ``rise = (u, du/dt, d2u/dt2)``, shape ``(3, N)``, in any order."""
        u, ud, udd = np.asarray(rise, dtype=float)
        n, N = self.robot.n, u.shape[0]
        z = np.empty((3, n, N))
        delta = self.p1 - self.p0
        start = np.clip(np.searchsorted(self.fractions, u, side="right") - 1, 0, len(self.fractions) - 1)
        for k in range(N):  # each sample is an independent Newton solve from its knot
            j = start[k]
            q, Jr, ok, _ = self._newton(
                self.knots[j] + self.tangents[j] * (u[k] - self.fractions[j]),
                self.point(u[k]),
                DENSE_ITERATIONS,
            )
            if not ok:  # cannot happen on a path the continuation accepted
                raise RuntimeError(f"standard motion: Newton failed at line fraction {u[k]:.6g}")
            qd = self._solve(Jr, self.basis.T @ (delta * ud[k]))
            qdd = self._solve(Jr, self.basis.T @ (delta * udd[k] - self.bias(q, qd)))
            z[:, :, k] = q, qd, qdd
        return z


# ---------------------------------------------------------------------------------------------
# The standard motion
# ---------------------------------------------------------------------------------------------


@dataclass
class StandardMotion:
    """A standard motion from ``q0`` to ``qT`` in time ``T`` under ``law`` (validated on creation
    by :func:`plan`); ``path`` is the straight-line inverse kinematics when the law needs it."""

    robot: Robot
    q0: np.ndarray
    qT: np.ndarray
    T: float
    law: MotionLaw
    path: LinePath | None
    kinematics: str = "mujoco"

    def states(self, t: np.ndarray) -> np.ndarray:
        """Joint states ``(3, n, N)`` at times ``t`` (any order) in [0, T]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        rise = self.law.scaled(t, self.T)
        if self.path is None:
            dq = (self.qT - self.q0)[:, None]
            return np.stack([self.q0[:, None] + dq * rise[0], dq * rise[1], dq * rise[2]])
        return self.path.states(rise)

    def retimed(self, T: float) -> StandardMotion:
        """The same path and law in another time (the path does not depend on T)."""
        return StandardMotion(self.robot, self.q0, self.qT, _check_T(T), self.law, self.path, self.kinematics)


def _check_T(T: float) -> float:
    if not (isinstance(T, int | float) and math.isfinite(T) and T > 0):
        raise InputError(f"standard motion: traveling time T must be a positive number of seconds, got {T!r}")
    return float(T)


def plan(
    robot: Robot,
    q0: np.ndarray,
    qT: np.ndarray,
    T: float,
    law: str | MotionLaw = DEFAULT_LAW,
    where: str | None = None,
    kinematics: str = "mujoco",
) -> StandardMotion:
    """Validate and prepare a standard motion (SI units: radians, metres).

    ``kinematics`` is ``"mujoco"`` (exact ``Jdot qd`` from ``mj_jacDot``) or ``"thesis"`` (the
    thesis's printed acceleration terms, Eq. 23 or Eq. 18; see :func:`thesis_bias`).

    Raises:
        StandardMotionError: the line motion cannot perform the task (see :class:`LinePath`);
            ``where`` (default: the model file) starts the message.
        InputError: an unknown law or a bad T.
    """
    law = get_law(law)
    T = _check_T(T)
    q0, qT = np.asarray(q0, dtype=float), np.asarray(qT, dtype=float)
    if q0.shape != (robot.n,) or qT.shape != (robot.n,):
        raise InputError(f"standard motion: q0 and qT need {robot.n} values each, got {q0.shape} and {qT.shape}")
    if kinematics not in KINEMATICS:
        raise InputError(f"unknown kinematics {kinematics!r} (expected one of {', '.join(KINEMATICS)})")
    if law.space == "joint":  # no end-effector kinematics involved
        return StandardMotion(robot, q0, qT, T, law, None)
    bias = thesis_bias(robot) if kinematics == "thesis" else None
    path = LinePath(robot, q0, qT, law, T, where or str(robot.path), bias)
    return StandardMotion(robot, q0, qT, T, law, path, kinematics)


def standard_motion(
    robot: Robot, q0: np.ndarray, qT: np.ndarray, T: float, law: str | MotionLaw, t: np.ndarray
) -> np.ndarray:
    """Joint states ``(3, n, N)`` of the standard motion at times ``t``.

    Raises:
        StandardMotionError: the motion cannot perform the task.
    """
    return plan(robot, q0, qT, T, law).states(t)


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------

NODES_PER_PANEL = 16  # Gauss-Legendre nodes per smooth panel (the tests show 1e-10 convergence)
SIGN_SAMPLES = 64  # per panel (on average): where to look for sign changes of a torque (kinks of |tau|)
PEAK_SAMPLES = 401  # grid for the peak torques before golden-section refinement
GOLDEN_STEPS = 40  # the bracket shrinks by 0.618 each step: ~1e-8 of a grid cell


def _panel_rule(edges: np.ndarray, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre on panels ``edges`` (absolute times): nodes and weights."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    lo, hi = edges[:-1, None], edges[1:, None]
    return (lo + 0.5 * (hi - lo) * (x + 1.0)).ravel(), (0.5 * (hi - lo) * w).ravel()


def _torque(motion: StandardMotion, dyn: Dynamics, t: np.ndarray) -> np.ndarray:
    z = motion.states(t)
    return dyn.torque(z[0], z[1], z[2])


def effort(motion: StandardMotion, dyn: Dynamics, nodes: int = NODES_PER_PANEL) -> float:
    """Objective 1, ``int_0^T sum_i tau_i^2 dt`` (N^2 m^2 s), Gauss-Legendre on the law's panels."""
    t, w = _panel_rule(motion.law.panels * motion.T, nodes)
    return float(np.sum(_torque(motion, dyn, t) ** 2, axis=0) @ w)


def abs_effort(motion: StandardMotion, dyn: Dynamics, nodes: int = NODES_PER_PANEL) -> float:
    """Objective 2, ``int_0^T sum_i |tau_i| dt`` (N m s): panels also end at every sign change
    of each torque (found on a grid, then by Brent's method), so ``|tau_i|`` is smooth on each."""
    edges = motion.law.panels * motion.T
    grid = np.unique(np.concatenate([edges, np.linspace(0.0, motion.T, SIGN_SAMPLES * (len(edges) - 1) + 1)]))
    tau = _torque(motion, dyn, grid)
    total = 0.0
    for i in range(tau.shape[0]):
        flips = np.nonzero(np.sign(tau[i, :-1]) * np.sign(tau[i, 1:]) < 0)[0]
        roots = [
            brentq(
                lambda x, i=i: float(_torque(motion, dyn, np.array([x]))[i, 0]),
                grid[k],
                grid[k + 1],
                xtol=1e-14,
            )
            for k in flips
        ]
        t, w = _panel_rule(np.unique(np.concatenate([edges, roots])), nodes)
        total += float(np.abs(_torque(motion, dyn, t)[i]) @ w)
    return total


def peak_torques(motion: StandardMotion, dyn: Dynamics) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the largest ``|tau_i(t)|`` and its time: every local maximum on a grid is
    refined by golden-section search between its neighbours (as :mod:`pipeline.program` does)."""
    t = np.linspace(0.0, motion.T, PEAK_SAMPLES)
    a = np.abs(_torque(motion, dyn, t))
    n, N = a.shape
    pad = np.full((n, 1), -np.inf)
    joint, k = np.nonzero((a >= np.hstack([pad, a[:, :-1]])) & (a >= np.hstack([a[:, 1:], pad])))
    lo, hi = t[np.maximum(k - 1, 0)], t[np.minimum(k + 1, N - 1)]
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    rows = np.arange(len(k))
    for _ in range(GOLDEN_STEPS):
        m1, m2 = hi - gr * (hi - lo), lo + gr * (hi - lo)
        first = np.abs(_torque(motion, dyn, m1))[joint, rows] > np.abs(_torque(motion, dyn, m2))[joint, rows]
        hi, lo = np.where(first, m2, hi), np.where(first, lo, m1)
    mid = 0.5 * (lo + hi)
    v = np.abs(_torque(motion, dyn, mid))[joint, rows]
    keep = v >= a[joint, k]
    value, at = np.where(keep, v, a[joint, k]), np.where(keep, mid, t[k])
    peaks, times = np.zeros(n), np.zeros(n)
    for i in range(n):
        b = np.argmax(np.where(joint == i, value, -np.inf))
        peaks[i], times[i] = value[b], at[b]
    return peaks, times


@dataclass
class StandardResult:
    """Objectives of one standard motion. Torques in N m, times in s."""

    law: str
    T: float
    objective_value: float  # objective 1: integral of the sum of squared torques, N^2 m^2 s
    abs_objective: float  # objective 2: integral of the sum of absolute torques, N m s
    peak_torque: np.ndarray  # per joint, max over t of |tau_i(t)|
    peak_time: np.ndarray  # when each peak occurs
    line_length: float  # |P(qT) - P(q0)|, m
    task_dim: int | None  # dimensions of the end-effector task space (None: joint-space law)
    max_condition: float | None  # largest Jacobian condition number along the line
    nodes: int  # Gauss-Legendre nodes per panel
    kinematics: str  # "mujoco" or "thesis" (see plan)

    def to_dict(self) -> dict:
        return {
            "law": self.law,
            "T": self.T,
            "objective_value": self.objective_value,
            "abs_objective": self.abs_objective,
            "peak_torque": self.peak_torque.tolist(),
            "peak_time": self.peak_time.tolist(),
            "line_length": self.line_length,
            "task_dim": self.task_dim,
            "max_condition": self.max_condition,
            "nodes": self.nodes,
            "kinematics": self.kinematics,
        }


def evaluate(motion: StandardMotion, dyn: Dynamics, nodes: int = NODES_PER_PANEL) -> StandardResult:
    """Objectives 1 and 2 and the peak torques of a planned standard motion."""
    peaks, times = peak_torques(motion, dyn)
    ends = end_effector_path(motion.robot, np.stack([motion.q0, motion.qT], axis=1))
    return StandardResult(
        law=motion.law.name,
        T=motion.T,
        objective_value=effort(motion, dyn, nodes),
        abs_objective=abs_effort(motion, dyn, nodes),
        peak_torque=peaks,
        peak_time=times,
        line_length=float(np.linalg.norm(ends[:, 1] - ends[:, 0])),
        task_dim=motion.path.dim if motion.path else None,
        max_condition=motion.path.max_condition if motion.path else None,
        nodes=nodes,
        kinematics=motion.kinematics,
    )


# ---------------------------------------------------------------------------------------------
# Experiments (a task bound to its model)
# ---------------------------------------------------------------------------------------------

SETTINGS_KEYS = ("law", "T", "T_sweep")


@dataclass(frozen=True)
class StandardSettings:
    """The task file's optional ``[standard]`` table."""

    law: str = DEFAULT_LAW
    T: float | None = None  # default: [program] T
    T_sweep: tuple[float, ...] = ()


def settings(task: Task) -> StandardSettings:
    """Validate a task's ``[standard]`` table: ``law`` (one of :data:`LAWS`), ``T`` (s, > 0),
    ``T_sweep`` (list of s, > 0).

    Raises:
        InputError: naming the file, the key and what is wrong.
    """
    raw = task.standard
    for key in raw:
        if key not in SETTINGS_KEYS:
            raise InputError(f"{task.where('standard', key)}: unknown key (expected one of {', '.join(SETTINGS_KEYS)})")
    law = raw.get("law", DEFAULT_LAW)
    if law not in LAWS:
        raise InputError(f"{task.where('standard', 'law')}: unknown value {law!r} (expected one of {', '.join(LAWS)})")

    def positive(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0

    T = raw.get("T")
    if T is not None and not positive(T):
        raise InputError(f"{task.where('standard', 'T')}: expected a positive number of seconds, got {T!r}")
    sweep = raw.get("T_sweep", [])
    if not isinstance(sweep, list) or not all(positive(v) for v in sweep):
        raise InputError(f"{task.where('standard', 'T_sweep')}: expected a list of positive numbers, got {sweep!r}")
    return StandardSettings(law=law, T=None if T is None else float(T), T_sweep=tuple(float(v) for v in sweep))


def plan_experiment(
    exp: Experiment, T: float | None = None, law: str | None = None, kinematics: str = "mujoco"
) -> StandardMotion:
    """The standard motion of an experiment's task. ``T`` and ``law`` default to the task's
    ``[standard]`` table, then to ``[program] T`` and the modified trapezoid."""
    s = settings(exp.task)
    T = T if T is not None else (s.T if s.T is not None else exp.spec.T)
    b = exp.spec.boundary
    if np.any(b.qd0) or np.any(b.qdT):
        raise StandardMotionError(
            f"{exp.task.path}: standard motion: it starts and ends at rest, but [boundary] qd0 or qdT is not zero"
        )
    return plan(exp.robot, b.q0, b.qT, T, law or s.law, where=str(exp.task.path), kinematics=kinematics)


def evaluate_standard(
    exp: Experiment,
    T: float | None = None,
    law: str | None = None,
    nodes: int = NODES_PER_PANEL,
    kinematics: str = "mujoco",
) -> StandardResult:
    """Objectives of the standard motion of ``exp`` (see :func:`plan_experiment` for defaults).

    Raises:
        StandardMotionError: the standard motion cannot perform the task.
    """
    return evaluate(plan_experiment(exp, T, law, kinematics), exp.dynamics, nodes)


def sweep(
    exp: Experiment,
    Ts: Sequence[float],
    law: str | None = None,
    nodes: int = NODES_PER_PANEL,
    kinematics: str = "mujoco",
) -> dict:
    """The standard motion at each traveling time (thesis Table V): ``{"law", "sweep": [result
    dicts], "best_T"}``, ``best_T`` the time of least objective 1 among ``Ts``. The path is
    planned once (it does not depend on T)."""
    if not len(Ts):
        raise InputError("standard motion sweep: no traveling times given")
    motion = plan_experiment(exp, Ts[0], law, kinematics)
    results = [evaluate(motion.retimed(T), exp.dynamics, nodes) for T in Ts]
    best = min(results, key=lambda r: r.objective_value)
    return {
        "law": motion.law.name,
        "kinematics": kinematics,
        "sweep": [r.to_dict() for r in results],
        "best_T": best.T,
    }


def to_trajectory(
    exp: Experiment,
    T: float | None = None,
    law: str | None = None,
    samples: int = 201,
    kinematics: str = "mujoco",
) -> Trajectory:
    """The standard motion sampled on a uniform grid of ``samples`` times, as a Trajectory
    named ``"standard"`` (``meta``: law, T, kinematics)."""
    motion = plan_experiment(exp, T, law, kinematics)
    t = np.linspace(0.0, motion.T, samples)
    meta = {"law": motion.law.name, "T": motion.T, "kinematics": kinematics}
    return from_states("standard", exp.robot, exp.dynamics, t, motion.states(t), **meta)


# ---------------------------------------------------------------------------------------------
# Path measures for the comparison tables
# ---------------------------------------------------------------------------------------------


def path_length(ee: np.ndarray) -> float:
    """Length of a sampled path ``ee`` (3, N), m: the sum of its chords."""
    return float(np.sum(np.linalg.norm(np.diff(np.asarray(ee, dtype=float), axis=1), axis=0)))


def max_deviation_from_line(ee: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> float:
    """Largest distance (m) of the samples of ``ee`` (3, N) from the segment ``p0``-``p1``."""
    ee = np.asarray(ee, dtype=float)
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = p1 - p0
    dd = float(d @ d)
    lam = np.clip((d @ (ee - p0[:, None])) / dd, 0.0, 1.0) if dd > 0 else np.zeros(ee.shape[1])
    return float(np.max(np.linalg.norm(ee - (p0[:, None] + d[:, None] * lam), axis=0)))
