"""The gallery arms (models/puma560.xml, models/panda.xml) carry their published parameters.

The reference values below are typed from the sources cited in models/README.md, independently
of the MJCF files: the Denavit-Hartenberg tables, the link masses, centres of mass and inertia
tensors in the sources' own DH frames, the drive data and the limits. The checks build every
link's pose, centre of mass and inertia in the world frame from the DH tables (NumPy forward
kinematics) and compare them with MuJoCo's compiled model; the joint torques (gravity at rest,
and full inverse dynamics at random states) come from a Newton-Euler recursion written here on
the same tables and are compared with MuJoCo, so a wrong frame, a transposed inertia or a lost
armature shows up. The task files are read with the project's own loader.

The arms written from MuJoCo Menagerie's numbers (models/fr3.xml, crx5ia.xml, sawyer.xml) are
checked the same way against those numbers typed again here (body poses, inertials, joint data,
servos, the flange site), loaded with the project's loader (actuators, dry friction, limits), and
their compiled dynamics against MuJoCo's inverse dynamics plus the cited dry friction. Last, the
PUMA's electrical drive data and the electrical-energy task the report compares with its effort
optimum (pipeline/thesis/report/electrical.py).
"""

from __future__ import annotations

import site
import sysconfig
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import ROOT

from pipeline.tasks.schema import load_task

MODELS = ROOT / "models"
TASKS = ROOT / "tasks"
DEG = np.pi / 180
INCH = 0.0254
G = 9.81  # both gallery files use gravity (0, 0, -9.81) m/s^2


@dataclass(frozen=True)
class Arm:
    """A serial arm as its sources give it. ``dh`` rows are (a, alpha, d) per joint in the
    source's convention ("standard": frame i from frame i-1 by Rz(q) Tz(d) Tx(a) Rx(alpha), joint
    i turning about z of frame i-1; "modified": frame i from frame i-1 by Rx(alpha) Tx(a) Rz(q)
    Tz(d), joint i turning about z of frame i); ``com`` and ``inertia`` (about the centre of mass,
    3x3) are in link frame i."""

    file: str
    convention: str
    dh: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    tool: np.ndarray  # end-effector frame in the last DH frame (4x4)
    armature: np.ndarray
    damping: np.ndarray
    range_: np.ndarray  # radians, (n, 2)
    torque_limit: np.ndarray


def _diag(*rows):
    return np.array([np.diag(r) for r in rows], dtype=float)


# --- PUMA 560: Corke's mdl_puma560 (Corke and Armstrong-Helouvry 1994), standard DH ------------
_PUMA_JM = np.array([200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6])  # motor rotor inertia, kg m^2
_PUMA_G = np.array([-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686])  # gear ratios
_PUMA_B = np.array([1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6])  # motor viscous, N m s/rad
PUMA = Arm(
    file="puma560.xml",
    convention="standard",
    # a, alpha, d; d1 = 26.45 in, the pedestal of the toolbox's Python Puma560
    dh=np.array(
        [
            [0.0, 90 * DEG, 26.45 * INCH],
            [0.4318, 0.0, 0.0],
            [0.0203, -90 * DEG, 0.15005],
            [0.0, 90 * DEG, 0.4318],
            [0.0, -90 * DEG, 0.0],
            [0.0, 0.0, 0.0],
        ]
    ),
    # m1 = 0 in the source (no value known); MuJoCo needs a positive mass: 0.001 kg, see README
    mass=np.array([0.001, 17.4, 4.8, 0.82, 0.34, 0.09]),
    com=np.array(
        [[0, 0, 0], [-0.3638, 0.006, 0.2275], [-0.0203, -0.0141, 0.070], [0, 0.019, 0], [0, 0, 0], [0, 0, 0.032]]
    ),
    # Iyy1 = 0.35 is the source's (Ixx1, Izz1 placeholders, README); Iyy3 = 0.066 is Armstrong,
    # Khatib and Burdick's value, the toolbox's 0.086 violating the triangle inequality
    inertia=_diag(
        [0.35, 0.35, 0.35],
        [0.13, 0.524, 0.539],
        [0.066, 0.066, 0.0125],
        [1.8e-3, 1.3e-3, 1.8e-3],
        [0.3e-3, 0.4e-3, 0.3e-3],
        [0.15e-3, 0.15e-3, 0.04e-3],
    ),
    tool=np.eye(4),  # the wrist centre, DH frame 6 (d6 = 0)
    armature=_PUMA_JM * _PUMA_G**2,
    damping=_PUMA_B * _PUMA_G**2,
    range_=np.array([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]]) * DEG,
    torque_limit=np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3]),
)


# --- Panda: Franka's modified DH table, Gaz et al. 2019 feasible parameters -------------------
def _sym(xx, xy, xz, yy, yz, zz):
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


