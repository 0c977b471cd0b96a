"""Compiling an arm model: its joints, its end-effector point, and a MuJoCo model to compute with.

A :class:`Robot` is one compiled model (``mujoco.MjModel``) and a ``dm_control.mujoco.Physics``
on it (named access, simulator warnings as errors), with the joints in model order and the
end-effector point the standard motion, the logs and the figures follow (nothing here knows
about motion programs or any particular arm).

The end-effector point (:class:`EndEffector`, a site or a body with an offset) is, in order: the
one the caller names; a site or body named like one (:data:`END_EFFECTOR_NAMES`, sites first:
Menagerie's ``attachment_site``, ``pinch_site``; ROS's ``tool0``, ``*_ee_link``, ``*tool_link``,
``link_eef``, ``*_end_effector``); a hand (:data:`HAND_NAMES`, most distal first); a ``*_site``
on the most distal body; last, the most distal body of the optimised chain (its centre of mass
where its origin lies on its own hinge's axis, as a URDF link's does), with a note. Consumers
read it as (body id, point and orientation in the body frame): sites and bodies are one case.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")  # no display is needed to compute dynamics

import mujoco
from dm_control import mujoco as dm_mujoco

from pipeline.errors import InputError, quote
from pipeline.model.freezing import freeze
from pipeline.model.obstacles import Obstacle, add_obstacles
from pipeline.model.payload import PAYLOAD_BODY, Payload, attach

JOINT_KINDS = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}

# Names that mark an end effector (equal, case-insensitive, or ending in "_" plus one), taken when
# the task names none: the tool names in this order, sites first; then the hand names, the most
# distal match first (a reacher's fingertip, not the link it sits on).
END_EFFECTOR_NAMES = (
    "end_effector",
    "ee",
    "eef",
    "tcp",
    "tool0",
    "tool",
    "ee_link",
    "attachment_site",
    "pinch_site",
    "attachment",
    "flange",
    "tool_link",
    "link_eef",
    "end_effector_link",
)
HAND_NAMES = ("gripper", "gripper_link", "hand", "fingertip", "finger", "tip")


@dataclass(frozen=True)
class EndEffector:
    """The point the standard motion, the logs and the figures follow.

    ``point`` is its position and ``quat`` (w, x, y, z) its orientation in the frame of body
    ``body``; ``kind`` is ``"site"`` or ``"body"`` and ``name`` the element's name; ``how`` says
    how it was chosen (for the output: ``"named by the task"`` or ``"found by its name"``).
    """

    kind: str
    name: str
    body: int
    point: np.ndarray
    quat: np.ndarray
    how: str

    def describe(self) -> str:
        offset = "" if not np.any(self.point) or self.kind == "site" else f" at {self.point.tolist()} m"
        return f"{self.kind} '{self.name}'{offset} ({self.how})"


@dataclass
class Robot:
    """A compiled arm. Joint order is the model's; angles in radians, slides in metres."""

    path: Path
    physics: dm_mujoco.Physics
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    end_effector_request: str | None = None
    end_effector_offset: tuple[float, float, float] | None = None
    notes: list[str] = field(default_factory=list)
    velocity_limits: dict[str, float] = field(default_factory=dict)  # joint -> rad/s (m/s), e.g. from URDF
    source_kind: str = "mjcf"  # "mjcf" or "urdf"

    @property
    def model(self) -> mujoco.MjModel:
        return self.physics.model.ptr

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data.ptr

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def name(self) -> str:
        return self.model.names[: self.model.names.index(b"\0")].decode() or self.path.stem

    @cached_property
    def end_effector(self) -> EndEffector | None:
        """The end-effector point (None only for a model whose joints move no body); where no
        element is named like one, the most distal body, with a note saying so."""
        ee = find_end_effector(self.model, self.end_effector_request, self.end_effector_offset, str(self.path))
        if ee is not None and "most distal" in ee.how:
            self.notes.append(f'end effector: {ee.describe()}; name another with end_effector = "NAME" in the task')
        return ee

    def require_end_effector(self, purpose: str) -> EndEffector:
        """The end-effector point, or an :class:`InputError` that lists the candidates."""
        ee = self.end_effector
        if ee is None:
            raise InputError(
                f"{self.path}: {purpose} needs an end-effector point, and no site or body is named like one "
                f'({", ".join(END_EFFECTOR_NAMES[:6])}, ...); name one with end_effector = "NAME" in the task '
                f"(candidates: {', '.join(end_effector_candidates(self.model)) or 'none'})"
            )
        return ee


