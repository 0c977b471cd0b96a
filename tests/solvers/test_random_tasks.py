"""Random task files across models, term families, objectives and limits (seeded: the same cases
every run), each solved as ``solve`` solves it; every result that says ``converged`` is re-checked
against MuJoCo itself, not the solver's own dynamics: the boundary conditions, every limit on the
continuous motion (10001 samples, torques by ``mj_inverse``) and the objective (an independent
composite Gauss-Legendre rule on ``mj_inverse`` torques). The slow marker runs more cases."""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass, replace
from functools import cache

import mujoco
import numpy as np
import pytest
from conftest import TASKS

from pipeline.problem.limits import WITHIN_RTOL
from pipeline.problem.spec import Bounds
from pipeline.solvers import driver
from pipeline.tasks.experiment import prepare
from pipeline.tasks.schema import load_task, with_overrides

MODELS = ("task_a.toml", "task_cd.toml", "task_puma560.toml")
FAMILIES = ("legendre", "bspline")
OBJECTIVES = ("effort", "energy", "peak", "abs", "time")
FAST_CASES, SLOW_CASES = 24, 60
SAMPLES = 10001  # the continuous-motion check's grid
PANELS, PANEL_NODES = 64, 12  # the independent objective rule
SLACK = 2e-3  # of a limit: the solver's within-limits tolerance and its checks between nodes


@dataclass(frozen=True)
class Case:
    seed: int
    task: str
    family: str
    n_terms: int
    objective: str
    torque_share: float | None  # each torque limited to this share of the free optimum's peak
    speed_share: float | None  # each speed limited to this share of the free optimum's peak


def case(seed: int) -> Case:
    rng = np.random.default_rng(seed)
    objective = str(rng.choice(OBJECTIVES))
    torque = float(rng.uniform(0.7, 0.95)) if objective == "time" or rng.random() < 0.4 else None
    speed = float(rng.uniform(0.7, 0.95)) if rng.random() < 0.3 else None
    if objective == "abs":
        # abs has no C kernel: on the NumPy engine its epigraph's dense Newton systems within a
        # speed limit took over 60 s on the 3R arm (seed 12); without limits 1-5 s
        torque = speed = None
    family = str(rng.choice(FAMILIES))
    n_terms = int(rng.integers(4, 9)) if family == "legendre" else int(rng.integers(6, 13))
    return Case(seed, str(rng.choice(MODELS)), family, n_terms, objective, torque, speed)


@cache
def solved(c: Case):
    # the rnea dynamics (compiled kernels: what a user's model gets); the thesis's analytic ones
    # run on the NumPy engine, where the epigraph objectives' dense Newton systems take minutes
    exp = prepare(with_overrides(load_task(TASKS / c.task), dynamics="rnea"))
    spec = replace(exp.spec, terms=c.family, n_terms=c.n_terms, base="cubic", bounds=None, objective="effort")
    spec = replace(spec, free_T=False)
    free = driver.solve(spec, exp.dynamics)  # the unconstrained effort optimum: the limits' scale
    n = exp.robot.n
    lo, hi = np.full((5, n), -np.inf), np.full((5, n), np.inf)
    if c.torque_share is not None:
        peak = np.max(np.abs(free.torques(np.linspace(0, free.T, 2001))), axis=1)
        hi[3], lo[3] = c.torque_share * peak, -c.torque_share * peak
    if c.speed_share is not None:
        peak = np.max(np.abs(free.velocities(np.linspace(0, free.T, 2001))), axis=1)
        hi[1], lo[1] = c.speed_share * peak, -c.speed_share * peak
    bounds = Bounds(lo, hi) if (c.torque_share or c.speed_share) else None
    spec = replace(spec, objective=c.objective, bounds=bounds, free_T=c.objective == "time")
    if c.objective == "time" and bounds is None:
        spec = replace(spec, bounds=Bounds(lo, hi))
    return exp, spec, driver.solve(spec, exp.dynamics)


def _mj_torques(exp, q, qd, qdd) -> np.ndarray:
    m = exp.robot.model
    d = mujoco.MjData(m)
    m = m.__copy__()
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)  # ranges are checked apart
    out = np.empty_like(q)
    for k in range(q.shape[1]):
        d.qpos[:], d.qvel[:], d.qacc[:] = q[:, k], qd[:, k], qdd[:, k]
        mujoco.mj_inverse(m, d)
        out[:, k] = d.qfrc_inverse
    return out


