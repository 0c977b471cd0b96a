"""One Rerun recording (``.rrd``) per experiment: the arm in 3D, its paths, and its time series.

Open a file with ``rerun FILE.rrd``. Everything time-dependent is on one timeline, ``time``
(a duration, seconds from the start of the motion, so it starts at 0); everything else is
static. Entity paths (each part escaped with :func:`rerun.escape_entity_path_part`):

- ``/<traj>/arm/<body>``: ``Transform3D``, the body's world pose at every sample.
- ``/<traj>/arm/<body>/<geom>``: static geometry of each MJCF geom, in its body's frame
  (``Capsules3D``, ``Cylinders3D``, ``Ellipsoids3D`` for spheres and ellipsoids, ``Boxes3D``, and
  ``Mesh3D`` with MuJoCo's compiled vertices and faces under a static ``Transform3D``), with the
  model's sizes and poses, in the trajectory's colour (:mod:`pipeline.io.viewing`), so that
  overlaid arms are told apart; geoms are drawn as MuJoCo's viewer draws them by default
  (groups 0-2, not fully transparent), a plane (a floor) is left to the view's grid. A URDF's
  COLLADA meshes arrive converted (:mod:`pipeline.model.meshes`), as mesh geoms.
- ``/<traj>/arm/<body>/capsule<k>``: for a body with mass and no visible geometry, static
  ``Capsules3D`` from its origin to each child's origin (``Ellipsoids3D``, a sphere, where it
  has no child), in the trajectory's colour (:func:`pipeline.io.viewing.stand_ins`).
- ``/base/<geom>``: the world body's geoms (the arm's base), once, in their model colours.
- ``/<traj>/ee_path``: static ``LineStrips3D``, the end-effector path, in the trajectory's colour.
- ``/stations``: static ``Points3D``, the end-effector point at the start and the end.
- ``/angles/<joint>/<traj>``: ``Scalars``, the joint angle (rad; m for a slide joint).
- ``/torques/<joint>/<traj>``: ``Scalars``, the torque (N m; N); ``/torques/<joint>/<traj>_analytic``
  when the trajectory carries ``tau_analytic`` (for the simulation: the thesis's torque of the plan).
- ``/experiment``: static ``TextDocument``, the experiment's metadata as JSON.

The default blueprint shows one 3D view of every arm, its camera placed to frame the whole reach
and both stations (:func:`pipeline.io.viewing.framing`), beside a grid of plots, one row per joint:
angle on the left, torque on the right, each plot with room above its curves for the legend.
Series of one plot are drawn in decreasing widths, so that a replay that coincides with its plan
still shows both. The side panels start collapsed, and the time panel plays at
:data:`PLAYBACK_SPEED`, looping.
"""

from __future__ import annotations

import errno
import importlib.util
import json
import subprocess
import threading
import uuid
import warnings
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.errors import one_line
from pipeline.io.viewing import ANALYTIC, StandIn, framing, stand_ins, trajectory_colors, visible_geom
from pipeline.model.kinematics import body_names, link_frames
from pipeline.model.robot import Robot
from pipeline.trajectory import Trajectory, check_trajectories
from pipeline.util.files import OutputError, atomic_path, json_default, mark_stuck_writer, require_room
from pipeline.version import __version__

APPLICATION_ID = "pipeline"
TIMELINE = "time"
BASE = "base"  # entity of the world body's geoms
STAND_IN = "capsule"  # /<traj>/arm/<body>/capsule<k>: a stand-in for a body without geometry
_STAND_IN_RGBA = [128, 128, 128, 255]  # the model colour of a stand-in (a trajectory's replaces it)
STATIONS = "stations"
PLAYBACK_SPEED = 0.25  # a motion of half a second plays over two seconds
_EE_PATH_RADIUS = 0.005  # metres: visible next to 0.03-0.04 m link capsules
_STATION_RADIUS = 0.02  # metres
_STATION_COLOR = (20, 20, 20)
_SERIES_WIDTHS = (6.0, 4.0, 2.5, 1.5, 1.0, 1.0)  # px, widest drawn first: a line on top of another stays visible
_SOLID = rr.components.FillMode.Solid
_SEE_THROUGH = rr.components.FillMode.MajorWireframe
_VIEWER_FOV_DEG = 55.0  # the 3D view's vertical field of view
_LEGEND_ROOM = 0.5  # the time axis runs on past the end by this fraction of T: the legend's place


