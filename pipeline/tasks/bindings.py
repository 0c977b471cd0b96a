"""What a task asks of the library, bound to its experiment: its solve, its replay, its standard
motion. Each function reads the task's own settings (``[program]``, ``[simulation]``,
``[standard]``) where the caller gives none, and takes and returns plain results: a solve is a
:class:`~pipeline.solvers.result.ProgramResult`, a replay takes any motion with ``T`` and
``states(t)`` (a ProgramResult, a standard motion)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from pipeline.errors import InputError
from pipeline.tasks.experiment import Experiment

if TYPE_CHECKING:
    from pipeline.motion.standard import BiasFactory, StandardMotion, StandardResult
    from pipeline.sim.simulate import SimulationResult
    from pipeline.solvers.result import ProgramResult
    from pipeline.trajectory import Trajectory


class Motion(Protocol):
    """A motion over ``[0, T]``: ``states(t)`` gives ``(q, qd, qdd)``, shape ``(3, n, N)``, SI."""

    T: float

    def states(self, t: np.ndarray) -> np.ndarray: ...


def solve_experiment(
    exp: Experiment, multistart: bool = False, log: Callable[[str], None] | None = None
) -> tuple[ProgramResult | None, list]:
    """The task's Ritz solve: (best result, the other starts or local minima). With free T, from
    each of the task's ``T_starts`` (default its ``T``), or with ``multistart`` the systematic
    multi-start (best None when no start converged)."""
    from pipeline.solvers import driver
    from pipeline.solvers import multistart as many

    p = exp.task.program
    if exp.spec.free_T and multistart:
        minima = many.find_local_minima(exp.spec, exp.dynamics, p.T_starts or None)
        return (minima[0].result if minima else None), minima
    if exp.spec.free_T:
        results = many.solve_multistart(exp.spec, exp.dynamics, p.T_starts or (p.T,), log=log)
        return many.best(results), results
    return driver.solve(exp.spec, exp.dynamics, log=log), []


def simulate_experiment(
    exp: Experiment,
    motion: Motion,
    controller: str = "feedforward",
    dt: float | None = None,
    kp: float | Sequence[float] | None = None,
    kd: float | Sequence[float] | None = None,
    integrator: str | None = None,
    time_limit: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> SimulationResult:
    """Replay ``motion`` (a solved program, or any motion with ``T`` and ``states``) on the
    experiment's arm. The analytic torque recorded is ``exp.dynamics`` unless it is
    ``mj_inverse`` itself (then the replay records ``mj_inverse``). ``dt``, ``kp``, ``kd`` and
    ``integrator`` default to the task's ``[simulation]`` ones, then to the choice from the model
    (:func:`pipeline.sim.stepping.choose_integrator`); ``time_limit`` (s) to the task's, then
    to :data:`pipeline.sim.stepping.DEFAULT_TIME_LIMIT`; ``progress`` gets the progress lines of
    a long replay."""
    from pipeline.model.dynamics import MujocoDynamics
    from pipeline.sim import simulate, stepping

    def plan(t: np.ndarray) -> np.ndarray:
        return motion.states(np.atleast_1d(t))

    settings = exp.task.simulation
    analytic = None if isinstance(exp.dynamics, MujocoDynamics) else exp.dynamics
    if time_limit is None:
        time_limit = settings.time_limit if settings.time_limit is not None else stepping.DEFAULT_TIME_LIMIT
    return simulate.simulate(
        exp.robot,
        plan,
        float(motion.T),
        controller,
        dt if dt is not None else settings.dt,
        kp if kp is not None else (settings.kp or simulate.DEFAULT_KP),
        kd if kd is not None else (settings.kd or simulate.DEFAULT_KD),
        analytic,
        integrator or settings.integrator,
        time_limit,
        progress,
    )


def plan_standard(
    exp: Experiment,
    T: float | None = None,
    law: str | None = None,
    bias: BiasFactory | None = None,
    kinematics: str = "mujoco",
) -> StandardMotion:
    """The standard motion of an experiment's task. ``T`` and ``law`` default to the task's
    ``[standard]`` table, then to ``[program] T`` and the modified trapezoid."""
    from pipeline.motion.line import StandardMotionError
    from pipeline.motion.standard import plan

    s = exp.task.standard
    T = T if T is not None else (s.T if s.T is not None else exp.spec.T)
    b = exp.spec.boundary
    if np.any(b.qd0) or np.any(b.qdT):
        raise StandardMotionError(
            f"{exp.task.path}: standard motion: it starts and ends at rest, but [boundary] qd0 or qdT is not zero"
        )
    motion = plan(exp.robot, b.q0, b.qT, T, law or s.law, str(exp.task.path), bias, kinematics)
    if exp.task.obstacles:
        _check_clear(exp, motion)
    if exp.task.cartesian:
        _check_cartesian(exp, motion)
    return motion


def _check_cartesian(exp: Experiment, motion: StandardMotion) -> None:
    """Refuse a standard motion that breaks a Cartesian bound of the task (the bound's own rows
    at :data:`~pipeline.model.obstacles.CHECK_RATE`): it goes straight, and cannot keep it."""
    from pipeline.motion.line import StandardMotionError
    from pipeline.tasks.obstacles import cartesian_record

    record = cartesian_record(exp, motion.states, motion.T)
    broken = [(k, b) for k, b in enumerate(record["bounds"], 1) if b["least_margin"] < 0]
    if broken:
        k, b = broken[0]
        raise StandardMotionError(
            f"{exp.task.path}: standard motion: its straight line breaks [[cartesian]] {k} "
            f"({exp.task.cartesian[k - 1].describe()}) by {-b['least_margin']:.3g} at t = {b['t']:.3g} s"
        )


def _check_clear(exp: Experiment, motion: StandardMotion) -> None:
    """Refuse a standard motion that comes within the clearance of an obstacle (MuJoCo's
    distances at :data:`~pipeline.model.obstacles.CHECK_RATE`): it goes straight, and cannot
    go around."""
    from pipeline.model.obstacles import Closest
    from pipeline.motion.line import StandardMotionError
    from pipeline.tasks.obstacles import clearance_record

    least = clearance_record(exp.task, exp.robot, motion.states, motion.T)["least"]
    closest = Closest(**least) if least is not None else None
    if closest is not None and closest.distance < exp.task.clearance:
        where = "into" if closest.distance < 0 else f"{closest.distance:.3g} m from"
        raise StandardMotionError(
            f"{exp.task.path}: standard motion: its straight line runs {where} obstacle {closest.obstacle!r} "
            f"({closest.geom}, at t = {closest.t:.3g} s; clearance {exp.task.clearance:g} m), and cannot go around it"
        )


def evaluate_standard(
    exp: Experiment,
    T: float | None = None,
    law: str | None = None,
    nodes: int | None = None,
    bias: BiasFactory | None = None,
    kinematics: str = "mujoco",
) -> StandardResult:
    """Objectives of the standard motion of ``exp`` (see :func:`plan_standard` for defaults).

    Raises:
        StandardMotionError: the standard motion cannot perform the task.
    """
    from pipeline.motion.standard import NODES_PER_PANEL, evaluate

    return evaluate(plan_standard(exp, T, law, bias, kinematics), exp.dynamics, nodes or NODES_PER_PANEL)


def standard_sweep(
    exp: Experiment,
    Ts: Sequence[float],
    law: str | None = None,
    nodes: int | None = None,
    bias: BiasFactory | None = None,
    kinematics: str = "mujoco",
) -> dict:
    """The standard motion at each traveling time (thesis Table V): ``{"law", "sweep": [result
    dicts], "best_T"}``, ``best_T`` the time of least objective 1 among ``Ts``. The path is
    planned once (it does not depend on T)."""
    from pipeline.motion.standard import NODES_PER_PANEL, evaluate

    if not len(Ts):
        raise InputError("standard motion sweep: no traveling times given")
    motion = plan_standard(exp, Ts[0], law, bias, kinematics)
    results = [evaluate(motion.retimed(T), exp.dynamics, nodes or NODES_PER_PANEL) for T in Ts]
    best = min(results, key=lambda r: r.objective_value)
    return {
        "law": motion.law.name,
        "kinematics": kinematics,
        "sweep": [r.to_dict() for r in results],
        "best_T": best.T,
    }


def standard_trajectory(
    exp: Experiment,
    T: float | None = None,
    law: str | None = None,
    samples: int = 201,
    bias: BiasFactory | None = None,
    kinematics: str = "mujoco",
) -> Trajectory:
    """The standard motion sampled on a uniform grid of ``samples`` times, as a Trajectory
    named ``"standard"`` (``meta``: law, T, kinematics)."""
    from pipeline.trajectory import from_states

    motion = plan_standard(exp, T, law, bias, kinematics)
    t = np.linspace(0.0, motion.T, samples)
    meta = {"law": motion.law.name, "T": motion.T, "kinematics": kinematics}
    return from_states("standard", exp.robot, exp.dynamics, t, motion.states(t), **meta)
