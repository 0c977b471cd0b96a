"""Replaying motion programs in MuJoCo through the model's own actuators.

A motion program (a plan ``t -> (q, qd, qdd)``) is replayed on the compiled arm, stepped with RK4
by default whatever integrator the model names (``integrator`` chooses; the result says which
ran), under one of two controllers that decide the generalised force ``u`` each joint needs:

* ``"feedforward"``: open loop. Over the step ``[t_k, t_k + h]`` the joints get the inverse
  dynamics (``mj_inverse``) of the plan at the step's midpoint ``t_k + h/2``: MuJoCo holds
  ``ctrl`` over a step, and a held force matches the plan's to second order only if it is the
  midpoint's. Measured on the thesis's three tasks (motors), the drift ``max |q_sim - q_plan|``
  falls by 4.0 per halving of ``h`` and is 5e-7 to 2e-6 rad at the default step, where holding the
  force of ``t_k`` gives 3e-3 to 1e-2 rad and order 1. Nothing pulls a motor-driven arm back:
  an arm that is unstable open loop (light links held up against gravity) amplifies the step's
  error, and a model with dry friction the difference between the plan's smooth Coulomb torque
  and MuJoCo's friction loss (:mod:`pipeline.sim.judging`). A servo's control is the set-point
  that gives the force on the *plan's* state (below), so its own stiffness and damping act on
  any departure from the plan, as they do on an arm whose controller sends the plan.
* ``"computed-torque"``: closed loop, the classical law
  ``u = M(q) (qdd_p + Kd (qd_p - qd) + Kp (q_p - q)) + qfrc_bias(q, qd) - qfrc_passive(q, qd)``
  with ``M``, ``qfrc_bias`` and ``qfrc_passive`` from MuJoCo at the simulated state of ``t_k``;
  subtracting the passive force makes MuJoCo's acceleration exactly the commanded one. On a
  model with dry friction ``u`` is ``mj_inverse`` of the commanded acceleration at the simulated
  state on a copy whose only constraint is the joints' friction loss: the exact inverse of
  MuJoCo's soft friction, which on a light joint saturates only at speed (the xArm7's wrist:
  7.7 rad/s) and so is not the plan's ``f_c tanh(qd / W)`` (compensating that instead left
  0.14 rad of tracking error on the xArm7 and 0.073 on the Z1, against 1.4e-4 and 1.1e-4). Its
  soft force answers the acceleration of the integrator's explicit stage, which the implicit
  damping then changes: the inverse is taken there (without it, 4.1e-3 rad on the TIAGo's wrist,
  whose 1 N m s/rad of damping on a light link the friction loss absorbs; 1.1e-4 with it).

The model's actuators produce ``u`` (:class:`ActuatorMap`): each actuator's force is MuJoCo's
``gain * ctrl + bias`` with gain and bias affine in its length and velocity (motors of any
gear, position and velocity servos, general affine actuators), and the joint forces are the
actuator forces through their joint transmissions (``gear``). The replay solves for the
actuator forces (least norm when several actuators share a joint) and inverts each one's
affine law for ``ctrl``. A servo's force changes within a step as the state moves; its ``ctrl``
is chosen so that the force equals ``u`` at the step's middle (second order, as the held motor
force): on the plan in feedforward (the plan at the midpoint under RK4), at the simulated state
predicted to the midpoint in computed torque; under implicit(fast), whose servo damping counts
at the step's end velocity, there instead. Measured on the Menagerie-style arms with their
joints' friction loss (tests/model/test_arm_list.py's tasks): set-points from the plan keep the
feedforward replay within 1.2e-3 rad (CRX-5iA, kp 400, kv 40) and 6.9e-4 rad (FR3), where
set-points from the simulated state (which cancel the servo's stiffness: no feedback at all) let
them drift 0.31 and 1.4 rad. A control outside ``ctrlrange``, or a force outside ``forcerange`` or the
joint's ``actuatorfrcrange``, is not clipped by the replay: MuJoCo clips it, as the model says,
and the result reports it as saturation (:class:`Saturation`: actuator, first time, steps,
worst excess), so that tracking errors are never a mystery.

The analytic torque of the plan (the task's own dynamics, e.g. the compiled RNEA or the thesis's
Eqs. 8-12, or ``mj_inverse`` when none is given) is recorded at the times the controller read the
plan (the step midpoints in feedforward), so in feedforward ``max |u - analytic|`` compares the
task's dynamics with MuJoCo's on the very states that drove it.

Simulator warnings are errors: after every step MuJoCo's warning counters (bad position,
velocity, acceleration or control) and the state are checked to be finite and below MuJoCo's
``mjMAXVAL``. A divergence raises :class:`SimulationError`, one line naming the time and the joint.

Arrays are joint first: ``q[i, k]`` is joint ``i`` at time ``t[k]``; samples ``k = 0..N`` with
``t[N] = T``. Units: s; rad, rad/s, rad/s^2 and N m for hinges; m, m/s, m/s^2 and N for slides.
No logging, no plotting and no verdicts here: callers decide what the numbers mean.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model import friction
from pipeline.model.dynamics import Dynamics, MujocoDynamics
from pipeline.model.kinematics import end_effector_path
from pipeline.model.obstacles import obstacle_geoms, only_obstacle_contacts, record_contact
from pipeline.model.robot import Robot
from pipeline.sim.actuators import Saturation, _SaturationLog, actuator_map
from pipeline.sim.judging import FrictionComparison, friction_comparison, friction_model
from pipeline.sim.stepping import (
    DEFAULT_TIME_LIMIT,
    INTEGRATORS,
    Clock,
    IntegratorChoice,
    choose_integrator,
    integrator_name,
)
from pipeline.trajectory import Trajectory
from pipeline.util import budget

CONTROLLERS = ("feedforward", "computed-torque")


# Computed-torque gains: each joint's error obeys e'' + Kd e' + Kp e = 0, critically damped
# (Kd = 2 sqrt(Kp)) at the natural frequency DEFAULT_BANDWIDTH. At 100 rad/s (16 Hz) the
# loop is stiff enough that the error left by holding the torque over a step, about
# (h/2) * jerk / Kp, is some 1e-5 rad; and DEFAULT_BANDWIDTH * DEFAULT_DT = 0.05, so the sampled
# loop behaves as the continuous one (half a step of hold delay costs 0.025 rad of phase).
# Measured: 50 rad/s gives 2.5e-5 to 5e-5 rad, 200 rad/s 1.6e-6 to 3.3e-6 rad.
DEFAULT_BANDWIDTH = 100.0  # rad/s
DEFAULT_KP = DEFAULT_BANDWIDTH**2  # 1/s^2
DEFAULT_KD = 2.0 * DEFAULT_BANDWIDTH  # 1/s

# A plan: times (N,) -> (q, qd, qdd), each (n, N); a plan that takes one time at a time and
# returns (n,) arrays is accepted too (it is called once per sample).
Plan = Callable[[Any], Any]

_MAX_VALUE = mujoco.mjMAXVAL  # MuJoCo resets a state beyond this: treat it as divergence
_QUANTITIES = ("position", "velocity", "acceleration", "torque")
_UNITS = {"hinge": ("rad", "rad/s", "rad/s^2", "N m"), "slide": ("m", "m/s", "m/s^2", "N")}
_WARNINGS = {  # MuJoCo warning -> (index in _QUANTITIES, the array its lastinfo index refers to)
    mujoco.mjtWarning.mjWARN_BADQPOS: (0, "qpos"),
    mujoco.mjtWarning.mjWARN_BADQVEL: (1, "dof"),
    mujoco.mjtWarning.mjWARN_BADQACC: (2, "dof"),
    mujoco.mjtWarning.mjWARN_BADCTRL: (3, "actuator"),
}


class SimulationError(InputError):
    """The simulation diverged; the one-line message names the time (s) and the joint."""


# ---------------------------------------------------------------------------------------------
# What can be simulated
# ---------------------------------------------------------------------------------------------


# an integrator asked for by name; None (the default) chooses from the model (see
# pipeline.sim.stepping): RK4 on the thesis's arms and any arm without stiff damping or servos
DEFAULT_INTEGRATOR = "rk4"


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


@dataclass
class SimulationResult:
    """One simulated replay of a plan. Arrays are ``(n, N + 1)``, samples at ``t`` (``(N + 1,)``).

    ``q``, ``qd`` are the simulated state and ``qdd`` MuJoCo's acceleration there
    (``data.qacc``) under the force applied from that sample on. ``tau`` is the generalised
    force the controller asked the actuators for over ``[t[k], t[k + 1]]`` (for motors exactly
    what MuJoCo applied, ``tau_actuator``; a servo's force moves within the step, see the module
    docstring); ``tau_analytic`` is the analytic torque of the plan at ``t_torque``,
    the times the controller read the plan for ``tau`` (step midpoints in feedforward, ``t`` in
    computed torque). The last sample's torques are what the controller gives at ``T``; they
    are recorded, not applied (the simulation ends there). ``dt`` is the step used: the one
    asked for, shortened if needed so that a whole number of steps ends exactly at ``T``.
    """

    controller: str
    dt: float
    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    q_plan: np.ndarray
    qd_plan: np.ndarray
    qdd_plan: np.ndarray
    t_torque: np.ndarray
    tau_analytic: np.ndarray
    analytic_name: str
    kp: np.ndarray | None = None  # per joint, computed torque only
    kd: np.ndarray | None = None
    integrator: str = DEFAULT_INTEGRATOR  # what ran
    model_integrator: str = DEFAULT_INTEGRATOR  # what the model names
    tau_actuator: np.ndarray | None = None  # qfrc_actuator MuJoCo applied at each sample's state
    saturation: list[Saturation] = field(default_factory=list)
    integrator_choice: IntegratorChoice | None = None  # the integrator and step, and why
    friction: FrictionComparison | None = None  # the plan's dry friction against MuJoCo's (None: none)
    joint_kinds: tuple[str, ...] = ()
    wall_seconds: float = 0.0  # the stepping loop's run time
    # a model with obstacles replays with contacts on: steps in contact with one, and the first
    contacts: dict[str, Any] | None = None

    @property
    def max_torque_error(self) -> np.ndarray:
        """Per joint, ``max_k |tau - tau_analytic|`` (N m or N).

        In feedforward both are torques of the same planned states, so this checks the
        analytic equations against MuJoCo; in computed torque it is the feedback's share.
        """
        return np.max(np.abs(self.tau - self.tau_analytic), axis=1)

    @property
    def max_tracking_error(self) -> np.ndarray:
        """Per joint, ``max_k |q_sim - q_plan|`` (rad or m)."""
        return np.max(np.abs(self.q - self.q_plan), axis=1)

    @property
    def rms_tracking_error(self) -> np.ndarray:
        """Per joint, the root mean square of ``q_sim - q_plan`` over the samples (rad or m)."""
        return np.sqrt(np.mean((self.q - self.q_plan) ** 2, axis=1))

    @property
    def end_position_error(self) -> np.ndarray:
        """Per joint, ``|q_sim(T) - q_plan(T)|`` (rad or m)."""
        return np.abs(self.q[:, -1] - self.q_plan[:, -1])

    @property
    def end_velocity_error(self) -> np.ndarray:
        """Per joint, ``|qd_sim(T) - qd_plan(T)|`` (rad/s or m/s)."""
        return np.abs(self.qd[:, -1] - self.qd_plan[:, -1])

    @property
    def integrator_overridden(self) -> bool:
        return self.integrator != self.model_integrator

    def to_dict(self) -> dict[str, Any]:
        """The validation figures, JSON-ready (per-joint lists of floats)."""
        return {
            "controller": self.controller,
            "dt": float(self.dt),
            "integrator": self.integrator,
            "model_integrator": self.model_integrator,
            "integrator_overridden": self.integrator_overridden,
            "saturated": bool(self.saturation),
            "saturation": [e.to_dict() for e in self.saturation],
            "max_torque_error": self.max_torque_error.tolist(),
            "max_tracking_error": self.max_tracking_error.tolist(),
            "rms_tracking_error": self.rms_tracking_error.tolist(),
            "end_position_error": self.end_position_error.tolist(),
            "end_velocity_error": self.end_velocity_error.tolist(),
            "integrator_choice": self.integrator_choice.to_dict() if self.integrator_choice else None,
            "friction": self.friction.to_dict() if self.friction else None,
            "wall_seconds": float(self.wall_seconds),
            "contacts": self.contacts,
        }

    def to_trajectory(self, robot: Robot) -> Trajectory:
        """The simulated motion as a :class:`~pipeline.trajectory.Trajectory` named "simulation"."""
        return Trajectory(
            name="simulation",
            t=self.t,
            q=self.q,
            qd=self.qd,
            qdd=self.qdd,
            tau=self.tau,
            joint_names=self.joint_names,
            ee=end_effector_path(robot, self.q),
            tau_analytic=self.tau_analytic,
            meta={
                "controller": self.controller,
                "dt": self.dt,
                "analytic": self.analytic_name,
                # the plan's time of tau and tau_analytic is t + this (the step midpoint in
                # feedforward, 0 in computed torque), except the last sample's: T
                "torque_time_offset": float(self.t_torque[0] - self.t[0]),
                "integrator": self.integrator,
                **({"kp": self.kp.tolist(), "kd": self.kd.tolist()} if self.kp is not None else {}),
            },
        )


# ---------------------------------------------------------------------------------------------
# Simulation
# ---------------------------------------------------------------------------------------------


def _sample_plan(plan: Plan, t: np.ndarray, n: int) -> np.ndarray:
    """The plan at times t as one ``(3, n, N)`` array, vectorised if the plan allows it."""
    try:
        z = np.asarray(plan(t), dtype=float)
    except (TypeError, ValueError):  # a plan written for one time at a time
        z = None
    if z is not None and z.shape == (3, n, len(t)):
        return z
    columns = []
    for tk in t:
        zk = np.asarray(plan(float(tk)), dtype=float)
        if zk.size != 3 * n:
            raise ValueError(f"plan(t) must return (q, qd, qdd), each of shape ({n},); got shape {zk.shape}")
        columns.append(zk.reshape(3, n))
    return np.stack(columns, axis=-1)


def _gains(key: str, value: float | Sequence[float], n: int) -> np.ndarray:
    g = np.asarray(value, dtype=float)
    if g.ndim > 1 or g.size not in (1, n) or not np.all(np.isfinite(g)) or np.any(g < 0):
        raise InputError(f"{key}: expected a finite gain >= 0, or one per joint ({n}), got {value!r}")
    return np.broadcast_to(g.ravel() if g.ndim else g, (n,)).copy()


def _check_plan(robot: Robot, t: np.ndarray, z: np.ndarray) -> None:
    bad = ~np.isfinite(z).all(axis=0)  # (n, N)
    if np.any(bad):
        k = int(np.argmax(bad.any(axis=0)))
        joint = int(np.argmax(bad[:, k]))
        raise InputError(f"the plan is not finite at t = {t[k]:.6g} s, joint '{robot.joint_names[joint]}'")


def _bad_value(robot: Robot, state: np.ndarray) -> tuple[int, str]:
    """The first joint and quantity of ``state`` (``(4, n)``: q, qd, qdd, torque) out of range."""
    bad = ~(np.abs(state) <= _MAX_VALUE)  # NaN compares False: caught too
    which, joint = (int(i[0]) for i in np.nonzero(bad))
    unit = _UNITS[robot.joint_kinds[joint]][which]
    return joint, f"{_QUANTITIES[which]} is {state[which, joint]:.3g} {unit}"


def _divergence(robot: Robot, controller: str, t: float, joint: int, what: str, h: float) -> SimulationError:
    return SimulationError(
        f"{robot.path}: the {controller} simulation diverged at t = {t:.6g} s: joint "
        f"'{robot.joint_names[joint]}' {what} (time step {h:.3g} s)"
    )


def _from_warning(robot: Robot, d: mujoco.MjData) -> tuple[int, str] | None:
    """The joint and quantity of the first MuJoCo warning raised, from its ``lastinfo`` index."""
    m = robot.model
    for warning, (which, kind) in _WARNINGS.items():
        info = d.warning[int(warning)]
        if info.number == 0:
            continue
        index = int(info.lastinfo)
        if kind == "qpos":
            joint = int(np.searchsorted(m.jnt_qposadr, index, side="right") - 1)
        elif kind == "dof":
            joint = int(m.dof_jntid[index])
        else:
            joint = int(m.actuator_trnid[index, 0])
        unit = _UNITS[robot.joint_kinds[joint]][which]
        return joint, f"{_QUANTITIES[which]} is not finite or beyond {_MAX_VALUE:.0e} {unit} ({warning.name})"
    return None


_WARNING_IDS = tuple(int(w) for w in _WARNINGS)


def _warned(d: mujoco.MjData) -> bool:
    w = d.warning
    return bool(
        w[_WARNING_IDS[0]].number or w[_WARNING_IDS[1]].number or w[_WARNING_IDS[2]].number or w[_WARNING_IDS[3]].number
    )


def simulate(
    robot: Robot,
    plan: Plan,
    T: float,
    controller: str = "feedforward",
    dt: float | None = None,
    kp: float | Sequence[float] = DEFAULT_KP,
    kd: float | Sequence[float] = DEFAULT_KD,
    analytic: Dynamics | None = None,
    integrator: str | None = None,
    time_limit: float | None = DEFAULT_TIME_LIMIT,
    progress: Callable[[str], None] | None = None,
) -> SimulationResult:
    """Replay ``plan`` on ``robot`` from ``t = 0`` to ``T`` under ``controller``.

    Args:
        robot: the compiled arm; its data is reset, stepped and left at ``T`` (its time step
            and integrator are restored afterwards).
        plan: ``plan(t) -> (q, qd, qdd)`` for an array of times (each ``(n, N)``), or for one
            time (each ``(n,)``); SI units. The simulation starts at the plan's ``q, qd`` at 0.
        T: duration, s.
        controller: ``"feedforward"`` or ``"computed-torque"`` (see the module docstring).
        dt: time step, s (default: chosen with the integrator from the model, see
            :func:`~pipeline.sim.stepping.choose_integrator`); shortened if needed so that a whole
            number of steps ends at ``T``.
        kp, kd: computed-torque gains, 1/s^2 and 1/s, one value or one per joint.
        analytic: the dynamics whose torque of the plan is recorded beside the applied one (the
            task's own, e.g. the compiled RNEA or the thesis's equations); ``mj_inverse`` of the
            plan is recorded when None.
        integrator: ``"rk4"``, ``"euler"``, ``"implicit"``, ``"implicitfast"``, ``"model"`` for
            the model's own, or None (default) to choose from the model.
        time_limit: s; a replay predicted (after 100 steps) to take longer stops with
            :class:`~pipeline.sim.stepping.ReplayTooLongError`; None: no bound.
        progress: called with a line of progress every few seconds of a long replay.

    Raises:
        InputError: the model's actuators cannot be driven (:func:`actuator_map`), a setting is
            out of range, the plan is not finite, or the replay would take too long.
        SimulationError: the simulation diverged (time and joint named).
    """
    acts = actuator_map(robot)
    if controller not in CONTROLLERS:
        raise InputError(f"unknown controller {controller!r}: expected one of {', '.join(CONTROLLERS)}")
    if integrator is not None and integrator not in (*INTEGRATORS, "model"):
        raise InputError(f"unknown integrator {integrator!r}: expected one of {', '.join(INTEGRATORS)}, model")
    for key, value in (("T", T), ("dt", dt)):
        if value is None and key == "dt":
            continue
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise InputError(f"{key}: expected a positive number of seconds, got {value!r}")
    choice = choose_integrator(robot, acts, integrator, dt)
    n = robot.n
    if analytic is not None and analytic.n != n:
        raise ValueError(f"analytic dynamics has {analytic.n} joints, the robot {n}")
    feedback = controller == "computed-torque"
    kp_j, kd_j = (_gains("kp", kp, n), _gains("kd", kd, n)) if feedback else (None, None)

    steps = max(1, math.ceil(T / choice.dt - 1e-9))  # the tolerance keeps T/dt = 900.0000001 at 900
    # every step keeps the plan, the state, the torques (three kinds) and the tracking error
    budget.check(budget.samples(n, steps + 1, 12, f"T / dt = {T:g} s / {choice.dt:g} s ({steps} steps)"))
    h = T / steps
    t = h * np.arange(steps + 1)
    t[-1] = T
    # feedforward reads the plan at step midpoints (second order for a force held over a step)
    t_torque = np.append(t[:-1] + 0.5 * h, T) if not feedback else t
    z = _sample_plan(plan, t, n)
    z_torque = _sample_plan(plan, t_torque, n) if not feedback else z
    _check_plan(robot, t, z)
    _check_plan(robot, t_torque, z_torque)
    inverse = MujocoDynamics(robot)
    reference = analytic or inverse
    tau_analytic = reference.torque(z_torque[0], z_torque[1], z_torque[2])
    m = robot.model
    f_c = friction.coulomb(m)
    tau_plan = None
    if not feedback or np.any(f_c):  # the plan's feedforward torque: applied, or compared
        tau_plan = tau_analytic if reference is inverse else inverse.torque(z_torque[0], z_torque[1], z_torque[2])
    dry = friction_comparison(robot, t_torque, z_torque, tau_plan, h) if np.any(f_c) else None

    d = mujoco.MjData(m)  # private data: the robot's own is never disturbed
    model_integrator = integrator_name(m.opt.integrator)
    ran = choice.integrator
    servo = acts.state_dependent
    # Integrators other than RK4 hold the forces of the step's start, and treat some velocity
    # derivatives implicitly: M a = f + h qDeriv a. The joints' damping is among them (Euler,
    # unless disabled, and implicit(fast)), so the actuators also supply h damping a, which makes
    # MuJoCo's acceleration the one asked for; a servo's kv is among them under implicit(fast),
    # where its force counts at the step's end velocity qd + h a, so its control aims there.
    implicit = ran in ("implicit", "implicitfast")
    euler_damping = ran == "euler" and not int(m.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    B = h * m.dof_damping[:n] if (implicit or euler_damping) and np.any(m.dof_damping) else None
    # computed torque on a model with dry friction: its friction loss, alone among the constraints
    dry_model = friction_model(m, h) if feedback and np.any(f_c) else None
    fd = mujoco.MjData(dry_model) if dry_model is not None else None
    # ... whose soft force answers the acceleration of the integrator's explicit stage, which the
    # implicit terms then turn into the step's: h D_imp a more than the commanded a, D_imp the
    # damping integrated implicitly (the joints', and under implicit(fast) the servos' kv)
    D_imp = None
    if dry_model is not None and (implicit or euler_damping):
        D_imp = h * m.dof_damping[:n].copy()
        if implicit and servo:
            np.add.at(D_imp, acts.dof, -h * acts.gear**2 * acts.bias[2])
        if not np.any(D_imp):
            D_imp = None
    shift = np.zeros((1, m.nv))
    log = _SaturationLog(acts, robot.joint_names)
    u = np.zeros(n)
    ask = np.zeros(n)
    saved = (float(m.opt.timestep), int(m.opt.integrator), int(m.opt.disableflags))
    m.opt.timestep = h
    m.opt.integrator = int(INTEGRATORS[ran])
    obstacles = {g: name for name, g in obstacle_geoms(m).items()}
    touched = {"on": True, "steps": 0, "first": None} if obstacles else None
    restore_contacts = only_obstacle_contacts(m) if obstacles else None
    at = 0.0  # the time of the state being checked, for the error message
    # views into the data, and rows of per-sample records: the loop is Python, so every
    # attribute lookup and small array operation it saves counts
    qpos, qvel, qacc, qfrc_act, qfrc_bias, qfrc_passive = (
        d.qpos,
        d.qvel,
        d.qacc,
        d.qfrc_actuator,
        d.qfrc_bias,
        d.qfrc_passive,
    )
    rec = np.empty((5, steps + 1, n))  # q, qd, qdd, tau, tau_actuator
    plan_rows = np.ascontiguousarray(z.transpose(2, 0, 1))  # (N, 3, n)
    ff_rows = None if feedback else np.ascontiguousarray(tau_plan.T)
    mid_acc = None if feedback else np.ascontiguousarray(z_torque[2].T)
    mid_state = None if feedback else np.ascontiguousarray(z_torque.transpose(2, 0, 1))  # (N, 3, n)
    limit2 = _MAX_VALUE**2
    if progress is not None:  # the choice, before a replay that may take a while
        progress(f"simulate: {ran}, dt = {h:.4g} s, {steps} steps: {choice.reason}")
    clock = Clock(steps, T, choice, time_limit, progress)
    try:
        qpos[:] = z[0, :, 0]
        qvel[:] = z[1, :, 0]
        for k in range(steps + 1):
            clock.tick(k)
            at = t[k]
            # position- and velocity-dependent quantities (M, bias, passive) at the state of t_k
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            if touched is not None and d.ncon:
                record_contact(m, d, obstacles, touched, at)
            if feedback:
                zk = plan_rows[k]
                accel = zk[2] + kd_j * (zk[1] - qvel) + kp_j * (zk[0] - qpos)
                if dry_model is None:
                    mujoco.mj_mulM(m, d, u, accel)  # dof order = joint order for hinge and slide joints
                    u += qfrc_bias
                    u -= qfrc_passive
                else:
                    # the same, plus MuJoCo's own friction loss at the simulated state for the
                    # commanded acceleration: mj_inverse of the friction-only copy, the exact
                    # inverse of its soft constraint (the plan's smooth Coulomb torque is not what
                    # MuJoCo applies: a light joint's friction loss saturates only at speed)
                    fd.qpos[:], fd.qvel[:], fd.qacc[:] = qpos, qvel, accel
                    mujoco.mj_inverse(dry_model, fd)
                    u[:] = fd.qfrc_inverse
            else:
                accel = mid_acc[k]
                u[:] = ff_rows[k]
            ask[:] = u
            if D_imp is not None:
                # the force of the explicit stage: the inverse at its acceleration a + M^-1 D_imp a
                # (the friction's share of the implicit terms' extra force is not linear in it);
                # the servos' kv share is given by aiming their control at the step's end velocity
                mujoco.mj_solveM(m, d, shift, (D_imp * accel)[None, :])
                fd.qacc[:] = accel + shift[0]
                mujoco.mj_inverse(dry_model, fd)
                ask[:] = fd.qfrc_inverse
                if implicit and servo:
                    np.add.at(ask, acts.dof, h * acts.gear**2 * acts.bias[2] * accel[acts.dof])
            elif B is not None:
                ask += B * accel
            if servo and k < steps and not feedback:
                # open loop: the set-point that gives the force on the plan's state where the
                # integrator counts it, so that the servo's own stiffness and damping act on any
                # departure from the plan, as they do when its controller sends the plan
                if implicit:  # the position at the step's start, the velocity at its end
                    q_at, qd_at = plan_rows[k, 0], plan_rows[k + 1, 1]
                elif ran == "euler":
                    q_at, qd_at = plan_rows[k, 0], plan_rows[k, 1]
                else:  # RK4: the plan at the step's middle
                    q_at, qd_at = mid_state[k, 0], mid_state[k, 1]
            elif servo and k < steps:  # the force is state-dependent: aim where the integrator counts it
                if implicit:
                    q_at, qd_at = qpos, qvel + h * accel
                elif ran == "euler":
                    q_at, qd_at = qpos, qvel
                else:  # RK4: the step's predicted middle
                    q_at, qd_at = qpos + 0.5 * h * qvel, qvel + 0.5 * h * accel
            else:
                q_at, qd_at = qpos, qvel
            ctrl = acts.controls(ask, q_at, qd_at)
            if log.active:
                log.check(at, ctrl, q_at, qd_at)
            d.ctrl[:] = ctrl
            mujoco.mj_fwdActuation(m, d)
            mujoco.mj_fwdAcceleration(m, d)
            mujoco.mj_fwdConstraint(m, d)
            r = rec[:, k]
            r[0], r[1], r[2], r[3], r[4] = qpos, qvel, qacc, u, qfrc_act
            # NaN fails the comparison too (MuJoCo checks the state itself, see below)
            if not float(u @ u) <= limit2 or not float(ctrl @ ctrl) <= limit2:
                raise _divergence(robot, controller, at, *_bad_value(robot, np.stack([qpos, qvel, qacc, u])), h)
            if k < steps:
                at = t[k + 1]
                mujoco.mj_step(m, d)
                # MuJoCo checks every step's position, velocity and acceleration against mjMAXVAL
                # and resets the data if one is bad (time back to 0): its warning counters tell which
                if d.time < 0.5 * at:
                    culprit = _from_warning(robot, d)
                    joint, what = culprit if culprit else _bad_value(robot, np.stack([qpos, qvel, qacc, u]))
                    raise _divergence(robot, controller, at, joint, what, h)
    finally:
        m.opt.timestep, m.opt.integrator, m.opt.disableflags = saved
        if restore_contacts is not None:
            restore_contacts()

    q, qd, qdd, tau, tau_act = (np.ascontiguousarray(a.T) for a in rec)
    return SimulationResult(
        controller=controller,
        dt=h,
        joint_names=robot.joint_names,
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        q_plan=z[0],
        qd_plan=z[1],
        qdd_plan=z[2],
        t_torque=t_torque,
        tau_analytic=tau_analytic,
        analytic_name=reference.name,
        kp=kp_j,
        kd=kd_j,
        integrator=ran,
        model_integrator=model_integrator,
        tau_actuator=tau_act,
        saturation=log.report(),
        integrator_choice=choice,
        friction=dry,
        joint_kinds=robot.joint_kinds,
        wall_seconds=clock.stop(),
        contacts=touched,
    )