# The size of a recording, measured (rerun-sdk 0.46.1) on 72 files: 12 arms (2 to 7 joints, 2 to
# 13 bodies, up to 1.8e5 mesh vertices and faces: the UR10's and Kinova's COLLADA meshes), 1 to 4
# trajectories of 401 to 20001 samples, some with analytic torques; random torques, which do not
# compress, so that real motions come out smaller. Fitted by least squares on relative error:
#   bytes = 128 kB + per trajectory and body (8 kB + 40 B per sample)
#           + per plotted series (8 kB + 20 B per sample) + 9 B per mesh vertex and face per trajectory
# within -13 % / +14 % of every file (a 2-joint arm's 401 samples: 224 kB; a 7-joint arm's 4 x 401
# samples: 1.59 MB). The room asked for is RRD_MARGIN times that (1.3 to 1.7 times each measured
# file): it must not refuse a recording that fits (the old rule asked 10 to 20 times the file),
# nor let one start that cannot finish (on a full disk the SDK blocks for ever).
RRD_FLOOR = 128_000  # bytes: the blueprint, the view coordinates, the stations
RRD_PER_ENTITY = 8_000  # bytes per body of a trajectory, and per plotted series (a joint's angle or torque)
RRD_PER_BODY_SAMPLE = 40  # bytes of a body's transform per sample (translation, quaternion, time)
RRD_PER_SERIES_SAMPLE = 20  # bytes of a scalar per sample (value, time)
RRD_PER_MESH_ELEMENT = 9  # bytes per mesh vertex and face, per trajectory (each arm carries its meshes)
RRD_MARGIN = 1.5


def rrd_bytes(robot: Robot, trajectories: list[Trajectory], document: str = "") -> float:
    """The room :func:`write_rrd` asks for on the disk (bytes): the measured rule above, times
    :data:`RRD_MARGIN`, plus the experiment's text document."""
    bodies = robot.model.nbody - 1  # every body but the world has a transform per sample
    size = float(RRD_FLOOR)
    for traj in trajectories:
        samples = len(traj.t)
        series = len(traj.joint_names) * (3 if traj.tau_analytic is not None else 2)
        size += bodies * (RRD_PER_ENTITY + RRD_PER_BODY_SAMPLE * samples)
        size += series * (RRD_PER_ENTITY + RRD_PER_SERIES_SAMPLE * samples)
        size += RRD_PER_MESH_ELEMENT * (robot.model.nmeshvert + robot.model.nmeshface)
    return RRD_MARGIN * size + len(document.encode())