_flange = np.eye(4)
_flange[2, 3] = 0.107
PANDA = Arm(
    file="panda.xml",
    convention="modified",
    dh=np.array(
        [
            [0.0, 0.0, 0.333],
            [0.0, -90 * DEG, 0.0],
            [0.0, 90 * DEG, 0.316],
            [0.0825, 90 * DEG, 0.0],
            [-0.0825, -90 * DEG, 0.384],
            [0.0, 90 * DEG, 0.0],
            [0.088, 90 * DEG, 0.0],
        ]
    ),
    mass=np.array([4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]),
    com=np.array(
        [
            [3.875e-3, 2.081e-3, 0.0],
            [-3.141e-3, -2.872e-2, 3.495e-3],
            [2.7518e-2, 3.9252e-2, -6.6502e-2],
            [-5.317e-2, 1.04419e-1, 2.7454e-2],
            [-1.1953e-2, 4.1065e-2, -3.8437e-2],
            [6.0149e-2, -1.4117e-2, -1.0517e-2],
            [1.0517e-2, -4.252e-3, 6.1597e-2],
        ]
    ),
    # rows of the source: Ixx, Ixy, Ixz, Iyy, Iyz, Izz
    inertia=np.array(
        [
            _sym(7.0337e-01, -1.3900e-04, 6.7720e-03, 7.0661e-01, 1.9169e-02, 9.1170e-03),
            _sym(7.9620e-03, -3.9250e-03, 1.0254e-02, 2.8110e-02, 7.0400e-04, 2.5995e-02),
            _sym(3.7242e-02, -4.7610e-03, -1.1396e-02, 3.6155e-02, -1.2805e-02, 1.0830e-02),
            _sym(2.5853e-02, 7.7960e-03, -1.3320e-03, 1.9552e-02, 8.6410e-03, 2.8323e-02),
            _sym(3.5549e-02, -2.1170e-03, -4.0370e-03, 2.9474e-02, 2.2900e-04, 8.6270e-03),
            _sym(1.9640e-03, 1.0900e-04, -1.1580e-03, 4.3540e-03, 3.4100e-04, 5.4330e-03),
            _sym(1.2516e-02, -4.2800e-04, -1.1960e-03, 1.0027e-02, -7.4100e-04, 4.8150e-03),
        ]
    ),
    tool=_flange,
    armature=np.zeros(7),
    damping=np.zeros(7),
    range_=np.array(
        [
            [-2.8973, 2.8973],
            [-1.7628, 1.7628],
            [-2.8973, 2.8973],
            [-3.0718, -0.0698],
            [-2.8973, 2.8973],
            [-0.0175, 3.7525],
            [-2.8973, 2.8973],
        ]
    ),
    torque_limit=np.array([87.0, 87, 87, 87, 12, 12, 12]),
)
ARMS = {"puma560": PUMA, "panda": PANDA}


