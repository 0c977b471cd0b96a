"""Symbolic inverse dynamics (CasADi SX) of any MJCF arm of hinge and slide joints.

:func:`arm_functions` turns a compiled MuJoCo model into CasADi functions:

* ``inverse_dynamics(q, qd, qdd) -> tau``: the recursive Newton-Euler algorithm (RNEA) over the
  model's body tree, serial or branched, plus the joints' linear passive terms (armature,
  damping, stiffness) and gravity compensation exactly as ``mj_inverse`` adds them, and the
  joints' dry friction as a smooth Coulomb torque (:mod:`pipeline.model.friction`);
* ``energy(q, qd) -> E``: kinetic plus potential energy (gravity and joint springs), and
  ``dissipation(qd) -> P``: the power the joint dampers and dry friction absorb. By the
  work-energy theorem ``int_0^T tau . qd dt = E(T) - E(0) + int_0^T P dt`` for every motion (the
  energy objective).

Every number is read from the compiled model (``body_pos``, ``body_quat``, ``jnt_axis``,
``jnt_pos``, ``qpos0``, ``body_ipos``, ``body_iquat``, ``body_inertia``, ``body_mass``,
``opt.gravity``, ``dof_armature``, ``dof_damping``, ``dof_frictionloss``, ``jnt_stiffness``,
``qpos_spring``). Being
symbolic, the functions give the collocation NLP (:mod:`pipeline.solvers.collocation`) exact first and
second derivatives by AD.

The recursion is Luh-Walker-Paul's, in each frame's own axes: a body's frame follows from its
parent's by the fixed offset ``body_pos``/``body_quat`` and then by its joints in order, each
joint a massless intermediate frame, as MuJoCo composes them in ``mj_kinematics`` (a hinge
turns about ``jnt_axis`` through the anchor ``jnt_pos``; both measure from ``qpos0``). In local
axes the joint axes are constant vectors, mostly with zero components, which SX folds away:
the 3R arm's torques take 174 operations, against 461 for the same recursion in world
coordinates, and the Hessian the NLP evaluates shrinks in proportion. Gravity enters as an
upward acceleration of the world (``a_0 = -g``).

Gravity compensation (``gravcomp`` of a body's weight carried by a passive force at its centre of
mass) is included as ``mj_inverse`` includes it. Joint ranges are not refused: their constraint
forces act only on a motion that leaves them. Anything else ``mj_inverse`` would add beyond
rigid-body dynamics and those terms (contacts while enabled, equality constraints, tendons,
gravity compensation through the actuators, fluid forces, nonlinear or plastic springs and
dampers, discrete-time inverse) is refused rather than ignored, naming the attribute of the
model's own format (MJCF or URDF) to change.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model import friction
from pipeline.model.robot import Robot
from pipeline.model.rotations import axis_rotation, quat_mat

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)


@dataclass(frozen=True)
class ArmFunctions:
    """The symbolic dynamics of one model (CasADi SX functions of n-vectors)."""

    inverse_dynamics: ca.Function  # (q, qd, qdd) -> tau
    energy: ca.Function  # (q, qd) -> kinetic + gravitational + spring energy
    dissipation: ca.Function  # (qd) -> power absorbed by the joint dampers (>= 0)


# one set per model fingerprint, so that solvers built from them can be cached by the same key
_CACHE: dict[str, ArmFunctions] = {}


def model_fingerprint(robot: Robot) -> str:
    """A hash of every model number the dynamics read (a cache key for derived objects)."""
    m = robot.model
    h = hashlib.sha1()
    for name in (
        "body_parentid",
        "body_jntadr",
        "body_jntnum",
        "body_pos",
        "body_quat",
        "body_mass",
        "body_ipos",
        "body_iquat",
        "body_inertia",
        "jnt_type",
        "jnt_axis",
        "jnt_pos",
        "qpos0",
        "qpos_spring",
        "jnt_stiffness",
        "dof_damping",
        "dof_armature",
        "dof_frictionloss",
        "body_gravcomp",
        "jnt_actgravcomp",
    ):
        h.update(name.encode())
        h.update(np.ascontiguousarray(getattr(m, name)).tobytes())
    h.update(np.asarray(m.opt.gravity).tobytes())
    h.update(np.array([m.opt.disableflags, m.opt.enableflags]).tobytes())
    return h.hexdigest()


def check_supported(robot: Robot) -> None:
    """Refuse a model whose ``mj_inverse`` contains terms these dynamics do not model.

    Raises:
        InputError: naming the first unsupported feature found.
    """
    m = robot.model
    flags = int(m.opt.disableflags)
    D = mujoco.mjtDisableBit

    def off(*bits: mujoco.mjtDisableBit) -> bool:
        return any(flags & int(bit) for bit in bits)

    where = f"{robot.path}: symbolic inverse dynamics"
    if m.nq != m.njnt or m.nv != m.njnt or any(int(t) not in (_HINGE, _SLIDE) for t in m.jnt_type):
        raise InputError(f"{where}: only hinge and slide joints (one coordinate each) are supported")
    problems = []
    # joint ranges are not refused: a range's constraint force acts only on a motion that leaves
    # it, and motions are kept within ranges (the limits) or checked against them; dry friction
    # is part of the dynamics (pipeline.model.friction)
    urdf = robot.source_kind == "urdf"
    if not off(D.mjDSBL_CONSTRAINT, D.mjDSBL_EQUALITY) and m.neq:
        problems.append("equality constraints")
    collidable = m.npair or np.any(m.geom_contype) or np.any(m.geom_conaffinity)
    if not off(D.mjDSBL_CONSTRAINT, D.mjDSBL_CONTACT) and collidable:
        problems.append(
            "contacts (MuJoCo's URDF compiler made collision geoms of the links' <collision> elements)"
            if urdf
            else "contacts (set contype = conaffinity = 0 or disable the contact flag)"
        )
    if m.ntendon:
        problems.append("tendons")
    if np.any(m.jnt_actgravcomp) and np.any(m.body_gravcomp):
        problems.append("gravity compensation through the actuators (actuatorgravcomp)")
    if m.opt.density or m.opt.viscosity:
        problems.append("fluid forces (density or viscosity)")
    if np.any(m.dof_dampingpoly) or np.any(m.jnt_stiffnesspoly) or m.nplastic or np.any(m.jnt_springyield):
        problems.append("nonlinear or plastic joint springs and dampers")
    if int(m.opt.enableflags) & int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE):
        problems.append("discrete-time inverse dynamics (invdiscrete)")
    if problems:
        raise InputError(f"{where}: the model has {problems[0]}, which is not supported")


@dataclass(frozen=True)
class _Mass:
    """A rigid body's mass properties in its frame, with those of the static bodies it carries."""

    mass: float
    com: np.ndarray  # centre of mass
    inertia: np.ndarray  # 3 x 3, about the centre of mass
    lifted: float  # the weight's share gravity compensation carries (sum of gravcomp * mass)
    lifted_at: np.ndarray  # where that share acts (the centre of mass of a uniform gravcomp)


