"""Report section "Beyond the thesis: within the limits": least time, electrical energy and the
trade-off between time and effort (issue 12).

Per task (the thesis's 2R and 3R tasks with a stated motor, and one gallery arm with its own
drive data, models/README.md "Electrical drive data") four optima are compared on the same columns:
minimum effort (objective 1), minimum electrical energy with a drive that recovers braking
energy and with one that does not, and minimum time within the limits. Then, on one task, the
least time against TOPP-RA (on the Ritz motion's own path, on the straight joint-space line) and
the thesis's standard motion stretched to its least feasible T (:mod:`~pipeline.thesis.report.retiming`);
the trade-off between T and effort within the limits, as a figure; and a gallery task whose own
objective is the electrical energy against its effort optimum (:mod:`~pipeline.thesis.report.electrical`).

Every number is computed here. The solves are kept out of :meth:`Context.solve`'s cache on
purpose (their keys start with ``"limits"``): the MuJoCo validation replays every program in that
cache, and the bang-bang least-time motions are this section's, not the thesis tables'.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from pipeline.io import figures
from pipeline.problem import limits as lim
from pipeline.problem import objectives
from pipeline.problem.actuators import Drives
from pipeline.problem.limits import Limits
from pipeline.problem.terms.limits import BOUND_EXCHANGE_RTOL
from pipeline.solvers import driver, result, sumt
from pipeline.tasks.experiment import Experiment, prepare
from pipeline.thesis.experiments import TASKS
from pipeline.thesis.report import electrical, retiming
from pipeline.thesis.report.base import Context, Section, md_table, num, pct, rel_diff

KEY = "beyond_limits"
TITLE = "Beyond the thesis: within the limits, least time and electrical energy"

# The Ritz problems of this section: clamped B-splines on the cubic base (any boundary velocities),
# TERMS per joint for every row, so that a bang-bang least-time optimum is approximated and every
# row of a task is solved in the same space.
FAMILY, BASE, TERMS = "bspline", "cubic", 12
THESIS_TASKS = ("task_a_prime", "task_cd")
GALLERY = TASKS / "task_puma560.toml"
TORQUE_MARGIN = 1.2  # thesis tasks: torque limit = this times the T-fixed effort optimum's peak, per joint

# The thesis's tasks have no [actuators]: a stated motor, ASSUMED (no source). One motor type for
# every joint of both arms, torque constant 0.12 N m/A and winding resistance 0.5 ohm, with gear
# ratios per joint chosen so that the copper losses are of the order of the mechanical work (the
# section prints both); no rotor inertia or friction, so the thesis's dynamics are unchanged.
THESIS_MOTOR = {"torque_constant": 0.12, "resistance": 0.5}
THESIS_GEARS = {"task_a_prime": (60.0, 40.0), "task_cd": (60.0, 100.0, 60.0)}

# The PUMA 560's drives are the model's <custom> data (models/README.md, "Electrical drive data"):
# gear ratios, rotor inertias, viscous and Coulomb friction ([RTB]/[C94]); torque constants, joint
# 2's Km = 0.228 N m/A published ([RVC]), joints 1 and 3 the same as an estimate (the same motor
# type), the wrist's a real motor's datasheet value standing in (ASSUMED); winding resistances all
# from datasheets standing in (ASSUMED). The labels below say which; a model without the arrays
# falls back on the same values. The motors' viscous friction is counted once, in the model's joint
# damping B G^2 (electrical.viscous_counted_once).
GALLERY_TORQUE_CONSTANT = (0.228, 0.228, 0.228, 0.0306, 0.0306, 0.0306)
GALLERY_TORQUE_CONSTANT_SOURCE = ("estimate (joint 2's)", "published [RVC]", "estimate (joint 2's)") + (
    "datasheet stand-in, assumed",
) * 3
GALLERY_RESISTANCE = (1.25, 1.25, 1.25, 0.252, 0.252, 0.252)  # ohm, datasheet stand-ins, assumed

# The PUMA's least time, solved to this SUMT tolerance (duality-gap bound and change of T below it
# times 1 + T): at the default 1e-9 it converges too, but its exchange rounds re-solve from cold
# and the section took 227 s instead of 13 s (measured in a full run); the T it gives is 0.024 %
# above the default's (measured during development), and the section says so.
GALLERY_TIME_TOL = 2e-3

TRADE_OFF = (1.0, 1.01, 1.03, 1.07, 1.15, 1.3, 1.5, 1.75, 2.0)  # T / least time of the trade-off curve
COST_RTOL = 1e-6  # trade-off: the limits "cost effort" where the constrained optimum is this much higher
CHECK_NODES = 4  # the energies' evaluation is checked with this many times the nodes per element
ROWS = ("effort", "electrical energy, recovering drive", "electrical energy, non-recovering drive", "time")


@dataclass
class Case:
    """One task of the comparison: the experiment, the limits every row is measured against, and
    the two drives (recovering and not)."""

    name: str
    exp: Experiment
    limits: Limits
    recovering: Drives
    burning: Drives
    assumptions: str
    time_options: sumt.Options | None = None


def _spec(exp: Experiment, **changes):
    return replace(exp.spec, **({"terms": FAMILY, "base": BASE, "n_terms": TERMS, "bounds": None} | changes))


def _memo(ctx: Context, key: tuple, make):
    key = ("limits", *key)
    if key not in ctx.cache:
        ctx.cache[key] = make()
    return ctx.cache[key]


def _solve(ctx: Context, name: str, exp: Experiment, spec, c0=None, T0=None, options=None) -> result.ProgramResult:
    problem = tuple((f.name, getattr(spec, f.name)) for f in fields(spec) if f.name != "boundary")  # the task's
    key = (name, problem, None if c0 is None else np.asarray(c0).tobytes(), T0, options)
    return _memo(ctx, key, lambda: driver.solve(spec, exp.dynamics, c0, T0, options))


def thesis_drives(exp: Experiment, gears, regenerative: bool) -> Drives:
    """The stated (assumed) motor of the thesis's tasks through gears ``gears``."""
    n = exp.robot.n
    return Drives(
        exp.robot.joint_names,
        gear=np.asarray(gears, dtype=float),
        torque_constant=np.full(n, THESIS_MOTOR["torque_constant"]),
        resistance=np.full(n, THESIS_MOTOR["resistance"]),
        rotor_inertia=np.zeros(n),
        viscous=np.zeros(n),
        coulomb=np.zeros(n),
        regenerative=np.full(n, regenerative),
        source={"gear": "assumed", "torque_constant": "assumed", "resistance": "assumed"},
    )


