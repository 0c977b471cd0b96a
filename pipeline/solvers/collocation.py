"""Direct collocation: the reference optimum of the motion-program problem the Ritz solver solves.

The problem is :class:`pipeline.problem.spec.ProgramSpec`'s: an arm moves from ``q0`` (velocity
``qd0``) at ``t = 0`` to ``qT`` (velocity ``qdT``) at ``t = T`` and minimises a torque objective,
torques being the inverse dynamics ``tau = ID(q, qd, qdd)`` (:mod:`pipeline.model.rnea`,
any arm of hinge and slide joints). Where the Ritz solver restricts the motion to a few weighted
terms, collocation lets every joint move freely on a mesh, so with the mesh refined its value
is the true optimum of the continuous problem, the yardstick for the Ritz values.

Scheme: Hermite-Simpson collocation (separated form) on the state ``(q, qd)`` with the
acceleration ``qdd`` as the control, on ``N`` uniform mesh points in normalised time
``s = t / T`` with their ``N - 1`` interval midpoints (``2N - 1`` collocation points). Why:

* the arm's dynamics enter only through the objective (the torque is an algebraic function of
  ``(q, qd, qdd)``), and the state equations are the double integrator ``q' = qd, qd' = qdd``;
  Hermite-Simpson is the classical fourth-order scheme for it, and with the derivatives scaled
  by T (variables ``v = T qd = dq/ds``, ``a = T^2 qdd``) every defect and boundary constraint is
  linear even when T is free, so all curvature sits in the objective (and the epigraph
  constraints), whose Hessian is block diagonal per collocation point, plus T's row if free;
* its quadrature is Simpson's rule on the same points, so the discrete objective is the
  consistent fourth-order approximation of the integral (the value converges as ``h^4``,
  :data:`SCHEME_ORDER`), and the epigraph forms of ``abs`` and ``peak`` are exact at every
  collocation point because Simpson's weights are positive;
* the accelerations are the Ritz problem's at both ends: free under the thesis's bases (only
  ``q`` and ``qd`` have boundary conditions), given (``qdd0``, ``qddT``) under the quintic base,
  whose motions meet them; both are rows on the control ``a`` at the end points.

Per interval ``k`` (nodes ``k``, ``k+1``, midpoint ``m``, step ``h = 1/(N-1)`` in s) the defects are
``x_{k+1} - x_k - h/6 (f_k + 4 f_m + f_{k+1}) = 0`` and
``x_m - (x_k + x_{k+1})/2 - h/8 (f_k - f_{k+1}) = 0`` for ``x = q`` (``f = v``) and ``x = v``
(``f = a``). Objectives (Simpson weights ``w_p`` over the ``2N - 1`` points, summing to 1):

* ``effort``: ``T sum_p w_p sum_i tau_ip^2``;
* ``abs``: ``T sum_p w_p sum_i s_ip`` with slacks ``s_ip >= +-tau_ip`` (smooth epigraph form).
  With torques unbounded the continuous problem's infimum is impulsive (a torque spike at
  each end and free flight between), so the mesh solutions do not converge to a smooth motion
  and IPOPT finds different local optima on different meshes: a reference value, not a truth;
* ``peak``: ``z`` with ``-z <= tau_ip <= z`` at every collocation point (nodes and midpoints, so
  the midpoint accelerations, which are free controls, cannot hide a peak between nodes). The
  optimum has kinks (torques switching between +-z), so its value converges more slowly
  than ``h^4``;
* ``energy``: ``int tau . qd dt`` through the work-energy identity of
  :mod:`pipeline.model.rnea`, ``E(T) - E(0) + T sum_p w_p P_p`` (``P`` the dampers'
  power): exact for every motion, and for a conservative arm the same for all of them (thesis
  section 3.6), so the solve is a feasibility problem. Simpson's rule on ``tau . qd`` itself
  is not bounded below on a mesh: IPOPT drives its quadrature error to -1e22.

The objective and the constraints are the program's terms (:mod:`pipeline.problem.terms`,
the same list the Ritz solve consumes), each posing its CasADi form on the collocation points
(:class:`Points`). T is fixed (a parameter) or free (a variable with ``T_min <= T <= T_max``,
closed bounds: a solution on a bound is reported on it). The NLP is built in CasADi once per
(model, terms, free T, N) and cached; boundary values, T, the objective's scale and the
bounds' values are parameters or bounds, so repeated solves reuse one IPOPT instance. IPOPT
prints nothing.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from pipeline.errors import InputError
from pipeline.model.rnea import arm_functions, model_fingerprint
from pipeline.model.robot import Robot
from pipeline.problem.program import check_program, program_terms
from pipeline.problem.spec import ProgramSpec, states
from pipeline.problem.terms import Term
from pipeline.ritz.expansion import Expansion
from pipeline.ritz.via import ViaExpansion
from pipeline.status import SolveStatus, ipopt_status
from pipeline.util import budget
from pipeline.util.interrupts import raised_after

SCHEME_ORDER = 4  # Hermite-Simpson: the objective's error falls as h^4 for a smooth optimum
DEFAULT_NODES = 100

IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",  # no banner: stdout stays clean for --json
    "print_time": False,
    "ipopt.tol": 1e-10,
    "ipopt.mu_strategy": "adaptive",  # the epigraph forms (abs, peak) need far fewer iterations
    "ipopt.max_iter": 3000,
    "ipopt.honor_original_bounds": "yes",  # a T on its bound is reported on it, not 1e-8 past
    "ipopt.linear_solver": "mumps",  # the one bundled with casadi's IPOPT (no HSL here)
}
# NLPs kept (least recently used dropped): each holds its SX Hessian, about 80 MB for the 2R
# arm at N = 400 and 280 MB for the 3R arm at N = 400
_CACHE_SIZE = 8
MX_JOINTS = 4  # from this many joints the NLP is an MX graph of mapped SX point functions


@dataclass
class CollocationResult:
    """The outcome of one collocation solve (plain data; SI units, joint-first arrays).

    ``t`` and the ``(n, N)`` arrays are at the mesh nodes; the ``*_mid`` arrays ``(n, N - 1)`` at
    the interval midpoints, the other collocation points. ``objective_value`` is the discrete
    objective at the solution (Simpson's rule for the integrals; for ``peak`` the epigraph
    variable, the largest |torque| over all collocation points). ``status`` is IPOPT's verdict
    in the shared vocabulary (``ipopt_status`` its own words): only ``Solve_Succeeded`` is
    ``converged``; ``Solved_To_Acceptable_Level`` (IPOPT stopped at its looser tolerances) is not.
    ``solve_seconds`` is the wall time of the IPOPT call alone; ``build_seconds`` the time spent
    building the NLP during this call (0 when a cached one was reused).
    """

    objective: str
    objective_value: float
    T: float
    nodes: int
    solve_seconds: float
    build_seconds: float
    status: SolveStatus
    iterations: int
    ipopt_status: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    t_mid: np.ndarray
    q_mid: np.ndarray
    qd_mid: np.ndarray
    qdd_mid: np.ndarray
    tau_mid: np.ndarray
    constraint_violation: float  # largest violation of defects, boundary and epigraph constraints
    free_T: bool = False
    reused_solver: bool = False

    @property
    def converged(self) -> bool:
        return self.status is SolveStatus.CONVERGED

    @property
    def peak_torque(self) -> np.ndarray:
        """Per joint, the largest |torque| over all collocation points."""
        return np.maximum(np.max(np.abs(self.tau), axis=1), np.max(np.abs(self.tau_mid), axis=1))

    def to_dict(self) -> dict:
        """A JSON-ready summary (no arrays but the per-joint peak torques)."""
        return {
            "objective": self.objective,
            "objective_value": self.objective_value,
            "T": self.T,
            "free_T": self.free_T,
            "nodes": self.nodes,
            "solve_seconds": self.solve_seconds,
            "build_seconds": self.build_seconds,
            "converged": self.converged,
            "iterations": self.iterations,
            "status": self.status.value,
            "ipopt_status": self.ipopt_status,
            "constraint_violation": self.constraint_violation,
            "peak_torque": self.peak_torque.tolist(),
            "reused_solver": self.reused_solver,
        }


@dataclass
class _Transcription:
    """One built NLP: the IPOPT function and how its variables and rows are laid out."""

    solver: ca.Function
    objective_fn: ca.Function  # (x, p) -> the unscaled objective
    torques: ca.Function  # (Q, V, A, T) -> tau at every collocation point, (n, 2N - 1)
    n: int
    N: int
    free_T: bool
    n_equalities: int
    build_seconds: float
    term_variables: tuple[int, ...]  # per term, how many variables it adds (after Q, V, A, [T])

    @property
    def points(self) -> int:
        return 2 * self.N - 1

    @property
    def n_state(self) -> int:
        return 3 * self.n * self.points  # Q, V, A

    @property
    def i_T(self) -> int | None:
        return self.n_state if self.free_T else None


@dataclass
class Points:
    """The collocation points as a term sees them (:meth:`pipeline.problem.terms.Term.collocation`):
    ``Q``, ``V = T qd``, ``A = T^2 qdd`` ``(n, M)`` symbols (derivatives in normalised time), ``T``
    (a symbol when free, else a parameter), Simpson's weights ``w`` ``(1, M)`` summing to 1, the
    torques ``tau`` ``(n, M)``, the arm's point functions (``functions``: ``energy(q, v, T)``,
    ``dissipation(v, T)``) and ``sym`` (``ca.SX`` or ``ca.MX``) for new variables."""

    sym: type
    n: int
    M: int
    Q: Any
    V: Any
    A: Any
    T: Any
    w: Any
    tau: Any
    functions: dict[str, ca.Function]
    arm: Any

    def pointwise(self, value: Callable[[Any, Any, Any, Any], Any], name: str) -> Any:
        """``value(tau, q, qd, qdd)`` (column vectors of one point, SX) at every point: ``(1, M)``,
        through one SX function mapped over the points (inlined when small, mapped in MX from
        MX_JOINTS joints)."""
        n = self.n
        q, v, a, T = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n), ca.SX.sym("T")
        qd, qdd = v / T, a / T**2
        tau = self.arm.inverse_dynamics(q, qd, qdd)
        fn = ca.Function(name.replace("-", "_").replace(" ", "_"), [q, v, a, T], [value(tau, q, qd, qdd)])
        return fn.map(self.M)(self.Q, self.V, self.A, self.T)


_SOLVERS: OrderedDict[tuple, _Transcription] = OrderedDict()


def clear_cache() -> None:
    """Drop every cached NLP (the next solve of each structure builds it again)."""
    _SOLVERS.clear()


def simpson_weights(N: int) -> np.ndarray:
    """Composite Simpson weights on the ``2N - 1`` collocation points of [0, 1] (sum 1)."""
    h = 1.0 / (N - 1)
    w = np.full(2 * N - 1, 2.0)
    w[1::2] = 4.0
    w[0] = w[-1] = 1.0
    return w * h / 6.0


def _point_functions(robot: Robot) -> tuple[dict[str, ca.Function], Any]:
    """Per collocation point, in the NLP's scaled variables ``(q, v, a, T)``: the torques, the
    arm's energy and its dampers' power."""
    n = robot.n
    arm = arm_functions(robot)
    q, v, a, T = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n), ca.SX.sym("T")
    tau = arm.inverse_dynamics(q, v / T, a / T**2)
    return {
        "tau": ca.Function("tau", [q, v, a, T], [tau]),
        "energy": ca.Function("energy", [q, v, T], [arm.energy(q, v / T)]),
        "dissipation": ca.Function("dissipation", [v, T], [arm.dissipation(v / T)]),
    }, arm


def _through(Q, V, N: int, via) -> list:
    """Passed stations (``via``: fractions of T and configurations) as equalities: the state on
    each Hermite-Simpson interval is the cubic of its end values and slopes, taken at the
    station's time exactly."""
    h, rows = 1.0 / (N - 1), []
    for s_k, q_k in via:
        i = min(int(s_k * (N - 1)), N - 2)  # the interval from node i to node i + 1
        u = s_k * (N - 1) - i
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, 3 * u**2 - 2 * u**3, u**3 - u**2
        a, b = 2 * i, 2 * i + 2  # their points (midpoints between)
        q = h00 * Q[:, a] + h10 * h * V[:, a] + h01 * Q[:, b] + h11 * h * V[:, b]
        rows.append(q - ca.DM(q_k))
    return rows


