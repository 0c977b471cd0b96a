"""MCAP and Rerun logs, read back: what was put in is what comes out.

The trajectories are synthetic (smooth joint motions of the real models, torques from
``mj_inverse``), so no test here depends on the optimiser. MCAP files are read with ``mcap``'s
reader and decoded with ``google.protobuf`` from the ``FileDescriptorSet`` each schema carries
(``mcap-protobuf-support`` is not a dependency); ``.rrd`` files are read with
``rerun.chunk.RrdReader``, and both are checked with the Rerun CLI. The arm's geometry is
checked against MuJoCo's own placement of every geom (``geom_xpos``, ``geom_xmat``), and mesh
geoms against the vertices written in the MJCF.
"""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from conftest import ROOT
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from rerun.chunk import RrdReader

import pipeline
from pipeline.errors import InputError
from pipeline.io import mcap_log as log_mcap
from pipeline.io import rerun_log as log_rerun
from pipeline.io.foxglove import foxglove_layout, write_foxglove_layout
from pipeline.io.mcap_log import log_start_ns, write_mcap
from pipeline.io.rerun_log import write_rrd
from pipeline.io.viewing import hex_color, trajectory_colors
from pipeline.model.dynamics import MujocoDynamics
from pipeline.model.kinematics import body_names, end_effector_path, link_frames
from pipeline.model.robot import load_robot
from pipeline.trajectory import Trajectory

METADATA = {
    "task": "synthetic test motion",
    "solver": {"n_terms": 2, "terms": "trig", "objective": "effort", "nodes": 64},
    "objective_values": {"optimal": 123.25, "standard": np.float64(150.5)},
    "version": pipeline.__version__,
}


def _trajectory(robot, name: str, T: float, N: int, amplitude: float) -> Trajectory:
    """A smooth motion of every joint with its exact derivatives and inverse-dynamics torques."""
    t = np.linspace(0.0, T, N)
    n = robot.n
    w = 2 * np.pi / T
    a = amplitude * np.linspace(0.6, 1.0, n)[:, None]
    phase = 0.7 * np.arange(n)[:, None]
    q = a * np.sin(w * t + phase)
    qd = a * w * np.cos(w * t + phase)
    qdd = -a * w**2 * np.sin(w * t + phase)
    tau = MujocoDynamics(robot).torque(q, qd, qdd)
    ee = end_effector_path(robot, q)
    return Trajectory(name, t, q, qd, qdd, tau, robot.joint_names, ee, meta={"amplitude": amplitude})


def _experiment(robot) -> list[Trajectory]:
    plan = _trajectory(robot, "optimal", 0.7, 1000, 0.8)
    sim = _trajectory(robot, "simulation", 0.7, 1000, 0.8)
    # a replay's applied torque differs slightly from the thesis's torque of the plan
    sim.tau_analytic = plan.tau.copy()
    sim.tau = plan.tau + 1e-3 * np.sin(np.arange(plan.tau.size)).reshape(plan.tau.shape)
    standard = _trajectory(robot, "standard", 0.9, 700, 0.5)  # its own duration and sample count
    return [plan, sim, standard]


@pytest.fixture(scope="module", params=["arm2r", "arm3r"])
def experiment(request):
    robot = request.getfixturevalue(request.param)
    return robot, _experiment(robot)


@pytest.fixture(scope="module")
def mcap_file(experiment, tmp_path_factory):
    robot, trajectories = experiment
    path = tmp_path_factory.mktemp("mcap") / "experiment.mcap"
    assert write_mcap(path, robot, trajectories, METADATA) == path
    return path


@pytest.fixture(scope="module")
def rrd_file(experiment, tmp_path_factory):
    robot, trajectories = experiment
    path = tmp_path_factory.mktemp("rrd") / "experiment.rrd"
    assert write_rrd(path, robot, trajectories, METADATA) == path
    return path


def _rerun_cli(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("rerun")
    if not exe.exists():
        found = shutil.which("rerun")
        if found is None:
            pytest.fail(f"the Rerun CLI is missing (neither {exe} nor `rerun` on PATH): run `make install`")
        exe = Path(found)
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120)


# ---------------------------------------------------------------------------------------------
# MCAP
# ---------------------------------------------------------------------------------------------


def _message_class(schema):
    """The protobuf class of an MCAP schema, built from the FileDescriptorSet it carries."""
    assert schema.encoding == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: m.metadata for m in make_reader(f).iter_metadata()}


def _read_mcap(path: Path) -> dict[str, list]:
    """topic -> [(schema name, log_time, publish_time, decoded message)], in file order."""
    classes: dict[int, type] = {}
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if schema.id not in classes:
                classes[schema.id] = _message_class(schema)
            cls = classes[schema.id]
            out.setdefault(channel.topic, []).append(
                (schema.name, message.log_time, message.publish_time, cls.FromString(message.data))
            )
    return out


@pytest.fixture(scope="module")
def mcap_topics(mcap_file):
    return _read_mcap(mcap_file)


def _ns(t: np.ndarray) -> list[int]:
    return [round(x * 1e9) for x in t]


@pytest.fixture(scope="module")
def mcap_start(mcap_file):
    """The log time of t = 0 the file states (its ``recording`` metadata record)."""
    return int(_metadata(mcap_file)["recording"]["log_start_ns"])


