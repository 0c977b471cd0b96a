"""Dry friction at the joints: a joint's ``frictionloss`` (MJCF) or ``<dynamics friction>`` (URDF,
which MuJoCo's compiler reads into ``frictionloss``) as a Coulomb torque ``f_c sgn(qd)``
opposing the joint's velocity, which the actuator must supply on top of the rigid-body torque.

``sgn`` is not smooth, and Newton's method needs second derivatives, so the dynamics use
``f_c tanh(qd / W)`` with the width :data:`FRICTION_SMOOTHING` (rad/s for hinges, m/s for
slides). Every objective and limit of a program is evaluated on these dynamics, the reported
ones too; against the true ``sgn`` they differ only where ``|qd| < W`` (at rest and at reversals),
by at most ``f_c`` in torque and ``f_c W t_0`` in friction work per joint (``t_0`` the time spent
below ``W``). MuJoCo itself models friction loss as a soft constraint (its force saturates at
``f_c`` once the joint moves), so a replay compares the two (:mod:`pipeline.sim.simulate`).
"""

from __future__ import annotations

import mujoco
import numpy as np

# rad/s (m/s for slides): the width W of tanh(qd / W) for sgn(qd). Narrower is closer to sgn and
# harder: on the Unitree Z1 (f_c 1-2 N m) 0.01 needed 10 000 quadrature nodes and 600 Newton
# steps for its effort optimum (33 B-spline terms), 0.05 about 2 300 and 255 (measured), where the
# value moved by 0.5 %: the smoothing's own error, which the results state (SMOOTHING_WORK)
FRICTION_SMOOTHING = 0.05
# int |tanh(x) - sgn(x)| dx over the real line: a reversal at acceleration a misses at most
# f_c W / |a| times this of friction work (a motion's friction work is reported to that accuracy)
SMOOTHING_WORK = 2.0 * np.log(2.0)


def enabled(m: mujoco.MjModel) -> bool:
    """Whether the model's friction loss acts (neither constraints nor friction loss disabled)."""
    D = mujoco.mjtDisableBit
    return not int(m.opt.disableflags) & (int(D.mjDSBL_CONSTRAINT) | int(D.mjDSBL_FRICTIONLOSS))


def coulomb(m: mujoco.MjModel) -> np.ndarray:
    """Per joint (hinge and slide joints, one dof each, in joint order) its dry friction ``f_c``
    (N m; N for slides), 0 where none or where the model disables friction loss."""
    if not enabled(m):
        return np.zeros(m.njnt)
    return np.array([float(m.dof_frictionloss[int(m.jnt_dofadr[j])]) for j in range(m.njnt)])


def torque(f_c: np.ndarray, qd, xp=np):
    """The smooth friction torque ``f_c tanh(qd / W)`` (``xp``: numpy, or casadi for symbols)."""
    return f_c * xp.tanh(qd / FRICTION_SMOOTHING)