def _build(
    robot: Robot, terms: list[Term], free_T: bool, N: int, accelerations: bool, via: tuple = ()
) -> _Transcription:
    start = time.perf_counter()
    fns, arm = _point_functions(robot)
    n, M, h = robot.n, 2 * N - 1, 1.0 / (N - 1)
    # Small arms: SX throughout, so the point functions are inlined and IPOPT's Hessian is one SX
    # function; measured against MX with mapped point functions, it builds slower (2.6 s against
    # 0.1 s for the 3R arm at N = 400) but solves 1.6 times faster, and solves are what a cached
    # NLP repeats. From MX_JOINTS joints the inlined Hessian grows too large to build (46 s for a
    # 6-joint arm at N = 100): there the point functions stay SX and are mapped in an MX graph.
    sym = ca.MX if n >= MX_JOINTS else ca.SX
    Q, V, A = (sym.sym(name, n, M) for name in ("Q", "V", "A"))
    params = sym.sym("p", 6 * n + (0 if free_T else 1) + 1)
    q0, qT, qd0, qdT, qdd0, qddT = (params[k * n : (k + 1) * n] for k in range(6))
    T = sym.sym("T") if free_T else params[6 * n]
    scale = params[-1]  # 1 / |objective at the start|: IPOPT's tolerances become relative
    w = ca.DM(simpson_weights(N)).T  # (1, M)
    points = Points(sym, n, M, Q, V, A, T, w, fns["tau"].map(M)(Q, V, A, T), fns, arm)

    J = 0
    variables = [ca.vec(Q), ca.vec(V), ca.vec(A)] + ([T] if free_T else [])
    rows, counts = [], []
    for term in terms:
        part = term.collocation(points)
        J = J + part.objective
        variables.extend(part.variables)
        counts.append(sum(v.numel() for v in part.variables))
        rows.extend(part.constraints)

    def node(X):
        return X[:, 0::2]

    def mid(X):
        return X[:, 1::2]

    def defects(X, F):
        Xn, Fn, Fm = node(X), node(F), mid(F)
        # Simpson defect divided by h: a difference quotient, O(1) like the midpoint defect
        simpson = (Xn[:, 1:] - Xn[:, :-1]) / h - (Fn[:, :-1] + 4 * Fm + Fn[:, 1:]) / 6
        hermite = mid(X) - (Xn[:, :-1] + Xn[:, 1:]) / 2 - h / 8 * (Fn[:, :-1] - Fn[:, 1:])
        return [ca.vec(simpson), ca.vec(hermite)]

    equalities = [
        *defects(Q, V),
        *defects(V, A),
        Q[:, 0] - q0,
        Q[:, -1] - qT,
        V[:, 0] - T * qd0,
        V[:, -1] - T * qdT,
        # the quintic base's problem: the accelerations at both ends are given too
        *([A[:, 0] - T**2 * qdd0, A[:, -1] - T**2 * qddT] if accelerations else []),
        *_through(Q, V, N, via),
    ]
    g = ca.vertcat(*equalities, *rows)
    x = ca.vertcat(*variables)
    solver = ca.nlpsol("collocation", "ipopt", {"x": x, "p": params, "f": scale * J, "g": g}, IPOPT_OPTIONS)
    return _Transcription(
        solver=solver,
        objective_fn=ca.Function("objective", [x, params], [J]),
        torques=fns["tau"].map(M),
        n=n,
        N=N,
        free_T=free_T,
        n_equalities=sum(e.numel() for e in equalities),
        build_seconds=time.perf_counter() - start,
        term_variables=tuple(counts),
    )


