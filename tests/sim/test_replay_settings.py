"""The replay's own settings, each against what it claims: the integrator and step chosen from
the model (RK4's stability bound on a damped arm), the comparison of the plan's smooth dry
friction with MuJoCo's friction loss (within its stated 1e-2 f_c outside the rest band), the
tolerance that fails a replay (exit 1, one error line, files still written), the bound on its
run time and its progress lines."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, ROOT, TASKS

from pipeline.errors import InputError
from pipeline.model.robot import load_robot
from pipeline.problem.spec import states as spec_states
from pipeline.sim import stepping
from pipeline.sim.actuators import actuator_map
from pipeline.sim.judging import DEFAULT_TOLERANCE, FRICTION_RTOL, judge
from pipeline.sim.simulate import simulate
from pipeline.solvers import driver
from pipeline.tasks.experiment import prepare

JOINT_DEFAULT = '<joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0"/>'


def _arm(tmp_path: Path, damping: float = 0.0, frictionloss: float = 0.0) -> Path:
    text = (MODELS / "arm2r.xml").read_text()
    assert JOINT_DEFAULT in text
    path = tmp_path / "arm2r.xml"
    path.write_text(
        text.replace(
            JOINT_DEFAULT,
            JOINT_DEFAULT.replace('damping="0"', f'damping="{damping}"').replace(
                'frictionloss="0"', f'frictionloss="{frictionloss}"'
            ),
        )
    )
    return path


def _task(tmp_path: Path, model: Path, extra: str = "") -> Path:
    path = tmp_path / "task.toml"
    path.write_text(
        f'model = "{model}"\n[boundary]\nq0 = [0.0, 10.0]\nqT = [60.0, 70.0]\n'
        f"[program]\nT = 1.0\nn_terms = 8\n{extra}\n"
    )
    return path


@pytest.fixture(scope="module")
def task_a():
    exp = prepare(TASKS / "task_a.toml")
    r = driver.solve(exp.spec, exp.dynamics)
    return exp, r, lambda t: spec_states(r.spec, r.weights, r.T, np.atleast_1d(t))


def test_an_undamped_motor_arm_replays_under_rk4_at_the_default_step(task_a):
    exp, _r, _plan = task_a
    choice = stepping.choose_integrator(exp.robot, actuator_map(exp.robot))
    assert choice.integrator == "rk4" and choice.dt == stepping.DEFAULT_DT
    assert choice.reason.startswith("chosen from the model: damping time constant none")


def test_stiff_damping_chooses_implicitfast_where_rk4_fails(tmp_path, task_a):
    """Joint damping far beyond the link's inertia (time constant 77 us; the xArm7's URDF: 68 us):
    RK4 at the default step is past its stability bound 2.785 tau, and its computed-torque replay
    misses the plan by 8e-2 rad (measured); the chosen implicitfast replays it within tolerance."""
    _exp, r, plan = task_a
    robot = load_robot(_arm(tmp_path, damping=2000.0))
    choice = stepping.choose_integrator(robot, actuator_map(robot))
    scales = stepping.time_scales(robot, actuator_map(robot))
    assert stepping.RK4_STABILITY * scales.damping < stepping.DEFAULT_DT  # RK4 unstable at 0.5 ms
    assert choice.integrator == "implicitfast" and "rk4 would need a step" in choice.reason
    forced = simulate(robot, plan, r.T, "computed-torque", integrator="rk4", dt=stepping.DEFAULT_DT)
    assert not judge(forced).within
    res = simulate(robot, plan, r.T, "computed-torque")
    assert res.integrator == "implicitfast" and res.integrator_choice == choice
    assert judge(res).within and np.max(res.max_tracking_error) <= DEFAULT_TOLERANCE["computed-torque"]


def test_the_plans_friction_agrees_with_mujocos_outside_the_rest_band(tmp_path):
    """The 2R arm with frictionloss 0.8 N m: the plan's f_c tanh(qd / W) against MuJoCo's friction
    loss on the same states, within FRICTION_RTOL f_c where the joints move (measured 4.9e-3), up
    to 2 f_c near rest (by construction); computed torque, which compensates the model's friction
    at the simulated speed, tracks within its tolerance (open loop, MuJoCo's friction near rest
    differs from the plan's and this arm, a pendulum under gravity, amplifies it: 1.9e-2 rad)."""
    exp = prepare(_task(tmp_path, _arm(tmp_path, frictionloss=0.8)))
    assert np.all(exp.dynamics.coulomb == 0.8)
    r = driver.solve(exp.spec, exp.dynamics)
    assert r.converged
    plan = lambda t: spec_states(r.spec, r.weights, r.T, np.atleast_1d(t))  # noqa: E731
    res = simulate(exp.robot, plan, r.T, "feedforward", analytic=exp.dynamics)
    fr = res.friction
    assert fr is not None and np.all(fr.coulomb == 0.8)
    assert np.all(fr.max_difference_moving <= FRICTION_RTOL * fr.coulomb), fr.max_difference_moving
    assert np.all(fr.max_difference <= 2.0 * fr.coulomb * (1 + 1e-6))
    assert np.all(res.max_torque_error <= 1e-6 * (1 + np.max(np.abs(res.tau))))  # feedforward = the model's
    ct = simulate(exp.robot, plan, r.T, "computed-torque", analytic=exp.dynamics)
    assert judge(ct).within, judge(ct).message()


def test_a_replay_beyond_its_tolerance_exits_1_with_its_files_written(tmp_path):
    """Open loop on a task whose tolerance is set below what the replay does: the result is
    printed and its files written, then one error line naming the joint (exit 1)."""
    task = _task(tmp_path, MODELS / "arm2r.xml", "[simulation]\ntolerance = 1e-12")
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "pipeline", "simulate", str(task), "--json", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 1, run.stderr
    errors = [x for x in run.stderr.splitlines() if x.startswith("error: ")]
    assert (
        len(errors) == 1 and "beyond its tolerance: joint 'joint" in errors[0] and "[simulation] tolerance" in errors[0]
    )
    d = json.loads(run.stdout)
    assert (
        d["within_tolerance"] is False and d["tolerance"] == 1e-12 and "[simulation] tolerance" in d["tolerance_source"]
    )
    assert {Path(f).suffix for f in d["files"]} >= {".mcap", ".rrd"} and all(Path(f).exists() for f in d["files"])
    # the same replay at the default tolerance succeeds
    ok = subprocess.run(
        [sys.executable, "-m", "pipeline", "simulate", str(task), "--tolerance", "1e-2", "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert ok.returncode == 0 and json.loads(ok.stdout)["within_tolerance"] is True


def test_a_replay_predicted_past_its_time_limit_stops_in_one_line(task_a):
    exp, r, plan = task_a
    with pytest.raises(stepping.ReplayTooLongError, match=r"the replay would take about .* raise --time-limit") as exc:
        simulate(exp.robot, plan, r.T, "feedforward", dt=1e-6, time_limit=0.01)
    assert "\n" not in str(exc.value) and isinstance(exc.value, InputError)


def test_a_long_replay_reports_its_progress(task_a, monkeypatch):
    exp, r, plan = task_a
    monkeypatch.setattr(stepping, "PROGRESS_AFTER", 0.0)
    monkeypatch.setattr(stepping, "PROGRESS_EVERY", 0.0)
    lines: list[str] = []
    simulate(exp.robot, plan, r.T, "feedforward", dt=2e-5, progress=lines.append)
    assert lines[0].startswith("simulate: rk4, dt = ") and "chosen from the model" in lines[0]
    progress = [x for x in lines[1:] if " % (" in x and "s left" in x]
    assert len(progress) >= 2, lines