# --- reference kinematics and dynamics from the tables ---------------------------------------
def _rot(axis: str, t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    R = np.eye(4)
    if axis == "x":
        R[1:3, 1:3] = [[c, -s], [s, c]]
    else:
        R[0:2, 0:2] = [[c, -s], [s, c]]
    return R


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def link_frames(arm: Arm, q: np.ndarray):
    """World poses of DH frames 1..n, and each joint's axis and a point on it (world)."""
    T = np.eye(4)
    frames, axes, points = [], [], []
    for (a, alpha, d), qi in zip(arm.dh, q, strict=True):
        if arm.convention == "standard":
            axes.append(T[:3, 2].copy())
            points.append(T[:3, 3].copy())
            T = T @ _rot("z", qi) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rot("x", alpha)
        else:
            T = T @ _rot("x", alpha) @ _trans(a, 0, 0) @ _rot("z", qi) @ _trans(0, 0, d)
            axes.append(T[:3, 2].copy())
            points.append(T[:3, 3].copy())
        frames.append(T.copy())
    return frames, np.array(axes), np.array(points)


def link_inertials(arm: Arm, q: np.ndarray):
    """World centre of mass and world inertia tensor (about it) of every link."""
    frames, _, _ = link_frames(arm, q)
    coms = np.array([T[:3, :3] @ c + T[:3, 3] for T, c in zip(frames, arm.com, strict=True)])
    inertias = np.array([T[:3, :3] @ I @ T[:3, :3].T for T, I in zip(frames, arm.inertia, strict=True)])
    return coms, inertias


def newton_euler(arm: Arm, q, qd, qdd, g=G) -> np.ndarray:
    """Joint torques of the rigid chain plus the drives' armature and damping (world frame
    Newton-Euler: outward velocities and accelerations, inward forces and moments)."""
    n = len(q)
    _, z, p = link_frames(arm, q)
    c, inertia = link_inertials(arm, q)
    w = np.zeros(3)
    wd = np.zeros(3)
    a_prev = np.array([0.0, 0.0, g])  # gravity as an upward acceleration of the base
    p_prev = p[0].copy()
    w_list, wd_list, ac = [], [], []
    for i in range(n):
        a_point = a_prev + np.cross(wd, p[i] - p_prev) + np.cross(w, np.cross(w, p[i] - p_prev))
        wd = wd + qdd[i] * z[i] + qd[i] * np.cross(w, z[i])
        w = w + qd[i] * z[i]
        r = c[i] - p[i]
        ac.append(a_point + np.cross(wd, r) + np.cross(w, np.cross(w, r)))
        w_list.append(w.copy())
        wd_list.append(wd.copy())
        a_prev, p_prev = a_point, p[i]
    tau = np.zeros(n)
    f_next = np.zeros(3)
    m_next = np.zeros(3)  # moment about p[i+1]
    for i in reversed(range(n)):
        f = arm.mass[i] * ac[i] + f_next
        lever = (p[i + 1] - p[i]) if i + 1 < n else np.zeros(3)
        moment = (
            inertia[i] @ wd_list[i]
            + np.cross(w_list[i], inertia[i] @ w_list[i])
            + np.cross(c[i] - p[i], arm.mass[i] * ac[i])
            + m_next
            + np.cross(lever, f_next)
        )
        tau[i] = z[i] @ moment + arm.armature[i] * qdd[i] + arm.damping[i] * qd[i]
        f_next, m_next = f, moment
    return tau


def compiled(name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_path(str(MODELS / f"{name}.xml"))
    return m, mujoco.MjData(m)


def joint_bodies(m: mujoco.MjModel) -> list[int]:
    return [int(m.jnt_bodyid[j]) for j in range(m.njnt)]


def random_configurations(arm: Arm, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = arm.range_[:, 0], arm.range_[:, 1]
    return lo + (hi - lo) * rng.uniform(0.0, 1.0, (count, len(lo)))


# --- the models compile and carry the cited values --------------------------------------------
@pytest.mark.parametrize("name", ["puma560", "panda", "scene_puma560", "scene_panda"])
def test_every_gallery_file_compiles(name):
    m, _ = compiled(name)
    arm = ARMS[name.removeprefix("scene_")]
    assert m.njnt == m.nv == m.nu == len(arm.mass)
    assert np.all(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)


@pytest.mark.parametrize("name", ["puma560", "panda"])
def test_masses_and_joint_data_equal_the_sources(name):
    arm = ARMS[name]
    m, _ = compiled(name)
    bodies = joint_bodies(m)
    assert m.body_mass[bodies] == pytest.approx(arm.mass, rel=1e-12)
    assert m.body_mass.sum() == pytest.approx(arm.mass.sum(), rel=1e-12)  # geoms add nothing
    assert m.dof_armature == pytest.approx(arm.armature, rel=1e-9, abs=1e-15)
    assert m.dof_damping == pytest.approx(arm.damping, rel=1e-9, abs=1e-15)
    assert np.all(m.dof_frictionloss == 0)
    assert np.all(m.jnt_limited == 1)
    assert m.jnt_range == pytest.approx(arm.range_, abs=1e-12)
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert m.opt.gravity == pytest.approx([0.0, 0.0, -G])
    assert [int(j) for j in m.actuator_trnid[:, 0]] == list(range(m.njnt))  # one actuator per joint, in order


def test_puma_actuators_are_position_servos_limited_to_the_torque_limits():
    m, _ = compiled("puma560")
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
    kp = m.actuator_gainprm[:, 0]
    assert np.all(kp > 0) and m.actuator_biasprm[:, 1] == pytest.approx(-kp)  # force = kp (ctrl - q) - kv qd
    assert np.all(m.actuator_biasprm[:, 2] < 0)
    assert np.all(m.actuator_forcelimited == 1)
    assert m.actuator_forcerange == pytest.approx(np.c_[-PUMA.torque_limit, PUMA.torque_limit])


def test_panda_actuators_are_torque_motors_limited_to_the_torque_limits():
    m, _ = compiled("panda")
    assert np.all(m.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED)
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)
    assert m.actuator_gear[:, 0] == pytest.approx(np.ones(7))
    assert np.all(m.actuator_ctrllimited == 1)
    assert m.actuator_ctrlrange == pytest.approx(np.c_[-PANDA.torque_limit, PANDA.torque_limit])


@pytest.mark.parametrize("name", ["puma560", "panda"])
def test_link_frames_centres_and_inertias_equal_the_dh_tables(name):
    """At the zero and at random configurations: every joint's axis and position, every link's
    centre of mass and world inertia tensor, and the end-effector frame."""
    arm = ARMS[name]
    m, d = compiled(name)
    bodies = joint_bodies(m)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
    assert site >= 0
    for q in [np.zeros(len(arm.mass)), *random_configurations(arm, 5, seed=1)]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        frames, axes, points = link_frames(arm, q)
        coms, inertias = link_inertials(arm, q)
        assert d.xaxis == pytest.approx(axes, abs=1e-12)
        for j, b in enumerate(bodies):
            # the joint's anchor lies on the DH axis
            offset = d.xanchor[j] - points[j]
            assert np.linalg.norm(offset - (offset @ axes[j]) * axes[j]) < 1e-12
            assert d.xipos[b] == pytest.approx(coms[j], abs=1e-12)
            R = d.ximat[b].reshape(3, 3)
            assert R @ np.diag(m.body_inertia[b]) @ R.T == pytest.approx(inertias[j], abs=1e-12)
        tool = frames[-1] @ arm.tool
        assert d.site_xpos[site] == pytest.approx(tool[:3, 3], abs=1e-12)
        assert d.site_xmat[site].reshape(3, 3) == pytest.approx(tool[:3, :3], abs=1e-12)


def test_puma_zero_configuration_matches_the_toolbox():
    """The toolbox's fkine(qz) puts the wrist centre at (0.4521, -0.15005, 0.4318) above the
    shoulder (Robotics Toolbox for MATLAB wiki, "Arm robot examples"); the pedestal adds d1."""
    m, d = compiled("puma560")
    mujoco.mj_kinematics(m, d)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
    assert d.site_xpos[site] == pytest.approx([0.4318 + 0.0203, -0.15005, 0.4318 + 26.45 * INCH], abs=1e-12)


@pytest.mark.parametrize("name", ["puma560", "panda"])
def test_gravity_torques_equal_newton_euler_on_the_tables(name):
    arm = ARMS[name]
    m, d = compiled(name)
    n = len(arm.mass)
    named = {
        "puma560": [np.zeros(6), np.array([0, 90, -90, 0, 0, 0]) * DEG, np.array([0, 45, -180, 0, 45, 0]) * DEG],
        "panda": [np.zeros(7), np.array([0, -45, 0, -135, 0, 90, 45]) * DEG],
    }[name]
    for q in [*named, *random_configurations(arm, 10, seed=2)]:
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        reference = newton_euler(arm, q, np.zeros(n), np.zeros(n))
        assert d.qfrc_bias == pytest.approx(reference, abs=1e-10)
    if name == "puma560":
        # a check by hand: at the zero configuration the upper arm is horizontal along +x and
        # the forearm vertical, so the shoulder holds every centre of mass by its x (link 2 at
        # 0.4318 - 0.3638, link 3 back at the elbow, links 4-6 on the wrist axis at 0.4318 +
        # 0.0203) and the elbow holds links 4-6 by the 0.0203 m offset
        d.qpos[:] = 0.0
        mujoco.mj_forward(m, d)
        wrist = 0.82 + 0.34 + 0.09
        shoulder = G * (17.4 * (0.4318 - 0.3638) + 4.8 * 0.4318 + wrist * (0.4318 + 0.0203))
        assert d.qfrc_bias[1:3] == pytest.approx([shoulder, G * wrist * 0.0203], rel=1e-12)


@pytest.mark.parametrize("name", ["puma560", "panda"])
def test_inverse_dynamics_equal_newton_euler_on_the_tables(name):
    """Velocity, acceleration, armature and damping terms as well: MuJoCo's inverse dynamics at
    random states against the NumPy recursion on the cited tables."""
    arm = ARMS[name]
    m, d = compiled(name)
    rng = np.random.default_rng(3)
    n = len(arm.mass)
    for q in random_configurations(arm, 8, seed=4):
        qd = rng.uniform(-2.0, 2.0, n)
        qdd = rng.uniform(-10.0, 10.0, n)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        assert d.qfrc_inverse == pytest.approx(newton_euler(arm, q, qd, qdd), abs=1e-9)


def test_custom_drive_data_equal_the_sources():
    m, _ = compiled("puma560")

    def numeric(name):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        assert i >= 0, name
        return m.numeric_data[m.numeric_adr[i] : m.numeric_adr[i] + m.numeric_size[i]]

    assert numeric("drive_gear_ratio") == pytest.approx(_PUMA_G)
    assert numeric("drive_rotor_inertia") == pytest.approx(_PUMA_JM)
    assert numeric("drive_viscous_friction") == pytest.approx(_PUMA_B)
    assert numeric("drive_coulomb_friction_pos") == pytest.approx([0.395, 0.126, 0.132, 11.2e-3, 9.26e-3, 3.96e-3])
    assert numeric("drive_coulomb_friction_neg") == pytest.approx(
        [-0.435, -0.071, -0.105, -16.9e-3, -14.5e-3, -10.5e-3]
    )
    assert numeric("joint_torque_limit") == pytest.approx(PUMA.torque_limit)
    p, _ = compiled("panda")
    i = mujoco.mj_name2id(p, mujoco.mjtObj.mjOBJ_NUMERIC, "friction_sigmoid_phi1")
    assert p.numeric_data[p.numeric_adr[i] : p.numeric_adr[i] + 7] == pytest.approx(
        [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489]
    )


def test_frozen_joints_keep_the_per_joint_data_of_the_others_in_line():
    # a PUMA whose wrist is frozen: the drives and limits of joints 1-3 are theirs, not dropped
    from pipeline.model.robot import load_robot
    from pipeline.problem.actuators import drives
    from pipeline.problem.limits import model_limits

    arm = load_robot(MODELS / "puma560.xml", joints=["joint1", "joint2", "joint3"])
    d = drives(arm)
    assert d.gear == pytest.approx(np.abs(_PUMA_G[:3]))
    assert d.rotor_inertia == pytest.approx(_PUMA_JM[:3])
    assert model_limits(arm).hi["torque"] == pytest.approx(PUMA.torque_limit[:3])


# --- the scenes include the arm and add nothing to its physics --------------------------------
@pytest.mark.parametrize("name", ["puma560", "panda"])
def test_scene_includes_the_arm_and_adds_no_mass(name):
    arm, _ = compiled(name)
    scene, _ = compiled(f"scene_{name}")
    text = (MODELS / f"scene_{name}.xml").read_text()
    assert f'<include file="{name}.xml"/>' in text
    assert scene.nbody == arm.nbody and scene.njnt == arm.njnt and scene.nu == arm.nu
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat"):
        assert np.array_equal(getattr(scene, field), getattr(arm, field)), field
    for field in ("dof_armature", "dof_damping", "jnt_range", "actuator_gainprm", "actuator_biasprm"):
        assert np.array_equal(getattr(scene, field), getattr(arm, field)), field
    assert np.all(scene.geom_contype == 0) and np.all(scene.geom_conaffinity == 0)
    assert scene.opt.timestep == arm.opt.timestep and scene.opt.integrator == arm.opt.integrator
    assert scene.opt.gravity == pytest.approx(arm.opt.gravity)
    # the scene only adds a floor and a light
    assert scene.ngeom - arm.ngeom == 1 and scene.nlight - arm.nlight == 1


# --- the gallery tasks ------------------------------------------------------------------------
def _major_motion(task, major):
    return np.abs(np.array(task.qT) - np.array(task.q0))[major]


@pytest.mark.parametrize(("name", "major"), [("puma560", [0, 1, 2]), ("panda", [0, 1, 3])])
def test_gallery_tasks_load_and_stay_inside_the_ranges(name, major):
    task = load_task(TASKS / f"task_{name}.toml")
    m, _ = compiled(name)
    assert task.model == (MODELS / f"{name}.xml").resolve()
    assert list(task.joints) == [m.joint(j).name for j in range(m.njnt)]  # MJCF order
    # a complete family: Legendre, or finite elements where limits bind over stretches (the Panda)
    assert task.program.terms in ("legendre", "bspline")
    assert (task.program.objective, task.dynamics) == ("effort", "rnea")
    assert not any(task.qd0) and not any(task.qdT)  # rest to rest
    lo, hi = ARMS[name].range_[:, 0] / DEG, ARMS[name].range_[:, 1] / DEG
    for q in (task.q0, task.qT):
        assert np.all((lo < np.array(q)) & (np.array(q) < hi))
    motion = _major_motion(task, major)
    assert np.all((motion >= 60.0) & (motion <= 90.0))


def _example_robot_data() -> Path | None:
    roots = [Path(p) for p in (*site.getsitepackages(), sysconfig.get_paths()["purelib"])]
    for root in roots:
        robots = root / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if robots.is_dir():
            return robots
    return None


def test_ur5_task_matches_the_urdf_limits():
    """The UR5 task's joints and configurations against the URDF's own <limit> elements, read
    here with ElementTree (no loader needed)."""
    robots = _example_robot_data()
    assert robots is not None, "example-robot-data (in requirements.lock) is not installed"
    urdf = robots / "ur_description" / "urdf" / "ur5_robot.urdf"
    raw = tomllib.loads((TASKS / "task_ur5.toml").read_text())
    assert raw["model"] == "package://ur_description/urdf/ur5_robot.urdf"
    joints = [j for j in ET.parse(urdf).getroot().iter("joint") if j.get("type") == "revolute"]
    assert raw["joints"] == [j.get("name") for j in joints]
    limits = [j.find("limit") for j in joints]
    lower = np.array([float(lim.get("lower")) for lim in limits]) / DEG
    upper = np.array([float(lim.get("upper")) for lim in limits]) / DEG
    speed = np.array([float(lim.get("velocity")) for lim in limits])
    q0, qT = np.array(raw["boundary"]["q0"]), np.array(raw["boundary"]["qT"])
    for q in (q0, qT):
        assert np.all((lower < q) & (q < upper))
    # a quintic rest-to-rest motion peaks at 15/8 of the mean speed: under the URDF's limits
    assert np.all(15 / 8 * np.abs(qT - q0) * DEG / raw["program"]["T"] < speed)
    assert np.all((np.abs(qT - q0)[:3] >= 60.0) & (np.abs(qT - q0)[:3] <= 90.0))
    link_names = {link.get("name") for link in ET.parse(urdf).getroot().iter("link")}
    assert raw["end_effector"] in link_names


def test_ur5_task_loads_by_package_reference():
    task = load_task(TASKS / "task_ur5.toml")
    assert task.model.name == "ur5_robot.urdf" and task.model.is_file()
    assert task.program.terms == "legendre" and task.dynamics == "rnea"


# --- arms written from MuJoCo Menagerie's numbers (models/README.md, "Arms from MuJoCo
# Menagerie's numbers"): every value typed again here from Menagerie's files at the commits the
# README cites, independently of the XML written from them ---------------------------------------
@dataclass(frozen=True)
class MenagerieArm:
    """The moving bodies in joint order: position and orientation in the parent (``quat`` as
    Menagerie writes it, unnormalised), hinge axis, range, inertial (mass, centre, orientation,
    principal moments), the joint's passive terms and its servo (kp, kv, force limit)."""

    file: str
    names: tuple[str, ...]  # (body, joint, actuator) per joint
    pos: np.ndarray
    quat: np.ndarray
    axis: np.ndarray
    range_: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    iquat: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    frictionloss: np.ndarray
    kp: np.ndarray
    kv: np.ndarray
    force: np.ndarray  # symmetric force limit (actuator forcerange or joint actuatorfrcrange)
    fixed: dict  # fixed bodies: name -> (mass, centre of mass in the body)
    site: tuple  # attachment_site: (body, pos, quat)


def _a(*rows):
    return np.array(rows, dtype=float)


FR3 = MenagerieArm(
    file="fr3.xml",
    names=tuple((f"fr3_link{i}", f"fr3_joint{i}", f"fr3_joint{i}") for i in range(1, 8)),
    pos=_a([0, 0, 0.333], [0, 0, 0], [0, -0.316, 0], [0.0825, 0, 0], [-0.0825, 0.384, 0], [0, 0, 0], [0.088, 0, 0]),
    quat=_a([1, 0, 0, 0], [1, -1, 0, 0], [1, 1, 0, 0], [1, 1, 0, 0], [1, -1, 0, 0], [1, 1, 0, 0], [1, 1, 0, 0]),
    axis=np.tile([0.0, 0.0, 1.0], (7, 1)),
    range_=_a(
        [-2.7437, 2.7437],
        [-1.7837, 1.7837],
        [-2.9007, 2.9007],
        [-3.0421, -0.1518],
        [-2.8065, 2.8065],
        [0.5445, 4.5169],
        [-3.0159, 3.0159],
    ),
    mass=np.array([2.92747, 2.93554, 2.2449, 2.6156, 2.32712, 1.81704, 0.627143]),
    com=_a(
        [4.128e-07, -0.0181251, -0.0386036],
        [0.00318289, -0.0743222, 0.00881461],
        [0.0407016, -0.00482006, -0.0289731],
        [-0.0459101, 0.0630493, -0.00851879],
        [-0.00160396, 0.0292536, -0.0972966],
        [0.0597131, -0.0410295, -0.0101693],
        [0.00452258, 0.00862619, -0.0161633],
    ),
    iquat=_a(
        [0.998098, -0.0605364, 0.00380499, 0.0110109],
        [0.502599, 0.584437, -0.465998, 0.434366],
        [0.921025, -0.244161, 0.155272, 0.260745],
        [0.438018, 0.803311, 0.00937812, 0.403414],
        [0.919031, 0.125604, 0.0751531, -0.366003],
        [0.621301, 0.552665, 0.510011, 0.220081],
        [0.727579, 0.0978688, -0.24906, 0.63168],
    ),
    inertia=_a(
        [0.0239286, 0.0227246, 0.00610634],
        [0.0629567, 0.0411924, 0.0246371],
        [0.0267409, 0.0189869, 0.0171587],
        [0.05139, 0.0372717, 0.0160047],
        [0.0579335, 0.0449144, 0.0130634],
        [0.0175039, 0.0161123, 0.00193529],
        [0.000223836, 0.000223642, 5.64132e-07],
    ),
    armature=np.array([0.195] * 4 + [0.074] * 3),
    damping=np.full(7, 0.21),
    frictionloss=np.array([1.137] * 4 + [0.763, 0.44, 0.248]),
    kp=np.array([4500, 4500, 3500, 3500, 2000, 2000, 2000.0]),
    kv=np.array([450, 450, 350, 350, 200, 200, 200.0]),
    force=np.array([87.0] * 4 + [12.0] * 3),
    fixed={},
    site=("fr3_link7", [0, 0, 0.107], [1, 0, 0, 0]),
)
CRX = MenagerieArm(
    file="crx5ia.xml",
    names=tuple((f"J{i}_link", f"J{i}", f"J{i}") for i in range(1, 7)),
    pos=_a([0, 0, 0.185], [0, 0, 0], [0, 0, 0.41], [0, 0, 0], [0.43, 0, 0], [0, -0.13, 0]),
    quat=np.tile([1.0, 0, 0, 0], (6, 1)),
    axis=_a([0, 0, 1], [0, 1, 0], [0, -1, 0], [-1, 0, 0], [0, -1, 0], [-1, 0, 0]),
    range_=_a(
        [-3.4906585, 3.4906585],
        [-3.1398473, 3.1398473],
        [-1.1868239, 4.3284165],
        [-3.3161256, 3.3161256],
        [-3.1398473, 3.1398473],
        [-3.9269908, 3.9269908],
    ),
    mass=np.array([5.173, 5.014, 3.133, 3.508, 2.434, 1.272]),
    com=_a(
        [-0.00223, -0.04084, -0.03],
        [0.00013, -0.14378, 0.18566],
        [0.0303, -0.01286, -0.0002],
        [0.28287, 0.00109, 0.00019],
        [0.01442, -0.09491, 0.00164],
        [0.10028, 0.00052, 2e-05],
    ),
    iquat=_a(
        [0.457393, 0.889238, -0.00217275, -0.00652995],
        [0.999163, 0.0407935, -0.000442901, -0.00311892],
        [0.540227, 0.625239, 0.332213, 0.454824],
        [-0.122803, 0.6999, -0.100028, 0.696459],
        [0.602561, 0.44724, -0.578307, 0.32009],
        [0.703951, 0.707615, 0.04425, 0.0421385],
    ),
    inertia=_a(
        [0.027101, 0.0236098, 0.0117026],
        [0.183168, 0.179784, 0.0122821],
        [0.00911124, 0.00908195, 0.00522878],
        [0.0537928, 0.0537804, 0.00322269],
        [0.00732803, 0.00673403, 0.00332064],
        [0.0014412, 0.00139978, 0.00135335],
    ),
    armature=np.array([0.1] * 3 + [0.02] * 3),
    damping=np.full(6, 2.0),
    frictionloss=np.array([0.1] * 3 + [0.02] * 3),
    kp=np.array([400.0] * 3 + [200.0] * 3),
    kv=np.array([40.0] * 3 + [8.0] * 3),
    force=np.array([160.0] * 3 + [40.0] * 3),
    fixed={"base_link": (2.695, [-0.02329, -0.00113, 0.04668])},
    site=("J6_link", [0.145, 0, 0], [0.70710678, 0, 0.70710678, 0]),
)
SAWYER = MenagerieArm(
    file="sawyer.xml",
    names=tuple((f"right_l{i}", f"right_j{i}", f"a{i}") for i in range(7)),
    pos=_a(
        [0, 0, 0.08],
        [0.081, 0.05, 0.237],
        [0, -0.14, 0.1425],
        [0, -0.042, 0.26],
        [0, -0.125, -0.1265],
        [0, 0.031, 0.275],
        [0, -0.11, 0.1053],
    ),
    quat=_a(
        [1, 0, 0, 0],
        [1, -1, 1, 1],
        [1, 1, 0, 0],
        [1, -1, 0, 0],
        [1, 1, 0, 0],
        [1, -1, 0, 0],
        [0.0616248, 0.06163, -0.704416, 0.704416],
    ),
    axis=np.tile([0.0, 0.0, 1.0], (7, 1)),
    range_=_a(
        [-3.0503, 3.0503],
        [-3.8095, 2.2736],
        [-3.0426, 3.0426],
        [-3.0439, 3.0439],
        [-2.9761, 2.9761],
        [-2.9761, 2.9761],
        [-4.7124, 4.7124],
    ),
    mass=np.array([5.3213, 4.505, 1.745, 2.5097, 1.1136, 1.5625, 0.3292]),
    com=_a(
        [0.0243645, 0.0109688, 0.143631],
        [-0.0030849, -0.026811, 0.092521],
        [-0.00016044, -0.014967, 0.13582],
        [-0.0048135, -0.0281, -0.084154],
        [-0.00188917, 0.00689948, 0.134095],
        [0.0061133, -0.023697, 0.076416],
        [-8.0726e-06, 0.0085838, -0.0049566],
    ),
    iquat=_a(
        [0.894821, 0.0089945, -0.17028, 0.412576],
        [0.424888, 0.891987, 0.132364, -0.0794294],
        [0.707831, -0.0524761, 0.0516006, 0.702537],
        [0.902999, 0.385391, -0.0880901, 0.168247],
        [0.803247, 0.031244, -0.0298409, 0.594077],
        [0.404076, 0.9135, 0.0473125, 0.00158335],
        [0.479044, 0.515636, -0.513069, 0.491321],
    ),
    inertia=_a(
        [0.0651599, 0.0510954, 0.0186221],
        [0.0224339, 0.0221624, 0.00970971],
        [0.0257928, 0.025506, 0.00292516],
        [0.0102404, 0.0096997, 0.00369622],
        [0.0136555, 0.0135498, 0.00127385],
        [0.00474131, 0.00422857, 0.00190672],
        [0.000360268, 0.000311078, 0.000214984],
    ),
    armature=np.ones(7),
    damping=np.full(7, 0.1),
    frictionloss=np.array([0.3] * 4 + [0.1] * 3),
    kp=np.array([800.0] * 4 + [500.0] * 3),
    kv=np.array([80.0] * 4 + [50.0] * 3),
    force=np.array([80.0, 80.0, 40.0, 40.0, 9.0, 9.0, 9.0]),
    fixed={"base": (2.0687, [-0.0006241, -2.8025e-05, 0.065404]), "head": (1.5795, [0.00532226, -2.65473e-05, 0.1021])},
    site=("right_l6", [0, 0, 0.0245], [0, 0, 0, 1]),
)
MENAGERIE = {"fr3": FR3, "crx5ia": CRX, "sawyer": SAWYER}


def _unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _same_rotation(a, b) -> bool:
    return bool(np.all(np.abs(np.abs(np.sum(_unit(a) * _unit(b), axis=-1)) - 1.0) < 1e-12))


def _ids(m: mujoco.MjModel, obj: mujoco.mjtObj, names) -> list[int]:
    ids = [mujoco.mj_name2id(m, obj, n) for n in names]
    assert min(ids) >= 0, names
    return ids


@pytest.mark.parametrize("name", list(MENAGERIE))
def test_menagerie_arm_compiles_in_the_projects_conventions(name):
    arm = MENAGERIE[name]
    m, _ = compiled(name)
    n = len(arm.mass)
    assert m.njnt == m.nv == m.nu == n and np.all(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    assert m.opt.timestep == 0.0005 and m.opt.gravity == pytest.approx([0.0, 0.0, -G])
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.nmesh == 0 and np.all(m.body_gravcomp == 0)  # no meshes; Menagerie's CRX gravcomp left out
    assert m.body_mass.sum() == pytest.approx(arm.mass.sum() + sum(v[0] for v in arm.fixed.values()), rel=1e-12)
    text = (MODELS / arm.file).read_text()
    assert f'<mujoco model="{name}">' in text and 'compiler angle="radian"' in text


@pytest.mark.parametrize("name", list(MENAGERIE))
def test_menagerie_masses_inertials_and_joint_data_equal_the_readme_table(name):
    arm = MENAGERIE[name]
    m, _ = compiled(name)
    bodies = _ids(m, mujoco.mjtObj.mjOBJ_BODY, [b for b, _, _ in arm.names])
    joints = _ids(m, mujoco.mjtObj.mjOBJ_JOINT, [j for _, j, _ in arm.names])
    acts = _ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, [a for _, _, a in arm.names])
    assert joints == list(range(m.njnt)) and [int(m.jnt_bodyid[j]) for j in joints] == bodies
    assert [int(m.actuator_trnid[a, 0]) for a in acts] == joints and acts == list(range(m.nu))
    assert m.body_pos[bodies] == pytest.approx(arm.pos, abs=1e-12)
    assert _same_rotation(m.body_quat[bodies], arm.quat)
    assert m.body_mass[bodies] == pytest.approx(arm.mass, rel=1e-12)
    assert m.body_ipos[bodies] == pytest.approx(arm.com, abs=1e-12)
    assert _same_rotation(m.body_iquat[bodies], arm.iquat)
    assert m.body_inertia[bodies] == pytest.approx(arm.inertia, rel=1e-9)
    for body, (mass, com) in arm.fixed.items():
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
        assert m.body_mass[b] == pytest.approx(mass) and m.body_ipos[b] == pytest.approx(com, abs=1e-12)
        assert m.body_dofnum[b] == 0  # fixed: no joint
    assert m.jnt_axis == pytest.approx(arm.axis, abs=1e-12)
    assert np.all(m.jnt_limited == 1) and m.jnt_range == pytest.approx(arm.range_, abs=1e-12)
    assert m.dof_armature == pytest.approx(arm.armature, rel=1e-12)
    assert m.dof_damping == pytest.approx(arm.damping, rel=1e-12)
    assert m.dof_frictionloss == pytest.approx(arm.frictionloss, rel=1e-12)
    # position servos: force = kp ctrl - kp q - kv qd, the control range the joint's range
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
    assert m.actuator_gainprm[:, 0] == pytest.approx(arm.kp) and m.actuator_biasprm[:, 1] == pytest.approx(-arm.kp)
    assert m.actuator_biasprm[:, 2] == pytest.approx(-arm.kv)
    assert np.all(m.actuator_ctrllimited == 1) and m.actuator_ctrlrange == pytest.approx(arm.range_, abs=1e-12)
    limited = m.actuator_forcelimited == 1
    force = np.where(limited, m.actuator_forcerange[:, 1], m.jnt_actfrcrange[:, 1])
    assert force == pytest.approx(arm.force) and np.all(limited | (m.jnt_actfrclimited == 1))
    body, pos, quat = arm.site
    s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "attachment_site")
    assert s >= 0 and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.site_bodyid[s])) == body
    assert m.site_pos[s] == pytest.approx(pos, abs=1e-12) and _same_rotation(m.site_quat[s], quat)