def _transcription(
    robot: Robot, terms: list[Term], free_T: bool, N: int, accelerations: bool, via: tuple = ()
) -> tuple[_Transcription, bool]:
    """The cached NLP for this structure, built if needed; and whether it was reused."""
    key = (model_fingerprint(robot), free_T, N, accelerations, via, tuple(t.collocation_key() for t in terms))
    if key in _SOLVERS:
        _SOLVERS.move_to_end(key)
        return _SOLVERS[key], True
    tr = _build(robot, terms, free_T, N, accelerations, via)
    _SOLVERS[key] = tr
    if len(_SOLVERS) > _CACHE_SIZE:
        _SOLVERS.popitem(last=False)
    return tr, False


def _start_motion(spec: ProgramSpec, s: np.ndarray, T: float) -> np.ndarray:
    """The Ritz solver's start, the spec's base with no terms, as ``(q, v, a)``: ``(3, n, len(s))``.

    ``v = T qd`` and ``a = T^2 qdd`` are the derivatives in normalised time (the NLP's variables).
    The half-cosine base has zero end velocities; for other boundary velocities the cubic of
    Eq. 18 (which meets them) is the start instead.
    """
    b = spec.boundary
    base = spec.base
    if base == "half-cosine" and (np.any(b.qd0 != 0) or np.any(b.qdT != 0)):
        base = "cubic"
    start = ViaExpansion(b, base, spec.terms, 0, spec.via) if spec.via else Expansion(b, base, spec.terms, 0)
    q, qd, qdd = start.evaluate(np.zeros((b.n, 0)), T, s * T)
    return np.stack([q, qd * T, qdd * T**2])


