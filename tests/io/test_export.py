"""Export at a controller's rate: written, read back with independent readers (``csv``, NumPy,
``json``), and compared with the plan's own samples; torques also against MuJoCo's ``mj_inverse``.
"""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, TASKS

from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.io import export
from pipeline.model.dynamics import MujocoDynamics
from pipeline.solvers import driver
from pipeline.tasks.experiment import prepare

RATE = 1000.0


@pytest.fixture(scope="module", params=["task_a_prime", "task_cd", "task_rp"])
def solved(request):
    """(experiment, result) of a thesis task (2R, 3R) and of the arm with a slide joint."""
    exp = prepare(TASKS / f"{request.param}.toml")
    return exp, driver.solve(exp.spec, exp.dynamics)


def _reference_times(T: float, rate: float) -> np.ndarray:
    """k / rate up to T, plus T itself: written independently of export.sample_times."""
    t = [k / rate for k in range(int(T * rate) + 2) if k / rate < T - 1e-9]
    return np.array([*t, T])


@pytest.mark.parametrize(
    ("T", "rate", "samples", "last_step"),
    [(0.45, 1000.0, 451, 1e-3), (0.4505, 1000.0, 452, 5e-4), (1.0, 3.0, 4, 1 / 3), (0.7, 3.0, 4, 0.7 - 2 / 3)],
)
def test_sample_times_are_uniform_and_end_at_T(T, rate, samples, last_step):
    t = export.sample_times(T, rate)
    assert t.size == samples
    assert t[0] == 0.0 and t[-1] == T  # exactly T, not T to within round-off
    np.testing.assert_array_equal(t[:-1], np.arange(samples - 1) / rate)
    assert t[-1] - t[-2] == pytest.approx(last_step, rel=1e-9)
    np.testing.assert_allclose(t, _reference_times(T, rate), rtol=0, atol=1e-12)


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_bad_rates_are_refused(rate):
    with pytest.raises(InputError, match="rate must be a positive number"):
        export.sample_times(0.5, rate)


def test_an_export_too_large_is_refused_before_sampling():
    with pytest.raises(InputError, match="exceed the limit"):
        export.check_size(10.0, 1e9, 6)


def _at_rest_ends(z):
    """The motion's first and last velocities and accelerations, 0 where they are round-off of
    zero (within 1e-12 of the quantity's largest value): what the export writes there."""
    z = np.array(z)
    for k in (1, 2):
        scale = np.abs(z[k]).max()
        for end in (0, -1):
            z[k][np.abs(z[k][:, end]) <= 1e-12 * scale, end] = 0.0
    return z


def _expected(exp, result, rate=RATE):
    t = _reference_times(result.T, rate)
    z = _at_rest_ends(result.states(t))
    return t, z, exp.dynamics.torque(z[0], z[1], z[2])


def test_csv_round_trip(solved, tmp_path):
    exp, result = solved
    path = export.export_program(result, exp.robot, tmp_path / "plan.csv")
    t, z, tau = _expected(exp, result)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    names, kinds = exp.robot.joint_names, exp.robot.joint_kinds
    unit = {"hinge": ("rad", "rad/s", "rad/s^2", "N m"), "slide": ("m", "m/s", "m/s^2", "N")}
    expected_header = ["time [s]"] + [
        f"{name}.{q} [{unit[kind][k]}]"
        for k, q in enumerate(("position", "velocity", "acceleration", "effort"))
        for name, kind in zip(names, kinds, strict=True)
    ]
    assert header == expected_header
    n = exp.robot.n
    np.testing.assert_array_equal(body[:, 0], t)
    for k in range(3):  # the text holds the shortest exact form of each float64
        np.testing.assert_array_equal(body[:, 1 + k * n : 1 + (k + 1) * n], z[k].T)
    np.testing.assert_array_equal(body[:, 1 + 3 * n :], tau.T)
    # the boundary conditions of the task, at both ends
    b = exp.spec.boundary
    np.testing.assert_allclose(body[0, 1 : 1 + n], b.q0, atol=1e-12)
    np.testing.assert_allclose(body[-1, 1 : 1 + n], b.qT, atol=1e-12)
    # and the effort columns are the inverse dynamics of the position columns, by MuJoCo
    mj = MujocoDynamics(exp.robot).torque(z[0], z[1], z[2])
    np.testing.assert_allclose(body[:, 1 + 3 * n :], mj.T, atol=1e-6 * max(1.0, np.abs(mj).max()))
    # numpy reads the same file
    loaded = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(loaded, body)


