"""The benchmark's machinery (no timing is asserted: speed is measured by `bench`, not tested):
the search for the smallest sufficient mesh, the interleaved timer, one case end to end on
small meshes, and the FDDP peer's problem against the Ritz optimum."""

import json
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROOT, TASKS

from pipeline import bench
from pipeline.bench import compare, fresh, limits, mesh, timing
from pipeline.solvers import driver
from pipeline.tasks.experiment import prepare


def test_smallest_sufficient_finds_the_boundary_within_the_granularity():
    calls = []

    def error(N):
        calls.append(N)
        return 1.0 / N**4  # falls with N

    target = 1.0 / 137.0**4
    for guess in (20, 137, 300):
        known = {}
        N = bench.smallest_sufficient(error, target, guess, 3, 400, known)
        assert error(N) <= target  # sufficient
        assert N <= 137 * (1 + bench.MESH_GRANULARITY) + 1  # and nearly the smallest
        below = [k for k, e in known.items() if e > target]
        assert max(below) >= N * (1 - bench.MESH_GRANULARITY) - 1  # a tried mesh just below fails
    assert bench.smallest_sufficient(error, 1e-30, 50, 3, 400, {}) is None  # beyond the largest mesh
    assert bench.smallest_sufficient(error, 1.0, 50, 3, 400, {}) == 3


def test_predicted_mesh_follows_the_order():
    known = {50: 1e-4, 100: 6.25e-6}
    assert mesh.predicted_size(known, 6.25e-6, 4.0) == 100
    assert mesh.predicted_size(known, 1e-4 / 16, 4.0) == pytest.approx(100, abs=1)


def test_interleaved_reports_medians_of_every_solver(monkeypatch):
    monkeypatch.setattr(timing, "MIN_REPEATS", 3)
    monkeypatch.setattr(timing, "MIN_SECONDS", 0.0)
    order = []
    out = bench.interleaved({"a": lambda: order.append("a"), "b": lambda: order.append("b")})
    assert order[:4] == ["a", "b", "a", "b"]  # interleaved, round by round
    assert out["a"]["repeats"] == out["b"]["repeats"] == 3
    assert out["a"]["seconds"] >= 0 and out["a"]["cpu_seconds"] >= 0


def test_one_case_end_to_end(monkeypatch):
    # small meshes and few repeats: the plumbing, not the numbers
    monkeypatch.setattr(compare, "REFINE_NODES", (20, 40, 80))
    monkeypatch.setattr(timing, "MIN_REPEATS", 2)
    monkeypatch.setattr(timing, "MIN_SECONDS", 0.0)
    monkeypatch.setattr(mesh, "MESH_MAX", 120)
    monkeypatch.setattr(fresh, "FRESH_RUNS", 2)
    exp = prepare(TASKS / "task_a.toml")
    result = bench.run([bench.BenchCase("A", exp, 0.45)], with_scaling=False, with_limits=False)
    c = result["cases"][0]
    ref = c["reference"]
    assert ref["nodes"] == [20, 40, 80] and ref["converged"]
    r = c["ritz"]
    assert r["family"] == bench.RECOMMENDED_FAMILY and r["terms"] == r["terms_history"][-1]["n_terms"]
    assert r["relative_error"] == pytest.approx(abs(r["objective"] - ref["value"]) / ref["value"])
    # the collocation mesh reported is as accurate as the Ritz value (or the reference's floor)
    col = c["collocation"]
    if col["nodes"] is not None:
        assert col["relative_error"] <= c["equal_accuracy"]
        assert c["speedup"] == pytest.approx(col["seconds"] / r["seconds"])
    a = c["at_target"]
    assert a["ritz"]["relative_error"] <= bench.ACCURACY and a["collocation"]["relative_error"] <= bench.ACCURACY
    text = bench.format_table(result)
    assert "At equal accuracy" in text and "At the target accuracy" in text and c["task"] in text
    first = result["fresh_process"]  # speed is the benchmark's to report, not a test's to assert
    assert first["runs"] == 2 and first["fresh_solve_seconds"] > 0 and first["warm_solve_seconds"] > 0
    assert first["ratio"] == pytest.approx(first["fresh_solve_seconds"] / first["warm_solve_seconds"])
    assert "fresh process" in text and "outside its solve" in text