def _lumped_bodies(m: mujoco.MjModel) -> tuple[dict[int, int], dict[int, _Mass]]:
    """Static bodies merged into the moving body that carries them.

    A body without joints whose whole subtree has none (a frozen hand, a sensor flange, a
    URDF's fixed tool frame) moves rigidly with its nearest ancestor that has a joint: its mass,
    inertia and gravity compensation join that ancestor's, so the recursion computes one body
    where the model has several (TIAGo's frozen hand is 12 bodies on its wrist). Bodies on the
    world itself, or with moving bodies below them, stay as they are. Returns the merged bodies'
    hosts and every kept body's mass properties (merged or its own).
    """
    free = [int(m.body_jntnum[b]) == 0 for b in range(m.nbody)]
    for b in range(m.nbody - 1, 0, -1):  # children have larger ids than their parents
        if not free[b]:
            free[int(m.body_parentid[b])] = False
    host: dict[int, int] = {}
    rel: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # a merged body's frame in its host's
    for b in range(1, m.nbody):
        parent = int(m.body_parentid[b])
        h = host.get(parent, parent)
        if not free[b] or h == 0:
            continue  # moving, with moving bodies below, or on the world itself
        R_p, p_p = rel.get(parent, (np.eye(3), np.zeros(3)))
        host[b], rel[b] = h, (R_p @ quat_mat(m.body_quat[b]), p_p + R_p @ np.asarray(m.body_pos[b]))
    masses: dict[int, _Mass] = {}
    for b in range(1, m.nbody):
        if b in host:
            continue
        members = [(b, np.eye(3), np.zeros(3))] + [(s, *rel[s]) for s in host if host[s] == b]
        parts = []
        for s, R, p in members:
            Ri = R @ quat_mat(m.body_iquat[s])
            parts.append(
                (
                    float(m.body_mass[s]),
                    p + R @ np.asarray(m.body_ipos[s]),
                    Ri @ np.diag(m.body_inertia[s]) @ Ri.T,
                    float(m.body_gravcomp[s]),
                )
            )
        if len(parts) == 1:  # the body's own numbers, exactly as the model has them
            mass, com, inertia, g = parts[0]
            masses[b] = _Mass(mass, com, inertia, g * mass, com)
            continue
        mass = sum(x[0] for x in parts)
        com = sum(x[0] * x[1] for x in parts) / mass if mass > 0 else parts[0][1]
        inertia = sum(
            I + mi * (np.dot(c - com, c - com) * np.eye(3) - np.outer(c - com, c - com)) for mi, c, I, _ in parts
        )
        lifted = sum(g * mi for mi, _, _, g in parts)
        lifted_at = sum(g * mi * c for mi, c, _, g in parts) / lifted if lifted > 0 else com
        masses[b] = _Mass(mass, com, inertia, lifted, lifted_at)
    return host, masses