def test_mcap_log_times_start_at_the_runs_start(mcap_file, mcap_start):
    # the default: SOURCE_DATE_EPOCH if the environment sets it, else when this process loaded the logger
    assert mcap_start == log_start_ns()
    record = _metadata(mcap_file)["recording"]
    if "SOURCE_DATE_EPOCH" not in os.environ:
        assert mcap_start == log_mcap.PROCESS_START_NS
        assert record["log_start_source"] == "run start"
        assert 0 < time.time_ns() - mcap_start < 24 * 3600 * 10**9  # this run, not 1970
    with open(mcap_file, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_start_time == mcap_start


def test_mcap_has_one_joint_states_message_per_sample(experiment, mcap_topics, mcap_start):
    robot, trajectories = experiment
    kinds = ("joint_states", "tf", "ee_path", "geometry")
    expected = {f"/{tr.name}/{kind}" for tr in trajectories for kind in kinds}
    assert set(mcap_topics) == expected | {"/simulation/analytic_effort", "/scene"}
    for traj in trajectories:
        records = mcap_topics[f"/{traj.name}/joint_states"]
        assert len(records) == traj.t.size
        assert {schema for schema, *_ in records} == {"foxglove.JointStates"}
        log_times = [log_time for _, log_time, _, _ in records]
        assert log_times[0] == mcap_start
        assert log_times == [mcap_start + ns for ns in _ns(traj.t)]
        assert [publish for _, _, publish, _ in records] == log_times
        for k in (0, traj.t.size // 3, traj.t.size - 1):
            msg = records[k][3]
            assert msg.timestamp.seconds * 10**9 + msg.timestamp.nanos == log_times[k]
            assert tuple(j.name for j in msg.joints) == robot.joint_names
            # protobuf doubles: what was put in comes out bit for bit
            assert [j.effort for j in msg.joints] == traj.tau[:, k].tolist()
            assert [j.position for j in msg.joints] == traj.q[:, k].tolist()
            assert [j.velocity for j in msg.joints] == traj.qd[:, k].tolist()
            assert [j.acceleration for j in msg.joints] == traj.qdd[:, k].tolist()

    sim = trajectories[1]
    analytic = mcap_topics["/simulation/analytic_effort"]
    assert len(analytic) == sim.t.size
    efforts = np.array([[j.effort for j in msg.joints] for *_, msg in analytic]).T
    np.testing.assert_array_equal(efforts, sim.tau_analytic)
    assert not np.array_equal(efforts, sim.tau)  # the applied torque is on joint_states


def test_mcap_metadata_and_model_attachment(experiment, mcap_file):
    robot, trajectories = experiment
    with open(mcap_file, "rb") as f:
        reader = make_reader(f)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a for a in reader.iter_attachments()}
    experiment_record = records["experiment"]
    assert experiment_record["task"] == METADATA["task"]
    assert json.loads(experiment_record["solver"]) == METADATA["solver"]
    assert json.loads(experiment_record["objective_values"]) == {"optimal": 123.25, "standard": 150.5}
    assert experiment_record["version"] == experiment_record["pipeline_version"] == pipeline.__version__
    assert json.loads(records["robot"]["joint_names"]) == list(robot.joint_names)
    for traj in trajectories:
        record = records[f"trajectory/{traj.name}"]
        assert int(record["samples"]) == traj.t.size
        assert float(record["duration_s"]) == traj.T
        assert json.loads(record["meta"]) == traj.meta
    assert set(attachments) == {robot.path.name}
    assert attachments[robot.path.name].media_type == "application/xml"
    assert attachments[robot.path.name].data == robot.path.read_bytes()


def _compose(frames: dict[str, tuple[str, np.ndarray, np.ndarray]], child: str) -> tuple[np.ndarray, np.ndarray]:
    """World pose (position, quaternion wxyz) of a frame, up the FrameTransforms tree."""
    pos, quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    while child != "world":
        parent, p, r = frames[child]
        rotated = np.zeros(3)
        mujoco.mju_rotVecQuat(rotated, pos, r)
        pos = p + rotated
        product = np.zeros(4)
        mujoco.mju_mulQuat(product, r, quat)
        quat = product
        child = parent
    return pos, quat


def _frames(message) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
    """child frame -> (parent, translation, quaternion wxyz) of one FrameTransforms message."""
    return {
        tf.child_frame_id: (
            tf.parent_frame_id,
            np.array([tf.translation.x, tf.translation.y, tf.translation.z]),
            np.array([tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z]),
        )
        for tf in message.transforms
    }


def test_mcap_frame_transforms_rebuild_the_link_frames(experiment, mcap_topics, mcap_start):
    robot, trajectories = experiment
    for traj in trajectories:
        records = mcap_topics[f"/{traj.name}/tf"]
        assert len(records) == traj.t.size
        assert {schema for schema, *_ in records} == {"foxglove.FrameTransforms"}
        assert [log_time for _, log_time, _, _ in records] == [mcap_start + ns for ns in _ns(traj.t)]
        world = link_frames(robot, traj.q)
        for k in (0, traj.t.size // 2, traj.t.size - 1):
            frames = _frames(records[k][3])
            assert set(frames) == {f"{traj.name}/{body}" for body in world} | {f"{traj.name}/{robot.end_effector.name}"}
            for body, (pos, quat) in world.items():
                p, r = _compose(frames, f"{traj.name}/{body}")
                np.testing.assert_allclose(p, pos[k], atol=1e-12)
                assert abs(np.dot(r, quat[k])) == pytest.approx(1.0, abs=1e-12)  # same rotation
            # the site frame lands on the logged end-effector path
            p, _ = _compose(frames, f"{traj.name}/{robot.end_effector.name}")
            np.testing.assert_allclose(p, traj.ee[:, k], atol=1e-12)


def test_mcap_end_effector_path_is_one_line_strip(experiment, mcap_topics, mcap_start):
    _, trajectories = experiment
    colors = trajectory_colors([t.name for t in trajectories])
    for traj, rgb in zip(trajectories, colors, strict=True):
        ((schema, log_time, _, update),) = mcap_topics[f"/{traj.name}/ee_path"]
        assert schema == "foxglove.SceneUpdate"
        assert log_time == mcap_start
        (entity,) = update.entities
        assert entity.frame_id == "world"
        (line,) = entity.lines
        points = np.array([[p.x, p.y, p.z] for p in line.points]).T
        np.testing.assert_array_equal(points, traj.ee)
        assert line.pose.orientation.w == 1.0
        assert [round(c * 255) for c in (line.color.r, line.color.g, line.color.b)] == list(rgb)


def test_rerun_converts_the_mcap(mcap_file, tmp_path):
    out = tmp_path / "converted.rrd"
    convert = _rerun_cli("mcap", "convert", str(mcap_file), "-o", str(out), "--application-id", "pipeline")
    assert convert.returncode == 0, convert.stderr
    verify = _rerun_cli("rrd", "verify", str(out))
    assert verify.returncode == 0, verify.stdout + verify.stderr
    entities = {chunk.entity_path for chunk in RrdReader(out).store().stream()}
    assert {
        "/optimal/joint_states",
        "/optimal/tf",
        "/simulation/analytic_effort",
        "/standard/ee_path",
    } <= entities


# ---------------------------------------------------------------------------------------------
# Rerun
# ---------------------------------------------------------------------------------------------


def test_rrd_passes_rerun_verify(rrd_file):
    verify = _rerun_cli("rrd", "verify", str(rrd_file))
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert "verified without error" in verify.stdout + verify.stderr


def _read_rrd(path: Path) -> dict[str, list[dict]]:
    """entity path -> its chunks as {column name: Python values}, plus "static" and timelines."""
    out: dict[str, list[dict]] = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        columns = {}
        for name in batch.schema.names:
            column = batch.column(name)
            if pa.types.is_duration(column.type):  # nanoseconds as integers, not timedelta (us)
                column = column.cast(pa.int64())
            columns[name] = column.to_pylist()
        columns["static"] = chunk.is_static
        columns["timelines"] = chunk.timeline_names
        out.setdefault(chunk.entity_path, []).append(columns)
    return out


def _timed(chunks: list[dict], component: str) -> tuple[np.ndarray, list]:
    """(time in ns, values) of a component over all of an entity's temporal chunks, by time."""
    rows = [
        (t, value)
        for c in chunks
        if not c["static"] and component in c
        for t, value in zip(c["time"], c[component], strict=True)
    ]
    rows.sort(key=lambda row: row[0])
    return np.array([t for t, _ in rows]), [v for _, v in rows]


def test_rrd_time_series_are_what_was_logged(experiment, rrd_file):
    robot, trajectories = experiment
    entities = _read_rrd(rrd_file)
    colors = dict(zip([t.name for t in trajectories], trajectory_colors([t.name for t in trajectories]), strict=True))
    widths = {}
    for traj in trajectories:
        series = [("angles", traj.name, traj.name, traj.q), ("torques", traj.name, traj.name, traj.tau)]
        if traj.tau_analytic is not None:
            # the only trajectory with a second torque: its series is called "analytic"
            series.append(("torques", f"{traj.name}_analytic", "analytic", traj.tau_analytic))
        for group, key, label, values in series:
            for j, joint in enumerate(robot.joint_names):
                chunks = entities[f"/{group}/{joint}/{key}"]
                times, scalars = _timed(chunks, "Scalars:scalars")
                np.testing.assert_array_equal(times, _ns(traj.t))
                np.testing.assert_array_equal(np.array(scalars)[:, 0], values[j])  # float64, exact
                (style,) = [c for c in chunks if c["static"]]
                assert style["SeriesLines:names"] == [[label]]
                if label != "analytic":  # the trajectory's colour, as in the 3D view
                    assert _unpack_rgba(style["SeriesLines:colors"][0][0])[:3] == list(colors[traj.name])
                widths[key] = style["SeriesLines:widths"][0][0]
    # the series drawn first (entity path order) is the widest, so a coinciding one on top leaves it visible
    ordered = [widths[key] for key in sorted(widths)]
    assert ordered == sorted(ordered, reverse=True) and len(set(ordered)) == len(ordered)
    # one timeline, "time", for everything that changes
    timelines = {tuple(c["timelines"]) for chunks in entities.values() for c in chunks if not c["static"]}
    assert timelines == {("time",)}


def test_rrd_arm_poses_and_paths(experiment, rrd_file):
    robot, trajectories = experiment
    entities = _read_rrd(rrd_file)
    for traj in trajectories:
        for body, (pos, quat) in link_frames(robot, traj.q).items():
            chunks = entities[f"/{traj.name}/arm/{body}"]
            times, translations = _timed(chunks, "Transform3D:translation")
            _, quaternions = _timed(chunks, "Transform3D:quaternion")
            np.testing.assert_array_equal(times, _ns(traj.t))
            # Rerun stores transforms as float32
            np.testing.assert_allclose(np.array(translations)[:, 0], pos, atol=1e-6)
            np.testing.assert_allclose(np.array(quaternions)[:, 0], quat[:, [1, 2, 3, 0]], atol=1e-6)
        ((path,),) = [c["LineStrips3D:strips"] for c in entities[f"/{traj.name}/ee_path"]]
        np.testing.assert_allclose(np.array(path[0]), traj.ee.T, atol=1e-6)
    (chunk,) = entities["/experiment"]
    ((text,),) = chunk["TextDocument:text"]  # one row, one instance
    document = json.loads(text.removeprefix("```json\n").removesuffix("```\n"))
    assert document["experiment"]["solver"] == METADATA["solver"]
    assert document["experiment"]["pipeline_version"] == pipeline.__version__
    assert document["trajectories"]["standard"]["samples"] == trajectories[2].t.size


def _unpack_rgba(packed: int) -> list[int]:
    return [(packed >> shift) & 0xFF for shift in (24, 16, 8, 0)]


def test_rrd_geometry_matches_the_mjcf_geoms(experiment, rrd_file):
    """Each geom, placed by its body's pose, lands where MuJoCo puts it, with its size; links in
    their trajectory's colour (the first solid, the others as wireframes), the base once."""
    robot, trajectories = experiment
    entities = _read_rrd(rrd_file)
    m = robot.model
    colors = trajectory_colors([t.name for t in trajectories])
    for index, (traj, rgb) in enumerate(zip(trajectories, colors, strict=True)):
        d = mujoco.MjData(m)
        d.qpos[:] = traj.q[:, 0]
        mujoco.mj_kinematics(m, d)
        world = link_frames(robot, traj.q[:, :1])
        for g in range(m.ngeom):
            body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g]))
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            base = m.geom_bodyid[g] == 0
            if base and index > 0:
                continue  # the base is logged once, not per trajectory
            (geom,) = entities[f"/base/{name}" if base else f"/{traj.name}/arm/{body}/{name}"]
            archetype = next(key.split(":")[0] for key in geom if ":" in key and "RowId" not in key)
            kind = int(m.geom_type[g])
            expected = {
                mujoco.mjtGeom.mjGEOM_CAPSULE: "Capsules3D",
                mujoco.mjtGeom.mjGEOM_CYLINDER: "Cylinders3D",
                mujoco.mjtGeom.mjGEOM_SPHERE: "Ellipsoids3D",
                mujoco.mjtGeom.mjGEOM_BOX: "Boxes3D",
            }[kind]
            assert archetype == expected
            model_rgba = list(np.rint(m.geom_rgba[g] * 255))
            assert _unpack_rgba(geom[f"{archetype}:colors"][0][0]) == (model_rgba if base else [*rgb, model_rgba[3]])
            fill = rr.components.FillMode(geom[f"{archetype}:fill_mode"][0][0])
            solid = rr.components.FillMode.Solid
            assert fill == (solid if base or index == 0 else rr.components.FillMode.MajorWireframe)
            # the primitive's centre and axis in its body frame
            local = np.array(geom[f"{archetype}:quaternions"][0][0], dtype=float)[[3, 0, 1, 2]]
            axis = np.zeros(3)
            mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), local)
            if archetype == "Capsules3D":
                length = geom["Capsules3D:lengths"][0][0]
                center = np.array(geom["Capsules3D:translations"][0][0]) + axis * length / 2
                assert length == pytest.approx(2 * m.geom_size[g][1], abs=1e-6)
                assert geom["Capsules3D:radii"][0][0] == pytest.approx(m.geom_size[g][0], abs=1e-6)
            else:
                center = np.array(geom[f"{archetype}:centers"][0][0])
            if archetype == "Ellipsoids3D":
                np.testing.assert_allclose(geom["Ellipsoids3D:half_sizes"][0][0], [m.geom_size[g][0]] * 3, atol=1e-6)
            if archetype == "Cylinders3D":
                assert geom["Cylinders3D:lengths"][0][0] == pytest.approx(2 * m.geom_size[g][1], abs=1e-6)
            # into the world by the body's pose (the world body's geoms are already there)
            if not base:
                pos, quat = world[body][0][0], world[body][1][0]
                rotated = np.zeros(3)
                mujoco.mju_rotVecQuat(rotated, center, quat)
                center = pos + rotated
                mujoco.mju_rotVecQuat(rotated, axis, quat)
                axis = rotated.copy()
            np.testing.assert_allclose(center, d.geom_xpos[g], atol=1e-6)
            if kind != mujoco.mjtGeom.mjGEOM_SPHERE:  # a sphere has no axis
                np.testing.assert_allclose(axis, d.geom_xmat[g].reshape(3, 3)[:, 2], atol=1e-6)


