"""Jerk limits: the third derivative of every base and family, the jerk bound's derivatives in the
Ritz NLP, and the least time within velocity, acceleration and jerk limits against Ruckig's
closed-form jerk-limited time-optimal motion (the smoothing MoveIt 2 applies), by the Ritz solve
and by collocation, each keeping every limit on the continuous motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import MODELS

from pipeline.problem.limits import usage
from pipeline.problem.spec import Bounds
from pipeline.ritz import quadrature
from pipeline.ritz.expansion import Boundary, Expansion
from pipeline.solvers import collocation, driver, nlp
from pipeline.tasks.experiment import prepare

DEG = np.pi / 180.0
# the 2R arm, rest to rest, velocity, acceleration and jerk limits only (the arm has no torque limit)
Q0, QT = np.array([0.0, 0.0]), np.array([90.0, -60.0])
VEL, ACC, JERK = np.array([120.0, 150.0]), np.array([600.0, 800.0]), np.array([6000.0, 8000.0])
RUCKIG_RTOL = 5e-3  # the bound: the least time within 0.5 % of Ruckig's


@pytest.mark.parametrize(
    "base, family", [("quintic", "legendre"), ("quintic", "bspline"), ("quintic", "poly"), ("cubic", "trig")]
)
def test_the_jerk_is_the_derivative_of_the_acceleration(base, family):
    b = Boundary(np.array([0.0, 1.0]), np.array([1.0, -1.0]), np.array([0.3, 0.0]), np.array([0.0, 0.2]))
    e = Expansion(b, base, family, 7)
    c = np.random.default_rng(1).normal(size=(2, 7))
    T, h = 1.7, 1e-5
    t = np.linspace(0.05, 1.6, 9) + 0.013  # off the B-spline knots
    fd = (e.evaluate(c, T, t + h)[2] - e.evaluate(c, T, t - h)[2]) / (2 * h)
    jerk = e.jerk(c, T, t)
    assert np.max(np.abs(fd - jerk)) <= 1e-7 * np.max(np.abs(jerk))


def _task(tmp_path, jerk=True, objective="time"):
    path = tmp_path / "task.toml"
    rows = [
        f'model = "{MODELS / "arm2r.xml"}"',
        "[boundary]",
        f"q0 = {Q0.tolist()}",
        f"qT = {QT.tolist()}",
        "[program]",
        "T = 1.0",
        f'objective = "{objective}"',
        'terms = "bspline"',
        "n_terms = 48",
        "[limits]",
        f"velocity = {{ joint1 = {VEL[0]}, joint2 = {VEL[1]} }}",
        f"acceleration = {{ joint1 = {ACC[0]}, joint2 = {ACC[1]} }}",
    ]
    if jerk:
        rows.append(f"jerk = {{ joint1 = {JERK[0]}, joint2 = {JERK[1]} }}")
    path.write_text("\n".join(rows) + "\n")
    return path


def _ruckig_duration() -> float:
    ruckig = pytest.importorskip("ruckig")
    inp = ruckig.InputParameter(2)
    inp.current_position, inp.target_position = (Q0 * DEG).tolist(), (QT * DEG).tolist()
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0, 0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
        (VEL * DEG).tolist(),
        (ACC * DEG).tolist(),
        (JERK * DEG).tolist(),
    )
    traj = ruckig.Trajectory(2)
    assert ruckig.Ruckig(2).calculate(inp, traj) == ruckig.Result.Working
    return float(traj.duration)


def test_the_jerk_bound_has_exact_derivatives_with_free_T(tmp_path):
    exp = prepare(_task(tmp_path))
    spec = replace(exp.spec, n_terms=3, terms="legendre", hessian="exact")
    rule = quadrature.gauss_legendre(24)
    problem = nlp.MotionNLP(spec, exp.dynamics, rule.s, rule.w)
    assert any(t.name == "bounds qddd" for t in problem.terms)
    rng = np.random.default_rng(0)
    x = problem.start(rng.normal(size=(2, 3)), 0.9)
    ev = problem.evaluate(x, 2)
    mu = np.random.default_rng(1).normal(size=ev.g.size)
    H = ev.hess(0.0, mu, np.zeros(0))
    for a in range(problem.n):
        step = 1e-6 * max(1.0, abs(x[a]))
        e = np.zeros(problem.n)
        e[a] = step
        ep, em = problem.evaluate(x + e, 1), problem.evaluate(x - e, 1)
        assert ev.dg[:, a] == pytest.approx((ep.g - em.g) / (2 * step), rel=1e-6, abs=1e-6)
        column = ((ep.dg - em.dg) / (2 * step)).T @ mu
        assert H[:, a] == pytest.approx(column, rel=1e-5, abs=1e-5 * (1 + np.max(np.abs(column))))


def _within_limits(exp, states, T, jerks=None):
    u = usage(exp.limits, states, exp.dynamics, T, jerks=jerks)
    assert u.within_limits, u.describe()
    for kind in ("velocity", "acceleration", "jerk"):
        assert np.max(u.use[kind]) > 0.999, kind  # the least time rides each kind on some joint
    return u


def test_the_least_time_within_kinematic_limits_is_ruckigs(tmp_path):
    exp = prepare(_task(tmp_path))
    r = driver.solve(exp.spec, exp.dynamics)
    assert r.converged
    best = _ruckig_duration()
    assert best <= r.T <= best * (1 + RUCKIG_RTOL), (r.T, best)
    _within_limits(exp, r.states, r.T, r.jerks)
    # the same usage from the accelerations by differences (what a sampled motion gets), to a tenth
    # of the limits' own tolerance (measured 7e-6 across the B-spline's knots)
    fd = usage(exp.limits, r.states, exp.dynamics, r.T)
    assert fd.use["jerk"] == pytest.approx(
        usage(exp.limits, r.states, exp.dynamics, r.T, jerks=r.jerks).use["jerk"], rel=1e-5
    )


def test_collocation_bounds_the_jerk_everywhere_and_agrees_with_ruckig(tmp_path):
    exp = prepare(_task(tmp_path))
    col = collocation.collocate(exp.spec, exp.robot, 100)
    assert col.converged
    best = _ruckig_duration()
    assert best * (1 - 1e-6) <= col.T <= best * (1 + 1e-3), (col.T, best)
    # its acceleration is quadratic on every interval: its slope at the interval ends bounds it
    h = np.diff(col.t)
    a0, am, a1 = col.qdd[:, :-1], col.qdd_mid, col.qdd[:, 1:]
    slopes = np.concatenate([(4 * am - 3 * a0 - a1) / h, (a0 - 4 * am + 3 * a1) / h], axis=1)
    assert np.all(np.abs(slopes) <= (JERK * DEG)[:, None] * (1 + 1e-6))


def test_a_jerk_limit_shapes_a_fixed_T_effort_optimum(tmp_path):
    """At fixed T the effort optimum of the 2R task, with a jerk limit at 0.6 of its free jerk:
    the optimum keeps it on the continuous motion and costs more; the jerk rides its bound on
    arcs, where the acceleration has kinks, so both solvers converge slowly (measured: Ritz with
    24 / 48 / 96 B-spline terms 4323.1 / 4300.6 / 4289.8, collocation on 100 / 200 / 400 points
    4292.3 / 4287.1 / 4285.3): the Ritz value falls with the terms towards collocation's."""
    exp = prepare(_task(tmp_path, objective="effort"))
    spec = replace(exp.spec, objective="effort", free_T=False, T=0.6, n_terms=24)
    free = driver.solve(replace(spec, bounds=None), exp.dynamics)
    jerk_free = np.max(np.abs(free.jerks(np.linspace(0, spec.T, 2001))), axis=1)
    limit = 0.6 * jerk_free
    lo, hi = np.full((5, 2), -np.inf), np.full((5, 2), np.inf)
    lo[4], hi[4] = -limit, limit
    spec = replace(spec, bounds=Bounds(lo, hi))
    coarse, fine = (driver.solve(replace(spec, n_terms=m), exp.dynamics) for m in (24, 48))
    assert coarse.converged and fine.converged
    assert free.objective_value < fine.objective_value < coarse.objective_value
    for r in (coarse, fine):
        jerk = np.max(np.abs(r.jerks(np.linspace(0, spec.T, 20001))), axis=1)
        assert np.all(jerk <= limit * (1 + 1e-4))
    col = collocation.collocate(spec, exp.robot, 400)
    assert col.converged and col.objective_value == pytest.approx(fine.objective_value, rel=5e-3)
    assert col.objective_value < fine.objective_value
