"""What a finished layout study leaves in its folder, and its summary as plain data.

``DIR/layout.parquet`` (every placement: see :func:`pipeline.layout.evaluate.columns`),
``DIR/summary.json`` (:func:`summarize`), ``DIR/objective.png`` and ``DIR/feasibility.png``
(:mod:`pipeline.layout.maps`), and ``DIR/layout.rrd``: a Rerun recording of the optimal motions
at the nominal and at the best placement (:func:`pipeline.io.rerun_log.write_rrd`). Every file
is written atomically.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.layout import maps
from pipeline.layout.evaluate import OUTCOMES, Bound, evaluate_placement
from pipeline.layout.runner import StudyRun, write_parquet
from pipeline.layout.study import COLUMNS
from pipeline.problem.limits import KINDS
from pipeline.problem.objectives import OBJECTIVES
from pipeline.ritz.expansion import Boundary
from pipeline.util.files import all_or_nothing, write_json

TABLE_FILE = "layout.parquet"
SUMMARY_FILE = "summary.json"
OBJECTIVE_MAP = "objective.png"
FEASIBILITY_MAP = "feasibility.png"
RECORDING = "layout.rrd"
SAMPLES = 201  # samples of each motion in the recording


def _num(x: Any) -> float | None:
    return float(x) if x is not None and isinstance(x, int | float) and math.isfinite(x) else None


def placement_record(bound: Bound, row: dict[str, Any]) -> dict[str, Any]:
    """One placement of the table as the summary shows it."""
    joints = bound.joints
    rec: dict[str, Any] = {
        "index": row["index"],
        "placement": {c: row[c] for c in COLUMNS.values()},
        "outcome": row["outcome"],
        "objective_value": _num(row["objective_value"]),
        "T": _num(row["T"]),
        "within_limits": row["within_limits"],
        "feasible": row["feasible"],
        "standard_value": _num(row["standard_value"]),
    }
    if row["note"]:
        rec["note"] = row["note"]
    if row["outcome"] in ("ok", "not_converged"):
        rec["q0"] = {j: row[f"q0_{j}"] for j in joints}
        rec["qT"] = {j: row[f"qT_{j}"] for j in joints}
        if bound.limit_columns:
            per_kind = {}
            for kind in KINDS:
                uses = [row[c] for k, _, c in bound.limit_columns if k == kind]
                if uses:
                    per_kind[kind] = 1.0 - max(uses)
            rec["margin"] = {"nearest": 1.0 - row["max_use"], "binding": row["binding"], "per_kind": per_kind}
        else:
            rec["margin"] = None
    return rec


def _rows(table: dict[str, list]) -> list[dict[str, Any]]:
    names = list(table)
    return [dict(zip(names, values, strict=True)) for values in zip(*(table[n] for n in names), strict=True)]


def best_row(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The feasible placement of least objective (the first of equals), or None."""
    pool = [r for r in rows if r["feasible"] and math.isfinite(r["objective_value"])]
    return min(pool, key=lambda r: (r["objective_value"], r["index"])) if pool else None