def test_rrd_marks_both_stations(experiment, rrd_file):
    _, trajectories = experiment
    (chunk,) = _read_rrd(rrd_file)["/stations"]
    np.testing.assert_allclose(chunk["Points3D:positions"][0], trajectories[0].ee[:, [0, -1]].T, atol=1e-6)
    assert chunk["Points3D:labels"][0] == ["start", "end"]


def _blueprint_records(rrd: Path) -> dict[str, dict[str, list]]:
    """Blueprint entity -> {component: first row's values}."""
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1
    (blueprint,) = reader.blueprints()
    out: dict[str, dict[str, list]] = {}
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name and "RowId" not in name:
                out.setdefault(chunk.entity_path, {})[name] = batch.column(name).to_pylist()[0]
    return out


def test_rrd_carries_a_default_blueprint(experiment, rrd_file):
    robot, trajectories = experiment
    records = _blueprint_records(rrd_file)
    views = {
        path: tuple(r[f"ViewBlueprint:{key}"][0] for key in ("class_identifier", "display_name", "space_origin"))
        for path, r in records.items()
        if "ViewBlueprint:class_identifier" in r
    }
    # one 3D view of every arm (and the experiment's document behind it), and the plots
    assert set(views.values()) == (
        {("3D", "arm", "/"), ("TextDocument", "experiment", "/experiment")}
        | {("TimeSeries", f"{joint} [rad]", f"/angles/{joint}") for joint in robot.joint_names}
        | {("TimeSeries", f"{joint} torque [N m]", f"/torques/{joint}") for joint in robot.joint_names}
    )
    (scene,) = [path for path, view in views.items() if view[0] == "3D"]
    eye = records[f"{scene}/EyeControls3D"]
    position, target = np.array(eye["EyeControls3D:position"][0]), np.array(eye["EyeControls3D:look_target"][0])
    # the eye sees every link of every pose, and both stations, within the view's field of view
    points = np.concatenate(
        [pos for traj in trajectories for pos, _ in link_frames(robot, traj.q).values()]
        + [traj.ee.T for traj in trajectories]
    )
    forward = (target - position) / np.linalg.norm(target - position)
    rays = points - position
    cos = rays @ forward / np.linalg.norm(rays, axis=1)
    assert np.degrees(np.arccos(cos.min())) < log_rerun._VIEWER_FOV_DEG / 2
    assert eye["EyeControls3D:eye_up"][0] == [0.0, 0.0, 1.0]
    # the time panel: on "time", collapsed, slowed down and looping; the side panels collapsed
    time_panel = records["/time_panel"]
    assert time_panel["TimePanelBlueprint:timeline"] == ["time"]
    assert time_panel["TimePanelBlueprint:playback_speed"] == [log_rerun.PLAYBACK_SPEED]
    for panel in ("/blueprint_panel", "/selection_panel", "/time_panel"):
        state_key = next(k for k in records[panel] if k.endswith(":state"))
        assert records[panel][state_key] == [2]  # PanelState: 1 hidden, 2 collapsed, 3 expanded
    # every plot keeps room after the end of the motion for its legend, in the right top corner
    end = max(traj.T for traj in trajectories)
    plots = [path for path, view in views.items() if view[0] == "TimeSeries"]
    for plot in plots:
        assert records[f"{plot}/PlotLegend"]["PlotLegend:corner"] == [2]  # Corner2D: 2 right top
        (view_range,) = records[f"{plot}/TimeAxis"]["TimeAxis:view_range"]
        assert view_range["start"] <= 0 and view_range["end"] == round((1 + log_rerun._LEGEND_ROOM) * end * 1e9)


