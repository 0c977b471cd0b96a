"""`retime`: TOPP-RA's fastest timing of a fixed path within the task's limits, against the closed
form of a straight line under velocity and acceleration limits, against the Ritz least time on its
own path, from waypoints, and its refusals."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import MODELS, ROOT

DEG = math.pi / 180.0
Q0, QT = np.array([0.0, 0.0]), np.array([90.0, -60.0])
VEL, ACC = np.array([120.0, 150.0]), np.array([600.0, 800.0])


def _task(tmp_path, extra: str = "", limits: str = "") -> str:
    path = tmp_path / "task.toml"
    path.write_text(
        f'model = "{MODELS / "arm2r.xml"}"\n[boundary]\nq0 = {Q0.tolist()}\nqT = {QT.tolist()}\n{extra}\n'
        '[program]\nT = 1.0\nterms = "bspline"\nn_terms = 48\n'
        f"[limits]\nvelocity = {{ joint1 = {VEL[0]}, joint2 = {VEL[1]} }}\n"
        f"acceleration = {{ joint1 = {ACC[0]}, joint2 = {ACC[1]} }}\n{limits}\n"
    )
    return str(path)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, cwd=ROOT)


def _line_time() -> float:
    """The straight line's fastest rest-to-rest timing: every joint moves in proportion, so the
    path speed is bounded by the tightest joint; a trapezoid (or a triangle) in the path parameter."""
    d = np.abs(QT - Q0) * DEG
    v, a = float(np.min(VEL * DEG / d)), float(np.min(ACC * DEG / d))
    return 1.0 / v + v / a if v * v / a < 1.0 else 2.0 * math.sqrt(1.0 / a)


def test_the_straight_line_is_timed_as_its_closed_form(tmp_path):
    run = _run("retime", _task(tmp_path), "--json", "--out", str(tmp_path / "line.csv"))
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    exact = _line_time()
    # TOPP-RA's grid of 400 intervals and its spline: measured 4.2e-6 above the closed form
    assert out["T"] == pytest.approx(exact, rel=1e-3) and out["T"] >= exact * (1 - 1e-6)
    assert out["limits"]["within_limits"] and out["path"]["kind"] == "straight joint-space line"
    with open(tmp_path / "line.csv", newline="") as f:
        rows = list(csv.reader(f))
    first, last = np.array(rows[1], dtype=float), np.array(rows[-1], dtype=float)
    speeds = [k for k, h in enumerate(rows[0]) if ".velocity" in h]
    assert np.all(first[speeds] == 0) and np.all(last[speeds] == 0)
    assert float(rows[-1][0]) == pytest.approx(out["T"], abs=1e-12)


def test_waypoints_on_the_line_give_the_lines_time(tmp_path):
    s = np.linspace(0.0, 1.0, 7)
    q = (Q0[:, None] + (QT - Q0)[:, None] * s) * DEG
    with open(tmp_path / "path.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "joint2", "joint1"])  # any order, other columns ignored
        for k in range(len(s)):
            w.writerow([k, q[1, k], q[0, k]])
    run = _run("retime", _task(tmp_path), "--path", str(tmp_path / "path.csv"), "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["path"] == {"kind": "waypoints", "file": str(tmp_path / "path.csv"), "count": 7}
    assert out["T"] == pytest.approx(_line_time(), rel=1e-3)


def test_the_least_time_path_is_already_time_optimal(tmp_path):
    """The Ritz least time optimises the path and its timing: TOPP-RA on its path finds the same
    time within 1 % (TOPP-RA's own discretisation), never meaningfully less."""
    task = _task(tmp_path, extra="", limits="")
    solved = _run("solve", task, "--objective", "time", "--json")
    assert solved.returncode == 0, solved.stderr
    (tmp_path / "fastest.json").write_text(solved.stdout)
    T = json.loads(solved.stdout)["T"]
    run = _run("retime", task, "--result", str(tmp_path / "fastest.json"), "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["T"] == pytest.approx(T, rel=1e-2), (out["T"], T)
    assert out["limits"]["within_limits"]


@pytest.mark.parametrize(
    "extra, limits, args, words",
    [
        ("", "jerk = { joint1 = 5000.0 }", (), "not jerk (joint1)"),
        ("qd0 = [10.0, 0.0]", "", (), "retime moves rest to rest"),
        ("", "", ("--path", "/nonexistent/path.csv"), "no such file"),
        ("", "", ("--grid", "3"), "--grid: expected 10 to 100000"),
    ],
)
def test_what_retime_cannot_do_is_refused_in_one_line(tmp_path, extra, limits, args, words):
    run = _run("retime", _task(tmp_path, extra=extra, limits=limits), *args)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("error: ") and words in run.stderr, run.stderr


def test_bad_waypoints_are_refused_in_one_line(tmp_path):
    cases = {
        "header.csv": "time,joint1\n0,0\n1,1\n",  # joint2 missing
        "short.csv": "joint1,joint2\n0,0\n",  # one waypoint
        "nan.csv": "joint1,joint2\n0,0\n1,nan\n",
        "same.csv": "joint1,joint2\n0.5,0.5\n0.5,0.5\n",
    }
    words = {"header.csv": "no column for joint2", "short.csv": "1 waypoint(s)", "nan.csv": "not a finite number"}
    words["same.csv"] = "every waypoint is the same"
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        run = _run("retime", _task(tmp_path), "--path", str(tmp_path / name))
        assert run.returncode == 2 and run.stderr.count("\n") == 1 and words[name] in run.stderr, (name, run.stderr)