@pytest.mark.parametrize("name", list(MENAGERIE))
def test_menagerie_arm_loads_with_its_actuators_friction_and_limits(name):
    from pipeline.model import friction
    from pipeline.model.robot import load_robot
    from pipeline.problem.limits import model_limits
    from pipeline.sim.actuators import actuator_map

    arm = MENAGERIE[name]
    robot = load_robot(MODELS / arm.file)
    assert robot.joint_names == tuple(j for _, j, _ in arm.names)
    ee = robot.end_effector
    assert ee is not None and (ee.kind, ee.name) == ("site", "attachment_site")
    assert friction.coulomb(robot.model) == pytest.approx(arm.frictionloss, rel=1e-12)
    acts = actuator_map(robot)
    assert acts.state_dependent and list(acts.dof) == list(range(robot.n))
    limits = model_limits(robot)
    assert limits.hi["torque"] == pytest.approx(arm.force) and limits.lo["torque"] == pytest.approx(-arm.force)
    assert limits.lo["position"] == pytest.approx(arm.range_[:, 0]) and limits.hi["position"] == pytest.approx(
        arm.range_[:, 1]
    )


@pytest.mark.parametrize("name", list(MENAGERIE))
def test_menagerie_compiled_dynamics_are_mj_inverse_plus_the_cited_dry_friction(name):
    """The compiled RNEA against MuJoCo's inverse dynamics without constraint forces plus the
    smooth Coulomb torque f_c tanh(qd / W) of the README's frictionloss values (typed here)."""
    from pipeline.model.dynamics import make_dynamics
    from pipeline.model.friction import FRICTION_SMOOTHING
    from pipeline.model.robot import load_robot

    arm = MENAGERIE[name]
    robot = load_robot(MODELS / arm.file)
    m = mujoco.MjModel.from_xml_path(str(MODELS / arm.file))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    n = robot.n
    lo, hi = arm.range_[:, 0], arm.range_[:, 1]
    q = (lo + (hi - lo) * rng.uniform(0.0, 1.0, (12, n))).T
    qd = rng.uniform(-2.0, 2.0, (n, 12))
    qd[:, :2] = rng.uniform(-0.02, 0.02, (n, 2))  # inside the friction's smoothing width too
    qdd = rng.uniform(-10.0, 10.0, (n, 12))
    ours = make_dynamics(robot, "rnea").torque(q, qd, qdd)
    for k in range(q.shape[1]):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[:, k], qd[:, k], qdd[:, k]
        mujoco.mj_inverse(m, d)
        reference = d.qfrc_inverse + arm.frictionloss * np.tanh(qd[:, k] / FRICTION_SMOOTHING)
        assert ours[:, k] == pytest.approx(reference, abs=1e-9 * (1.0 + np.max(np.abs(reference))))


