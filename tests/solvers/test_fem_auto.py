"""Automatic term count (n_terms = "auto") and finite elements in time (the B-spline family)."""

import json
import math
from dataclasses import replace
from itertools import pairwise

import numpy as np
import pytest
from conftest import ROOT, TASKS

from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.problem.spec import AUTO_TERMS_RTOL, DEFAULT_TERMS, Bounds, ProgramSpec
from pipeline.problem.terms.limits import BOUND_EXCHANGE_RTOL
from pipeline.ritz.expansion import FAMILIES
from pipeline.solvers import auto_terms, driver, result
from pipeline.status import SolveStatus
from pipeline.tasks.experiment import prepare


@pytest.fixture(scope="module")
def a_prime():
    return prepare(TASKS / "task_a_prime.toml")


@pytest.mark.parametrize("family", ["legendre", "bspline"])
def test_automatic_terms_meet_the_stated_accuracy(a_prime, family):
    # the returned optimum is within terms_rtol of a much finer solve (the continuous optimum to
    # far better than 1e-4), and the result says how many terms it used and why
    spec = replace(a_prime.spec, terms=family, base="cubic", n_terms="auto")
    r = driver.solve(spec, a_prime.dynamics)
    assert r.converged and isinstance(r.spec.n_terms, int)
    hist = r.extra["terms_history"]
    fam = FAMILIES[family]
    counts = [h["n_terms"] for h in hist]
    assert counts[0] == fam.first_terms and all(fam.next_terms(a) == b for a, b in pairwise(counts))
    assert counts[-1] == r.spec.n_terms and r.weights.shape == (2, r.spec.n_terms)
    assert r.extra["terms_error_estimate"] <= AUTO_TERMS_RTOL
    fine = driver.solve(replace(spec, terms="legendre", n_terms=40), a_prime.dynamics)
    assert 0 <= (r.objective_value - fine.objective_value) / fine.objective_value <= AUTO_TERMS_RTOL
    d = r.to_dict()
    assert d["auto_terms"] is True and d["n_terms"] == r.spec.n_terms and d["terms_history"] == hist


def test_a_tighter_tolerance_takes_more_terms(a_prime):
    loose = driver.solve(replace(a_prime.spec, terms="legendre", n_terms="auto", terms_rtol=1e-2), a_prime.dynamics)
    tight = driver.solve(replace(a_prime.spec, terms="legendre", n_terms="auto", terms_rtol=1e-8), a_prime.dynamics)
    assert loose.spec.n_terms < tight.spec.n_terms
    assert tight.objective_value <= loose.objective_value


def test_error_estimate_of_a_doubling_sequence():
    # geometric convergence: the last change, extrapolated with the ratio of the last two
    est = auto_terms.terms_error_estimate
    assert est([2.0]) is None
    assert est([2.0, 1.5]) == pytest.approx(0.5 / 1.5)
    f = [1.0 + 0.1, 1.0 + 0.01, 1.0 + 0.001]  # errors 0.1, 0.01, 0.001: one ratio, 0.1: not plainly spectral
    assert est(f) == pytest.approx(0.009 / f[-1])
    f = [1.0 + 0.1, 1.0 + 1e-4, 1.0 + 1e-8]  # one ratio of 0.001: spectral, the tail
    r = (1e-4 - 1e-8) / (0.1 - 1e-4)
    assert est(f) == pytest.approx((1e-4 - 1e-8) * r / (1 - r) / f[-1])
    f = [1.0 + 0.1, 1.0 + 0.02, 1.0 + 0.002, 1.0 + 0.00005]  # ratios 0.22 then 0.024: spectral
    r = (0.002 - 0.00005) / (0.02 - 0.002)
    assert est(f) == pytest.approx((0.002 - 0.00005) * r / (1 - r) / f[-1])
    # the 6-joint least time within velocity and acceleration limits (B-splines, 9 to 65 terms):
    # changes shrinking by 0.25 then 0.11, true error 2.0e-4 against the closed form 0.8093657 s
    lt = [0.8212362541203038, 0.8120818878458161, 0.8097752437047979, 0.809525820461901]
    assert est(lt) >= (lt[-1] - 0.8093657483653908) / 0.8093657483653908
    # no extrapolation where the changes do not shrink fourfold
    g = [1.3, 1.2, 1.15]
    assert est(g) == pytest.approx(0.05 / 1.15)
    assert est([1.0, 1.0 + 1e-15]) == 0.0