def test_npz_round_trip(solved, tmp_path):
    exp, result = solved
    path = export.export_program(result, exp.robot, tmp_path / "plan.npz", meta={"note": "test"})
    t, z, tau = _expected(exp, result)
    with np.load(path, allow_pickle=False) as data:
        np.testing.assert_array_equal(data["time"], t)
        for key, values in zip(("position", "velocity", "acceleration"), z, strict=True):
            np.testing.assert_array_equal(data[key], values.T)
        np.testing.assert_array_equal(data["effort"], tau.T)
        assert data["joint_names"].tolist() == list(exp.robot.joint_names)
        kinds = exp.robot.joint_kinds
        assert data["position_units"].tolist() == ["rad" if k == "hinge" else "m" for k in kinds]
        assert data["effort_units"].tolist() == ["N m" if k == "hinge" else "N" for k in kinds]
        meta = json.loads(str(data["meta"]))
    assert meta["rate_hz"] == RATE and meta["samples"] == t.size and meta["duration_s"] == result.T
    assert meta["meta"]["note"] == "test" and meta["meta"]["status"] == "converged"


def test_json_and_joint_trajectory_round_trip(solved, tmp_path):
    exp, result = solved
    t, z, tau = _expected(exp, result)
    plain = json.loads(export.export_program(result, exp.robot, tmp_path / "plan.json").read_text())
    assert plain["joint_names"] == list(exp.robot.joint_names)
    assert plain["units"]["time"] == "s" and len(plain["units"]["velocity"]) == exp.robot.n
    np.testing.assert_array_equal(plain["time"], t)
    np.testing.assert_array_equal(np.array(plain["acceleration"]), z[2].T)
    np.testing.assert_array_equal(np.array(plain["effort"]), tau.T)

    # at a rate: uniform samples (without one, waypoints: see the tests below)
    path = export.export_program(result, exp.robot, tmp_path / "plan_ros.json", format="joint-trajectory", rate=RATE)
    msg = json.loads(path.read_text())
    assert set(msg) == {"header", "joint_names", "points", "meta"}  # meta: beside the message
    assert msg["meta"]["sampling"] == {
        "kind": "uniform",
        "rate_hz": RATE,
        "count": t.size,
        "last_step_s": t[-1] - t[-2],
    }
    assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert msg["joint_names"] == list(exp.robot.joint_names)
    assert len(msg["points"]) == t.size
    for k, point in enumerate(msg["points"]):
        assert set(point) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
        stamp = point["time_from_start"]
        assert isinstance(stamp["sec"], int) and isinstance(stamp["nanosec"], int)
        assert 0 <= stamp["nanosec"] < 10**9
        assert stamp["sec"] * 10**9 + stamp["nanosec"] == round(t[k] * 1e9)
    for key, values in (("positions", z[0]), ("velocities", z[1]), ("accelerations", z[2]), ("effort", tau)):
        np.testing.assert_array_equal(np.array([p[key] for p in msg["points"]]), values.T)


def test_cli_exports_a_task_and_a_saved_result_alike(tmp_path, capsys):
    task = str(TASKS / "task_cd.toml")
    assert main(["solve", task, "--json"]) == 0
    saved = tmp_path / "result.json"
    saved.write_text(capsys.readouterr().out)
    for rate in ([], ["--rate", "1000"]):  # waypoints, then uniform samples
        from_task = tmp_path / "from_task.json"
        from_result = tmp_path / "from_result.json"
        assert main(["export", task, "--format", "joint-trajectory", *rate, "--out", str(from_task)]) == 0
        args = ["export", str(saved), "--task", task, *rate, "--format", "joint-trajectory"]
        assert main([*args, "--out", str(from_result)]) == 0
        err = capsys.readouterr().err
        assert ("631 samples at 1000 Hz" in err) == bool(rate) and ("waypoints" in err) != bool(rate)
        a, b = json.loads(from_task.read_text()), json.loads(from_result.read_text())
        assert a["meta"]["source"] == task and b["meta"]["source"] == str(saved)  # the one difference
        assert a["meta"]["sampling"] == b["meta"]["sampling"]
        assert {k: v for k, v in a.items() if k != "meta"} == {k: v for k, v in b.items() if k != "meta"}
        assert sorted(p.name for p in tmp_path.iterdir()) == ["from_result.json", "from_task.json", "result.json"]


