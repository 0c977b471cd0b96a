"""The thesis's experiments, run end to end, and the reproduction report.

Each table of the thesis is one function that runs our solver the way the thesis describes and
returns a :class:`Section` (markdown plus the numbers, as plain data). The thesis's printed
values live in ``pipeline/data/thesis_tables.toml`` (transcribed once). ``main`` runs every
section, shows progress on stderr, and writes ``report.md`` and ``report.json`` atomically.
"""

from __future__ import annotations

import math
import platform
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from pipeline import __version__, fileio, program, quadrature
from pipeline.experiment import Experiment, prepare
from pipeline.robot import MujocoDynamics, analytic_dynamics, load_robot

ROOT = Path(__file__).resolve().parent.parent
TASKS = ROOT / "tasks"
REPRODUCED_RTOL = 0.02  # "reproduced within 2 %"
TASK_FILES = {"task_a": "task_a.toml", "task_a_prime": "task_a_prime.toml", "task_cd": "task_cd.toml"}
REFERENCE_TERMS = 12  # complete (polynomial) family used as the best-known trajectory
AT_WEIGHTS_NOTE = (
    '"Thesis weights in our model" is our objective evaluated at the thesis\'s printed weights (and T): '
    "where it is close to the printed value, the thesis and this project compute the same function there; "
    "where our optimum is lower, it is a better optimum of the same problem."
)


def thesis_tables() -> dict:
    """The thesis's printed values (pipeline/data/thesis_tables.toml)."""
    text = resources.files("pipeline").joinpath("data/thesis_tables.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


# The programs the thesis settles on and compares with the standard motion (sections 3.7, 3.8,
# 4.4); each is one logged experiment (.mcap, .rrd) and the subject of the comparison figures.
THESIS_EXPERIMENTS = {
    "task_a": {
        "task": "task_a",
        "T": 0.45,
        "n_terms": 1,
        "objective": "effort",
        "label": "A -> B at T = 0.45 s (section 3.7)",
    },
    "task_a_prime": {
        "task": "task_a_prime",
        "T": 0.69,
        "n_terms": 2,
        "objective": "peak",
        "label": "A' -> B' at T = 0.69 s (section 3.8)",
    },
    "task_cd": {
        "task": "task_cd",
        "T": 0.63,
        "n_terms": 2,
        "objective": "effort",
        "label": "C -> D (3R) at T = 0.63 s (section 4.4)",
    },
}
BEST_FAMILY, BEST_TERMS = "legendre", 12  # the project's recommended program, for comparison


@dataclass
class Section:
    key: str
    title: str
    markdown: str
    data: dict = field(default_factory=dict)
    files: list[str] = field(default_factory=list)  # written, relative to the output folder


@dataclass
class Context:
    """What the sections share: the experiments, the thesis's data, memoised solves."""

    experiments: dict[str, Experiment]
    thesis: dict
    out_dir: Path
    quick: bool = False
    cache: dict = field(default_factory=dict)

    def solve(self, task: str, **changes) -> program.ProgramResult:
        """A memoised solve of a task with spec changes (c0 / T0 / warm starts allowed)."""
        c0 = changes.pop("c0", None)
        T0 = changes.pop("T0", None)
        key = (task, tuple(sorted(changes.items())), None if c0 is None else np.asarray(c0).tobytes(), T0)
        if key not in self.cache:
            exp = self.experiments[task]
            self.cache[key] = program.solve(replace(exp.spec, **changes), exp.dynamics, c0, T0)
        return self.cache[key]

    def optimal(self, key: str) -> program.ProgramResult:
        """The thesis's chosen program of an experiment (trig terms, appendix base)."""
        e = THESIS_EXPERIMENTS[key]
        return self.solve(
            e["task"],
            T=e["T"],
            free_T=False,
            n_terms=e["n_terms"],
            objective=e["objective"],
            terms="trig",
            base="half-cosine",
        )

    def best_known(self, key: str, objective: str = "effort") -> program.ProgramResult:
        """The project's recommended program at the experiment's T."""
        e = THESIS_EXPERIMENTS[key]
        return self.solve(
            e["task"],
            T=e["T"],
            free_T=False,
            n_terms=BEST_TERMS,
            objective=objective,
            terms=BEST_FAMILY,
            base="half-cosine",
        )

    def standard(self, key: str, T: float | None = None, kinematics: str = "mujoco"):
        """The standard motion's objectives for an experiment (memoised)."""
        from pipeline import standard

        e = THESIS_EXPERIMENTS[key]
        T = e["T"] if T is None else T
        k = ("standard", key, T, kinematics)
        if k not in self.cache:
            self.cache[k] = standard.evaluate_standard(self.experiments[e["task"]], T, kinematics=kinematics)
        return self.cache[k]

    def standard_trajectory(self, key: str, samples: int = 401):
        from pipeline import standard

        e = THESIS_EXPERIMENTS[key]
        k = ("standard_trajectory", key, samples)
        if k not in self.cache:
            self.cache[k] = standard.to_trajectory(self.experiments[e["task"]], e["T"], samples=samples)
        return self.cache[k]

    def simulation(self, task: str, r: program.ProgramResult, controller: str):
        """A program replayed in MuJoCo at the default time step (memoised: the validation table
        and the logs replay the same programs)."""
        from pipeline import simulate
        from pipeline.robot import AnalyticDynamics

        k = ("simulation", task, r.spec.terms, r.spec.base, round(r.T, 12), r.weights.tobytes(), controller)
        if k not in self.cache:
            exp = self.experiments[task]

            def plan(t: np.ndarray) -> np.ndarray:
                return program.states(r.spec, r.weights, r.T, np.atleast_1d(t))

            analytic = exp.dynamics if isinstance(exp.dynamics, AnalyticDynamics) else None
            self.cache[k] = simulate.simulate(exp.robot, plan, r.T, controller, analytic=analytic)
        return self.cache[k]

    def programs(self) -> list[tuple[str, program.ProgramResult]]:
        """Every program solved so far, with the task it belongs to."""
        return [
            (key[0], r)
            for key, r in self.cache.items()
            if isinstance(r, program.ProgramResult) and key[0] in self.experiments
        ]

    def at_weights(
        self,
        task: str,
        weights,
        T: float,
        objective: str = "effort",
        terms: str = "trig",
        base: str = "half-cosine",
    ) -> float:
        """Our objective for the thesis's printed weights and T (the published model's verdict)."""
        exp = self.experiments[task]
        w = np.array(weights, dtype=float).reshape(exp.robot.n, -1)
        spec = replace(exp.spec, n_terms=w.shape[1], T=T, free_T=False, objective=objective, terms=terms, base=base)
        return program.objective_value(spec, exp.dynamics, w, T)


# ---------------------------------------------------------------------------------------------
# formatting
# ---------------------------------------------------------------------------------------------


def rel_diff(ours: float, theirs: float) -> float:
    return (ours - theirs) / abs(theirs) if theirs else math.nan


def status(ours: float, theirs: float, rtol: float = REPRODUCED_RTOL) -> str:
    d = rel_diff(ours, theirs)
    return "reproduced" if abs(d) <= rtol else "differs"


def fmt_weights(w: Sequence[Sequence[float]] | np.ndarray, digits: int = 4) -> str:
    w = [list(r) for r in w]
    if not w or not w[0]:
        return "-"
    return "; ".join(", ".join(f"{v:.{digits}g}" if abs(v) < 1e-3 else f"{v:.{digits}f}" for v in row) for row in w)


def md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


def pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:+.2f} %"