# ---------------------------------------------------------------------------------------------
# Geometry in the MCAP file, meshes, reproducible files, the Foxglove layout
# ---------------------------------------------------------------------------------------------


def _pose(pose) -> tuple[np.ndarray, np.ndarray]:
    p, r = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([r.w, r.x, r.y, r.z])


def _apply(frame: tuple[np.ndarray, np.ndarray], point: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(point, dtype=float), frame[1])
    return frame[0] + out


def _then(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Pose b expressed in frame a, composed: the pose of b in a's parent."""
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, a[1], b[1])
    return _apply(a, b[0]), quat


def _primitives_in_world(entity, frame) -> list[tuple]:
    """(kind, centre, axis, size, rgba) of every primitive of an entity, in the world frame."""
    out = []
    for kind in ("cubes", "spheres", "cylinders"):
        for prim in getattr(entity, kind):
            pos, quat = _then(frame, _pose(prim.pose))
            axis = np.zeros(3)
            mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), quat)
            size = np.array([prim.size.x, prim.size.y, prim.size.z])
            rgba = [prim.color.r, prim.color.g, prim.color.b, prim.color.a]
            if kind == "cylinders":
                assert prim.top_scale == prim.bottom_scale == 1.0  # a cylinder, not a cone
            out.append((kind, pos, axis, size, rgba))
    return out


