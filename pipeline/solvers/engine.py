"""Where a Ritz solve runs: the compiled SUMT stages or the NumPy reference, and BLAS threads."""

from __future__ import annotations

import contextlib
import math
from typing import TYPE_CHECKING

import numpy as np

from pipeline.problem.program import program_terms
from pipeline.problem.spec import ProgramSpec
from pipeline.problem.terms import Term
from pipeline.solvers import compiled, sumt
from pipeline.solvers.nlp import MotionNLP
from pipeline.status import SolveStatus

if TYPE_CHECKING:  # keeps this module (and task files) free of MuJoCo imports
    from pipeline.model.dynamics import Dynamics


# under contention outweighs the gain when idle, so the threshold sits at the largest size
# measured. The compiled stages use no BLAS.
BLAS_THREADS_MIN_VARIABLES = 1024

_THREADPOOLS = None
_LIMITED = False  # inside a blas_threads block (nested ones cost nothing)


def _blas_pools() -> list | None:
    """The BLAS thread pools of this process (found once: threadpoolctl scans the loaded
    libraries, tens of milliseconds), or None without threadpoolctl."""
    global _THREADPOOLS
    if _THREADPOOLS is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # an optional speed-up: without it, the BLAS's own default
            return None
        _THREADPOOLS = [lc for lc in ThreadpoolController().lib_controllers if lc.user_api == "blas"]
    return _THREADPOOLS


def warm_up(dyn) -> None:
    """Load once per process what every solve of ``dyn`` uses, so that the first solve's time is
    the steady state's: the compiled kernels (built on first use of a model), the compiled SUMT
    stage for its joint count, and the BLAS thread pools. Called by
    :func:`pipeline.solvers.driver.solve` before its clock starts (a no-op once loaded)."""
    _blas_pools()
    kernels = getattr(dyn, "kernels", None)
    if kernels is not None:
        compiled.available(kernels)


@contextlib.contextmanager
def blas_threads(variables: int):
    """One BLAS thread for a problem of fewer than BLAS_THREADS_MIN_VARIABLES variables."""
    global _LIMITED
    pools = None if variables >= BLAS_THREADS_MIN_VARIABLES or _LIMITED else _blas_pools()
    if pools is None:
        yield
        return
    previous = [lc.get_num_threads() for lc in pools]
    for lc in pools:
        lc.set_num_threads(1)
    _LIMITED = True
    try:
        yield
    finally:
        _LIMITED = False
        for lc, k in zip(pools, previous, strict=True):
            lc.set_num_threads(k)


ENGINES = ("auto", "compiled", "python")


# ---------------------------------------------------------------------------------------------
# The compiled stages
# ---------------------------------------------------------------------------------------------

# the compiled stage's return codes (pipeline/solvers/compiled/stage.h) in the shared vocabulary
COMPILED_STATUS = {
    0: SolveStatus.CONVERGED,
    1: SolveStatus.MAX_ITERATIONS,
    2: SolveStatus.LINE_SEARCH_STALLED,
    3: SolveStatus.NOT_FINITE,
    5: SolveStatus.NOT_FINITE,
    7: SolveStatus.ROUND_OFF,
}


def compiled_terms(terms: list[Term]) -> bool:
    """Whether the compiled stage has every term of a program (a C kernel for each; the absolute
    torques' slacks and the drives' electrical energy stay with the Python reference)."""
    objectives = [t for t in terms if t.objective]
    border = sum(1 for t in terms if t.kernel == "peak")  # variables of their own beside T
    return len(objectives) <= 1 and border <= 1 and all(t.kernel in compiled.KERNELS for t in terms)


def compiled_available(spec: ProgramSpec, dyn: Dynamics, terms: list[Term] | None = None) -> bool:
    """Whether ``spec`` can run on the compiled path: dynamics with compiled kernels (and a C
    compiler), and terms the compiled stage has (:func:`compiled_terms`)."""
    kernels = getattr(dyn, "kernels", None)
    if kernels is None or not compiled.available(kernels):
        return False
    return compiled_terms(program_terms(spec) if terms is None else terms)


def python_reason(spec: ProgramSpec, dyn: Dynamics, terms: list[Term] | None = None) -> str:
    """Why a solve of ``spec`` runs on the NumPy reference ("" where the compiled stage can)."""
    kernels = getattr(dyn, "kernels", None)
    if kernels is None or not compiled.available(kernels):
        return f"the dynamics ({getattr(dyn, 'name', type(dyn).__name__)}) have no compiled kernels"
    terms = program_terms(spec) if terms is None else terms
    missing = [t.name for t in terms if t.kernel not in compiled.KERNELS]
    if missing:
        return f"no C kernel for {', '.join(missing)}"
    if len([t for t in terms if t.objective]) > 1:
        return "the compiled stage takes one objective term"
    return ""


