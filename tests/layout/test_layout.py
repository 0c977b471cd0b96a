"""Layout studies: the grid and its chunks, the [layout] table, the stations' inverse kinematics
(against forward kinematics, and the workspace's closed form for the 2R arm), and a study's
placements against plain solves of the same task (the nominal one, and a random one written as
its own task file)."""

import json
import math
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import ROOT, TASKS

from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.layout.evaluate import TIMING_COLUMNS
from pipeline.layout.study import Axis, Grid, chunks, layout_table, make_axis

TASK_A = TASKS / "task_a.toml"
A1 = A2 = 0.6096  # the 2R arm's link lengths (models/arm2r.xml)


def same_table(a, b) -> bool:
    """Equal tables, NaN equal to NaN, the timing columns left out."""
    a, b = a.drop(list(TIMING_COLUMNS)), b.drop(list(TIMING_COLUMNS))
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        for u, v in zip(a[name].to_pylist(), b[name].to_pylist(), strict=True):
            if u != v and not (isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v)):
                return False
    return True


# ---------------------------------------------------------------------------------------------
# The grid, its chunks, the [layout] table
# ---------------------------------------------------------------------------------------------


def test_axes_are_checked_in_one_line():
    assert make_axis("--x", -0.2, 0.2, 5).values.tolist() == pytest.approx([-0.2, -0.1, 0.0, 0.1, 0.2])
    for args, words in (
        ((0.2, -0.2, 5), "first < last"),
        ((-0.2, 0.2, 1), "count 1"),
        ((0.0, 0.1, 0), "positive integer"),
        ((0.0, 0.1, True), "positive integer"),
        ((0.0, math.inf, 3), "finite"),
    ):
        with pytest.raises(InputError, match=words) as exc:
            make_axis("--x", *args)
        assert str(exc.value).startswith("--x: ") and "\n" not in str(exc.value)


def test_chunks_cover_the_grid_once_in_chains_from_the_nominal_placement():
    grid = Grid(x=Axis(-0.3, 0.1, 5), z=Axis(0.0, 0.2, 3), yaw=Axis(-10.0, 10.0, 2))
    P = grid.placements()
    assert P.shape == (30, 4)
    assert np.all(P[1:6, 0][:4] == grid.x.values[1:5])  # x varies fastest
    assert grid.nominal_index() is None  # yaw has no 0
    assert Grid(x=Axis(-0.3, 0.1, 5), z=Axis(0.0, 0.2, 3)).nominal_index() == 3
    for size in (2, 3, 32):
        parts = chunks(grid, size)
        seen = sorted(i for c in parts for i in c.order)
        assert seen == list(range(grid.size))
        for c in parts:
            assert len(c.order) <= size and c.parent[0] == -1
            # every placement after the first starts from a neighbour along x on its own line
            for i, p in zip(c.order[1:], c.parent[1:], strict=True):
                assert p in c.order[: c.order.index(i)]
                assert abs(i - p) == 1 and np.all(P[i, 1:] == P[p, 1:])
            # the chain starts at the placement nearest dx = 0
            assert abs(P[c.order[0], 0]) == min(abs(P[i, 0]) for i in c.order)


def test_layout_table_is_parsed_strictly(tmp_path):
    path = tmp_path / "task.toml"
    path.write_text('model = "x.xml"\n[layout]\nx = [-0.2, 0.2, 21]\nyaw = [-30, 30, 7]\nchunk = 8\nstandard = false\n')
    table = layout_table(path)
    assert table.axes["x"] == Axis(-0.2, 0.2, 21) and table.axes["yaw"] == Axis(-30.0, 30.0, 7)
    assert table.chunk == 8 and table.standard is False
    for text, words in (
        ("[layout]\nw = [0, 1, 2]\n", "[layout] 'w': unknown key (expected one of x, y, z, yaw, chunk, standard)"),
        ("[layout]\nx = [0, 1]\n", "[layout] x: expected [first, last, count]"),
        ("[layout]\nz = [1, 0, 3]\n", "[layout] z: expected first < last"),
        ("[layout]\nchunk = 0\n", "[layout] chunk: expected a positive integer"),
        ("[layout]\nstandard = 1\n", "[layout] standard: expected true or false"),
        ("layout = 3\n", "[layout] must be a table"),
    ):
        path.write_text(text)
        with pytest.raises(InputError) as exc:
            layout_table(path)
        assert str(exc.value).startswith(f"{path}: ") and words in str(exc.value), str(exc.value)


