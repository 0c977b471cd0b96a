"""Motion-program solves: exact derivatives, the thesis's reproducible tables, invariants."""

from dataclasses import replace
from itertools import pairwise

import mujoco
import numpy as np
import pytest
from conftest import TASKS

from pipeline.ritz import quadrature
from pipeline.solvers import driver, multistart, nlp, result
from pipeline.status import SolveStatus
from pipeline.tasks.experiment import prepare


@pytest.fixture(scope="module")
def a_prime():
    return prepare(TASKS / "task_a_prime.toml")


@pytest.fixture(scope="module")
def cd():
    return prepare(TASKS / "task_cd.toml")


def _nlp(exp, **changes):
    spec = replace(exp.spec, **changes)
    if spec.objective == "peak":
        return nlp.MotionNLP(spec, exp.dynamics, quadrature.chebyshev_lobatto(21), None)
    rule = quadrature.gauss_legendre(24)
    return nlp.MotionNLP(spec, exp.dynamics, rule.s, rule.w)


@pytest.mark.parametrize("objective", ["effort", "abs", "peak", "energy"])
@pytest.mark.parametrize("free_T", [False, True])
@pytest.mark.parametrize("terms", ["trig", "poly", "legendre", "bspline"])
def test_nlp_gradient_and_hessian_are_exact(a_prime, objective, free_T, terms):
    base = "cubic" if terms == "poly" else "half-cosine"
    nlp = _nlp(a_prime, objective=objective, free_T=free_T, n_terms=2, terms=terms, base=base, hessian="exact")
    rng = np.random.default_rng(0)
    scale = {"poly": 20.0, "legendre": 1.0}.get(terms, 0.1)
    c = rng.normal(size=(2, 2)) * scale
    x = nlp.start(c, 0.71)
    if nlp.n_extra:
        x[nlp.nv :] += rng.uniform(1.0, 5.0, nlp.n_extra)  # not a degenerate point
    ev = nlp.evaluate(x, 2)
    rng_mu = np.random.default_rng(1)
    mu_g = rng_mu.normal(size=ev.g.size)
    H = ev.hess(1.0, mu_g, np.zeros(0))
    hstep = 1e-6 * np.maximum(1.0, np.abs(x))
    for a in range(nlp.n if nlp.n < 12 else 12):
        e = np.zeros(nlp.n)
        e[a] = hstep[a]
        ep, em = nlp.evaluate(x + e, 1), nlp.evaluate(x - e, 1)
        fd_f = (ep.f - em.f) / (2 * hstep[a])
        assert ev.df[a] == pytest.approx(fd_f, rel=1e-6, abs=1e-6)
        if ev.g.size:
            fd_g = (ep.g - em.g) / (2 * hstep[a])
            assert ev.dg[:, a] == pytest.approx(fd_g, rel=1e-6, abs=1e-6)
        # column a of sigma H_f + sum mu_g H_g from differences of the gradients
        fd_col = (ep.df - em.df) / (2 * hstep[a])
        if ev.g.size:
            fd_col = fd_col + ((ep.dg - em.dg) / (2 * hstep[a])).T @ mu_g
        assert H[:, a] == pytest.approx(fd_col, rel=1e-5, abs=1e-4 * (1 + np.max(np.abs(fd_col))))


# Tables VI and VII, objective 1 (A' -> B'), as printed in the thesis
TABLE_VII_EFFORT = {0: 2450.0, 1: 1605.0, 2: 1576.5, 3: 1566.9}


def test_table_vii_objective_1_reproduces_within_2_percent(a_prime):
    results = multistart.solve_term_sequence(a_prime.spec, a_prime.dynamics, 3, warm_start=False)
    for r in results:
        assert r.converged
        thesis = TABLE_VII_EFFORT[r.spec.n_terms]
        assert abs(r.objective_value - thesis) / thesis < 0.02, (r.spec.n_terms, r.objective_value)
    values = [r.objective_value for r in results]
    assert all(b < a for a, b in pairwise(values))  # more terms never worse
    # the one-term weights are the thesis's (0.1721, -0.2594) to about 2 %
    assert results[1].weights.ravel() == pytest.approx([0.1721, -0.2594], abs=0.006)