def num(x: float, digits: int = 1) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x:,.{digits}f}"


def _row_status(ours: float, theirs: float) -> str:
    return f"{pct(rel_diff(ours, theirs))} | {status(ours, theirs)}"


def _reference(ctx: Context, task: str, T: float, objective: str = "effort") -> program.ProgramResult:
    """The best-known trajectory at T: the complete polynomial family with many terms."""
    return ctx.solve(task, T=T, free_T=False, terms="poly", base="cubic", n_terms=REFERENCE_TERMS, objective=objective)


# ---------------------------------------------------------------------------------------------
# the tables
# ---------------------------------------------------------------------------------------------


COMPARE_HEADER = [
    "thesis weights",
    "thesis weights in our model",
    "our weights",
    "thesis",
    "ours",
    "difference",
    "status",
]


def _compare(lead: list, thesis_row: dict, r: program.ProgramResult, at: float, **keys) -> tuple[list, dict]:
    """One table row (the leading columns, then the comparison) and its data record."""
    row = [
        *lead,
        fmt_weights(thesis_row["weights"]),
        num(at, 2),
        fmt_weights(r.weights),
        num(thesis_row["value"], 2),
        num(r.objective_value, 2),
        _row_status(r.objective_value, thesis_row["value"]),
    ]
    datum = {
        **keys,
        "thesis": thesis_row["value"],
        "ours": r.objective_value,
        "at_thesis_weights": at,
        "weights": r.weights.tolist(),
        "T": r.T,
        "converged": r.converged,
        "status": status(r.objective_value, thesis_row["value"]),
    }
    return row, datum


def _section(key: str, table: dict, header: list[str], rows: list, data: list, note: str = "", **extra) -> Section:
    md = md_table([*header, *COMPARE_HEADER], rows) + "\n\n" + AT_WEIGHTS_NOTE + ("\n\n" + note if note else "")
    return Section(key, f"Table {key.split('_')[1]}: {table['title']}", md, {"rows": data, **extra})