def _at_point(w: ca.SX, dw: ca.SX, v: ca.SX, a: ca.SX, r: ca.DM) -> tuple[ca.SX, ...]:
    """The motion of a frame seen at its point ``r`` (same axes): rigid-body transfer."""
    return w, dw, v + ca.cross(w, r), a + ca.cross(dw, r) + ca.cross(w, ca.cross(w, r))


def build_arm_functions(robot: Robot) -> ArmFunctions:
    """New symbolic functions for ``robot`` (see the module docstring).

    Raises:
        InputError: the model has features these dynamics do not model (:func:`check_supported`).
    """
    check_supported(robot)
    m = robot.model
    n = m.njnt
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    flags = int(m.opt.disableflags)
    D = mujoco.mjtDisableBit
    gravity = np.zeros(3) if flags & int(D.mjDSBL_GRAVITY) else np.array(m.opt.gravity)

    zero = ca.SX.zeros(3)
    # Forward pass. Per frame, in its own axes: angular velocity w and acceleration dw, velocity
    # v and acceleration a of its origin (the world accelerates upwards, a = -g, so every a
    # includes gravity); and its world pose, for the potential energy only (the torques do not
    # depend on it, and SX keeps only what a function's outputs need). A body's steps (its
    # fixed offset from the parent, then its joints in order) are kept for the backward pass.
    motion = {0: (zero, zero, zero, ca.SX(ca.DM(-gravity)))}
    pose = {0: (ca.SX.eye(3), zero)}
    steps: dict[int, list[tuple]] = {}
    merged, masses = _lumped_bodies(m)
    bodies = [b for b in range(1, m.nbody) if b not in merged]  # parents before children
    for b in bodies:
        parent = int(m.body_parentid[b])
        R0 = ca.DM(quat_mat(m.body_quat[b]))
        offset = ca.DM(m.body_pos[b])
        w, dw, v, a = (R0.T @ x for x in _at_point(*motion[parent], offset))
        R_world, p_world = pose[parent][0] @ R0, pose[parent][1] + pose[parent][0] @ offset
        body_steps: list[tuple] = [("fixed", R0, offset)]
        for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
            u = ca.DM(m.jnt_axis[j])
            displacement = q[j] - float(m.qpos0[m.jnt_qposadr[j]])  # MuJoCo measures from qpos0
            if int(m.jnt_type[j]) == _HINGE:
                anchor = ca.DM(m.jnt_pos[j])
                # at the anchor (on the axis) the rotation adds no velocity, only w and dw change
                w, dw, v, a = _at_point(w, dw, v, a, anchor)
                dw = dw + u * qdd[j] + ca.cross(w, u * qd[j])
                w = w + u * qd[j]
                Rj = axis_rotation(np.array(m.jnt_axis[j]), displacement)
                w, dw, v, a = _at_point(*(Rj.T @ x for x in (w, dw, v, a)), -anchor)
                anchor_world = p_world + R_world @ anchor
                R_world = R_world @ Rj
                p_world = anchor_world - R_world @ anchor  # the anchor stays where it was
                body_steps.append(("hinge", j, Rj, anchor))
            else:
                shift = u * displacement
                rate = u * qd[j]
                a = (
                    a
                    + ca.cross(dw, shift)
                    + ca.cross(w, ca.cross(w, shift))
                    + 2 * ca.cross(w, rate)  # Coriolis
                    + u * qdd[j]
                )
                v = v + ca.cross(w, shift) + rate
                p_world = p_world + R_world @ shift
                body_steps.append(("slide", j, u, shift))
        motion[b] = (w, dw, v, a)
        pose[b] = (R_world, p_world)
        steps[b] = body_steps

    # Each body's own force and moment about its frame origin (Newton-Euler), in its axes;
    # and its kinetic and potential energy.
    force = {0: zero}
    moment = {0: zero}
    energy = ca.SX(0.0)
    for b in bodies:
        w, dw, v, a = motion[b]
        props = masses[b]
        mass = props.mass
        inertia = ca.DM(props.inertia)  # about the centre of mass
        c = ca.DM(props.com)
        f = mass * (a + ca.cross(dw, c) + ca.cross(w, ca.cross(w, c)))
        apart = props.lifted and not np.array_equal(props.lifted_at, props.com)
        lift = ca.SX.zeros(3)
        if props.lifted and gravity.any():
            # the compensating force (MuJoCo's passive force at each centre of mass, world axes):
            # less for the joints to carry (the body's frame turns with the joints, hence pose^T)
            lift = pose[b][0].T @ ca.DM(-props.lifted * gravity)
            if not apart:
                f = f - lift
        force[b] = f - lift if apart else f
        moment[b] = inertia @ dw + ca.cross(w, inertia @ w) + ca.cross(c, f)
        if apart:  # merged bodies compensated unevenly: the lift acts at its own point
            moment[b] = moment[b] - ca.cross(ca.DM(props.lifted_at), lift)
        v_c = v + ca.cross(w, c)
        com_world = pose[b][1] + pose[b][0] @ c
        energy = energy + 0.5 * mass * ca.dot(v_c, v_c) + 0.5 * ca.dot(w, inertia @ w)
        # what gravity compensation leaves to carry
        energy = energy - mass * ca.dot(ca.DM(gravity), com_world)
        if props.lifted:
            lifted_world = com_world if not apart else pose[b][1] + pose[b][0] @ ca.DM(props.lifted_at)
            energy = energy + props.lifted * ca.dot(ca.DM(gravity), lifted_world)

    # Backward pass: a body's subtree load, carried back through its joints (the torque of each
    # is the load's component about or along its axis) and offset into the parent's frame.
    tau = [ca.SX(0.0)] * n
    for b in reversed(bodies):  # children have larger ids than their parents
        f, nO = force[b], moment[b]
        for step in reversed(steps[b]):
            if step[0] == "hinge":
                _, j, Rj, anchor = step
                # moment about the anchor; the axis is the same in the frames before and after
                tau[j] = ca.dot(ca.DM(m.jnt_axis[j]), nO - ca.cross(anchor, f))
                f_before = Rj @ f
                nO = Rj @ nO + ca.cross(anchor - Rj @ anchor, f_before)
                f = f_before
            elif step[0] == "slide":
                _, j, u, shift = step
                tau[j] = ca.dot(u, f)
                nO = nO + ca.cross(shift, f)
            else:
                _, R0, offset = step
                f = R0 @ f
                nO = R0 @ nO + ca.cross(offset, f)
        parent = int(m.body_parentid[b])
        force[parent] = force[parent] + f
        moment[parent] = moment[parent] + nO

    springs = not flags & int(D.mjDSBL_SPRING)
    dampers = not flags & int(D.mjDSBL_DAMPER)
    f_c = friction.coulomb(m)
    dissipation = ca.SX(0.0)
    for j in range(n):
        if f_c[j]:  # dry friction opposes the motion: the actuator supplies it (smooth sgn)
            loss = friction.torque(f_c[j], qd[j], ca)
            tau[j] = tau[j] + loss
            dissipation = dissipation + loss * qd[j]
        dof = int(m.jnt_dofadr[j])
        # mj_inverse subtracts the passive forces -k (q - q_spring) - d qd: the actuator supplies them
        armature = float(m.dof_armature[dof])
        tau[j] = tau[j] + armature * qdd[j]
        energy = energy + 0.5 * armature * qd[j] ** 2  # armature is rotor inertia: kinetic energy
        if dampers:
            damping = float(m.dof_damping[dof])
            tau[j] = tau[j] + damping * qd[j]
            dissipation = dissipation + damping * qd[j] ** 2
        if springs:
            stiffness = float(m.jnt_stiffness[j])
            stretch = q[j] - float(m.qpos_spring[m.jnt_qposadr[j]])
            tau[j] = tau[j] + stiffness * stretch
            energy = energy + 0.5 * stiffness * stretch**2
    return ArmFunctions(
        inverse_dynamics=ca.Function("inverse_dynamics", [q, qd, qdd], [ca.vertcat(*tau)], ["q", "qd", "qdd"], ["tau"]),
        energy=ca.Function("energy", [q, qd], [energy], ["q", "qd"], ["E"]),
        dissipation=ca.Function("dissipation", [qd], [dissipation], ["qd"], ["P"]),
    )


def arm_functions(robot: Robot) -> ArmFunctions:
    """:func:`build_arm_functions`, cached per model (by :func:`model_fingerprint`).

    Raises:
        InputError: the model has features these dynamics do not model (:func:`check_supported`).
    """
    check_supported(robot)  # always: the fingerprint holds only what the dynamics read
    key = model_fingerprint(robot)
    if key not in _CACHE:
        _CACHE[key] = build_arm_functions(robot)
    return _CACHE[key]


def inverse_dynamics(robot: Robot) -> ca.Function:
    """The model's symbolic ``tau = ID(q, qd, qdd)`` (cached, see :func:`arm_functions`)."""
    return arm_functions(robot).inverse_dynamics


def torque(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """The symbolic inverse dynamics evaluated on samples: arrays ``(n, N)`` in and out."""
    q, qd, qdd = (np.asarray(x, dtype=float).reshape(robot.n, -1) for x in (q, qd, qdd))
    return np.asarray(inverse_dynamics(robot).map(q.shape[1])(q, qd, qdd))
