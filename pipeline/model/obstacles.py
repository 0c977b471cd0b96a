"""Obstacles in the cell and the arm's clearance from them.

An :class:`Obstacle` is plain data: a sphere, a box or a capsule (MuJoCo's sizes: a sphere's
radius; a box's half sizes; a capsule's radius and half length along its z axis) at a pose in
the world or in a static body of the model. :func:`add_obstacles` puts them into the model's
specification as geoms of their own (named ``OBSTACLE_PREFIX + name``), so the replay, the
viewers and MuJoCo's distance functions all see them; the dynamics do not (a geom of a static
body carries nothing that moves).

The motion program keeps the arm clear of them through spheres that cover the arm's collision
geoms (:func:`arm_spheres`: a capsule fitted to each geom, meshes by their bounding box, then
spheres along its segment, each grown to cover the waist between its neighbours), so a program
that keeps its spheres clear keeps the geoms clear too. A sphere's distance from an obstacle is
the obstacle's signed distance function at the sphere's centre less its radius; the program keeps
their soft minimum (:func:`soft_min`, a lower bound), one CasADi function of the joint positions
per obstacle (:func:`clearance_function`) that the solvers differentiate; MuJoCo's own
``mj_geomDistance`` between the model's geoms (:func:`least_clearance`) is the independent check.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model.rotations import axis_rotation, quat_mat

OBSTACLE_BIT = 2  # contype / conaffinity bit of the obstacles, given to an arm without collision geoms
OBSTACLE_PREFIX = "obstacle:"  # the added geoms' names: the obstacle's own after it
SHAPES = {"sphere": 1, "box": 3, "capsule": 2}  # shape -> how many sizes
# m: the smoothing of the Euclidean norm at zero, so the distance has a derivative everywhere
# (deep inside an obstacle, where phase 1 starts a straight line through it); it changes a
# distance by at most this much
NORM_EPS = 1e-6
# m: the length of the soft minimum over an obstacle's spheres (one constraint row per obstacle
# and node, not one per sphere: a 6-joint arm has some 40 spheres, and a barrier over every one
# of them took 6 times the Newton steps of the same solve without them, all far from binding)
SOFT_MIN_LENGTH = 0.002
CHECK_RATE = 1000.0  # Hz: the continuous motion's clearance is checked by MuJoCo this often
DISTMAX = 10.0  # m: mj_geomDistance reports farther pairs as this far


@dataclass(frozen=True)
class Obstacle:
    name: str
    shape: str  # sphere, box or capsule
    size: tuple[float, ...]  # m: MuJoCo's geom sizes for the shape
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, in the frame's axes
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z
    frame: str = "world"  # a body of the model that does not move

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "shape": self.shape,
            "size": list(self.size),
            "pos": list(self.pos),
            "quat": list(self.quat),
            "frame": self.frame,
        }


def _moving_bodies(m: mujoco.MjModel) -> set[int]:
    """Bodies carried by a joint (theirs or an ancestor's)."""
    moving: set[int] = set()
    for b in range(1, m.nbody):
        parent = int(m.body_parentid[b])
        if m.body_jntnum[b] > 0 or parent in moving:
            moving.add(b)
    return moving


def add_obstacles(spec: mujoco.MjSpec, model: mujoco.MjModel, obstacles: tuple[Obstacle, ...], where: str) -> str:
    """Add ``obstacles`` to ``spec`` as geoms (collidable, drawn red-brown); returns the note.

    Raises:
        InputError: an obstacle's frame is not a body of the model, or a body that moves.
    """
    moving = _moving_bodies(model)
    geoms, colliding = arm_geoms(model)
    if not colliding:  # the arm's geoms meet the obstacles (only them) in a replay with contacts
        for g in geoms:
            spec.geoms[g].conaffinity = int(spec.geoms[g].conaffinity) | OBSTACLE_BIT
    for ob in obstacles:
        body = spec.worldbody if ob.frame == "world" else spec.body(ob.frame)
        b = 0 if ob.frame == "world" else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ob.frame)
        if body is None or b < 0:
            raise InputError(f"{where}: obstacle {ob.name!r}: frame {ob.frame!r} is not a body of the model")
        if b in moving:
            raise InputError(f"{where}: obstacle {ob.name!r}: frame {ob.frame!r} moves with the arm's joints")
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, OBSTACLE_PREFIX + ob.name) >= 0:
            raise InputError(f"{where}: obstacle {ob.name!r}: the model already has a geom of that name")
        g = body.add_geom()
        g.name = OBSTACLE_PREFIX + ob.name
        g.type = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "box": mujoco.mjtGeom.mjGEOM_BOX}.get(
            ob.shape, mujoco.mjtGeom.mjGEOM_CAPSULE
        )
        g.size = np.array([*ob.size, 0.0, 0.0][:3], dtype=float)
        g.pos = np.array(ob.pos, dtype=float)
        g.quat = np.array(ob.quat, dtype=float)
        g.contype, g.conaffinity = 1 | OBSTACLE_BIT, 1 | OBSTACLE_BIT
        g.rgba = np.array([0.75, 0.35, 0.2, 0.6])
        g.mass = 0.0
        g.density = 0.0
    names = ", ".join(repr(ob.name) for ob in obstacles)
    also = "" if colliding else "; the arm has no collision geoms: its geoms meet them in a replay"
    return f"{len(obstacles)} obstacle{'s' * (len(obstacles) != 1)} ({names}) added to the scene{also}"


