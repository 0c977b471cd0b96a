"""Eqs. 8-9 and 10-12 against MuJoCo's inverse dynamics, and the derivatives the solver uses."""

from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, random_states

from pipeline.errors import InputError
from pipeline.model.dynamics import MujocoDynamics
from pipeline.model.robot import load_robot
from pipeline.thesis.dynamics import analytic_dynamics


@pytest.mark.parametrize("name", ["arm2r", "arm3r"])
def test_analytic_equations_agree_with_mj_inverse(name, request):
    robot = request.getfixturevalue(name)
    q, qd, qdd = random_states(robot.n, 2000, seed=1)
    tau_a = analytic_dynamics(robot, check=False).torque(q, qd, qdd)
    tau_m = MujocoDynamics(robot).torque(q, qd, qdd)
    assert np.max(np.abs(tau_m)) > 10  # the states are not trivial
    assert np.max(np.abs(tau_a - tau_m)) < 1e-9


@pytest.mark.parametrize("name", ["arm2r", "arm3r"])
def test_complex_step_jacobian_matches_mujoco_differences(name, request):
    robot = request.getfixturevalue(name)
    q, qd, qdd = random_states(robot.n, 20, seed=2)
    _, Da = analytic_dynamics(robot).jacobian(q, qd, qdd)
    _, Dm = MujocoDynamics(robot).jacobian(q, qd, qdd)
    assert np.max(np.abs(Da - Dm)) < 1e-6 * np.max(np.abs(Da))
    # d tau / d qdd is the mass matrix: symmetric
    M = Da[:, 2]  # (n, n, N)
    assert np.max(np.abs(M - M.transpose(1, 0, 2))) < 1e-10


def test_second_derivatives_match_differences_of_the_jacobian(arm3r):
    dyn = analytic_dynamics(arm3r)
    q, qd, qdd = random_states(3, 5, seed=3)
    _, _, H = dyn.hessian(q, qd, qdd)
    h = 1e-6
    for order in range(3):
        for j in range(3):
            z = [q.copy(), qd.copy(), qdd.copy()]
            zm = [q.copy(), qd.copy(), qdd.copy()]
            z[order][j] += h
            zm[order][j] -= h
            fd = (dyn.jacobian(*z)[1] - dyn.jacobian(*zm)[1]) / (2 * h)
            assert np.max(np.abs(H[:, :, :, order, j] - fd)) < 1e-5 * (1 + np.max(np.abs(fd)))


def test_analytic_dynamics_refuse_a_model_they_do_not_describe(tmp_path: Path):
    # the 2R arm with joint damping: Eqs. 8-9 no longer give the torques
    xml = (MODELS / "arm2r.xml").read_text().replace('damping="0"', 'damping="0.5"')
    path = tmp_path / "damped.xml"
    path.write_text(xml)
    robot = load_robot(path)
    with pytest.raises(InputError, match="do not describe this model"):
        analytic_dynamics(robot)
    # MuJoCo's inverse dynamics include the damping: tau changes by 0.5 qd exactly
    q, qd, qdd = random_states(2, 10, seed=4)
    plain = MujocoDynamics(load_robot(MODELS / "arm2r.xml")).torque(q, qd, qdd)
    assert np.allclose(MujocoDynamics(robot).torque(q, qd, qdd) - plain, 0.5 * qd, atol=1e-9)


