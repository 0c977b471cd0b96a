"""The collocation reference: symbolic dynamics against MuJoCo, the scheme's constraints and
order, and its optimum against the Ritz solver's (the truth the Ritz values are judged by)."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np
import pytest
from conftest import MODELS, ROOT, TASKS, random_states

from pipeline.errors import InputError
from pipeline.model.dynamics import MujocoDynamics
from pipeline.model.rnea import arm_functions, torque
from pipeline.model.robot import load_robot
from pipeline.ritz.expansion import Boundary
from pipeline.solvers import collocation, driver, refinement
from pipeline.status import SolveStatus
from pipeline.tasks.experiment import prepare

# A branched arm of hinges and slides: two joints in one body, a welded body, rotated body and
# inertia frames, joint anchors off the body origin, joint references (qpos0 != 0), an oblique
# gravity, and armature, damping and springs with a spring reference.
TREE_XML = """
<mujoco model="tree">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option gravity="0.3 -0.2 -9.81"><flag contact="disable" energy="enable"/></option>
  <worldbody>
    <body name="base" pos="0.1 -0.2 0.3" quat="0.9 0.1 -0.3 0.2">
      <joint name="j1" type="hinge" axis="0.2 0.3 1" pos="0.05 0 0" ref="0.3" damping="0.7"
             armature="0.05" stiffness="2.0" springref="0.4"/>
      <inertial pos="0.1 0.02 -0.03" quat="0.8 0.2 0.1 -0.4" mass="2.0" diaginertia="0.03 0.05 0.07"/>
      <body name="carriage" pos="0.3 0.1 0" euler="0.2 0.5 -0.1">
        <joint name="s1" type="slide" axis="1 0.2 0" ref="0.1" damping="1.5" stiffness="3"/>
        <joint name="j2" type="hinge" axis="0 1 0.1" pos="0.02 0.03 0.01"/>
        <inertial pos="0.05 0 0.1" quat="1 0.3 0 0.2" mass="1.3" diaginertia="0.01 0.02 0.025"/>
        <body name="tip" pos="0.2 0 0.1">
          <joint name="s2" type="slide" axis="0 0 1" armature="0.2"/>
          <inertial pos="0 0.04 0.02" mass="0.7" diaginertia="0.004 0.005 0.006"/>
        </body>
      </body>
      <body name="branch" pos="-0.2 0.1 0.05" quat="0.7 0 0.7 0">
        <joint name="j3" type="hinge" axis="1 0 0" pos="0 0.1 0"/>
        <inertial pos="0.1 0.1 0" quat="0.5 0.5 0.5 0.5" mass="0.9" diaginertia="0.006 0.008 0.011"/>
        <body name="welded" pos="0.2 0 0" euler="0.3 0 0.2">
          <inertial pos="0.05 0 0" mass="0.4" diaginertia="0.001 0.002 0.002"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    path = tmp_path_factory.mktemp("models") / "tree.xml"
    path.write_text(TREE_XML)
    return load_robot(path)


@pytest.fixture(scope="module")
def a_prime():
    return prepare(TASKS / "task_a_prime.toml")


# ---------------------------------------------------------------------------------------------
# Symbolic dynamics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["arm2r", "arm3r", "tree"])
def test_rnea_agrees_with_mj_inverse(name, request):
    robot = request.getfixturevalue(name)
    q, qd, qdd = random_states(robot.n, 2000, seed=5)
    expected = MujocoDynamics(robot).torque(q, qd, qdd)
    assert np.max(np.abs(expected)) > 10  # the states are not trivial
    assert np.max(np.abs(torque(robot, q, qd, qdd) - expected)) < 1e-9


def test_tree_model_exercises_what_it_should(tree):
    m = tree.model
    assert tree.joint_kinds == ("hinge", "slide", "hinge", "slide", "hinge")
    assert np.any(m.body_jntnum > 1) and np.any(m.qpos0 != 0)
    assert np.any(m.dof_damping) and np.any(m.dof_armature) and np.any(m.jnt_stiffness)


def test_energy_matches_mujoco_and_balances_power(tree):
    """E is MuJoCo's kinetic + potential energy; dE/dt = tau . qd - P along any motion."""
    arm = arm_functions(tree)
    n = tree.n
    m = tree.model
    assert m.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    d = mujoco.MjData(m)
    q, qd, qdd = random_states(n, 50, seed=6)
    qs, qds, qdds = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    rate = ca.Function(
        "dE", [qs, qds, qdds], [ca.jtimes(arm.energy(qs, qds), ca.vertcat(qs, qds), ca.vertcat(qds, qdds))]
    )
    tau = torque(tree, q, qd, qdd)
    for k in range(q.shape[1]):
        d.qpos[:], d.qvel[:] = q[:, k], qd[:, k]
        mujoco.mj_forward(m, d)
        assert float(arm.energy(q[:, k], qd[:, k])) == pytest.approx(d.energy.sum(), abs=1e-9)
        power = tau[:, k] @ qd[:, k] - float(arm.dissipation(qd[:, k]))
        assert float(rate(q[:, k], qd[:, k], qdd[:, k])) == pytest.approx(power, abs=1e-8)


