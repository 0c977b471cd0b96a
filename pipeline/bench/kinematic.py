"""Within velocity and acceleration limits only: the least time of a rest-to-rest motion against
its closed form, the Ritz solve (automatic terms, as a user runs it) against collocation at equal
accuracy, each with its true error and its estimate.

With every joint's speed at most ``v`` and acceleration at most ``a`` (no torque limit, no jerk
limit), the least time of a rest-to-rest motion is the slowest joint's own: a trapezoid in
velocity, ``D / v + v / a`` for a travel ``D >= v^2 / a``, else a triangle, ``2 sqrt(D / a)``;
every other joint can take that time too (a slower trapezoid). It is the infimum for every base
(the quintic base's zero boundary accelerations are met by ramps as short as one likes), so the
true error of any least time is its distance from it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from pipeline.bench.cases import BenchCase
from pipeline.problem.spec import Bounds
from pipeline.solvers import collocation, driver

# every joint's limits: UR5e-class speeds (180 deg/s, UR's data sheets) and an assumed acceleration
KINEMATIC_SPEED, KINEMATIC_ACCELERATION = math.pi, 8.0  # rad/s, rad/s^2
KINEMATIC_TERMS_SECONDS = 30.0  # each automatic-terms solve's allowance (terms_seconds)
KINEMATIC_FAMILIES = ("legendre", "bspline")  # the recommended family, and finite elements
KINEMATIC_MESHES = (25, 50, 100, 200, 400)  # collocation meshes tried, coarse to fine


def closed_form(q0: np.ndarray, qT: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[float, np.ndarray]:
    """The least rest-to-rest time within per-joint speed ``v`` and acceleration ``a``, and each
    joint's own."""
    D = np.abs(np.asarray(qT, dtype=float) - np.asarray(q0, dtype=float))
    own = np.where(v**2 / a <= D, D / v + v / a, 2.0 * np.sqrt(D / a))
    return float(np.max(own)), own


def kinematic_case(bench_cases: Sequence[BenchCase]) -> BenchCase | None:
    """The rest-to-rest case of most joints (the closed form needs rest at both ends)."""
    rest = [
        c
        for c in bench_cases
        if not np.any(c.experiment.spec.boundary.qd0) and not np.any(c.experiment.spec.boundary.qdT)
    ]
    return max(rest, key=lambda c: c.experiment.robot.n) if rest else None


def run_kinematic_case(case: BenchCase, log: Callable[[str], None] | None = None) -> dict:
    """The least time within speed and acceleration limits: closed form, Ritz (automatic terms of
    each of :data:`KINEMATIC_FAMILIES`, the task's base), collocation's smallest mesh of
    :data:`KINEMATIC_MESHES` as close to the closed form as each Ritz result; solve times."""
    say = log or (lambda _msg: None)
    exp = case.experiment
    n, b = exp.robot.n, exp.spec.boundary
    v, a = np.full(n, KINEMATIC_SPEED), np.full(n, KINEMATIC_ACCELERATION)
    exact, own = closed_form(b.q0, b.qT, v, a)
    lo, hi = np.full((5, n), -np.inf), np.full((5, n), np.inf)
    lo[1], hi[1], lo[2], hi[2] = -v, v, -a, a
    spec = replace(exp.spec, objective="time", free_T=True, T=case.T, bounds=Bounds(lo, hi), T_min=0.0, T_max=None)
    meshes: dict[int, tuple[float, float, str]] = {}
    for N in KINEMATIC_MESHES:
        collocation.clear_cache()
        r = collocation.collocate(spec, exp.robot, N)
        err = abs(r.T - exact) / exact if r.converged else math.inf
        meshes[N] = (err, r.solve_seconds, r.status.value)
        say(f"bench kinematic {case.name}: collocation N={N} T = {r.T:.8g} s ({r.status.value}), error {err:.2e}")
    collocation.clear_cache()
    rows = []
    for family in KINEMATIC_FAMILIES:
        ritz_spec = replace(spec, terms=family, n_terms="auto", terms_seconds=KINEMATIC_TERMS_SECONDS)
        r = driver.solve(ritz_spec, exp.dynamics)
        err = abs(r.T - exact) / exact
        estimate = r.extra.get("terms_error_estimate")
        matched = [N for N in KINEMATIC_MESHES if meshes[N][0] <= err]
        N = matched[0] if matched else None
        col_seconds = meshes[N][1] if N is not None else None
        say(
            f"bench kinematic {case.name}: Ritz {family} {r.spec.n_terms} terms T = {r.T:.8g} s ({r.status.value}), "
            f"error {err:.2e}, estimate {estimate}"
        )
        rows.append(
            {
                "family": family,
                "base": spec.base,
                "terms": r.spec.n_terms,
                "T": r.T,
                "status": r.status.value,
                "relative_error": err,
                "error_estimate": estimate,
                "estimate_bounds_error": estimate is not None and err <= estimate,
                "seconds": r.solve_seconds,
                "collocation_nodes": N,
                "collocation_seconds": col_seconds,
                "speedup": col_seconds / r.solve_seconds if col_seconds else None,
            }
        )
    return {
        "task": case.name,
        "joints": n,
        "speed_limit": KINEMATIC_SPEED,
        "acceleration_limit": KINEMATIC_ACCELERATION,
        "closed_form_T": exact,
        "joints_own_T": own.tolist(),
        "collocation": [
            {"nodes": N, "relative_error": e, "seconds": s, "status": st} for N, (e, s, st) in meshes.items()
        ],
        "ritz": rows,
    }


def kinematic_lines(row: dict) -> list[str]:
    """The report's lines of :func:`run_kinematic_case`."""
    lines = [
        f"least time within speed {row['speed_limit']:.4g} rad/s and acceleration {row['acceleration_limit']:g} "
        f"rad/s^2 only ({row['task']}, {row['joints']} joints): closed form {row['closed_form_T']:.8g} s"
    ]
    for r in row["ritz"]:
        col = (
            f"collocation N={r['collocation_nodes']} as close in {1e3 * r['collocation_seconds']:.3g} ms, speed-up "
            f"{r['speedup']:.2g}"
            if r["collocation_nodes"] is not None
            else f"collocation not as close within N={KINEMATIC_MESHES[-1]}"
        )
        est = "-" if r["error_estimate"] is None else f"{r['error_estimate']:.2e}"
        lines.append(
            f"  Ritz {r['family']} ({r['base']} base, automatic: {r['terms']} terms) T = {r['T']:.8g} s "
            f"({r['status']}) error {r['relative_error']:.2e}, estimate {est} "
            f"({'a bound' if r['estimate_bounds_error'] else 'NOT a bound'}), {1e3 * r['seconds']:.4g} ms | {col}"
        )
    return lines
