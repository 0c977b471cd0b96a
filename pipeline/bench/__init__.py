"""Benchmark: the Ritz solve against direct collocation at equal accuracy (and, optionally, FDDP).

For each case (a prepared experiment and a T; objective 1, fixed T; :mod:`~pipeline.bench.cases`):

1. the reference: collocation refined on successively finer meshes and extrapolated
   (:mod:`~pipeline.bench.reference`);
2. the Ritz solve with the recommended family and the automatic term count, from zero
   weights; its relative error against the reference should be within ``ACCURACY`` (0.05 %);
3. collocation at equal accuracy: the smallest mesh whose value is as close to the reference as
   the Ritz value is (:mod:`~pipeline.bench.mesh`); every tried mesh is reported;
4. optionally (``peers``, needs ``pip install .[peers]``) Crocoddyl's FDDP on the same problem
   at the smallest horizon within the same accuracy (:mod:`~pipeline.bench.peers`);
5. the same three at the accuracy target ``ACCURACY``: the fewest terms, the smallest mesh, the
   smallest horizon within it (:mod:`~pipeline.bench.compare`, whose :func:`target_met` is the
   benchmark's one verdict, at that accuracy);
6. timing: the solves are repeated interleaved (Ritz, collocation, [FDDP], Ritz, ...), one
   BLAS/OpenMP thread for all, medians of wall-clock and of process CPU time
   (:mod:`~pipeline.bench.timing`). Every solve is cold (Ritz from zero weights, collocation from
   the half-cosine base motion, FDDP from the same motion); one-time set-up is not timed
   (building compiled kernels, the collocation NLP and its IPOPT instance, the FDDP problem), and
   caches of it are reused by all.

Besides: a fresh process's solve against the steady state (:mod:`~pipeline.bench.fresh`),
the solve time against the terms per joint (:func:`scaling`), the solves within limits
(:mod:`~pipeline.bench.limits`), the layout study's rates (:mod:`~pipeline.bench.layout`, not
imported here: it brings Dask), the duration estimate printed before a run
(:mod:`~pipeline.bench.estimate`) and the text (:mod:`~pipeline.bench.report`).

Speed is measured here, never asserted by tests. On a shared machine wall-clock times are
noisy: compare the ratios measured in one run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from pipeline.bench import timing
from pipeline.bench.cases import BenchCase, default_cases, generic_cases, task_cases
from pipeline.bench.compare import ACCURACY, SPEEDUP_TARGET, run_case, scaling, target_met
from pipeline.bench.estimate import Estimate, estimate
from pipeline.bench.fresh import fresh_process
from pipeline.bench.kinematic import kinematic_case, run_kinematic_case
from pipeline.bench.limits import limits_cases, run_limits_case
from pipeline.bench.mesh import MESH_GRANULARITY, smallest_sufficient
from pipeline.bench.peers import FddpCase, peer_terminal_weight, peers_available
from pipeline.bench.report import format_table, joints_growth, layout_line
from pipeline.bench.timing import interleaved, machine
from pipeline.ritz.expansion import RECOMMENDED_FAMILY

__all__ = [
    "ACCURACY",
    "MESH_GRANULARITY",
    "SPEEDUP_TARGET",
    "BenchCase",
    "Estimate",
    "FddpCase",
    "default_cases",
    "estimate",
    "format_table",
    "generic_cases",
    "interleaved",
    "joints_growth",
    "layout_line",
    "limits_cases",
    "machine",
    "peer_terminal_weight",
    "peers_available",
    "run",
    "run_case",
    "run_limits_case",
    "scaling",
    "smallest_sufficient",
    "target_met",
    "task_cases",
]


def run(
    bench_cases: Sequence[BenchCase],
    log: Callable[[str], None] | None = None,
    peers: bool = False,
    with_scaling: bool = True,
    with_limits: bool = True,
) -> dict:
    """Run the benchmark on ``bench_cases``; ``with_limits``: also the solves within limits
    (:func:`run_limits_case`) on the case of fewest joints and the case of most.

    Raises:
        ValueError: no case.
        RuntimeError: ``peers`` without Crocoddyl and Pinocchio installed.
    """
    if not bench_cases:
        raise ValueError("the benchmark needs at least one case")
    if peers and not peers_available():
        raise RuntimeError("bench --peers needs crocoddyl and pin (pip install .[peers])")
    cases = [run_case(c, peers, log) for c in bench_cases]
    rows = []
    if with_scaling:
        for c in bench_cases:
            if c.scaling:
                rows += scaling(c, log=log)
    limits = [run_limits_case(c, log) for c in limits_cases(bench_cases)] if with_limits else []
    kin_case = kinematic_case(bench_cases) if with_limits else None
    kinematic = run_kinematic_case(kin_case, log) if kin_case is not None else None
    fewest = min(bench_cases, key=lambda c: c.experiment.robot.n)
    if log:
        log(f"bench: a fresh process against the steady state ({fewest.name})")
    path = fewest.experiment.task.path
    first = fresh_process(path) if path.is_file() else None  # a generated case has no file to run
    return {
        "cases": cases,
        "fresh_process": first,
        "kinematic": kinematic,
        "scaling": rows,
        "limits": limits,
        "joints_growth": joints_growth(cases),
        # every case's target_met: at the one accuracy ACCURACY (see compare.target_met)
        "all_targets_met": all(c["target_met"] for c in cases),
        "machine": machine(),
        "backend": getattr(bench_cases[0].experiment.dynamics, "backend", "python"),
        "settings": {
            "accuracy": ACCURACY,
            "speedup_target": SPEEDUP_TARGET,
            "mesh_granularity": MESH_GRANULARITY,
            "min_repeats": timing.MIN_REPEATS,
            "family": RECOMMENDED_FAMILY,
            "threads": 1,
        },
    }
