"""Straight-line inverse kinematics: the joint motion that moves the end-effector point along the
straight line between its positions at two configurations (the standard motion's path).

For any arm of hinges and slides, through MuJoCo: the task space is the span of the point's
Jacobian (2-D for a planar arm, 3-D for a spatial one). Joint positions come from a Newton
continuation along the line (from the previous knot, tangent predictor, adaptive steps);
velocities and accelerations in closed form, ``qd = J^+ xd`` and ``qdd = J^+ (xdd - Jdot qd)``
with ``Jdot qd`` exact from ``mj_jacDot``. The continuation's knots make the motion available at
any time, in any order. A line that leaves the workspace, passes a singularity, or ends on
another branch of the inverse kinematics than the task's final configuration is refused
(:class:`StandardMotionError`, one line that says which and where).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
from scipy.optimize import least_squares

from pipeline.errors import InputError
from pipeline.model.kinematics import EndEffectorKinematics, rotation_space, task_space
from pipeline.model.robot import Robot, state_scale
from pipeline.motion.laws import MotionLaw


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _exp(w: np.ndarray) -> np.ndarray:
    """The rotation matrix of the rotation vector ``w`` (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3) + _hat(w)
    K = _hat(w / angle)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _log(R: np.ndarray) -> np.ndarray:
    """The rotation vector of the rotation matrix ``R`` (angle below pi)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).ravel())
    w = np.zeros(3)
    mujoco.mju_quat2Vel(w, quat, 1.0)
    return w


class StandardMotionError(InputError):
    """The standard motion cannot perform the task (one line: which check failed and where)."""


# A Jacobian condition number above this counts as passing a singularity. For the thesis's 2R
# arm (a1 = a2) it is reached about 0.3 degrees from the stretched or folded posture; the joint
# rates needed there exceed the end-effector speed by ~700 rad/s per m/s: the torques are then
# dominated by the near-singular blow-up, not by the task, and mean nothing for a comparison.
# Along the thesis's own tasks it stays below 12 (A->B 6.1, A'->B' 11.3, C->D 6.1).
COND_MAX = 1e3
NEWTON_TOL = 1e-12  # m: position residual at which a Newton solve has converged
ARRIVAL_TOL = 1e-6  # rad (m for slides): the continuation must end this close to qT
REACH_TOL = 1e-6  # m: a point of the line farther than this from the reachable set is out of reach
MAX_JOINT_STEP = 0.05  # rad between continuation knots: small enough never to jump a branch
COND_RATIO = 2.0  # largest change of the condition number between knots
STEP_MAX = 1.0 / 64  # largest knot spacing, as a fraction of the line
STEP_MIN = 1e-10
CONTINUATION_ITERATIONS = 6  # a step whose Newton needs more is halved
DENSE_ITERATIONS = 30
LOOKAHEAD_POINTS = 400  # diagnosis grid: is the rest of the line reachable?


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
        self.kin = EndEffectorKinematics(robot, "the standard motion's straight line")
        self.q0 = np.asarray(q0, dtype=float)
        self.qT = np.asarray(qT, dtype=float)
        self._law, self._T, self._where = law, T, where
        self.p0, self.R0 = self.kin.pose(self.q0)
        self.p1, self.R1 = self.kin.pose(self.qT)
        self.length = float(np.linalg.norm(self.p1 - self.p0))
        self.basis = task_space(robot, [self.q0, self.qT])
        kp, n = self.basis.shape[1], robot.n
        self.rot_basis = np.zeros((3, 0))
        if n > kp:
            # more joints than the point's directions: the tool's orientation joins the task,
            # interpolated from the first pose to the last (slerp)
            self.rot_basis = rotation_space(robot, [self.q0, self.qT])
            kr = self.rot_basis.shape[1]
            if n != kp + kr:
                why = (
                    "does not determine the joint motion (a redundant arm)"
                    if n > kp + kr
                    else "is not a motion it can make (fewer joints than the pose's dimensions)"
                )
                self._refuse(
                    f"the arm has {n} joints but its end-effector pose moves in {kp} + {kr} dimensions "
                    f"(position + orientation), so the straight line with the interpolated orientation {why}; "
                    'use law = "quintic-joint"'
                )
            if bias is not None:
                self._refuse("custom Jdot qd terms describe the point only; a pose task needs MuJoCo's")
        self.bias = bias or self.kin.bias
        self.dim = kp + self.rot_basis.shape[1]
        self.pose_task = self.rot_basis.shape[1] > 0
        # the rotation from the first orientation to the last: constant angular velocity per unit
        # fraction (world axes) omega = R0 log(R0^T R1), so R(u) = exp(u [omega]) R0
        self.omega = self.R0 @ _log(self.R0.T @ self.R1)
        # rotation rows are scaled by a length so that the condition number compares like with like
        reach = float(np.linalg.norm(self.p0 - self.kin.base_point())) if self.pose_task else 1.0
        self._scale = np.concatenate([np.ones(kp), np.full(self.rot_basis.shape[1], max(reach, 0.1))])
        self.square = n == self.dim
        self._hinge = np.array([k == "hinge" for k in robot.joint_kinds])
        self.max_condition = 0.0
        self._march()

    # -- geometry ------------------------------------------------------------------------------

    def point(self, fraction: float) -> np.ndarray:
        return self.p0 + fraction * (self.p1 - self.p0)

    def orientation(self, fraction: float) -> np.ndarray:
        return _exp(fraction * self.omega) @ self.R0

    def _reduced(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The task Jacobian at q: the point's rows in the task space, then the orientation's."""
        if not self.pose_task:
            p, J = self.kin.jacobian(q)
            return p, self.basis.T @ J
        p, Jp, Jw = self.kin.jacobians(q)
        return p, np.vstack([self.basis.T @ Jp, self.rot_basis.T @ Jw])

    def _residual(self, q: np.ndarray, fraction: float, target=None) -> tuple[np.ndarray, np.ndarray]:
        """The task residual (target minus actual) at q for a line fraction, and the Jacobian;
        ``target`` = (point, orientation) of that fraction when the caller has it."""
        point, R_target = target if target is not None else (self.point(fraction), self.orientation(fraction))
        p, Jr = self._reduced(q)
        r = self.basis.T @ (point - p)
        if self.pose_task:
            R = self.kin.pose(q)[1]
            r = np.concatenate([r, self.rot_basis.T @ _log(R_target @ R.T)])
        return r, Jr

    def _rates(self, rate: float) -> np.ndarray:
        """The task's velocity (or acceleration) for a rate of the line fraction."""
        v = self.basis.T @ (self.p1 - self.p0) * rate
        return np.concatenate([v, self.rot_basis.T @ self.omega * rate]) if self.pose_task else v

    def _solve(self, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.linalg.lstsq(A, b, rcond=None)[0]

    def _newton(self, q: np.ndarray, fraction: float, iterations: int) -> tuple[np.ndarray, np.ndarray, bool, int]:
        """Newton's method on the task: (q, task Jacobian at q, converged, iterations)."""
        target = (self.point(fraction), self.orientation(fraction) if self.pose_task else None)
        for it in range(iterations + 1):
            r, Jr = self._residual(q, fraction, target)
            size = math.sqrt(float(r @ r))
            if size <= NEWTON_TOL or it == iterations:
                break
            q = q + (np.linalg.solve(Jr, r) if self.square else self._solve(Jr, r))
        return q, Jr, bool(size <= NEWTON_TOL), it

    def _tangent(self, Jr: np.ndarray) -> np.ndarray:
        """dq / d(fraction) along the line."""
        return self._solve(Jr, self._rates(1.0))

    def _condition(self, Jr: np.ndarray) -> tuple[float, float]:
        sv = np.linalg.svd(Jr * self._scale[:, None], compute_uv=False)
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
                q_new, Jr, ok, iters = self._newton(pred, f + h, CONTINUATION_ITERATIONS)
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
            f"end-effector {'pose' if self.pose_task else 'point'} at {_fmt(self.p1)} m){posture}"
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
        """The configuration nearest (locally, from ``q``) to the line's pose, and its distance
        (metres; radians times the reach for the orientation)."""
        sol = least_squares(
            lambda x: -self._residual(x, fraction)[0] * self._scale,
            q,
            jac=lambda x: self._residual(x, fraction)[1] * self._scale[:, None],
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
        start = np.clip(np.searchsorted(self.fractions, u, side="right") - 1, 0, len(self.fractions) - 1)
        for k in range(N):  # each sample is an independent Newton solve from its knot
            j = start[k]
            q, Jr, ok, _ = self._newton(
                self.knots[j] + self.tangents[j] * (u[k] - self.fractions[j]), u[k], DENSE_ITERATIONS
            )
            if not ok:  # cannot happen on a path the continuation accepted
                raise RuntimeError(f"standard motion: Newton failed at line fraction {u[k]:.6g}")
            qd = self._solve(Jr, self._rates(ud[k]))
            if self.pose_task:  # the orientation's angular acceleration is omega u'' (constant axis)
                b = self.kin.bias(q, qd, rotation=True)
                drift = np.concatenate([self.basis.T @ b[:3], self.rot_basis.T @ b[3:]])
            else:
                drift = self.basis.T @ self.bias(q, qd)
            qdd = self._solve(Jr, self._rates(udd[k]) - drift)
            z[:, :, k] = q, qd, qdd
        return z
