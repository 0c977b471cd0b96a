"""Terms: what a motion program is made of.

A program is a list of terms (Drake's costs and constraints bound to a program; mink's tasks
that each return their own contribution): objectives (an integral of the torques and speeds,
the peak torque, the traveling time) and constraints (a bound on a joint quantity at the
constraint nodes, the range of a free traveling time). Every solver consumes the same list:

* the Ritz NLP (:mod:`pipeline.solvers.nlp`) asks each term for its :class:`Part` at the nodes
  of the motion (:meth:`Term.evaluate`): its objective value, its constraint rows, their first
  derivatives in the NLP's variables and its piece of the Hessian (:class:`Curvature`), built
  from the motion's derivatives that :class:`NodeMotion` carries;
* the compiled SUMT stage runs the terms that name a C kernel (:attr:`Term.kernel`) on the same
  nodes (:mod:`pipeline.solvers.compiled`); a program with a term that has none runs on the
  NumPy reference;
* collocation (:mod:`pipeline.solvers.collocation`) asks each term for its CasADi form on the
  collocation points (:meth:`Term.collocation`, :meth:`Term.collocation_values`);
* the solve driver asks the constraint terms where the continuous motion exceeds them between
  nodes (:meth:`Term.excess`), and the objective terms for their accurate value on a motion
  (:meth:`Term.value`).

So a new objective or constraint is one new :class:`Term` subclass (plus a C kernel where it
needs the fast path); :func:`pipeline.problem.program.register_objective` names an objective for
task files. Arrays are joint first, SI units; nodes are normalised times ``s = t / T``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

StatesFn = Callable[[np.ndarray], np.ndarray]  # times (N,) -> (q, qd, qdd), shape (3, n, N)
EMPTY = np.zeros(0)

# The quantities a term may read at a node, in this order: the torque and the three states.
# A local derivative ``d[a]`` of a term is with respect to channel ``a``; its chain to the NLP's
# variables goes through ``NodeMotion.X(a)`` (J for the torque, G[d] for the states).
CHANNELS = ("tau", "q", "qd", "qdd")
# the jerk (third time derivative), a channel beyond those: no term's kernel reads it, and its
# curvature (T only enters nonlinearly) is the NLP's, through Curvature.mu_jerk
JERK = 4


@dataclass
class Curvature:
    """A term's piece of the Hessian of ``sigma f + sum_j mu_j g_j`` (its own f and rows):
    ``H`` the explicit part over all variables ``(nx, nx)``; ``lam`` ``(n, N)`` the weights of the
    torques' own curvature ``sum_ik lam_ik d2 tau_ik / dx2`` and ``mu_z`` ``(3, n, N)`` those of
    the states' second derivatives (only T enters the states nonlinearly), which the NLP applies
    once for all terms together."""

    H: np.ndarray | None = None
    lam: np.ndarray | None = None
    mu_z: np.ndarray | None = None
    mu_jerk: np.ndarray | None = None  # (n, N): weights of the jerks' second derivatives
    # (n, N): a sum of squares' own torque curvature, which a hybrid Newton step takes where the
    # Hessian with it is positive definite and leaves out (Gauss-Newton's) where not
    lam_objective: np.ndarray | None = None


CurvatureFn = Callable[[float, np.ndarray], Curvature]  # (sigma, mu of the term's rows) -> Curvature


@dataclass
class Part:
    """A term's contribution at one point: objective value ``f``, constraint values ``g`` (each
    required to stay positive), and for ``order >= 1`` their gradients (``df`` ``(nx,)``, ``dg``
    ``(m, nx)``), for ``order >= 2`` ``curvature``."""

    f: float = 0.0
    g: np.ndarray = field(default_factory=lambda: EMPTY)
    df: np.ndarray | None = None
    dg: np.ndarray | None = None
    curvature: CurvatureFn | None = None


class Sample:
    """The continuous motion at some times: ``z`` ``(3, n, N)``, and ``tau`` ``(n, N)`` computed
    when first read (a bound on positions needs no torques)."""

    def __init__(
        self,
        z: np.ndarray,
        torque: Callable[[np.ndarray], np.ndarray],
        jerk: Callable[[], np.ndarray] | None = None,
    ):
        self.z = z
        self._torque = torque
        self._jerk = jerk

    @cached_property
    def tau(self) -> np.ndarray:
        return self._torque(self.z)

    @cached_property
    def jerk(self) -> np.ndarray:
        """The jerks ``(n, N)`` (a motion sampled without them cannot bound them)."""
        assert self._jerk is not None, "this sample has no jerks"
        return self._jerk()


@dataclass(frozen=True)
class Grid:
    """The sizes a term's variables and rows depend on: joints, nodes, constraint nodes."""

    n: int
    N: int
    Nc: int


