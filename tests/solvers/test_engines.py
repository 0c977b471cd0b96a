"""Both engines on the same problems: the NumPy reference (sumt's Newton loop over the terms'
Python pieces) and the compiled SUMT stages (the terms' C kernels) solve one NLP, so every
problem the compiled stage takes ends at the same optimum on both (one property per test:
status, value, traveling time, motion)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import TASKS

from pipeline.problem.spec import Bounds
from pipeline.solvers import driver, engine
from pipeline.tasks.experiment import prepare

ENGINES = ("python", "compiled")


def _torque_bounds(exp, spec, share: float) -> Bounds:
    """Every torque limited to ``share`` of its peak in the unconstrained optimum of ``spec``."""
    peak = np.asarray(driver.solve(replace(spec, bounds=None), exp.dynamics).peak_torque)
    lo, hi = np.full((4, exp.robot.n), -np.inf), np.full((4, exp.robot.n), np.inf)
    lo[3], hi[3] = -share * peak, share * peak
    return Bounds(lo, hi)


def _problems() -> dict:
    a = prepare(TASKS / "task_a_prime.toml")
    cd = prepare(TASKS / "task_cd.toml")
    legendre = replace(a.spec, terms="legendre", base="cubic", n_terms=6)
    bspline = replace(a.spec, terms="bspline", base="cubic", n_terms=12)
    limited = _torque_bounds(a, bspline, 0.85)
    speed = Bounds(
        np.array([[-np.inf] * 2, [-4.0] * 2, [-np.inf] * 2, [-np.inf] * 2]),
        np.array([[np.inf] * 2, [4.0] * 2, [np.inf] * 2, [np.inf] * 2]),
    )
    return {
        "effort, fixed T (thesis appendix)": (a, replace(a.spec, n_terms=2)),
        "effort, free T": (a, replace(legendre, free_T=True, T_max=2.0)),
        "energy": (a, replace(legendre, objective="energy")),
        "peak": (a, replace(a.spec, objective="peak", n_terms=2)),
        "effort within torque limits": (a, replace(bspline, bounds=limited)),
        "least time within torque limits": (a, replace(bspline, objective="time", free_T=True, bounds=limited)),
        "least time within a speed limit": (a, replace(bspline, objective="time", free_T=True, bounds=speed)),
        "3R effort, B-splines": (cd, replace(cd.spec, terms="bspline", base="cubic", n_terms=9)),
    }


PROBLEMS = _problems()


@pytest.fixture(scope="module")
def solved() -> dict:
    out = {}
    for name, (exp, spec) in PROBLEMS.items():
        assert engine.compiled_available(spec, exp.dynamics), f"{name}: the compiled stage should take it"
        out[name] = {e: driver.solve(spec, exp.dynamics, engine=e) for e in ENGINES}
    return out


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_both_engines_converge(solved, name):
    runs = solved[name]
    assert [runs[e].status.value for e in ENGINES] == ["converged", "converged"]
    assert [runs[e].extra["engine"] for e in ENGINES] == list(ENGINES)


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_both_engines_reach_one_value_and_time(solved, name):
    py, c = (solved[name][e] for e in ENGINES)
    assert c.objective_value == pytest.approx(py.objective_value, rel=1e-7)
    assert pytest.approx(py.T, rel=1e-7) == c.T


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_both_engines_reach_one_motion(solved, name):
    py, c = (solved[name][e] for e in ENGINES)
    t = np.linspace(0.0, 1.0, 101)
    a, b = py.positions(t * py.T), c.positions(t * c.T)
    assert np.max(np.abs(a - b)) <= 1e-5 * (1.0 + np.max(np.abs(a)))


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_both_engines_take_the_same_newton_steps(solved, name):
    """One algorithm in two languages: the same Newton matrix (at fixed T the exact Hessian where
    positive definite, Gauss-Newton's where not) and the same stages. Before the NumPy engine took
    Gauss-Newton's alone there: 9 steps against 5 on the thesis's appendix, 174 against 160
    within torque limits, and on TALOS's arm 200 without converging a stage the compiled engine
    converged in 147, whose retry then fell into a worse minimum."""
    py, c = (solved[name][e].iterations for e in ENGINES)
    assert abs(py - c) <= 0.02 * max(py, c) + 1, (py, c)
