"""One MCAP file per experiment, in Foxglove's well-known protobuf messages.

The file opens in Foxglove and reads with any MCAP reader,
because every channel uses a schema Foxglove publishes (``foxglove.*``, protobuf encoding, the
schema's ``FileDescriptorSet`` stored in the file). Per trajectory ``<name>``:

- ``/<name>/joint_states`` (``foxglove.JointStates``), one message per sample: position,
  velocity, acceleration and effort (the torque) of every joint.
- ``/<name>/analytic_effort`` (``foxglove.JointStates``, effort only), one message per sample,
  only when the trajectory carries ``tau_analytic``.
- ``/<name>/tf`` (``foxglove.FrameTransforms``), one message per sample: the kinematic tree
  ``world`` -> ``<name>/link1`` -> ``<name>/link2`` -> ... (each body's pose in its parent
  body) and the end-effector site ``<name>/<site>`` in its body.
- ``/<name>/geometry`` (``foxglove.SceneUpdate``), one message at the first sample: the arm's
  links as entities attached (``frame_locked``) to the frames ``<name>/<body>``, so that the
  3D panel moves them with ``/<name>/tf``; in the trajectory's colour (:mod:`pipeline.io.viewing`).
- ``/<name>/ee_path`` (``foxglove.SceneUpdate``), one message at the first sample: the
  end-effector path as a line strip in ``world``.

and once per file, in every file, ``/scene`` (``foxglove.SceneUpdate``): the world body's geoms
(the base) in ``world``, in their model colours (an entity ``base`` without primitives where the
world body has none). Geoms are drawn as MuJoCo's viewer draws them by default
(groups 0-2, not fully transparent): boxes, spheres, ellipsoids and cylinders as Foxglove's
primitives, a capsule as a cylinder and two spheres, a mesh as a ``TriangleListPrimitive`` of
MuJoCo's compiled vertices and faces (a URDF's COLLADA meshes among them, converted by
:mod:`pipeline.model.meshes`); a plane (a floor) is left to the panel's grid. A body with mass
and no visible geometry is drawn as capsules from its origin to its children's origins (a
sphere where it has none): :func:`pipeline.io.viewing.stand_ins`, :mod:`pipeline.io.mcap_geometry`.

The end-effector path is a ``SceneUpdate`` with a ``LinePrimitive`` because that is the message
Foxglove's 3D panel draws as a polyline; ``PosesInFrame`` would need an orientation per point,
which a path of positions does not have, and is drawn as a row of arrows.

MCAP Metadata records: ``experiment`` (every key of the caller's metadata, non-strings as JSON,
plus ``pipeline_version``), ``robot`` (model name, file, joints), ``recording`` (the log time of
t = 0 and where it came from) and ``trajectory/<name>`` (samples, duration, joints, the
trajectory's ``meta`` as JSON). The MJCF file and every file it
includes are attached byte for byte, so the recording carries the arm it was computed with.

Times: ``log_time`` = ``publish_time`` = the start time plus the sample's time from the start
of the motion, in nanoseconds since the Unix epoch; the messages' own ``timestamp`` fields carry
the same time. The start time is ``SOURCE_DATE_EPOCH`` when that is set (reproducible runs give
byte-identical files), else the time the run loaded this module (:func:`log_start_ns`).

:mod:`pipeline.io.foxglove` gives the matching Foxglove layout (3D
panel framing the arm, plots of every joint's position and effort).
"""

from __future__ import annotations

import errno
import json
import os
import time
from operator import itemgetter
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, JointStatesChannel, SceneUpdateChannel
from foxglove.messages import (
    FrameTransform,
    FrameTransforms,
    JointState,
    JointStates,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Vector3,
)

from pipeline.errors import InputError, one_line, quote
from pipeline.io.foxglove import BASE_TOPIC, WORLD_FRAME
from pipeline.io.mcap_geometry import IDENTITY, Geometry, color, timestamp
from pipeline.io.viewing import trajectory_colors
from pipeline.model.kinematics import body_names, link_frames
from pipeline.model.robot import Robot
from pipeline.trajectory import Trajectory, check_trajectories
from pipeline.util.files import OutputError, atomic_path, json_default
from pipeline.version import __version__

_EE_PATH_THICKNESS = 0.01  # metres: visible next to 0.03-0.04 m link capsules
PROCESS_START_NS = time.time_ns()  # the default time of a recording's first sample (see log_start_ns)

_Channel = JointStatesChannel | FrameTransformsChannel | SceneUpdateChannel