def _expected_primitives(m, d, geoms, rgb) -> list[tuple]:
    """What each geom should look like in Foxglove, from MuJoCo's placement of it."""
    out = []
    for g in geoms:
        pos, axis, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2], m.geom_size[g]
        alpha = float(m.geom_rgba[g][3])
        rgba = [*(np.array(rgb) / 255.0), alpha] if rgb is not None else list(m.geom_rgba[g])
        kind = int(m.geom_type[g])
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            out.append(("cubes", pos, axis, 2 * size, rgba))
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            out.append(("spheres", pos, axis, np.full(3, 2 * size[0]), rgba))
        elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            out.append(("cylinders", pos, axis, np.array([2 * size[0], 2 * size[0], 2 * size[1]]), rgba))
            if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:  # and a ball at each end
                for end in (pos - size[1] * axis, pos + size[1] * axis):
                    out.append(("spheres", end, axis, np.full(3, 2 * size[0]), rgba))
    return out


def _match(found: list[tuple], expected: list[tuple]) -> None:
    """Every expected primitive is found once (spheres' axes do not matter)."""
    assert len(found) == len(expected)
    left = list(found)
    for kind, pos, axis, size, rgba in expected:
        for i, (k, p, a, sz, c) in enumerate(left):
            if (
                k == kind
                and np.allclose(p, pos, atol=1e-9)
                and (k == "spheres" or np.allclose(a, axis, atol=1e-9))
                and np.allclose(sz, size, atol=1e-12)
                and np.allclose(c, rgba, atol=1e-6)
            ):
                del left[i]
                break
        else:
            raise AssertionError(f"no {kind} at {pos} with size {size} and colour {rgba}")


def test_mcap_geometry_is_on_the_link_frames_where_mujoco_puts_each_geom(experiment, mcap_topics, mcap_start):
    robot, trajectories = experiment
    m = robot.model
    names = body_names(robot)
    colors = trajectory_colors([t.name for t in trajectories])
    moving = {}
    for g in range(m.ngeom):
        moving.setdefault(int(m.geom_bodyid[g]), []).append(g)
    base = moving.pop(0, [])
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    ((schema, log_time, _, update),) = mcap_topics["/scene"]
    assert schema == "foxglove.SceneUpdate" and log_time == mcap_start
    (entity,) = update.entities
    assert entity.frame_id == "world"
    identity = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    _match(_primitives_in_world(entity, identity), _expected_primitives(m, d, base, None))
    for traj, rgb in zip(trajectories, colors, strict=True):
        ((schema, log_time, _, update),) = mcap_topics[f"/{traj.name}/geometry"]
        assert schema == "foxglove.SceneUpdate" and log_time == mcap_start
        entities = {e.frame_id: e for e in update.entities}
        assert set(entities) == {f"{traj.name}/{names[b]}" for b in moving}
        for k in (0, traj.t.size // 2):  # frame-locked: the same entities follow the frames
            frames = _frames(mcap_topics[f"/{traj.name}/tf"][k][3])
            d.qpos[:] = traj.q[:, k]
            mujoco.mj_kinematics(m, d)
            for body, geoms in moving.items():
                entity = entities[f"{traj.name}/{names[body]}"]
                assert entity.frame_locked and entity.id == entity.frame_id
                frame = _compose(frames, entity.frame_id)
                _match(_primitives_in_world(entity, frame), _expected_primitives(m, d, geoms, rgb))


MESH_ARM = """
<mujoco model="mesh arm">
  <compiler angle="degree"/>
  <asset>
    <mesh name="wedge" vertex="0 0 0  0.2 0 0  0 0.1 0  0 0 0.3  0.2 0.1 0.3" scale="1 2 1"/>
  </asset>
  <worldbody>
    <body name="link1" pos="0.5 0 0">
      <joint name="joint1" axis="0 0 1"/>
      <geom name="shell" type="mesh" mesh="wedge" pos="0.1 0 0.2" euler="0 0 90" rgba="0.5 0.5 0.5 1"/>
      <site name="end_effector" pos="0.3 0 0"/>
    </body>
  </worldbody>
  <actuator><motor joint="joint1"/></actuator>
</mujoco>
"""
# the wedge's corners, scaled, turned by the geom's 90 degrees about z and placed, with the arm at q = 0
_WEDGE = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.1, 0], [0, 0, 0.3], [0.2, 0.1, 0.3]]) * [1, 2, 1]
WEDGE_AT_REST = np.array([0.5, 0, 0]) + np.array([0.1, 0, 0.2]) + _WEDGE @ np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]])


@pytest.fixture(scope="module")
def mesh_arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "mesh_arm.xml"
    path.write_text(MESH_ARM)
    robot = load_robot(path)
    traj = _trajectory(robot, "optimal", 0.5, 50, 0.5)
    traj.q = traj.q - traj.q[:, :1]  # start at q = 0, where the wedge's corners are known
    return robot, traj


def _same_points(found: np.ndarray, expected: np.ndarray, atol: float) -> None:
    assert found.shape == expected.shape
    for point in expected:
        assert np.min(np.linalg.norm(found - point, axis=1)) < atol, point


def _enclosed_volume(points: np.ndarray, triangles: np.ndarray) -> float:
    """Volume inside a closed triangle mesh (positive when its faces point outwards)."""
    a, b, c = (points[triangles[:, i]] for i in range(3))
    return float(np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6)


