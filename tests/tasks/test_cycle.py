"""Work cycles ([[stations]], [[legs]]): each leg is the program of a plain task between its two
stations (the independent reference: that task written as its own file and solved), the one-leg
cycle is the thesis's task, the cycle's trajectory joins its legs and dwells at rest, a payload
leg's torques are those of the model carrying it, and a cycle no motion can be is one line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, TASKS

from pipeline.errors import InputError
from pipeline.solvers import driver
from pipeline.tasks.cycle import prepare_cycle, read_cycle
from pipeline.tasks.experiment import prepare

ARM = ROOT / "models" / "arm2r.xml"
CYCLE = f"""name = "2R pick and place"
model = "{ARM}"
[[stations]]
q = [70.0, 210.0]
dwell = 0.3
[[stations]]
q = [45.0, 315.0]
dwell = 0.2
[[stations]]
q = [70.0, 210.0]
[[legs]]
T = 0.6
payload = {{ mass = 1.0, com = [0.0, 0.0, 0.02] }}
[[legs]]
T = 0.5
[program]
T = 0.5
n_terms = 6
"""


def _run(*argv):
    return subprocess.run([sys.executable, "-m", "pipeline", *argv], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def cycle(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cycle")
    task = folder / "cycle.toml"
    task.write_text(CYCLE)
    proc = _run("cycle", str(task), "--out", str(folder / "cycle.csv"), "--json")
    assert proc.returncode == 0, proc.stderr
    return folder, json.loads(proc.stdout)


def _leg_task(folder, q0, qT, T, payload: str | None) -> float:
    """The leg as a plain task file, solved by ``solve``: its objective value."""
    text = f'model = "{ARM}"\n[boundary]\nq0 = {q0}\nqT = {qT}\n[program]\nT = {T}\nn_terms = 6\n'
    if payload:
        text += f"[payload]\n{payload}\n"
    path = folder / f"leg_{T}.toml"
    path.write_text(text)
    proc = _run("solve", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)["objective_value"]


def test_each_leg_is_the_plain_task_between_its_stations(cycle):
    folder, out = cycle
    first = _leg_task(folder, [70.0, 210.0], [45.0, 315.0], 0.6, "mass = 1.0\ncom = [0.0, 0.0, 0.02]")
    second = _leg_task(folder, [45.0, 315.0], [70.0, 210.0], 0.5, None)
    values = [leg["objective_value"] for leg in out["legs"]]
    assert values == pytest.approx([first, second], rel=1e-12)
    assert out["objective_value"] == pytest.approx(first + second, rel=1e-12)
    assert out["cycle_time"] == pytest.approx(0.6 + 0.5 + 0.3 + 0.2)
    assert out["legs"][0]["payload"]["mass"] == 1.0 and out["legs"][1]["payload"] is None


def test_the_cycle_s_trajectory_joins_its_legs_and_dwells_at_rest(cycle):
    folder, out = cycle
    data = np.loadtxt(folder / "cycle.csv", delimiter=",", skiprows=1)
    t, q, qd = data[:, 0], data[:, 1:3], data[:, 3:5]
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(out["cycle_time"])
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.02  # no jump at a join (1 kHz)
    stations = np.radians([[70.0, 210.0], [45.0, 315.0], [70.0, 210.0]])
    for when, station in ((0.0, 0), (0.3, 0), (0.9, 1), (1.1, 1), (1.6, 2)):
        k = int(np.argmin(np.abs(t - when)))
        np.testing.assert_allclose(q[k], stations[station], atol=1e-9)
        np.testing.assert_allclose(qd[k], 0.0, atol=1e-9)
    held = (t > 0.0) & (t < 0.3)
    assert np.all(np.abs(q[held] - stations[0]) < 1e-12) and np.all(qd[held] == 0.0)


def test_a_payload_leg_carries_its_payload_and_the_other_does_not(tmp_path):
    task = tmp_path / "cycle.toml"
    task.write_text(CYCLE)
    c = prepare_cycle(task)
    loaded, bare = c.legs[0].experiment.robot.model, c.legs[1].experiment.robot.model
    assert loaded.nbody == bare.nbody + 1 and loaded.body_mass.sum() == pytest.approx(bare.body_mass.sum() + 1.0)
    r = driver.solve(c.legs[0].experiment.spec, c.legs[0].experiment.dynamics)
    t = np.linspace(0.0, r.T, 50)
    z = r.states(t)
    heavier = c.legs[0].experiment.dynamics.torque(z[0], z[1], z[2])
    lighter = c.legs[1].experiment.dynamics.torque(z[0], z[1], z[2])
    assert np.max(np.abs(heavier - lighter)) > 1.0


def test_a_one_leg_cycle_is_the_thesis_s_task_with_its_numbers(tmp_path):
    text = (TASKS / "task_a.toml").read_text().replace('"../models/arm2r.xml"', f'"{ARM}"')
    head, rest = text.split("[boundary]", 1)
    program = rest[rest.index("[program]") :]
    task = tmp_path / "one_leg.toml"
    task.write_text(head + "[[stations]]\nq = [70.0, 210.0]\n[[stations]]\nq = [45.0, 315.0]\n" + program)
    (leg,) = prepare_cycle(task).legs
    exp = prepare(TASKS / "task_a.toml")
    one = driver.solve(leg.experiment.spec, leg.experiment.dynamics)
    plain = driver.solve(exp.spec, exp.dynamics)
    assert one.objective_value == plain.objective_value and np.array_equal(one.weights, plain.weights)


@pytest.mark.parametrize(
    ("change", "said"),
    [
        (lambda s: s.split("[[stations]]\nq = [45.0")[0] + "[program]\nT = 0.5\n", "needs two stations or more"),
        (lambda s: s.replace("q = [45.0, 315.0]", "q = [70.0, 210.0]"), "the same configuration as station 1"),
        (lambda s: s.replace("[[legs]]\nT = 0.5\n", ""), "expected 2 legs"),
        (lambda s: s.replace("q = [45.0, 315.0]", "q = [45.0]"), "expected 2 values"),
        (lambda s: s.replace("dwell = 0.2", "dwell = -1.0"), "dwell: must be >= 0"),
        (lambda s: s.replace("mass = 1.0", "mass = -1.0"), "mass: must be > 0"),
        (lambda s: s.replace("T = 0.6\n", "T = 0.6\nspeed = 3\n"), "speed: unknown key"),
        (lambda s: s + "[boundary]\nq0 = [0.0, 0.0]\nqT = [1.0, 1.0]\n", "a cycle's stations are its boundary"),
    ],
)
def test_a_cycle_no_motion_can_be_is_one_line(tmp_path, change, said):
    task = tmp_path / "bad.toml"
    task.write_text(change(CYCLE))
    with pytest.raises(InputError) as err:
        read_cycle(task)
    assert said in str(err.value) and "\n" not in str(err.value), str(err.value)
    proc = _run("cycle", str(task))
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("error: ")


@pytest.mark.parametrize("command", ["solve", "simulate", "export", "layout"])
def test_a_cycle_given_to_a_one_motion_command_is_refused(tmp_path, command):
    """`solve` of a cycle would solve its first leg alone, in silence: refused, naming `cycle`."""
    task = tmp_path / "cycle.toml"
    task.write_text(CYCLE)
    proc = _run(command, str(task))
    assert proc.returncode == 2 and proc.stdout == ""
    (line,) = proc.stderr.strip().splitlines()[-1:]
    assert line == f"error: {task}: [[stations]]: a work cycle; run `pipeline cycle {task}`", proc.stderr