def test_cli_writes_csv_on_stdout_and_states_a_short_last_step(capsys):
    # T = 0.8 s at 7 Hz: five whole steps, then a short one of 0.0857 s to end at T
    assert main(["export", str(TASKS / "task_rp.toml"), "--rate", "7"]) == 0
    out, err = capsys.readouterr()
    rows = list(csv.reader(out.splitlines()))
    assert rows[0][0] == "time [s]" and rows[0][2] == "joint2.position [m]"
    times = [float(r[0]) for r in rows[1:]]
    assert times == [k / 7 for k in range(6)] + [0.8]
    assert "7 samples at 7 Hz" in err and "the last step is 0.0857143 s" in err


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--rate", "0"], "--rate: must be > 0"),
        (["--rate", "nan"], "not a finite number"),
        (["--format", "npz"], "needs --out FILE"),
        (["--out", "x.txt"], "cannot tell the format"),
        (["--out", str(ROOT / "README.md" / "x.csv")], "is not a folder"),
        (["--out", str(ROOT)], "is a folder; give a file name"),
        (["--task", str(TASKS / "task_cd.toml")], "--task goes with a saved result"),
        (["--rate", "1e12"], "exceed the limit"),
        (["--format", "xml"], "invalid choice"),
        (["--tolerance", "1e-5"], "--tolerance: sets the waypoints of --format joint-trajectory"),
        (["--format", "joint-trajectory", "--tolerance", "1e-5", "--rate", "100"], "--rate asks for uniform"),
        (["--format", "joint-trajectory", "--tolerance", "1e-12"], "--tolerance: must be >= 1e-09"),
        (["--format", "joint-trajectory", "--tolerance", "-1"], "--tolerance: must be >= 1e-09"),
    ],
)
def test_bad_export_input_is_one_line_and_exit_2(capsys, args, words):
    assert main(["export", str(TASKS / "task_cd.toml"), *args]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_saved_result_needs_its_task_and_takes_no_program_flags(tmp_path, capsys):
    saved = tmp_path / "result.json"
    assert main(["solve", str(TASKS / "task_a_prime.toml"), "--n-terms", "1", "--json"]) == 0
    saved.write_text(capsys.readouterr().out)
    assert main(["export", str(saved)]) == 2
    assert "--task TASK names the task" in capsys.readouterr().err
    assert main(["export", str(saved), "--task", str(TASKS / "task_a_prime.toml"), "--n-terms", "3"]) == 2
    assert "--n-terms: does not apply to a saved result" in capsys.readouterr().err
    # a result of another model is refused by the result loader, naming the key
    assert main(["export", str(saved), "--task", str(TASKS / "task_cd.toml")]) == 2
    assert "joints" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [saved]


def test_a_real_process_exports_without_traceback(tmp_path):
    out = tmp_path / "plan.npz"
    cmd = [sys.executable, "-m", "pipeline", "export", str(TASKS / "task_a_prime.toml"), "--out", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout == "" and run.stderr.startswith(f"wrote {out}: ")
    with np.load(out) as data:
        assert data["position"].shape == (data["time"].size, 2)
    bad = subprocess.run([*cmd[:-2], "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


# ---------------------------------------------------------------------------------------------
# joint-trajectory waypoints: a controller's quintic interpolation reproduces the 1 kHz motion
# ---------------------------------------------------------------------------------------------


def _hermite5(t, times, q, qd, qdd):
    """Quintic Hermite interpolation through positions, velocities and accelerations at
    ``times`` (N,) (arrays (N, n)), at ``t``: the interpolant's (3, n, len(t)). Written from the
    basis functions of the interval [0, 1], independently of the export's code."""
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
    h = (times[k + 1] - times[k])[:, None]
    u = ((t - times[k]) / h[:, 0])[:, None]
    # H0..H5 and their first and second derivatives in u
    H = [
        (1 - 10 * u**3 + 15 * u**4 - 6 * u**5, -30 * u**2 + 60 * u**3 - 30 * u**4, -60 * u + 180 * u**2 - 120 * u**3),
        (u - 6 * u**3 + 8 * u**4 - 3 * u**5, 1 - 18 * u**2 + 32 * u**3 - 15 * u**4, -36 * u + 96 * u**2 - 60 * u**3),
        (
            (u**2 - 3 * u**3 + 3 * u**4 - u**5) / 2,
            (2 * u - 9 * u**2 + 12 * u**3 - 5 * u**4) / 2,
            (2 - 18 * u + 36 * u**2 - 20 * u**3) / 2,
        ),
        (10 * u**3 - 15 * u**4 + 6 * u**5, 30 * u**2 - 60 * u**3 + 30 * u**4, 60 * u - 180 * u**2 + 120 * u**3),
        (-4 * u**3 + 7 * u**4 - 3 * u**5, -12 * u**2 + 28 * u**3 - 15 * u**4, -24 * u + 84 * u**2 - 60 * u**3),
        ((u**3 - 2 * u**4 + u**5) / 2, (3 * u**2 - 8 * u**3 + 5 * u**4) / 2, (6 * u - 24 * u**2 + 20 * u**3) / 2),
    ]
    data = [q[k], h * qd[k], h**2 * qdd[k], q[k + 1], h * qd[k + 1], h**2 * qdd[k + 1]]
    out = [sum(Hi[d] * yi for Hi, yi in zip(H, data, strict=True)) / h**d for d in range(3)]
    return np.stack(out).transpose(0, 2, 1)


@pytest.fixture(scope="module", params=["task_puma560", "task_panda"])
def gallery(request):
    """The PUMA 560's Legendre motion (6 joints), and the Panda's motion of 33 B-spline terms (7
    joints, 32 elements) with its limits dropped (seconds instead of a minute: the same kind of
    motion for the export)."""
    from dataclasses import replace

    exp = prepare(TASKS / f"{request.param}.toml")
    spec = replace(exp.spec, bounds=None) if request.param == "task_panda" else exp.spec
    result = driver.solve(spec, exp.dynamics)
    assert result.converged and (request.param != "task_panda" or result.spec.terms == "bspline")
    return exp, result


def test_joint_trajectory_waypoints_reproduce_the_1khz_motion(gallery, tmp_path):
    exp, result = gallery
    path = export.export_program(result, exp.robot, tmp_path / "ros.json", format="joint-trajectory")
    msg = json.loads(path.read_text())
    points = msg["points"]
    times = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    q, qd, qdd = (np.array([p[key] for p in points]) for key in ("positions", "velocities", "accelerations"))
    t = _reference_times(result.T, RATE)
    exact = result.states(t)
    error = np.abs(_hermite5(t, times, q, qd, qdd) - exact).max(axis=(1, 2))
    sampling = msg["meta"]["sampling"]
    assert sampling["kind"] == "waypoints" and sampling["tolerance"] == export.DEFAULT_TOLERANCE
    assert error[0] <= export.DEFAULT_TOLERANCE, error
    # the velocity and acceleration errors the metadata states (measured between the waypoints)
    stated = [max(sampling["max_error"][key]) for key in ("position", "velocity", "acceleration")]
    assert np.all(error <= 1.05 * np.array(stated) + 1e-12), (error, stated)
    assert len(points) == sampling["count"] and len(points) < t.size / 20  # far below 1 kHz's count
    assert sampling["spacing_s"]["max"] == pytest.approx(np.diff(times).max(), abs=1e-9)
    # a B-spline motion is a quintic between its knots: waypoints on every knot reproduce it exactly
    if result.spec.terms == "bspline":
        edges = result.spec.expansion().breakpoints() * result.T
        assert np.all(np.min(np.abs(times[:, None] - edges[None]), axis=0) < 1e-9)
        assert error[0] < 1e-12
    # rest to rest: the first and last points carry exactly zero velocity (controllers check), and
    # the motion's own accelerations there
    b = exp.spec.boundary
    assert np.all(np.array(b.qd0) == 0) and np.all(np.array(b.qdT) == 0)
    assert np.all(qd[[0, -1]] == 0.0)
    np.testing.assert_allclose(qdd[[0, -1]], result.states(np.array([0.0, result.T]))[2].T, rtol=1e-12, atol=1e-9)


def test_waypoints_failing_the_check_are_halved_until_within(gallery, monkeypatch):
    # placed for 64 times the tolerance (twice the spacing): the check finds the excess and halves
    exp, result = gallery
    plain = export.program_waypoints(result, exp.robot, 1e-6).waypoints
    monkeypatch.setattr(export, "DESIGN_SHARE", 64.0)
    halved = export.program_waypoints(result, exp.robot, 1e-6).waypoints
    assert halved.within and halved.max_error[0].max() <= 1e-6
    if result.spec.terms != "bspline":  # (the knots alone reproduce a B-spline motion)
        assert halved.count != plain.count
    t = _reference_times(result.T, RATE)
    z = result.states(halved.times)
    approx = _hermite5(t, halved.times, z[0].T, z[1].T, z[2].T)
    assert np.abs(approx[0] - result.states(t)[0]).max() <= 1e-6


def test_a_tighter_tolerance_takes_more_waypoints_by_the_sixth_root(gallery):
    exp, result = gallery
    if result.spec.terms == "bspline":
        pytest.skip("a B-spline motion needs its knots whatever the tolerance")
    counts = [export.program_waypoints(result, exp.robot, tol).waypoints.count - 1 for tol in (1e-4, 1e-8)]
    # h ~ tolerance^(1/6): 10^4 tighter is 10^(2/3) = 4.6 times as many intervals (within rounding up)
    assert 3.0 < counts[1] / counts[0] < 6.5, counts
    with pytest.raises(InputError, match="at least 1e-09"):
        export.choose_waypoints(result.states, result.T, 1e-12)