def test_mesh_geoms_are_triangle_lists_and_meshes(mesh_arm, tmp_path):
    from scipy.spatial import ConvexHull

    robot, traj = mesh_arm
    hull = ConvexHull(WEDGE_AT_REST).volume
    path = write_mcap(tmp_path / "mesh.mcap", robot, [traj], METADATA)
    topics = _read_mcap(path)
    ((_, _, _, update),) = topics["/optimal/geometry"]
    (entity,) = update.entities
    assert entity.frame_id == "optimal/link1"
    (triangles,) = entity.triangles
    frame = _then(_compose(_frames(topics["/optimal/tf"][0][3]), entity.frame_id), _pose(triangles.pose))
    points = np.array([_apply(frame, [p.x, p.y, p.z]) for p in triangles.points])
    _same_points(points, WEDGE_AT_REST, atol=1e-6)  # MuJoCo keeps vertices as float32
    faces = np.array(triangles.indices).reshape(-1, 3)
    assert _enclosed_volume(points, faces) == pytest.approx(hull, rel=1e-5)

    rrd = write_rrd(tmp_path / "mesh.rrd", robot, [traj], METADATA)
    entities = _read_rrd(rrd)
    chunks = entities["/optimal/arm/link1/shell"]
    mesh = next(c for c in chunks if "Mesh3D:vertex_positions" in c)
    place = next(c for c in chunks if "Transform3D:translation" in c)
    _, translations = _timed(entities["/optimal/arm/link1"], "Transform3D:translation")
    _, quaternions = _timed(entities["/optimal/arm/link1"], "Transform3D:quaternion")
    body = (np.array(translations[0][0]), np.array(quaternions[0][0])[[3, 0, 1, 2]])
    geom = (
        np.array(place["Transform3D:translation"][0][0]),
        np.array(place["Transform3D:quaternion"][0][0])[[3, 0, 1, 2]],
    )
    frame = _then(body, geom)
    vertices = np.array([_apply(frame, v) for v in mesh["Mesh3D:vertex_positions"][0]])
    _same_points(vertices, WEDGE_AT_REST, atol=1e-5)
    faces = np.array(mesh["Mesh3D:triangle_indices"][0])
    assert _enclosed_volume(vertices, faces) == pytest.approx(hull, rel=1e-4)


_REPRODUCE = """
import sys
sys.path[:0] = [{tests!r}, {root!r}]
from test_logging import METADATA, _experiment
from pipeline.io.mcap_log import write_mcap
from pipeline.model.robot import load_robot
robot = load_robot({model!r})
write_mcap({out!r}, robot, _experiment(robot), METADATA)
"""


def test_source_date_epoch_gives_byte_identical_files(experiment, tmp_path, monkeypatch):
    robot, trajectories = experiment
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    first = write_mcap(tmp_path / "first.mcap", robot, trajectories, METADATA).read_bytes()
    assert write_mcap(tmp_path / "again.mcap", robot, trajectories, METADATA).read_bytes() == first
    # and in another process, with another hash seed
    script = _REPRODUCE.format(
        tests=str(Path(__file__).parent),
        root=str(ROOT / "tests"),
        model=str(robot.path),
        out=str(tmp_path / "other.mcap"),
    )
    env = {**os.environ, "SOURCE_DATE_EPOCH": "1700000000", "PYTHONHASHSEED": "12345"}
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "other.mcap").read_bytes() == first
    record = _metadata(tmp_path / "first.mcap")["recording"]
    assert record["log_start_ns"] == str(1700000000 * 10**9) and record["log_start_source"] == "SOURCE_DATE_EPOCH"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000001")
    assert write_mcap(tmp_path / "later.mcap", robot, trajectories, METADATA).read_bytes() != first
    for bad in ("soon", "-5", "1.5", "99999999999999999999"):
        monkeypatch.setenv("SOURCE_DATE_EPOCH", bad)
        with pytest.raises(InputError, match="SOURCE_DATE_EPOCH: expected whole seconds"):
            write_mcap(tmp_path / "bad.mcap", robot, trajectories, METADATA)
    assert not (tmp_path / "bad.mcap").exists()


def _leaves(node) -> list[str]:
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def test_foxglove_layout_shows_the_recordings_topics(experiment, mcap_topics, tmp_path):
    robot, trajectories = experiment
    path = write_foxglove_layout(tmp_path / "experiment.foxglove.json", robot, trajectories)
    layout = json.loads(path.read_text())
    assert layout == foxglove_layout(robot, trajectories)
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(layout)
    assert sorted(_leaves(layout["layout"])) == sorted(layout["configById"])
    assert layout["playbackConfig"]["speed"] < 1  # a half-second motion plays slower than real time
    three_d = layout["configById"]["3D!arm"]
    assert three_d["followTf"] == "world"
    assert set(three_d["topics"]) <= set(mcap_topics)
    assert {f"/{t.name}/geometry" for t in trajectories} | {"/scene"} <= set(three_d["topics"])
    # the camera's sphere holds every link of every pose
    camera = three_d["cameraState"]
    target = np.array(camera["targetOffset"])
    points = np.concatenate([pos for t in trajectories for pos, _ in link_frames(robot, t.q).values()])
    reach = np.max(np.linalg.norm(points - target, axis=1))
    assert camera["distance"] * np.sin(np.radians(camera["fovy"] / 2)) > reach
    colors = {
        t.name: hex_color(c)
        for t, c in zip(trajectories, trajectory_colors([t.name for t in trajectories]), strict=True)
    }
    plots = {key: cfg for key, cfg in layout["configById"].items() if key.startswith("Plot!")}
    assert len(plots) == 2 * robot.n
    for config in plots.values():
        joint = config["title"].split()[0]
        for series in config["paths"]:
            topic, rest = series["value"].split(".", 1)
            index, field = rest.removeprefix("joints[").split("].")
            assert topic in mcap_topics and field in ("position", "effort")
            message = mcap_topics[topic][0][3]
            assert message.joints[int(index)].name == joint  # the path picks the plot's joint
            trajectory = topic.split("/")[1]
            if topic.endswith("/joint_states"):
                assert series["color"] == colors[trajectory] and series["label"] == trajectory