@dataclass(frozen=True)
class Guess:
    """A motion to start collocation from, e.g. a Ritz solution: samples ``t`` over ``[0, T]``
    and joint states ``(n, len(t))`` (the fields :func:`_interpolated_start` reads)."""

    T: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def t_mid(self) -> np.ndarray:
        return np.zeros(0)

    @property
    def q_mid(self) -> np.ndarray:
        return np.zeros((self.q.shape[0], 0))

    qd_mid = qdd_mid = q_mid


def guess_from_weights(spec: ProgramSpec, weights: np.ndarray, T: float, samples: int = 201) -> Guess:
    """A :class:`Guess` from a Ritz program (``spec``'s expansion with ``weights``, over ``T``)."""
    t = np.linspace(0.0, T, samples)
    z = states(spec, weights, T, t)
    return Guess(T=T, t=t, q=z[0], qd=z[1], qdd=z[2])


def guess_from_program(result, samples: int = 201) -> Guess:
    """A :class:`Guess` from a :class:`pipeline.solvers.ritz.ProgramResult`."""
    return guess_from_weights(result.spec, result.weights, result.T, samples)


def _interpolated_start(initial: CollocationResult | Guess, s: np.ndarray) -> np.ndarray:
    """A previous solution (any mesh, any T) at normalised times ``s``, as ``(q, v, a)``.

    Its shape in normalised time is what carries over (linear interpolation between its
    collocation points is close enough for a start).
    """
    s_all = np.concatenate([initial.t, initial.t_mid]) / initial.T
    order = np.argsort(s_all)
    T = initial.T
    out = []
    for nodes, mids, factor in (
        (initial.q, initial.q_mid, 1.0),
        (initial.qd, initial.qd_mid, T),
        (initial.qdd, initial.qdd_mid, T**2),
    ):
        values = factor * np.concatenate([nodes, mids], axis=1)[:, order]
        out.append(np.array([np.interp(s, s_all[order], row) for row in values]))
    return np.stack(out)


