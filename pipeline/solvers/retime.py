"""Time-optimal retiming of a fixed path with TOPP-RA: the independent check of a minimum-time motion.

TOPP-RA (Pham and Pham, 2018; the ``toppra`` package) finds the fastest timing ``s(t)`` of a
geometric path ``q(s)`` under joint velocity, acceleration and torque limits. It cannot change
the path, so on the path of the project's minimum-time motion it must not find a meaningfully
shorter time than the project's (which optimises the path as well), and on the standard
motion's straight line it gives the industry's best timing of that path.

TOPP-RA's torque model is ``a(s) s'' + b(s) s'^2 + c(s)`` (rigid-body dynamics along the path):
it has no place for a torque linear in the joint speed, a joint's damping ``D qd = D q'(s) s'``,
nor for the smooth dry friction ``f_c tanh(qd / W)`` (:mod:`pipeline.model.friction`). On a
model with either they are taken from the previous pass's speed profile and removed from the
torque bounds, and the pass repeated until the time settles (:data:`DAMPING_PASSES`,
:data:`DAMPING_RTOL`): a fixed point of the exact constraint. (TOPP-RA evaluates the dynamics at
``qd = q'(s)``, the speed of ``s' = 1``, for its quadratic coefficient: both terms are therefore
removed from the dynamics it is given.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DAMPING_PASSES = 8
DAMPING_RTOL = 1e-6  # relative change of the time between passes that ends the iteration
GRID_POINTS = 400  # TOPP-RA's discretisation of the path
BIG = 1e12  # TOPP-RA wants finite bounds: a joint without a limit gets this one


@dataclass(frozen=True)
class Retimed:
    """TOPP-RA's fastest timing of a path: its duration, the speed profile and how it was found."""

    duration: float  # s
    grid: np.ndarray  # path parameter s in [0, 1]
    sdot: np.ndarray  # ds/dt along the grid
    passes: int  # damping fixed-point passes
    constraints: tuple[str, ...]


def _path(q_of_s, samples: int):
    import toppra as ta

    s = np.linspace(0.0, 1.0, samples)
    return ta.SplineInterpolator(s, np.asarray(q_of_s(s)).T)


