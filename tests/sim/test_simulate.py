"""Replaying solved motion programs in MuJoCo: Eqs. 8-12 against the simulator, tracking, refusals.

References are independent of the code under test where it matters: the thesis's equations
(pipeline.equations) for the torques MuJoCo applies, hand-derived Lagrange equations for the
prismatic arm, the 2R arm's forward kinematics written out, and the commanded acceleration of
the computed-torque law recomputed from the recorded arrays.
"""

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import MODELS, TASKS, random_states

from pipeline.errors import InputError
from pipeline.model.dynamics import MujocoDynamics
from pipeline.model.robot import load_robot
from pipeline.problem.spec import states as spec_states
from pipeline.sim.actuators import DEFAULT_DT, check_simulatable
from pipeline.sim.judging import DEFAULT_TOLERANCE
from pipeline.sim.simulate import DEFAULT_KD, DEFAULT_KP, SimulationError, simulate
from pipeline.solvers import driver
from pipeline.tasks.bindings import simulate_experiment
from pipeline.tasks.experiment import prepare
from pipeline.thesis.dynamics import analytic_dynamics

THESIS_TASKS = ["task_a", "task_a_prime", "task_cd"]
SETTINGS = {
    "controller",
    "dt",
    "integrator",
    "model_integrator",
    "integrator_overridden",
    "saturated",
    "saturation",
    "integrator_choice",
    "friction",
    "wall_seconds",
    "contacts",
}
FIELDS = {
    "max_torque_error",
    "max_tracking_error",
    "rms_tracking_error",
    "end_position_error",
    "end_velocity_error",
}


@pytest.fixture(scope="module")
def solved():
    """name -> (experiment, converged program result); each task is solved once per module."""
    cache = {}

    def get(name):
        if name not in cache:
            exp = prepare(TASKS / f"{name}.toml")
            result = driver.solve(exp.spec, exp.dynamics)
            assert result.converged
            cache[name] = (exp, result)
        return cache[name]

    return get


def plan_of(result):
    return lambda t: spec_states(result.spec, result.weights, result.T, np.atleast_1d(t))


def commanded_acceleration(res):
    """The computed-torque law's acceleration, from the recorded plan and simulated state."""
    return res.qdd_plan + res.kd[:, None] * (res.qd_plan - res.qd) + res.kp[:, None] * (res.q_plan - res.q)


def edited_model(tmp_path: Path, source: str, old: str, new: str) -> Path:
    text = (MODELS / source).read_text()
    assert old in text
    path = tmp_path / source
    path.write_text(text.replace(old, new))
    return path


# ---------------------------------------------------------------------------------------------
# The thesis's tasks
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", THESIS_TASKS)
def test_feedforward_torques_are_eqs_8_12(solved, name):
    exp, r = solved(name)
    res = simulate_experiment(exp, r, "feedforward")
    assert res.analytic_name.startswith("analytic Eqs.")
    # the torque MuJoCo applied (qfrc_actuator, from mj_inverse) against the equations as printed,
    # evaluated here on the plan at the times the controller read it
    z = spec_states(r.spec, r.weights, r.T, res.t_torque)
    tau_eq = exp.dynamics.torque(z[0], z[1], z[2])
    assert np.max(np.abs(tau_eq)) > 10  # not a trivial motion
    assert np.max(np.abs(res.tau - tau_eq)) <= 1e-6
    assert np.all(res.max_torque_error <= 1e-6)
    # and the open-loop replay of those torques follows the plan (measured 2e-6 rad at most)
    assert np.all(res.max_tracking_error <= 1e-5)
    assert np.all(res.end_position_error <= 1e-5)


@pytest.mark.parametrize("name", THESIS_TASKS)
def test_computed_torque_tracks_the_plan(solved, name):
    exp, r = solved(name)
    res = simulate_experiment(exp, r, "computed-torque")
    assert res.dt == pytest.approx(DEFAULT_DT, rel=1e-2)
    assert np.all(res.max_tracking_error <= 1e-4)
    assert np.all(res.rms_tracking_error <= res.max_tracking_error)
    assert np.all(res.end_position_error <= 1e-4)
    assert np.all(res.end_velocity_error <= 1e-3)
    # MuJoCo's acceleration is exactly the commanded one: M, bias and passive forces were right
    a = commanded_acceleration(res)
    assert np.max(np.abs(res.qdd - a)) <= 1e-9 * np.max(np.abs(a))
    np.testing.assert_array_equal(res.kp, np.full(exp.robot.n, DEFAULT_KP))
    np.testing.assert_array_equal(res.kd, np.full(exp.robot.n, DEFAULT_KD))