def _thesis_case(ctx: Context, task: str) -> Case:
    exp = ctx.experiments[task]
    free = _solve(ctx, task, exp, _spec(exp, objective="effort", free_T=False))
    bound = TORQUE_MARGIN * free.peak_torque
    limits = lim.apply_overrides(
        exp.limits, {"torque": {j: (-bound[i], bound[i]) for i, j in enumerate(exp.robot.joint_names)}}
    )
    gears = THESIS_GEARS[task]
    text = (
        f"assumed motor: Kt = {THESIS_MOTOR['torque_constant']:g} N m/A, R = {THESIS_MOTOR['resistance']:g} ohm, "
        f"gears {' / '.join(f'{g:g}' for g in gears)}, no rotor inertia or friction; torque limits "
        f"{TORQUE_MARGIN:g} x the effort optimum's peaks: {' / '.join(num(b, 1) for b in bound)} N m"
    )
    return Case(
        task, exp, limits, thesis_drives(exp, gears, True), thesis_drives(exp, gears, False), text, time_options=None
    )


def _gallery_case(ctx: Context, path: Path) -> Case:
    exp = _memo(ctx, ("prepare", str(path)), lambda: prepare(path))
    model = electrical.viscous_counted_once(exp.spec.drives, exp.robot)
    kt, r = model.torque_constant.copy(), model.resistance.copy()
    kt[~(kt > 0)] = np.asarray(GALLERY_TORQUE_CONSTANT)[~(kt > 0)]
    r[~(r > 0)] = np.asarray(GALLERY_RESISTANCE)[~(r > 0)]
    source = dict(model.source)
    source["torque_constant"] = ", ".join(
        f"{name} {GALLERY_TORQUE_CONSTANT_SOURCE[j]}" for j, name in enumerate(exp.robot.joint_names)
    )
    source["resistance"] = "datasheet stand-ins, assumed"
    drives = replace(model, torque_constant=kt, resistance=r, source=source)
    once = [name for j, name in enumerate(exp.robot.joint_names) if model.viscous[j] != exp.spec.drives.viscous[j]]
    text = (
        f"the model's gears {' / '.join(f'{g:g}' for g in model.gear)}, rotor inertias, viscous and Coulomb "
        f"friction ({', '.join(sorted(set(exp.spec.drives.source.values())))}"
        + (
            f"; the viscous friction of {', '.join(once)} counted once, in the model's joint damping B G^2"
            if once
            else ""
        )
        + f"); Kt {' / '.join(f'{k:g}' for k in kt)} N m/A ({source['torque_constant']}); "
        f"R {' / '.join(f'{x:g}' for x in r)} ohm ({source['resistance']}); the task's limits "
        f"({', '.join(k for k in lim.KINDS if np.any(exp.limits.limited(k)))})"
    )
    n = exp.robot.n
    return Case(
        exp.task.name,
        exp,
        exp.limits,
        replace(drives, regenerative=np.ones(n, dtype=bool)),
        replace(drives, regenerative=np.zeros(n, dtype=bool)),
        text,
        time_options=sumt.Options(tol=GALLERY_TIME_TOL),
    )