def obstacle_geoms(m: mujoco.MjModel) -> dict[str, int]:
    """The model's obstacle geoms: name -> geom id."""
    out = {}
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith(OBSTACLE_PREFIX):
            out[name[len(OBSTACLE_PREFIX) :]] = g
    return out


def arm_geoms(m: mujoco.MjModel) -> tuple[list[int], bool]:
    """The geoms that move with the arm: its collision geoms (contype or conaffinity set), or every
    geom where it has none; and whether they are collision geoms."""
    moving = _moving_bodies(m)
    on_arm = [
        g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in moving and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
    ]
    colliding = [g for g in on_arm if (m.geom_contype[g] | m.geom_conaffinity[g]) & ~OBSTACLE_BIT]
    return (colliding, True) if colliding else (on_arm, False)


@dataclass(frozen=True)
class Spheres:
    """Spheres covering the arm's geoms: ``body`` ``(S,)``, ``center`` ``(S, 3)`` in the body's
    frame, ``radius`` ``(S,)``, ``geom`` ``(S,)`` the geom each covers."""

    body: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    geom: np.ndarray


def _fitted_capsule(m: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A capsule that covers geom ``g``, in the geom's frame: centre, unit axis, half length,
    radius. Spheres and capsules are their own; a cylinder's capsule has its radius and half
    length; any other shape (box, ellipsoid, mesh) is covered through its bounding box, the
    capsule along its longest side through its whole length with the radius of its cross
    section's half diagonal (which holds the box's corners)."""
    kind, size = int(m.geom_type[g]), np.array(m.geom_size[g])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.0, float(size[0])
    if kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        return np.zeros(3), np.array([0.0, 0.0, 1.0]), float(size[1]), float(size[0])
    aabb = np.array(m.geom_aabb[g]).reshape(2, 3)  # centre, half sizes in the geom's frame
    centre, half = aabb[0], aabb[1]
    k = int(np.argmax(half))
    others = [half[i] for i in range(3) if i != k]
    axis = np.zeros(3)
    axis[k] = 1.0
    return centre, axis, float(half[k]), float(math.hypot(*others))


def arm_spheres(m: mujoco.MjModel) -> Spheres:
    """Spheres that cover every geom of :func:`arm_geoms` (see the module docstring): along each
    fitted capsule's segment at most a radius apart, each grown to ``sqrt(r^2 + (s/2)^2)`` for a
    spacing ``s``, which covers the capsule between two centres."""
    bodies, centres, radii, geoms = [], [], [], []
    for g in arm_geoms(m)[0]:
        c, u, h, r = _fitted_capsule(m, g)
        if r <= 0:  # a flat mesh: covered by its length alone
            r = max(h, 1e-3) * 0.05
        count = 1 if h <= 0 else math.ceil(2.0 * h / r) + 1
        spacing = 0.0 if count == 1 else 2.0 * h / (count - 1)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.array(m.geom_quat[g]))
        R = R.reshape(3, 3)
        for t in np.linspace(-h, h, count) if count > 1 else [0.0]:
            bodies.append(int(m.geom_bodyid[g]))
            centres.append(np.array(m.geom_pos[g]) + R @ (c + u * t))
            radii.append(math.sqrt(r * r + 0.25 * spacing * spacing))
            geoms.append(g)
    return Spheres(np.array(bodies, dtype=int), np.array(centres).reshape(-1, 3), np.array(radii), np.array(geoms))


def body_poses(m: mujoco.MjModel, q: ca.SX) -> dict[int, tuple]:
    """Every body's world pose ``(R, p)`` as CasADi expressions of the joint positions (the
    conventions of :mod:`pipeline.model.rnea`: displacements from ``qpos0``, hinges about their
    anchors)."""
    pose: dict[int, tuple] = {0: (ca.SX.eye(3), ca.SX.zeros(3))}
    for b in range(1, m.nbody):
        R_parent, p_parent = pose[int(m.body_parentid[b])]
        offset = ca.DM(m.body_pos[b])
        R, p = R_parent @ ca.DM(quat_mat(m.body_quat[b])), p_parent + R_parent @ offset
        for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
            displacement = q[j] - float(m.qpos0[m.jnt_qposadr[j]])
            if int(m.jnt_type[j]) == mujoco.mjtJoint.mjJNT_HINGE:
                anchor = ca.DM(m.jnt_pos[j])
                anchor_world = p + R @ anchor
                R = R @ axis_rotation(np.array(m.jnt_axis[j]), displacement)
                p = anchor_world - R @ anchor
            else:
                p = p + R @ (ca.DM(m.jnt_axis[j]) * displacement)
        pose[b] = (R, p)
    return pose


def _norm(v):
    """The Euclidean norm, smoothed at zero (:data:`NORM_EPS`)."""
    return ca.sqrt(ca.sumsqr(v) + NORM_EPS**2) - NORM_EPS


def signed_distance(shape: str, size: np.ndarray, p):
    """An obstacle's signed distance at ``p`` (in its own frame): negative inside."""
    if shape == "sphere":
        return _norm(p) - size[0]
    if shape == "capsule":
        t = ca.fmin(ca.fmax(p[2], -size[1]), size[1])
        return _norm(p - ca.vertcat(0, 0, t)) - size[0]
    d = ca.fabs(p) - ca.DM(size[:3])
    outside = _norm(ca.fmax(d, 0))
    return outside + ca.fmin(ca.fmax(ca.fmax(d[0], d[1]), d[2]), 0)