def test_models_with_free_or_ball_joints_are_refused(tmp_path: Path):
    path = tmp_path / "free.xml"
    path.write_text("<mujoco><worldbody><body><freejoint name='f'/><geom size='.1'/></body></worldbody></mujoco>")
    with pytest.raises(InputError, match="'f' is a free joint"):
        load_robot(path)
    path.write_text(
        "<mujoco><worldbody><body><joint name='b' type='ball'/><geom size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(InputError, match="'b' is a ball joint"):
        load_robot(path)


@pytest.mark.parametrize("name", ["arm2r", "arm3r"])
def test_compiled_kernels_equal_the_numpy_reference(name, request):
    # the solver's kernels (CasADi AD of Eqs. 8-12, built to C) against complex-step NumPy
    from pipeline.model.kernels import Kernels, _compiler

    robot = request.getfixturevalue(name)
    dyn = analytic_dynamics(robot)
    q, qd, qdd = random_states(robot.n, 40, seed=7)
    lam = np.random.default_rng(8).normal(size=(robot.n, 40))
    tau_ref, D_ref = dyn.reference_jacobian(q, qd, qdd)
    _, _, H = dyn.hessian(q, qd, qdd)
    S_ref = np.einsum("ik,idlemk->dlemk", lam, H)
    vm = Kernels("test-vm", robot.n, lambda a, b, c: dyn.fn(dyn.params, a, b, c), compile_c=False)
    # compiled where the machine has a C compiler, CasADi's virtual machine otherwise
    assert dyn.kernels.backend == ("c" if _compiler() else "casadi-vm")
    for k in (dyn.kernels, vm):
        tau, D = k.jacobian(q, qd, qdd)
        assert np.max(np.abs(k.torque(q, qd, qdd) - tau_ref)) < 1e-9
        assert np.max(np.abs(tau - tau_ref)) < 1e-9
        assert np.max(np.abs(D - D_ref)) < 1e-8
        S = k.curvature(q, qd, qdd, lam)
        assert np.max(np.abs(S - S_ref)) < 1e-6 * np.max(np.abs(S_ref))  # the reference differences


LUMPED = """<mujoco model="lumped">
  <option><flag contact="disable"/></option>
  <worldbody>
    <body name="pedestal" pos="0 0 0.1">
      <inertial pos="0 0 0.05" mass="3" diaginertia="0.01 0.01 0.01"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="j1" axis="0 0 1"/>
        <inertial pos="0.1 0 0" mass="2" diaginertia="0.01 0.02 0.02"/>
        <body name="flange" pos="0.3 0 0" euler="0.3 0.2 0.1" gravcomp="0.5">
          <inertial pos="0.02 0.01 0" quat="0.9 0.1 0.3 0.2" mass="0.4" diaginertia="0.001 0.002 0.0025"/>
          <body name="forearm" pos="0.05 0 0">
            <joint name="j2" axis="0 1 0"/>
            <inertial pos="0.15 0 0" mass="1" diaginertia="0.005 0.01 0.01"/>
            <body name="sensor" pos="0.3 0 0" euler="0 0.5 0">
              <inertial pos="0 0 0.02" mass="0.3" diaginertia="0.0004 0.0004 0.0002"/>
              <body name="tool" pos="0 0 0.05" quat="0.8 0 0.6 0" gravcomp="1">
                <inertial pos="0.03 0 0.01" mass="0.5" diaginertia="0.001 0.003 0.003"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_static_bodies_merged_into_their_carrier_keep_mj_inverse_and_the_energy(tmp_path: Path):
    """A sensor and a tool welded to the last link (the tool gravity-compensated, the sensor
    not), a compensated flange with a moving body below it, a pedestal on the world: merging
    the static bodies into the moving one that carries them (model/rnea.py) changes neither the
    torques (MuJoCo's mj_inverse) nor the energy (0.5 qd'M qd and each body's uncompensated
    weight at its centre of mass, from MuJoCo's own kinematics)."""
    import mujoco

    from pipeline.model import rnea

    path = tmp_path / "lumped.xml"
    path.write_text(LUMPED)
    robot = load_robot(path)
    m = robot.model
    merged, masses = rnea._lumped_bodies(m)
    name = {b: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)}
    assert {name[b]: name[h] for b, h in merged.items()} == {"sensor": "forearm", "tool": "forearm"}
    assert masses[list(name.values()).index("forearm")].mass == pytest.approx(1.8)
    f = rnea.build_arm_functions(robot)
    d = mujoco.MjData(m)
    for q, qd, qdd in zip(*(x.T for x in random_states(m.nv, 20, seed=3)), strict=True):
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        assert np.asarray(f.inverse_dynamics(q, qd, qdd)).ravel() == pytest.approx(d.qfrc_inverse, abs=1e-10)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        weight = m.body_mass * (1.0 - m.body_gravcomp)
        potential = -float(np.sum(weight * (d.xipos @ m.opt.gravity)))
        assert float(f.energy(q, qd)) == pytest.approx(0.5 * qd @ M @ qd + potential, abs=1e-10)