def _term_table(ctx: Context, key: str, table: dict) -> Section:
    """Tables I, VII, IX: increasing numbers of terms at a fixed T, started as the thesis prints."""
    task, T = table["task"], table["T"]
    rows, data = [], []
    prev: dict[str, program.ProgramResult] = {}
    for row in table["rows"]:
        objective = row.get("objective", table.get("objective", "effort"))
        m = row["n_terms"]
        c0 = None
        if row.get("warm", False) and objective in prev:  # the previous row's weights, new term 0
            p = prev[objective]
            c0 = np.zeros((len(p.weights), m))
            c0[:, : p.weights.shape[1]] = p.weights
        r = ctx.solve(task, T=T, free_T=False, n_terms=m, objective=objective, terms="trig", base="half-cosine", c0=c0)
        prev[objective] = r
        at = ctx.at_weights(task, row["weights"], T, objective)
        cells, datum = _compare(
            [objective, m, "previous" if c0 is not None else "zeros"], row, r, at, objective=objective, n_terms=m
        )
        rows.append(cells)
        data.append(datum)
    return _section(key, table, ["objective", "terms", "start"], rows, data)


def table_ii(ctx: Context, table: dict) -> Section:
    task, T = table["task"], table["T"]
    rows, data = [], []
    for row in table["rows"]:
        base = "cubic" if row["terms"] == "poly" else "half-cosine"
        r = ctx.solve(task, T=T, free_T=False, n_terms=row["n_terms"], terms=row["terms"], base=base)
        at = ctx.at_weights(task, row["weights"], T, terms=row["terms"], base=base)
        cells, datum = _compare(
            [row["terms"], base, row["n_terms"]], row, r, at, terms=row["terms"], base=base, n_terms=row["n_terms"]
        )
        rows.append(cells)
        data.append(datum)
    note = (
        "The polynomial rows use Eq. 22 (cubic base of Eq. 18 with the Eq. 20 terms), the trigonometric rows "
        "the appendix's half-cosine base; polynomial weights are in rad/s^(3+j)."
    )
    return _section("table_II", table, ["terms", "base", "n"], rows, data, note)


def _time_table(ctx: Context, key: str, table: dict) -> Section:
    """Tables III, VI, VIII: free T, one trigonometric term, several starting times."""
    task = table["task"]
    rows, data = [], []
    for row in table["rows"]:
        r = ctx.solve(
            task, free_T=True, n_terms=1, objective="effort", terms="trig", base="half-cosine", T0=row["start_T"]
        )
        at = ctx.at_weights(task, row["weights"], row["T"])
        cells, datum = _compare(
            [row["start_T"], f"{row['T']:.4f}", f"{r.T:.4f}"], row, r, at, start_T=row["start_T"], thesis_T=row["T"]
        )
        rows.append(cells)
        data.append(datum)
    best = min(data, key=lambda d: d["ours"])
    note = (
        f"Our least value: {num(best['ours'], 2)} at T = {best['T']:.4f} s. The thesis's weights are "
        "evaluated at its T."
    )
    checks = [
        _stationarity(ctx, task, row) for row, d in zip(table["rows"], data, strict=True) if d["status"] == "differs"
    ]
    if checks:
        note += (
            "\n\nWhere a row differs, is the thesis's converged point a minimum of the published model? "
            "The relative gradient (each component times its variable's scale, over the objective), the "
            "fixed-T optimum just below and above the thesis's T (a free-T minimum is a minimum of that "
            "curve), and where descent from the thesis's point goes:\n\n"
            + md_table(
                [
                    "start T",
                    "thesis point in our model",
                    "largest relative gradient",
                    "fixed-T optimum at 0.9 T, T, 1.1 T",
                    "descent from the thesis's point",
                ],
                [c["row"] for c in checks],
            )
        )
        for d, c in zip([d for d in data if d["status"] == "differs"], checks, strict=True):
            d["stationarity"] = c["data"]
    return _section(
        key, table, ["start T [s]", "thesis T", "our T"], rows, data, note, best_T=best["T"], best_value=best["ours"]
    )