def write_rrd(
    path: str | Path,
    robot: Robot,
    trajectories: list[Trajectory],
    metadata: dict[str, Any],
) -> Path:
    """Write one experiment's trajectories to a Rerun ``.rrd`` file, atomically.

    Args:
        path: Destination ``.rrd`` file; its folder is created if needed. Until the recording is
            complete (footer written) it is written under a temporary name, so an interrupted
            run never leaves a half-written file under ``path``.
        robot: The arm the trajectories move (link poses and geometry come from its model).
        trajectories: The motions to log, with distinct names.
        metadata: JSON-serialisable description of the experiment (task, solver settings,
            objective values, ...), shown as the ``/experiment`` text document.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: no trajectory, two trajectories share a name, a trajectory has no samples,
            or its arrays do not match its times and joints.
        TypeError: a metadata value is not JSON serialisable.
        RuntimeError: Rerun logging is switched off (environment variable ``RERUN=off``), which
            would leave an empty file.
    """
    path = Path(path)
    check_trajectories(robot, trajectories)
    document = _experiment_document(metadata, trajectories)  # before any file: may raise TypeError
    geometry = _geometry(robot)
    colors = trajectory_colors([traj.name for traj in trajectories])
    blueprint = _blueprint(robot, trajectories)
    # A fresh recording id per file: the default id is shared by the whole process. Every call
    # below passes strict=True, so bad data raises (and no file is kept) instead of being
    # dropped with a warning, Rerun's default.
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    if not rr.is_enabled(rec):
        raise RuntimeError(f"{path}: Rerun logging is disabled (environment variable RERUN=off)")
    # room for the file first (rrd_bytes: measured, with a margin): on a full disk the SDK's file
    # sink would block for ever
    need = rrd_bytes(robot, trajectories, document)
    require_room(path, need, "the Rerun recording")

    def record(tmp: Path) -> None:
        try:
            rec.save(tmp, default_blueprint=blueprint)
        except RuntimeError as exc:  # the SDK's own I/O errors (a full disk at its first write)
            raise OutputError(f"{path}: cannot be written: {one_line(exc)}") from None
        try:
            task = metadata.get("task")
            rec.send_recording_name(task if isinstance(task, str) else path.stem)
            rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, strict=True)
            text = rr.TextDocument(document, media_type=rr.MediaType.MARKDOWN)
            rec.log("experiment", text, static=True, strict=True)
            for geom, parts in geometry.get(body_names(robot)[0], []):
                _log_geom(rec, f"{BASE}/{rr.escape_entity_path_part(geom)}", parts, None)
            _log_stations(rec, trajectories)
            widths = _series_widths(trajectories)
            for index, (traj, color) in enumerate(zip(trajectories, colors, strict=True)):
                # the first trajectory solid, the others as wireframes, so that a replay that
                # coincides with its plan leaves the plan visible
                fill = _SOLID if index == 0 else _SEE_THROUGH
                _log_trajectory(rec, robot, geometry, traj, color, fill, widths, trajectories)
        finally:
            # Closing the file sink writes the footer that `rerun rrd verify` checks; on an
            # exception it still releases the file before atomic_path removes it.
            rec.disconnect()

    with atomic_path(path, verify_rrd) as tmp:
        _bounded(record, tmp, path, WRITE_SECONDS + need / WRITE_BYTES_PER_SECOND)
    return path


# writing a recording: seconds for megabytes; beyond this the SDK is taken to be stuck (on a disk
# that fills during the write it blocks for ever, in save(), a log call or disconnect(), at random)
WRITE_SECONDS, WRITE_BYTES_PER_SECOND = 60.0, 1e6


def _bounded(record, tmp: Path, path: Path, seconds: float) -> None:
    """Run ``record(tmp)`` in a thread and wait at most ``seconds``: a write that does not end
    is one line, and the process is marked to end without the interpreter's shutdown, which
    would wait for the SDK too (:func:`pipeline.util.files.mark_stuck_writer`). The wait is in
    Python, so Ctrl-C and SIGTERM act at once."""
    done = threading.Event()
    failure: list[BaseException] = []

    def run() -> None:
        try:
            record(tmp)
        except BaseException as exc:  # handed to the waiting thread
            failure.append(exc)
        finally:
            done.set()

    threading.Thread(target=run, name="rerun-write", daemon=True).start()
    if not done.wait(seconds):
        mark_stuck_writer("the Rerun SDK")
        raise OutputError(
            f"{path}: cannot be written: the Rerun SDK did not finish the file within {seconds:.0f} s "
            "(is the disk full?)"
        )
    if failure:
        raise failure[0]


VERIFY_SECONDS = 120  # `rerun rrd verify` of one file; it takes well under a second per MB