# ---------------------------------------------------------------------------------------------
# Stations and their inverse kinematics
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def exp_a():
    from pipeline.tasks.experiment import prepare

    return prepare(TASK_A)


@pytest.fixture(scope="module")
def stations_a(exp_a):
    from pipeline.layout.stations import Stations

    b = exp_a.spec.boundary
    return Stations(exp_a.robot, b.q0, b.qT)


def test_a_placement_turns_about_the_vertical_through_the_base(stations_a):
    st = stations_a
    assert np.allclose(st.up, [0, 0, 1]) and np.allclose(st.base, 0.0)
    Rot, t = st.transform(np.array([0.1, -0.2, 0.3, 90.0]))
    assert np.allclose(Rot @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0])  # x turns into y
    assert np.allclose(Rot @ st.base + t, st.base + np.array([0.1, -0.2, 0.3]))  # the base only moves by the offset
    p, _ = st.target(1, np.array([0.0, 0.0, 0.0, 37.0]))
    assert np.linalg.norm(p - st.base) == pytest.approx(np.linalg.norm(st.poses[1][0] - st.base))


def test_inverse_kinematics_reaches_the_moved_stations_on_the_task_branch(stations_a):
    st = stations_a
    rng = np.random.default_rng(3)
    for _ in range(6):
        placement = np.array([rng.uniform(-0.3, 0.0), 0.0, rng.uniform(-0.2, 0.2), 0.0])
        for k in (0, 1):
            r = st.solve(k, st.nominal[k], np.zeros(4), placement)
            assert r.outcome == "ok", r.note
            assert np.allclose(st.kin.position(r.q), st.target(k, placement)[0], atol=1e-10)
            # the elbow stays on the side it had (sin q2 keeps its sign)
            assert np.sign(np.sin(r.q[1])) == np.sign(np.sin(st.nominal[k][1]))


def test_unlimited_hinges_keep_the_task_s_number_of_turns(stations_a):
    st = stations_a
    n0, nT = st.nominal
    turn = 2 * np.pi
    q0, qT = st.unwind(n0 + np.array([turn, -turn]), nT + np.array([3 * turn, 0.4]), np.array([True, True]))
    assert np.allclose(q0, n0) and np.allclose(qT, nT + np.array([0.0, 0.4]))  # 0.4 rad: under half a turn
    q0, qT = st.unwind(n0 + turn, nT, np.array([False, True]))  # joint 1 has a range: left as it is
    assert np.allclose(q0, n0 + np.array([turn, 0.0])) and np.allclose(qT, nT)


def test_boundary_velocities_move_with_the_stations(stations_a):
    st = stations_a
    qd = np.array([0.3, -0.2])
    placement = np.array([-0.1, 0.0, 0.05, 0.0])
    q = st.solve(0, st.nominal[0], np.zeros(4), placement).q
    qd_new = st.velocity(0, qd, q, placement)
    # an offset keeps the end effector's velocity (in the arm's plane; no rotation)
    assert np.allclose(st.kin.jacobian(q)[1] @ qd_new, st.kin.jacobian(st.nominal[0])[1] @ qd, atol=1e-12)
    assert np.all(st.velocity(0, np.zeros(2), q, placement) == 0.0)


def test_out_of_reach_and_singular_placements_are_named(stations_a):
    st = stations_a
    off_plane = st.solve(0, st.nominal[0], np.zeros(4), np.array([0.0, 0.05, 0.0, 0.0]))
    assert off_plane.outcome == "unreachable" and "off its plane" in off_plane.note
    turned = st.solve(1, st.nominal[1], np.zeros(4), np.array([0.0, 0.0, 0.0, 10.0]))
    assert turned.outcome == "unreachable"
    # station qT moved radially to just inside, and just beyond, the outer circle of the 2R
    # workspace (radius A1 + A2): the first is reachable but singular, the second out of reach
    p = st.poses[1][0]
    u = p / np.linalg.norm(p)
    for gap, outcome in ((-1e-9, "singular"), (1e-4, "unreachable")):
        d = (A1 + A2 + gap - np.linalg.norm(p)) * u
        r = st.solve(1, st.nominal[1], np.zeros(4), np.array([d[0], 0.0, d[2], 0.0]))
        assert r.outcome == outcome, r.note
        assert "station qT" in r.note