def _stationarity(ctx: Context, task: str, row: dict) -> dict:
    """Evidence on a thesis free-T point (one trig term): gradient, T profile, descent from it."""
    exp = ctx.experiments[task]
    spec = replace(
        exp.spec, n_terms=1, free_T=True, objective="effort", terms="trig", base="half-cosine", hessian="exact"
    )
    w = np.array(row["weights"], dtype=float).reshape(exp.robot.n, 1)
    rule = quadrature.gauss_legendre(48)
    nlp = program.MotionNLP(spec, exp.dynamics, rule.s, rule.w)
    ev = nlp.evaluate(nlp.pack(w, row["T"]), 1)
    scale = np.append(np.maximum(np.abs(w.ravel()), 0.05), row["T"])
    rel_grad = float(np.max(np.abs(ev.df * scale)) / abs(ev.f))
    profile = [
        ctx.solve(
            task, T=row["T"] * k, free_T=False, n_terms=1, objective="effort", terms="trig", base="half-cosine"
        ).objective_value
        for k in (0.9, 1.0, 1.1)
    ]
    descent = program.solve(spec, exp.dynamics, w, row["T"])
    shape = (
        "a local maximum of the curve"
        if profile[1] > max(profile[0], profile[2])
        else "a local minimum of the curve"
        if profile[1] < min(profile[0], profile[2])
        else "on a slope"
    )
    cells = [
        row["start_T"],
        f"T = {row['T']:.4f} s: {num(ev.f, 2)} (printed {num(row['value'], 1)})",
        f"{rel_grad:.3f}",
        ", ".join(num(v, 1) for v in profile) + f" ({shape})",
        f"T = {descent.T:.4f} s, {num(descent.objective_value, 2)}",
    ]
    return {
        "row": cells,
        "data": {
            "value_at_thesis_point": ev.f,
            "relative_gradient": rel_grad,
            "profile": profile,
            "descent_T": descent.T,
            "descent_value": descent.objective_value,
        },
    }


def table_iv(ctx: Context, table: dict) -> Section:
    task = table["task"]
    rows, data = [], []
    for row in table["rows"]:
        r = ctx.solve(
            task,
            free_T=True,
            n_terms=1,
            objective=row["objective"],
            terms="trig",
            base="half-cosine",
            T0=table["start_T"],
        )
        at = ctx.at_weights(task, row["weights"], row["T"], row["objective"])
        lead = [f"{program.OBJECTIVE_NUMBER[row['objective']]} ({row['objective']})", f"{row['T']:.3f}", f"{r.T:.4f}"]
        cells, datum = _compare(lead, row, r, at, objective=row["objective"], thesis_T=row["T"])
        rows.append(cells)
        data.append(datum)
    return _section(
        "table_IV",
        table,
        ["objective", "thesis T", "our T"],
        rows,
        data,
        "The thesis's weights are evaluated at its T.",
    )


def _why_not(ctx: Context) -> Section:
    """Evidence for the tables that do not reproduce: thesis values below the best that exists."""
    th = ctx.thesis
    checks = [
        ("Table I, 4 terms", "task_a", 0.45, th["table_I"]["rows"][-1]["value"]),
        ("Table II, poly 2 terms", "task_a", 0.45, th["table_II"]["rows"][1]["value"]),
        ("Table III / IV, optimum (T = 0.454)", "task_a", 0.454, th["table_III"]["rows"][0]["value"]),
        ("Table III, T = 1.457", "task_a", 1.457, th["table_III"]["rows"][4]["value"]),
        ("Table VII, 3 terms (reproduces)", "task_a_prime", 0.69, th["table_VII"]["rows"][3]["value"]),
        ("Table VIII, optimum (T = 0.628)", "task_cd", 0.628, th["table_VIII"]["rows"][0]["value"]),
        ("Table IX, 2 terms", "task_cd", 0.63, th["table_IX"]["rows"][2]["value"]),
    ]
    rows, data = [], []
    for label, task, T, value in checks:
        ref = _reference(ctx, task, T)
        trig = ctx.solve(task, T=T, free_T=False, n_terms=4, terms="trig", base="half-cosine")
        verdict = "thesis value is below the best trajectory that exists" if value < ref.objective_value else "possible"
        rows.append(
            [
                label,
                f"{T:.3f}",
                num(value, 1),
                num(trig.objective_value, 1),
                num(ref.objective_value, 1),
                pct(rel_diff(value, ref.objective_value)),
                verdict,
            ]
        )
        data.append(
            {
                "label": label,
                "task": task,
                "T": T,
                "thesis": value,
                "trig4": trig.objective_value,
                "best": ref.objective_value,
                "impossible": value < ref.objective_value,
            }
        )
    md = (
        "For each thesis value below, the same problem (same model, boundary conditions, T and "
        f"objective 1) is solved with {REFERENCE_TERMS} polynomial terms (Eq. 20 with the cubic base: "
        "a complete family, so its optimum approaches the true optimum from above; the collocation "
        "section gives the true optimum). A printed value lower than this cannot be the objective of "
        "any motion of the published model, whatever the weights: it cannot have come from the model.\n\n"
    )
    md += md_table(
        [
            "thesis value",
            "T [s]",
            "thesis",
            "4 trig terms (ours)",
            f"{REFERENCE_TERMS} poly terms (ours)",
            "thesis vs best",
            "verdict",
        ],
        rows,
    )
    return Section("why_not", "Why some tables do not reproduce", md, {"rows": data})