def test_viewers_share_one_distinct_colour_per_trajectory():
    names = ["optimal", "best_known", "standard", "simulation", "mine", "yours"]
    colors = trajectory_colors(names)
    assert len(set(colors)) == len(names)
    assert trajectory_colors(["simulation"]) == [colors[3]]  # a name keeps its colour in any company


# ---------------------------------------------------------------------------------------------
# Writing: atomic, and refusing what cannot be logged
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "writer", "suffix"),
    [(log_mcap, write_mcap, "mcap"), (log_rerun, write_rrd, "rrd")],
    ids=["mcap", "rrd"],
)
def test_an_interrupted_write_leaves_no_file(experiment, tmp_path, monkeypatch, module, writer, suffix):
    robot, trajectories = experiment
    on_disk_at_failure: list[list[str]] = []

    def failing_link_frames(robot, q):
        # called with the file open (header and metadata written): the run dies mid-file
        if on_disk_at_failure:
            return link_frames(robot, q)
        on_disk_at_failure.append(sorted(p.name for p in tmp_path.iterdir()))
        raise KeyboardInterrupt

    monkeypatch.setattr(module, "link_frames", failing_link_frames)
    path = tmp_path / f"new.{suffix}"
    with pytest.raises(KeyboardInterrupt):
        writer(path, robot, trajectories, METADATA)
    # the failure came while a temporary file was being written ...
    ((partial,),) = on_disk_at_failure
    assert partial.startswith(f".{path.name}.") and partial.endswith(".part")
    # ... and left neither the final name nor the temporary file
    assert list(tmp_path.iterdir()) == []

    previous = tmp_path / f"previous.{suffix}"
    previous.write_bytes(b"the previous run's file")
    on_disk_at_failure.clear()
    with pytest.raises(KeyboardInterrupt):
        writer(previous, robot, trajectories, METADATA)
    assert previous.read_bytes() == b"the previous run's file"
    assert list(tmp_path.iterdir()) == [previous]


@pytest.mark.parametrize(("writer", "suffix"), [(write_mcap, "mcap"), (write_rrd, "rrd")], ids=["mcap", "rrd"])
def test_inputs_that_cannot_be_logged_are_refused_before_writing(experiment, tmp_path, writer, suffix):
    robot, trajectories = experiment
    path = tmp_path / f"x.{suffix}"
    with pytest.raises(ValueError, match="two trajectories are named 'optimal'"):
        writer(path, robot, [trajectories[0], trajectories[0]], METADATA)
    short = Trajectory(**{**vars(trajectories[0]), "tau": trajectories[0].tau[:, :-1]})
    with pytest.raises(ValueError, match="tau has shape"):
        writer(path, robot, [short], METADATA)
    with pytest.raises(TypeError, match="not JSON serialisable"):
        writer(path, robot, trajectories, {"task": object()})
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# The default view in a real browser (where Chromium, Node and the driver are installed)
# ---------------------------------------------------------------------------------------------

SCRIPTS = ROOT / "scripts"


def _browser_ready() -> bool:
    chromium = os.environ.get("CHROMIUM") or shutil.which("chromium")
    return bool(chromium and shutil.which("node") and (SCRIPTS / "node_modules" / "playwright-core").is_dir())


@pytest.mark.skipif(not _browser_ready(), reason="needs chromium, node and scripts/node_modules (make view-check)")
def test_the_default_view_renders_in_headless_chromium(arm3r, tmp_path):
    sys.path.insert(0, str(SCRIPTS))
    try:
        import view_check
    finally:
        sys.path.remove(str(SCRIPTS))
    trajectories = _experiment(arm3r)
    rrd = write_rrd(tmp_path / "experiment.rrd", arm3r, trajectories, METADATA)
    verdict = view_check.view_check(rrd, tmp_path / "view.png", [t.name for t in trajectories], timeout=240)
    assert verdict["ok"], verdict
    assert (tmp_path / "view.png").stat().st_size > 10_000


def test_every_writer_is_in_the_one_registry_and_a_failed_write_leaves_nothing(experiment, tmp_path, monkeypatch):
    from pipeline.io import outputs

    robot, trajectories = experiment
    assert set(outputs.EVERYTHING) <= set(outputs.WRITERS)
    files = outputs.write(tmp_path / "ok", "x", robot, trajectories, {"task": "t"})
    assert {p.suffix for p in files} == {".mcap", ".json", ".rrd", ".png"}

    def full_disk(*args, **kwargs):
        raise InputError("x.rrd: the disk is full")

    monkeypatch.setitem(outputs.WRITERS, "rrd", outputs.Writer("rrd", "fails", full_disk))
    with pytest.raises(InputError, match="disk is full"):
        outputs.write(tmp_path / "bad", "x", robot, trajectories, {"task": "t"})
    assert not any((tmp_path / "bad").glob("*"))  # the .mcap and .foxglove.json written first are gone


# ---------------------------------------------------------------------------------------------
# Every arm seen: URDF arms with COLLADA meshes, and an arm with no geometry at all
# ---------------------------------------------------------------------------------------------

COLLADA_ARMS = {
    "ur10": "package://ur_description/urdf/ur10_robot.urdf",
    "kinova": "package://kinova_description/robots/kinova.urdf",
}


@pytest.fixture(scope="module", params=sorted(COLLADA_ARMS))
def collada_logs(request, tmp_path_factory):
    """A short motion of a URDF arm whose meshes are COLLADA, written to both formats."""
    from pipeline.util.packages import resolve_package

    robot = load_robot(resolve_package(COLLADA_ARMS[request.param], None, "test"))
    traj = _trajectory(robot, "optimal", 0.5, 30, 0.3)
    folder = tmp_path_factory.mktemp(request.param)
    mcap = write_mcap(folder / "arm.mcap", robot, [traj], METADATA)
    rrd = write_rrd(folder / "arm.rrd", robot, [traj], METADATA)
    return robot, traj, mcap, rrd


def _drawn_meshes(robot) -> dict[str, int]:
    """body name -> how many visible mesh geoms it has (the converted COLLADA visuals)."""
    from pipeline.io.viewing import visible_geom

    m, names, out = robot.model, body_names(robot), {}
    for g in range(m.ngeom):
        if visible_geom(m, g) and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            out[names[m.geom_bodyid[g]]] = out.get(names[m.geom_bodyid[g]], 0) + 1
    return out


