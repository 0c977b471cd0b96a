"""Cartesian bounds on the end effector: their rows are MuJoCo's own end-effector point and axes
(an independent reference: ``mj_kinematics``), an optimal motion keeps them on the continuous
motion at 1 kHz where they bind, collocation from it reaches the same optimum, and bad bounds are
refused in one line before any work."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import DATA

from pipeline.errors import InputError
from pipeline.model.cartesian import CartesianBound, cartesian_function
from pipeline.model.robot import load_robot
from pipeline.solvers import collocation, driver
from pipeline.tasks.experiment import prepare

TASK = """name = "6R over a table, clear of a wall"
model = "{model}"
[boundary]
q0 = [-45.0, -30.0, 60.0, -45.0, -40.0, -45.0]
qT = [45.0, 50.0, -30.0, 45.0, 50.0, 45.0]
[program]
base = "cubic"
T = 1.0
n_terms = 16
{bounds}
"""
# the obstacle-free optimum's end effector dips to z = -0.038 m and x = 0.033 m: both bind
BOUNDS = """
[[cartesian]]
kind = "above"
normal = [0, 0, 1]
point = [0, 0, 0.05]
[[cartesian]]
kind = "box"
lower = [0.1, -inf, -inf]
upper = [inf, inf, 0.9]
"""


def _task(tmp_path: Path, bounds: str = BOUNDS) -> Path:
    path = tmp_path / "task.toml"
    path.write_text(TASK.format(model=DATA / "arm6r.xml", bounds=bounds))
    return path


def _end_effector(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's end-effector point and frame at the joint positions ``q``."""
    m, d = robot.model, mujoco.MjData(robot.model)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    ee = robot.end_effector
    R = d.xmat[ee.body].reshape(3, 3)
    frame = np.zeros(9)
    mujoco.mju_quat2Mat(frame, ee.quat)
    return d.xpos[ee.body] + R @ ee.point, R @ frame.reshape(3, 3)


def test_the_rows_are_mujocos_end_effector():
    robot = load_robot(DATA / "arm6r.xml")
    bounds = (
        CartesianBound("above", normal=(0.0, 1.0, 2.0), point=(0.1, 0.2, 0.3)),
        CartesianBound("box", lower=(-0.5, -np.inf, 0.0), upper=(0.5, 0.4, np.inf)),
        CartesianBound("cone", axis=(1.0, 0.0, 0.0), direction=(0.0, 0.0, -1.0), angle=30.0),
    )
    fn, labels, owners, _ = cartesian_function(robot.model, robot.end_effector, bounds)
    assert owners == [0, 1, 1, 1, 1, 2] and len(labels) == 6
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, robot.n)
        p, R = _end_effector(robot, q)
        n = np.array([0.0, 1.0, 2.0]) / np.sqrt(5.0)
        expected = [n @ (p - [0.1, 0.2, 0.3]), p[0] + 0.5, 0.5 - p[0], 0.4 - p[1], p[2], -R[2, 0] - np.cos(np.pi / 6)]
        assert np.array(fn(q)).ravel() == pytest.approx(expected, abs=1e-12)


def test_an_optimal_motion_keeps_its_bounds_where_they_bind_and_collocation_agrees(tmp_path):
    exp = prepare(_task(tmp_path))
    free = driver.solve(replace(exp.spec, constraints=()), exp.dynamics)
    res = driver.solve(exp.spec, exp.dynamics)
    assert res.converged and res.objective_value > free.objective_value
    t = np.linspace(0.0, 1.0, 1001)  # 1 kHz
    free_path = np.array([_end_effector(exp.robot, q)[0] for q in free.states(t)[0].T])
    path = np.array([_end_effector(exp.robot, q)[0] for q in res.states(t)[0].T])
    assert free_path[:, 2].min() < 0.0 and free_path[:, 0].min() < 0.05  # the bounds bind
    assert path[:, 2].min() >= 0.05 - 2e-5 and path[:, 0].min() >= 0.1 - 2e-5 and path[:, 2].max() <= 0.9
    assert path[:, 2].min() < 0.0501 and path[:, 0].min() < 0.1001
    col = collocation.collocate(exp.spec, exp.robot, 100, initial=collocation.guess_from_program(res))
    assert col.converged and abs(res.objective_value - col.objective_value) < 1e-3 * col.objective_value


@pytest.mark.parametrize(
    ("bounds", "message"),
    [
        ('[[cartesian]]\nkind = "wall"\n', "kind: expected one of above, box, cone"),
        ('[[cartesian]]\nkind = "above"\nnormal = [0, 0, 1]\n', "point: missing key"),
        ('[[cartesian]]\nkind = "above"\nnormal = [0, 0, 0]\npoint = [0, 0, 0]\n', "normal: cannot be zero"),
        ('[[cartesian]]\nkind = "box"\nlower = [1, 0, 0]\nupper = [0, 1, 1]\n', "lower must be below upper"),
        ('[[cartesian]]\nkind = "box"\nlower = [nan, 0, 0]\nupper = [1, 1, 1]\n', "expected 3 numbers"),
        (
            '[[cartesian]]\nkind = "cone"\naxis = [1, 0, 0]\ndirection = [0, 0, 1]\nangle = 190\n',
            r"angle: expected degrees in \(0, 180\)",
        ),
        ('[[cartesian]]\nkind = "above"\nnormal = [0, 0, 1]\npoint = [0, 0, 0]\nside = 1\n', "'side': unknown key"),
        (
            '[[cartesian]]\nkind = "above"\nnormal = [0, 0, 1]\npoint = [0, 0, 0.45]\n',
            r"qT: the station breaks \[\[cartesian\]\] 1: above the plane",
        ),
    ],
)
def test_bad_cartesian_bounds_are_refused_in_one_line(tmp_path, bounds, message):
    with pytest.raises(InputError, match=message) as info:
        prepare(_task(tmp_path, bounds))
    assert "\n" not in str(info.value)
