"""One status vocabulary for every solver (Ritz/SUMT, collocation, the compiled Gauss-Newton stage).

A solver's result carries a :class:`SolveStatus`; the JSON of every command reports its value
(``"status"``) and ``converged`` is exactly ``status == "converged"``. A loop that stops without
settling says so through its own member rather than claiming convergence.
"""

from __future__ import annotations

import enum


class SolveStatus(enum.Enum):
    CONVERGED = "converged"  # the stopping rule held (and every check after it)
    MAX_ITERATIONS = "max_iterations"  # an iteration limit ended the solve first
    LINE_SEARCH_STALLED = "line_search_stalled"  # no step decreased the merit function
    # no step decreased the merit function, with the Newton decrement already near round-off
    # (below 1e-8 of it, above the stopping rule's 1e-13): as good as floating point allows there
    ROUND_OFF = "round_off"
    QUADRATURE_NOT_SETTLED = "quadrature_not_settled"  # doubling the rule still changed the value
    EXCHANGE_NOT_SETTLED = "exchange_not_settled"  # the peak exchange still found higher peaks
    NOT_FINITE = "not_finite"  # a value or derivative was NaN or infinite
    INFEASIBLE = "infeasible"  # no point satisfies the constraints (or none was found)
    DIVERGED = "diverged"  # the iterates ran away (e.g. T without bound)
    NO_START_CONVERGED = "no_start_converged"  # a multi-start none of whose starts converged
    # automatic terms stopped before the optimum settled to the accuracy asked: the next count
    # would have run past the time allowed, or past the largest count (the result is the last
    # count's optimum, with its estimated error)
    TERMS_NOT_SETTLED = "terms_not_settled"

    @property
    def converged(self) -> bool:
        return self is SolveStatus.CONVERGED

    def __str__(self) -> str:
        return self.value


# IPOPT's return statuses (casadi's stats()["return_status"]) in this vocabulary
IPOPT_STATUS = {
    "Solve_Succeeded": SolveStatus.CONVERGED,
    "Solved_To_Acceptable_Level": SolveStatus.MAX_ITERATIONS,
    "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Infeasible_Problem_Detected": SolveStatus.INFEASIBLE,
    "Restoration_Failed": SolveStatus.LINE_SEARCH_STALLED,
    "Error_In_Step_Computation": SolveStatus.LINE_SEARCH_STALLED,
    "Search_Direction_Becomes_Too_Small": SolveStatus.LINE_SEARCH_STALLED,
    "Diverging_Iterates": SolveStatus.DIVERGED,
    "Invalid_Number_Detected": SolveStatus.NOT_FINITE,
}


def ipopt_status(return_status: str) -> SolveStatus:
    """IPOPT's verdict in the shared vocabulary (anything unlisted is a line-search failure)."""
    return IPOPT_STATUS.get(return_status, SolveStatus.LINE_SEARCH_STALLED)