def _names(m: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(m, obj, i) or "" for i in range(count)]


def per_joint_numeric(m: mujoco.MjModel, name: str, n: int) -> np.ndarray | None:
    """The model's custom numeric ``name`` when it holds one value per joint (``n``), else None
    (the ``drive_*`` and ``joint_*_limit`` data of the gallery's models, see models/README.md)."""
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if i < 0:
        return None
    data = m.numeric_data[m.numeric_adr[i] : m.numeric_adr[i] + m.numeric_size[i]]
    return np.array(data, dtype=float) if len(data) == n else None


def end_effector_candidates(m: mujoco.MjModel) -> list[str]:
    """Every named site and every named body but the world, as ``site NAME`` / ``body NAME``."""
    sites = [f"site {s}" for s in _names(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite) if s]
    bodies = [f"body {b}" for b in _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)[1:] if b]
    return sites + bodies


def _matches(name: str, key: str) -> bool:
    low = name.lower()
    return low == key or low.endswith("_" + key) or low.endswith("/" + key)


def _depth(m: mujoco.MjModel, b: int) -> int:
    return 0 if b == 0 else 1 + _depth(m, int(m.body_parentid[b]))


def _moved(m: mujoco.MjModel) -> list[int]:
    """The bodies the model's joints move (a joint's body and everything below it)."""
    return [b for b in range(1, m.nbody) if any(m.body_jntnum[a] for a in _ancestry(m, b))]


def _ancestry(m: mujoco.MjModel, b: int) -> list[int]:
    out = []
    while b > 0:
        out.append(b)
        b = int(m.body_parentid[b])
    return out


def find_end_effector(
    m: mujoco.MjModel, request: str | None, offset: tuple[float, float, float] | None, where: str
) -> EndEffector | None:
    """Resolve the end-effector point (see the module docstring).

    Raises:
        InputError: ``request`` names neither a site nor a body of the model.
    """
    off = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    identity = np.array([1.0, 0.0, 0.0, 0.0])

    def site(sid: int, how: str) -> EndEffector:
        point = m.site_pos[sid] + _rotate(m.site_quat[sid], off)
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, sid)
        return EndEffector("site", name, int(m.site_bodyid[sid]), point.copy(), m.site_quat[sid].copy(), how)

    def body(bid: int, how: str) -> EndEffector:
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, bid)
        return EndEffector("body", name, bid, off.copy(), identity, how)

    if request is not None:
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, request)
        if sid >= 0:
            return site(sid, "named by the task")
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, request)
        if bid > 0:
            return body(bid, "named by the task")
        raise InputError(
            f"{where}: the model has no site or body named {request!r} "
            f"(candidates: {', '.join(end_effector_candidates(m)) or 'none'})"
        )
    sites = _names(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite)
    bodies = _names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody)
    for key in END_EFFECTOR_NAMES:
        for sid, name in enumerate(sites):
            if name and _matches(name, key):
                return site(sid, "found by its name")
        for bid, name in enumerate(bodies[1:], start=1):
            if name and _matches(name, key):
                return body(bid, "found by its name")

    def depth(b: int) -> int:
        return _depth(m, b)

    hands = [
        (depth(int(m.site_bodyid[sid])), 1, -rank, sid, "site")
        for sid, name in enumerate(sites)
        for rank, key in enumerate(HAND_NAMES)
        if name and _matches(name, key)
    ] + [
        (depth(bid), 0, -rank, bid, "body")
        for bid, name in enumerate(bodies[1:], start=1)
        for rank, key in enumerate(HAND_NAMES)
        if name and _matches(name, key)
    ]
    if hands:
        *_, index, kind = max(hands)
        return site(index, "found by its name") if kind == "site" else body(index, "found by its name")
    moved = _moved(m)
    if not moved:
        return None
    # the last resort: the most distal body the joints move (deepest, then the last defined)
    distal = max(moved, key=lambda b: (depth(b), b))
    named = [
        sid for sid, name in enumerate(sites) if name.lower().endswith("_site") and int(m.site_bodyid[sid]) == distal
    ]
    if named:
        return site(named[0], "a *_site on the most distal body (no element is named like an end effector)")
    unnamed = "no element is named like an end effector"
    on_axis = _hinge_through_origin(m, distal)
    if on_axis is not None and offset is None:
        # the body's origin on its own hinge's axis (a URDF link's frame is its joint's): that
        # joint would not move the point, and a planar arm's straight line would be singular
        # everywhere; its centre of mass moves with every joint above it
        com = m.body_ipos[distal].copy()
        if np.linalg.norm(_off_axis(m, on_axis, com)) > AXIS_TOLERANCE:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, distal)
            how = (
                f"the centre of mass of the most distal body of the chain ({unnamed}; its origin lies on "
                f"the axis of its joint {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, on_axis)!r})"
            )
            return EndEffector("body", name, distal, com, identity, how)
    return body(distal, f"the most distal body of the chain ({unnamed})")