def test_inverse_kinematics_of_a_six_joint_arm_keeps_the_tool_orientation():
    from pipeline.layout.stations import Stations
    from pipeline.tasks.experiment import prepare

    exp = prepare(TASKS / "task_puma560.toml")
    b = exp.spec.boundary
    st = Stations(exp.robot, b.q0, b.qT)
    assert st.pose_task and st.square
    placement = np.array([-0.05, 0.03, 0.04, 12.0])  # towards the base: station q0 is 20 deg from stretched
    for k in (0, 1):
        r = st.solve(k, st.nominal[k], np.zeros(4), placement)
        assert r.outcome == "ok", r.note
        p, R = st.kin.pose(r.q)
        p_t, R_t = st.target(k, placement)
        assert np.allclose(p, p_t, atol=1e-10) and np.allclose(R, R_t, atol=1e-10)


def test_a_five_joint_arm_holds_the_moved_position_and_the_nearest_orientation():
    """The PUMA with joint 6 frozen (five joints for a six-dimensional pose, as SO-101's): a moved
    station's position is held exactly and its orientation as nearly as the arm allows, the
    least rotation error among the configurations at that position (SciPy's SLSQP from the
    nominal configuration, the independent reference). Before, the six-row task had no solution
    off the nominal placement and every placement came out ``singular``."""
    from scipy.optimize import minimize

    from pipeline.layout.stations import Stations, _log
    from pipeline.model.robot import load_robot

    robot = load_robot(ROOT / "models" / "puma560.xml", joints=[f"joint{i}" for i in range(1, 6)])
    q0, qT = np.radians([-45.0, 30.0, -110.0, -20.0, 45.0]), np.radians([30.0, 90.0, -170.0, 40.0, 70.0])
    st = Stations(robot, q0, qT)
    assert st.pose_task and st.partial and st.dim == 5 and not st.square
    placement = np.array([-0.04, 0.03, 0.05, 8.0])
    for k in (0, 1):
        r = st.solve(k, st.nominal[k], np.zeros(4), placement)
        assert r.outcome == "ok", r.note
        p_t, R_t = st.target(k, placement)
        assert np.allclose(st.kin.pose(r.q)[0], p_t, atol=1e-10)

        def rotation_error(q, R_t=R_t):
            return float(np.sum(_log(R_t @ st.kin.pose(q)[1].T) ** 2))

        best = minimize(
            rotation_error,
            st.nominal[k],
            method="SLSQP",
            constraints={"type": "eq", "fun": lambda q, p_t=p_t: st.kin.pose(q)[0] - p_t},
            options={"ftol": 1e-14, "maxiter": 500},
        )
        assert best.success and np.allclose(st.kin.pose(best.x)[0], p_t, atol=1e-8)
        assert rotation_error(r.q) > 1e-6  # the moved orientation is not reachable exactly
        assert math.sqrt(rotation_error(r.q)) == pytest.approx(math.sqrt(best.fun), rel=1e-4)


# ---------------------------------------------------------------------------------------------
# A study against plain solves
# ---------------------------------------------------------------------------------------------


def _moved_task(tmp_path, q0_deg, qT_deg):
    text = TASK_A.read_text().replace('"../models/arm2r.xml"', f'"{ROOT / "models" / "arm2r.xml"}"')
    text = re.sub(r"^q0 = .*$", f"q0 = [{float(q0_deg[0])!r}, {float(q0_deg[1])!r}]", text, flags=re.M)
    text = re.sub(r"^qT = .*$", f"qT = [{float(qT_deg[0])!r}, {float(qT_deg[1])!r}]", text, flags=re.M)
    path = tmp_path / "moved.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def study_a(tmp_path_factory):
    out = tmp_path_factory.mktemp("layout_a")
    args = ["layout", str(TASK_A), "--x", "-0.2", "0.1", "4", "--z", "-0.1", "0.1", "3", "--chunk", "3"]
    return out, args


