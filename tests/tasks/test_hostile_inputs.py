"""Hostile inputs (issue 23): every number read is checked before use, every file read from
outside is distrusted, a plan nothing can drive is refused, the analytic dynamics refuse what
they cannot evaluate. Each case is one InputError line (exit 2 through the command line)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import MODELS, ROOT, TASKS

from pipeline.errors import InputError
from pipeline.tasks.schema import load_task, with_overrides

HUGE = "1" + "0" * 330  # an integer beyond a float's range (1.8e308)
ARM2R = (MODELS / "arm2r.xml").read_text()


def _task(tmp_path: Path, program: str = "T = 1.0", extra: str = "", model: str | None = None, q0: str = "0.0, 0.0"):
    path = tmp_path / "task.toml"
    path.write_text(
        f'model = "{model or MODELS / "arm2r.xml"}"\n[boundary]\nq0 = [{q0}]\nqT = [10.0, 10.0]\n'
        f"[program]\n{program}\nn_terms = 2\n{extra}"
    )
    return path


def _refused(path: Path, *words: str) -> str:
    with pytest.raises(InputError) as err:
        load_task(path)
    message = str(err.value)
    assert "\n" not in message and all(w in message for w in words), message
    return message


# ---------------------------------------------------------------------------------------------
# 1. numbers
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "program, extra, q0, key",
    [
        (f"T = {HUGE}", "", "0.0, 0.0", "[program] T"),
        ("T = 1.0", "", f"0.0, {HUGE}", "[boundary] q0"),
        (f"T = 1.0\nnodes = {HUGE}", "", "0.0, 0.0", "[program] nodes"),
        ("T = 1.0", f"[limits]\ntorque = {{ joint1 = {HUGE} }}\n", "0.0, 0.0", "[limits] torque"),
        ("T = 1.0", f"[limits]\nvelocity = {{ joint1 = [-1.0, {HUGE}] }}\n", "0.0, 0.0", "[limits] velocity"),
        ("T = 1.0", f"[actuators]\njoint1 = {{ gear = {HUGE} }}\n", "0.0, 0.0", "[actuators] joint1.gear"),
        ("T = 1.0", f"[frozen]\njoint9 = {HUGE}\n", "0.0, 0.0", "[frozen]"),
    ],
)
def test_an_integer_beyond_float_range_is_one_line(tmp_path, program, extra, q0, key):
    _refused(_task(tmp_path, program, extra, q0=q0), key, "beyond a float's range")


def test_an_integer_too_long_for_python_to_read_is_one_line(tmp_path):
    _refused(_task(tmp_path, "T = 1" + "0" * 5000), "not a readable TOML file")


@pytest.mark.parametrize("program", ["T = 1e-300", "T = 5e-7", "T = 1.0\nfree_T = true\nT_starts = [1e-300, 1.0]"])
def test_a_time_below_the_floor_is_refused(tmp_path, program):
    _refused(_task(tmp_path, program), "at least 1e-06 s")


def test_a_time_that_makes_a_rate_overflow_is_refused(tmp_path):
    path = _task(tmp_path, "T = 1e-5", q0="0.0, 1e300")
    _refused(path, "[program] T", "overflow")


def test_flags_below_the_floor_name_the_flag():
    task = load_task(TASKS / "task_a.toml")
    for kwargs, flag in (({"T": 1e-300}, "--T"), ({"nodes": 100000}, "--nodes"), ({"nodes": int(HUGE)}, "--nodes")):
        with pytest.raises(InputError, match=flag):
            with_overrides(task, **kwargs)


def test_huge_nodes_and_peak_nodes_are_refused_at_once(tmp_path):
    t = time.perf_counter()
    _refused(_task(tmp_path, "T = 1.0\nnodes = 100000"), "[program] nodes = 100000", "O(N^2)", "at most 16384")
    _refused(
        _task(tmp_path, 'T = 1.0\nobjective = "peak"\npeak_nodes = 100000000'),
        "[program] peak_nodes = 100000000",
        "of memory, beyond the budget",
    )
    assert time.perf_counter() - t < 5


def test_ordinary_sizes_pass(tmp_path):
    load_task(_task(tmp_path, "T = 0.45\nnodes = 4096\npeak_nodes = 1001"))


# ---------------------------------------------------------------------------------------------
# 2. files from outside
# ---------------------------------------------------------------------------------------------

URDF = """<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.5 0 0"/>
    <inertia ixx="0.01" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>{VISUAL}</link>
  <link name="l2"><inertial><mass value="1"/><origin xyz="0.5 0 0"/>
    <inertia ixx="0.01" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>{LIMIT}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
