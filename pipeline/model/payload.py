"""A payload carried at the end effector: a rigid body added to the model, so that everything
that reads the model (the dynamics kernels, the limits' torques, MuJoCo's replay, the viewers)
sees it.

A :class:`Payload` is plain data: its mass (kg), its centre of mass (m) and its inertia about
that centre (kg m^2, a symmetric 3 x 3 matrix), both in the end effector's frame (the site's
or body's axes at the end-effector point). :func:`attach` adds it to a model's specification as
a body fixed to the end effector's body; without joints of its own, the symbolic RNEA merges it
into the body that carries it (:mod:`pipeline.model.rnea`), as it merges a frozen hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.errors import InputError

PAYLOAD_BODY = "pipeline_payload"  # the added body's name
INERTIA_RTOL = 1e-9  # relative slack of the positivity and triangle checks (round-off of a given inertia)


@dataclass(frozen=True)
class Payload:
    mass: float  # kg
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, in the end effector's frame
    inertia: tuple[tuple[float, ...], ...] = ((0.0,) * 3,) * 3  # kg m^2 about the centre of mass

    def matrix(self) -> np.ndarray:
        return np.array(self.inertia, dtype=float)

    def to_dict(self) -> dict:
        """The JSON form (SI): mass, com, inertia (3 x 3)."""
        return {"mass": self.mass, "com": list(self.com), "inertia": [list(r) for r in self.inertia]}

    def describe(self) -> str:
        return f"{self.mass:.6g} kg at {list(self.com)} m in the end effector's frame"


def payload_from(mass: float, com: list[float] | None, inertia: list[float] | None, where: str) -> Payload:
    """A checked payload from a task's numbers: ``inertia`` as 3 principal values (Ixx, Iyy, Izz)
    or 6 (Ixx, Iyy, Izz, Ixy, Ixz, Iyz), about the centre of mass in the end effector's frame.

    Raises:
        InputError: one line naming the key: a mass that is not positive, a centre of mass that is
            not 3 numbers, an inertia of another length, not positive semi-definite or whose
            principal moments break the triangle inequality (no rigid body has it).
    """
    if not (np.isfinite(mass) and mass > 0):
        raise InputError(f"{where} mass: expected a positive mass in kg, got {mass!r}")
    com = [0.0, 0.0, 0.0] if com is None else list(com)
    if len(com) != 3 or not np.all(np.isfinite(com)):
        raise InputError(f"{where} com: expected 3 numbers (x, y, z in metres, the end effector's frame)")
    values = [0.0, 0.0, 0.0] if inertia is None else [float(v) for v in inertia]
    if len(values) not in (3, 6) or not np.all(np.isfinite(values)):
        raise InputError(
            f"{where} inertia: expected 3 numbers (Ixx, Iyy, Izz) or 6 (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) in kg m^2, "
            f"got {len(values)}"
        )
    xx, yy, zz = values[:3]
    xy, xz, yz = values[3:] if len(values) == 6 else (0.0, 0.0, 0.0)
    I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    moments = np.linalg.eigvalsh(I)
    slack = INERTIA_RTOL * max(1e-12, float(np.max(np.abs(moments))))
    if moments[0] < -slack:
        raise InputError(
            f"{where} inertia: not positive semi-definite (principal moments {_listed(moments)} kg m^2): "
            "no rigid body has it"
        )
    a, b, c = np.sort(moments)
    if a + b < c - slack:
        raise InputError(
            f"{where} inertia: principal moments {_listed(moments)} kg m^2 break the triangle inequality "
            "(the two smaller sum to less than the largest): no rigid body has them"
        )
    return Payload(float(mass), tuple(float(v) for v in com), tuple(tuple(float(v) for v in row) for row in I))


def _listed(values: np.ndarray) -> str:
    return ", ".join(f"{v:.4g}" for v in values)


def attach(spec: mujoco.MjSpec, body_name: str, point: np.ndarray, quat: np.ndarray, payload: Payload) -> str:
    """Add ``payload`` to ``spec`` as a body fixed to body ``body_name``, its frame the end
    effector's (at ``point``, turned by ``quat`` (w, x, y, z) in the body's frame). Returns the note."""
    parent = spec.body(body_name) if body_name != "world" else spec.worldbody
    if parent is None:  # the end effector was found on this model: its body is there
        raise InputError(f"the payload's body {body_name!r} is not in the model")
    child = parent.add_body()
    child.name = PAYLOAD_BODY
    child.pos = np.asarray(point, dtype=float)
    child.quat = np.asarray(quat, dtype=float)
    child.explicitinertial = True
    child.mass = payload.mass
    child.ipos = np.asarray(payload.com, dtype=float)
    child.fullinertia = _full_inertia(payload.matrix())
    return f"payload {payload.describe()} (body {body_name!r}), attached for the whole motion"


def _full_inertia(I: np.ndarray) -> np.ndarray:
    """MuJoCo's ``fullinertia`` (Ixx, Iyy, Izz, Ixy, Ixz, Iyz); a point mass gets a tiny sphere's
    inertia (MuJoCo's compiler needs positive principal moments to find the principal axes)."""
    if not np.any(I):
        I = np.eye(3) * 1e-12
    return np.array([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])
