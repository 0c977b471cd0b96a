"""Obstacles: the clearance the program keeps is a lower bound on MuJoCo's own distances; an
optimal motion keeps the clearance on the continuous motion by MuJoCo's ``mj_geomDistance`` at
1 kHz, and the Ritz solve and collocation reach one optimum; the standard motion that runs into
an obstacle is refused naming it; bad obstacles are refused in one line before any work."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import DATA, MODELS, TASKS

from pipeline.errors import InputError
from pipeline.model.obstacles import (
    CHECK_RATE,
    SOFT_MIN_LENGTH,
    Obstacle,
    arm_geoms,
    arm_spheres,
    clearance_function,
    least_clearance,
)
from pipeline.model.robot import load_robot
from pipeline.motion.line import StandardMotionError
from pipeline.problem.spec import states
from pipeline.solvers import collocation, driver
from pipeline.tasks import bindings
from pipeline.tasks.experiment import prepare

SIX = """name = "6R past a ball"
model = "{model}"

[boundary]
q0 = [-45.0, -30.0, 60.0, -45.0, -40.0, -45.0]
qT = [45.0, 50.0, -30.0, 45.0, 50.0, 45.0]

[program]
base = "cubic"
T = 1.0
n_terms = {terms}
{obstacles}
"""

BALL = """
[[obstacles]]
name = "ball"
shape = "sphere"
size = [0.08]
pos = [0.46, -0.02, 0.46]