# ---------------------------------------------------------------------------------------------
# the comparison
# ---------------------------------------------------------------------------------------------


def _measure(case: Case, r: result.ProgramResult) -> dict:
    """Every column of one motion: T, effort, both energies, mechanical work, peaks, limits' use."""
    dyn = case.exp.dynamics

    def value(objective: str, drives: Drives | None = None) -> float:
        spec = replace(r.spec, drives=drives) if drives is not None else r.spec
        return result.objective_value(spec, dyn, r.weights, r.T, objective)

    use = lim.usage(case.limits, r.states, dyn, r.T)
    b = use.binding()
    # the accuracy of the evaluation: the non-recovering energy (the smoothed kink of max(P, 0))
    # again with CHECK_NODES times the nodes on every element
    edges = r.spec.expansion().breakpoints()
    edges = r.T * (np.array([0.0, 1.0]) if edges is None else edges)
    burnt = value("electrical-energy", case.burning)
    finer = objectives.integral(
        "electrical-energy", r.states, dyn, edges, CHECK_NODES * objectives.NODES_PER_PANEL, case.burning
    )
    return {
        "evaluation_change": abs(finer - burnt) / abs(finer),
        "status": r.status.value,
        "T": r.T,
        "effort": value("effort"),
        "energy_recovering": value("electrical-energy", case.recovering),
        "energy_not_recovering": burnt,
        "mechanical_work": value("energy"),
        "peak_torque": r.peak_torque.tolist(),
        "within_limits": use.within_limits,
        "binding": None if b is None else {"kind": b[0], "joint": b[1], "use": b[2], "at": b[3]},
        "solve_seconds": r.solve_seconds,
        "iterations": r.iterations,
    }


def _programs(ctx: Context, case: Case) -> dict[str, result.ProgramResult]:
    exp = case.exp
    effort = _solve(ctx, case.name, exp, _spec(exp, objective="effort", free_T=False))
    fixed = _spec(exp, objective="electrical-energy", free_T=False, T=effort.T)
    rec = _solve(ctx, case.name, exp, replace(fixed, drives=case.recovering))
    burn = _solve(ctx, case.name, exp, replace(fixed, drives=case.burning))
    fast = _solve(
        ctx,
        case.name,
        exp,
        _spec(exp, objective="time", free_T=True, T=effort.T, bounds=case.limits.bounds()),
        c0=effort.weights,
        T0=effort.T,
        options=case.time_options,
    )
    return dict(zip(ROWS, (effort, rec, burn, fast), strict=True))


def _difference(case: Case, a: result.ProgramResult, b: result.ProgramResult) -> float:
    """The largest joint-angle difference between two motions of the same T (rad)."""
    t = np.linspace(0.0, a.T, 401)
    return float(np.max(np.abs(a.positions(t) - b.positions(t))))