def test_joint_ranges_and_contacts_leave_the_dynamics_as_they_are(tmp_path: Path):
    xml = (MODELS / "arm2r.xml").read_text()
    path = tmp_path / "arm.xml"
    # a joint range is a limit, not a force: the dynamics are the arm's own
    path.write_text(xml.replace('<joint name="joint1"/>', '<joint name="joint1" range="-90 90"/>'))
    ranged = load_robot(path)
    # colliding geoms: contacts are switched off when the model is loaded, and the output says so
    path.write_text(xml.replace('contype="0" conaffinity="0"', "").replace('<flag contact="disable"/>', ""))
    colliding = load_robot(path)
    assert any("contacts disabled" in note for note in colliding.notes)
    q, qd, qdd = random_states(2, 20, seed=3)
    reference = torque(load_robot(MODELS / "arm2r.xml"), q, qd, qdd)
    for robot in (ranged, colliding):
        np.testing.assert_allclose(torque(robot, q, qd, qdd), reference, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# The scheme
# ---------------------------------------------------------------------------------------------


def _all_points(r: collocation.CollocationResult, name: str) -> np.ndarray:
    """Node and midpoint values interleaved in time: (n, 2N - 1)."""
    nodes, mids = getattr(r, name), getattr(r, f"{name}_mid")
    out = np.empty((nodes.shape[0], 2 * r.nodes - 1))
    out[:, 0::2], out[:, 1::2] = nodes, mids
    return out


@pytest.mark.parametrize("free_T", [False, True])
@pytest.mark.parametrize("moving_ends", [False, True])
def test_solution_meets_boundary_conditions_defects_and_dynamics(a_prime, free_T, moving_ends):
    spec = replace(a_prime.spec, free_T=free_T)
    if moving_ends:
        b = spec.boundary
        spec = replace(spec, boundary=Boundary(b.q0, b.qT, np.array([0.5, -0.3]), np.array([0.2, 0.4])))
    r = collocation.collocate(spec, a_prime.robot, 30)
    assert r.converged and r.constraint_violation < 1e-9
    b = spec.boundary
    for value, expected in ((r.q[:, 0], b.q0), (r.q[:, -1], b.qT), (r.qd[:, 0], b.qd0), (r.qd[:, -1], b.qdT)):
        assert value == pytest.approx(expected, abs=1e-9)
    # Hermite-Simpson defects, recomputed in physical time from the returned arrays
    h = r.T / (r.nodes - 1)
    for x, xm, f, fm in ((r.q, r.q_mid, r.qd, r.qd_mid), (r.qd, r.qd_mid, r.qdd, r.qdd_mid)):
        simpson = x[:, 1:] - x[:, :-1] - h / 6 * (f[:, :-1] + 4 * fm + f[:, 1:])
        hermite = xm - (x[:, :-1] + x[:, 1:]) / 2 - h / 8 * (f[:, :-1] - f[:, 1:])
        assert np.max(np.abs(simpson)) < 1e-9 and np.max(np.abs(hermite)) < 1e-9
    # the torques are MuJoCo's for the returned states, and the value is their Simpson integral
    dyn = MujocoDynamics(a_prime.robot)
    assert np.max(np.abs(r.tau - dyn.torque(r.q, r.qd, r.qdd))) < 1e-9
    assert np.max(np.abs(r.tau_mid - dyn.torque(r.q_mid, r.qd_mid, r.qdd_mid))) < 1e-9
    w = collocation.simpson_weights(r.nodes)
    tau = _all_points(r, "tau")
    assert r.objective_value == pytest.approx(r.T * float(w @ np.sum(tau**2, axis=0)), rel=1e-12)
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(r.T)


def test_mesh_refinement_converges_at_fourth_order(a_prime):
    results = refinement.refine(a_prime.spec, a_prime.robot, (11, 21, 41, 81))
    assert all(r.converged for r in results)
    conv = refinement.mesh_convergence(results, rtol=1e-5)
    assert conv.converged and conv.relative_change < 1e-5
    assert conv.observed_order == pytest.approx(collocation.SCHEME_ORDER, abs=0.3)
    diffs = np.abs(np.diff([r.objective_value for r in results]))
    assert np.all(diffs[1:] < diffs[:-1] / 10)  # h halves each time: 2^4 = 16 in the limit
    # Richardson from the two finest meshes is much closer to the limit than the finest value
    finer = collocation.collocate(a_prime.spec, a_prime.robot, 161, initial=results[-1])
    assert abs(conv.extrapolated - finer.objective_value) < abs(results[-1].objective_value - finer.objective_value) / 5


def test_mesh_convergence_on_an_exact_power_law():
    def fake(N: int) -> collocation.CollocationResult:
        h = 1.0 / (N - 1)
        r = object.__new__(collocation.CollocationResult)
        r.nodes, r.objective_value, r.status = N, 7.0 + 3e3 * h**4, SolveStatus.CONVERGED
        return r

    conv = refinement.mesh_convergence([fake(N) for N in (50, 100, 200, 400)])
    assert conv.observed_order == pytest.approx(4.0, abs=1e-6)  # round-off in the differences
    assert conv.extrapolated == pytest.approx(7.0, abs=1e-12)
    assert conv.converged and conv.nodes == (50, 100, 200, 400)


# ---------------------------------------------------------------------------------------------
# Against the Ritz solver, and the other problem variants
# ---------------------------------------------------------------------------------------------


def test_collocation_is_not_above_the_ritz_optimum(a_prime):
    coarse = collocation.collocate(a_prime.spec, a_prime.robot, 50)
    r = collocation.collocate(a_prime.spec, a_prime.robot, 100)
    discretisation = abs(r.objective_value - coarse.objective_value)
    ritz = driver.solve(replace(a_prime.spec, n_terms=3), a_prime.dynamics)
    assert ritz.converged
    assert r.objective_value <= ritz.objective_value + discretisation
    # the trigonometric terms are symmetric about T/2 (thesis README, finding 6): well above
    assert r.objective_value < 0.97 * ritz.objective_value
    # a complete family (Eq. 20) closes in on collocation from above
    poly = driver.solve(replace(a_prime.spec, n_terms=6, terms="poly", base="cubic"), a_prime.dynamics)
    assert r.objective_value - discretisation <= poly.objective_value < r.objective_value * 1.001


def test_free_T_finds_a_stationary_time(a_prime):
    spec = replace(a_prime.spec, free_T=True, T_min=0.3, T_max=1.5)
    r = collocation.collocate(spec, a_prime.robot, 40)
    assert r.converged and 0.3 < r.T < 1.5 and pytest.approx(spec.T, abs=1e-3) != r.T
    # the parabola through fixed-T optima at T* - delta, T*, T* + delta has its vertex at T*
    delta = 0.002
    left, right = (
        collocation.collocate(replace(a_prime.spec, T=r.T + s), a_prime.robot, 40).objective_value
        for s in (-delta, delta)
    )
    slope = (right - left) / (2 * delta)
    curvature = (right - 2 * r.objective_value + left) / delta**2
    assert curvature > 0 and abs(slope / curvature) < 1e-4  # seconds, against delta = 2e-3
    assert r.objective_value <= collocation.collocate(a_prime.spec, a_prime.robot, 40).objective_value


def test_peak_objective_is_the_largest_torque(a_prime):
    r = collocation.collocate(replace(a_prime.spec, objective="peak"), a_prime.robot, 40)
    assert r.converged
    peak = float(np.max(np.abs(_all_points(r, "tau"))))
    assert r.objective_value == pytest.approx(peak, rel=1e-8)
    assert np.max(r.peak_torque) == pytest.approx(r.objective_value, rel=1e-8)
    # the minimax motion's peak is below the effort-optimal motion's
    effort = collocation.collocate(a_prime.spec, a_prime.robot, 40)
    assert r.objective_value < 0.95 * np.max(effort.peak_torque)


def test_abs_and_energy_objectives(a_prime):
    abs_r = collocation.collocate(replace(a_prime.spec, objective="abs"), a_prime.robot, 30)
    assert abs_r.converged
    w = collocation.simpson_weights(30)
    simpson = abs_r.T * float(w @ np.sum(np.abs(_all_points(abs_r, "tau")), axis=0))
    assert abs_r.objective_value == pytest.approx(simpson, rel=1e-7)  # the slacks are tight
    energy = collocation.collocate(replace(a_prime.spec, objective="energy"), a_prime.robot, 30)
    assert energy.converged
    # a conservative arm: the value is the change of potential energy, whatever the motion
    m = a_prime.robot.model
    d = mujoco.MjData(m)
    potential = []
    for q in (a_prime.spec.boundary.q0, a_prime.spec.boundary.qT):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        potential.append(-float(m.body_mass @ (d.xipos @ m.opt.gravity)))  # sum of -m g . x_com
    assert energy.objective_value == pytest.approx(potential[1] - potential[0], rel=1e-10)
    # and Simpson's rule on tau . qd of the returned motion agrees to its discretisation error
    work = energy.T * float(w @ np.sum(_all_points(energy, "tau") * _all_points(energy, "qd"), axis=0))
    assert work == pytest.approx(energy.objective_value, rel=1e-4)


# ---------------------------------------------------------------------------------------------
# The API
# ---------------------------------------------------------------------------------------------


def test_solver_is_cached_and_result_is_plain_data(a_prime):
    spec = replace(a_prime.spec, T=0.71)
    first = collocation.collocate(spec, a_prime.robot, 24)
    again = collocation.collocate(spec, a_prime.robot, 24)
    assert again.reused_solver and again.build_seconds == 0.0
    assert again.objective_value == pytest.approx(first.objective_value, rel=1e-12)
    # the same cached NLP serves other boundary conditions of the same arm (task A)
    task_a = prepare(TASKS / "task_a.toml", robot=a_prime.robot)
    other = collocation.collocate(replace(task_a.spec, T=0.71), a_prime.robot, 24)
    assert other.reused_solver and other.q[:, 0] == pytest.approx(task_a.spec.boundary.q0, abs=1e-9)
    collocation.clear_cache()
    rebuilt = collocation.collocate(spec, a_prime.robot, 24)
    assert not rebuilt.reused_solver and rebuilt.build_seconds > 0
    assert rebuilt.objective_value == pytest.approx(first.objective_value, rel=1e-12)
    d = json.loads(json.dumps(first.to_dict()))
    assert {"objective_value", "T", "nodes", "solve_seconds", "converged"} <= set(d)
    assert d["nodes"] == 24 and d["converged"] is True


def test_bad_input_is_refused(a_prime):
    with pytest.raises(InputError, match="at least 2 mesh points"):
        collocation.collocate(a_prime.spec, a_prime.robot, 1)
    with pytest.raises(InputError, match="outside the allowed range"):
        collocation.collocate(replace(a_prime.spec, free_T=True, T_max=0.5), a_prime.robot, 10)


def test_ipopt_prints_nothing_on_stdout():
    # a fresh interpreter, so that IPOPT's first-use banner would show if it were printed
    code = (
        "from dataclasses import replace\n"
        "from pipeline.tasks.experiment import prepare\n"
        "from pipeline.solvers.collocation import collocate\n"
        f"exp = prepare({str(TASKS / 'task_a_prime.toml')!r})\n"
        "for objective in ('effort', 'peak'):\n"
        "    collocate(replace(exp.spec, objective=objective, free_T=True), exp.robot, 12)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout == ""


def _power_law(p: float, c: float, wobble: float = 0.0):
    def fake(N: int) -> collocation.CollocationResult:
        h = 1.0 / (N - 1)
        r = object.__new__(collocation.CollocationResult)
        r.nodes, r.status = N, SolveStatus.CONVERGED
        r.objective_value = 7.0 + c * h**p + wobble * (-1) ** (N.bit_length() % 2)  # alternating signs
        return r

    return [fake(N) for N in (50, 100, 200, 400)]


def test_a_refinement_settles_by_its_error_estimate_where_a_limit_makes_it_first_order():
    """Active limits put kinks in the motion: the values converge at first order, and meshes that
    agree to 1e-5 used to end ``not settled`` (the rule asked for a change below 1e-6). The rule
    now judges the finest value's estimated error, by the order the meshes show: settled where
    that is at most 1e-5, and where not, one clause says by how much."""
    settled = refinement.mesh_convergence(_power_law(1.0, 0.02))  # change 7e-6, error 7e-6 (relative)
    assert settled.converged and settled.observed_order == pytest.approx(1.0, abs=1e-3)
    assert settled.relative_change > refinement.CONVERGENCE_RTOL
    assert settled.settle_estimate == pytest.approx(abs(settled.values[-1] - 7.0), rel=1e-2)  # the true error
    slow = refinement.mesh_convergence(_power_law(1.0, 0.2))  # error 7e-5: not settled, and why
    assert not slow.converged
    why = slow.why_not()
    assert why.startswith("between N = 200 and 400 the value changes by") and "the order the meshes show, 1.00" in why
    assert "above the tolerance 1e-05" in why
    # no order shown (the differences change sign): the first order is assumed, not the scheme's fourth
    odd = refinement.mesh_convergence(_power_law(4.0, 0.0, wobble=1e-4))
    assert odd.observed_order is None and odd.order_used == refinement.SLOWEST_ORDER and not odd.converged
    assert "order 1 assumed" in odd.why_not()