def use_compiled(spec: ProgramSpec, dyn: Dynamics, engine: str, terms: list[Term] | None = None) -> bool:
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "python":
        return False
    ok = compiled_available(spec, dyn, terms)
    if engine == "compiled" and not ok:
        raise ValueError("the compiled path needs compiled dynamics kernels and terms that all have a C kernel")
    return ok


def compiled_hessian_mode(spec: ProgramSpec) -> int:
    """The compiled stages' Newton matrix for objective 1: 0 Gauss-Newton, 1 exact (where not
    positive definite: the reference's modification), 2 exact where positive definite and
    Gauss-Newton where not.

    ``"auto"``: 2 at fixed T, 1 with free T (as the Python path, whose multi-start results the
    thesis's tables report). Exact steps converge quadratically where Gauss-Newton's converge
    linearly at the rate of the residual; the torques' curvature costs about as much per node
    as their Jacobian (measured on the 6R test task: about 8 iterations against 46)."""
    if spec.hessian == "gauss-newton":
        return 0
    if spec.hessian == "exact" or spec.free_T:
        return 1
    return 2


class CompiledNLP(MotionNLP):
    """The same NLP whose order-0 evaluations and whole SUMT stages run in compiled code
    (:class:`pipeline.solvers.compiled.RitzProblem`: the terms' C kernels); first and second
    derivatives, which SUMT's outer loop needs only for a phase-1 search, come from the Python
    reference. Phase 1 takes
    values and derivatives from one path, the reference (:attr:`reference`): values of the one
    and derivatives of the other differ at round-off, and near the boundary that gave NaN
    directions."""

    def __init__(self, spec, dyn, nodes, weights, constrained=None, terms=None):
        super().__init__(spec, dyn, nodes, weights, constrained, terms)
        self.reference = MotionNLP(spec, dyn, nodes, weights, constrained, self.terms)
        g, p = self.exp.term_shapes(self.s)
        gb, pb, cb = self.exp.base_parts(self.s)
        N = len(self.s)
        constrained_nodes = self.cmask if self.constrained_terms else np.zeros(N, dtype=bool)
        self.problem = compiled.problem(
            dyn.kernels,
            terms=g,
            term_powers=p,
            base=gb,
            base_powers=pb,
            base_coef=cb,
            weights=self.w,
            constrained=constrained_nodes,
            program=self._program(),
            free_T=spec.free_T,
            T=spec.T,
            exact=compiled_hessian_mode(spec),
        )
        if self.problem.ng != self.ng or self.problem.nx != self.n:  # one layout, both engines
            raise RuntimeError(f"compiled stage layout ({self.problem.nx}, {self.problem.ng}) != ({self.n}, {self.ng})")

    def _program(self) -> tuple:
        """The terms as the compiled stage takes them: (kernel, first row, border index, data)."""
        return tuple(
            (t.kernel, rows.start, (sl.start - self.nc) if sl.stop > sl.start else -1, t.kernel_data(self.n_joints))
            for t, rows, sl in zip(self.terms, self.row_slices, self.var_slices, strict=True)
        )

    def evaluate(self, x: np.ndarray, order: int) -> sumt.Evaluation:
        if order > 0:
            return super().evaluate(x, order)
        T = x[self.iT] if self.iT is not None else self.spec.T
        if not T > 0:
            return sumt.Evaluation(f=math.inf, g=np.full(self.ng, -math.inf), h=np.zeros(0))
        code, f, _P, g = self.problem.evaluate(x, 0.0)
        if code not in (0, 1):
            f = math.nan
        return sumt.Evaluation(f=f, g=g, h=np.zeros(0))

    def minimize_penalty(self, x: np.ndarray, r: float, opts: sumt.Options, shift: bool = False):
        """One SUMT stage in compiled code: (x, evaluation at x, iterations, status); ``shift``: a
        retried stage's modification (sumt._newton_direction)."""
        x, _f, _P, its, code = self.problem.minimize(x, r, opts.max_newton, opts.newton_tol, shift)
        return x, self.evaluate(x, 0), its, COMPILED_STATUS.get(code, SolveStatus.NOT_FINITE)