def _cells(row: str, m: dict, limits: Limits) -> list[str]:
    b = m["binding"]
    most = "-" if b is None else f"{100 * b['use']:.2f} % ({b['kind']}, {b['joint']})"
    return [
        row,
        f"{m['T']:.4f}",
        num(m["effort"], 1),
        num(m["energy_recovering"], 2),
        num(m["energy_not_recovering"], 2),
        " / ".join(num(v, 1) for v in m["peak_torque"]),
        most,
        "yes" if m["within_limits"] else "no",
        m["status"],
    ]


HEADER = [
    "minimum of",
    "T [s]",
    "effort [N^2 m^2 s]",
    "E recovering [J]",
    "E not recovering [J]",
    "peak abs(torque) per joint [N m]",
    "most used limit",
    "within limits",
    "status",
]


def comparison(ctx: Context, case: Case) -> tuple[str, dict]:
    t0 = time.perf_counter()
    progs = _programs(ctx, case)
    measured = {row: _measure(case, r) for row, r in progs.items()}
    rec, burn = measured[ROWS[1]], measured[ROWS[2]]
    eff = measured["effort"]
    # the recovering drive's energy is copper losses + the arm's joint work + the motors' own friction
    split = electrical.energy_split(case.exp, progs["effort"], drives=case.recovering)
    copper, friction = float(np.sum(split["copper"])), float(np.sum(split["motor_friction"]))
    differ = {
        # what ignoring the drive's lost braking energy costs: the non-recovering energy of the
        # recovering optimum over that of its own optimum
        "not_recovering_extra": rel_diff(rec["energy_not_recovering"], burn["energy_not_recovering"]),
        "recovering_extra": rel_diff(burn["energy_recovering"], rec["energy_recovering"]),
        "max_joint_difference_deg": math.degrees(_difference(case, progs[ROWS[1]], progs[ROWS[2]])),
    }
    fast = measured["time"]
    fastest = progs["time"]
    solver_tol = BOUND_EXCHANGE_RTOL
    worst = fast["binding"]
    data = {
        "assumptions": case.assumptions,
        "drives": case.recovering.to_dict(),
        "limits": case.limits.to_dict(),
        "terms": {"family": FAMILY, "base": BASE, "n_terms": TERMS},
        "rows": measured,
        "effort_optimum_copper_losses": copper,
        "effort_optimum_mechanical_work": eff["mechanical_work"],
        "effort_optimum_motor_friction": friction,
        "optima_differ": differ,
        "seconds": time.perf_counter() - t0,
    }
    accuracy = max(m["evaluation_change"] for m in measured.values())
    differ["evaluation_change"] = accuracy
    differ["differ"] = min(differ["not_recovering_extra"], differ["recovering_extra"]) > accuracy
    verdict = (
        f"On the effort optimum the copper losses are {num(copper, 2)} J and the mechanical work "
        f"{num(eff['mechanical_work'], 2)} J"
        + (
            f" (and the motors' own friction {num(friction, 2)} J)"
            if friction > 1e-9 * abs(eff["energy_recovering"])
            else ""
        )
        + f". The recovering drive's optimum costs the non-recovering drive "
        f"{100 * differ['not_recovering_extra']:.3f} % more than its own optimum, the non-recovering drive's "
        f"optimum costs the recovering drive {100 * differ['recovering_extra']:.3f} % more than its own, and the "
        f"two motions are up to {differ['max_joint_difference_deg']:.2f} deg apart at a joint: "
        + (
            "the optima differ (both costs exceed the evaluation's accuracy, "
            if differ["differ"]
            else "the optima do NOT differ measurably (a cost is within the evaluation's accuracy, "
        )
        + f"{accuracy:.1e} of the energy, below). "
        f"The least time is {fast['T']:.4f} s ({pct(rel_diff(fast['T'], eff['T']))} against the effort "
        f"optimum's T)"
    )
    if worst is not None:
        j = case.limits.joints.index(worst["joint"])
        k = lim.KINDS.index(worst["kind"])
        side = abs(float(case.limits.hi[worst["kind"]][j]))  # symmetric limits here: either side's size
        excess, allowed = (worst["use"] - 1.0) * side, solver_tol * side
        verdict += f"; its most used limit is {worst['joint']}'s {worst['kind']} at {100 * worst['use']:.3f} %" + (
            f", {excess:.2g} {lim.UNITS[case.limits.kinds[j]][lim.KINDS[k]]} beyond it: "
            + ("inside" if excess <= allowed else "OUTSIDE")
            + f" the solver's tolerance for its bounds between nodes ({solver_tol:g} of |bound| = "
            f"{allowed:.2g}), outside `limits.usage`'s ({lim.WITHIN_RTOL:g} of the limit)"
            if not fast["within_limits"]
            else ""
        )
    beyond = [row for row in ROWS if not measured[row]["within_limits"] and row != "time"]
    if beyond:
        verdict += (
            ". Solved without limits (only the least time is posed within them), these optima go beyond them: "
            + "; ".join(beyond)
        )
    if case.time_options is not None:
        tol = case.time_options.tol
        verdict += (
            f"; solved to a SUMT tolerance of {tol:g}: its duality-gap bound is at most {tol * (1 + fastest.T):.2g} s"
        )
    md = (
        f"#### {case.name}\n\n{case.assumptions[0].upper() + case.assumptions[1:]}.\n\n"
        + md_table(HEADER, [_cells(row, measured[row], case.limits) for row in ROWS])
        + f"\n\n{verdict}."
    )
    data["_programs"] = progs  # for the sections below; dropped before the data are returned
    return md, data


