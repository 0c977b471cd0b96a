"""A payload at the end effector ([payload]): the dynamics are those of the model with the body
attached by hand (MuJoCo's mj_inverse on an MJCF written here, the independent reference), the
end effector stays the point it was, and a payload no rigid body can be is one line."""

from __future__ import annotations

import re
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from conftest import ROOT, random_states

from pipeline.errors import InputError
from pipeline.model.payload import payload_from
from pipeline.tasks.experiment import prepare

PUMA = ROOT / "models" / "puma560.xml"
TASK = f"""model = "{PUMA}"
dynamics = "rnea"
[boundary]
q0 = [-45.0, 30.0, -110.0, -20.0, 45.0, 0.0]
qT = [30.0, 90.0, -170.0, 40.0, 70.0, 60.0]
[program]
T = 1.0
base = "cubic"
n_terms = 6
"""
PAYLOAD = """[payload]
mass = 2.5
com = [0.01, -0.02, 0.06]
inertia = [0.004, 0.005, 0.003, 0.0002, -0.0001, 0.0003]
"""


def _by_hand(tmp_path):
    """The PUMA's MJCF with the same payload written in as a body on link6 at its end-effector
    site (which sits at link6's origin, unrotated)."""
    text = PUMA.read_text()
    body = (
        '<body name="by_hand" pos="0 0 0"><inertial pos="0.01 -0.02 0.06" mass="2.5" '
        'fullinertia="0.004 0.005 0.003 0.0002 -0.0001 0.0003"/></body>'
    )
    text, count = re.subn(r'(<site name="end_effector" pos="0 0 0"[^>]*/>)', r"\1" + body, text)
    assert count == 1
    path = tmp_path / "puma_by_hand.xml"
    path.write_text(text)
    m = mujoco.MjModel.from_xml_path(str(path))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)  # random states leave the ranges
    return m


def test_a_payload_changes_the_torques_as_the_body_attached_by_hand(tmp_path):
    (tmp_path / "task.toml").write_text(TASK + PAYLOAD)
    (tmp_path / "bare.toml").write_text(TASK)
    exp, bare = prepare(tmp_path / "task.toml"), prepare(tmp_path / "bare.toml")
    m = _by_hand(tmp_path)
    d = mujoco.MjData(m)
    q, qd, qdd = random_states(6, 30, seed=4)
    tau = exp.dynamics.torque(q, qd, qdd)
    tau_bare = bare.dynamics.torque(q, qd, qdd)
    for k in range(q.shape[1]):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[:, k], qd[:, k], qdd[:, k]
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(tau[:, k], d.qfrc_inverse, rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(tau - tau_bare)) > 1.0  # 2.5 kg at the wrist: newton metres, not round-off
    # MuJoCo's own model of the task (what the replay runs) carries it too
    dm = exp.robot.model
    assert dm.nbody == bare.robot.model.nbody + 1 and dm.body_mass.sum() == pytest.approx(m.body_mass.sum())
    assert exp.robot.end_effector.describe() == bare.robot.end_effector.describe()
    assert any(n.startswith("payload 2.5 kg at [0.01, -0.02, 0.06] m") for n in exp.robot.notes)


def test_the_solve_and_its_replay_carry_the_payload(tmp_path):
    task = tmp_path / "task.toml"
    task.write_text(TASK + PAYLOAD)
    out = tmp_path / "result.json"

    def run(*argv):
        return subprocess.run([sys.executable, "-m", "pipeline", *argv], capture_output=True, text=True, cwd=ROOT)

    solved = run("solve", str(task), "--json")
    assert solved.returncode == 0, solved.stderr
    out.write_text(solved.stdout)
    replay = run("simulate", str(task), "--result", str(out), "--controller", "feedforward", "--json")
    assert replay.returncode == 0, replay.stderr  # within the replay's tolerance: MuJoCo sees the payload


@pytest.mark.parametrize(
    ("mass", "com", "inertia", "said"),
    [
        (-1.0, None, None, "mass: expected a positive mass"),
        (1.0, [0.0, 0.1], None, "com: expected 3 numbers"),
        (1.0, None, [0.1, 0.1], "inertia: expected 3 numbers"),
        (1.0, None, [0.1, 0.1, -0.1], "not positive semi-definite"),
        (1.0, None, [0.01, 0.01, 0.05], "triangle inequality"),
        (1.0, None, [0.1, 0.1, 0.1, 0.2, 0.0, 0.0], "not positive semi-definite"),
    ],
)
def test_a_payload_no_rigid_body_can_be_is_refused_in_one_line(mass, com, inertia, said):
    with pytest.raises(InputError) as err:
        payload_from(mass, com, inertia, "task.toml: [payload]")
    assert said in str(err.value) and "\n" not in str(err.value)


def test_a_payload_table_without_its_mass_is_one_line_from_the_command(tmp_path):
    task = tmp_path / "task.toml"
    task.write_text(TASK + "[payload]\ncom = [0.0, 0.0, 0.1]\n")
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "solve", str(task)], capture_output=True, text=True, cwd=ROOT
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [f"error: {task}: [payload] mass: missing key (kg)"]


def test_a_result_solved_for_another_payload_is_refused_by_the_replay(tmp_path):
    task, bare, out = tmp_path / "task.toml", tmp_path / "bare.toml", tmp_path / "bare.json"
    task.write_text(TASK + PAYLOAD)
    bare.write_text(TASK)

    def run(*argv):
        return subprocess.run([sys.executable, "-m", "pipeline", *argv], capture_output=True, text=True, cwd=ROOT)

    solved = run("solve", str(bare), "--json")
    assert solved.returncode == 0, solved.stderr
    out.write_text(solved.stdout)
    replay = run("simulate", str(task), "--result", str(out), "--json")
    assert replay.returncode == 2 and replay.stdout == ""
    (line,) = replay.stderr.strip().splitlines()
    assert line.startswith(f"error: {out}: payload: saved for payload none, but the task {task} carries 2.5 kg")
