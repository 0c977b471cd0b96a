"""Work cycles ([[stations]], [[legs]]): each leg is the program of a plain task between its two
stations (the independent reference: that task written as its own file and solved), the one-leg
cycle is the thesis's task, the cycle's trajectory joins its legs and dwells at rest, a payload
leg's torques are those of the model carrying it, and a cycle no motion can be is one line."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, TASKS

from pipeline.errors import InputError
from pipeline.solvers import collocation, driver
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


# the least-time cycle through one station: every joint within 180 deg/s and 458 deg/s^2 (8 rad/s^2)
THROUGH = f"""name = "3R least time through a station"
model = "{ROOT / "models" / "arm3r.xml"}"
[[stations]]
q = [0.0, 0.0, 0.0]
[[stations]]
q = [60.0, -40.0, 50.0]
{{stop}}
[[stations]]
q = [120.0, 20.0, -30.0]
[program]
T = 1.0
objective = "time"
terms = "bspline"
base = "cubic"
n_terms = 64
[limits]
velocity = {{{{ joint1 = 180.0, joint2 = 180.0, joint3 = 180.0 }}}}
acceleration = {{{{ joint1 = 458.3662361046586, joint2 = 458.3662361046586, joint3 = 458.3662361046586 }}}}
"""


def _ruckig_duration(q0, q1, v: float, a: float) -> float:
    """Ruckig's least time from rest to rest within speed v and acceleration a (no jerk limit)."""
    ruckig = pytest.importorskip("ruckig")
    n = len(q0)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v] * n, [a] * n, [np.inf] * n
    traj = ruckig.Trajectory(n)
    assert ruckig.Ruckig(n).calculate(inp, traj) == ruckig.Result.Working
    return traj.duration


def _solve_cycle(path):
    cycle = prepare_cycle(path)
    results = [driver.solve(leg.experiment.spec, leg.experiment.dynamics) for leg in cycle.legs]
    assert all(r.converged for r in results)
    return cycle, results


def test_a_least_time_cycle_stopping_at_each_station_is_its_legs_ruckig_durations_and_passing_is_faster(tmp_path):
    stops, passes = tmp_path / "stops.toml", tmp_path / "passes.toml"
    stops.write_text(THROUGH.format(stop=""))
    passes.write_text(THROUGH.format(stop="stop = false"))
    cycle, results = _solve_cycle(stops)
    q = [np.radians(s.q) for s in cycle.stations]
    ruckig_sum = sum(_ruckig_duration(a, b, np.pi, 8.0) for a, b in itertools.pairwise(q))
    stopping = sum(r.T for r in results)
    # never below (the limits hold on the continuous motion, to their tolerance of 5e-5), within 0.5 %
    assert ruckig_sum * (1 - 5e-5) <= stopping <= 1.005 * ruckig_sum, (stopping, ruckig_sum)
    through, (one,) = _solve_cycle(passes)
    assert len(through.legs) == 1 and through.legs[0].spans == (1, 2)
    passing = one.T
    assert passing < 0.99 * ruckig_sum  # measured 1.5205 s against 1.5607 s
    # it passes station 2 at its share of the time, moving, and keeps the limits between nodes
    ((fraction, _),) = through.legs[0].experiment.task.via
    z = one.states(np.array([fraction * one.T]))
    assert np.allclose(z[0][:, 0], q[1], atol=1e-12) and np.max(np.abs(z[1][:, 0])) > 1.0
    t = np.linspace(0.0, one.T, 4001)
    speeds = np.abs(one.states(t)[1])
    assert speeds.max() <= np.pi * (1 + 1e-4)


THROUGH_2R = f"""name = "2R through a station"
model = "{ARM}"
[[stations]]
q = [70.0, 210.0]
[[stations]]
q = [45.0, 315.0]
stop = false
[[stations]]
q = [100.0, 250.0]
[program]
T = 0.5
base = "cubic"
"""


def test_passing_a_station_costs_less_effort_than_stopping_there(tmp_path):
    # each at its optimum (automatic terms): the motion through has one expansion for both legs
    text = THROUGH_2R
    passes, stops = tmp_path / "passes.toml", tmp_path / "stops.toml"
    passes.write_text(text)
    stops.write_text(text.replace("stop = false", ""))
    through, (one,) = _solve_cycle(passes)
    _, legs = _solve_cycle(stops)
    stopping = sum(r.objective_value for r in legs)
    assert abs(one.T - 1.0) < 1e-12 and one.objective_value < 0.97 * stopping, (one.objective_value, stopping)
    # collocation of the same motion through the station (an equality on its interval's cubic)
    exp = through.legs[0].experiment
    col = collocation.collocate(exp.spec, exp.robot, 200)
    assert col.converged and abs(col.objective_value - one.objective_value) < 2e-5 * one.objective_value


@pytest.mark.parametrize(
    ("change", "said"),
    [
        (lambda s: s.replace("dwell = 0.3", "dwell = 0.3\nstop = false"), "a cycle starts and ends at rest"),
        (lambda s: s.replace("dwell = 0.2", "stop = false\ndwell = 0.2"), "passed without stopping has no dwell"),
        (lambda s: s.replace("dwell = 0.2", "stop = false"), "the payload changes there"),
        (lambda s: s.replace("dwell = 0.2", "stop = 1"), "stop: expected true or false"),
    ],
)
def test_a_station_that_cannot_be_passed_is_one_line(tmp_path, change, said):
    task = tmp_path / "bad.toml"
    task.write_text(change(CYCLE))
    with pytest.raises(InputError, match=said) as err:
        read_cycle(task)
    assert "\n" not in str(err.value)


def test_cycle_collocates_each_motion_on_request(tmp_path):
    task = tmp_path / "through.toml"
    task.write_text(THROUGH_2R + "n_terms = 32\n")  # 8.4e-4 from collocation (16 terms: 1.0e-2)
    proc = _run("cycle", str(task), "--collocate", "100", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    (motion,) = out["legs"]
    assert motion["legs"] == [1, 2] and [p["station"] for p in motion["passed"]] == [2]
    col = motion["collocation"]
    assert col["nodes"] == 100 and col["status"] == "converged"
    assert col["relative_difference"] == pytest.approx(
        (motion["objective_value"] - col["objective_value"]) / col["objective_value"]
    )
    assert abs(col["relative_difference"]) < 1e-3 and out["collocation_objective_value"] == col["objective_value"]