def _rerun_binary() -> Path | None:
    """The ``rerun`` executable the SDK ships (in the ``rerun_cli`` package), if installed."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or not spec.submodule_search_locations:
        return None
    binary = Path(next(iter(spec.submodule_search_locations))) / "rerun"
    return binary if binary.is_file() else None


def verify_rrd(path: Path) -> None:
    """Read a finished ``.rrd`` back: its footer, then every chunk (``rerun rrd verify``).

    The Rerun SDK reports no error when the disk fills or the file is cut short, so a recording
    is checked before it is renamed into place.

    Raises:
        OSError: (``EIO``) the recording is not whole; the message is one line.
    """
    import rerun_bindings

    if not rerun_bindings.check_for_rrd_footer(str(path)):
        raise OSError(errno.EIO, "the recording read back has no footer (cut short)")
    binary = _rerun_binary()
    if binary is None:  # no CLI: the footer (written last, on close) is the check
        return
    try:
        done = subprocess.run(
            [str(binary), "rrd", "verify", str(path)],
            capture_output=True,
            text=True,
            timeout=VERIFY_SECONDS,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise OSError(errno.EIO, f"`rerun rrd verify` did not finish in {VERIFY_SECONDS} s") from None
    if done.returncode != 0:
        lines = [line.strip() for line in (done.stderr + done.stdout).splitlines() if line.strip()]
        why = one_line(lines[0]) if lines else f"exit status {done.returncode}"
        raise OSError(errno.EIO, f"the recording read back is not whole: {why}")


def _log_stations(rec: rr.RecordingStream, trajectories: list[Trajectory]) -> None:
    for traj in trajectories:
        ee = np.asarray(traj.ee, dtype=float)
        if np.all(np.isfinite(ee)):
            points = rr.Points3D(
                [ee[:, 0], ee[:, -1]],
                radii=_STATION_RADIUS,
                colors=[_STATION_COLOR],
                labels=["start", "end"],
                show_labels=True,
            )
            rec.log(STATIONS, points, static=True, strict=True)
            return


def _log_geom(
    rec: rr.RecordingStream,
    entity: str,
    parts: list[Any],
    rgb: tuple[int, int, int] | None,
    fill: rr.components.FillMode = _SOLID,
) -> None:
    """A geom's archetypes; ``rgb`` replaces the model's colour (its alpha is kept)."""
    for part in parts:
        if isinstance(part, _Colored):
            rgba = part.rgba if rgb is None else [*rgb, part.rgba[3]]
            part = part.make(rgba, fill)
        rec.log(entity, part, static=True, strict=True)


def _series_label(traj: Trajectory, trajectories: list[Trajectory], analytic: bool = False) -> str:
    """A series' name in the legends: the trajectory's, and "analytic" for a second torque
    (prefixed by the trajectory's name when several carry one)."""
    if not analytic:
        return traj.name
    several = sum(t.tau_analytic is not None for t in trajectories) > 1
    return f"{traj.name} analytic" if several else "analytic"


def _series_widths(trajectories: list[Trajectory]) -> dict[str, float]:
    """Line width by entity name (the trajectory's, or ``<name>_analytic``): the viewer draws a
    plot's series in the order of their entity paths, so the first drawn is the widest."""
    names = [t.name for t in trajectories] + [f"{t.name}_analytic" for t in trajectories if t.tau_analytic is not None]
    order = sorted(names, key=rr.escape_entity_path_part)
    return {name: _SERIES_WIDTHS[min(k, len(_SERIES_WIDTHS) - 1)] for k, name in enumerate(order)}


def _log_trajectory(
    rec: rr.RecordingStream,
    robot: Robot,
    geometry: dict[str, list[tuple[str, list[Any]]]],
    traj: Trajectory,
    color: tuple[int, int, int],
    fill: rr.components.FillMode,
    widths: dict[str, float],
    trajectories: list[Trajectory] | None = None,
) -> None:
    name = rr.escape_entity_path_part(traj.name)
    # Whole nanoseconds rounded to nearest, as in the MCAP file: Rerun truncates float seconds,
    # which would put t = 0.7/999 s (700700.7 ns) at 700700 ns instead of 700701 ns.
    ns = np.rint(np.asarray(traj.t, dtype=float) * 1e9).astype(np.int64)
    time = [rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))]
    frames = link_frames(robot, traj.q)
    for body, (pos, quat) in frames.items():
        entity = f"{name}/arm/{rr.escape_entity_path_part(body)}"
        rec.send_columns(
            entity,
            indexes=time,
            columns=rr.Transform3D.columns(translation=pos, quaternion=quat[:, [1, 2, 3, 0]]),
            strict=True,
        )
        for geom, parts in geometry.get(body, []):
            _log_geom(rec, f"{entity}/{rr.escape_entity_path_part(geom)}", parts, color, fill)
    if np.all(np.isfinite(traj.ee)):  # a model without an end-effector point has no path
        rec.log(
            f"{name}/ee_path",
            rr.LineStrips3D([np.asarray(traj.ee, dtype=float).T], colors=[color], radii=_EE_PATH_RADIUS),
            static=True,
            strict=True,
        )

    others = trajectories or [traj]
    label = _series_label(traj, others)
    series = [("angles", traj.q, traj.name, label, color), ("torques", traj.tau, traj.name, label, color)]
    if traj.tau_analytic is not None:
        key = f"{traj.name}_analytic"
        series.append(("torques", traj.tau_analytic, key, _series_label(traj, others, analytic=True), ANALYTIC))
    for group, values, key, label, rgb in series:
        for j, joint in enumerate(traj.joint_names):
            entity = f"{group}/{rr.escape_entity_path_part(joint)}/{rr.escape_entity_path_part(key)}"
            style = rr.SeriesLines(names=label, colors=[rgb], widths=[widths[key]])
            rec.log(entity, style, static=True, strict=True)
            scalars = rr.Scalars.columns(scalars=np.asarray(values[j], dtype=float))
            rec.send_columns(entity, indexes=time, columns=scalars, strict=True)