[clearance]
distance = 0.01
"""


def _task(tmp_path: Path, text: str, name: str = "task.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _six(tmp_path: Path, obstacles: str = BALL, terms: int = 16) -> Path:
    return _task(tmp_path, SIX.format(model=DATA / "arm6r.xml", terms=terms, obstacles=obstacles))


@pytest.mark.parametrize("model", ["arm6r.xml", "crx5ia.xml"])
def test_the_programs_distances_bound_mujocos_from_below(model):
    """Spheres covering the arm keep it clear only if their distance never exceeds the geoms'
    (and they should not be far below: at most their growth over the geom's radius)."""
    path = DATA / model if (DATA / model).exists() else MODELS / model
    obstacles = (
        Obstacle("ball", "sphere", (0.1,), (0.5, 0.2, 0.6)),
        Obstacle("crate", "box", (0.1, 0.2, 0.05), (0.3, -0.3, 0.4), (0.9, 0.1, 0.2, 0.1)),
        Obstacle("pole", "capsule", (0.05, 0.3), (-0.4, 0.1, 0.5)),
    )
    robot = load_robot(path, obstacles=obstacles)
    cm = clearance_function(robot.model)
    rng = np.random.default_rng(3)
    gaps = []
    for _ in range(40):
        q = rng.uniform(-2.0, 2.0, robot.n)
        d = np.array(cm.distance(q)).ravel()
        for name in cm.obstacles:
            mine = d[cm.obstacles.index(name)]
            true = least_clearance(robot.model, q[:, None], np.zeros(1))
            # MuJoCo's least over every obstacle is at most this obstacle's; this obstacle's alone:
            m, data = robot.model, mujoco.MjData(robot.model)
            data.qpos[:] = q
            mujoco.mj_kinematics(m, data)
            og = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle:" + name)
            theirs = min(mujoco.mj_geomDistance(m, data, g, og, 10.0, np.zeros(6)) for g in arm_geoms(m)[0])
            if mine > 0:  # the spheres clear: the geoms are clear by at least as much
                assert theirs >= mine - 1e-6, (name, mine, theirs)
                gaps.append(theirs - mine)
            if theirs < 0:  # the geoms touch: so do the spheres
                assert mine < 0, (name, mine, theirs)
            assert true is not None and true.distance <= theirs + 1e-12
    # not far below either: by at most the largest sphere (a capsule's caps over a cylinder's
    # ends) and the soft minimum's most
    spheres = arm_spheres(robot.model).radius
    assert len(gaps) > 40 and max(gaps) < spheres.max() + SOFT_MIN_LENGTH * np.log(len(spheres))


def test_the_optimal_motion_keeps_its_clearance_and_collocation_reaches_the_same_optimum(tmp_path):
    exp = prepare(_six(tmp_path))
    t = np.arange(0.0, 1.0 + 0.5 / CHECK_RATE, 1.0 / CHECK_RATE)
    b = exp.spec.boundary
    line = b.q0[:, None] + (b.qT - b.q0)[:, None] * t
    assert least_clearance(exp.robot.model, line, t).distance < 0  # the straight joint line runs into it
    free = driver.solve(replace(exp.spec, constraints=()), exp.dynamics)
    hit = least_clearance(exp.robot.model, states(exp.spec, free.weights, 1.0, t)[0], t)
    assert hit.distance < 0 and hit.obstacle == "ball"  # so does the optimum without the obstacle

    res = driver.solve(exp.spec, exp.dynamics)
    assert res.converged
    closest = least_clearance(exp.robot.model, states(exp.spec, res.weights, res.T, t)[0], t)
    assert closest.distance >= 0.01 - 1e-5, closest
    kept = exp.spec.constraints[0].distances(states(exp.spec, res.weights, res.T, t)[0]).min()
    assert 0.01 - 1e-5 <= kept < 0.0101  # the clearance binds
    assert res.objective_value > free.objective_value * 1.01

    # the obstacle makes the problem non-convex (from the base motion, through the ball, collocation
    # reaches a minimum on its other side, 4581 against 3457): collocation starts from this motion
    col = collocation.collocate(exp.spec, exp.robot, nodes=100, initial=collocation.guess_from_program(res))
    assert col.converged
    assert abs(res.objective_value - col.objective_value) / col.objective_value < 1e-3


def test_the_standard_motion_into_an_obstacle_is_refused_naming_it(tmp_path):
    base = prepare(TASKS / "task_crx5ia.toml")
    motion = bindings.plan_standard(base)
    m, data = base.robot.model, mujoco.MjData(base.robot.model)
    data.qpos[:] = motion.states(np.array([0.5 * motion.T]))[0][:, 0]
    mujoco.mj_kinematics(m, data)
    wrist = data.geom_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "wrist")]
    text = (TASKS / "task_crx5ia.toml").read_text().replace('"../models/', f'"{MODELS}/')
    text += f'\n[[obstacles]]\nname = "fixture"\nshape = "sphere"\nsize = [0.03]\npos = {list(map(float, wrist))}\n'
    exp = prepare(_task(tmp_path, text))
    with pytest.raises(StandardMotionError, match="runs into obstacle 'fixture'") as info:
        bindings.plan_standard(exp)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("obstacles", "message"),
    [
        (
            BALL.replace("pos = [0.46, -0.02, 0.46]", 'pos = [0.46, -0.02, 0.46]\nframe = "table"'),
            "frame 'table' is not a body of the model",
        ),
        (
            BALL.replace("pos = [0.46, -0.02, 0.46]", 'pos = [0.46, -0.02, 0.46]\nframe = "link3"'),
            "frame 'link3' moves with the arm's joints",
        ),
        (BALL.replace("size = [0.08]", "size = [0.08, 0.1]"), "size: expected 1 finite numbers"),
        (BALL.replace("size = [0.08]", "size = [-0.08]"), "size: every size must be > 0 m"),
        (BALL.replace('"sphere"', '"cone"'), "shape: expected one of sphere, box, capsule"),
        (BALL.replace("distance = 0.01", "distance = -1"), "distance: expected a distance >= 0"),
        (BALL.replace("[[obstacles]]", "[[obstacles]]\ncolour = 1"), "'colour': unknown key"),
        ("\n[clearance]\ndistance = 0.02\n", r"\[clearance\] needs \[\[obstacles\]\]"),
        (
            BALL.replace("pos = [0.46, -0.02, 0.46]", "pos = [0.25, 0.0, 0.63]"),
            "q0: the station is within the clearance of obstacle 'ball'",
        ),
        (
            BALL.replace("pos = [0.46, -0.02, 0.46]", "pos = [0.397, -0.397, 0.78]"),
            "q0: the station is inside obstacle 'ball'",
        ),
    ],
)
def test_bad_obstacles_are_refused_in_one_line(tmp_path, obstacles, message):
    with pytest.raises(InputError, match=message) as info:
        prepare(_six(tmp_path, obstacles, terms=4))
    assert "\n" not in str(info.value)


