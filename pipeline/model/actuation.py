"""Whether a model's actuators can produce the torques a motion program needs: every optimised
joint driven, independently (as many independent joint transmissions as joints, none of gear 0).
The solve, collocation, layout, export and replay of a task all refuse an arm that cannot, in
the same one line, before any work (a plan nothing can drive is no plan)."""

from __future__ import annotations

import mujoco
import numpy as np

from pipeline.errors import InputError
from pipeline.model.robot import Robot

_TRANSMISSIONS = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))


def joint_transmissions(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The actuators' joint transmissions as (dof of each actuator or -1, gear of each)."""
    m = robot.model
    dof = np.full(m.nu, -1, dtype=int)
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) in _TRANSMISSIONS:
            dof[a] = int(m.jnt_dofadr[m.actuator_trnid[a, 0]])
    return dof, m.actuator_gear[:, 0].copy()


def require_drivable(robot: Robot) -> None:
    """Refuse (one line) an arm whose actuators cannot produce every joint torque.

    Raises:
        InputError: fewer independent joint actuators than joints, naming the joints nothing drives.
    """
    n = robot.n
    dof, gear = joint_transmissions(robot)
    B = np.zeros((len(dof), n))  # joint force = B^T (actuator force)
    on = (dof >= 0) & (dof < n)
    B[np.nonzero(on)[0], dof[on]] = gear[on]
    rank = int(np.linalg.matrix_rank(B)) if len(dof) else 0
    if rank < n:
        driven = {robot.joint_names[d] for d, g in zip(dof, gear, strict=True) if d >= 0 and g != 0}
        free = [j for j in robot.joint_names if j not in driven]
        raise InputError(
            f"{robot.path}: {rank} independent actuator(s) for {n} joints"
            + (f" (nothing drives {', '.join(free)})" if free else "")
            + ": an underactuated arm cannot produce the torques a motion program needs"
        )
