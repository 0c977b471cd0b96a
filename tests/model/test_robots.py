"""Real robots as they come: MJCF and URDF files written by others, package:// URIs, arms inside
larger models (frozen joints), end-effector points, and every dynamics path against MuJoCo's
mj_inverse on every model file in the repository."""

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import DATA, MODELS, ROOT, random_states

from pipeline.errors import InputError
from pipeline.model.dynamics import MujocoDynamics, make_dynamics, rnea_dynamics
from pipeline.model.robot import load_robot
from pipeline.solvers import driver, refinement
from pipeline.tasks.bindings import simulate_experiment
from pipeline.tasks.experiment import prepare
from pipeline.util.packages import resolve_package

UR5 = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"


def _ur5_path() -> Path:
    return resolve_package(UR5, None, "test")  # example-robot-data: `make install` installs it (the lock)


def _suite(name: str) -> Path:
    return resolve_package(f"package://dm_control/suite/{name}", None, "test")


def _task(tmp_path: Path, model: str, q0, qT, T=1.0, extra="", program="") -> Path:
    path = tmp_path / "task.toml"
    path.write_text(
        f'model = "{model}"\n{extra}\n[boundary]\nq0 = {list(q0)}\nqT = {list(qT)}\n[program]\nT = {T}\nn_terms = 6\n'
        + program
    )
    return path


# ---------------------------------------------------------------------------------------------
# Model files as they come
# ---------------------------------------------------------------------------------------------