def collocate(
    spec: ProgramSpec,
    robot: Robot,
    nodes: int = DEFAULT_NODES,
    initial: CollocationResult | Guess | None = None,
) -> CollocationResult:
    """Solve ``spec`` (its objective, boundary conditions and T, fixed or free) by collocation.

    Only the spec's problem is used: its Ritz settings (terms, quadrature) do not apply.

    Args:
        spec: the problem; ``spec.T`` is the traveling time, or the starting time if ``free_T``.
        robot: the arm (any MJCF arm of hinge and slide joints).
        nodes: mesh points N (>= 2); there are ``2N - 1`` collocation points.
        initial: a previous solution (any mesh) to start from instead of the base motion;
            its T is the starting time.

    Returns:
        The solution and IPOPT's verdict (a failed solve is returned with ``converged`` false).

    Raises:
        InputError: bad ``nodes``, a starting T outside the allowed range, or a model the
            symbolic inverse dynamics do not support.
    """
    if int(nodes) != nodes or nodes < 2:
        raise InputError(f"collocation needs at least 2 mesh points, got {nodes}")
    nodes = int(nodes)
    budget.check(budget.collocation(robot.n, nodes, f"collocation on {nodes} mesh points"))
    check_program(spec)
    b = spec.boundary
    if b.n != robot.n:
        raise InputError(f"the boundary conditions have {b.n} joints, the model {robot.n}")
    T0 = initial.T if initial is not None else spec.T
    if spec.free_T and not spec.T_allowed(T0):
        raise InputError(f"starting time {T0} s is outside the allowed range of T")
    if spec.free_T and spec.T_max is not None and not spec.T_max > spec.T_min:
        raise InputError(f"T_max = {spec.T_max} s must exceed T_min = {spec.T_min} s")

    terms = program_terms(spec)
    tr, reused = _transcription(robot, terms, spec.free_T, nodes, spec.base == "quintic", spec.via)
    n, M = robot.n, tr.points
    s = np.linspace(0.0, 1.0, M)
    T_guess = T0 if spec.free_T else spec.T
    Q, V, A = _interpolated_start(initial, s) if initial is not None else _start_motion(spec, s, T_guess)
    tau0 = np.asarray(tr.torques(Q, V, A, T_guess))
    values = [t.collocation_values(n, M, tau0) for t in terms]

    x0 = [Q.T.ravel(), V.T.ravel(), A.T.ravel()]
    lbx = [np.full(tr.n_state, -np.inf)]
    ubx = [np.full(tr.n_state, np.inf)]
    for v in values:
        if v.q is not None:  # positions, as variable bounds (Q is stored point-major: (M, n))
            lbx[0][: n * M] = np.maximum(lbx[0][: n * M], np.tile(v.q[0], M))
            ubx[0][: n * M] = np.minimum(ubx[0][: n * M], np.tile(v.q[1], M))
    if spec.free_T:
        T_lo, T_hi = next((v.T for v in values if v.T is not None), (0.0, np.inf))
        x0.append([T_guess])
        lbx.append([T_lo])
        ubx.append([T_hi])
    for v, count in zip(values, tr.term_variables, strict=True):
        if count:
            x0.append(v.x0)
            lbx.append(v.lbx)
            ubx.append(v.ubx)
    x0 = np.concatenate([np.asarray(v, dtype=float) for v in x0])

    p = np.concatenate([b.q0, b.qT, b.qd0, b.qdT, b.qdd0, b.qddT, [] if spec.free_T else [spec.T], [1.0]])
    J0 = float(tr.objective_fn(x0, p))
    # energy with no damping is the same for every motion, possibly 0: any scale will do
    p[-1] = 1.0 / abs(J0) if abs(J0) > 0 else 1.0
    lbg = np.concatenate([np.zeros(tr.n_equalities), *(v.lbg for v in values)])
    ubg = np.concatenate([np.zeros(tr.n_equalities), *(v.ubg for v in values)])

    start = time.perf_counter()
    with raised_after():  # IPOPT's callbacks swallow Ctrl-C and SIGTERM: raise them after it
        sol = tr.solver(x0=x0, p=p, lbx=np.concatenate(lbx), ubx=np.concatenate(ubx), lbg=lbg, ubg=ubg)
    solve_seconds = time.perf_counter() - start
    stats = tr.solver.stats()

    x = np.asarray(sol["x"]).ravel()
    T = float(x[tr.i_T]) if spec.free_T else spec.T
    Q, V, A = (x[k * n * M : (k + 1) * n * M].reshape(M, n).T for k in range(3))
    q, qd, qdd = Q, V / T, A / T**2
    tau = np.asarray(tr.torques(Q, V, A, T))
    gval = np.asarray(sol["g"]).ravel()
    violation = max(
        float(np.max(np.abs(gval[: tr.n_equalities]), initial=0.0)),
        float(np.max(np.maximum(lbg - gval, gval - ubg)[tr.n_equalities :], initial=0.0)),
    )
    t = s * T
    return CollocationResult(
        objective=spec.objective,
        objective_value=float(tr.objective_fn(x, p)),
        T=T,
        nodes=nodes,
        solve_seconds=solve_seconds,
        build_seconds=0.0 if reused else tr.build_seconds,
        status=ipopt_status(str(stats["return_status"])),
        iterations=int(stats["iter_count"]),
        ipopt_status=str(stats["return_status"]),
        t=t[0::2],
        q=q[:, 0::2],
        qd=qd[:, 0::2],
        qdd=qdd[:, 0::2],
        tau=tau[:, 0::2],
        t_mid=t[1::2],
        q_mid=q[:, 1::2],
        qd_mid=qd[:, 1::2],
        qdd_mid=qdd[:, 1::2],
        tau_mid=tau[:, 1::2],
        constraint_violation=violation,
        free_T=spec.free_T,
        reused_solver=reused,
    )