AXIS_TOLERANCE = 1e-6  # m: a point this close to a hinge's axis does not move with the hinge


def _off_axis(m: mujoco.MjModel, j: int, point: np.ndarray) -> np.ndarray:
    """The part of ``point`` (in the frame of joint ``j``'s body) off the joint's axis line."""
    r = np.asarray(point, dtype=float) - m.jnt_pos[j]
    axis = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
    return r - axis * float(axis @ r)


def _hinge_through_origin(m: mujoco.MjModel, b: int) -> int | None:
    """The last hinge of body ``b`` whose axis passes through the body's origin, or None."""
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    for j in reversed(range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b]))):
        if int(m.jnt_type[j]) == hinge and np.linalg.norm(_off_axis(m, j, np.zeros(3))) <= AXIS_TOLERANCE:
            return j
    return None


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=float), np.asarray(quat, dtype=float))
    return out


def physics_of(model: mujoco.MjModel) -> dm_mujoco.Physics:
    """A dm_control Physics on an exact copy of ``model`` (through MuJoCo's binary format)."""
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return dm_mujoco.Physics.from_byte_string(buf.tobytes())


def _add_motors(spec: mujoco.MjSpec, joints: list[str]) -> None:
    for name in joints:
        act = spec.add_actuator()
        act.name = f"{name}_motor"
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_motor()
        act.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def _compile(spec: mujoco.MjSpec, where: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:  # mujoco raises ValueError with the compiler's message
        raise InputError(f"{where}: model does not compile: {_first_line(exc)}") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _joint_names(model: mujoco.MjModel) -> list[str]:
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(model.njnt)]


@contextlib.contextmanager
def _mujoco_warnings(into: list[str]):
    """Collect what MuJoCo warns while a model is read and compiled (its parser's and compiler's
    warnings reach Python's logging through dm_control's absl logger: 'XML contains a NaN',
    'joint has equal lower and upper limits, limit ignored'), as notes, instead of letting them
    print; a load that fails says why in its one error line, and they are dropped."""
    logger = logging.getLogger("absl")
    seen: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record.getMessage())

    handler = Collect(level=logging.WARNING)
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
    into.extend(f"MuJoCo: {' '.join(m.split())}" for m in dict.fromkeys(seen))


def _mujoco_warnings_as_notes(load: Callable[..., Robot]) -> Callable[..., Robot]:
    """``load``, with what MuJoCo warns meanwhile added to the robot's notes (:func:`_mujoco_warnings`)."""

    @functools.wraps(load)
    def wrapped(*args, **kwargs) -> Robot:
        said: list[str] = []
        with _mujoco_warnings(said):
            robot = load(*args, **kwargs)
        robot.notes.extend(said)
        return robot

    return wrapped