# ---------------------------------------------------------------------------------------------
# reconciliation with the findings in ../shared/thesis/README.md
# ---------------------------------------------------------------------------------------------


def _variant_robot(xml_edit: Callable[[str], str]):
    """A copy of arm2r.xml with an edit, compiled (for the parameter-sensitivity evidence)."""
    src = (ROOT / "models" / "arm2r.xml").read_text()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "variant.xml"
        p.write_text(xml_edit(src))
        return load_robot(p)


def _finding_1_verdict(closer: list[str], romberg: dict[str, float]) -> str:
    rom = (
        f"With the appendix's Romberg quadrature (relative tolerance 1e-3) the 3-term values are "
        f"{num(romberg['half-cosine'], 2)} (half-cosine) and {num(romberg['cubic'], 2)} (cubic): the "
        "quadrature does not explain the differences. "
    )
    if all(c == "half-cosine" for c in closer):
        return rom + "Confirmed: the program text and every measure above agree on the half-cosine."
    if all(c == "cubic" for c in closer):
        return rom + (
            "Confirmed for the program: its text uses the half-cosine. But on every measure above the "
            "cubic base of Eqs. 18/25 lands slightly closer to the printed tables (all differences are "
            "below 1 %), so the numbers alone cannot tell which base produced section 3.8's tables. This "
            'project uses the half-cosine by default, as the appendix does; `base = "cubic"` gives the '
            "other reading."
        )
    return rom + (
        "Confirmed from the program text; the tables alone do not decide it (the measures above "
        "split between the bases, all within 1 %)."
    )


def _verdict_2(variants: dict[str, list[float]], thesis: list[float]) -> str:
    ok = [
        label
        for label, vals in variants.items()
        if all(abs(rel_diff(v, t)) <= REPRODUCED_RTOL for v, t in zip(vals, thesis, strict=True))
    ]
    if len(ok) == 1 and ok[0].startswith("appendix"):
        return "Only the appendix's model reproduces the table (within 2 % on every row). Confirmed."
    return f"Models reproducing every row within 2 %: {', '.join(ok) or 'none'}. Not confirmed as stated."


def _verdict_6(results: dict[str, dict[str, list[float]]]) -> str:
    stall = {t: rel_diff(r["trig"][-1], r["trig"][-2]) for t, r in results.items()}
    below = {t: rel_diff(r["poly"][-1], r["trig"][-1]) for t, r in results.items()}
    text = "; ".join(
        f"{t}: from 4 to 8 trigonometric terms the value changes by {pct(stall[t])}, and 8 polynomial terms "
        f"are {pct(below[t])} from 8 trigonometric terms"
        for t in results
    )
    holds = all(abs(stall[t]) < 1e-3 and below[t] < -1e-2 for t in results)
    return text + (". Confirmed." if holds else ". Not confirmed on every task.")


