"""SUMT on textbook problems with known optima, and against scipy.optimize."""

from itertools import pairwise

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from pipeline.solvers import sumt


def _hs71():
    f = lambda x: x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]  # noqa: E731
    g = [lambda x: x[0] * x[1] * x[2] * x[3] - 25.0]
    g += [lambda x, i=i: x[i] - 1.0 for i in range(4)]
    g += [lambda x, i=i: 5.0 - x[i] for i in range(4)]
    h = [lambda x: float(np.sum(x**2)) - 40.0]
    return f, g, h


def test_hock_schittkowski_71():
    # HS71: f* = 17.0140173, x* = (1, 4.7429994, 3.8211503, 1.3794082)
    f, g, h = _hs71()
    res = sumt.minimize(sumt.FunctionNLP(4, f, g, h), [1.5, 4.5, 4.5, 1.5])
    assert res.converged
    assert res.f == pytest.approx(17.0140173, abs=1e-6)
    assert res.x == pytest.approx([1.0, 4.7429994, 3.8211503, 1.3794082], abs=1e-5)
    # the multipliers estimate u_j = r/g_j: the active x1 >= 1 has a positive multiplier
    assert res.multipliers_g[1] > 0.1 and res.multipliers_g[5] < 1e-4


def test_phase_one_finds_an_interior_point():
    # x0 on the boundary of HS71 (g_1 = 0): SUMT must find an interior point itself
    f, g, h = _hs71()
    res = sumt.minimize(sumt.FunctionNLP(4, f, g, h), [1.0, 5.0, 5.0, 1.0])
    assert res.converged and res.f == pytest.approx(17.0140173, abs=1e-6)


@pytest.mark.parametrize("x0", [[1.001, 4.999, 4.999, 1.001], [1.1, 4.9, 4.9, 1.1], [1.0, 5.0, 5.0, 1.0]])
def test_hs71_from_next_to_its_bounds(x0):
    # interior starts a hair from four bounds, with the equality far from met: the first
    # stage's r must not make the equality's penalty dwarf f (it once stalled for 200 steps)
    f, g, h = _hs71()
    res = sumt.minimize(sumt.FunctionNLP(4, f, g, h), x0)
    assert res.converged and res.f == pytest.approx(17.0140173, abs=1e-6)


def test_phase_one_reports_the_least_violation_and_stays_finite():
    # x0 >= 1 and x0 <= 0.5 cannot both hold: the least violation of max(-g) is 0.25, at
    # x0 = 0.75; x1 has only the bound x1 < 3, which phase 1's barrier alone would push to -inf
    g = [lambda x: x[0] - 1.0, lambda x: 0.5 - x[0], lambda x: 3.0 - x[1]]
    res = sumt.minimize(sumt.FunctionNLP(2, lambda x: x[0] ** 2 + x[1] ** 2, g), [0.0, 0.0])
    assert res.status is sumt.Status.INFEASIBLE
    assert np.all(np.abs(res.x) < 10.0)
    assert res.x[0] == pytest.approx(0.75, abs=0.01)
    assert "least violation" in res.message and res.newton_iterations < 100
    assert res.least_violation == pytest.approx(0.25, abs=0.01)


