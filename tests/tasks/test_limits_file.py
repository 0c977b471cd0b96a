"""MoveIt's joint_limits.yaml as a task's limits (`[limits] file`): read as MoveIt writes it,
under the task's own entries, over the model's; anything malformed refused in one line; and the
least time's warning on joints no velocity or acceleration limit bounds."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import MODELS, ROOT

from pipeline.errors import InputError
from pipeline.tasks.experiment import prepare

MOVEIT = """\
# as MoveIt Setup Assistant writes it
default_velocity_scaling_factor: 0.1
default_acceleration_scaling_factor: 0.1
joint_limits:
  joint1:
    has_velocity_limits: true
    max_velocity: 2.0
    has_acceleration_limits: true
    max_acceleration: 10.0
    has_jerk_limits: true
    max_jerk: 200.0
    has_effort_limits: false
    max_effort: 0
  joint2:
    has_velocity_limits: true
    max_velocity: 3.0
    has_acceleration_limits: false
    max_acceleration: 0
  finger_joint:
    has_velocity_limits: true
    max_velocity: 0.5
"""


def _task(tmp_path, yaml_text: str | None, limits: str = "", program: str = "") -> object:
    if yaml_text is not None:
        (tmp_path / "joint_limits.yaml").write_text(yaml_text)
    path = tmp_path / "task.toml"
    path.write_text(
        f'model = "{MODELS / "arm2r.xml"}"\n[boundary]\nq0 = [0.0, 0.0]\nqT = [60.0, -30.0]\n'
        f"[program]\nT = 1.0\nn_terms = 4\n{program}\n"
        f'[limits]\nfile = "joint_limits.yaml"\n{limits}\n'
    )
    return path


def test_moveit_limits_are_read_in_si_and_the_tasks_entries_win(tmp_path):
    exp = prepare(_task(tmp_path, MOVEIT, limits="velocity = { joint2 = 90.0 }"))
    L = exp.limits
    assert L.hi["velocity"][0] == 2.0 and L.lo["velocity"][0] == -2.0 and L.source["velocity"][0] == "joint_limits.yaml"
    assert L.hi["acceleration"][0] == 10.0 and L.hi["jerk"][0] == 200.0
    assert L.hi["velocity"][1] == pytest.approx(np.pi / 2) and L.source["velocity"][1] == "task"  # 90 deg/s
    # has_*: false placeholders ignored; the arm's model has no effort limit either
    assert not L.limited("acceleration")[1] and not L.limited("torque").any()
    assert exp.spec.bounds is not None and np.isfinite(exp.spec.bounds.upper[4][0])  # the jerk row


@pytest.mark.parametrize(
    "text, message",
    [
        ("joint_limits: [1, 2]\n", "expected MoveIt's format"),
        ("joint_limits:\n  joint1: 3\n", r"joint_limits\.joint1: expected a mapping"),
        (
            "joint_limits:\n  joint1:\n    has_velocity_limits: yes please\n",
            r"has_velocity_limits: expected true or false",
        ),
        ("joint_limits:\n  joint1:\n    has_velocity_limits: true\n", "max_velocity missing"),
        ("joint_limits:\n  joint1:\n    has_velocity_limits: true\n    max_velocity: -1\n", "must be > 0"),
        ("joint_limits:\n  joint1:\n    has_velocity_limits: true\n    max_velocity: .nan\n", "finite number"),
        ("joint_limits:\n  joint1:\n    has_jerk_limits: true\n    max_jerk: fast\n", "expected a number"),
        (
            "joint_limits:\n  joint1:\n    has_position_limits: true\n    min_position: 1\n    max_position: -1\n",
            "not below max_position",
        ),
        ("joint_limits:\n  joint1: {has_velocity_limits: true\n", "not valid YAML"),
    ],
)
def test_a_malformed_limits_file_is_refused_in_one_line(tmp_path, text, message):
    with pytest.raises(InputError, match=message) as exc:
        prepare(_task(tmp_path, text))
    assert "\n" not in str(exc.value) and "joint_limits.yaml" in str(exc.value)


def test_a_missing_limits_file_is_refused_by_the_command_line(tmp_path):
    task = _task(tmp_path, None)
    run = subprocess.run(
        [sys.executable, "-m", "pipeline", "solve", str(task)], capture_output=True, text=True, cwd=ROOT
    )
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "no such file" in run.stderr


def test_a_least_time_warns_of_joints_without_kinematic_limits(tmp_path):
    """joint2 has a velocity limit from the file and joint1 none: one warning line names joint1,
    and the JSON's `unlimited` lists it; `objective = "time"` frees T without `free_T`."""
    text = "joint_limits:\n  joint2:\n    has_velocity_limits: true\n    max_velocity: 3.0\n"
    task = _task(tmp_path, text, limits="torque = { joint1 = 200.0, joint2 = 100.0 }", program='objective = "time"')
    run = subprocess.run(
        [sys.executable, "-m", "pipeline", "solve", str(task), "--json"], capture_output=True, text=True, cwd=ROOT
    )
    warnings = [x for x in run.stderr.splitlines() if x.startswith("warning: least time")]
    assert len(warnings) == 1 and "joint1 has no velocity or acceleration limit" in warnings[0], run.stderr
    out = json.loads(run.stdout)
    assert out["unlimited"] == ["joint1"] and out["free_T"] is True
    assert run.returncode == (0 if out["converged"] else 1)