def soft_min(d):
    """``-L log sum_p exp(-d_p / L)``, computed from the least ``d_p``: smooth, at most the least
    (so a program that keeps it clear keeps every sphere clear) and above it by at most
    ``L log(count)`` (:data:`SOFT_MIN_LENGTH`)."""
    least = d[0]
    for k in range(1, d.numel()):
        least = ca.fmin(least, d[k])
    return least - SOFT_MIN_LENGTH * ca.log(ca.sum1(ca.exp(-(d - least) / SOFT_MIN_LENGTH)))


@dataclass
class ClearanceModel:
    """The distances the program keeps: per obstacle (``obstacles`` its names, in order), the
    soft minimum over the arm's covering spheres, ``distance(q)`` ``(rows,)`` (a CasADi function)."""

    distance: ca.Function
    obstacles: list[str]
    key: str  # a hash of the geometry it was built from (a cache key)


def clearance_function(m: mujoco.MjModel) -> ClearanceModel:
    """The CasADi distances between the arm's covering spheres and the model's obstacle geoms
    (their poses read from the compiled model, which does not move them)."""
    q = ca.SX.sym("q", m.njnt)
    spheres = arm_spheres(m)
    obstacles = obstacle_geoms(m)
    if not len(spheres.radius):
        raise InputError("obstacles: the model has no geoms on its moving bodies to keep clear")
    data = mujoco.MjData(m)
    mujoco.mj_kinematics(m, data)
    poses = body_poses(m, q)
    centres = [poses[b][1] + poses[b][0] @ ca.DM(c) for b, c in zip(spheres.body, spheres.center, strict=True)]
    rows = []
    for g in obstacles.values():
        shape = {int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere", int(mujoco.mjtGeom.mjGEOM_BOX): "box"}.get(
            int(m.geom_type[g]), "capsule"
        )
        R, p0 = ca.DM(np.array(data.geom_xmat[g]).reshape(3, 3)), ca.DM(data.geom_xpos[g])
        size = np.array(m.geom_size[g])
        each = [
            signed_distance(shape, size, R.T @ (c - p0)) - float(r)
            for c, r in zip(centres, spheres.radius, strict=True)
        ]
        rows.append(soft_min(ca.vertcat(*each)))
    h = hashlib.sha1()
    for array in (spheres.body, spheres.center, spheres.radius, m.geom_pos, m.geom_quat, m.geom_size, m.geom_type):
        h.update(np.ascontiguousarray(array).tobytes())
    h.update(repr(sorted(obstacles.items())).encode())
    for name in ("body_parentid", "body_pos", "body_quat", "jnt_axis", "jnt_pos", "jnt_type", "qpos0"):
        h.update(np.ascontiguousarray(getattr(m, name)).tobytes())
    for g in obstacles.values():
        h.update(np.concatenate([data.geom_xpos[g], data.geom_xmat[g]]).tobytes())
    distance = ca.Function("clearance", [q], [ca.vertcat(*rows)])
    return ClearanceModel(distance, list(obstacles), h.hexdigest())