def _independent_value(exp, result, objective: str) -> float:
    x, w = np.polynomial.legendre.leggauss(PANEL_NODES)
    edges = np.linspace(0.0, result.T, PANELS + 1)
    t = np.concatenate([0.5 * (b - a) * x + 0.5 * (a + b) for a, b in itertools.pairwise(edges)])
    wt = np.concatenate([0.5 * (b - a) * w for a, b in itertools.pairwise(edges)])
    q, qd, qdd = result.positions(t), result.velocities(t), result.accelerations(t)
    tau = _mj_torques(exp, q, qd, qdd)
    if objective == "effort":
        return float(np.sum(tau**2, axis=0) @ wt)
    if objective == "energy":
        return float(np.sum(tau * qd, axis=0) @ wt)
    if objective == "abs":
        return float(np.sum(np.abs(tau), axis=0) @ wt)
    raise AssertionError(objective)


def cases(count: int) -> list[Case]:
    return [case(seed) for seed in range(count)]


def _check(c: Case) -> None:
    exp, spec, result = solved(c)
    if not result.converged:
        pytest.skip(f"{c}: {result.status.value} (the property is about converged results)")
    b = spec.boundary
    T = result.T
    np.testing.assert_allclose(result.positions(0.0).ravel(), b.q0, atol=1e-9)
    np.testing.assert_allclose(result.positions(T).ravel(), b.qT, atol=1e-9)
    np.testing.assert_allclose(result.velocities(0.0).ravel(), b.qd0, atol=1e-9)
    np.testing.assert_allclose(result.velocities(T).ravel(), b.qdT, atol=1e-9)
    t = np.linspace(0.0, T, SAMPLES)
    q, qd, qdd = result.positions(t), result.velocities(t), result.accelerations(t)
    tau = _mj_torques(exp, q, qd, qdd)
    if spec.bounds is not None:
        for row, values in ((0, q), (1, qd), (2, qdd), (3, tau)):
            lo, hi = spec.bounds.lower[row][:, None], spec.bounds.upper[row][:, None]
            span = np.where(np.isfinite(hi), np.abs(hi), 0.0) + np.where(np.isfinite(lo), np.abs(lo), 0.0)
            room = (SLACK + WITHIN_RTOL) * np.maximum(span, 1e-9)
            assert np.all(values <= hi + room) and np.all(values >= lo - room), (c, row)
    if c.objective in ("effort", "energy", "abs"):
        value = _independent_value(exp, result, c.objective)
        assert result.objective_value == pytest.approx(value, rel=1e-5, abs=1e-9), c
    elif c.objective == "peak":
        peak = float(np.max(np.abs(tau)))
        assert peak <= result.objective_value * (1 + 1e-4) and peak >= result.objective_value * (1 - 1e-3), c
    else:  # the least time: the motion's own T, within the bounds (above) and above the free start's floor
        assert T > 0 and math.isfinite(T)


@pytest.mark.parametrize("c", cases(FAST_CASES), ids=lambda c: f"seed{c.seed}-{c.task[:-5]}-{c.objective}")
def test_a_converged_random_task_is_right_by_mujoco(c):
    _check(c)


@pytest.mark.slow
@pytest.mark.parametrize("c", cases(SLOW_CASES)[FAST_CASES:], ids=lambda c: f"seed{c.seed}-{c.task[:-5]}-{c.objective}")
def test_more_random_tasks_are_right_by_mujoco(c):
    _check(c)


def test_most_random_tasks_converge():
    """The property above must not hold by skipping: most cases converge."""
    done = [solved(c)[2].converged for c in cases(FAST_CASES)]
    assert sum(done) >= 0.75 * len(done), done


def test_the_cases_span_the_models_families_and_objectives():
    cs = cases(FAST_CASES)
    assert {c.task for c in cs} == set(MODELS) and {c.family for c in cs} == set(FAMILIES)
    assert len({c.objective for c in cs}) >= 4 and any(c.torque_share for c in cs) and any(c.speed_share for c in cs)
    assert tomllib.loads((TASKS / MODELS[0]).read_text())["program"]  # the tasks exist as files