def test_auto_is_the_default_and_explicit_counts_are_kept(a_prime):
    assert DEFAULT_TERMS == "auto" and ProgramSpec(a_prime.spec.boundary, 0.69).auto_terms
    # a task file without n_terms gets the automatic count
    exp = prepare(ROOT / "tests" / "data" / "task_6r.toml")
    assert exp.spec.n_terms == "auto"
    # the thesis's task files name their counts: those stay
    assert a_prime.spec.n_terms == 2
    with pytest.raises(InputError, match="number of terms"):
        ProgramSpec(a_prime.spec.boundary, 0.69, n_terms="autox")
    with pytest.raises(InputError, match="number of terms"):
        ProgramSpec(a_prime.spec.boundary, 0.69, n_terms=-1)
    with pytest.raises(ValueError, match="auto"):
        ProgramSpec(a_prime.spec.boundary, 0.69).expansion()


def test_solve_command_reports_the_automatic_count(capsys):
    assert main(["solve", str(TASKS / "task_a_prime.toml"), "--n-terms", "auto", "--terms", "legendre", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["auto_terms"] is True and out["n_terms"] == out["terms_history"][-1]["n_terms"]
    assert len(out["weights"][0]) == out["n_terms"] and out["engine"] in ("compiled", "python")
    assert main(["solve", str(TASKS / "task_a_prime.toml"), "--n-terms", "auto", "--terms", "legendre"]) == 0
    text = capsys.readouterr().out
    assert "automatic, tried 8, 16" in text and "engine" in text
    assert main(["solve", str(TASKS / "task_a_prime.toml"), "--n-terms", "many"]) == 2


def test_free_T_with_automatic_terms(a_prime):
    spec = replace(a_prime.spec, terms="legendre", n_terms="auto", free_T=True)
    r = driver.solve(spec, a_prime.dynamics, T0=0.6)
    assert r.converged and r.spec.free_T
    fixed = driver.solve(replace(spec, free_T=False, T=r.T, n_terms=r.spec.n_terms), a_prime.dynamics)
    assert fixed.objective_value == pytest.approx(r.objective_value, rel=1e-9)


# ---------------------------------------------------------------------------------------------
# finite elements in time
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("m", [5, 9, 17])
def test_bspline_refinement_is_exact(m):
    # the term counts of the automatic sequence double the elements: the space of m terms lies
    # in that of 2m - 1, and refined weights give the same motion
    fam = FAMILIES["bspline"]
    c = np.random.default_rng(m).normal(size=(3, m))
    m2 = fam.next_terms(m)
    c2 = fam.refined(c, m2)
    s = np.linspace(0.0, 1.0, 301)
    a = np.einsum("ij,djk->dik", c, fam.shapes(m, s)[:3])
    b = np.einsum("ij,djk->dik", c2, fam.shapes(m2, s)[:3])
    assert np.max(np.abs(a - b)) < 1e-11 * (1 + np.max(np.abs(a)))


def test_bspline_terms_have_local_support():
    fam = FAMILIES["bspline"]
    edges = fam.breakpoints(33)
    assert len(edges) - 1 == 32
    s = np.linspace(0.0, 1.0, 1001)
    g = fam.shapes(33, s)[:3]
    for j in range(33):
        nz = s[np.any(g[:, j] != 0, axis=0)]
        # a quintic B-spline spans at most 6 elements
        assert nz.max() - nz.min() <= 6 / 32 + 1e-9


def test_warm_start_carries_the_motion_to_more_terms(a_prime):
    # the automatic sequence's warm start: the refined coarse optimum has the coarse value
    spec = replace(a_prime.spec, terms="bspline", base="cubic", n_terms=9)
    r = driver.solve(spec, a_prime.dynamics)
    fam = FAMILIES["bspline"]
    c2 = fam.refined(r.weights, 17)
    v = result.objective_value(replace(spec, n_terms=17), a_prime.dynamics, c2, r.T)
    assert v == pytest.approx(r.objective_value, rel=1e-9)


def _torque_limited(exp, bound):
    from pipeline.problem.limits import apply_overrides

    lim = apply_overrides(
        exp.limits, {"torque": {j: (-b, b) for j, b in zip(exp.robot.joint_names, bound, strict=True)}}
    )
    return lim.bounds()


def test_automatic_terms_go_past_a_count_that_cannot_meet_the_limits(a_prime, monkeypatch):
    # torques at 0.72 of the 9-term optimum's peaks: 9 B-spline terms cannot meet them (phase 1's
    # least violation 0.16 N m), 17 and 33 can; the count goes on instead of stopping at 9
    monkeypatch.setattr(auto_terms, "AUTO_TERMS_MAX", 33)
    spec = replace(a_prime.spec, terms="bspline", base="cubic", n_terms=9)
    bound = 0.72 * np.asarray(driver.solve(spec, a_prime.dynamics).peak_torque)
    res = driver.solve(
        replace(spec, n_terms="auto", terms_rtol=0.05, bounds=_torque_limited(a_prime, bound)), a_prime.dynamics
    )
    history = res.extra["terms_history"]
    assert [h["status"] for h in history] == ["infeasible", "converged", "converged"]
    assert history[0]["least_violation"] > 0.01
    assert res.converged and res.spec.n_terms == 33
    # the estimate comes from the counts that met the limits only
    assert res.extra["terms_error_estimate"] == pytest.approx(
        abs(history[2]["objective_value"] - history[1]["objective_value"]) / history[2]["objective_value"]
    )
    t = np.linspace(0.0, res.T, 20001)
    assert np.all(np.max(np.abs(res.torques(t)), axis=1) <= bound * (1 + 2 * BOUND_EXCHANGE_RTOL))


def test_automatic_terms_stop_early_where_no_motion_meets_the_limits(a_prime):
    # joint 2's position range starts 0.1 rad past its first workstation: no motion of any count
    # meets it, the least violation does not fall, and the count stops after two, infeasible
    q0 = a_prime.spec.boundary.q0
    lo, hi = np.full((4, 2), -np.inf), np.full((4, 2), np.inf)
    lo[0, 1] = q0[1] + 0.1
    spec = replace(a_prime.spec, terms="bspline", base="cubic", n_terms="auto", bounds=Bounds(lo, hi))
    res = driver.solve(spec, a_prime.dynamics)
    history = res.extra["terms_history"]
    assert res.status.value == "infeasible" and len(history) == 2
    v = [h["least_violation"] for h in history]
    assert v[0] == pytest.approx(0.1, rel=0.05) and v[1] > auto_terms.VIOLATION_SHRINK * v[0]
    assert "meets no motion within the limits" in res.message and "least violation" in res.message


def test_automatic_terms_keep_the_next_start_inside_the_allowed_range_of_T(a_prime):
    # T in (0.3, 0.3101) s, and the least time within the torques is about 0.345 s: every count is
    # infeasible, phase 1's T lies past T_max, and the next count starts from the last valid T
    # (it was refused as a starting time outside the range)
    lo, hi = np.full((4, 2), -np.inf), np.full((4, 2), np.inf)
    hi[3] = [120.0, 60.0]
    lo[3] = -hi[3]
    spec = replace(
        a_prime.spec,
        objective="time",
        free_T=True,
        T=0.31,
        T_min=0.3,
        T_max=0.3101,
        terms="bspline",
        base="cubic",
        n_terms="auto",
        bounds=Bounds(lo, hi),
    )
    res = driver.solve(spec, a_prime.dynamics)
    assert res.status.value == "infeasible" and len(res.extra["terms_history"]) >= 2


def test_a_slowly_converging_sequence_is_not_reported_as_settled():
    """A motion that rides its limits converges algebraically: changes that shrink by 0.8 per
    doubling leave 4 times the last change to go (the geometric tail), which is what is reported,
    not the last change (a 6-joint least time stopped at an estimate of 4e-5 with a true error of
    6e-4); changes that do not shrink give no bound at all."""
    est = auto_terms.terms_error_estimate
    f = [1.3, 1.2, 1.12]  # changes 0.1, 0.08: rho 0.8
    assert est(f) == pytest.approx(0.08 * 0.8 / 0.2 / 1.12)
    errors = 0.5 * 0.8 ** np.arange(12)  # the exact geometric model: the estimate is the true error
    values = list(1.0 + errors)
    assert est(values) == pytest.approx(errors[-1] / values[-1], rel=1e-9)
    assert est([1.0, 1.1, 1.3]) == math.inf


def test_automatic_terms_stop_before_a_count_beyond_the_memory_budget(a_prime, monkeypatch):
    """The next count's memory beyond the budget ends the sequence with the last result and
    ``terms_not_settled`` saying why (B-splines on the PUMA reached 511 terms, 11.7 GiB, and the
    whole solve ended in that error, its 255-term result lost)."""
    from pipeline.solvers import driver as drv

    monkeypatch.setattr(drv, "_refusal", lambda spec: "needs about 99 GiB" if spec.n_terms > 16 else None)
    spec = replace(a_prime.spec, terms="legendre", base="cubic", n_terms="auto", terms_rtol=1e-14)
    r = drv.solve(spec, a_prime.dynamics)
    assert r.status is SolveStatus.TERMS_NOT_SETTLED and r.spec.n_terms == 16
    assert r.message.startswith("automatic terms stopped at 16 per joint") and r.message.endswith("needs about 99 GiB")
    assert [h["n_terms"] for h in r.extra["terms_history"]] == [8, 16]
