"""Binding a task to its model: the one place a task file meets MuJoCo.

:func:`prepare` loads the task's model, checks the task against it (number and names of joints),
converts boundary values from task units (degrees; metres for slide joints) to SI, builds the
inverse dynamics the task asks for, and returns the plain :class:`Experiment` every command uses.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.model.actuation import require_drivable
from pipeline.model.dynamics import Dynamics, make_dynamics
from pipeline.model.robot import Robot, load_robot, state_scale, with_end_effector
from pipeline.problem.actuators import drives, reflected_armature
from pipeline.problem.limits import Limits, apply_overrides, model_limits
from pipeline.problem.spec import ProgramSpec
from pipeline.ritz.expansion import Boundary
from pipeline.tasks.obstacles import cartesian_term, clearance_term
from pipeline.tasks.schema import Task, load_task


@dataclass
class Experiment:
    task: Task
    robot: Robot
    dynamics: Dynamics
    spec: ProgramSpec
    limits: Limits  # every limit, imposed on spec or not (spec.bounds is None when not enforced)

    @property
    def name(self) -> str:
        return self.task.name


def boundary_si(task: Task, robot: Robot) -> Boundary:
    """The task's boundary conditions in SI units, checked against the model's joints."""
    n = robot.n
    for key in ("q0", "qT", "qd0", "qdT"):
        got = len(getattr(task, key))
        if got != n:
            raise InputError(
                f"{task.where('boundary', key)}: expected {n} values, one per joint of "
                f"{task.model.name} ({', '.join(robot.joint_names)}), got {got}"
            )
    if task.joints is not None and tuple(task.joints) != robot.joint_names:
        raise InputError(
            f"{task.where(None, 'joints')}: {list(task.joints)} does not match the joints of "
            f"{task.model.name} in model order: {list(robot.joint_names)}"
        )
    k = state_scale(robot)
    zeros = (0.0,) * n
    return Boundary(
        q0=np.array(task.q0) * k,
        qT=np.array(task.qT) * k,
        qd0=np.array(task.qd0) * k,
        qdT=np.array(task.qdT) * k,
        qdd0=np.array(task.qdd0 or zeros) * k,
        qddT=np.array(task.qddT or zeros) * k,
    )


def task_limits(task: Task, robot: Robot) -> Limits:
    """The model's limits, then a MoveIt ``joint_limits.yaml`` the task names (``[limits] file``),
    then the task's own ``[limits]`` entries, each overriding the one before; SI units."""
    limits = model_limits(robot)
    if task.limits_file is not None:
        from pipeline.tasks import limits_file

        limits = apply_overrides(limits, limits_file.read(task.limits_file, robot), source=limits_file.SOURCE)
    overrides: dict[str, dict[str, tuple[float, float]]] = {}
    for kind, rows in task.limits.items():
        for joint, (lo, hi) in rows.items():
            if joint not in robot.joint_names:
                raise InputError(
                    f"{task.where('limits', kind + '.' + joint)}: not an optimised joint "
                    f"(the joints: {', '.join(robot.joint_names)})"
                )
            j = robot.joint_names.index(joint)
            scale = np.pi / 180.0 if robot.joint_kinds[j] == "hinge" and kind != "torque" else 1.0
            overrides.setdefault(kind, {})[joint] = (lo * scale, hi * scale)
    return apply_overrides(limits, overrides)


def program_spec(task: Task, boundary: Boundary, limits: Limits | None = None) -> ProgramSpec:
    p = task.program
    return ProgramSpec(
        boundary=boundary,
        T=p.T,
        base=p.base,
        terms=p.terms,
        n_terms=p.n_terms,
        objective=p.objective,
        free_T=p.free_T,
        T_min=p.T_min,
        T_max=p.T_max,
        quadrature=p.quadrature,
        nodes=p.nodes,
        romberg_rtol=p.romberg_rtol,
        peak_nodes=p.peak_nodes,
        hessian=p.hessian,
        terms_seconds=p.terms_seconds,
        bounds=limits.bounds() if limits is not None else None,
    )


def _robot(task: Task, armature: dict[str, float] | None = None) -> Robot:
    robot = load_robot(
        task.model,
        # the payload is carried at the task's end effector: load_robot must know it
        end_effector=task.end_effector if task.payload is not None else None,
        end_effector_offset=task.end_effector_offset if task.payload is not None else None,
        joints=task.joints,
        frozen=task.frozen,
        frozen_in_degrees=True,
        where=str(task.path),
        armature=armature,
        payload=task.payload,
        obstacles=task.obstacles,
    )
    if task.end_effector is not None or task.end_effector_offset is not None:
        robot = with_end_effector(robot, task.end_effector, task.end_effector_offset, task.where(None, "end_effector"))
    return robot


def _dynamics(task: Task, robot: Robot) -> Dynamics:
    try:
        return make_dynamics(robot, task.dynamics)
    except InputError as exc:
        raise InputError(f"{task.where(None, 'dynamics')}: {exc}") from None


def prepare(task: Task | str | Path, robot: Robot | None = None) -> Experiment:
    """Load (if needed) and bind a task. ``robot`` may be passed to reuse a compiled model (it
    must be the task's model, loaded with the task's joints, frozen values and end effector)."""
    if not isinstance(task, Task):
        task = load_task(task)
    if task.cycle:  # its first leg alone would be a silent half of what the file asks
        raise InputError(f"{task.path}: [[stations]]: a work cycle; run `pipeline cycle {task.path}`")
    if robot is None or robot.path.resolve() != task.model.resolve():
        robot = _robot(task)
    require_drivable(robot)  # a plan nothing can drive is no plan: refused before any work
    boundary = boundary_si(task, robot)
    drive = drives(robot, task.actuators, f"{task.path}: ")
    given = [j for j, row in task.actuators.items() if "rotor_inertia" in row]
    if given:  # the dynamics must see the rotor inertia the task gives: its reflection is armature
        reflected = reflected_armature(drive)
        robot = _robot(task, {j: float(reflected[robot.joint_names.index(j)]) for j in given})
    dyn = _dynamics(task, robot)
    limits = task_limits(task, robot)
    spec = replace(program_spec(task, boundary, limits if task.enforce_limits else None), drives=drive)
    if task.via:  # a cycle's stations passed through: in SI units, at their fractions of T
        k = state_scale(robot)
        via = tuple((float(f), tuple((np.array(q, dtype=float) * k).tolist())) for f, q in task.via)
        spec = replace(spec, via=via)
    if task.obstacles:  # the arm kept clear of them (its stations checked first)
        spec = replace(spec, constraints=(*spec.constraints, clearance_term(task, robot)))
    if task.cartesian:  # the end effector's Cartesian bounds (its stations checked first)
        spec = replace(spec, constraints=(*spec.constraints, cartesian_term(task, robot)))
    return Experiment(task=task, robot=robot, dynamics=dyn, spec=spec, limits=limits)