@pytest.mark.parametrize("name", list(MENAGERIE))
def test_menagerie_tasks_are_pick_to_place_swings_inside_the_ranges(name):
    arm = MENAGERIE[name]
    task = load_task(TASKS / f"task_{name}.toml")
    assert task.model == (MODELS / arm.file).resolve()
    assert list(task.joints) == [j for _, j, _ in arm.names]
    assert (task.program.terms, task.program.n_terms) == ("legendre", "auto")  # the defaults
    assert (task.program.objective, task.dynamics) == ("effort", "rnea") and 1.0 <= task.program.T <= 2.0
    assert not any(task.qd0) and not any(task.qdT)
    q0, qT = np.array(task.q0), np.array(task.qT)
    lo, hi = arm.range_[:, 0] / DEG, arm.range_[:, 1] / DEG
    for q in (q0, qT):
        assert np.all((lo + 5.0 < q) & (q < hi - 5.0))
    assert np.all(np.abs(qT - q0) >= 5.0)  # every joint moves
    assert np.max(np.abs(qT - q0)) >= 60.0  # a swing: the base turns
    # the task's narrower ranges (the servos' set-point margin, README) lie inside the model's
    raw = tomllib.loads((TASKS / f"task_{name}.toml").read_text())
    for joint, (a, b) in raw["limits"]["position"].items():
        j = [jj for _, jj, _ in arm.names].index(joint)
        assert lo[j] + 4.0 <= a < b <= hi[j] - 4.0
        assert a < min(q0[j], qT[j]) and max(q0[j], qT[j]) < b