def test_table_vi_optimal_time(a_prime):
    spec = replace(a_prime.spec, free_T=True, n_terms=1)
    results = multistart.solve_multistart(spec, a_prime.dynamics, [0.25, 0.5, 1.0])
    best = multistart.best(results)
    assert best.converged and abs(best.T - 0.69) <= 0.015
    assert abs(best.objective_value - 1605.0) / 1605.0 < 0.02
    # a free-T optimum is stationary in T: the fixed-T solve at that T is no better
    fixed = driver.solve(replace(spec, free_T=False, T=best.T), a_prime.dynamics)
    assert fixed.objective_value == pytest.approx(best.objective_value, rel=1e-9)
    for dT in (-0.01, 0.01):
        other = driver.solve(replace(spec, free_T=False, T=best.T + dT), a_prime.dynamics)
        assert other.objective_value > best.objective_value


def test_mujoco_dynamics_give_the_analytic_objective(cd, a_prime):
    for exp in (a_prime, cd):
        spec = replace(exp.spec, n_terms=1)
        analytic = driver.solve(spec, exp.dynamics)
        from pipeline.model.dynamics import MujocoDynamics

        mj = driver.solve(spec, MujocoDynamics(exp.robot))
        assert mj.objective_value == pytest.approx(analytic.objective_value, rel=1e-6)
        assert mj.weights == pytest.approx(analytic.weights, abs=1e-6)


def test_energy_objective_is_the_change_of_potential_energy(cd):
    # objective 4 for a conservative arm: kinetic energy is 0 at both ends, so the work done is
    # the potential-energy difference, independent of the weights (thesis section 3.6)
    m = cd.robot.model
    d = mujoco.MjData(m)

    def potential(q):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        return float(-(m.body_mass[:, None] * d.xipos).sum(axis=0) @ m.opt.gravity)

    dPE = potential(cd.spec.boundary.qT) - potential(cd.spec.boundary.q0)
    spec = replace(cd.spec, objective="energy", n_terms=2)
    rng = np.random.default_rng(5)
    for _ in range(3):
        c = rng.normal(size=(3, 2)) * 0.2
        assert result.objective_value(spec, cd.dynamics, c, 0.63) == pytest.approx(dPE, rel=1e-9)


def test_peak_objective_is_the_true_peak(a_prime):
    spec = replace(a_prime.spec, objective="peak", n_terms=1)
    r = driver.solve(spec, a_prime.dynamics)
    assert r.converged
    t = np.linspace(0, r.T, 20001)
    tau = r.torques(t)
    assert r.objective_value == pytest.approx(np.max(np.abs(tau)), rel=1e-6)
    assert r.objective_value == pytest.approx(np.max(r.peak_torque))
    # and it is no worse than the effort optimum's peak (which is feasible for it)
    e = driver.solve(replace(spec, objective="effort"), a_prime.dynamics)
    assert r.objective_value < np.max(e.peak_torque)


def test_romberg_option_agrees_to_its_tolerance(a_prime):
    spec = replace(a_prime.spec, quadrature="romberg", n_terms=1)
    r = driver.solve(spec, a_prime.dynamics)
    g = driver.solve(replace(spec, quadrature="gauss-legendre"), a_prime.dynamics)
    assert r.converged and r.extra["rule"].startswith("romberg")
    assert r.objective_value == pytest.approx(g.objective_value, rel=2e-3)
    # the reported value is the Romberg estimate at the optimum, not the exact integral
    assert r.objective_value != pytest.approx(g.objective_value, rel=1e-9)


def test_polynomial_family_with_cubic_base(a_prime):
    # Table II's comparison: Eq. 20 terms reach at least the trig optimum with as many terms
    spec = replace(a_prime.spec, base="cubic", terms="poly", n_terms=2)
    poly = driver.solve(spec, a_prime.dynamics)
    assert poly.converged
    trig = driver.solve(replace(spec, terms="trig"), a_prime.dynamics)
    assert poly.objective_value < 1600.0 and trig.objective_value < 1600.0


def test_result_object(a_prime):
    r = driver.solve(a_prime.spec, a_prime.dynamics)
    d = r.to_dict()
    for key in (
        "objective_value",
        "objective",
        "T",
        "weights",
        "n_terms",
        "terms",
        "base",
        "converged",
        "iterations",
        "solve_seconds",
        "peak_torque",
    ):
        assert key in d
    assert np.array(d["weights"]).shape == (2, a_prime.spec.n_terms)
    assert r.status is SolveStatus.CONVERGED and r.iterations > 0


