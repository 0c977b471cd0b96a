"""How a replay drives a model's actuators, and what they could not give.

Each actuator's force is MuJoCo's ``gain * ctrl + bias`` with gain and bias affine in its length
and velocity (motors of any gear, position and velocity servos, general affine actuators); the
joint forces are the actuator forces through their joint transmissions (``gear``).
:class:`ActuatorMap` holds that map; :func:`actuator_map` builds it (or refuses a model the
replay cannot drive, in one line); :class:`Saturation` records an actuator asked for more than
its limits allow.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model.robot import Robot

# The models' own time step (models/*.xml, timestep="0.0005"). Measured at this step on the
# thesis's three tasks: computed-torque tracking error 6e-6 to 1.3e-5 rad with the default gains,
# feedforward drift 5e-7 to 2e-6 rad, 40-65 ms per simulation (900-1400 steps). Halving it
# halves the computed-torque error (the held torque lags the plan by up to one step) and
# quarters the drift; doubling it (1e-3 s) still tracks within 3e-5 rad. A motion of large jerk
# tracks worse: the Panda's effort optimum within its limits (33 B-spline terms, jerk up to
# 35 000 rad/s^3) 2.9e-4 rad at this step, 5.8e-4 at 1e-3 s, 1.1e-3 at 2e-3 s.
DEFAULT_DT = 5e-4  # s

_TRANSMISSIONS = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))


@dataclass(frozen=True, eq=False)
class ActuatorMap:
    """How the replay drives a model's actuators (see the module docstring). Per actuator ``a``:
    the dof it acts on, its gear, gain ``g0 + g1 L + g2 V`` and bias ``b0 + b1 L + b2 V`` in its
    length ``L = gear q`` and velocity ``V = gear qd``, and its limits; ``distribute`` maps joint
    forces to actuator forces (``f = distribute @ u``, least norm)."""

    names: tuple[str, ...]
    dof: np.ndarray
    gear: np.ndarray
    gain: np.ndarray  # (3, nu): g0, g1, g2
    bias: np.ndarray  # (3, nu): b0, b1, b2
    distribute: np.ndarray  # (nu, n)
    ctrl_limited: np.ndarray
    ctrl_range: np.ndarray  # (nu, 2)
    force_limited: np.ndarray
    force_range: np.ndarray  # (nu, 2)
    joint_limited: np.ndarray  # (n,) jnt_actfrclimited
    joint_range: np.ndarray  # (n, 2)

    @cached_property
    def state_dependent(self) -> bool:
        return bool(np.any(self.gain[1:]) or np.any(self.bias[1:]))

    @cached_property
    def _linear(self) -> tuple[np.ndarray, np.ndarray]:
        """For state-independent actuators: ``ctrl = C @ u + c`` (one product per step)."""
        return self.distribute / self.gain[0][:, None], -self.bias[0] / self.gain[0]

    def controls(self, u: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The controls whose actuator forces give joint forces ``u`` at the state (q, qd)."""
        if not self.state_dependent:
            C, c = self._linear
            return C @ u + c
        length, velocity = self.gear * q[self.dof], self.gear * qd[self.dof]
        f = self.distribute @ u
        gain = self.gain[0] + self.gain[1] * length + self.gain[2] * velocity
        bias = self.bias[0] + self.bias[1] * length + self.bias[2] * velocity
        return (f - bias) / gain

    def forces(self, ctrl: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Each actuator's force for ``ctrl`` at (q, qd), before MuJoCo's clamping."""
        length, velocity = self.gear * q[self.dof], self.gear * qd[self.dof]
        gain = self.gain[0] + self.gain[1] * length + self.gain[2] * velocity
        return gain * ctrl + self.bias[0] + self.bias[1] * length + self.bias[2] * velocity


_GAINS = (int(mujoco.mjtGain.mjGAIN_FIXED), int(mujoco.mjtGain.mjGAIN_AFFINE))
_BIASES = (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE))


def actuator_map(robot: Robot) -> ActuatorMap:
    """The replay's view of the model's actuators; refuse what it cannot drive.

    Accepted: actuators with a joint transmission, no activation dynamics (``dyntype`` none) and
    no control delay, a fixed or affine gain, no or an affine bias (``<motor>``, ``<position>``,
    ``<velocity>``, ``<general>`` of that kind), any gear, with or without control and force
    limits. The actuators must be able to produce any joint force: as many independent ones as
    the arm has joints.

    Raises:
        InputError: one line naming the model file, the actuator and what is wrong.
    """
    m = robot.model
    where = str(robot.path)
    n = robot.n
    names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator {a}" for a in range(m.nu))
    for a, name in enumerate(names):
        problem = None
        if int(m.actuator_trntype[a]) not in _TRANSMISSIONS:
            problem = "does not act on a joint (only joint transmissions are replayed)"
        elif int(m.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE):
            problem = "has activation dynamics, so its force lags its control and cannot be set within a step"
        elif int(m.actuator_gaintype[a]) not in _GAINS:
            problem = "has a gain that is neither fixed nor affine"
        elif int(m.actuator_biastype[a]) not in _BIASES:
            problem = "has a bias that is not affine"
        elif m.actuator_delay[a] != 0:
            problem = f"delays its control by {m.actuator_delay[a]:g} s"
        if problem:
            raise InputError(f"{where}: actuator '{name}' {problem}")
    dof = np.array([int(m.jnt_dofadr[m.actuator_trnid[a, 0]]) for a in range(m.nu)], dtype=int)
    gear = m.actuator_gear[:, 0].copy()
    B = np.zeros((m.nu, n))  # joint force = B^T (actuator force)
    B[np.arange(m.nu), dof] = gear
    rank = int(np.linalg.matrix_rank(B)) if m.nu else 0
    if rank < n:
        driven = {robot.joint_names[d] for d in dof[gear != 0]}
        free = [j for j in robot.joint_names if j not in driven]
        raise InputError(
            f"{where}: {rank} independent actuator(s) for {n} joints"
            + (f" (nothing drives {', '.join(free)})" if free else "")
            + ": an underactuated arm cannot produce the torques a motion program needs"
        )
    gain = np.zeros((3, m.nu))
    gain[0] = m.actuator_gainprm[:, 0]
    affine = m.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_AFFINE)
    gain[1:, affine] = m.actuator_gainprm[affine, 1:3].T
    bias = np.zeros((3, m.nu))
    biased = m.actuator_biastype == int(mujoco.mjtBias.mjBIAS_AFFINE)
    bias[:, biased] = m.actuator_biasprm[biased, 0:3].T
    if np.any(gain[0] == 0) and not np.all(np.any(gain[1:] != 0, axis=0) | (gain[0] != 0)):
        a = int(np.argmax(gain[0] == 0))
        raise InputError(f"{where}: actuator '{names[a]}' has a zero gain: no control moves it")
    jnt = [int(m.dof_jntid[d]) for d in range(m.nv)]
    return ActuatorMap(
        names=names,
        dof=dof,
        gear=gear,
        gain=gain,
        bias=bias,
        distribute=np.linalg.pinv(B.T),
        ctrl_limited=m.actuator_ctrllimited.astype(bool).copy(),
        ctrl_range=m.actuator_ctrlrange.copy(),
        force_limited=m.actuator_forcelimited.astype(bool).copy(),
        force_range=m.actuator_forcerange.copy(),
        joint_limited=np.array([bool(m.jnt_actfrclimited[j]) for j in jnt]),
        joint_range=np.array([m.jnt_actfrcrange[j] for j in jnt]),
    )


SERVO_STEPS_PER_TIME_SCALE = 20  # the default step resolves a servo's own time scale this finely


def default_step(robot: Robot, acts: ActuatorMap | None = None) -> float:
    """The replay's default time step: :data:`DEFAULT_DT`, shorter for stiff servos.

    A servo's force moves within a step with the state (its stiffness ``K = -gear^2 b1`` and
    damping ``D = -gear^2 b2``), which costs accuracy when the step is not small against the
    servo's own time scales ``M/D`` and ``sqrt(M/K)`` (``M`` the joint's smallest diagonal inertia
    over a few configurations). The step is shortened to a twentieth of the shortest: measured
    on the thesis's task A with a velocity servo of ``kv = 500`` on joint 2 (``M/D`` = 3 ms), the
    computed-torque tracking error is 1.1e-4 rad at 0.5 ms and falls as the square of the step.
    """
    acts = acts or actuator_map(robot)
    if not acts.state_dependent:
        return DEFAULT_DT
    m = robot.model
    d = mujoco.MjData(m)
    M = np.zeros((m.nv, m.nv))
    rng = np.random.default_rng(0)
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.pi)
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.pi)
    inertia = np.full(m.nv, np.inf)
    for q in [m.qpos0, *rng.uniform(lo, hi, (4, m.nq))]:
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fullM(m, d, M)
        inertia = np.minimum(inertia, np.diag(M))
    K = np.zeros(m.nv)
    D = np.zeros(m.nv)
    np.add.at(K, acts.dof, np.abs(acts.gear**2 * acts.bias[1]))
    np.add.at(D, acts.dof, np.abs(acts.gear**2 * acts.bias[2]))
    with np.errstate(divide="ignore"):
        scale = np.minimum(inertia / D, np.sqrt(inertia / K))
    return float(min(DEFAULT_DT, np.min(scale) / SERVO_STEPS_PER_TIME_SCALE))


def check_simulatable(robot: Robot) -> None:
    """Refuse a model whose actuators the replay cannot drive (see :func:`actuator_map`)."""
    actuator_map(robot)


@dataclass
class Saturation:
    """An actuator asked for more than its limits allow during a replay (MuJoCo clipped it)."""

    actuator: str
    limit: str  # "ctrlrange", "forcerange" or "actuatorfrcrange" (of its joint)
    first_time: float  # s
    steps: int  # steps at which it was beyond the limit
    worst_excess: float  # beyond the limit, in the limit's own unit (control, N m or N)
    worst_time: float  # s

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class _SaturationLog:
    """Collects, per actuator and limit, when and by how much a control or force was beyond it.

    :meth:`check` runs every step of a replay: the limits are kept as bounds (infinite where there
    is none) so that a step within them costs a few array operations, and only an excess is
    looked at actuator by actuator."""

    def __init__(self, acts: ActuatorMap, joint_names: tuple[str, ...]):
        self.acts = acts
        self.joint_names = joint_names
        self.events: dict[tuple[str, str], Saturation] = {}
        self.active = bool(np.any(acts.ctrl_limited) or np.any(acts.force_limited) or np.any(acts.joint_limited))

        def bounds(limited: np.ndarray, lo_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
            if not np.any(limited):
                return None
            return np.where(limited, lo_hi[:, 0], -np.inf), np.where(limited, lo_hi[:, 1], np.inf)

        self._ctrl = bounds(acts.ctrl_limited, acts.ctrl_range)
        self._force = bounds(acts.force_limited, acts.force_range)
        self._joint = bounds(acts.joint_limited, acts.joint_range)
        self._to_joints = np.zeros((len(joint_names), len(acts.names)))  # joint force = this @ f
        self._to_joints[acts.dof, np.arange(len(acts.names))] = acts.gear

    def _note(self, who: str, limit: str, t: float, amount: float) -> None:
        key = (who, limit)
        e = self.events.get(key)
        if e is None:
            self.events[key] = Saturation(who, limit, t, 1, amount, t)
            return
        e.steps += 1
        if amount > e.worst_excess:
            e.worst_excess, e.worst_time = amount, t

    def _beyond(self, x: np.ndarray, b: tuple[np.ndarray, np.ndarray], names: tuple[str, ...], limit: str, t: float):
        """Note every entry of ``x`` beyond its bounds ``b``; return ``x`` clipped to them."""
        lo, hi = b
        clipped = np.minimum(np.maximum(x, lo), hi)
        excess = np.abs(x - clipped)
        if excess.any():
            for i in np.nonzero(excess > 0)[0]:
                self._note(names[i], limit, t, float(excess[i]))
        return clipped

    def check(self, t: float, ctrl: np.ndarray, q: np.ndarray, qd: np.ndarray) -> None:
        a = self.acts
        c = ctrl if self._ctrl is None else self._beyond(ctrl, self._ctrl, a.names, "ctrlrange", t)
        f = a.forces(c, q, qd) if a.state_dependent else a.gain[0] * c + a.bias[0]
        if self._force is not None:
            f = self._beyond(f, self._force, a.names, "forcerange", t)
        if self._joint is not None:
            self._beyond(self._to_joints @ f, self._joint, self.joint_names, "actuatorfrcrange", t)

    def report(self) -> list[Saturation]:
        return sorted(self.events.values(), key=lambda e: e.first_time)