# --- the PUMA 560's electrical drive data and the task that uses them --------------------------
_PUMA_KT = np.array([0.228, 0.228, 0.228, 0.0306, 0.0306, 0.0306])  # N m/A: [RVC]; estimates; [PIT]
# R: [PIT]'s motor constant KM = 0.0609 N m/sqrt(W) with its KT; joints 1-3 [MAX]'s KM with Km 0.228
_PIT_KT, _PIT_KM = 3.06e-2, 6.09e-2
_MAX_KM = 0.123 / np.sqrt(0.365)


def test_puma_electrical_drive_data_equal_the_readme():
    m, _ = compiled("puma560")

    def numeric(name):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        assert i >= 0, name
        return m.numeric_data[m.numeric_adr[i] : m.numeric_adr[i] + m.numeric_size[i]]

    assert numeric("drive_torque_constant") == pytest.approx(_PUMA_KT)
    R = numeric("drive_winding_resistance")
    assert R[3:] == pytest.approx((_PIT_KT / _PIT_KM) ** 2, rel=5e-3)  # 0.252 ohm, rounded
    assert R[:3] == pytest.approx((0.228 / _MAX_KM) ** 2, rel=5e-3)  # 1.25 ohm, rounded
    # the copper losses per (motor N m)^2: what the energy sees of Km and R
    assert R / numeric("drive_torque_constant") ** 2 == pytest.approx([24.0] * 3 + [269.0] * 3, rel=5e-3)