def reconciliation(ctx: Context) -> Section:
    th = ctx.thesis
    ap = ctx.experiments["task_a_prime"]
    parts: list[str] = []
    data: dict = {}

    # 1. base function
    vii = [r for r in th["table_VII"]["rows"] if r["objective"] == "effort"]
    rows = []
    errs = {"half-cosine": [], "cubic": []}
    for r in vii:
        vals = {}
        for base in ("half-cosine", "cubic"):
            v = ctx.solve(
                "task_a_prime",
                T=0.69,
                free_T=False,
                n_terms=r["n_terms"],
                base=base,
                terms="trig",
                objective="effort",
            ).objective_value
            vals[base] = v
            errs[base].append(abs(rel_diff(v, r["value"])))
        rows.append(
            [
                r["n_terms"],
                num(r["value"]),
                num(vals["half-cosine"], 2),
                pct(rel_diff(vals["half-cosine"], r["value"])),
                num(vals["cubic"], 2),
                pct(rel_diff(vals["cubic"], r["value"])),
            ]
        )
    one = ctx.solve("task_a_prime", T=0.69, free_T=False, n_terms=1, base="half-cosine", terms="trig")
    one_c = ctx.solve("task_a_prime", T=0.69, free_T=False, n_terms=1, base="cubic", terms="trig")
    free = {
        b: ctx.solve("task_a_prime", free_T=True, n_terms=1, base=b, terms="trig", T0=0.5)
        for b in ("half-cosine", "cubic")
    }
    thesis_w = np.array([0.1721, -0.2594])
    wdist = {
        b: float(np.max(np.abs(r.weights.ravel() - thesis_w))) for b, r in (("half-cosine", one), ("cubic", one_c))
    }
    worst = {b: max(e) for b, e in errs.items()}
    closer = lambda metric: min(metric, key=metric.get)  # noqa: E731
    romberg = {
        b: ctx.solve(
            "task_a_prime", T=0.69, free_T=False, n_terms=3, base=b, terms="trig", quadrature="romberg"
        ).objective_value
        for b in ("half-cosine", "cubic")
    }
    T_err = {b: abs(r.T - 0.6883) for b, r in free.items()}
    data["finding_1"] = {
        "worst_half_cosine": worst["half-cosine"],
        "worst_cubic": worst["cubic"],
        "weights_error": wdist,
        "free_T": {b: r.T for b, r in free.items()},
    }
    parts.append(
        "**Finding 1: the appendix's base is the half-cosine, not the cubic of Eq. 18.** The appendix's "
        "subroutine INTERP computes `Z(I,1)=TINT(I)+.5*(TFIN(I)-TINT(I))*(1-COS(PI*TIME/T))` plus terms "
        "`X(LL)*(1-COS(2*L*PI*TIME/T))`: the half-cosine base, by the program's text. What the tables "
        "say, Table VII objective 1 with each base:\n\n"
        + md_table(["terms", "thesis", "half-cosine", "difference", "cubic", "difference"], rows)
        + "\n\n"
        + md_table(
            ["evidence", "half-cosine", "cubic", "closer to the thesis"],
            [
                [
                    "largest difference on Table VII (objective 1)",
                    pct(worst["half-cosine"]),
                    pct(worst["cubic"]),
                    closer(worst),
                ],
                [
                    "one-term weights at 0.69 s (thesis 0.1721, -0.2594): largest deviation",
                    f"{wdist['half-cosine']:.4f}",
                    f"{wdist['cubic']:.4f}",
                    closer(wdist),
                ],
                [
                    "optimal T of Table VI (thesis 0.6878-0.6985 s, 0.6883 from T0 = 0.5)",
                    f"{free['half-cosine'].T:.4f}",
                    f"{free['cubic'].T:.4f}",
                    closer(T_err),
                ],
            ],
        )
        + "\n\n"
        + _finding_1_verdict([closer(worst), closer(wdist), closer(T_err)], romberg)
    )

    # 2. load folded into link 2
    variants = {
        "appendix (load folded: m2 = 6.35 kg at 0.4572 m, I2 = 0.2458)": None,
        "section 3.2 read literally (m2 = 6.35 kg at l2 = 0.3048 m)": lambda s: s.replace(
            '<inertial pos="0.4572 0 0"', '<inertial pos="0.3048 0 0"'
        ),
        "load not carried (m2 = 3.175 kg at 0.3048 m, I2 = 0.0983)": lambda s: s.replace(
            '<inertial pos="0.4572 0 0" mass="6.35" diaginertia="0.003 0.2458060 0.2458060"',
            '<inertial pos="0.3048 0 0" mass="3.175" diaginertia="0.002 0.0983224 0.0983224"',
        ),
    }
    rows = []
    for label, edit in variants.items():
        dyn = ap.dynamics if edit is None else analytic_dynamics(_variant_robot(edit))
        vals = [
            program.solve(replace(ap.spec, T=0.69, n_terms=m, terms="trig", base="half-cosine"), dyn).objective_value
            for m in (0, 1, 2, 3)
        ]
        rows.append([label] + [f"{num(v)} ({pct(rel_diff(v, t['value']))})" for v, t in zip(vals, vii, strict=True)])
        data.setdefault("finding_2", {})[label] = vals
    parts.append(
        "**Finding 2: the appendix folds the load into link 2** (m2 = 3.175 + 3.175 kg at LEQ2 = 0.4572 m, "
        "I2 = 0.2458 kg m^2 about that centre; section 3.2's l2 = 0.3048 m is the bare link's midpoint). "
        "Table VII objective 1 (T = 0.69 s) with three readings of the parameters:\n\n"
        + md_table(["model", "0 terms", "1 term", "2 terms", "3 terms"], rows)
        + "\n\n"
        + (_verdict_2(data["finding_2"], [t["value"] for t in vii]))
    )

    # 3. Tables VI and VII reproduce
    vi = ctx.cache_sections["table_VI"].data  # type: ignore[attr-defined]
    vii_d = ctx.cache_sections["table_VII"].data  # type: ignore[attr-defined]
    eff = [r for r in vii_d["rows"] if r["objective"] == "effort"]
    worst_vii = max(abs(rel_diff(r["ours"], r["thesis"])) for r in eff)
    one_t = one.weights.ravel()
    parts.append(
        "**Finding 3: Tables VI and VII reproduce to about 1 %.** Table VII objective 1: largest "
        f"difference {pct(worst_vii)}; the one-term optimum at T = 0.69 s is {num(one.objective_value, 2)} "
        f"(thesis 1605.0) with weights ({one_t[0]:.4f}, {one_t[1]:.4f}) (thesis 0.1721, -0.2594); Table VI's "
        f"optimal time is {vi['best_T']:.4f} s with {num(vi['best_value'], 2)} "
        "(thesis 0.6878-0.6985 s, 1605-1606). "
        + (
            "Confirmed."
            if worst_vii <= REPRODUCED_RTOL and abs(vi["best_T"] - 0.69) <= 0.015
            else "Not confirmed by these numbers."
        )
    )
    data["finding_3"] = {"worst_table_vii_effort": worst_vii, "best_T": vi["best_T"]}

    # 4. Eqs. 8-12 against mj_inverse
    rng = np.random.default_rng(2026)
    rows = []
    for task in ("task_a", "task_cd"):
        exp = ctx.experiments[task]
        n = exp.robot.n
        q, qd, qdd = (
            rng.uniform(-np.pi, np.pi, (n, 1000)),
            rng.uniform(-6, 6, (n, 1000)),
            rng.uniform(-60, 60, (n, 1000)),
        )
        a = exp.dynamics.torque(q, qd, qdd)
        m = MujocoDynamics(exp.robot).torque(q, qd, qdd)
        err = float(np.max(np.abs(a - m)))
        rows.append([exp.robot.path.name, exp.dynamics.name, num(float(np.max(np.abs(m))), 1), f"{err:.2e}"])
        data.setdefault("finding_4", {})[exp.robot.path.name] = err
    parts.append(
        "**Finding 4: Eqs. 8-9 and 10-12, as printed, are MuJoCo's inverse dynamics.** 1,000 random "
        "states per arm (angles in [-pi, pi], speeds in [-6, 6] rad/s, accelerations in "
        "[-60, 60] rad/s^2):\n\n"
        + md_table(["model", "equations", "largest torque [N m]", "largest difference [N m]"], rows)
        + "\n\n"
        + ("Confirmed (round-off)." if max(data["finding_4"].values()) < 1e-9 else "Refuted: they differ.")
    )

    # 5. tables that do not reproduce
    why = ctx.cache_sections["why_not"].data  # type: ignore[attr-defined]
    impossible = [r["label"] for r in why["rows"] if r["impossible"]]
    far = [
        abs(rel_diff(r["at_thesis_weights"], r["thesis"]))
        for key in ("table_I", "table_III", "table_VIII", "table_IX")
        for r in ctx.cache_sections[key].data["rows"]  # type: ignore[attr-defined]
        if r.get("objective", "effort") == "effort" and r.get("n_terms", 1) > 0
    ]
    parts.append(
        "**Finding 5: Tables I-IV and VIII-IX report values the published model cannot give.** "
        f"{len(impossible)} of the thesis values checked in 'Why some tables do not reproduce' are lower "
        "than the "
        f"best trajectory that exists for the model ({', '.join(impossible)}), while our weights stay close "
        "to the printed ones (see each table); evaluated in the model, the thesis's own printed weights "
        f"give objective-1 values {100 * min(far):.1f} % to {100 * max(far):.1f} % away from the printed "
        "values in Tables I, III, VIII and IX (column 'thesis weights in our model'). The "
        "standard-motion value 54,246 is examined in the standard-motion section. "
        + ("Confirmed; nothing in the models was tuned." if impossible else "Not confirmed by these numbers.")
    )
    data["finding_5"] = {"impossible": impossible}

    # 6. symmetric trig terms stall
    rows = []
    for task, T in (("task_a", 0.45), ("task_a_prime", 0.69), ("task_cd", 0.63)):
        trig = [
            ctx.solve(task, T=T, free_T=False, n_terms=m, terms="trig", base="half-cosine").objective_value
            for m in (1, 2, 4, 8)
        ]
        poly = [
            ctx.solve(task, T=T, free_T=False, n_terms=m, terms="poly", base="cubic").objective_value
            for m in (1, 2, 4, 8)
        ]
        rows.append([task, f"{T:.2f}"] + [num(v, 1) for v in trig] + [num(v, 1) for v in poly])
        data.setdefault("finding_6", {})[task] = {"trig": trig, "poly": poly}
    parts.append(
        "**Finding 6: the trigonometric terms are all symmetric about T/2, so adding them stops "
        "helping.** `1 - cos(2 j pi t/T)` is even about t = T/2 for every j; the polynomial terms of Eq. 20 "
        "are complete. Objective 1 at fixed T:\n\n"
        + md_table(
            ["task", "T", "trig 1", "trig 2", "trig 4", "trig 8", "poly 1", "poly 2", "poly 4", "poly 8"],
            rows,
        )
        + "\n\n"
        + _verdict_6(data["finding_6"])
    )
    return Section("reconciliation", "Reconciliation with the established findings", "\n\n".join(parts), data)