def test_a_urdf_loads_through_mujocos_compiler_with_its_package_uris(recwarn):
    robot = load_robot(_ur5_path())
    assert robot.source_kind == "urdf" and robot.n == 6
    assert robot.joint_names[0] == "shoulder_pan_joint" and robot.joint_names[-1] == "wrist_3_joint"
    # its COLLADA visuals are converted (no mesh dropped, so no warning); the inertias are the URDF's own
    assert not [w for w in recwarn if "dropped" in str(w.message)]
    assert any("converted to STL" in n for n in robot.notes)
    np.testing.assert_allclose(robot.model.body_mass[1:8], [4.0, 3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    # URDF <limit effort velocity>: MuJoCo keeps effort as the joint's actuator force range, the
    # loader keeps velocity
    np.testing.assert_allclose(robot.model.jnt_actfrcrange[:, 1], [150, 150, 150, 28, 28, 28])
    assert robot.velocity_limits == {n: v for n, v in zip(robot.joint_names, [3.15] * 3 + [3.2] * 3, strict=True)}
    # no actuators in a URDF: one motor per joint, said so; the tool frame stays a body
    assert robot.model.nu == 6 and any("one motor per joint" in n for n in robot.notes)
    assert robot.end_effector.name == "tool0" and robot.end_effector.how == "found by its name"


def test_package_uris_resolve_above_the_file_in_ros_package_path_and_installed_packages(tmp_path, monkeypatch):
    ur5 = _ur5_path()
    root = ur5.parents[1]  # .../ur_description
    # by the ROS package name, through installed robot descriptions (share/*/robots/NAME)
    assert resolve_package("package://ur_description/urdf/ur5_robot.urdf", None, "t") == ur5
    # above the referring file
    assert resolve_package("package://ur_description/urdf/ur5_robot.urdf", ur5.parent, "t") == ur5
    # through ROS_PACKAGE_PATH, before anything installed
    mine = tmp_path / "ws" / "ur_description" / "urdf"
    mine.mkdir(parents=True)
    (mine / "ur5_robot.urdf").write_text(ur5.read_text())
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    assert resolve_package("package://ur_description/urdf/ur5_robot.urdf", None, "t") == mine / "ur5_robot.urdf"
    # a package that is nowhere: one line that says where it looked
    with pytest.raises(InputError, match="package 'no_such_description' not found") as exc:
        resolve_package("package://no_such_description/urdf/x.urdf", None, "task.toml: model")
    assert "\n" not in str(exc.value) and str(exc.value).startswith("task.toml: model:")
    assert root.name == "ur_description"


def test_a_task_names_its_model_by_package_reference(tmp_path):
    _ur5_path()
    task = _task(
        tmp_path, "package://ur_description/urdf/ur5_robot.urdf", [0, -90, 90, -90, -90, 0], [30, -60, 60, -90, -90, 0]
    )
    exp = prepare(task)
    assert exp.robot.n == 6 and exp.dynamics.name.startswith("rnea")


def test_the_dm_control_reacher_solves_replays_and_matches_collocation(tmp_path):
    """dm_control's reacher: motors of gear 0.05, Euler, inertias from geometry, no site (its end
    effector is the 'finger' body). The cubic base, whose free end accelerations collocation's
    optimum shares (with the quintic default the effort's infimum is that same free-acceleration
    optimum, approached through a boundary layer, see tests/ritz)."""
    task = _task(tmp_path, "package://dm_control/suite/reacher.xml", [0, 20], [90, 60], program='base = "cubic"\n')
    exp = prepare(task)
    assert exp.robot.end_effector.describe() == "body 'finger' (found by its name)"
    assert any("computed from their geometry" in n for n in exp.robot.notes)
    assert np.all(exp.robot.model.actuator_gear[:, 0] == 0.05)
    r = driver.solve(exp.spec, exp.dynamics)
    assert r.converged
    runs = refinement.refine(exp.spec, exp.robot, (50, 100, 200))
    truth = refinement.mesh_convergence(runs).extrapolated
    assert r.objective_value == pytest.approx(truth, rel=1e-3)
    ff = simulate_experiment(exp, r, "feedforward")
    ct = simulate_experiment(exp, r, "computed-torque")
    assert ff.integrator == "rk4" and ff.model_integrator == "euler" and ff.integrator_overridden
    assert np.all(ff.max_torque_error <= 1e-6) and np.all(ct.max_tracking_error <= 1e-4)


def test_an_underactuated_model_is_refused_in_one_line(tmp_path):
    """dm_control's acrobot (one motor for two joints): refused when the task is prepared, so by
    solve, collocate, layout and export as well as simulate, and by the command line in one line."""
    task = _task(tmp_path, "package://dm_control/suite/acrobot.xml", [0, 20], [90, 60])
    with pytest.raises(InputError, match=r"1 independent actuator.*nothing drives shoulder.*underactuated") as exc:
        prepare(task)
    assert "\n" not in str(exc.value)
    run = subprocess.run([sys.executable, "-m", "pipeline", "solve", str(task)], capture_output=True, text=True)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("error: ") and "underactuated" in run.stderr


# ---------------------------------------------------------------------------------------------
# Arms inside larger models
# ---------------------------------------------------------------------------------------------


def test_frozen_joints_are_edited_into_the_model_and_the_arm_keeps_its_dynamics():
    """The frozen model against the full one held at the frozen values (zero speed and
    acceleration there): the same kinematics and the same torques at the arm's joints."""
    exp = prepare(DATA / "task_arm_in_scene.toml")
    robot = exp.robot
    assert robot.joint_names == ("turn", "shoulder", "elbow") and robot.model.nu == 3
    assert any("'rail' frozen at 0.25 m" in n for n in robot.notes)
    assert any("'box_free' (free) frozen at its reference" in n for n in robot.notes)
    full = mujoco.MjModel.from_xml_path(str(DATA / "arm_gripper_base.xml"))
    full.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(full)
    names = [mujoco.mj_id2name(full, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(full.njnt)]
    arm = [full.jnt_dofadr[names.index(j)] for j in robot.joint_names]
    arm_q = [full.jnt_qposadr[names.index(j)] for j in robot.joint_names]
    frozen = {"rail": 0.25, "finger_left": 0.02, "finger_right": 0.03}
    q, qd, qdd = random_states(3, 20, seed=4)
    ours = rnea_dynamics(robot).torque(q, qd, qdd)
    ee = robot.end_effector
    for k in range(q.shape[1]):
        d.qpos[:] = full.qpos0
        for name, value in frozen.items():
            d.qpos[full.jnt_qposadr[names.index(name)]] = value
        d.qpos[arm_q] = q[:, k]
        d.qvel[:] = 0
        d.qacc[:] = 0
        d.qvel[arm] = qd[:, k]
        d.qacc[arm] = qdd[:, k]
        mujoco.mj_inverse(full, d)
        np.testing.assert_allclose(ours[:, k], d.qfrc_inverse[arm], atol=1e-9)
        # the tool point lands where the full model puts it
        dd = mujoco.MjData(robot.model)
        dd.qpos[:] = q[:, k]
        mujoco.mj_kinematics(robot.model, dd)
        site = mujoco.mj_name2id(full, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        np.testing.assert_allclose(
            dd.xpos[ee.body] + dd.xmat[ee.body].reshape(3, 3) @ ee.point, d.site_xpos[site], atol=1e-12
        )


def test_a_model_with_a_free_joint_is_refused_in_one_line():
    """The scene with a free-floating box, loaded whole (no joints chosen, none frozen): one line
    naming the free joint, not a skip (the compiled kernels' test skips the models it refuses)."""
    path = DATA / "arm_gripper_base.xml"
    with pytest.raises(InputError, match=r"joint 'box_free' is a free joint; only hinge and slide joints") as exc:
        load_robot(path)
    assert "\n" not in str(exc.value) and str(exc.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('joints = ["turn", "elbow", "shoulder"]', "does not match the joints of arm_gripper_base.xml in model order"),
        ('joints = ["turn", "shoulder", "wrist"]', "has no joint named 'wrist'"),
        ('joints = ["turn", "shoulder", "elbow"]\n[frozen]\nturn = 3', "not a joint of arm_gripper_base.xml left out"),
        (
            'joints = ["turn", "shoulder", "elbow"]\n[frozen]\nbox_free = 3',
            "a ball or free joint stays at its reference",
        ),
        ("[frozen]\nrail = 0.1", "needs joints"),
        ('joints = ["turn", "shoulder", "elbow"]\nend_effector = "nose"', "no site or body named 'nose'"),
    ],
)
def test_bad_joint_selections_are_one_line(tmp_path, extra, message):
    extra_top, _, table = extra.partition("[frozen]")
    text = (DATA / "task_arm_in_scene.toml").read_text()
    text = text.replace('joints = ["turn", "shoulder", "elbow"]\nend_effector = "tcp"\n', extra_top + "\n")
    text = (
        text.split("[frozen]")[0]
        + ("[frozen]" + table + "\n" if table else "")
        + "[boundary]"
        + text.split("[boundary]")[1]
    )
    text = text.replace('model = "arm_gripper_base.xml"', f'model = "{DATA / "arm_gripper_base.xml"}"')
    path = tmp_path / "t.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as exc:
        prepare(path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


def test_a_model_without_an_end_effector_is_refused_where_one_is_needed(tmp_path):
    xml = (
        (MODELS / "arm2r.xml")
        .read_text()
        .replace('<site name="end_effector" pos="0.6096 0 0" size="0.015" rgba="1 0 0 1"/>', "")
    )
    xml = xml.replace('name="link1"', 'name="upper"').replace('name="link2"', 'name="lower"')
    path = tmp_path / "arm.xml"
    path.write_text(xml)
    robot = load_robot(path)
    # nothing named like an end effector: the most distal body of the chain, with a note
    assert robot.end_effector.describe().startswith("body 'lower'")
    assert any("most distal body" in n and "end_effector" in n for n in robot.notes)
    assert robot.require_end_effector("the standard motion") is robot.end_effector


# ---------------------------------------------------------------------------------------------
# Every dynamics path against mj_inverse, on every model file
# ---------------------------------------------------------------------------------------------


def _model_files() -> list[Path]:
    files = sorted((ROOT / "models").glob("*.xml")) + sorted((ROOT / "tests" / "data").glob("*.xml"))
    return [f for f in files if not f.name.startswith("scene_")] + [_suite("reacher.xml")]


def _load_arm(path: Path):
    """The model with its hinge and slide joints optimised (free and ball joints frozen)."""
    m = mujoco.MjModel.from_xml_path(str(path))
    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt) if m.jnt_type[j] in kinds]
    return load_robot(path, joints=None if len(joints) == m.njnt else joints)


@pytest.mark.parametrize("path", _model_files(), ids=lambda p: p.name)
def test_every_dynamics_path_is_mj_inverse_on_every_model(path):
    robot = _load_arm(path)
    q, qd, qdd = random_states(robot.n, 40, seed=len(path.name))
    reference = MujocoDynamics(robot).torque(q, qd, qdd)
    scale = 1.0 + np.max(np.abs(reference))
    backends = ["rnea"]
    if robot.n in (2, 3) and set(robot.joint_kinds) == {"hinge"}:
        try:
            make_dynamics(robot, "analytic")
            backends.append("analytic")
        except InputError as exc:
            assert "do not describe" in str(exc) or "needs the thesis" in str(exc)
    for name in backends:
        dyn = make_dynamics(robot, name)
        np.testing.assert_allclose(dyn.torque(q, qd, qdd), reference, atol=1e-9 * scale, err_msg=name)
        # first derivatives against central differences of mj_inverse
        _, D = dyn.jacobian(q[:, :3], qd[:, :3], qdd[:, :3])
        h = 1e-6
        for order in range(3):
            for j in range(robot.n):
                zp = [q[:, :3].copy(), qd[:, :3].copy(), qdd[:, :3].copy()]
                zm = [x.copy() for x in zp]
                zp[order][j] += h
                zm[order][j] -= h
                fd = (MujocoDynamics(robot).torque(*zp) - MujocoDynamics(robot).torque(*zm)) / (2 * h)
                np.testing.assert_allclose(D[:, order, j, :], fd, atol=1e-6 * scale, err_msg=f"{name} d{order} j{j}")
    # the collocation reference's symbolic torques too
    np.testing.assert_allclose(collocation_torque(robot, q, qd, qdd), reference, atol=1e-9 * scale)


def collocation_torque(robot, q, qd, qdd):
    from pipeline.model.rnea import torque

    return torque(robot, q, qd, qdd)


def test_urdf_dynamics_are_mj_inverse():
    robot = load_robot(_ur5_path())
    q, qd, qdd = random_states(6, 30, seed=9)
    np.testing.assert_allclose(
        rnea_dynamics(robot).torque(q, qd, qdd), MujocoDynamics(robot).torque(q, qd, qdd), atol=1e-9
    )


def test_dry_friction_is_part_of_the_dynamics(tmp_path):
    """A joint's frictionloss is a smooth Coulomb torque f_c tanh(qd / W) the actuator supplies:
    the compiled RNEA and mj_inverse (plus the same torque) agree on it; against MuJoCo's own
    friction loss (a soft constraint that saturates at f_c once the joint moves) it agrees to
    f_c exp(-2 |qd| / W) plus the constraint's softness, 1e-3 of f_c at these speeds (MuJoCo's
    soft friction in mj_inverse resists qdd + b qd, b = 2 / its time constant: where the
    acceleration dominates it takes the acceleration's sign, which a program's motions, whose
    accelerations are modest next to b qd while moving, do not meet)."""
    from pipeline.model import friction

    f_c = 0.8
    xml = (MODELS / "arm2r.xml").read_text().replace('frictionloss="0"', f'frictionloss="{f_c}"')
    path = tmp_path / "arm.xml"
    path.write_text(xml)
    robot = load_robot(path)
    q, qd, qdd = random_states(2, 50, seed=4)
    qd = np.where(np.abs(qd) < 0.2, 0.2, qd)  # moving joints: MuJoCo's friction has saturated
    qdd = qdd / 12.0  # up to 5 rad/s^2
    ours = rnea_dynamics(robot).torque(q, qd, qdd)
    np.testing.assert_allclose(ours, MujocoDynamics(robot).torque(q, qd, qdd), atol=1e-9)
    frictionless = rnea_dynamics(load_robot(MODELS / "arm2r.xml")).torque(q, qd, qdd)
    np.testing.assert_allclose(ours - frictionless, f_c * np.tanh(qd / friction.FRICTION_SMOOTHING), atol=1e-9)
    m, d = robot.model, mujoco.MjData(robot.model)
    theirs = np.empty_like(ours)
    for k in range(q.shape[1]):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[:, k], qd[:, k], qdd[:, k]
        mujoco.mj_inverse(m, d)
        theirs[:, k] = d.qfrc_inverse
    assert np.max(np.abs(ours - theirs)) <= 1e-3 * f_c


def test_a_urdf_with_joint_friction_and_damping_loads_and_solves(tmp_path):
    """example-robot-data's xArm7 as shipped: its URDF's <dynamics damping friction> become the
    joints' damping and frictionloss, part of the dynamics (no refusal)."""
    from pipeline.solvers import driver

    xarm = "package://xarm_description/urdf/xarm7.urdf"
    exp = prepare(_task(tmp_path, xarm, [0, 10, 0, 30, 0, 20, 0], [30, 30, 20, 60, 10, 40, 20]))
    assert np.any(exp.robot.model.dof_frictionloss > 0) and np.any(exp.robot.model.dof_damping > 0)
    r = driver.solve(exp.spec, exp.dynamics)
    assert r.converged


# ---------------------------------------------------------------------------------------------
# Meshes MuJoCo cannot read: converted once, into a cache, without changing the dynamics
# ---------------------------------------------------------------------------------------------

COLLADA_ARMS = {
    "ur10": "package://ur_description/urdf/ur10_robot.urdf",
    "kinova": "package://kinova_description/robots/kinova.urdf",
}


def _inertia_only(urdf: Path) -> mujoco.MjModel:
    """The URDF with every <visual> and <collision> removed, through MuJoCo's URDF compiler as the
    loader calls it: the bodies and inertias the URDF's <inertial> elements give."""
    import xml.etree.ElementTree as ET

    root = ET.parse(urdf).getroot()
    for link in root.iter("link"):
        for elem in link.findall("visual") + link.findall("collision"):
            link.remove(elem)
    for old in root.findall("mujoco"):
        root.remove(old)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", discardvisual="false", fusestatic="false")
    return mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode")).compile()


@pytest.mark.parametrize("arm", sorted(COLLADA_ARMS))
def test_collada_meshes_are_converted_once_into_the_cache_and_keep_the_urdf_inertias(arm, tmp_path, monkeypatch):
    import xml.etree.ElementTree as ET

    from pipeline.io.viewing import visible_geom
    from pipeline.model import meshes

    monkeypatch.setenv("PIPELINE_CACHE", str(tmp_path))  # a cold cache of this test's own
    urdf = resolve_package(COLLADA_ARMS[arm], None, "test")
    before = meshes.conversions_done()
    robot = load_robot(urdf)
    m = robot.model
    folder = tmp_path / "meshes"
    cached = sorted(folder.glob("*.stl"))
    # each .dae file (visual and collision alike) converted once, and the model draws its meshes
    files = {
        mesh.get("filename")
        for mesh in ET.parse(urdf).getroot().iter("mesh")
        if mesh.get("filename", "").lower().endswith(".dae")
    }
    assert len(cached) == len(files) == meshes.conversions_done() - before
    note = next(n for n in robot.notes if "converted to STL" in n)
    assert f"cached in {folder}" in note and f"({len(files)} file(s)" in note
    drawn = [g for g in range(m.ngeom) if visible_geom(m, g) and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(drawn) >= len(robot.joint_names) and m.nmeshface > 10_000
    assert not any("capsules" in n for n in robot.notes)  # every link with mass has its geometry
    # no mass from the meshes: the bodies' masses and inertias are the URDF's <inertial> elements
    reference = _inertia_only(urdf)
    assert m.nbody == reference.nbody
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        np.testing.assert_allclose(getattr(m, field), getattr(reference, field), atol=1e-12, err_msg=field)
    urdf_mass = sum(float(e.get("value")) for e in ET.parse(urdf).getroot().iter("mass"))
    assert m.body_mass.sum() == pytest.approx(urdf_mass, rel=1e-12)
    # a second load reads the cache: no conversion, the cached files untouched
    stamps = {p: p.stat().st_mtime_ns for p in cached}
    again = load_robot(urdf)
    assert meshes.conversions_done() - before == len(files)
    assert {p: p.stat().st_mtime_ns for p in folder.glob("*.stl")} == stamps
    assert [n for n in again.notes if "converted" in n] == [note]  # the same words: results reproduce
    np.testing.assert_array_equal(again.model.mesh_vert, m.mesh_vert)


def _collada(path: Path, boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]], meter: float):
    """A COLLADA file of boxes (extents, centre) in units of ``meter`` metres: one scene node each,
    placed by the node's matrix; ``Y_UP``, as trimesh writes it (which is not applied)."""
    import trimesh

    text = trimesh.exchange.dae.export_collada([trimesh.creation.box(extents) for extents, _ in boxes]).decode()
    for k, (_, (x, y, z)) in enumerate(boxes):
        node = f'<node id="node{k}" name="node{k}">'
        text = text.replace(node, f"{node}<matrix>1 0 0 {x} 0 1 0 {y} 0 0 1 {z} 0 0 0 1</matrix>", 1)
    # pycollada writes no <unit>: say it, as CAD exports in millimetres do
    text = text.replace("<up_axis>", f'<unit name="u" meter="{meter}"/><up_axis>', 1)
    path.write_text(text)


def _one_link_urdf(mesh: str, scale: str | None = None) -> str:
    scale_attr = f' scale="{scale}"' if scale else ""
    return f"""<robot name="one">
  <link name="base"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="2"/></joint>
  <link name="arm">
    <inertial><mass value="1.5"/><origin xyz="0.1 0 0"/>
      <inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="{mesh}"{scale_attr}/></geometry></visual>
  </link>
</robot>"""


def test_a_converted_mesh_has_the_files_unit_the_urdf_scale_and_every_node(tmp_path, monkeypatch):
    from pipeline.model import meshes

    monkeypatch.setenv("PIPELINE_CACHE", str(tmp_path / "cache"))
    # two boxes in millimetres, 100 mm apart: one mesh of both, in metres, scaled by the URDF
    _collada(tmp_path / "two.dae", [((40, 20, 10), (0, 0, 0)), ((10, 10, 10), (100, 0, 0))], meter=0.001)
    urdf = tmp_path / "one.urdf"
    urdf.write_text(_one_link_urdf("two.dae", scale="2 -1 1"))  # a mirroring scale too
    robot = load_robot(urdf)
    m = robot.model
    (g,) = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mesh = int(m.geom_dataid[g])
    local = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
    world = local @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
    np.testing.assert_allclose(world.min(axis=0), [-0.04, -0.01, -0.005], atol=1e-6)
    np.testing.assert_allclose(world.max(axis=0), [0.21, 0.01, 0.005], atol=1e-6)
    # the mirrored mesh still faces outwards: its enclosed volume is positive (both boxes, scaled)
    faces = m.mesh_face[m.mesh_faceadr[mesh] : m.mesh_faceadr[mesh] + m.mesh_facenum[mesh]]
    a, b, c = (local[faces[:, i]].astype(float) for i in range(3))
    volume = np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6
    assert volume == pytest.approx(2 * (0.04 * 0.02 * 0.01 + 0.01**3), rel=1e-4)
    assert m.body_mass[2] == 1.5  # the URDF's inertial, not the mesh's
    # the same file at another scale is another cache entry; at the same scale, the same one
    assert meshes.cache_key(b"x", (1.0, 1.0, 1.0)) != meshes.cache_key(b"x", (2.0, 1.0, 1.0))
    assert len(list((tmp_path / "cache" / "meshes").glob("*.stl"))) == 1


def test_a_mesh_that_cannot_be_converted_is_dropped_with_one_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("PIPELINE_CACHE", str(tmp_path / "cache"))
    (tmp_path / "broken.dae").write_text("<COLLADA>not a mesh</COLLADA>")
    urdf = tmp_path / "one.urdf"
    urdf.write_text(_one_link_urdf("broken.dae"))
    with pytest.warns(RuntimeWarning, match="dropped") as caught:
        robot = load_robot(urdf)
    assert len([w for w in caught if "dropped" in str(w.message)]) == 1
    assert robot.model.ngeom == 0 and robot.model.body_mass[2] == 1.5
    # the link is left without geometry: the viewers draw it as a capsule, and a note says so
    assert any("dropped" in n for n in robot.notes)
    assert any("1 of 2 bodies (arm)" in n and "capsules" in n for n in robot.notes)


def test_a_link_without_inertial_and_a_collada_collision_mesh_is_refused(tmp_path):
    # MuJoCo would compute its inertia from the collision mesh, and a converted mesh has no mass
    _collada(tmp_path / "box.dae", [((40, 20, 10), (0, 0, 0))], meter=0.001)
    urdf = tmp_path / "one.urdf"
    text = _one_link_urdf("box.dae")
    text = text[: text.index("    <inertial>")] + text[text.index("    <visual>") :]
    urdf.write_text(text.replace("<visual>", "<collision>").replace("</visual>", "</collision>"))
    with pytest.raises(InputError, match=r"link 'arm' has no <inertial> and its collision mesh 'box.dae'"):
        load_robot(urdf)


def test_mujoco_s_own_warnings_are_notes_or_dropped_with_the_error(tmp_path):
    """MuJoCo's parser and compiler warn through dm_control's absl logger; a load keeps them as
    notes (a URDF joint of zero range: MuJoCo ignores the limit, and says so) and a refused load
    prints its one error line only (a NaN range: before, an absl WARNING line came first)."""
    import subprocess
    import sys

    urdf = tmp_path / "zero.urdf"
    urdf.write_text(
        '<robot name="z"><link name="base"/><link name="l1"><inertial><mass value="1"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="0" upper="0" effort="10" velocity="1"/></joint></robot>'
    )
    robot = load_robot(urdf)
    assert "MuJoCo: joint 'j1' has equal lower and upper limits, limit ignored" in robot.notes
    xml = tmp_path / "nan.xml"
    xml.write_text(
        '<mujoco><worldbody><body><joint name="j" range="nan 30"/><geom size="0.1"/></body></worldbody></mujoco>'
    )
    task = tmp_path / "task.toml"
    task.write_text(f'model = "{xml}"\n[boundary]\nq0 = [0.0]\nqT = [10.0]\n[program]\nT = 1.0\n')
    proc = subprocess.run([sys.executable, "-m", "pipeline", "solve", str(task)], capture_output=True, text=True)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: ") and "NaN" in lines[0], lines
