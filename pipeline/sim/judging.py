"""What a replay's numbers mean: its friction against MuJoCo's, and its errors against a tolerance.

**Friction** (:func:`friction_comparison`). The dynamics give a joint's dry friction as the smooth
``f_c tanh(qd / W)`` (:mod:`pipeline.model.friction`); MuJoCo's own is a soft constraint, whose
force in ``mj_inverse`` is ``-(qdd + b qd) / R`` clipped to ``f_c``: ``b = 2 / (dmax
timeconst)`` from the joint's ``solref`` and ``solimp`` (105 1/s by default), ``R = (1 - d0) /
d0`` times the joint's inverse inertia at ``qpos0`` (``dof_invweight0``) its softness. The
comparison is the feedforward torque of the plan (``mj_inverse`` without constraints plus the
smooth friction: what the replay applies) against ``mj_inverse`` of the model with its friction
loss on (its joint limits, contacts and equalities off: friction alone) on the same planned
states: what MuJoCo's friction actually takes. Near rest they differ by construction, by up to
``2 f_c``: the smooth sign is below 1 there, and MuJoCo's friction opposes ``qdd + b qd``, which
takes the acceleration's sign as a joint decelerates into rest. The rest band is therefore
``|qd| < k W`` (``k`` = :data:`REST_BAND`) and, where ``qdd`` opposes ``qd``, ``|qd| < 2 |qdd| /
b`` (the last ``2 / b``, 19 ms, before the joint would stop at that deceleration). Outside it, a
joint whose friction saturates agrees within ``f_c (1 - tanh k)``, 5e-3 ``f_c``; the stated bound
is :data:`FRICTION_RTOL` = 1e-2 ``f_c`` (tested on the 2R arm with ``frictionloss`` 0.8, measured
4.9e-3). MuJoCo's friction saturates only beyond ``|qd| = R f_c / b`` (``saturation_speed``): a
light joint may never get there (the xArm7's wrist, 0.14 g m^2 and 1 N m: 7.7 rad/s), and then
takes a fraction of ``f_c``, which the difference shows.

**Tolerance** (:func:`judge`). A replay is within tolerance when, on every joint, the tracking
error ``max |q_sim - q_plan|`` and the end error ``|q_sim(T) - q_plan(T)|`` are at most the
tolerance (rad or m), and the end velocity error at most :data:`VELOCITY_PER_POSITION` times it
(rad/s or m/s: a velocity error that, over a tenth of a second of coasting, moves the joint by
the tolerance). The defaults (:data:`DEFAULT_TOLERANCE`) are set from measured replays, see there.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from pipeline.model import friction
from pipeline.model.robot import Robot


class SimulationResult(Protocol):
    """What :func:`judge` reads of a :class:`pipeline.sim.simulate.SimulationResult` (a protocol,
    so that this module, which the replay imports, does not import it back)."""

    controller: str
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    max_tracking_error: np.ndarray
    end_position_error: np.ndarray
    end_velocity_error: np.ndarray


REST_BAND = 3.0  # k: |qd| < k W counts as rest (tanh(k) = 0.995 of the sign)
FRICTION_RTOL = 1e-2  # outside the band, |applied - MuJoCo's| <= this times f_c where friction saturates

# Default tolerances, rad (m for slides). Computed torque: measured tracking errors at the chosen
# step are 6e-6 to 1.3e-5 rad on the thesis's tasks, 2.9e-4 rad on the Panda's jerkiest optimum;
# 1e-3 rad (0.06 degrees) leaves that margin and still fails a replay whose arm does not do what
# the plan says (a saturated actuator, friction the controller does not know). Feedforward is
# open loop: nothing pulls the arm back, and an unstable arm (an inverted pendulum under gravity)
# amplifies any difference between the model and MuJoCo; measured drifts are 5e-7 to 2e-6 rad
# on the thesis's tasks; 1e-2 rad (0.6 degrees) is the drift bound, and the 4.5 rad a Kinova arm
# drifted under open-loop servos fails it by far.
DEFAULT_TOLERANCE = {"computed-torque": 1e-3, "feedforward": 1e-2}
VELOCITY_PER_POSITION = 100.0  # 1/s: the end velocity tolerance is this times the tolerance


# ---------------------------------------------------------------------------------------------
# Friction
# ---------------------------------------------------------------------------------------------


@dataclass
class FrictionComparison:
    """Per joint: the dry friction ``coulomb`` (N m or N), the largest ``|applied - MuJoCo's|``
    along the plan and its time, and the same outside the rest band (``nan`` and ``None`` where
    the joint never leaves it); MuJoCo's ``b`` per joint (``damping_b``, 1/s), and the speed beyond
    which its friction saturates (``saturation_speed``, rad/s or m/s)."""

    joint_names: tuple[str, ...]
    coulomb: np.ndarray
    max_difference: np.ndarray
    at: np.ndarray
    max_difference_moving: np.ndarray
    at_moving: np.ndarray
    damping_b: np.ndarray
    saturation_speed: np.ndarray
    rest_band: float  # k W, rad/s (m/s)
    tolerance: float = FRICTION_RTOL

    @property
    def within(self) -> bool:
        """Whether, outside the rest band, every joint is within :data:`FRICTION_RTOL` of its f_c."""
        excess = np.nan_to_num(self.max_difference_moving) - self.tolerance * self.coulomb
        return bool(np.all(excess <= 1e-12))

    def to_dict(self) -> dict[str, Any]:
        def floats(a: np.ndarray) -> list[float | None]:
            return [None if not math.isfinite(x) else float(x) for x in a]

        return {
            "coulomb": floats(self.coulomb),
            "max_difference": floats(self.max_difference),
            "at": floats(self.at),
            "max_difference_moving": floats(self.max_difference_moving),
            "at_moving": floats(self.at_moving),
            "rest_band": self.rest_band,
            "damping_b": floats(self.damping_b),
            "saturation_speed": floats(self.saturation_speed),
            "rtol": self.tolerance,
            "within_rtol": self.within,
        }


def friction_model(m: mujoco.MjModel, h: float) -> mujoco.MjModel:
    """A copy of the model whose only constraints are its joints' friction loss, at step ``h``
    (MuJoCo's reference acceleration is safeguarded against steps beyond half its time constant)."""
    c = copy.copy(m)
    D = mujoco.mjtDisableBit
    c.opt.disableflags |= int(D.mjDSBL_CONTACT) | int(D.mjDSBL_LIMIT) | int(D.mjDSBL_EQUALITY)
    c.opt.timestep = h
    return c


def friction_comparison(
    robot: Robot, t: np.ndarray, z: np.ndarray, applied: np.ndarray, h: float
) -> FrictionComparison | None:
    """The plan's feedforward torque ``applied`` (``(n, N)``, at times ``t`` and planned states
    ``z``, ``(3, n, N)``) against MuJoCo's friction loss (see the module docstring); None when
    the model has no dry friction."""
    m = robot.model
    f_c = friction.coulomb(m)
    if not np.any(f_c):
        return None
    c = friction_model(m, h)
    d = mujoco.MjData(c)
    needed = np.empty_like(applied)
    for k in range(len(t)):
        d.qpos[:], d.qvel[:], d.qacc[:] = z[0][:, k], z[1][:, k], z[2][:, k]
        mujoco.mj_inverse(c, d)
        needed[:, k] = d.qfrc_inverse
    diff = np.abs(applied - needed)
    dof = m.jnt_dofadr[: robot.n]
    timeconst = np.maximum(m.dof_solref[dof, 0], 2 * h)  # MuJoCo's safeguard (refsafe)
    b = 2.0 / (m.dof_solimp[dof, 1] * timeconst)
    band = REST_BAND * friction.FRICTION_SMOOTHING
    qd, qdd = z[1], z[2]
    stopping = (qd * qdd < 0) & (np.abs(qd) < 2.0 * np.abs(qdd) / b[:, None])  # decelerating into rest
    moving = (np.abs(qd) >= band) & ~stopping & (f_c[:, None] > 0)
    d0 = m.dof_solimp[dof, 0]
    softness = (1.0 - d0) / d0 * m.dof_invweight0[dof]  # MuJoCo's R
    worst = np.argmax(diff, axis=1)
    masked = np.where(moving, diff, -1.0)
    worst_moving = np.argmax(masked, axis=1)
    rows = np.arange(robot.n)
    any_moving = moving.any(axis=1)
    return FrictionComparison(
        joint_names=robot.joint_names,
        coulomb=f_c,
        max_difference=diff[rows, worst],
        at=t[worst],
        max_difference_moving=np.where(any_moving, diff[rows, worst_moving], np.nan),
        at_moving=np.where(any_moving, t[worst_moving], np.nan),
        damping_b=b,
        saturation_speed=softness * f_c / b,
        rest_band=band,
    )


# ---------------------------------------------------------------------------------------------
# Tolerance
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """A replay judged against its tolerance: ``within``, and the worst excess (joint, what,
    error, limit) when it is not."""

    tolerance: float
    velocity_tolerance: float
    source: str
    within: bool
    joint: str | None = None
    quantity: str | None = None
    error: float | None = None
    limit: float | None = None
    unit: str | None = None
    contact: dict | None = None  # the first contact with an obstacle (a replay that touched one)

    def message(self) -> str:
        """One line naming the joint, the error and the tolerance (or the obstacle touched)."""
        if self.contact is not None:
            c = self.contact
            return (
                f"the replay touched obstacle {c['obstacle']!r} ({c['geom']}, at t = {c['t']:.4g} s, "
                f"{c['depth']:.3g} m deep)"
            )
        return (
            f"the replay is beyond its tolerance: joint '{self.joint}' {self.quantity} {self.error:.3g} {self.unit} "
            f"> {self.limit:.3g} {self.unit} (tolerance {self.tolerance:g} from {self.source}; "
            "set it with --tolerance or [simulation] tolerance)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "tolerance": self.tolerance,
            "velocity_tolerance": self.velocity_tolerance,
            "tolerance_source": self.source,
            "within_tolerance": self.within,
            **({"worst": self.message()} if not self.within else {}),
        }


def judge(result: SimulationResult, tolerance: float | None = None, source: str = "the default") -> Verdict:
    """``result`` against ``tolerance`` (rad or m; default :data:`DEFAULT_TOLERANCE` of its
    controller): the largest error relative to its limit decides which is named."""
    tol = DEFAULT_TOLERANCE[result.controller] if tolerance is None else float(tolerance)
    vtol = VELOCITY_PER_POSITION * tol
    checks = (
        ("tracking error", result.max_tracking_error, tol, 0),
        ("end position error", result.end_position_error, tol, 0),
        ("end velocity error", result.end_velocity_error, vtol, 1),
    )
    worst = None
    for what, errors, limit, which in checks:
        bad = ~(errors <= limit)  # NaN is beyond any tolerance
        if not np.any(bad):
            continue
        ratio = np.where(np.isfinite(errors), errors / limit, np.inf)
        j = int(np.argmax(ratio))
        if worst is None or ratio[j] > worst[0]:
            worst = (ratio[j], j, what, float(errors[j]), limit, which)
    touched = (result.contacts or {}).get("first")
    if worst is None and touched is None:
        return Verdict(tol, vtol, source, True)
    if worst is None or touched is not None:
        return Verdict(tol, vtol, source, False, contact=touched)
    _, j, what, error, limit, which = worst
    units = {"hinge": ("rad", "rad/s"), "slide": ("m", "m/s")}
    kind = result.joint_kinds[j] if result.joint_kinds else "hinge"
    return Verdict(tol, vtol, source, False, result.joint_names[j], what, error, limit, units[kind][which])