@pytest.fixture(scope="module")
def electrical_part(tmp_path_factory):
    from pipeline.thesis.report import electrical
    from pipeline.thesis.report.base import Context

    ctx = Context(experiments={}, out_dir=tmp_path_factory.mktemp("electrical"))
    md, data = electrical.electrical_comparison(ctx)
    return ctx, md, data


def test_the_electrical_task_solves_below_the_energy_of_its_effort_optimum(electrical_part):
    import json

    from pipeline.tasks.experiment import prepare
    from pipeline.thesis.report import electrical

    ctx, md, data = electrical_part
    exp = prepare(electrical.TASK)
    assert exp.spec.objective == "electrical-energy" and not exp.spec.drives.missing()
    assert exp.spec.drives.viscous == pytest.approx(np.zeros(6))  # in the model's damping only
    assert exp.spec.drives.torque_constant == pytest.approx(_PUMA_KT)
    eff, el = (data["rows"][row] for row in electrical.ROWS)
    assert eff["status"] == el["status"] == "converged"
    assert el["electrical_energy"] < eff["electrical_energy"]  # measured 113.66 J against 127.90 J
    assert el["effort"] > eff["effort"]  # and each optimum is the best of the two for its own objective
    for row in (eff, el):
        assert row["copper"] + row["shaft_work"] == pytest.approx(row["electrical_energy"], rel=1e-12)
        assert row["rule_change"] < 1e-8
    assert data["solver_difference"] < 1e-8
    assert "| effort (objective 1) |" in md and "less than the effort optimum's" in md
    assert f"{el['electrical_energy']:,.2f} J" in md
    json.dumps(data)
    assert ctx.programs() == []  # the part's solves stay out of the validation's replay