def write_mcap(
    path: str | Path,
    robot: Robot,
    trajectories: list[Trajectory],
    metadata: dict[str, Any],
    start_ns: int | None = None,
) -> Path:
    """Write one experiment's trajectories to an MCAP file, atomically.

    Args:
        path: Destination ``.mcap`` file; its folder is created if needed. Until the file is
            complete it is written under a temporary name, so an interrupted run never leaves a
            half-written file under ``path``.
        robot: The arm the trajectories move (link frames, geometry and the attached MJCF come
            from it).
        trajectories: The motions to log, with distinct names; each becomes topics
            ``/<name>/...``.
        metadata: JSON-serialisable description of the experiment (task, solver settings,
            objective values, ...), written as the MCAP Metadata record ``experiment``.
        start_ns: Log time of t = 0 in nanoseconds since the Unix epoch; default
            :func:`log_start_ns` (``SOURCE_DATE_EPOCH``, else the run's start).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: no trajectory, two trajectories share a name, a trajectory has no samples,
            its arrays do not match its times and joints, or a time is negative (MCAP times
            are unsigned).
        TypeError: a metadata value is not JSON serialisable.
        InputError: ``SOURCE_DATE_EPOCH`` is set but is not whole seconds.
    """
    path = Path(path)
    _check(robot, trajectories)
    start = log_start_ns() if start_ns is None else int(start_ns)
    if not 0 <= start <= _MAX_START_NS:
        raise ValueError(f"start_ns must be between 0 and {_MAX_START_NS} (MCAP log times are unsigned), got {start}")
    # Records first, before any file exists: a value JSON cannot encode raises TypeError here.
    experiment = _experiment_record(metadata)
    records = {traj.name: _trajectory_record(traj) for traj in trajectories}
    model_files = _model_files(robot.path)
    tree = _FrameTree(robot)
    geometry = Geometry(robot)
    colors = dict(zip([t.name for t in trajectories], trajectory_colors([t.name for t in trajectories]), strict=True))
    # A private context: channels of the global context would outlive this file and clash with
    # the same topics in the next experiment's file.
    ctx = foxglove.Context()
    written: list[int] = []  # messages and metadata records, for the read-back

    def whole(tmp: Path) -> None:
        verify_mcap(tmp, messages=written[0], metadata=written[1], attachments=len(model_files))

    try:
        with (
            atomic_path(path, whole) as tmp,
            # mkstemp has already created the temporary file, hence allow_overwrite.
            foxglove.open_mcap(tmp, allow_overwrite=True, context=ctx) as writer,
        ):
            writer.write_metadata("experiment", experiment)
            writer.write_metadata("robot", _robot_record(robot))
            writer.write_metadata("recording", _recording_record(start, start_ns is None))
            for name, data in model_files.items():
                writer.attach(
                    log_time=start,
                    create_time=start,  # not the file's mtime: the same inputs give the same bytes
                    name=name,
                    media_type="application/xml",
                    data=data,
                )
            messages: list[tuple[int, _Channel, Any]] = []
            # the base, in every file (an entity without primitives where the world body has no geoms)
            base = geometry.base_entity(start)
            messages.append((start, SceneUpdateChannel(BASE_TOPIC, context=ctx), SceneUpdate(entities=[base])))
            for traj in trajectories:
                writer.write_metadata(f"trajectory/{traj.name}", records[traj.name])
                messages += _messages(ctx, tree, geometry, traj, start, colors[traj.name])
            # In time order across topics (a stable sort keeps each topic's own order), so that
            # chunks cover disjoint time ranges and a player reads each stretch of time from one.
            for ns, channel, msg in sorted(messages, key=itemgetter(0)):
                channel.log(msg, log_time=ns)
            written[:] = [len(messages), 3 + len(trajectories)]
    except RuntimeError as exc:  # the SDK's I/O errors (a full disk): one line, exit 2
        if "FoxgloveError" not in str(exc):
            raise
        raise OutputError(f"{path}: cannot be written: {one_line(exc)}") from None
    return path


def verify_mcap(path: Path, messages: int, metadata: int, attachments: int) -> None:
    """Read a finished ``.mcap`` back with mcap's reader (CRCs checked): its summary, every
    message, metadata record and attachment, and their counts against what was written.

    Raises:
        OSError: (``EIO``) the file is not whole; the message is one line.
    """
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise OSError(errno.EIO, "the file read back has no summary (cut short)")
            got = (
                sum(1 for _ in reader.iter_messages(log_time_order=False)),
                sum(1 for _ in reader.iter_metadata()),
                sum(1 for _ in reader.iter_attachments()),
            )
    except OSError:
        raise
    except Exception as exc:  # any failure to read our own file back means it is not whole
        raise OSError(errno.EIO, f"the file read back is not whole: {one_line(exc)}") from None
    if got != (messages, metadata, attachments):
        raise OSError(
            errno.EIO,
            f"the file read back has {got[0]} messages, {got[1]} metadata records and {got[2]} attachments, "
            f"not the {messages}, {metadata} and {attachments} written",
        )