def test_study_placements_equal_plain_solves(study_a, exp_a, tmp_path, capsys):
    from pipeline.solvers import driver
    from pipeline.tasks.bindings import evaluate_standard

    out, args = study_a
    assert main([*args, "--workers", "0", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    table = pq.read_table(out / "layout.parquet")
    cols = table.to_pydict()
    for name in ("dx", "dy", "dz", "dyaw", "outcome", "objective_value", "T", "q0_joint1", "qT_joint2", "weights"):
        assert name in cols
    assert summary["placements"] == table.num_rows == 12
    assert sum(summary["outcomes"].values()) == 12 and summary["outcomes"]["ok"] >= 8
    assert {p.name for p in out.iterdir()} >= {"layout.parquet", "summary.json", "objective.png", "feasibility.png"}
    assert (out / "layout.rrd").stat().st_size > 0
    # the nominal placement is the task itself
    nominal = summary["nominal"]
    assert nominal["placement"] == {"dx": 0.0, "dy": 0.0, "dz": 0.0, "dyaw": 0.0}
    plain = driver.solve(exp_a.spec, exp_a.dynamics)
    assert nominal["objective_value"] == pytest.approx(plain.objective_value, rel=1e-12)
    assert nominal["standard_value"] == pytest.approx(evaluate_standard(exp_a).objective_value, rel=1e-12)
    assert np.allclose([nominal["q0"]["joint1"], nominal["q0"]["joint2"]], exp_a.spec.boundary.q0, atol=1e-12)
    # a placement at random: the plain solve and standard motion of a task file with its configurations
    ok = [i for i, o in enumerate(cols["outcome"]) if o == "ok" and i != nominal["index"]]
    i = int(np.random.default_rng(7).choice(ok))
    q0 = np.degrees([cols["q0_joint1"][i], cols["q0_joint2"][i]])
    qT = np.degrees([cols["qT_joint1"][i], cols["qT_joint2"][i]])
    moved = _moved_task(tmp_path, q0, qT)
    assert main(["solve", str(moved), "--json"]) == 0
    solved = json.loads(capsys.readouterr().out)
    assert cols["objective_value"][i] == pytest.approx(solved["objective_value"], rel=1e-8)
    assert cols["T"][i] == solved["T"]
    assert main(["standard", str(moved), "--json"]) == 0
    std = json.loads(capsys.readouterr().out)
    assert cols["standard_value"][i] == pytest.approx(std["objective_value"], rel=1e-9)
    # best: the least objective among the feasible placements
    feasible = [cols["objective_value"][k] for k in range(12) if cols["feasible"][k]]
    assert summary["best"]["objective_value"] == min(feasible)


def test_resume_keeps_finished_chunks_and_refuses_other_settings(study_a, capsys):
    out, args = study_a
    if not (out / "layout.parquet").exists():
        assert main([*args, "--workers", "0", "--out", str(out)]) == 0
    reference = pq.read_table(out / "layout.parquet")
    chunk_files = sorted((out / "chunks").glob("chunk-*.parquet"))
    assert len(chunk_files) == 6  # 3 rows of 4, each split in 2 (at most 3 per chunk)
    removed = pq.read_metadata(chunk_files[2]).num_rows
    chunk_files[2].unlink()
    (out / "layout.parquet").unlink()
    capsys.readouterr()
    assert main([*args, "--workers", "0", "--out", str(out), "--resume", "--json", "--no-standard"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"error: --out {out}: holds a layout study of another")
    assert "(settings.standard differ)" in err
    assert main([*args, "--workers", "0", "--out", str(out), "--resume", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["chunks_resumed"] == 5 and summary["placements_run"] == removed == 2
    assert same_table(pq.read_table(out / "layout.parquet"), reference)


def test_command_line_errors_are_one_line(tmp_path, capsys):
    for extra, words in (
        (["--x", "-0.1", "0.1", "2.5"], "--x: the count must be a positive integer, got '2.5'"),
        (["--z", "0.1", "-0.1", "3"], "--z: expected first < last"),
        (["--yaw", "a", "1", "3"], "--yaw: not a number"),
        (["--workers", "-1"], "--workers: must be >= 0"),
        (["--multistart"], "--multistart: not used by layout"),
    ):
        assert main(["layout", str(TASK_A), *extra, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