def test_phase_one_moves_a_nearly_feasible_start_little():
    # many constraints (as the bounds at every node of a motion), a start violating a few of
    # them by 1e-3: phase 1 must stay next to it, and the solve end at the true optimum
    rng = np.random.default_rng(3)
    n, m = 6, 3000
    A = rng.normal(size=(m, n))
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    b = np.ones(m)  # the ball of radius ~1 intersected by many half-spaces: A x <= 1
    target = 3.0 * np.ones(n) / np.sqrt(n)  # outside: the optimum is on the boundary

    class Quad:
        def __init__(self):
            self.n = n

        def evaluate(self, x, order):
            ev = sumt.Evaluation(f=0.5 * float((x - target) @ (x - target)), g=b - A @ x, h=np.zeros(0))
            if order >= 1:
                ev.df, ev.dg, ev.dh = x - target, -A, np.zeros((0, n))
            if order >= 2:
                ev.hess = lambda sigma, mu_g, mu_h: sigma * np.eye(n)
            return ev

    ref = scipy_minimize(
        lambda x: 0.5 * (x - target) @ (x - target),
        np.zeros(n),
        jac=lambda x: x - target,
        constraints=[{"type": "ineq", "fun": lambda x: b - A @ x, "jac": lambda x: -A}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    x0 = ref.x * (1.0 + 1e-3 / float(np.max(A @ ref.x)))  # just outside
    assert np.min(b - A @ x0) < 0
    res = sumt.minimize(Quad(), x0)
    assert res.converged
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6)
    assert res.newton_iterations < 200


def test_fiacco_mccormick_example():
    # min x1 + x2 s.t. x2 - x1^2 >= 0, x1 >= 0: optimum at the origin, f* = 0
    nlp = sumt.FunctionNLP(2, lambda x: x[0] + x[1], [lambda x: x[1] - x[0] ** 2, lambda x: x[0]])
    res = sumt.minimize(nlp, [0.5, 1.0])
    assert res.converged and abs(res.f) < 1e-8 and np.all(np.abs(res.x) < 1e-8)
    # the barrier trajectory x(r) -> x* as r -> 0, and f(x(r)) decreases monotonically
    fs = [s.f for s in res.history]
    assert all(b <= a + 1e-15 for a, b in pairwise(fs))
    assert res.x_extrapolated is not None


def _scipy(f, x0, ineq=(), eq=()):
    cons = [{"type": "ineq", "fun": c} for c in ineq] + [{"type": "eq", "fun": c} for c in eq]
    return scipy_minimize(f, x0, method="SLSQP", constraints=cons, options={"ftol": 1e-14, "maxiter": 500})


@pytest.mark.parametrize(
    "problem",
    [
        # Rosenbrock inside a disc
        dict(
            f=lambda x: (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2,
            g=[lambda x: 1.5 - x[0] ** 2 - x[1] ** 2],
            h=[],
            x0=[-1.2, 1.0],
        ),
        # HS35: quadratic with a linear inequality, f* = 1/9
        dict(
            f=lambda x: (
                9
                - 8 * x[0]
                - 6 * x[1]
                - 4 * x[2]
                + 2 * x[0] ** 2
                + 2 * x[1] ** 2
                + x[2] ** 2
                + 2 * x[0] * x[1]
                + 2 * x[0] * x[2]
            ),
            g=[lambda x: 3 - x[0] - x[1] - 2 * x[2], lambda x: x[0], lambda x: x[1], lambda x: x[2]],
            h=[],
            x0=[0.5, 0.5, 0.5],
        ),
        # an equality on a circle with a nonconvex objective
        dict(
            f=lambda x: x[0] * x[1] + x[0] ** 3 / 10,
            g=[],
            h=[lambda x: x[0] ** 2 + x[1] ** 2 - 2.0],
            x0=[1.0, -0.5],
        ),
        # HS6: f = (1 - x1)^2 s.t. 10 (x2 - x1^2) = 0, f* = 0 at (1, 1)
        dict(f=lambda x: (1 - x[0]) ** 2, g=[], h=[lambda x: 10 * (x[1] - x[0] ** 2)], x0=[-1.2, 1.0]),
    ],
)
def test_agrees_with_scipy_slsqp(problem):
    n = len(problem["x0"])
    res = sumt.minimize(sumt.FunctionNLP(n, problem["f"], problem["g"], problem["h"]), problem["x0"])
    ref = _scipy(problem["f"], problem["x0"], problem["g"], problem["h"])
    assert res.converged and ref.success
    assert res.f == pytest.approx(ref.fun, abs=1e-6)
    assert res.x == pytest.approx(ref.x, abs=1e-4)


def test_unconstrained_newton_is_one_stage():
    A = np.array([[3.0, 1.0], [1.0, 2.0]])
    b = np.array([1.0, -1.0])
    nlp = sumt.FunctionNLP(2, lambda x: 0.5 * x @ A @ x - b @ x, grad=lambda x: A @ x - b)
    res = sumt.minimize(nlp, [5.0, 5.0])
    assert res.converged and res.outer_iterations == 1
    assert res.x == pytest.approx(np.linalg.solve(A, b), abs=1e-8)


def test_reports_an_infeasible_problem():
    # x > 1 and x < 0 cannot both hold
    nlp = sumt.FunctionNLP(1, lambda x: x[0] ** 2, [lambda x: x[0] - 1.0, lambda x: -x[0]])
    res = sumt.minimize(nlp, [0.5], sumt.Options(max_outer=8))
    assert res.status is sumt.Status.INFEASIBLE and not res.converged


def test_phase_one_ends_at_the_margin_the_constraints_allow():
    # a constraint of large values (1e4) beside one whose largest margin is 1e-3 (at x = 0.5):
    # phase 1's margin of 1e-3 of the largest |g| (10) cannot be reached; it must stop once its
    # auxiliary variable no longer falls (it ran on for hundreds of Newton steps at ever smaller r)
    g = [lambda x: 1e4 - x[0], lambda x: 1e-3 - (x[0] - 0.5) ** 2]
    res = sumt.minimize(sumt.FunctionNLP(1, lambda x: (x[0] - 0.6) ** 2, g), [0.6])
    assert res.converged
    phase_one = res.newton_iterations - sum(stage.newton_iterations for stage in res.history)
    assert phase_one < 80  # 64 (and 124 when it ran on to its last stage)
    assert res.x[0] == pytest.approx(0.5 + np.sqrt(1e-3), abs=1e-5)