def test_gauss_newton_is_the_sum_of_squares_part(a_prime):
    # objective 1 = sum_k W_k |tau_k|^2: the Gauss-Newton matrix is 2 J^T W J, and both Newton
    # variants reach the same optimum
    exact = driver.solve(replace(a_prime.spec, n_terms=3, hessian="exact"), a_prime.dynamics)
    gn = driver.solve(replace(a_prime.spec, n_terms=3, hessian="gauss-newton"), a_prime.dynamics)
    assert exact.converged and gn.converged
    assert gn.objective_value == pytest.approx(exact.objective_value, rel=1e-12)
    assert gn.weights == pytest.approx(exact.weights, abs=1e-7)
    nlp = _nlp(a_prime, n_terms=2, hessian="gauss-newton")
    x = nlp.start(np.full((2, 2), 0.05), 0.69)
    ev = nlp.evaluate(x, 2)
    c, T, _ = nlp.split(x)
    Z, basis = nlp._states(c, T)
    _, D = a_prime.dynamics.jacobian(Z[0], Z[1], Z[2])
    J = nlp._J(c, basis, D)
    assert ev.hess(1.0, np.zeros(0), np.zeros(0)) == pytest.approx(2 * T * np.einsum("k,ika,ikb->ab", nlp.w, J, J))


@pytest.mark.parametrize("task", ["task_a", "task_a_prime", "task_cd"])
@pytest.mark.parametrize(("terms", "m"), [("trig", 3), ("legendre", 8), ("bspline", 6)])
def test_compiled_stage_equals_the_sumt_path(task, terms, m):
    # objective 1 at fixed T runs in compiled code (exact Newton); the Python SUMT path with
    # Gauss-Newton steps is an independent solver of the same problem
    exp = prepare(TASKS / f"{task}.toml")
    spec = replace(exp.spec, terms=terms, n_terms=m)
    fast = driver.solve(spec, exp.dynamics)
    slow = driver.solve(replace(spec, hessian="gauss-newton"), exp.dynamics, engine="python")
    assert slow.extra["engine"] == "python"
    if exp.dynamics.kernels.has_solver:  # a C compiler is available
        assert fast.extra.get("engine") == "compiled"
    assert fast.converged and slow.converged
    assert fast.objective_value == pytest.approx(slow.objective_value, rel=1e-10)
    assert fast.weights == pytest.approx(slow.weights, abs=1e-6 * (1 + np.max(np.abs(slow.weights))))


def test_the_value_reported_with_dry_friction_is_the_motion_s_own(tmp_path):
    """Dry friction's tanh turns a joint's torque over within milliseconds of a reversal; the
    solver's windowed rule settles the optimum, not its value (TIAGo's effort was reported 8e-4
    low). The value reported is the motion's on fine panels: here against 4000 panels of 8 nodes."""
    import itertools

    from conftest import ROOT

    from pipeline.tasks.experiment import prepare

    text = (ROOT / "models" / "arm2r.xml").read_text()
    text = text.replace('frictionloss="0"', 'frictionloss="3"')
    (tmp_path / "arm.xml").write_text(text)
    task = tmp_path / "task.toml"
    task.write_text(
        f'model = "{tmp_path / "arm.xml"}"\n[boundary]\nq0 = [70.0, 210.0]\nqT = [45.0, 315.0]\n'
        "[program]\nT = 0.6\nn_terms = 6\n"
    )
    exp = prepare(task)
    assert np.any(exp.dynamics.coulomb)
    r = driver.solve(exp.spec, exp.dynamics)
    assert r.converged
    x, w = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(0.0, r.T, 4001)
    t = np.concatenate([0.5 * (b - a) * x + 0.5 * (a + b) for a, b in itertools.pairwise(edges)])
    wt = np.concatenate([0.5 * (b - a) * w for a, b in itertools.pairwise(edges)])
    z = r.states(t)
    truth = float(np.sum(exp.dynamics.torque(z[0], z[1], z[2]) ** 2, axis=0) @ wt)
    assert r.objective_value == pytest.approx(truth, rel=1e-8)