# ---------------------------------------------------------------------------------------------
# the trade-off between T and effort
# ---------------------------------------------------------------------------------------------


def trade_off(ctx: Context, case: Case, fastest: result.ProgramResult) -> tuple[str, dict, list[str]]:
    t0 = time.perf_counter()
    exp = case.exp
    m = _measure(case, fastest)
    free = _solve(ctx, case.name, exp, _spec(exp, objective="effort", T=fastest.T))
    b = m["binding"]
    points = [
        {
            "T": fastest.T,
            "effort": m["effort"],
            "unlimited_effort": free.objective_value,
            "status": "least time",
            "within": m["within_limits"],
            "binding": None if b is None else (b["kind"], b["joint"], b["use"]),
        }
    ]
    c = fastest.weights
    for k in TRADE_OFF[1:]:
        T = k * fastest.T
        r = _solve(ctx, case.name, exp, _spec(exp, objective="effort", T=T, bounds=case.limits.bounds()), c0=c)
        free = _solve(ctx, case.name, exp, _spec(exp, objective="effort", T=T))
        use = lim.usage(case.limits, r.states, exp.dynamics, r.T)
        points.append(
            {
                "T": T,
                "effort": r.objective_value,
                "unlimited_effort": free.objective_value,
                "status": r.status.value,
                "within": use.within_limits,
                "binding": use.binding()[:3],
            }
        )
        c = r.weights if r.converged else c
    path = ctx.out_dir / "figures" / f"limits_trade_off_{case.name}.png"
    Ts = np.array([p["T"] for p in points])
    limited = np.array([p["effort"] for p in points])
    unlimited = np.array([p["unlimited_effort"] for p in points])
    figures.series_plot(
        path,
        f"Objective 1 against the traveling time T, {case.name}, within the torque limits (beyond the thesis)",
        [
            ("within the limits (T fixed; at the left end the least-time motion)", Ts, limited),
            ("without limits", Ts, unlimited),
            (
                "least time",
                np.array([fastest.T, fastest.T]),
                np.array([float(np.min(unlimited)), float(np.max(limited))]),
            ),
        ],
        "objective 1 [N^2 m^2 s]",
    )
    rel = path.relative_to(ctx.out_dir).as_posix()
    rows = [
        [
            f"{p['T']:.4f}",
            f"{p['T'] / fastest.T:.2f}",
            num(p["effort"], 1),
            num(p["unlimited_effort"], 1),
            "-" if p["binding"] is None else f"{100 * p['binding'][2]:.2f} % ({p['binding'][0]}, {p['binding'][1]})",
            p["status"],
        ]
        for p in points
    ]
    costly = [p["T"] for p in points if p["effort"] > p["unlimited_effort"] * (1 + COST_RTOL)]
    free_of_cost = [p["T"] for p in points if p["T"] > max(costly, default=0.0)]
    verdict = (
        f"The limits cost effort (more than {COST_RTOL:g} of it) at every T of the table up to "
        f"{max(costly):.4f} s ({max(costly) / fastest.T:.2f} times the least time)"
        + (f", nothing from {min(free_of_cost):.4f} s on" if free_of_cost else "")
        + f"; at the least time itself they cost {pct(rel_diff(points[0]['effort'], points[0]['unlimited_effort']))}"
        if costly
        else "The limits cost no effort at any T of this table"
    )
    md = (
        f"#### The trade-off between T and effort on {case.name}\n\n"
        f"Objective 1 within the limits at fixed T, from the least time upward (each solve starts from the "
        f"previous one's weights), beside the unconstrained optimum at the same T.\n\n"
        + md_table(
            ["T [s]", "T / least time", "effort within limits", "effort without limits", "most used limit", "status"],
            rows,
        )
        + f"\n\n{verdict}.\n\n![trade-off {case.name}]({rel})"
    )
    return md, {"points": points, "figure": rel, "seconds": time.perf_counter() - t0}, [rel]


