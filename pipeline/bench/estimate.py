"""How long a benchmark run will take, estimated before it starts from what it will run.

The times are those of each part in one default run (``bench --json`` on this project's 2-core
machine, shared, load 2 to 3: 9 min in all; the README's run, on a quieter machine, took 7): per
case by its number of joints (the reference, the mesh searches and the timing rounds), per case
that times the solve against the terms, per case within limits, per layout study. A case of a
number of joints between the measured ones takes the time interpolated linearly between them;
past the largest, a time growing as the square of the joints (the collocation NLPs); below the
smallest, the smallest's. Not counted: compiling a model's kernels the first time (cached after),
and FDDP's searches (``--peers``: not measured here, Crocoddyl not being in the lock). A slower
or busier machine takes longer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pipeline.bench.cases import BenchCase
from pipeline.bench.limits import limits_cases

# measured seconds by number of joints (2: task_a and task_a_prime, 3: task_cd, 6 and 7: the test arms)
CASE_SECONDS = {2: 9.5, 3: 35.0, 6: 25.0, 7: 47.0}
SCALING_SECONDS = {2: 7.0, 3: 9.0, 7: 13.0}
LIMITS_SECONDS = {2: 11.0, 7: 225.0}  # the 7R's least time: a reference refined to 80 points, 7 s solves
# one layout study (serial in its own process, on 1 and on 2 workers, 3 rounds each, the clusters
# started and warmed): the mean of the default two, the 2R's 64 placements (45 s) and the PUMA's 16 (95 s)
LAYOUT_SECONDS = 70.0


def _by_joints(table: dict[int, float], n: int) -> float:
    counts = sorted(table)
    if n <= counts[0]:
        return table[counts[0]]
    if n >= counts[-1]:
        return table[counts[-1]] * (n / counts[-1]) ** 2
    hi = next(k for k in counts if k >= n)
    lo = max(k for k in counts if k <= n)
    if hi == lo:
        return table[lo]
    return table[lo] + (table[hi] - table[lo]) * (n - lo) / (hi - lo)


@dataclass(frozen=True)
class Estimate:
    """A run's estimated duration (seconds) and what it counts."""

    seconds: float
    cases: int
    scaling: int
    limits: int
    layout: int
    peers: bool

    def line(self) -> str:
        """The one line printed before the run."""
        parts = [f"{self.cases} case(s)"]
        if self.scaling:
            parts.append(f"the terms' scaling on {self.scaling}")
        if self.limits:
            parts.append(f"within limits on {self.limits}")
        if self.layout:
            parts.append(f"{self.layout} layout stud{'y' if self.layout == 1 else 'ies'}")
        duration = f"{self.seconds:.0f} s" if self.seconds < 120 else f"{math.ceil(self.seconds / 60)} min"
        return (
            f"bench: {', '.join(parts)}: estimated {duration} (the parts' times measured on a 2-core "
            "machine, by the cases' joints"
            + ("; FDDP's searches not counted" if self.peers else "")
            + "; a slower or busier machine takes longer)"
        )


KINEMATIC_SECONDS = 70.0  # the least time against its closed form: two automatic solves (30 s at most) + meshes
FRESH_SECONDS = (
    5.0  # the fresh processes against the steady state (pipeline.bench.fresh): 5 x 0.6 s and the warm solves
)


def estimate(
    bench_cases: Sequence[BenchCase], peers: bool, with_scaling: bool, with_limits: bool, layout_studies: int
) -> Estimate:
    """The estimated duration of :func:`pipeline.bench.run` on ``bench_cases`` with these options,
    plus ``layout_studies`` layout studies (:func:`pipeline.bench.layout.layout_rates`)."""
    joints = [c.experiment.robot.n for c in bench_cases]
    scaling = [c.experiment.robot.n for c in bench_cases if c.scaling] if with_scaling else []
    limits = [c.experiment.robot.n for c in limits_cases(bench_cases)] if with_limits else []
    seconds = (
        sum(_by_joints(CASE_SECONDS, n) for n in joints)
        + sum(_by_joints(SCALING_SECONDS, n) for n in scaling)
        + sum(_by_joints(LIMITS_SECONDS, n) for n in limits)
        + LAYOUT_SECONDS * layout_studies
        + FRESH_SECONDS
        + (KINEMATIC_SECONDS if with_limits else 0.0)
    )
    return Estimate(seconds, len(joints), len(scaling), len(limits), layout_studies, peers)