@_mujoco_warnings_as_notes
def load_robot(
    path: str | Path,
    end_effector: str | None = None,
    end_effector_offset: tuple[float, float, float] | None = None,
    joints: Sequence[str] | None = None,
    frozen: dict[str, float] | None = None,
    frozen_in_degrees: bool = False,
    where: str | None = None,
    armature: dict[str, float] | None = None,
    payload: Payload | None = None,
    obstacles: tuple[Obstacle, ...] = (),
) -> Robot:
    """Compile a model file (MJCF or URDF) into a :class:`Robot`; refuse what the pipeline cannot model.

    ``joints`` names the joints to optimise (default: every joint); every other joint is frozen
    at ``frozen[name]`` (SI units, or degrees for hinges with ``frozen_in_degrees``; default its
    reference position) by editing the model: the
    joint is deleted and its displacement baked into its body's pose, and actuators and joint
    equalities on it go too. A model with no actuator gets one motor (gear 1, no limits) per
    joint, as a URDF always does. Contacts are disabled: motion programs ignore collisions, and
    so do their replays. Every such edit is listed in :attr:`Robot.notes`.

    ``where`` starts the messages about ``joints`` and ``frozen`` (default: the model file).
    ``armature`` sets joints' armature (kg m^2: a drive's rotor inertia reflected through its gear).
    ``payload`` is added as a body fixed at the end effector (:mod:`pipeline.model.payload`); the
    end effector stays the point it was without it. ``obstacles`` are added as geoms of the world
    or of static bodies (:mod:`pipeline.model.obstacles`).

    Raises:
        InputError: the file is missing or does not compile, names a joint it does not have, has a
            joint that is not a hinge or a slide among those optimised, or no joint at all.
    """
    from pipeline.model.sources import read_source

    path = Path(path)
    source = read_source(path)
    spec = source.spec
    asked = where or str(path)
    where = str(path)
    notes = list(source.notes)
    model = _compile(spec, where)
    all_joints = _joint_names(model)
    if joints is not None:
        if not joints:
            raise InputError(f"{asked}: joints: name at least one joint to optimise")
        unknown = [j for j in joints if j not in all_joints]
        if unknown:
            raise InputError(
                f"{asked}: joints: {path.name} has no joint named {unknown[0]!r} (its joints: {', '.join(all_joints)})"
            )
        order = [j for j in all_joints if j in joints]
        if list(joints) != order:
            raise InputError(
                f"{asked}: joints: {list(joints)} does not match the joints of {path.name} in model order: {order}"
            )
    frozen_values = {}
    for j, name in enumerate(all_joints):
        if joints is None or name in joints:
            continue
        if name in (frozen or {}):
            kind = int(model.jnt_type[j])
            if kind not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise InputError(f"{asked}: [frozen] {name}: a ball or free joint stays at its reference")
            scale = np.pi / 180.0 if frozen_in_degrees and kind == int(mujoco.mjtJoint.mjJNT_HINGE) else 1.0
            frozen_values[name] = float(frozen[name]) * scale
        else:
            frozen_values[name] = float(model.qpos0[model.jnt_qposadr[j]])
    for name in frozen or {}:
        if name not in frozen_values:
            raise InputError(
                f"{asked}: [frozen] {quote(name)}: not a joint of {path.name} left out of the optimised joints"
            )
    if frozen_values:
        notes += freeze(spec, model, frozen_values, where)
        model = _compile(spec, where)
    for name, value in (armature or {}).items():
        joint = spec.joint(name)
        if joint is None:
            raise InputError(f"{asked}: [actuators] {quote(name)}: not a joint of {path.name}")
        if float(joint.armature) != value:
            old = float(joint.armature)
            notes.append(f"joint {name!r}: armature {old:.6g} -> {value:.6g} kg m^2 (the drive's rotor inertia)")
            joint.armature = value
    if armature:
        model = _compile(spec, where)
    carried = None
    if payload is not None:
        carried = find_end_effector(model, end_effector, end_effector_offset, asked)
        if carried is None:
            raise InputError(f"{asked}: [payload] needs an end effector to carry it; name one with end_effector")
        body_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, carried.body) or "world"
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY) >= 0:
            raise InputError(f"{asked}: [payload]: the model already has a body named {PAYLOAD_BODY!r}")
        notes.append(attach(spec, body_name, carried.point, carried.quat, payload))
        model = _compile(spec, where)
        carried = dataclasses.replace(carried, body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name))
    if obstacles:
        notes.append(add_obstacles(spec, model, tuple(obstacles), asked))
        model = _compile(spec, where)
    if model.nu == 0 and model.njnt:
        _add_motors(spec, _joint_names(model))
        notes.append("the model has no actuators: one motor per joint added (gear 1, no limits)")
        model = _compile(spec, where)
    collidable = model.npair or np.any(model.geom_contype) or np.any(model.geom_conaffinity)
    if collidable and not model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT):
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        notes.append(
            "contacts disabled: motion programs keep their clearance from the obstacles, and replays turn on "
            "the arm's contacts with them alone"
            if obstacles
            else "contacts disabled: motion programs and their replays ignore collisions"
        )
        model = _compile(spec, where)
    from_geometry = [
        b.name or f"body {i}"
        for i, b in enumerate(spec.bodies[1:], start=1)
        if not b.explicitinertial and model.body_mass[i] > 0
    ]
    if from_geometry and spec.compiler.inertiafromgeom != mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE:
        notes.append(
            f"inertias of {len(from_geometry)} bodies ({', '.join(from_geometry[:4])}"
            f"{', ...' if len(from_geometry) > 4 else ''}) computed from their geometry by MuJoCo "
            "(inertiafromgeom): only kinematic data was given"
        )
    robot = robot_from_model(path, model, notes=notes)
    robot.velocity_limits = {k: v for k, v in source.velocity_limits.items() if k in robot.joint_names}
    robot.source_kind = source.kind
    if carried is not None:  # the point it carries, not the payload's body (the most distal now)
        robot.end_effector_request, robot.end_effector_offset = end_effector, end_effector_offset
        robot.__dict__["end_effector"] = carried
        if "most distal" in carried.how:
            robot.notes.append(
                f'end effector: {carried.describe()}; name another with end_effector = "NAME" in the task'
            )
        return robot
    if end_effector is not None or end_effector_offset is not None:
        return with_end_effector(robot, end_effector, end_effector_offset)
    return robot


