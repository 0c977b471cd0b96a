"""Cartesian bounds on the end effector, as CasADi functions of the joint positions: kept above a
plane (carrying over a table), inside an axis-aligned box (a work envelope), or with a tool axis
within a cone about a direction (carrying an open container upright).

Each bound gives rows that must stay ``>= 0``: ``n . (p - point)`` for a plane (``n`` its unit
normal, ``p`` the end-effector point); ``p - lower`` and ``upper - p`` for a box's finite faces;
``a . d - cos(angle)`` for a cone (``a`` the tool axis in the world, from the end effector's
frame; ``d`` the unit direction). The program imposes them at its constraint nodes and re-checks
them on the continuous motion (:class:`~pipeline.problem.terms.clearance.CartesianBounds`).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np

from pipeline.model.obstacles import body_poses
from pipeline.model.robot import EndEffector
from pipeline.model.rotations import quat_mat

KINDS = ("above", "box", "cone")


@dataclass(frozen=True)
class CartesianBound:
    kind: str  # above, box or cone
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)  # above: the plane's normal (world)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)  # above: a point of the plane (m)
    lower: tuple[float, float, float] = (-math.inf,) * 3  # box: its corners (m), inf for open sides
    upper: tuple[float, float, float] = (math.inf,) * 3
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)  # cone: the tool axis in the end effector's frame
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)  # cone: the axis it keeps near (world)
    angle: float = 0.0  # cone: the largest angle between them (degrees)

    def describe(self) -> str:
        if self.kind == "above":
            return f"above the plane through {list(self.point)} m with normal {list(self.normal)}"
        if self.kind == "box":
            return f"inside the box {list(self.lower)} to {list(self.upper)} m"
        return f"the tool axis {list(self.axis)} within {self.angle:g} deg of {list(self.direction)}"

    def to_dict(self) -> dict:
        keys = {"above": ("normal", "point"), "box": ("lower", "upper"), "cone": ("axis", "direction", "angle")}
        out: dict = {"kind": self.kind}
        for key in keys[self.kind]:
            value = getattr(self, key)
            out[key] = [v if math.isfinite(v) else None for v in value] if isinstance(value, tuple) else value
        return out


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def cartesian_function(m: mujoco.MjModel, ee: EndEffector, bounds: tuple[CartesianBound, ...]):
    """The rows of ``bounds`` at the end effector ``ee`` as one CasADi function of the joint
    positions, the rows' labels, the bound of each row (0-based), and a hash of what it was built
    from (a cache key)."""
    q = ca.SX.sym("q", m.njnt)
    R_b, p_b = body_poses(m, q)[ee.body]
    p = p_b + R_b @ ca.DM(ee.point)
    R_tool = R_b @ ca.DM(quat_mat(ee.quat))
    rows, labels, owners = [], [], []
    for k, b in enumerate(bounds, 1):
        if b.kind == "above":
            rows.append(ca.dot(ca.DM(_unit(b.normal)), p - ca.DM(b.point)))
            labels.append(f"cartesian {k}: above the plane")
            owners.append(k - 1)
        elif b.kind == "box":
            for i, xyz in enumerate("xyz"):
                if math.isfinite(b.lower[i]):
                    rows.append(p[i] - b.lower[i])
                    labels.append(f"cartesian {k}: box, {xyz} >= {b.lower[i]:g} m")
                    owners.append(k - 1)
                if math.isfinite(b.upper[i]):
                    rows.append(b.upper[i] - p[i])
                    labels.append(f"cartesian {k}: box, {xyz} <= {b.upper[i]:g} m")
                    owners.append(k - 1)
        else:
            a = R_tool @ ca.DM(_unit(b.axis))
            rows.append(ca.dot(a, ca.DM(_unit(b.direction))) - math.cos(math.radians(b.angle)))
            labels.append(f"cartesian {k}: the tool axis within {b.angle:g} deg")
            owners.append(k - 1)
    h = hashlib.sha1(repr([b.to_dict() for b in bounds]).encode())
    h.update(repr((ee.body, list(ee.point), list(ee.quat))).encode())
    for name in ("body_parentid", "body_pos", "body_quat", "jnt_axis", "jnt_pos", "jnt_type", "qpos0"):
        h.update(np.ascontiguousarray(getattr(m, name)).tobytes())
    return ca.Function("cartesian", [q], [ca.vertcat(*rows)]), labels, owners, h.hexdigest()
