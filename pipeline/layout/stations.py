"""The task's two workstations as poses, moved by a placement, and the inverse kinematics that
finds the arm's configuration at each moved station on the task's own branch.

A station is the end-effector pose (position, and the tool's orientation when the arm has more
joints than the point has directions: a six-joint arm) at one of the task's configurations,
by MuJoCo's forward kinematics. An arm with more joints than the point's directions but fewer
than the pose's (SO-101's five) cannot hold a moved station's orientation in general: its
position is held, and the orientation as nearly as the remaining joints allow (least squares of
the rotation error over the joint motions that keep the position: the task's rows are the
position's and the ``n - 3`` rotation directions those motions turn the tool about most).
A placement ``(dx, dy, dz, dyaw)`` maps a pose ``(p, R)`` to::

    p' = c + Rz(dyaw) (p - c) + (dx, dy, dz)        R' = Rz(dyaw) R

with ``c`` the robot's base (where its first joint sits) and ``Rz`` the rotation about the
vertical (against gravity; world z without gravity) through it. The same placement seen from
the robot is the base moved by the inverse transform.

The inverse kinematics is a continuation: from a configuration known at one placement (the
nominal one, or a neighbour already solved), the placement is moved along the straight segment
to the target in steps small enough never to jump a branch (at most :data:`MAX_JOINT_STEP` per
joint, the Jacobian's condition number changing by at most a factor :data:`COND_RATIO`), each step
solved by Newton's method on the task coordinates (those the arm can move: see
:func:`pipeline.model.kinematics.task_space`). A placement is:

* ``unreachable`` when a station leaves the arm's reach: off the plane of a planar arm (or turned
  about an axis the tool cannot turn about), or farther than the workspace (the nearest reachable
  pose, found by damped least squares, is more than :data:`REACH_TOL` away);
* ``singular`` when the continuation meets a configuration whose (scaled) Jacobian condition
  number exceeds :data:`~pipeline.motion.line.COND_MAX`, at the station or on the way to it;
* ``branch`` when the Jacobian's determinant changes sign on the way: the configuration reached
  would be on another branch of the inverse kinematics (elbow up instead of down) than the task's.

Hinges without a range are angles modulo a full turn: :meth:`Stations.unwind` keeps the
configurations within half a turn of the nominal ones and the travel of each such joint within
half a turn of the task's, so that every placement asks for the same number of turns as the task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares

from pipeline.model.kinematics import EndEffectorKinematics, rotation_space, task_space
from pipeline.model.robot import Robot
from pipeline.motion.line import COND_MAX

NEWTON_TOL = 1e-12  # m (rad for orientation rows): residual at which Newton has converged
NEWTON_ITERATIONS = 8  # per continuation step; a step that needs more is halved
REACH_TOL = 1e-6  # m: a station farther than this from every reachable pose is out of reach
MAX_JOINT_STEP = 0.05  # rad (m) per continuation step: small enough never to jump a branch
COND_RATIO = 2.0  # largest change of the condition number per step
STEP_MIN = 1e-9  # fraction of the segment below which the continuation has stalled
OUTCOMES = ("ok", "unreachable", "singular", "branch")


def vertical(model: mujoco.MjModel) -> np.ndarray:
    """The up direction of a model's world: against gravity, or world z when there is none."""
    g = np.asarray(model.opt.gravity, dtype=float)
    norm = float(np.linalg.norm(g))
    return -g / norm if norm > 0 else np.array([0.0, 0.0, 1.0])


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix by ``angle`` (rad) about the unit vector ``axis`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _log(R: np.ndarray) -> np.ndarray:
    """The rotation vector of ``R`` (angle below pi)."""
    quat, w = np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=float).ravel())
    mujoco.mju_quat2Vel(w, quat, 1.0)
    return w


@dataclass(frozen=True)
class IKResult:
    """One station at one placement: the configuration (None unless ``outcome == "ok"``), the
    Jacobian's condition number there (or where the continuation stopped) and, when not ok,
    one line saying why."""

    q: np.ndarray | None
    outcome: str
    note: str = ""
    condition: float = math.nan


class Stations:
    """The two workstations of a task (at configurations ``q0`` and ``qT``) and their inverse
    kinematics at any placement (see the module docstring)."""

    NAMES = ("q0", "qT")

    def __init__(self, robot: Robot, q0: np.ndarray, qT: np.ndarray):
        self.robot = robot
        self.kin = EndEffectorKinematics(robot, "a layout study (its workstations)")
        self.nominal = (np.asarray(q0, dtype=float).copy(), np.asarray(qT, dtype=float).copy())
        self.poses = tuple(self.kin.pose(q) for q in self.nominal)
        self.base = self.kin.base_point()
        self.up = vertical(robot.model)
        n = robot.n
        self.basis = task_space(robot, list(self.nominal))
        kp = self.basis.shape[1]
        self.rot_basis = rotation_space(robot, list(self.nominal)) if n > kp else np.zeros((3, 0))
        self.pose_task = self.rot_basis.shape[1] > 0
        # fewer joints than the pose's dimensions: the orientation is held as nearly as it can be
        self.partial = kp + self.rot_basis.shape[1] > n
        self.dim = min(kp + self.rot_basis.shape[1], n)
        # otherwise redundant: least-norm steps, no branch to keep; a partial task's rotation rows
        # follow the configuration (their signs are arbitrary), so it has no determinant to follow
        self.square = self.dim == n and not self.partial
        # orientation rows weighed by a length, so that the condition number compares like with like
        reach = float(np.linalg.norm(self.poses[0][0] - self.base)) if self.pose_task else 1.0
        self._scale = np.concatenate([np.ones(kp), np.full(self.dim - kp, max(reach, 0.1))])
        self._nominal_det = tuple(self._condition(self._reduced(q)[2])[1] for q in self.nominal)

    # -- poses ---------------------------------------------------------------------------------

    def transform(self, placement: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The placement ``(dx, dy, dz, dyaw_deg)`` as a rigid motion: (rotation, translation)
        such that ``p' = Rot p + t``."""
        d = np.asarray(placement[:3], dtype=float)
        Rz = rotation(self.up, math.radians(float(placement[3])))
        return Rz, self.base + d - Rz @ self.base

    def target(self, station: int, placement: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position and orientation of station ``station`` (0: q0, 1: qT) at ``placement``."""
        Rot, t = self.transform(placement)
        p, R = self.poses[station]
        return Rot @ p + t, Rot @ R

    # -- kinematics ----------------------------------------------------------------------------

    def _rotation_rows(self, Jp: np.ndarray, Jw: np.ndarray) -> np.ndarray:
        """The rotation directions the task holds (``(3, k)``): all the tool can turn about, or,
        for a partial task, the ``n - kp`` that the joint motions keeping the position turn it
        about most (the left singular vectors of ``Jw N``, ``N`` the position's null space)."""
        if not self.partial:
            return self.rot_basis
        A = self.basis.T @ Jp
        keep = self.dim - A.shape[0]
        N = np.linalg.svd(A)[2][A.shape[0] :].T  # (n, n - kp): the motions that keep the position
        U = np.linalg.svd(Jw @ N)[0][:, :keep]
        return U

    def _reduced(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
        """Position, orientation (pose tasks), the task Jacobian and the rotation rows at ``q``."""
        if not self.pose_task:
            p, J = self.kin.jacobian(q)
            return p, None, self.basis.T @ J, self.rot_basis
        p, Jp, Jw = self.kin.jacobians(q)
        R = self.kin.pose(q)[1]
        W = self._rotation_rows(Jp, Jw)
        return p, R, np.vstack([self.basis.T @ Jp, W.T @ Jw]), W

    def _error(self, q: np.ndarray, target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The task residual (target minus actual, in task coordinates), the full world-frame
        error (position; then orientation for pose tasks) and the task Jacobian at ``q``.

        A partial task's residual vanishes where the position is the target's and the rotation
        error is orthogonal to every rotation the position-keeping motions make: the orientation
        nearest the target's (to first order); Newton's steps on it are Gauss-Newton's."""
        p_t, R_t = target
        p, R, Jr, W = self._reduced(q)
        full = p_t - p
        r = self.basis.T @ full
        if self.pose_task:
            w = _log(R_t @ R.T)
            r = np.concatenate([r, W.T @ w])
            full = np.concatenate([full, w])
        return r, full, Jr

    def _step(self, Jr: np.ndarray, r: np.ndarray) -> np.ndarray:
        if self.square:
            return np.linalg.solve(Jr, r)
        return np.linalg.lstsq(Jr, r, rcond=None)[0]

    def _newton(self, q: np.ndarray, target, iterations: int = NEWTON_ITERATIONS):
        """Newton on the task residual: (q, task Jacobian, converged, iterations)."""
        for it in range(iterations + 1):
            r, _, Jr = self._error(q, target)
            size = math.sqrt(float(r @ r))
            if size <= NEWTON_TOL or it == iterations or not math.isfinite(size):
                break
            try:
                q = q + self._step(Jr, r)
            except np.linalg.LinAlgError:
                return q, Jr, False, it
        return q, Jr, bool(size <= NEWTON_TOL), it

    def _condition(self, Jr: np.ndarray) -> tuple[float, float]:
        sv = np.linalg.svd(Jr * self._scale[:, None], compute_uv=False)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
        return cond, float(np.linalg.det(Jr)) if self.square else math.nan

    def _outside(self, full: np.ndarray) -> float:
        """The part of a world-frame error the arm cannot remove at all (off its plane, or about
        an axis its tool cannot turn about): its size in metres (radians times the reach)."""
        out = full[:3] - self.basis @ (self.basis.T @ full[:3])
        size = float(np.linalg.norm(out))
        if self.pose_task and not self.partial:  # a partial task's orientation is held as it can be
            w = full[3:]
            size = max(size, float(np.linalg.norm(w - self.rot_basis @ (self.rot_basis.T @ w))) * self._scale[-1])
        return size

    def _nearest(self, q: np.ndarray, target) -> float:
        """Distance (m; rad times the reach) from ``target`` to the nearest pose reachable from
        ``q`` (damped least squares: a local search, which is what the continuation needs)."""

        def fun(x):
            _r, full, _ = self._error(x, target)
            if not self.pose_task or self.partial:  # a partial task is out of reach by its position
                return full[:3]
            return np.concatenate([full[:3], full[3:] * self._scale[-1]])

        # Levenberg-Marquardt ("lm") needs at least as many residuals as joints: a redundant arm's
        # pose task has fewer, where the trust-region method works
        method = "lm" if len(fun(q)) >= len(q) else "trf"
        sol = least_squares(fun, q, method=method, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        return float(np.linalg.norm(sol.fun))

    # -- the continuation ----------------------------------------------------------------------

    def solve(
        self, station: int, q_start: np.ndarray, from_placement: np.ndarray, to_placement: np.ndarray
    ) -> IKResult:
        """The configuration of ``station`` at ``to_placement``, continued from ``q_start`` (its
        configuration at ``from_placement``) along the straight segment between the two."""
        name = self.NAMES[station]
        a = np.asarray(from_placement, dtype=float)
        b = np.asarray(to_placement, dtype=float)
        q = np.asarray(q_start, dtype=float).copy()
        final = self.target(station, b)
        _, full, Jr = self._error(q, final)
        off = self._outside(full)
        if off > REACH_TOL:
            return IKResult(
                None,
                "unreachable",
                f"station {name} leaves the poses the arm can reach at all (off its plane or turned about an axis "
                f"the tool cannot turn about) by {off:.3g} m",
            )
        cond, det = self._condition(Jr)
        s, h = 0.0, 1.0
        while s < 1.0:
            h = min(h, 1.0 - s)
            if h < STEP_MIN:
                return self._stopped(station, q, final, s, cond, "the continuation stalls")
            q_new, Jr, ok, iters = self._newton(q, self.target(station, a + (s + h) * (b - a)))
            if not ok or np.max(np.abs(q_new - q)) > MAX_JOINT_STEP:
                h /= 2
                continue
            cond_new, det_new = self._condition(Jr)
            if not cond / COND_RATIO <= cond_new <= cond * COND_RATIO and h > 64 * STEP_MIN:
                h /= 2  # follow the condition number closely: a near miss is not stepped over
                continue
            if cond_new > COND_MAX:
                return self._stopped(station, q, final, s + h, cond_new, "singular")
            if self.square and np.sign(det_new) != np.sign(det):
                return self._stopped(station, q, final, s + h, max(cond, cond_new), "branch")
            s, q, cond, det = s + h, q_new, cond_new, det_new
            if iters <= 2:
                h *= 2
        if self.square and np.sign(det) != np.sign(self._nominal_det[station]):  # a start on another branch
            return IKResult(None, "branch", f"station {name}: the start is on another branch than the task's", cond)
        return IKResult(q, "ok", "", cond)

    def _stopped(self, station: int, q: np.ndarray, final, s: float, cond: float, why: str) -> IKResult:
        """Classify a continuation that stopped at fraction ``s`` of its segment."""
        name = self.NAMES[station]
        gap = self._nearest(q, final)
        if gap > REACH_TOL:
            return IKResult(
                None,
                "unreachable",
                f"station {name} is out of reach: the nearest reachable pose is {gap:.3g} m away",
                cond,
            )
        if why == "branch":
            return IKResult(
                None,
                "branch",
                f"station {name}: the Jacobian's determinant changes sign {100 * s:.3g} % of the way from the "
                "last solved placement: the configuration there is on another branch",
                cond,
            )
        return IKResult(
            None,
            "singular",
            f"station {name}: {why}: the Jacobian's condition number reaches {cond:.3g} (limit {COND_MAX:.0e}) "
            f"{100 * s:.3g} % of the way from the last solved placement",
            cond,
        )

    def unwind(self, q0: np.ndarray, qT: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same poses with the ``free`` joints (hinges without a range: angles modulo a full
        turn) taken within half a turn of the nominal ``q0``, and their travel ``qT - q0`` within
        half a turn of the task's: a station that the continuation carried around a singular
        point (the base of an arm with equal links) would otherwise make the motion turn a joint
        once more than the task does."""
        turn = 2.0 * math.pi
        n0, nT = self.nominal
        q0, qT = np.array(q0, dtype=float), np.array(qT, dtype=float)
        q0[free] -= turn * np.round((q0[free] - n0[free]) / turn)
        qT[free] -= turn * np.round(((qT[free] - q0[free]) - (nT[free] - n0[free])) / turn)
        return q0, qT

    def velocity(self, station: int, qd: np.ndarray, q_new: np.ndarray, placement: np.ndarray) -> np.ndarray:
        """Joint velocities at the moved station that give its nominal end-effector velocity
        turned with the placement (zero stays zero)."""
        qd = np.asarray(qd, dtype=float)
        if not np.any(qd):
            return np.zeros_like(qd)
        Rot, _ = self.transform(placement)
        _, Jp, Jw = self.kin.jacobians(self.nominal[station])
        v = Rot @ (Jp @ qd)
        _, _, Jr, W = self._reduced(q_new)
        rows = [self.basis.T @ v]
        if self.pose_task:
            rows.append(W.T @ (Rot @ (Jw @ qd)))
        return self._step(Jr, np.concatenate(rows))
