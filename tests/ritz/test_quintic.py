"""The quintic base, the default of every task that does not name a thesis base: every family's
clamped terms vanish with their first two derivatives at both ends, so every motion meets the
boundary accelerations (zero by default, or qdd0 / qddT as given, in task units); the Ritz optimum
and collocation's (which constrains the same accelerations) agree; and the thesis's bases refuse
accelerations they cannot meet."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import MODELS

from pipeline.errors import InputError
from pipeline.ritz.expansion import BASES, CLAMPED_FAMILIES, DEFAULT_BASE, Boundary, Expansion, family_of
from pipeline.solvers import collocation, driver
from pipeline.tasks.experiment import prepare

DEG = np.pi / 180.0


@pytest.mark.parametrize("family", sorted(CLAMPED_FAMILIES))
@pytest.mark.parametrize("m", [1, 5, 17])
def test_clamped_terms_vanish_to_their_acceleration_at_both_ends(family, m):
    fam = family_of(family, "quintic")
    g = fam.shapes(m, np.array([0.0, 1.0]))  # (4, m, 2): value and three derivatives in s
    scale = np.max(np.abs(fam.shapes(m, np.linspace(0, 1, 201))[:3]))
    assert np.max(np.abs(g[:3])) <= 1e-12 * scale, np.abs(g[:3]).max(axis=1)
    assert np.max(np.abs(g[3])) > 0  # the jerk is free at the ends


def test_every_motion_of_the_quintic_base_meets_positions_velocities_and_accelerations():
    b = Boundary(
        np.array([0.1, -0.4]),
        np.array([1.2, 0.3]),
        np.array([0.5, 0.0]),
        np.array([0.0, -0.2]),
        np.array([3.0, -1.0]),
        np.array([-2.0, 0.5]),
    )
    for family in CLAMPED_FAMILIES:
        e = Expansion(b, "quintic", family, 9)
        c = np.random.default_rng(3).normal(size=(2, 9))
        z = e.evaluate(c, 1.3, np.array([0.0, 1.3]))
        np.testing.assert_allclose(z[:, :, 0], np.stack([b.q0, b.qd0, b.qdd0]), atol=1e-12)
        np.testing.assert_allclose(z[:, :, 1], np.stack([b.qT, b.qdT, b.qddT]), atol=1e-10)


def test_thesis_bases_refuse_accelerations_and_families_without_a_clamped_form():
    b = Boundary(np.zeros(1), np.ones(1), np.zeros(1), np.zeros(1), np.ones(1), np.zeros(1))
    assert DEFAULT_BASE == "quintic" and "quintic" in BASES
    with pytest.raises(InputError, match=r'base "cubic" meets positions and velocities.*use base = "quintic"'):
        Expansion(b, "cubic", "legendre", 3)
    with pytest.raises(InputError, match="has accelerations at the ends"):
        family_of("trig", "quintic")


def _task(tmp_path, boundary: str, program: str = ""):
    path = tmp_path / "task.toml"
    path.write_text(
        f'model = "{MODELS / "arm2r.xml"}"\n[boundary]\nq0 = [0.0, 10.0]\nqT = [60.0, 70.0]\n{boundary}\n'
        f"[program]\nT = 1.0\nn_terms = 10\n{program}\n"
    )
    return path


def test_given_boundary_accelerations_are_met_in_si_by_ritz_and_collocation(tmp_path):
    """qdd0 / qddT in deg/s^2 in the task, rad/s^2 in the motion; the Ritz optimum meets them to
    round-off, collocation meets the same ones, and the two optima agree as the terms grow."""
    exp = prepare(_task(tmp_path, "qdd0 = [200.0, -100.0]\nqddT = [0.0, 150.0]"))
    b = exp.spec.boundary
    np.testing.assert_allclose(b.qdd0, np.array([200.0, -100.0]) * DEG)
    np.testing.assert_allclose(b.qddT, np.array([0.0, 150.0]) * DEG)
    assert exp.spec.base == "quintic"
    r = driver.solve(exp.spec, exp.dynamics)
    assert r.converged
    z = r.states(np.array([0.0, r.T]))
    np.testing.assert_allclose(z[2][:, 0], b.qdd0, atol=1e-10)
    np.testing.assert_allclose(z[2][:, 1], b.qddT, atol=1e-9)
    col = collocation.collocate(exp.spec, exp.robot, 200)
    assert col.converged
    np.testing.assert_allclose(col.qdd[:, 0], b.qdd0, atol=1e-8)
    np.testing.assert_allclose(col.qdd[:, -1], b.qddT, atol=1e-8)
    fine = driver.solve(replace(exp.spec, n_terms=24), exp.dynamics)
    # The effort's infimum under given end accelerations is the free optimum's (a pointwise
    # condition on the acceleration does not bind an integral of it): both solvers approach it
    # through a boundary layer, slowly (measured: Ritz 10 / 24 terms 2197.9 / 1948.9, collocation
    # on 200 points 1935.3); the Ritz values fall towards collocation's, which is below them
    assert col.objective_value < fine.objective_value < r.objective_value
    assert fine.objective_value == pytest.approx(col.objective_value, rel=1e-2)


def test_zero_end_accelerations_cost_effort_against_the_free_ones(tmp_path):
    """The price of a motion a controller takes: with zero end accelerations the effort is above
    the thesis's cubic base (free end accelerations), whose optimum is its infimum."""
    quintic = prepare(_task(tmp_path, ""))
    r_q = driver.solve(quintic.spec, quintic.dynamics)
    r_c = driver.solve(replace(quintic.spec, base="cubic"), quintic.dynamics)
    assert r_q.converged and r_c.converged
    assert r_q.objective_value > r_c.objective_value
    assert np.all(np.abs(r_q.accelerations(np.array([0.0, r_q.T]))) <= 1e-9)
    assert np.any(np.abs(r_c.accelerations(np.array([0.0, r_c.T]))) > 1.0)