# ---------------------------------------------------------------------------------------------
# the section
# ---------------------------------------------------------------------------------------------


def limits_and_energy(
    ctx: Context, gallery: Path | None = GALLERY, electrical_task: Path | None = electrical.TASK
) -> Section:
    """The section: the comparison on each thesis task in ``ctx.experiments`` (of THESIS_TASKS) and
    on the ``gallery`` task (None: none), the retiming checks and trade-off on the first, and the
    electrical-energy task ``electrical_task`` against its effort optimum (None: none)."""
    t0 = time.perf_counter()
    cases = [_thesis_case(ctx, t) for t in THESIS_TASKS if t in ctx.experiments]
    if gallery is not None:
        cases.append(_gallery_case(ctx, Path(gallery)))
    if not cases:
        raise ValueError("no task to compare: neither a thesis task nor a gallery task")
    parts, data, files = [], {"tasks": {}}, []
    for case in cases:
        md, d = comparison(ctx, case)
        parts.append(md)
        data["tasks"][case.name] = d
    first = cases[0]
    fastest = data["tasks"][first.name]["_programs"]["time"]
    md_r, data["retiming"] = retiming.retiming(ctx, first, fastest)
    md_t, data["trade_off"], figs = trade_off(ctx, first, fastest)
    files += figs
    for d in data["tasks"].values():
        d.pop("_programs")
    md_e = ""
    if electrical_task is not None:
        md_e, data["electrical"] = electrical.electrical_comparison(ctx, Path(electrical_task))
    data["retiming"]["task"] = data["trade_off"]["task"] = first.name
    data["seconds"] = time.perf_counter() - t0
    intro = (
        "Beyond the thesis (issue 12): four optima of each task in one space, "
        f"{TERMS} clamped quintic B-spline terms per joint on the cubic base (`{FAMILY}`), so that the least time's "
        "bang-bang torques are approximated: minimum effort (objective 1) at the task's T; minimum electrical "
        "energy of the drives (copper losses R i^2 plus mechanical power at the motor, `pipeline/problem/"
        "actuators.py`) at the same T, with drives that recover braking energy and with drives that burn it; "
        "and minimum time, T free, within the limits. Every column is evaluated on the row's motion "
        "(`result.objective_value` with the objective switched; peaks and limits between samples too, "
        "`limits.usage`). The thesis's tasks have no actuators and no limits: the motor and the torque limits "
        "below are stated assumptions, not data."
    )
    change = max(r["evaluation_change"] for d in data["tasks"].values() for r in d["rows"].values())
    data["evaluation_change"] = change
    check = (
        "The energies are evaluated with Gauss-Legendre on every element; with "
        f"{CHECK_NODES} times the nodes the non-recovering energy of any row changes by at most {change:.1e} of it "
        "(its integrand has the smoothed kink of max(P, 0), the hardest to integrate)."
    )
    md = "\n\n".join([intro, *parts, check, md_r, md_t, *([md_e] if md_e else [])])
    md += f"\n\nThis section's compute: {data['seconds']:.1f} s."
    return Section(KEY, TITLE, md, data, files)