_MAX_START_NS = 2**63 - 1 - 10**18  # leaves room for 31 years of samples after the start


def log_start_ns() -> int:
    """The log time of a recording's t = 0, in nanoseconds since the Unix epoch.

    ``SOURCE_DATE_EPOCH`` (whole seconds since 1970-01-01 UTC, the reproducible-builds
    convention) when it is set, so that the same inputs give byte-identical files; otherwise the
    time this process loaded the logger (:data:`PROCESS_START_NS`), so that every file of one run
    shares one time base and a player shows when the run was made.

    Raises:
        InputError: ``SOURCE_DATE_EPOCH`` is set to something other than whole seconds.
    """
    value = os.environ.get("SOURCE_DATE_EPOCH")
    if value is None or value.strip() == "":
        return PROCESS_START_NS
    text = value.strip()
    if not text.isdigit() or not text.isascii() or int(text) * 1_000_000_000 > _MAX_START_NS:
        raise InputError(f"SOURCE_DATE_EPOCH: expected whole seconds since 1970-01-01, got {quote(value)}")
    return int(text) * 1_000_000_000


def _check(robot: Robot, trajectories: list[Trajectory]) -> None:
    check_trajectories(robot, trajectories)
    for traj in trajectories:
        if np.min(traj.t) < 0:
            raise ValueError(f"trajectory {traj.name!r} has negative times; MCAP times are unsigned")


def _nanoseconds(t: np.ndarray) -> list[int]:
    # rint, not truncation: 0.1 s * 1e9 is 99999999.99999999 in binary floating point
    return [int(x) for x in np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)]


def _messages(
    ctx: foxglove.Context,
    tree: _FrameTree,
    geometry: Geometry,
    traj: Trajectory,
    start: int,
    rgb: tuple[int, int, int],
) -> list[tuple[int, _Channel, Any]]:
    """Every message of one trajectory as (log time in ns, channel, message), topic by topic."""
    out: list[tuple[int, _Channel, Any]] = []
    topic = f"/{traj.name}"
    times = [start + ns for ns in _nanoseconds(traj.t)]
    names = list(traj.joint_names)
    # Plain Python floats up front: indexing numpy arrays per element is ~10x slower.
    q, qd, qdd, tau = (np.asarray(a, dtype=float).T.tolist() for a in (traj.q, traj.qd, traj.qdd, traj.tau))

    states = JointStatesChannel(f"{topic}/joint_states", context=ctx)
    for k, ns in enumerate(times):
        joints = [
            JointState(name=name, position=p, velocity=v, acceleration=a, effort=e)
            for name, p, v, a, e in zip(names, q[k], qd[k], qdd[k], tau[k], strict=True)
        ]
        out.append((ns, states, JointStates(timestamp=timestamp(ns), joints=joints)))

    if traj.tau_analytic is not None:
        analytic = JointStatesChannel(f"{topic}/analytic_effort", context=ctx)
        for ns, efforts in zip(times, np.asarray(traj.tau_analytic, dtype=float).T.tolist(), strict=True):
            joints = [JointState(name=name, effort=e) for name, e in zip(names, efforts, strict=True)]
            out.append((ns, analytic, JointStates(timestamp=timestamp(ns), joints=joints)))

    tf = FrameTransformsChannel(f"{topic}/tf", context=ctx)
    for ns, transforms in zip(times, tree.transforms(traj), strict=True):
        stamp = timestamp(ns)
        msg = [
            FrameTransform(
                timestamp=stamp,
                parent_frame_id=parent,
                child_frame_id=child,
                translation=Vector3(x=p[0], y=p[1], z=p[2]),
                rotation=Quaternion(x=r[1], y=r[2], z=r[3], w=r[0]),  # MuJoCo wxyz -> xyzw
            )
            for parent, child, p, r in transforms
        ]
        out.append((ns, tf, FrameTransforms(transforms=msg)))

    first = times[0]
    entities = geometry.link_entities(traj.name, first, rgb)
    if entities:
        channel = SceneUpdateChannel(f"{topic}/geometry", context=ctx)
        out.append((first, channel, SceneUpdate(entities=entities)))

    if not np.all(np.isfinite(traj.ee)):  # no end-effector point: no path to draw
        return out
    line = LinePrimitive(
        type=LinePrimitiveLineType.LineStrip,
        pose=IDENTITY,
        thickness=_EE_PATH_THICKNESS,
        points=[Point3(x=x, y=y, z=z) for x, y, z in np.asarray(traj.ee, dtype=float).T.tolist()],
        color=color(rgb),
    )
    entity = SceneEntity(
        timestamp=timestamp(first),
        frame_id=WORLD_FRAME,
        id=f"{traj.name}/ee_path",
        lines=[line],  # lifetime left unset: the path stays for the whole recording
    )
    out.append((first, SceneUpdateChannel(f"{topic}/ee_path", context=ctx), SceneUpdate(entities=[entity])))
    return out