</robot>
"""


def _urdf(tmp_path: Path, limit: str, visual: str = "") -> Path:
    path = tmp_path / "arm.urdf"
    path.write_text(URDF.replace("{LIMIT}", limit).replace("{VISUAL}", visual))
    return path


@pytest.mark.parametrize(
    "limit, words",
    [
        ('<limit lower="3" upper="-3" effort="50" velocity="2"/>', ("'j1'", "lower='3'", "inverted")),
        ('<limit lower="nan" upper="3" effort="50" velocity="2"/>', ("'j1'", "lower='nan'", "NaN")),
        ('<limit lower="-3" upper="3" effort="-5" velocity="2"/>', ("'j1'", "effort='-5'", "negative")),
        ('<limit lower="-3" upper="3" effort="50" velocity="-1"/>', ("'j1'", "velocity='-1'", "negative")),
        ('<limit lower="-3" upper="3" effort="50" velocity="nan"/>', ("'j1'", "velocity='nan'", "NaN")),
    ],
)
def test_bad_urdf_limits_are_refused(tmp_path, limit, words):
    from pipeline.model.sources import read_source

    with pytest.raises(InputError) as err:
        read_source(_urdf(tmp_path, limit))
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words), err.value


def test_urdf_limits_of_zero_mean_unspecified_with_a_note(tmp_path):
    from pipeline.model.sources import read_source

    source = read_source(_urdf(tmp_path, '<limit lower="-3" upper="3" effort="0" velocity="0"/>'))
    assert "j1" not in source.velocity_limits and "j1" not in source.effort_limits
    assert source.velocity_limits["j2"] == 2.0
    assert any("j1.velocity" in n and "j1.effort" in n and "not specified" in n for n in source.notes)


@pytest.mark.parametrize(
    "attrs, words",
    [
        ('range="3 -3"', ("'joint1'", "inverted")),
        ('range="nan 3"', ("'joint1'", "NaN")),
        ('range="5 5"', ("'joint1'", "zero width")),
        ('range="-90 90" actuatorfrcrange="5 -5"', ("'joint1'", "actuatorfrcrange", "inverted")),
    ],
)
def test_bad_mjcf_ranges_are_refused(tmp_path, attrs, words):
    from pipeline.model.robot import load_robot
    from pipeline.problem.limits import model_limits

    path = tmp_path / "arm.xml"
    path.write_text(ARM2R.replace('<joint name="joint1"/>', f'<joint name="joint1" {attrs}/>'))
    with pytest.raises(InputError) as err:
        model_limits(load_robot(path))
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words), err.value


def test_a_bad_limit_numeric_is_refused(tmp_path):
    from pipeline.model.robot import load_robot
    from pipeline.problem.limits import model_limits

    path = tmp_path / "arm.xml"
    path.write_text(
        ARM2R.replace("</mujoco>", '<custom><numeric name="joint_velocity_limit" data="2 nan"/></custom></mujoco>')
    )
    with pytest.raises(InputError, match=r"'joint2'.*joint_velocity_limit"):
        model_limits(load_robot(path))


def test_package_uris_never_leave_their_package(tmp_path, monkeypatch):
    from pipeline.util.packages import resolve_package

    (tmp_path / "pkg").mkdir()
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.urdf").write_text("<robot/>")
    (tmp_path / "pkg" / "link.urdf").symlink_to(tmp_path / "other" / "x.urdf")
    (tmp_path / "pkg" / "own.urdf").write_text("<robot/>")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    with pytest.raises(InputError, match="may not leave its package"):
        resolve_package("package://pkg/../other/x.urdf", None, "here")
    with pytest.raises(InputError, match="outside the package"):
        resolve_package("package://pkg/link.urdf", None, "here")
    assert resolve_package("package://pkg/own.urdf", None, "here") == tmp_path / "pkg" / "own.urdf"


@pytest.mark.parametrize("name", ["loop.stl", "loop.dae"])
def test_a_mesh_symlink_loop_is_one_line(tmp_path, name):
    from pipeline.model.sources import read_source

    (tmp_path / name).symlink_to(tmp_path / name)
    visual = f'<visual><geometry><mesh filename="{name}"/></geometry></visual>'
    path = _urdf(tmp_path, '<limit lower="-3" upper="3" effort="50" velocity="2"/>', visual)
    with pytest.raises(InputError, match="symlink loop"):
        read_source(path)


def _saved(tmp_path: Path, **changes) -> Path:
    """A saved result of task A (half-cosine base, one trig term), edited."""
    saved = {
        "model": str(MODELS / "arm2r.xml"),
        "joints": ["joint1", "joint2"],
        "weights": [[0.1], [0.2]],
        "T": 0.45,
        "terms": "trig",
        "base": "half-cosine",
        "converged": True,
        "status": "converged",
    }
    saved.update(changes)
    path = tmp_path / "result.json"
    path.write_text(json.dumps(saved))
    return path


def test_saved_results_are_distrusted(tmp_path):
    from pipeline.tasks.results import load_result

    with pytest.raises(InputError, match="status: expected one of"):
        load_result(_saved(tmp_path, status="great"), MODELS / "arm2r.xml", ("joint1", "joint2"))
    path = _saved(tmp_path)
    path.write_text(path.read_text()[:-1] + ', "T": 0.9}')
    with pytest.raises(InputError, match="'T' appears more than once"):
        load_result(path, MODELS / "arm2r.xml", ("joint1", "joint2"))


def _run(*args: str, **env: str) -> subprocess.CompletedProcess:
    environ = dict(os.environ)
    environ["PYTHONPATH"] = str(ROOT) + os.pathsep + environ.get("PYTHONPATH", "")
    environ.update(env)
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *args], cwd=ROOT, env=environ, capture_output=True, text=True, timeout=300
    )


def _one_error_line(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert all(w in errors[0] for w in words), errors[0]


def test_simulate_and_export_refuse_what_a_saved_result_does_not_apply(tmp_path):
    task = str(TASKS / "task_a.toml")
    result = str(_saved(tmp_path))
    for flag in (["--T", "0.5"], ["--n-terms", "3"]):
        _one_error_line(_run("simulate", task, "--result", result, *flag), flag[0], "does not apply")
    relabelled = str(_saved(tmp_path, base="cubic"))
    _one_error_line(_run("simulate", task, "--result", relabelled), "base: 'cubic'", "half-cosine")
    out = tmp_path / "motion.csv"
    _one_error_line(_run("export", relabelled, "--task", task, "--out", str(out)), "base: 'cubic'")
    assert not out.exists()


def test_the_command_line_refuses_hostile_numbers_fast(tmp_path):
    t = time.perf_counter()
    _one_error_line(_run("solve", str(TASKS / "task_a.toml"), "--T", "1e-300"), "--T", "at least")
    _one_error_line(_run("solve", str(_task(tmp_path, f"T = {HUGE}"))), "[program] T", "beyond a float's range")
    _one_error_line(_run("solve", str(TASKS / "task_a.toml"), "--nodes", "100000"), "--nodes", "at most 16384")
    assert time.perf_counter() - t < 60  # three interpreter starts


# ---------------------------------------------------------------------------------------------
# 3. driving the plan; 4. the analytic dynamics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "edit, words",
    [
        (('<motor name="joint1" joint="joint1"/>', ""), ("nothing drives joint1",)),
        (('<motor name="joint1" joint="joint1"/>', '<motor name="joint1" joint="joint1" gear="0"/>'), ("joint1",)),
    ],
)
def test_an_arm_nothing_drives_is_refused_when_prepared(tmp_path, edit, words):
    from pipeline.tasks.experiment import prepare

    model = tmp_path / "arm.xml"
    model.write_text(ARM2R.replace(*edit))
    with pytest.raises(InputError) as err:
        prepare(_task(tmp_path, model=str(model)))
    assert "underactuated" in str(err.value) and all(w in str(err.value) for w in words)


def test_the_analytic_dynamics_refuse_a_model_they_cannot_evaluate(tmp_path):
    from pipeline.model.dynamics import make_dynamics
    from pipeline.model.robot import load_robot

    model = tmp_path / "arm.xml"
    model.write_text(ARM2R.replace('pos="0.3048 0 0" mass="4.536"', 'pos="0 0 0" mass="4.536"'))
    with pytest.raises(InputError) as err:
        make_dynamics(load_robot(model), "analytic")
    assert "cannot be evaluated" in str(err.value) and "rnea" in str(err.value) and "\n" not in str(err.value)