@dataclass(frozen=True)
class Closest:
    """The least distance MuJoCo finds between the arm's geoms and the obstacles on a motion."""

    distance: float  # m (negative: penetration)
    obstacle: str
    geom: str
    t: float  # s

    def to_dict(self) -> dict:
        return {"distance": self.distance, "obstacle": self.obstacle, "geom": self.geom, "t": self.t}


def check_times(T: float) -> np.ndarray:
    """The times a motion of duration ``T`` is checked at: :data:`CHECK_RATE`, both ends included."""
    return np.linspace(0.0, T, max(2, int(np.ceil(T * CHECK_RATE)) + 1))


def least_clearance(m: mujoco.MjModel, q: np.ndarray, t: np.ndarray) -> Closest | None:
    """MuJoCo's least distance (``mj_geomDistance``) between the arm's geoms and the obstacle
    geoms over the joint positions ``q`` ``(n, N)`` at times ``t``; None without obstacles."""
    obstacles = obstacle_geoms(m)
    if not obstacles:
        return None
    geoms = arm_geoms(m)[0]
    data = mujoco.MjData(m)
    best = (math.inf, "", -1, 0.0)
    fromto = np.zeros(6)
    for k in range(q.shape[1]):
        data.qpos[m.jnt_qposadr] = q[:, k]
        mujoco.mj_kinematics(m, data)
        for name, og in obstacles.items():
            for g in geoms:
                d = mujoco.mj_geomDistance(m, data, g, og, DISTMAX, fromto)
                if d < best[0]:
                    best = (float(d), name, g, float(t[k]))
    d, name, g, when = best
    return Closest(d, name, mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}", when)


def only_obstacle_contacts(m: mujoco.MjModel) -> Callable[[], None]:
    """Contacts on in ``m`` between the arm's geoms and the obstacles only (no self-collision, no
    scene geom: what a replay checks is the clearance); returns what restores the model (its
    contact flag and every geom's contype and conaffinity)."""
    saved = (int(m.opt.disableflags), m.geom_contype.copy(), m.geom_conaffinity.copy())
    m.opt.disableflags = saved[0] & ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    m.geom_contype[:] = 0
    m.geom_conaffinity[:] = 0
    m.geom_contype[list(obstacle_geoms(m).values())] = OBSTACLE_BIT
    m.geom_conaffinity[arm_geoms(m)[0]] = OBSTACLE_BIT

    def restore() -> None:
        m.opt.disableflags = saved[0]
        m.geom_contype[:], m.geom_conaffinity[:] = saved[1], saved[2]

    return restore


def record_contact(m: mujoco.MjModel, d: mujoco.MjData, obstacles: dict[int, str], touched: dict, t: float) -> None:
    """Count a step (of a replay) whose contacts include an obstacle's into ``touched``, and
    record the first one's time, obstacle, geom of the arm and depth; ``obstacles``: geom -> name."""
    for c in d.contact[: d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in obstacles or g2 in obstacles:
            touched["steps"] += 1
            if touched["first"] is None:
                ob, arm = (g1, g2) if g1 in obstacles else (g2, g1)
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, arm) or f"geom {arm}"
                touched["first"] = {"t": float(t), "obstacle": obstacles[ob], "geom": name, "depth": float(-c.dist)}
            return