class _Colored:
    """An archetype whose colour is chosen when it is logged (the trajectory's, or the model's)."""

    def __init__(self, rgba: list[int], make: Any):
        self.rgba = rgba
        self.make = make


def _geometry(robot: Robot) -> dict[str, list[tuple[str, list[Any]]]]:
    """The model's drawn geoms by body name: (geom name, archetypes in the body's frame)."""
    m = robot.model
    bodies = body_names(robot)
    out: dict[str, list[tuple[str, list[Any]]]] = {}
    for g in range(m.ngeom):
        if not visible_geom(m, g):
            continue
        rgba = [int(c) for c in np.rint(np.clip(m.geom_rgba[g], 0.0, 1.0) * 255)]
        parts = _archetypes(m, g, rgba)
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        if parts is None:
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                continue  # a scene's floor: the 3D view draws its own ground grid
            kind = mujoco.mjtGeom(int(m.geom_type[g])).name.removeprefix("mjGEOM_").lower()
            warnings.warn(f"{robot.path}: geom {name!r} is a {kind}, which is not drawn", stacklevel=3)
            continue
        out.setdefault(bodies[int(m.geom_bodyid[g])], []).append((name, parts))
    # bodies with mass and nothing to draw: capsules between the joint frames (not MuJoCo geoms;
    # only visible geoms are logged, so these names meet none of a body's own)
    for body, capsules in stand_ins(m).items():
        for k, capsule in enumerate(capsules):
            out.setdefault(bodies[body], []).append((f"{STAND_IN}{k}", [_Colored(_STAND_IN_RGBA, _stand_in(capsule))]))
    return out


def _stand_in(capsule: StandIn) -> Any:
    """A stand-in capsule (or sphere) as a Rerun archetype, in its body's frame."""
    q = capsule.quat
    xyzw = [q[1], q[2], q[3], q[0]]
    if capsule.sphere:

        def make(c, fill):
            return rr.Ellipsoids3D(
                half_sizes=[[capsule.radius] * 3], centers=[capsule.start], colors=[c], fill_mode=fill
            )

    else:

        def make(c, fill):  # Rerun's capsule starts at its translation and runs along its +z
            return rr.Capsules3D(
                lengths=[2 * capsule.half_length],
                radii=[capsule.radius],
                translations=[capsule.start],
                quaternions=[xyzw],
                colors=[c],
                fill_mode=fill,
            )

    return make


def _archetypes(m: mujoco.MjModel, g: int, rgba: list[int]) -> list[Any] | None:
    """One MuJoCo geom as Rerun archetypes, or None for kinds without one (plane, hfield, ...).

    MuJoCo's primitives are centred on the geom frame with their axis along its z; Rerun's
    capsules instead start at the local origin and extend along +z, hence the shifted origin.
    """
    kind, size, pos, quat = int(m.geom_type[g]), m.geom_size[g], m.geom_pos[g], m.geom_quat[g]
    xyzw = [quat[1], quat[2], quat[3], quat[0]]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        radius, half = float(size[0]), float(size[1])
        axis = np.zeros(3)
        mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, half]), quat)

        def make(c, fill):
            return rr.Capsules3D(
                lengths=[2 * half],
                radii=[radius],
                translations=[pos - axis],
                quaternions=[xyzw],
                colors=[c],
                fill_mode=fill,
            )

    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:

        def make(c, fill):
            return rr.Cylinders3D(
                lengths=[2 * float(size[1])],
                radii=[float(size[0])],
                centers=[pos],
                quaternions=[xyzw],
                colors=[c],
                fill_mode=fill,
            )

    elif kind in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
        half_sizes = [float(size[0])] * 3 if kind == mujoco.mjtGeom.mjGEOM_SPHERE else size

        def make(c, fill):
            return rr.Ellipsoids3D(
                half_sizes=[half_sizes], centers=[pos], quaternions=[xyzw], colors=[c], fill_mode=fill
            )

    elif kind == mujoco.mjtGeom.mjGEOM_BOX:

        def make(c, fill):
            return rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=[xyzw], colors=[c], fill_mode=fill)

    elif kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = int(m.geom_dataid[g])
        v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
        f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
        vertices = m.mesh_vert[v0 : v0 + nv].astype(np.float32)
        faces = m.mesh_face[f0 : f0 + nf].astype(np.uint32)
        # Mesh3D has no pose of its own: a static transform places it in the body's frame
        place = rr.Transform3D(translation=pos, quaternion=xyzw)

        def make(c, fill):  # a mesh has no wireframe mode: translucent instead
            albedo = c if fill == _SOLID else [*c[:3], 96]
            return rr.Mesh3D(vertex_positions=vertices, triangle_indices=faces, albedo_factor=albedo)

        return [place, _Colored(rgba, make)]
    else:
        return None
    return [_Colored(rgba, make)]