def test_within_limits_both_solvers_keep_the_same_limits_at_equal_accuracy(monkeypatch):
    # small meshes and few repeats: the plumbing and the comparison's rules, not the speed
    monkeypatch.setattr(limits, "LIMITS_REFINE_NODES", (20, 40, 80))
    monkeypatch.setattr(limits, "LIMITS_TERMS", 16)
    monkeypatch.setattr(timing, "MIN_REPEATS", 1)
    monkeypatch.setattr(timing, "MIN_SECONDS", 0.0)
    monkeypatch.setattr(mesh, "MESH_MAX", 120)
    exp = prepare(TASKS / "task_a_prime.toml")
    case = bench.BenchCase("A'", exp, exp.spec.T)
    out = bench.run_limits_case(case)
    assert set(out["problems"]) == {"effort", "time"}
    assert len(out["limit"]["torque_limits"]) == 2
    for kind, row in out["problems"].items():
        r, col, ref = row["ritz"], row["collocation"], row["reference"]
        assert r["status"] == "converged" and r["within_limits"], kind
        assert r["relative_error"] == pytest.approx(abs(r["objective"] - ref["value"]) / abs(ref["value"]))
        # a restriction of collocation's space within the same limits: not below the reference
        assert r["objective"] >= ref["value"] * (1 - max(1e-6, ref["relative_error_estimate"])), kind
        if col["nodes"] is not None:
            assert col["relative_error"] <= row["equal_accuracy"]
            assert row["speedup"] == pytest.approx(col["seconds"] / r["seconds"])
    assert out["problems"]["time"]["ritz"]["T"] < exp.spec.T  # the least time within the limits
    assert "within limits" in bench.format_table({**_empty_result(), "limits": [out]})


def test_a_ritz_solve_that_fails_within_limits_is_reported_not_timed_again(monkeypatch):
    from pipeline.status import SolveStatus

    monkeypatch.setattr(limits, "LIMITS_REFINE_NODES", (20, 40, 80))
    monkeypatch.setattr(limits, "LIMITS_TERMS", 8)
    calls = []
    real = driver.solve

    def failing(spec, dyn, *args, **kwargs):
        r = real(spec, dyn, *args, **kwargs)
        if spec.bounds is None:
            return r  # the unconstrained solve that sets the limits
        calls.append(spec.objective)
        return replace(r, status=SolveStatus.INFEASIBLE)

    monkeypatch.setattr(driver, "solve", failing)
    exp = prepare(TASKS / "task_a_prime.toml")
    out = bench.run_limits_case(bench.BenchCase("A'", exp, exp.spec.T))
    assert sorted(calls) == ["effort", "time"]  # one solve each: no timing rounds of a failure
    for row in out["problems"].values():
        assert row["ritz"]["status"] == "infeasible" and row["ritz"]["repeats"] == 1
        assert row["collocation"]["nodes"] is None and "no accuracy to match" in row["collocation"]["reason"]
        assert "speedup" not in row
    text = bench.format_table({**_empty_result(), "limits": [out]})
    assert "speed-up - (the Ritz solve ended infeasible" in text


def _empty_result() -> dict:
    return {
        "cases": [],
        "scaling": [],
        "machine": bench.machine(),
        "backend": "c",
        "settings": {"accuracy": bench.ACCURACY},
        "all_targets_met": False,
    }


def test_scaling_rows_cover_both_families(monkeypatch):
    monkeypatch.setattr(timing, "MIN_REPEATS", 1)
    monkeypatch.setattr(timing, "MIN_SECONDS", 0.0)
    exp = prepare(TASKS / "task_cd.toml")
    rows = bench.scaling(bench.BenchCase("CD", exp, 0.63, True), terms=(8, 80))
    fams = {(r["family"], r["terms"]) for r in rows}
    assert fams == {("bspline", 8), ("legendre", 8), ("bspline", 80)}  # the dense family stops at 64
    assert all(r["banded"] == (r["family"] == "bspline") for r in rows)
    assert all(r["variables"] == 3 * r["terms"] for r in rows)


@pytest.mark.skipif(not bench.peers_available(), reason="crocoddyl and pin are not installed (pip install .[peers])")
@pytest.mark.parametrize("task", [TASKS / "task_a.toml", ROOT / "tests" / "data" / "task_6r.toml"])
def test_fddp_peer_solves_the_same_problem(task):
    # Crocoddyl's FDDP on Pinocchio's model of the MJCF file (gravity from MuJoCo, armature in
    # the model, joint damping through the actuation): its effort approaches the Ritz optimum as
    # the horizon grows (piecewise-constant torques: error ~ dt^2), end state within its cost
    exp = prepare(task)
    T = exp.spec.T
    r = driver.solve(replace(exp.spec, n_terms="auto", terms="legendre"), exp.dynamics)
    errors = []
    for N in (50, 100):
        out = bench.FddpCase(exp, T, N, 1e8).solve()
        assert out["converged"] and out["terminal_residual"] < 1e-3
        errors.append(abs(out["effort"] - r.objective_value) / r.objective_value)
    assert errors[1] < errors[0] < 2e-3
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.35)  # second order in dt


def test_peer_weight_follows_the_accuracy():
    assert bench.peer_terminal_weight(5e-4) == 1e8  # the floor: 1e4 / 5e-4 = 2e7 is below it
    assert bench.peer_terminal_weight(1e-6) == pytest.approx(1e10)
    assert bench.peer_terminal_weight(1e-9) == 1e12
    assert np.isfinite(bench.peer_terminal_weight(0.0))


