"""A fresh process against the steady state: ``pipeline solve TASK --json`` run as a user runs
it, each time in a new interpreter (one BLAS thread), against the same solve repeated in one
process. What it measures: the solve's own time in a fresh process (``solve_seconds``, whose
clock starts after the libraries are loaded and the first problem's data built) over the warm
median, and the wall time of the whole command outside its solve (interpreter, imports, model,
kernels, output)."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

FRESH_RUNS = 5  # fresh processes
WARM_RUNS = 9  # solves in one process (the first one not counted)
SINGLE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def fresh_process(task: str | Path, runs: int | None = None) -> dict:
    """Median fresh and warm solve times of ``task`` and the fresh command's wall time."""
    from pipeline.solvers import driver

    runs = runs or FRESH_RUNS
    from pipeline.tasks.experiment import prepare

    env = {**os.environ, **SINGLE_THREAD}
    walls, solves = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "pipeline", "solve", str(task), "--json"], capture_output=True, text=True, env=env
        )
        walls.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            raise RuntimeError(f"bench: the fresh solve of {task} failed: {proc.stderr.strip()[-300:]}")
        solves.append(float(json.loads(proc.stdout)["solve_seconds"]))
    exp = prepare(task)
    warm = [driver.solve(exp.spec, exp.dynamics).solve_seconds for _ in range(WARM_RUNS)][1:]
    fresh, steady, wall = statistics.median(solves), statistics.median(warm), statistics.median(walls)
    return {
        "task": exp.task.name,
        "runs": runs,
        "fresh_solve_seconds": fresh,
        "warm_solve_seconds": steady,
        "ratio": fresh / steady if steady > 0 else None,
        "wall_seconds": wall,
        "outside_solve_seconds": wall - fresh,
    }


def fresh_line(row: dict) -> str:
    return (
        f"fresh process ({row['task']}, median of {row['runs']} `pipeline solve --json`): solve "
        f"{1e3 * row['fresh_solve_seconds']:.3g} ms against {1e3 * row['warm_solve_seconds']:.3g} ms warm "
        f"(x{row['ratio']:.2f}); the command's wall time {row['wall_seconds']:.2f} s, "
        f"{row['outside_solve_seconds']:.2f} s outside its solve"
    )
