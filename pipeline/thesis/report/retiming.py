"""Part of the report section "Beyond the thesis: within the limits"
(:mod:`~pipeline.thesis.report.limits`): the least time on one task against TOPP-RA (on the Ritz
motion's own path, on the straight joint-space line) and against the thesis's standard motion
stretched to its least feasible T."""

from __future__ import annotations

import math
import time
from typing import Protocol

import numpy as np

from pipeline.motion import standard
from pipeline.problem import limits as lim
from pipeline.solvers import result
from pipeline.solvers.retime import retime
from pipeline.tasks import bindings
from pipeline.tasks.experiment import Experiment
from pipeline.thesis.report.base import Context, md_table, pct


class Case(Protocol):
    """What this section reads of a :class:`pipeline.thesis.report.limits.Case` (a protocol, so
    that the two modules do not import each other)."""

    name: str
    exp: Experiment
    limits: lim.Limits


TOPPRA_RTOL = 0.01  # TOPP-RA's time on the Ritz path may be this much shorter (its own discretisation)
STRETCH_SAMPLES = 2001  # grid of the standard motion's least feasible T (then checked by limits.usage)


def stretched_standard(case: Case, samples: int = STRETCH_SAMPLES) -> dict:
    """The thesis's standard motion (straight end-effector line, modified trapezoid) at its least
    feasible T within the case's velocity, acceleration and torque limits.

    The path does not depend on T: along it ``qd = qd_1 / T``, ``qdd = qdd_1 / T^2`` and, without
    damping, ``tau = (tau_1 - g) / T^2 + g`` (``_1`` at T = 1 s, ``g`` the gravity torque), so every
    limit is linear in ``x = 1 / T^2`` (the velocity's in ``sqrt(x)``): the largest ``x`` is found on a
    grid, then checked (and T raised until within) by :func:`limits.usage` on the continuous motion."""
    exp = case.exp
    if np.any(exp.robot.model.dof_damping):
        raise ValueError("the model has joint damping: the torque is not (tau_1 - g) / T^2 + g")
    motion = bindings.plan_standard(exp, 1.0)
    t = np.linspace(0.0, 1.0, samples)
    z = motion.states(t)
    tau1 = exp.dynamics.torque(z[0], z[1], z[2])
    g = exp.dynamics.torque(z[0], np.zeros_like(z[1]), np.zeros_like(z[2]))
    L = case.limits
    x = math.inf
    A = tau1 - g
    lo, hi = L.lo["torque"][:, None], L.hi["torque"][:, None]
    if np.any(g > hi) or np.any(g < lo):
        raise ValueError("the gravity torque alone is beyond a torque limit on the path")
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(A > 0, (hi - g) / A, np.inf)
        down = np.where(A < 0, (lo - g) / A, np.inf)
        x = min(x, float(np.min(up)), float(np.min(down)))
        for kind, power in (("velocity", 0.5), ("acceleration", 1.0)):
            v = z[1] if kind == "velocity" else z[2]
            bound = np.where(v > 0, L.hi[kind][:, None] / v, np.where(v < 0, L.lo[kind][:, None] / v, np.inf))
            x = min(x, float(np.min(bound)) ** (1.0 / power))
    T = 1.0 / math.sqrt(x)
    checks = 0
    while True:  # the grid's maximum is a sampled one: raise T until the continuous motion is within
        checks += 1
        use = lim.usage(L, motion.retimed(T).states, exp.dynamics, T)
        b = use.binding()
        if b is None or b[2] <= 1.0 or checks > 8:  # the least T at which no limit is exceeded at all
            break
        T *= math.sqrt(b[2]) * (1.0 + 1e-9)
    return {"T": T, "grid_T": 1.0 / math.sqrt(x), "within_limits": use.within_limits, "binding": b, "checks": checks}


def retiming(ctx: Context, case: Case, fastest: result.ProgramResult) -> tuple[str, dict]:
    t0 = time.perf_counter()
    exp = case.exp
    b = exp.spec.boundary
    own = retime(lambda s: fastest.states(np.asarray(s) * fastest.T)[0], case.limits, exp.dynamics)
    line = retime(lambda s: b.q0[:, None] + (b.qT - b.q0)[:, None] * np.asarray(s), case.limits, exp.dynamics)
    rows = [
        ["Ritz least time (path and timing optimised)", f"{fastest.T:.4f}", "1", ""],
        [
            "TOPP-RA on the Ritz motion's own path",
            f"{own.duration:.4f}",
            f"{own.duration / fastest.T:.4f}",
            f"{', '.join(own.constraints)} limits",
        ],
        [
            "TOPP-RA on the straight joint-space line q0 -> qT",
            f"{line.duration:.4f}",
            f"{line.duration / fastest.T:.4f}",
            f"{', '.join(line.constraints)} limits",
        ],
    ]
    data = {
        "ritz_T": fastest.T,
        "toppra_own_path": own.duration,
        "toppra_own_path_ratio": own.duration / fastest.T,
        "toppra_line": line.duration,
    }
    try:
        st = stretched_standard(case)
    except (ValueError, standard.StandardMotionError) as exc:  # stated, not hidden
        data["standard"] = {"skipped": str(exc)}
        rows.append(["standard motion, stretched", "-", "-", f"skipped: {exc}"])
    else:
        data["standard"] = st
        kind, joint, use, _at = st["binding"]
        rows.append(
            [
                "thesis's standard motion (straight end-effector line, modified trapezoid) at its least feasible T",
                f"{st['T']:.4f}",
                f"{st['T'] / fastest.T:.4f}",
                f"{joint}'s {kind} limit binds ({100 * use:.4f} %)" + ("" if st["within_limits"] else ", BEYOND"),
            ]
        )
    ratio = data["toppra_own_path_ratio"]
    verdict = (
        f"TOPP-RA, which times a fixed path optimally, finds {own.duration:.4f} s on the Ritz motion's path: "
        f"{pct(ratio - 1)} against the Ritz time, "
        + (
            f"not more than {100 * TOPPRA_RTOL:g} % shorter"
            if ratio >= 1 - TOPPRA_RTOL
            else f"MORE than {100 * TOPPRA_RTOL:g} % shorter"
        )
        + f" (the tolerance is TOPP-RA's own: a {own.grid.size - 1}-interval grid and a spline through the "
        "sampled path). "
        + (
            f"On the straight joint-space line it needs {100 * (line.duration / fastest.T - 1):.2f} % more time "
            "than the Ritz motion, whose path is optimised too."
            if line.duration >= fastest.T
            else f"On the straight joint-space line it is {pct(line.duration / fastest.T - 1)} against the Ritz motion."
        )
    )
    data["seconds"] = time.perf_counter() - t0
    md = (
        f"#### Least time on {case.name}, against TOPP-RA and the standard motion\n\n"
        + md_table(["motion", "T [s]", "T / Ritz least time", "what bounds it"], rows)
        + f"\n\n{verdict}"
    )
    return md, data
