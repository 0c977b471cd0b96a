"""Bounded resources: what a command's sizes imply, checked before anything is allocated.

Every command estimates the memory its sizes need (terms, quadrature nodes, peak grid, mesh,
simulation steps = T / dt, export samples, layout placements) and refuses, with exit status 2
and one line naming the size and the limit, anything beyond the budget: by default
:data:`DEFAULT_FRACTION` of the memory available when the command starts (``MemAvailable``),
or ``PIPELINE_MEMORY_BUDGET`` (bytes, or with a unit: ``512M``, ``4G``). The estimates are
upper bounds of the arrays each stage holds at once (float64), times :data:`SAFETY` for
temporaries. Work is bounded too: every iterative loop has an iteration limit (README, "Limits
of the machine").
"""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass

from pipeline.errors import InputError

DEFAULT_FRACTION = 0.5  # of MemAvailable
SAFETY = 4.0  # temporaries, copies, Python objects around the big arrays
FLOAT = 8  # bytes
ENV = "PIPELINE_MEMORY_BUDGET"
_UNITS = {"": 1, "K": 1024, "M": 1024**2, "G": 1024**3, "T": 1024**4}


@functools.lru_cache(maxsize=1)
def available_memory() -> int:
    """Bytes the kernel reports as available (MemAvailable) when first asked in this process, or
    4 GiB where it cannot tell (read once: solves in a loop should not each read /proc)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 4 * 1024**3


def parse_size(text: str, where: str) -> int:
    """``"512M"``, ``"4G"``, ``"1000000"`` -> bytes."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([KMGT]?)i?B?\s*", str(text), re.IGNORECASE)
    if not m:
        raise InputError(f"{where}: expected a size such as 512M or 4G, got {text!r}")
    value = float(m.group(1)) * _UNITS[m.group(2).upper()]
    if value < 1:
        raise InputError(f"{where}: must be at least 1 byte, got {text!r}")
    return int(value)


def budget() -> int:
    """The memory budget in bytes (see the module docstring)."""
    text = os.environ.get(ENV)
    if text:
        return parse_size(text, ENV)
    return int(DEFAULT_FRACTION * available_memory())


def _human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TiB"


@dataclass(frozen=True)
class Need:
    """One size and the memory it implies."""

    what: str  # e.g. "--n-terms 10000 (weights per joint)"
    bytes: float


def check(*needs: Need) -> None:
    """Refuse (InputError, one line) when the sizes need more memory than the budget."""
    limit = budget()
    total = sum(n.bytes for n in needs) * SAFETY
    if total > limit:
        worst = max(needs, key=lambda n: n.bytes)
        raise InputError(
            f"{worst.what}: needs about {_human(total)} of memory, beyond the budget of {_human(limit)} "
            f"({ENV} sets it; default {DEFAULT_FRACTION:.0%} of the memory available)"
        )


def ritz(joints: int, terms: int, nodes: int, what: str) -> Need:
    """A Ritz solve: term values at the nodes, the Jacobian of the torques, the Newton matrix."""
    weights = joints * terms
    floats = 12 * terms * nodes + 3 * joints * weights * nodes + weights**2 + 27 * joints**2 * nodes
    return Need(what, FLOAT * floats)


def collocation(joints: int, mesh: int, what: str) -> Need:
    """Collocation on ``mesh`` points: the variables, and the sparse KKT system (dense blocks per point)."""
    points = 2 * mesh - 1
    return Need(what, FLOAT * points * (60 * joints**2 + 40 * joints) * 20)


def samples(joints: int, count: int, per_sample: int, what: str) -> Need:
    """A sampled motion (a simulation's steps, an export's rows, a peak grid)."""
    return Need(what, FLOAT * count * joints * per_sample)


LIMIT_KINDS = 5  # position, velocity, acceleration, torque, jerk: two bounds each per joint and node
RULE_NODES_MAX = 16384  # Gauss-Legendre nodes at most: Romberg's finest level has as many panels
RULE_SECONDS_PER_NODE2 = 2.5e-8  # building an N-node rule: about this times N^2 s (measured, 1000-8000)


def peak_grid(joints: int, terms: int, points: int, what: str) -> Need:
    """The peak objective's and the limits' constraint nodes: the terms' values there and, per
    node, up to two rows per joint and limit kind of the constraint Jacobian."""
    weights = joints * terms
    floats = points * (12 * terms + 2 * LIMIT_KINDS * joints * (weights + 1))
    return Need(what, FLOAT * floats)


def check_rule(nodes: int, what: str) -> None:
    """Refuse (one line) a Gauss-Legendre rule whose construction alone would take minutes: its
    nodes are found by Newton's method on P_N, O(N^2) work (:func:`pipeline.ritz.quadrature.legendre_gauss`)."""
    if nodes > RULE_NODES_MAX:
        count = str(nodes) if nodes < 10**12 else f"about 10^{len(str(nodes)) - 1}"
        seconds = RULE_SECONDS_PER_NODE2 * float(min(nodes, 10**150)) ** 2  # an int beyond float range too
        raise InputError(
            f"{what}: a Gauss-Legendre rule of {count} nodes needs O(N^2) work to build, about "
            f"{_duration(seconds)} here; at most {RULE_NODES_MAX} nodes (Romberg's finest level, "
            f"about {_duration(RULE_SECONDS_PER_NODE2 * RULE_NODES_MAX**2)})"
        )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.3g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.3g} h"
    return f"{seconds / 86400:.3g} days"