def test_feedforward_drift_is_second_order_in_the_time_step(solved):
    exp, r = solved("task_a_prime")
    drift = []
    for dt in (2e-3, 1e-3, 5e-4):
        res = simulate_experiment(exp, r, "feedforward", dt=dt)
        assert res.dt == pytest.approx(r.T / math.ceil(r.T / dt))
        drift.append(float(np.max(res.max_tracking_error)))
    assert all(math.isfinite(e) and e > 0 for e in drift)  # reported, not hidden
    orders = np.log2(np.array(drift[:-1]) / np.array(drift[1:]))
    # the torque is held at the step midpoint: order 2 (a step's start or end would give 1)
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def test_results_are_plain_data(solved):
    exp, r = solved("task_a")
    res = simulate_experiment(exp, r, "computed-torque", dt=1e-3)
    d = res.to_dict()
    assert set(d) == FIELDS | SETTINGS
    assert d["controller"] == "computed-torque" and d["dt"] == pytest.approx(r.T / 450)
    assert d["integrator"] == d["model_integrator"] == "rk4" and not d["integrator_overridden"]
    assert d["saturated"] is False and d["saturation"] == []
    assert d["friction"] is None and d["integrator_choice"]["integrator"] == "rk4" and d["wall_seconds"] > 0
    assert d["contacts"] is None  # no obstacles: no contacts looked for
    assert d["integrator_choice"]["reason"].startswith("chosen from the model")  # no damping: rk4
    for key in FIELDS:
        assert len(d[key]) == 2 and all(isinstance(x, float) for x in d[key])
    assert json.loads(json.dumps(d)) == d

    traj = res.to_trajectory(exp.robot)
    N = len(res.t)
    assert traj.name == "simulation" and traj.joint_names == ("joint1", "joint2")
    assert traj.t[0] == 0 and traj.t[-1] == pytest.approx(r.T)
    for a in (traj.q, traj.qd, traj.qdd, traj.tau, traj.tau_analytic):
        assert a.shape == (2, N)
    # the end effector along the simulated angles, by the 2R arm's kinematics (a1 = a2 = 0.6096 m)
    t1, t12 = traj.q[0], traj.q[0] + traj.q[1]
    x = 0.6096 * (np.cos(t1) + np.cos(t12))
    z = 0.6096 * (np.sin(t1) + np.sin(t12))
    np.testing.assert_allclose(traj.ee, np.stack([x, np.zeros(N), z]), atol=1e-12)


def test_a_plan_of_one_time_at_a_time_gives_the_same_simulation(arm2r):
    """The appendix's half-cosine base, written once for scalars (math) and once vectorised."""
    T, q0, qT = 0.5, (1.2, 3.7), (0.8, 5.5)

    def scalar(t: float):
        c, s = math.cos(math.pi * t / T), math.sin(math.pi * t / T)
        w = math.pi / T
        return (
            [a + (b - a) / 2 * (1 - c) for a, b in zip(q0, qT, strict=True)],
            [(b - a) / 2 * w * s for a, b in zip(q0, qT, strict=True)],
            [(b - a) / 2 * w**2 * c for a, b in zip(q0, qT, strict=True)],
        )

    def vectorised(t):
        a, b, w = np.array(q0)[:, None], np.array(qT)[:, None], np.pi / T
        c, s = np.cos(w * t), np.sin(w * t)
        return a + (b - a) / 2 * (1 - c), (b - a) / 2 * w * s, (b - a) / 2 * w**2 * c

    for controller in ("feedforward", "computed-torque"):
        a = simulate(arm2r, vectorised, T, controller, dt=2e-3)
        b = simulate(arm2r, scalar, T, controller, dt=2e-3)
        np.testing.assert_allclose(a.q_plan, b.q_plan, rtol=0, atol=1e-14)
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.tau, b.tau, rtol=1e-12, atol=1e-9)


def test_actuators_listed_in_another_order_drive_the_same_joints(tmp_path, solved):
    exp, r = solved("task_a")
    motors = '<motor name="joint1" joint="joint1"/>\n    <motor name="joint2" joint="joint2"/>'
    swapped = '<motor name="joint2" joint="joint2"/>\n    <motor name="joint1" joint="joint1"/>'
    robot = load_robot(edited_model(tmp_path, "arm2r.xml", motors, swapped))
    for controller in ("feedforward", "computed-torque"):
        a = simulate_experiment(exp, r, controller, dt=2e-3)
        b = simulate(robot, plan_of(r), r.T, controller, dt=2e-3, analytic=exp.dynamics)
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.tau, b.tau)