class NodeMotion:
    """The motion at the NLP's nodes at one point ``x``, what every term reads.

    ``z`` ``(3, n, N)`` positions, velocities, accelerations; ``tau`` ``(n, N)``; ``w`` the
    normalised quadrature weights (0 at nodes that carry constraints only); ``kc`` the indices of
    the constraint nodes; ``T`` the traveling time and ``iT`` its index in ``x`` (free T, else
    None); ``nv`` the core variables (the Ritz weights and T), ``nx`` all of them. With order >= 1
    ``J`` ``(n, N, nv)`` is ``d tau / dx`` over the core variables and :attr:`G` ``(3, n, N, nv)``
    ``d z / dx`` (built on first use)."""

    def __init__(
        self,
        *,
        s: np.ndarray,
        w: np.ndarray,
        kc: np.ndarray,
        T: float,
        iT: int | None,
        nv: int,
        nx: int,
        z: np.ndarray,
        tau: np.ndarray,
        J: np.ndarray | None = None,
        G: Callable[[], np.ndarray] | None = None,
        jerk: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None,
    ):
        self.s, self.w, self.kc, self.T, self.iT, self.nv, self.nx = s, w, kc, T, iT, nv, nx
        self.z, self.tau, self.J = z, tau, J
        self._G = G
        self._jerk = jerk

    @property
    def n(self) -> int:
        return self.tau.shape[0]

    @property
    def N(self) -> int:
        return self.tau.shape[1]

    @cached_property
    def G(self) -> np.ndarray:
        assert self._G is not None, "d z / dx is only built for order >= 1"
        return self._G()

    @cached_property
    def _jerk_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        assert self._jerk is not None, "this motion has no jerks"
        return self._jerk()

    def X(self, channel: int) -> np.ndarray:
        """``d y / dx`` over the core variables of channel ``channel`` (:data:`CHANNELS`, or
        :data:`JERK`): ``(n, N, nv)``."""
        if channel == JERK:
            return self._jerk_pieces[1]
        return self.J if channel == 0 else self.G[channel - 1]

    def channel(self, channel: int) -> np.ndarray:
        """The values of channel ``channel`` at the nodes: ``(n, N)``."""
        if channel == JERK:
            return self._jerk_pieces[0]
        return self.tau if channel == 0 else self.z[channel - 1]

    def zeros_row(self, rows: int) -> np.ndarray:
        return np.zeros((rows, self.nx))


@dataclass(frozen=True)
class CollocationPart:
    """A term's symbolic piece of a collocation NLP: ``objective`` added to the cost,
    ``variables`` (symbols it adds, in order) and ``constraints`` (expressions, in order, kept
    between the bounds :meth:`Term.collocation_values` gives)."""

    objective: Any = 0
    variables: tuple = ()
    constraints: tuple = ()


@dataclass(frozen=True)
class CollocationValues:
    """A term's numbers of a collocation solve (the structure is cached, these are not):
    ``lbg``, ``ubg`` of its constraint rows, ``x0``, ``lbx``, ``ubx`` of its variables, and the
    bounds it puts on the positions (``q`` ``(lo, hi)`` per joint) and on a free T (``T``)."""

    lbg: np.ndarray = field(default_factory=lambda: EMPTY)
    ubg: np.ndarray = field(default_factory=lambda: EMPTY)
    x0: np.ndarray = field(default_factory=lambda: EMPTY)
    lbx: np.ndarray = field(default_factory=lambda: EMPTY)
    ubx: np.ndarray = field(default_factory=lambda: EMPTY)
    q: tuple[np.ndarray, np.ndarray] | None = None
    T: tuple[float, float] | None = None