class _FrameTree:
    """The arm's kinematic tree as frame ids, and each frame's pose in its parent along a motion."""

    def __init__(self, robot: Robot):
        m = robot.model
        self.robot = robot
        self.bodies = [(name, int(m.body_parentid[b])) for b, name in enumerate(body_names(robot))]
        # the end-effector point as a frame of its own on its body (a site, or a body's offset point)
        self.site: tuple[str, int, np.ndarray, np.ndarray] | None = None
        ee = robot.end_effector
        if ee is not None and (ee.kind == "site" or np.any(ee.point)):
            name = ee.name if ee.kind == "site" else f"{ee.name}_end_effector"
            self.site = (name, ee.body, ee.point.copy(), ee.quat.copy())

    def transforms(self, traj: Trajectory) -> list[list[tuple[str, str, list[float], list[float]]]]:
        """Per sample: (parent frame, child frame, translation, quaternion wxyz) of every frame."""
        frames = link_frames(self.robot, traj.q)
        N = np.shape(traj.t)[0]

        def frame_id(body: int) -> str:
            return WORLD_FRAME if body == 0 else f"{traj.name}/{self.bodies[body][0]}"

        columns = []  # (parent, child, positions (N, 3), quaternions (N, 4)) per frame
        for b in range(1, len(self.bodies)):
            name, parent = self.bodies[b]
            pos, quat = frames[name]
            if parent != 0:
                # The local pose follows from the world poses: p_rel = R_p^T (p - p_p), q_rel = q_p* q
                ppos, pquat = frames[self.bodies[parent][0]]
                pos = _rotate(_conjugate(pquat), pos - ppos)
                quat = _multiply(_conjugate(pquat), quat)
            columns.append((frame_id(parent), frame_id(b), pos, quat))
        if self.site is not None:
            site, body, spos, squat = self.site
            columns.append((frame_id(body), f"{traj.name}/{site}", np.tile(spos, (N, 1)), np.tile(squat, (N, 1))))
        per_frame = [(parent, child, pos.tolist(), quat.tolist()) for parent, child, pos, quat in columns]
        return [[(parent, child, p[k], r[k]) for parent, child, p, r in per_frame] for k in range(N)]


def _conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (wxyz), row by row."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=1,
    )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (N, 3) by unit quaternions q (N, 4, wxyz)."""
    w, u = q[:, :1], q[:, 1:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _model_files(path: Path) -> dict[str, bytes]:
    """The MJCF file and the files it includes, recursively, by path relative to its folder.

    Attached as they are rather than re-exported: MuJoCo's XML writer rounds numbers to six
    significant figures, and the files are the single source of every physical parameter.
    """
    files: dict[str, bytes] = {}
    pending = [path]
    while pending:
        file = pending.pop()
        name = os.path.relpath(file, path.parent)
        if name in files:
            continue
        files[name] = file.read_bytes()
        # MuJoCo resolves include paths against the main model file's folder
        pending += [path.parent / inc.get("file", "") for inc in ElementTree.fromstring(files[name]).iter("include")]
    return files


def _as_text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=json_default)


def _experiment_record(metadata: dict[str, Any]) -> dict[str, str]:
    # MCAP metadata is a string -> string map: nested settings go in as JSON text.
    record = {str(key): _as_text(value) for key, value in metadata.items()}
    record.setdefault("pipeline_version", __version__)
    return record


def _robot_record(robot: Robot) -> dict[str, str]:
    return {
        "name": robot.name,
        "model_file": robot.path.name,
        "joint_names": _as_text(list(robot.joint_names)),
        "joint_kinds": _as_text(list(robot.joint_kinds)),
        "end_effector": robot.end_effector.describe() if robot.end_effector is not None else "",
    }


def _recording_record(start: int, default: bool) -> dict[str, str]:
    source = "SOURCE_DATE_EPOCH" if default and os.environ.get("SOURCE_DATE_EPOCH", "").strip() else "run start"
    return {
        "log_start_ns": str(start),
        "log_start_source": source if default else "caller",
        "time_note": "log_time = log_start_ns + the sample's time from the start of the motion",
    }


def _trajectory_record(traj: Trajectory) -> dict[str, str]:
    return {
        "samples": str(np.shape(traj.t)[0]),
        "duration_s": repr(traj.T),
        "joint_names": _as_text(list(traj.joint_names)),
        "has_tau_analytic": _as_text(traj.tau_analytic is not None),
        "meta": _as_text(traj.meta),
    }
