"""Every task file and every model file of the repository through the same generic properties,
one property per test (as dm_control's domains test does for its suite): a task loads, solves to
``converged``, meets its boundary conditions exactly, replays in MuJoCo with feedforward torques
that equal the model's inverse dynamics and computed-torque tracking within a stated bound,
writes logs that read back, and gives the same numbers twice; a model loads (or is refused in
one line) and its compiled dynamics equal ``mj_inverse``."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA, MODELS, ROOT, random_states

from pipeline.errors import InputError
from pipeline.io.outputs import write_experiment_files
from pipeline.model.dynamics import MujocoDynamics, make_dynamics
from pipeline.model.robot import load_robot
from pipeline.sim.simulate import DEFAULT_KP
from pipeline.solvers import driver
from pipeline.tasks.bindings import simulate_experiment
from pipeline.tasks.experiment import prepare
from pipeline.trajectory import from_program

ALL_TASK_FILES = sorted((ROOT / "tasks").glob("*.toml")) + sorted(DATA.glob("task_*.toml"))
# a work cycle is several motions (tests/tasks/test_cycle.py, and the gallery cycle's own test)
CYCLE_FILES = [p for p in ALL_TASK_FILES if "[[stations]]" in p.read_text()]
TASK_FILES = [p for p in ALL_TASK_FILES if p not in CYCLE_FILES]
MODEL_FILES = sorted(p for p in [*MODELS.glob("*.xml"), *DATA.glob("*.xml")] if not p.name.startswith("scene_"))
# Stated bounds of a replay at the default step h: the feedforward torques are the task's dynamics
# of the plan, so they equal MuJoCo's to round-off relative to the torques' size; computed-torque
# tracking errs by what holding the torque over a step leaves, about (h/2) max|jerk| / Kp
# (measured: 0.2 to 1.5 times that on every task), so it stays within twice that; on a model with
# dry friction the controller's smooth Coulomb torque differs from MuJoCo's friction loss (by up to
# 2 f_c near rest, see pipeline.sim.judging), which a PD loop leaves as an error of at most
# |M^-1| |torque difference| / Kp (measured on the FR3: 3.7e-4 rad against 6.6e-3)
FEEDFORWARD_RTOL = 1e-6
TRACKING_FACTOR = 2.0
DYNAMICS_RTOL = 1e-9  # compiled RNEA against mj_inverse on random states, relative to the largest torque


@functools.cache
def _solved(path: Path):
    exp = prepare(path)
    return exp, driver.solve(exp.spec, exp.dynamics)


@functools.cache
def _replayed(path: Path, controller: str):
    exp, r = _solved(path)
    return simulate_experiment(exp, r, controller)


@pytest.mark.parametrize("path", CYCLE_FILES, ids=lambda p: p.name)
def test_a_cycle_loads_with_every_motion(path):
    from pipeline.tasks.cycle import prepare_cycle

    cycle = prepare_cycle(path)
    assert cycle.legs and all(leg.experiment.spec.boundary.n == leg.experiment.robot.n for leg in cycle.legs)


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_task_loads(path):
    exp = prepare(path)
    assert exp.spec.boundary.n == exp.robot.n == len(exp.robot.joint_names)


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_task_solves_to_converged(path):
    _exp, r = _solved(path)
    assert r.converged, f"{path.name}: {r.status.value} {r.message}"
    assert np.all(np.isfinite(r.weights)) and np.isfinite(r.objective_value)


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_task_meets_its_boundary_conditions(path):
    exp, r = _solved(path)
    z = r.states(np.array([0.0, r.T]))
    b = exp.spec.boundary
    np.testing.assert_allclose(z[0][:, 0], b.q0, atol=1e-12)
    np.testing.assert_allclose(z[0][:, 1], b.qT, atol=1e-10)
    np.testing.assert_allclose(z[1][:, 0], b.qd0, atol=1e-12)
    np.testing.assert_allclose(z[1][:, 1], b.qdT, atol=1e-10)


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_tasks_feedforward_torques_are_mujocos_inverse_dynamics(path):
    ff = _replayed(path, "feedforward")
    assert np.all(ff.max_torque_error <= FEEDFORWARD_RTOL * (1.0 + np.max(np.abs(ff.tau))))


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_task_tracks_within_the_stated_bound(path):
    _exp, r = _solved(path)
    ct = _replayed(path, "computed-torque")
    assert np.all(np.isfinite(ct.q))
    t = np.linspace(0.0, r.T, 20001)
    jerk = np.max(np.abs(np.diff(r.accelerations(t), axis=1) / np.diff(t)))
    bound = TRACKING_FACTOR * (ct.dt / 2.0) * jerk / DEFAULT_KP + 1e-9
    if ct.friction is not None:
        difference = np.linalg.norm(ct.friction.max_difference)
        bound += _largest_inverse_inertia(_exp.robot, ct.q_plan) * difference / DEFAULT_KP
    assert np.max(ct.max_tracking_error) <= bound, f"{path.name}: {np.max(ct.max_tracking_error):.3g} > {bound:.3g}"


def _largest_inverse_inertia(robot, q_plan: np.ndarray) -> float:
    """The largest eigenvalue of ``M(q)^-1`` over every 50th planned configuration."""
    import mujoco

    m = robot.model
    d = mujoco.MjData(m)
    M = np.zeros((m.nv, m.nv))
    worst = 0.0
    for q in q_plan.T[::50]:
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fullM(m, d, M)
        worst = max(worst, 1.0 / np.linalg.eigvalsh(M)[0])
    return worst


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_task_is_deterministic(path):
    exp, first = _solved(path)
    again = driver.solve(prepare(path).spec, exp.dynamics)
    np.testing.assert_array_equal(again.weights, first.weights)
    assert again.objective_value == first.objective_value and again.T == first.T


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_tasks_logs_write_and_read_back(path, tmp_path):
    exp, r = _solved(path)
    ct = _replayed(path, "computed-torque")
    plan = from_program("optimal", exp.robot, r, 101)
    files = write_experiment_files(
        tmp_path, path.stem, exp.robot, [plan, ct.to_trajectory(exp.robot)], {"task": str(path)}
    )
    assert {".mcap", ".rrd", ".png"} <= {p.suffix for p in files}
    from mcap.reader import make_reader

    with open(tmp_path / f"{path.stem}.mcap", "rb") as f:
        topics = {channel.topic for _, channel, _ in make_reader(f).iter_messages()}
    assert "/optimal/joint_states" in topics and "/simulation/joint_states" in topics
    rerun = Path(sys.executable).with_name("rerun")
    proc = subprocess.run([str(rerun), "rrd", "verify", str(tmp_path / f"{path.stem}.rrd")], capture_output=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda p: p.name)
def test_a_rest_to_rest_export_starts_and_ends_at_rest(path, tmp_path):
    """Without a thesis base (cubic, half-cosine: their accelerations at the ends are free) a
    motion from rest to rest starts and ends with zero velocity and zero acceleration, on the
    exported file itself (what a controller reads)."""
    import csv

    from pipeline.io.export import export_program

    exp, r = _solved(path)
    b = exp.spec.boundary
    if exp.spec.base != "quintic" or np.any(b.qd0) or np.any(b.qdT) or b.accelerations_given:
        pytest.skip(f"base {exp.spec.base}, or not from rest with zero accelerations to rest")
    out = export_program(r, exp.robot, tmp_path / "motion.csv")
    with out.open(newline="") as f:
        rows = list(csv.reader(f))
    header, first, last = rows[0], np.array(rows[1], dtype=float), np.array(rows[-1], dtype=float)
    ends = [k for k, name in enumerate(header) if ".velocity" in name or ".acceleration" in name]
    assert len(ends) == 2 * exp.robot.n
    assert np.all(first[ends] == 0.0) and np.all(last[ends] == 0.0), (first[ends], last[ends])


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_a_model_loads_or_is_refused_in_one_line(path):
    try:
        robot = load_robot(path)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc)
        return
    assert robot.n == len(robot.joint_names) >= 1


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_a_models_compiled_dynamics_are_mj_inverse(path):
    try:
        robot = load_robot(path)
    except InputError:
        pytest.skip("refused (the previous test checks the refusal)")
    q, qd, qdd = random_states(robot.n, 20, seed=robot.n)
    ours = make_dynamics(robot, "rnea").torque(q, qd, qdd)
    theirs = MujocoDynamics(robot).torque(q, qd, qdd)
    assert np.max(np.abs(ours - theirs)) <= DYNAMICS_RTOL * (1.0 + np.max(np.abs(theirs)))