def test_collada_arms_have_their_meshes_in_the_mcap(collada_logs):
    robot, _, mcap, _ = collada_logs
    topics = _read_mcap(mcap)
    ((schema, _, _, scene),) = topics["/scene"]
    assert schema == "foxglove.SceneUpdate" and [e.frame_id for e in scene.entities] == ["world"]
    ((schema, _, _, update),) = topics["/optimal/geometry"]
    meshes = _drawn_meshes(robot)
    assert len(meshes) >= robot.n  # every moving link has its visual mesh
    entities = {e.frame_id.removeprefix("optimal/"): e for e in update.entities}
    for body, count in meshes.items():
        triangles = entities[body].triangles
        assert len(triangles) == count
        assert all(len(t.points) > 100 and len(t.indices) % 3 == 0 and len(t.indices) > 0 for t in triangles)
    # the vertices are MuJoCo's compiled mesh, in metres: the arm spans tens of centimetres
    m = robot.model
    assert 0.05 < float(np.max(np.abs(m.mesh_vert))) < 1.5


def test_collada_arms_have_their_meshes_in_the_recording(collada_logs):
    robot, _, _, rrd = collada_logs
    verify = _rerun_cli("rrd", "verify", str(rrd))
    assert verify.returncode == 0, verify.stdout + verify.stderr
    entities = _read_rrd(rrd)
    meshes = [
        path
        for path, chunks in entities.items()
        if path.startswith("/optimal/arm/") and any(c.get("Mesh3D:vertex_positions") for c in chunks)
    ]
    assert len(meshes) == sum(_drawn_meshes(robot).values())


BARE_ARM = """
<mujoco model="bare arm">
  <worldbody>
    <body name="link1" pos="0 0 0.1">
      <joint name="joint1" axis="0 0 1"/>
      <inertial pos="0 0 0.15" mass="2" diaginertia="0.02 0.02 0.005"/>
      <body name="link2" pos="0 0 0.3">
        <joint name="joint2" axis="0 1 0"/>
        <inertial pos="0.15 0 0" mass="1" diaginertia="0.005 0.01 0.01"/>
        <body name="hand" pos="0.3 0 0">
          <inertial pos="0 0 0" mass="0.2" diaginertia="0.001 0.001 0.001"/>
          <site name="end_effector"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def bare_arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("bare") / "bare_arm.xml"
    path.write_text(BARE_ARM)
    robot = load_robot(path)
    return robot, _trajectory(robot, "optimal", 0.5, 40, 0.5)


def test_an_arm_without_geometry_is_drawn_as_capsules_between_its_joint_frames(bare_arm, tmp_path):
    from pipeline.io.viewing import stand_ins

    robot, traj = bare_arm
    m = robot.model
    assert m.ngeom == 0 and m.body_mass.sum() == pytest.approx(3.2)  # the capsules are no MuJoCo geoms
    assert any("3 of 3 bodies (link1, link2, hand)" in n and "capsules" in n for n in robot.notes)
    capsules = stand_ins(m)
    radius = capsules[1][0].radius
    assert 0.004 <= radius <= 0.04
    topics = _read_mcap(write_mcap(tmp_path / "bare.mcap", robot, [traj], METADATA))
    ((_, _, _, scene),) = topics["/scene"]  # in every file, even with nothing at the base
    (base,) = scene.entities
    assert base.frame_id == "world" and not (base.cubes or base.spheres or base.cylinders or base.triangles)
    ((_, _, _, update),) = topics["/optimal/geometry"]
    entities = {e.frame_id: e for e in update.entities}
    assert set(entities) == {"optimal/link1", "optimal/link2", "optimal/hand"}
    rgb = trajectory_colors(["optimal"])[0]
    d = mujoco.MjData(m)
    k = traj.t.size // 2
    d.qpos[:] = traj.q[:, k]
    mujoco.mj_kinematics(m, d)
    frames = _frames(topics["/optimal/tf"][k][3])
    found = {name: _primitives_in_world(entity, _compose(frames, entity.frame_id)) for name, entity in entities.items()}
    # a capsule from each body's origin to its child's, where MuJoCo puts those origins; a sphere
    # at the hand, which has no child
    for body, child in ((1, 2), (2, 3)):
        start, end = d.xpos[body], d.xpos[child]
        axis = (end - start) / np.linalg.norm(end - start)
        length = np.linalg.norm(end - start)
        rgba = [*(np.array(rgb) / 255.0), 1.0]
        expected = [("cylinders", (start + end) / 2, axis, np.array([2 * radius, 2 * radius, length]), rgba)]
        expected += [("spheres", p, axis, np.full(3, 2 * radius), rgba) for p in (start, end)]
        _match(found[f"optimal/{body_names(robot)[body]}"], expected)
    ((kind, centre, _, size, _),) = found["optimal/hand"]
    assert kind == "spheres" and np.allclose(centre, d.xpos[3]) and np.allclose(size, 2 * radius)

    rrd = write_rrd(tmp_path / "bare.rrd", robot, [traj], METADATA)
    verify = _rerun_cli("rrd", "verify", str(rrd))
    assert verify.returncode == 0, verify.stdout + verify.stderr
    entities = _read_rrd(rrd)
    (link1,) = [c for c in entities["/optimal/arm/link1/capsule0"] if "Capsules3D:lengths" in c]
    assert link1["Capsules3D:lengths"][0] == pytest.approx([0.3])
    assert link1["Capsules3D:radii"][0] == pytest.approx([radius])
    np.testing.assert_allclose(link1["Capsules3D:translations"][0], [[0, 0, 0]])
    (hand,) = [c for c in entities["/optimal/arm/hand/capsule0"] if "Ellipsoids3D:half_sizes" in c]
    np.testing.assert_allclose(hand["Ellipsoids3D:half_sizes"][0], [[radius] * 3], rtol=1e-6)
    (link2,) = [c for c in entities["/optimal/arm/link2/capsule0"] if "Capsules3D:quaternions" in c]
    # Rerun's capsule runs along its +z from its translation: turned onto the link's x axis
    xyzw = np.array(link2["Capsules3D:quaternions"][0][0])
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), xyzw[[3, 0, 1, 2]])
    np.testing.assert_allclose(axis, [1, 0, 0], atol=1e-6)