class Term:
    """One objective or constraint of a motion program (see the module docstring).

    Class attributes say how the solvers treat it: ``name``; ``objective`` (it contributes to
    the objective value) and, for objectives, ``exact_value`` (its value at the nodes is the one
    to report: an integral on a rule that settled; otherwise :meth:`value` is) and
    ``rule_check`` (``"double"``: the rule is checked by doubling it; ``"accurate"``: the node
    value against :meth:`value`; None: no rule to settle); ``integral`` (it reads the quadrature
    nodes, so the program needs a rule); ``constrained`` (it reads the constraint nodes, whose
    exchange rounds it takes part in through :meth:`excess`); ``fixed_nodes`` (a rule of this
    many Gauss-Legendre nodes of its own, shared out over the elements of a local family);
    ``slowed`` (a slower replay of the same path eases it: the start of a free-T solve may be
    slowed down into it); ``free_start`` (a spec constraint the base motion may violate far: the
    solve starts from the optimum without it); ``kernel`` (the name of its C kernel in the
    compiled stage, or None).
    """

    name: ClassVar[str] = "term"
    objective: ClassVar[bool] = False
    exact_value: ClassVar[bool] = True
    rule_check: ClassVar[str | None] = None
    integral: ClassVar[bool] = False
    constrained: ClassVar[bool] = False
    fixed_nodes: ClassVar[int] = 0
    slowed: ClassVar[bool] = False
    free_start: ClassVar[bool] = False
    kernel: ClassVar[str | None] = None

    # -- the Ritz NLP --------------------------------------------------------------------------
    def variables(self, grid: Grid) -> int:
        """How many variables of its own (epigraph variables, slacks) it adds."""
        return 0

    def rows(self, grid: Grid) -> int:
        """How many constraint rows it has."""
        return 0

    def start(self, motion: NodeMotion, margin: float) -> np.ndarray:
        """Values of its variables that make its rows positive at ``motion`` (an interior start),
        ``margin`` a relative clearance."""
        return EMPTY

    def evaluate(self, motion: NodeMotion, e: np.ndarray, offset: int, order: int) -> Part:
        """Its :class:`Part` at ``motion``; ``e`` its variables, at ``x[offset:]``."""
        raise NotImplementedError

    # -- the continuous motion -----------------------------------------------------------------
    def excess(self, sample: Sample, T: float, e: np.ndarray) -> np.ndarray:
        """Per constraint (rows) at samples of the continuous motion: how far it is exceeded, in
        units of the tolerance to which the solvers keep it (``> 1``: exceeded between nodes,
        add a node there). ``(0, N)`` for none."""
        return np.zeros((0, sample.z.shape[2]))

    def value(self, states: StatesFn, dyn, T: float, edges: np.ndarray, nodes: int) -> float:
        """Its accurate value on the motion ``states`` over ``[0, T]`` (``edges``: absolute times
        where the motion is not analytic; ``nodes`` Gauss-Legendre nodes per smooth panel)."""
        return 0.0

    def smoothing_bound(self, T: float) -> float:
        """An upper bound on what a smoothing of a kink in its value changes on any motion of
        duration T (0: none): its rule need not be finer than a share of that."""
        return 0.0

    def report(self, excess_max: float) -> dict:
        """What the result's ``extra`` records of its last exchange (``excess_max`` the largest
        of :meth:`excess` on the final motion)."""
        return {}

    # -- collocation ---------------------------------------------------------------------------
    def collocation_key(self) -> tuple:
        """What, beside the model, mesh and free T, a cached collocation NLP of this term
        depends on (its numbers go through :meth:`collocation_values`)."""
        return (self.name,)

    def collocation(self, col) -> CollocationPart:
        """Its symbolic piece on the collocation points (``col``:
        :class:`pipeline.solvers.collocation.Points`)."""
        raise NotImplementedError(f"term {self.name} has no collocation form")

    def collocation_values(self, n: int, M: int, tau0: np.ndarray) -> CollocationValues:
        """Its numbers for one collocation solve on ``M`` points (``tau0`` ``(n, M)`` the
        starting motion's torques, for an interior start of its variables)."""
        return CollocationValues()

    # -- the compiled stage --------------------------------------------------------------------
    def kernel_data(self, n: int) -> np.ndarray:
        """The parameters its C kernel reads (see :attr:`kernel`)."""
        return EMPTY


def sum_rows(motion: NodeMotion, coef: np.ndarray, channel: int) -> np.ndarray:
    """``sum_ik coef_ik d y_ik / dx`` over the core variables for channel ``channel``: ``(nv,)``."""
    X = motion.X(channel)
    return np.tensordot(coef, X, axes=([0, 1], [0, 1]))


def weighted_product(motion: NodeMotion, coef: np.ndarray, a: int, b: int) -> np.ndarray:
    """``sum_ik coef_ik (d y^a_ik / dx)^T (d y^b_ik / dx)`` over the core variables, ``(nv, nv)``:
    one matrix product (``coef`` ``(n, N)``)."""
    nv = motion.nv
    Xa = motion.X(a)
    Xb = Xa if b == a else motion.X(b)
    rows = Xa.shape[0] * Xa.shape[1]
    return (Xa * coef[:, :, None]).reshape(rows, nv).T @ Xb.reshape(rows, nv)