def test_passive_forces_are_compensated(tmp_path, solved):
    """Joint springs and dampers: computed torque must subtract qfrc_passive to track."""
    _, r = solved("task_a")
    path = edited_model(tmp_path, "arm2r.xml", 'damping="0"', 'damping="5" stiffness="40"')
    robot = load_robot(path)
    assert np.all(robot.model.dof_damping == 5)
    res = simulate(robot, plan_of(r), r.T, "computed-torque")
    assert np.all(res.max_tracking_error <= 1e-4)
    a = commanded_acceleration(res)
    assert np.max(np.abs(res.qdd - a)) <= 1e-9 * np.max(np.abs(a))
    # mj_inverse includes the passive forces too, so the open-loop replay follows as well
    assert np.all(simulate(robot, plan_of(r), r.T, "feedforward").max_tracking_error <= 1e-5)


# ---------------------------------------------------------------------------------------------
# The prismatic arm
# ---------------------------------------------------------------------------------------------


def rp_lagrange(robot, q, qd, qdd):
    """Lagrange's equations of models/arm_rp.xml (written in its header), parameters compiled."""
    m = robot.model
    for b in (1, 2):
        np.testing.assert_array_equal(m.body_iquat[b], [1, 0, 0, 0])  # inertia axes = body axes
    m1, m2 = m.body_mass[1], m.body_mass[2]
    l1, c2, a = m.body_ipos[1][0], m.body_ipos[2][0], m.body_pos[2][0]
    I1, I2 = m.body_inertia[1][1], m.body_inertia[2][1]  # about the hinge axis y
    g = -m.opt.gravity[2]
    th, r = q
    thd, rd = qd
    thdd, rdd = qdd
    rho = a + r + c2
    tau1 = (I1 + m1 * l1**2 + I2 + m2 * rho**2) * thdd + 2 * m2 * rho * rd * thd
    tau1 = tau1 + g * (m1 * l1 + m2 * rho) * np.cos(th)
    f2 = m2 * rdd - m2 * rho * thd**2 + m2 * g * np.sin(th)
    return np.stack([tau1, f2])