def nominal_row(run: StudyRun, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The nominal placement's row: from the table when the grid has it, else computed here."""
    index = run.bound.study.grid.nominal_index()
    if index is not None:
        return rows[index]
    row, _ = evaluate_placement(run.bound, -1, None, np.zeros(4))
    return row


def summarize(run: StudyRun, rows: list[dict[str, Any]] | None = None, nominal: dict | None = None) -> dict[str, Any]:
    """The study's summary: counts per outcome, the nominal and the best placement (objective,
    margin to the limits), and what ran."""
    table = run.table.to_pydict()
    rows = rows if rows is not None else _rows(table)
    bound = run.bound
    exp = bound.exp
    counts = {o: 0 for o in OUTCOMES}
    for o in table["outcome"]:
        counts[o] += 1
    best = best_row(rows)
    nominal = nominal if nominal is not None else nominal_row(run, rows)
    obj = OBJECTIVES[exp.spec.objective]
    out = {
        "task": exp.task.name,
        "task_file": str(exp.task.path),
        "model": str(exp.task.model),
        "model_sha256": run.identity["model_sha256"],
        "objective": {"name": obj.name, "unit": obj.unit, "limits_enforced": exp.spec.bounds is not None},
        "joints": list(bound.joints),
        "grid": bound.study.grid.to_dict(),
        "placements": len(rows),
        "outcomes": counts,
        "feasible": int(sum(table["feasible"])),
        "limits": exp.limits.to_dict(),
        "nominal": placement_record(bound, nominal),
        "best": placement_record(bound, best) if best is not None else None,
        "chunks": run.chunks,
        "chunks_resumed": run.chunks_resumed,
        "placements_run": run.placements_run,
        "seconds": run.seconds,
        "placements_per_second": run.rate if run.placements_run else None,
    }
    if best is not None:
        if out["nominal"]["objective_value"]:
            out["best"]["relative_to_nominal"] = best["objective_value"] / out["nominal"]["objective_value"]
        # axes on which the best placement is the first or last value: a better one may lie beyond
        grid = bound.study.grid
        out["best"]["on_grid_edge"] = [
            COLUMNS[a] for a in grid.varying() if best[COLUMNS[a]] in (grid.axis(a).values[0], grid.axis(a).values[-1])
        ]
    return out


def motion_of(bound: Bound, row: dict[str, Any], name: str):
    """The optimal motion of a placement's row as a :class:`~pipeline.trajectory.Trajectory`."""
    from pipeline.problem.spec import states
    from pipeline.trajectory import from_states

    exp, st = bound.exp, bound.stations
    joints = bound.joints
    q0 = np.array([row[f"q0_{j}"] for j in joints])
    qT = np.array([row[f"qT_{j}"] for j in joints])
    placement = np.array([row[c] for c in COLUMNS.values()])
    b = exp.spec.boundary
    boundary = Boundary(q0, qT, st.velocity(0, b.qd0, q0, placement), st.velocity(1, b.qdT, qT, placement))
    spec = replace(exp.spec, boundary=boundary, T=row["T"])
    weights = np.asarray(row["weights"], dtype=float).reshape(len(joints), spec.n_terms)
    t = np.linspace(0.0, row["T"], SAMPLES)
    meta = {"placement": {c: row[c] for c in COLUMNS.values()}, "objective_value": row["objective_value"]}
    return from_states(name, exp.robot, exp.dynamics, t, states(spec, weights, row["T"], t), **meta)


def write_outputs(run: StudyRun, out_dir: str | Path) -> tuple[dict[str, Any], list[Path]]:
    """Write the finished study's files into ``out_dir``: (summary, paths written). All or
    nothing (:func:`pipeline.util.files.all_or_nothing`): a refused file (a full disk) leaves
    none of them in place, and an earlier run's as they were; the chunks stay, for ``--resume``."""
    with all_or_nothing():
        return _write_outputs(run, out_dir)


def _write_outputs(run: StudyRun, out_dir: str | Path) -> tuple[dict[str, Any], list[Path]]:
    from pipeline.io import outputs

    out = Path(out_dir)
    bound = run.bound
    exp = bound.exp
    table = run.table.to_pydict()
    rows = _rows(table)
    nominal = nominal_row(run, rows)
    best = best_row(rows)
    summary = summarize(run, rows, nominal)
    paths = [write_parquet(out / TABLE_FILE, run.table)]
    data = maps.map_data(table, bound.study.grid)
    marks = {"nominal placement": (0.0, 0.0)}
    if best is not None:
        marks["best feasible placement"] = maps.mark(data, best)
    obj = OBJECTIVES[exp.spec.objective]
    paths.append(
        maps.objective_map(
            out / OBJECTIVE_MAP,
            data,
            f"{exp.task.name}: {obj.description} over placements",
            f"{obj.name} [{obj.unit}]",
            marks,
        )
    )
    paths.append(maps.feasibility_map(out / FEASIBILITY_MAP, data, f"{exp.task.name}: feasibility", marks))
    motions = []
    if nominal["outcome"] in ("ok", "not_converged") and nominal["weights"]:
        motions.append(motion_of(bound, nominal, "nominal"))
    if best is not None:
        motions.append(motion_of(bound, best, "best"))
    if motions:
        metadata = {
            "task": exp.task.name,
            "study": "layout",
            "nominal": summary["nominal"],
            "best": summary["best"],
        }
        paths.extend(outputs.write(out, Path(RECORDING).stem, exp.robot, motions, metadata, ("rrd",)))
    summary["files"] = [p.name for p in [*paths, out / SUMMARY_FILE]]
    paths.append(write_json(out / SUMMARY_FILE, _jsonable(summary)))
    return summary, paths


def _jsonable(obj: Any) -> Any:
    """JSON-ready (numpy scalars as Python's, non-finite floats as null)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