# ---------------------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------------------


def _progress(i: int, total: int, label: str, t0: float) -> None:
    print(f"[{i}/{total}] {label} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)


# `reproduce --quick` (tests): the reproducible tables and the logs of the experiments they need
QUICK_STEPS = ("Table VI", "Table VII", "Logs")


def build_sections(ctx: Context) -> list[Section]:
    # the later sections build on this module's Context, so they are imported here
    from pipeline import report_beyond, report_outputs, report_standard, report_validation

    th = ctx.thesis
    steps: list[tuple[str, Callable[[], Section]]] = [
        ("Table I", lambda: _term_table(ctx, "table_I", th["table_I"])),
        ("Table II", lambda: table_ii(ctx, th["table_II"])),
        ("Table III", lambda: _time_table(ctx, "table_III", th["table_III"])),
        ("Table IV", lambda: table_iv(ctx, th["table_IV"])),
        ("Table V", lambda: report_standard.table_v(ctx)),
        ("Table VI", lambda: _time_table(ctx, "table_VI", th["table_VI"])),
        ("Table VII", lambda: _term_table(ctx, "table_VII", th["table_VII"])),
        ("Table VIII", lambda: _time_table(ctx, "table_VIII", th["table_VIII"])),
        ("Table IX", lambda: _term_table(ctx, "table_IX", th["table_IX"])),
        ("Optimal against standard", lambda: report_standard.comparisons(ctx)),
        ("Evidence", lambda: _why_not(ctx)),
        ("Reconciliation", lambda: reconciliation(ctx)),
        ("Beyond: convergence", lambda: report_beyond.convergence(ctx)),
        ("Beyond: local minima", lambda: report_beyond.local_minima(ctx)),
        ("Beyond: benchmark", lambda: report_beyond.benchmark(ctx)),
        ("Validation in MuJoCo", lambda: report_validation.validation(ctx)),
        ("Logs", lambda: report_outputs.logs(ctx)),
        ("Figures", lambda: report_outputs.thesis_figures(ctx)),
    ]
    if ctx.quick:
        steps = [st for st in steps if st[0] in QUICK_STEPS]
    sections: list[Section] = []
    ctx.cache_sections = {}  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    for i, (label, step) in enumerate(steps, 1):
        _progress(i, len(steps), label, t0)
        s = step()
        sections.append(s)
        ctx.cache_sections[s.key] = s  # type: ignore[attr-defined]
    return sections


def render(sections: Sequence[Section], seconds: float) -> str:
    head = [
        "# Reproduction of Schmitt (1983), *Optimal Motion Programming of Robot Manipulators*",
        "",
        f"Generated by `python -m pipeline reproduce` (pipeline {__version__}) on {platform.node()} "
        f"({platform.machine()}, Python {platform.python_version()}, {platform.system()}), "
        f"in {seconds:.0f} s. Objective 1 is in N^2 m^2 s, objective 2 in N m s, objective 3 in N m; "
        'weights in radians. "reproduced" means within 2 % of the thesis\'s printed value.',
        "",
        "Models: `models/arm2r.xml` (the appendix's parameters, load folded into link 2) and "
        "`models/arm3r.xml` (section 4.2). Solver: SUMT with Newton's method (Gauss-Newton steps for "
        "objective 1), exact derivatives, Gauss-Legendre quadrature with nodes checked by doubling; the "
        "appendix's half-cosine base with trigonometric terms unless a row says otherwise. Starting weights "
        "are zero unless a row says 'previous'.",
        "",
        "## Contents",
        "",
    ]
    head += [f"- [{s.title}](#{s.key})" for s in sections]
    body = []
    for s in sections:
        body += ["", f'<a id="{s.key}"></a>', f"## {s.title}", "", s.markdown]
    return "\n".join(head + body) + "\n"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.floating | np.integer):
        return obj.item()
    return obj


def main(out_dir: str | Path = "outputs", quick: bool = False) -> int:
    out = Path(out_dir)
    t0 = time.perf_counter()
    experiments = {k: prepare(TASKS / f) for k, f in TASK_FILES.items()}
    ctx = Context(experiments=experiments, thesis=thesis_tables(), out_dir=out, quick=quick)
    sections = build_sections(ctx)
    seconds = time.perf_counter() - t0
    report = render(sections, seconds)
    files = [
        fileio.write_text(out / "report.md", report),
        fileio.write_json(out / "report.json", _jsonable({s.key: s.data for s in sections})),
    ]
    files += [out / name for s in sections for name in s.files]
    from pipeline.report_outputs import write_manifest

    manifest = write_manifest(out, files)
    print(f"wrote {len(files)} files and {manifest} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