def retime(
    q_of_s, limits, dynamics, damping: np.ndarray | None = None, samples: int = 401, grid_points: int = GRID_POINTS
) -> Retimed:
    """The fastest rest-to-rest timing of the path ``q_of_s(s)`` (s in [0, 1] -> (n, len(s))) within
    ``limits``' velocity, acceleration and torque bounds, torques from ``dynamics``.

    ``damping`` (per joint, N m s/rad) is the part of the dynamics linear in the joint speed,
    handled by the fixed point described in the module docstring; ``dynamics`` is called with it
    removed (``torque - damping * qd``).

    Raises:
        ValueError: the path has no feasible timing within the limits (e.g. a torque bound below
            the static torque it needs somewhere), or the limits give TOPP-RA nothing to bound.
    """
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from pipeline.model import friction

    path = _path(q_of_s, samples)
    n = limits.n
    damping = np.zeros(n) if damping is None else np.asarray(damping, dtype=float)
    coulomb = np.asarray(getattr(dynamics, "coulomb", np.zeros(n)), dtype=float)
    speed_dependent = bool(np.any(damping) or np.any(coulomb))
    names, fixed = [], []
    if np.any(limits.limited("velocity")):
        lim = np.stack([limits.lo["velocity"], limits.hi["velocity"]], 1)
        fixed.append(constraint.JointVelocityConstraint(np.nan_to_num(lim, posinf=BIG, neginf=-BIG)))
        names.append("velocity")
    if np.any(limits.limited("acceleration")):
        lim = np.stack([limits.lo["acceleration"], limits.hi["acceleration"]], 1)
        fixed.append(constraint.JointAccelerationConstraint(np.nan_to_num(lim, posinf=BIG, neginf=-BIG)))
        names.append("acceleration")
    torque_limited = bool(np.any(limits.limited("torque")))
    if torque_limited:
        names.append("torque")
    if not names:
        raise ValueError("the limits bound no velocity, acceleration or torque: no fastest timing exists")

    def rigid(q, qd, qdd):
        z = [np.asarray(x, dtype=float)[:, None] for x in (q, qd, qdd)]
        qd = z[1][:, 0]
        return dynamics.torque(*z)[:, 0] - damping * qd - friction.torque(coulomb, qd)

    grid = np.linspace(0.0, 1.0, grid_points + 1)
    F = np.vstack([np.eye(n), -np.eye(n)])
    g = np.concatenate(
        [np.nan_to_num(limits.hi["torque"], posinf=BIG), -np.nan_to_num(limits.lo["torque"], neginf=-BIG)]
    )
    speed = np.zeros(len(grid))  # ds/dt of the previous pass (for the damping torque)
    duration, passes = np.inf, 0
    for _ in range(DAMPING_PASSES if speed_dependent else 1):
        passes += 1
        cons = list(fixed)
        if torque_limited:

            def damping_torque(p, s, speed=speed):  # D qd + f_c tanh(qd / W), qd from the previous pass
                qd = p(s, 1) * np.interp(s, grid, speed)
                return damping * qd + friction.torque(coulomb, qd)

            cons.append(
                constraint.SecondOrderConstraint(
                    rigid,
                    lambda q: F,
                    lambda q: g,
                    dof=n,
                    custom_term=damping_torque if speed_dependent else None,
                    discretization_scheme=constraint.DiscretizationType.Interpolation,
                )
            )
        inst = algo.TOPPRA(cons, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
        _, sd, _ = inst.compute_parameterization(0.0, 0.0)[:3]
        sd = np.asarray(sd, dtype=float) if sd is not None else None
        if sd is None or not np.all(np.isfinite(sd)):
            raise ValueError("TOPP-RA finds no feasible timing of this path within the limits")
        new = float(np.sum(2.0 * np.diff(grid) / (sd[:-1] + sd[1:])))
        settled = abs(new - duration) <= DAMPING_RTOL * new
        duration, speed = new, sd
        if settled:
            break
    return Retimed(duration, grid, speed, passes, tuple(names))


# ---------------------------------------------------------------------------------------------
# The retimed motion, kept within the limits on the continuous motion
# ---------------------------------------------------------------------------------------------

STRETCH_CHECKS = 8  # rounds of raising T until the continuous motion is within every limit


class RetimedMotion:
    """The path ``q(s)`` moved along TOPP-RA's speed profile, stretched in time by ``stretch``.

    TOPP-RA's ``ParametrizeConstAccel``: ``s''`` is constant on each grid interval, so ``s(t)`` is
    piecewise quadratic with ``t_i`` the times of the grid points; then ``q = p(s)``, ``qd = p'(s)
    s'``, ``qdd = p''(s) s'^2 + p'(s) s''`` (the joint accelerations jump at the grid points, as
    TOPP-RA's motions do). A stretch ``k >= 1`` replays the same path ``k`` times slower (``t -> k
    t``): the limits are imposed at TOPP-RA's grid points, and between them the continuous motion
    may exceed one slightly, so :func:`retime_within` raises ``k`` until it does not."""

    def __init__(self, path, retimed: Retimed, stretch: float = 1.0):
        self.path, self.retimed, self.stretch = path, retimed, float(stretch)
        s, sd = retimed.grid, retimed.sdot
        ds = np.diff(s)
        self._dt = 2.0 * ds / (sd[:-1] + sd[1:])
        self._t = np.concatenate([[0.0], np.cumsum(self._dt)])
        self._sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        self.T = float(self._t[-1]) * self.stretch

    def scaled(self, stretch: float) -> RetimedMotion:
        return RetimedMotion(self.path, self.retimed, stretch)

    def states(self, t: np.ndarray | float) -> np.ndarray:
        """Positions, velocities and accelerations at times ``t`` in ``[0, T]``: ``(3, n, N)``."""
        k = self.stretch
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)) / k, 0.0, self._t[-1])
        i = np.clip(np.searchsorted(self._t, tt, side="right") - 1, 0, len(self._dt) - 1)
        tau = tt - self._t[i]
        s0, sd0, sdd = self.retimed.grid[i], self.retimed.sdot[i], self._sdd[i]
        s = np.clip(s0 + sd0 * tau + 0.5 * sdd * tau**2, 0.0, 1.0)
        sd = (sd0 + sdd * tau) / k
        sdd = sdd / k**2
        p0, p1, p2 = (np.asarray(self.path(s, order)).T for order in range(3))
        return np.stack([p0, p1 * sd, p2 * sd**2 + p1 * sdd])


def retime_within(
    q_of_s, limits, dynamics, damping: np.ndarray | None = None, samples: int = 401, grid_points: int = GRID_POINTS
):
    """TOPP-RA's fastest timing of the path (:func:`retime`), then the least stretch that keeps
    the continuous motion within every velocity, acceleration and torque limit (found by
    :func:`pipeline.problem.limits.usage`, raised by the square root of the worst use each round,
    which is exact for velocities and accelerations). Returns the motion and its usage.

    Raises:
        ValueError: as :func:`retime`, or the motion is still beyond a limit after
            :data:`STRETCH_CHECKS` rounds (a torque limit that gravity alone exceeds).
    """
    import math

    from pipeline.problem.limits import usage

    r = retime(q_of_s, limits, dynamics, damping, samples, grid_points)
    motion = RetimedMotion(_path(q_of_s, samples), r)
    kinds = limits.without("position", "jerk")
    for _ in range(STRETCH_CHECKS):
        use = usage(kinds, motion.states, dynamics, motion.T)
        worst = max((float(np.max(use.use[k])) for k in ("velocity", "acceleration", "torque")), default=0.0)
        if not worst > 1.0:
            return motion, usage(limits, motion.states, dynamics, motion.T)
        motion = motion.scaled(motion.stretch * math.sqrt(worst) * (1.0 + 1e-9))
    raise ValueError(f"the retimed motion stays beyond a limit after {STRETCH_CHECKS} stretches ({use.describe()})")