def test_the_replay_runs_with_contacts_and_a_motion_through_the_obstacle_touches_it(tmp_path):
    from pipeline.io.mcap_geometry import Geometry
    from pipeline.sim import judging

    exp = prepare(_six(tmp_path, terms=8))
    res = driver.solve(exp.spec, exp.dynamics)
    m = exp.robot.model
    before = (int(m.opt.disableflags), m.geom_contype.copy(), m.geom_conaffinity.copy())
    sim = bindings.simulate_experiment(exp, res)
    # the replay turned on the arm's contacts with the obstacle alone, and put the model back
    assert int(m.opt.disableflags) == before[0] and m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert np.array_equal(m.geom_contype, before[1]) and np.array_equal(m.geom_conaffinity, before[2])
    assert sim.contacts == {"on": True, "steps": 0, "first": None}
    assert judging.judge(sim).within
    free = driver.solve(replace(exp.spec, constraints=()), exp.dynamics)
    through = bindings.simulate_experiment(exp, free)
    verdict = judging.judge(through)
    assert through.contacts["steps"] > 0 and not verdict.within
    assert verdict.message().startswith("the replay touched obstacle 'ball'")
    # the recordings draw it: the scene's entity holds the ball beside the base's cylinder
    drawn = Geometry(exp.robot)._primitives(0, None)
    assert (len(drawn["spheres"]), len(drawn["cylinders"])) == (1, 1)
    assert not Geometry(prepare(DATA / "task_6r.toml").robot)._primitives(0, None)["spheres"]


def test_every_leg_of_a_cycle_keeps_the_clearance(tmp_path):
    from pipeline.tasks.cycle import prepare_cycle
    from pipeline.tasks.obstacles import clearance_record

    stations = "[[stations]]\nq = [-45.0, -30.0, 60.0, -45.0, -40.0, -45.0]\n"
    stations += "[[stations]]\nq = [45.0, 50.0, -30.0, 45.0, 50.0, 45.0]\n" + stations
    text = SIX.format(model=DATA / "arm6r.xml", terms=8, obstacles=BALL)
    text = text.replace(text[text.index("[boundary]") : text.index("[program]")], stations)
    cycle = prepare_cycle(_task(tmp_path, text))
    assert len(cycle.legs) == 2
    for leg in cycle.legs:
        r, _ = bindings.solve_experiment(leg.experiment)
        assert r.converged
        record = clearance_record(leg.experiment.task, leg.experiment.robot, r.states, r.T)
        assert record["kept"] and record["least"]["obstacle"] == "ball", record


def test_a_cycle_replays_and_records_each_motion_with_its_payload_and_the_obstacle(tmp_path):
    import json
    import shutil
    import subprocess
    import sys

    stations = "[[stations]]\nq = [-45.0, -30.0, 60.0, -45.0, -40.0, -45.0]\n"
    stations += "[[stations]]\nq = [45.0, 50.0, -30.0, 45.0, 50.0, 45.0]\n" + stations
    stations += "[[legs]]\nT = 1.0\npayload = { mass = 0.5 }\n[[legs]]\nT = 1.0\n"
    text = SIX.format(model=DATA / "arm6r.xml", terms=8, obstacles=BALL)
    task = _task(tmp_path, text.replace(text[text.index("[boundary]") : text.index("[program]")], stations))
    out = tmp_path / "rec"
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "cycle", str(task), "--record", str(out), "--json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    record = json.loads(proc.stdout)
    assert record["within_tolerance"] and len(record["legs"]) == 2
    for leg in record["legs"]:
        assert leg["simulation"]["contacts"] == {"on": True, "steps": 0, "first": None}
        assert leg["clearance"]["kept"]
    rrd = [out / "task_motion1.rrd", out / "task_motion2.rrd"]
    assert set(map(str, rrd)) <= set(record["files"]), record["files"]
    assert (out / "task_motion1.mcap").is_file()
    # the obstacle in both, the payload's body only where it is carried
    data = [p.read_bytes() for p in rrd]
    assert all(b"/base/obstacle\\:ball" in d for d in data)  # its entity, the colon escaped
    assert b"pipeline_payload" in data[0] and b"pipeline_payload" not in data[1]
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent))
    if rerun:
        assert subprocess.run([rerun, "rrd", "verify", *map(str, rrd)], capture_output=True).returncode == 0


def test_a_layout_study_of_a_task_with_obstacles_is_refused_in_one_line(tmp_path):
    import subprocess
    import sys

    task = _six(tmp_path, terms=4)
    proc = subprocess.run([sys.executable, "-m", "pipeline", "layout", str(task)], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip() == f"error: {task}: [[obstacles]]: a layout study does not take obstacles yet"