def _blueprint(robot: Robot, trajectories: list[Trajectory]) -> rrb.Blueprint:
    """One framed 3D view of every arm beside a grid of plots; the side panels collapsed."""
    view = framing(robot, trajectories)
    parts = [rr.escape_entity_path_part(traj.name) for traj in trajectories]
    contents = [f"+ /{BASE}/**", f"+ /{STATIONS}"]
    contents += [item for part in parts for item in (f"+ /{part}/arm/**", f"+ /{part}/ee_path")]
    scene = rrb.Spatial3DView(
        name="arm",
        origin="/",
        contents=contents,
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, position=view.eye(_VIEWER_FOV_DEG), look_target=view.center, eye_up=view.up
        ),
    )
    end = max(traj.T for traj in trajectories)
    # the time axis from 0 on past the end, where the legend sits clear of the curves
    span = rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seconds=-0.02 * end),
        end=rr.TimeRangeBoundary.absolute(seconds=(1 + _LEGEND_ROOM) * end),
    )
    plots = []
    for j, (joint, kind) in enumerate(zip(robot.joint_names, robot.joint_kinds, strict=True)):
        jp = rr.escape_entity_path_part(joint)
        angle, torque = ("m", "N") if kind == "slide" else ("rad", "N m")
        angles = [traj.q[j] for traj in trajectories]
        torques = [traj.tau[j] for traj in trajectories]
        torques += [traj.tau_analytic[j] for traj in trajectories if traj.tau_analytic is not None]
        for name, origin, values in (
            (f"{joint} [{angle}]", f"/angles/{jp}", angles),
            (f"{joint} torque [{torque}]", f"/torques/{jp}", torques),
        ):
            plots.append(
                rrb.TimeSeriesView(
                    name=name,
                    origin=origin,
                    # both axes fixed by the data: a view that first draws before its data has
                    # streamed in (the web viewer) would otherwise keep an empty range
                    axis_x=rrb.TimeAxis(link="Independent", view_range=span),
                    axis_y=rrb.ScalarAxis(range=_range(np.concatenate(values))),
                    plot_legend=rrb.PlotLegend(corner="RightTop", visible=True),
                )
            )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(scene, rrb.TextDocumentView(name="experiment", origin="/experiment")),
            rrb.Grid(*plots, grid_columns=2),
            column_shares=[1, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, playback_speed=PLAYBACK_SPEED, loop_mode="all"),
    )


def _range(values: np.ndarray) -> tuple[float, float]:
    """The data's range with a margin of 5 % on each side."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    lo, hi = (float(values.min()), float(values.max())) if values.size else (-1.0, 1.0)
    margin = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    return lo - margin, hi + margin


def _experiment_document(metadata: dict[str, Any], trajectories: list[Trajectory]) -> str:
    record = {
        "experiment": {"pipeline_version": __version__, **metadata},
        "trajectories": {
            traj.name: {"samples": int(np.shape(traj.t)[0]), "duration_s": traj.T, "meta": traj.meta}
            for traj in trajectories
        },
    }
    return "```json\n" + json.dumps(record, indent=2, default=json_default) + "\n```\n"