def test_prismatic_model_matches_its_lagrange_equations():
    robot = load_robot(MODELS / "arm_rp.xml")
    assert robot.joint_kinds == ("hinge", "slide")
    q, qd, qdd = random_states(2, 500, seed=4)
    q[1] = q[1] / 4  # slide positions of a few tenths of a metre
    ref = rp_lagrange(robot, q, qd, qdd)
    assert np.max(np.abs(MujocoDynamics(robot).torque(q, qd, qdd) - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_prismatic_arm_solves_simulates_and_validates(solved):
    exp, r = solved("task_rp")
    assert exp.robot.joint_kinds == ("hinge", "slide")
    assert exp.dynamics.name == "mujoco"
    np.testing.assert_allclose(exp.spec.boundary.q0, [-math.pi / 6, 0.05])  # degrees; metres as given
    ff = simulate_experiment(exp, r, "feedforward")
    assert ff.analytic_name == "mujoco"
    z = spec_states(r.spec, r.weights, r.T, ff.t_torque)
    ref = rp_lagrange(exp.robot, z[0], z[1], z[2])
    assert np.max(np.abs(ref)) > 5
    assert np.max(np.abs(ff.tau - ref)) <= 1e-9 * np.max(np.abs(ref))
    assert np.all(ff.max_tracking_error <= 1e-5)
    ct = simulate_experiment(exp, r, "computed-torque")
    assert np.all(ct.max_tracking_error <= 1e-4)  # rad and m
    assert np.all(ct.end_position_error <= 1e-4)
    traj = ct.to_trajectory(exp.robot)
    # the tip is c2 + 0.25 = 0.5 m beyond link 2's frame, a + r from joint 1
    reach = np.linalg.norm(traj.ee[[0, 2]], axis=0)
    np.testing.assert_allclose(reach, 0.1 + traj.q[1] + 0.5, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Scenes
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("arm", ["arm2r", "arm3r"])
def test_scene_adds_a_floor_and_a_light_and_keeps_the_dynamics(arm):
    bare = load_robot(MODELS / f"{arm}.xml")
    scene = load_robot(MODELS / f"scene_{arm}.xml")
    check_simulatable(scene)
    analytic_dynamics(scene)  # the thesis's equations still describe it
    m = scene.model
    assert m.nlight >= 1 and scene.joint_names == bare.joint_names
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert floor >= 0 and m.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
    q, qd, qdd = random_states(bare.n, 50, seed=5)
    np.testing.assert_array_equal(MujocoDynamics(scene).torque(q, qd, qdd), MujocoDynamics(bare).torque(q, qd, qdd))
    z_floor = m.geom_pos[floor][2]
    if arm == "arm2r":  # joint 1 at the origin; the floor is below the whole reach
        assert z_floor == pytest.approx(-1.3) and z_floor < -(0.6096 + 0.6096)
    else:
        assert z_floor == 0


# ---------------------------------------------------------------------------------------------
# Refusals
# ---------------------------------------------------------------------------------------------

MOTOR2 = '<motor name="joint2" joint="joint2"/>'


def test_an_underactuated_arm_is_refused(tmp_path, solved):
    path = edited_model(tmp_path, "arm2r.xml", MOTOR2, "")
    robot = load_robot(path)
    with pytest.raises(
        InputError, match=r"arm2r\.xml: 1 independent actuator\(s\) for 2 joints \(nothing drives joint2\)"
    ) as exc:
        check_simulatable(robot)
    assert "\n" not in str(exc.value)
    _, r = solved("task_a")
    with pytest.raises(InputError, match="underactuated"):
        simulate(robot, plan_of(r), r.T)
    # two actuators on one joint leave the other one undriven too
    robot = load_robot(edited_model(tmp_path, "arm2r.xml", MOTOR2, '<motor name="joint2" joint="joint1"/>'))
    with pytest.raises(InputError, match="nothing drives joint2"):
        check_simulatable(robot)


@pytest.mark.parametrize(
    ("actuator", "message"),
    [
        ('<general name="joint2" joint="joint2" dyntype="filter" dynprm="0.05"/>', "activation dynamics"),
        ('<motor name="joint2" joint="joint2" delay="0.002" nsample="4"/>', "delays its control"),
        ('<general name="joint2" joint="joint2" gainprm="0"/>', "zero gain"),
    ],
)
def test_actuators_the_replay_cannot_drive_are_refused(tmp_path, actuator, message):
    robot = load_robot(edited_model(tmp_path, "arm2r.xml", MOTOR2, actuator))
    with pytest.raises(InputError, match=message) as exc:
        check_simulatable(robot)
    assert str(robot.path) in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "actuator",
    [
        '<motor name="joint2" joint="joint2" gear="2.5"/>',
        '<position name="joint2" joint="joint2" kp="3000" kv="40"/>',
        '<velocity name="joint2" joint="joint2" kv="500"/>',
        '<general name="joint2" joint="joint2" gainprm="4" biasprm="1 -2 -3" biastype="affine"/>',
    ],
)
def test_the_models_own_actuators_produce_the_plan(tmp_path, solved, actuator):
    """Gears, servos and affine actuators get the control that produces the planned joint force:
    the force asked for equals the plan's inverse dynamics, and the arm follows the plan as well
    as with ideal motors where the force does not depend on the state; a servo's moves within a
    step, and the replay (implicitfast at the default step, chosen from the servo's kv: not a step
    cut to resolve it) tracks within the stated computed-torque tolerance (measured 1.0e-4 and
    3.3e-4 rad for kp 3000 / kv 40 and kv 500)."""
    exp, r = solved("task_a")
    robot = load_robot(edited_model(tmp_path, "arm2r.xml", MOTOR2, actuator))
    ideal = simulate(exp.robot, plan_of(r), r.T, "computed-torque")
    for controller in ("feedforward", "computed-torque"):
        res = simulate(robot, plan_of(r), r.T, controller)
        assert res.saturation == []
        if controller == "feedforward":
            assert np.all(res.max_torque_error <= 1e-6)
        else:
            assert np.all(res.max_tracking_error <= DEFAULT_TOLERANCE["computed-torque"])
            if "position" not in actuator and "velocity" not in actuator:
                assert np.max(res.max_tracking_error) <= 3 * np.max(ideal.max_tracking_error) + 1e-6
    # what MuJoCo applied at the samples: the motor's force is exactly the asked one
    if "motor" in actuator:
        np.testing.assert_allclose(res.tau_actuator, res.tau, atol=1e-9)


def test_saturation_is_reported_not_clipped_silently(tmp_path, solved):
    _, r = solved("task_a")  # joint 2 needs up to about 60 N m in this motion
    peak = float(np.max(np.abs(r.torques(np.linspace(0, r.T, 400))[1])))
    limited = f'<motor name="joint2" joint="joint2" ctrlrange="-{0.5 * peak:g} {0.5 * peak:g}"/>'
    robot = load_robot(edited_model(tmp_path, "arm2r.xml", MOTOR2, limited))
    res = simulate(robot, plan_of(r), r.T, "feedforward")
    assert [e.actuator for e in res.saturation] == ["joint2"] and res.saturation[0].limit == "ctrlrange"
    e = res.saturation[0]
    assert e.worst_excess == pytest.approx(0.5 * peak, rel=0.05) and 0 <= e.first_time <= e.worst_time <= r.T
    assert e.steps > 0 and res.to_dict()["saturated"] is True
    assert np.max(res.max_tracking_error) > 1e-2  # MuJoCo clipped it: the arm falls behind


def test_the_replay_runs_rk4_whatever_the_model_says_and_says_so(tmp_path, solved):
    _, r = solved("task_a")
    robot = load_robot(edited_model(tmp_path, "arm2r.xml", 'integrator="RK4"', 'integrator="Euler"'))
    res = simulate(robot, plan_of(r), r.T, "computed-torque")
    assert (res.integrator, res.model_integrator, res.integrator_overridden) == ("rk4", "euler", True)
    own = simulate(robot, plan_of(r), r.T, "computed-torque", integrator="model")
    assert own.integrator == "euler" and not own.integrator_overridden
    assert np.all(res.max_tracking_error <= 1e-4)
    assert robot.model.opt.integrator == int(mujoco.mjtIntegrator.mjINT_EULER)  # restored


def test_a_task_whose_joints_do_not_match_the_model_is_refused(tmp_path):
    text = (TASKS / "task_a.toml").read_text()
    text = text.replace('model = "../models/arm2r.xml"', f'model = "{MODELS / "arm2r.xml"}"')
    text = text.replace('dynamics = "analytic"', 'dynamics = "analytic"\njoints = ["joint2", "joint1"]')
    task = tmp_path / "swapped.toml"
    task.write_text(text)
    with pytest.raises(InputError, match=r"swapped\.toml: joints: .* does not match the joints"):
        prepare(task)


@pytest.mark.parametrize("joint", ["free", "ball"])
def test_free_and_ball_joints_are_refused(tmp_path, joint):
    path = tmp_path / f"{joint}.xml"
    path.write_text(
        f'<mujoco><worldbody><body><joint name="j" type="{joint}"/>'
        '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(InputError, match=f"'j' is a {joint} joint"):
        load_robot(path)


def test_absurd_gains_diverge_with_time_and_joint_named(solved):
    exp, r = solved("task_a")
    with pytest.raises(SimulationError) as exc:
        simulate_experiment(exp, r, "computed-torque", kp=1e12, kd=0.0)
    message = str(exc.value)
    assert isinstance(exc.value, InputError) and "\n" not in message
    assert "diverged at t = 0.00" in message and "joint 'joint" in message


def test_a_time_step_too_long_for_the_gains_diverges(solved):
    """Caught by MuJoCo (a velocity beyond 1e10), reported as the same one-line error."""
    exp, r = solved("task_a")
    with pytest.raises(SimulationError, match=r"diverged at t = [0-9.]+ s: joint 'joint1' velocity"):
        simulate_experiment(exp, r, "computed-torque", dt=0.05)
    assert exp.robot.model.opt.timestep == 0.0005  # the model's own step is restored
    res = simulate_experiment(exp, r, "computed-torque")  # and the arm is usable again
    assert np.all(res.max_tracking_error <= 1e-4)


def test_a_plan_that_is_not_finite_is_refused(solved):
    exp, r = solved("task_a")

    def broken(t):
        z = plan_of(r)(t)
        z[0, 1, np.atleast_1d(t) > 0.2] = np.nan
        return z

    with pytest.raises(InputError, match=r"not finite at t = 0\.20\d* s, joint 'joint2'"):
        simulate(exp.robot, broken, r.T)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": "pid"}, "unknown controller"),
        ({"dt": 0.0}, "dt: expected a positive number"),
        ({"controller": "computed-torque", "kp": -1.0}, "kp: expected a finite gain"),
        ({"controller": "computed-torque", "kd": [1.0, 2.0, 3.0]}, "kd: expected a finite gain"),
    ],
)
def test_bad_settings_are_refused(solved, kwargs, message):
    exp, r = solved("task_a")
    with pytest.raises(InputError, match=message):
        simulate(exp.robot, plan_of(r), r.T, **kwargs)