def test_bench_measures_the_layout_on_the_2r_task_and_a_six_joint_gallery_arm(monkeypatch, capsys):
    # the command's plumbing (the rates themselves take minutes): both studies, the gallery's grid
    # of 16 placements every one of which the PUMA reaches on its task's branch
    import pipeline.bench.layout as layout_bench
    from pipeline.cli import bench as bench_cli
    from pipeline.cli import main
    from pipeline.layout.evaluate import bind
    from pipeline.layout.study import Study, file_sha256

    calls = []

    def rates(task, grid=layout_bench.DEFAULT_GRID, log=None, **_kw):
        calls.append((Path(task).name, grid))
        return {"task": Path(task).name, "placements": 1, "serial": {"placements_per_second": 1.0}, "dask": []}

    monkeypatch.setattr(layout_bench, "layout_rates", rates)
    monkeypatch.setattr(bench, "run", lambda cases, **_kw: {"cases": []})
    assert main(["bench", "--task", str(TASKS / "task_a.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["layout"]["task"] == "task_a.toml" and out["layout_gallery"]["task"] == "task_puma560.toml"
    assert [c[0] for c in calls] == ["task_a.toml", "task_puma560.toml"]
    grid = calls[1][1]
    assert grid == layout_bench.GALLERY_GRID
    path = bench_cli.LAYOUT_GALLERY_TASK
    study = Study(str(path), file_sha256(path), {}, grid, 4, True)
    bound = bind(study)
    assert study.size == len(bound.placements) == 16
    st = bound.stations
    for placement in bound.placements:  # inverse kinematics only: both stations reached
        assert all(st.solve(k, st.nominal[k], np.zeros(4), placement).outcome == "ok" for k in (0, 1))


def test_target_met_is_judged_at_the_accuracy_target_alone():
    case = {"ritz": {"within_target": True}, "speedup": 100.0, "at_target": {"speedup": 9.0}}
    assert not bench.target_met(case)  # the speed-up at equal accuracy (a finer one) is not judged
    case["at_target"]["speedup"] = bench.SPEEDUP_TARGET
    assert bench.target_met(case)
    assert not bench.target_met({**case, "ritz": {"within_target": False}})  # automatic terms short of it
    assert not bench.target_met({"ritz": {"within_target": True}, "speedup": 100.0})  # nothing within it


def test_the_estimate_counts_what_will_run():
    def case(name, n, scaling=False):
        return bench.BenchCase(name, SimpleNamespace(robot=SimpleNamespace(n=n)), 1.0, scaling)

    cases = [case("2R", 2), case("3R", 3, True), case("9R", 9)]
    full = bench.estimate(cases, False, True, True, 2)
    assert (full.cases, full.scaling, full.limits, full.layout) == (3, 1, 2, 2)
    bare = bench.estimate(cases, True, False, False, 0)
    assert (bare.scaling, bare.limits, bare.layout) == (0, 0, 0) and 0 < bare.seconds < full.seconds
    assert bench.estimate(cases[:1], False, False, False, 0).seconds < bare.seconds
    for e in (full, bare):
        line = e.line()
        assert "\n" not in line and line.startswith("bench: ") and "estimated" in line
    assert "FDDP" in bare.line() and "FDDP" not in full.line()  # what it does not count, said


def test_the_least_time_within_speed_and_acceleration_limits_is_held_against_its_closed_form(monkeypatch):
    """The closed form (trapezoids and triangles), checked by hand; the bench row's true errors
    are distances from it, and it says whether each estimate bounds its error (the plumbing:
    small allowances; speed is the benchmark's to report)."""
    from pipeline.bench import kinematic

    v, a = np.array([2.0, 1.0]), np.array([4.0, 4.0])
    least, own = kinematic.closed_form(np.zeros(2), np.array([3.0, 0.1]), v, a)
    assert own[0] == pytest.approx(3.0 / 2.0 + 2.0 / 4.0)  # a trapezoid: 3 rad >= v^2 / a = 1
    assert own[1] == pytest.approx(2.0 * np.sqrt(0.1 / 4.0))  # a triangle: 0.1 < 0.25
    assert least == pytest.approx(2.0)
    monkeypatch.setattr(kinematic, "KINEMATIC_TERMS_SECONDS", 2.0)
    monkeypatch.setattr(kinematic, "KINEMATIC_MESHES", (25, 50))
    exp = prepare(TASKS / "task_a_prime.toml")
    row = kinematic.run_kinematic_case(bench.BenchCase("A'", exp, 0.69))
    b = exp.spec.boundary
    assert row["closed_form_T"] == pytest.approx(
        kinematic.closed_form(b.q0, b.qT, np.full(2, np.pi), np.full(2, 8.0))[0]
    )
    for r in row["ritz"]:
        assert r["T"] >= row["closed_form_T"] * (1 - 1e-6)  # nothing beats the least time
        assert r["relative_error"] == pytest.approx(abs(r["T"] - row["closed_form_T"]) / row["closed_form_T"])
        est = r["error_estimate"]
        assert r["estimate_bounds_error"] == (est is not None and r["relative_error"] <= est)
    assert all(c["status"] == "converged" for c in row["collocation"])
    text = "\n".join(kinematic.kinematic_lines(row))
    assert "closed form" in text and "legendre" in text and "bspline" in text