def robot_from_model(
    path: Path,
    model: mujoco.MjModel,
    end_effector: str | None = None,
    end_effector_offset: tuple[float, float, float] | None = None,
    notes: list[str] | None = None,
) -> Robot:
    """A :class:`Robot` from a compiled model (``path`` names it in messages)."""
    m = model
    if m.njnt == 0:
        raise InputError(f"{path}: the model has no joints")
    names, kinds = [], []
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        kind = JOINT_KINDS.get(int(m.jnt_type[j]))
        if kind is None:
            jtype = mujoco.mjtJoint(int(m.jnt_type[j])).name.removeprefix("mjJNT_").lower()
            raise InputError(
                f"{path}: joint '{name}' is a {jtype} joint; only hinge and slide joints "
                "(revolute and prismatic pairs) are supported"
            )
        names.append(name)
        kinds.append(kind)
    robot = Robot(
        path=path,
        physics=physics_of(m),
        joint_names=tuple(names),
        joint_kinds=tuple(kinds),
        end_effector_request=end_effector,
        end_effector_offset=end_effector_offset,
        notes=list(notes or []),
    )
    if end_effector is not None or end_effector_offset is not None:
        return with_end_effector(robot, end_effector, end_effector_offset)
    return robot


def with_end_effector(
    robot: Robot, name: str | None, offset: tuple[float, ...] | None, where: str | None = None
) -> Robot:
    """The same compiled arm with another end-effector point (checked now; ``where`` starts the
    message of a name the model does not have)."""
    ee = find_end_effector(robot.model, name, offset, where or str(robot.path))
    if name is None and offset is not None and ee is None:
        raise InputError(f"{where or robot.path}: end_effector_offset needs an end_effector to offset")
    new = dataclasses.replace(robot, end_effector_request=name, end_effector_offset=offset)
    new.__dict__["end_effector"] = ee
    return new


def state_scale(robot: Robot) -> np.ndarray:
    """Conversion of task-file units to SI per joint: degrees to radians for hinges, 1 for slides."""
    return np.array([np.pi / 180.0 if k == "hinge" else 1.0 for k in robot.joint_kinds])
