"""The arm's geometry as Foxglove ``SceneUpdate`` entities, for the MCAP file (:mod:`pipeline.io.mcap_log`).

Boxes, spheres, ellipsoids and cylinders map onto Foxglove's primitives; a capsule is a
cylinder with a sphere at each end (exactly its shape); a mesh is a ``TriangleListPrimitive``
with MuJoCo's compiled vertices and faces (already scaled, in the geom's frame: a URDF's
COLLADA meshes arrive here converted, :mod:`pipeline.model.meshes`). A body with mass and no
visible geometry is drawn as capsules between the joint frames (:func:`pipeline.io.viewing.stand_ins`).
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SpherePrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from pipeline.io.foxglove import WORLD_FRAME
from pipeline.io.viewing import stand_ins, visible_geom
from pipeline.model.kinematics import body_names
from pipeline.model.robot import Robot


def timestamp(ns: int) -> Timestamp:
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def color(rgb: tuple[int, int, int] | np.ndarray, alpha: float = 1.0) -> Color:
    r, g, b = (float(c) / 255.0 for c in rgb[:3])
    return Color(r=r, g=g, b=b, a=float(alpha))


def pose(pos: np.ndarray, quat: np.ndarray) -> Pose:
    x, y, z = (float(v) for v in pos)
    w, qx, qy, qz = (float(v) for v in quat)
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=w))


# explicit identity: an unset pose decodes as the all-zero (invalid) quaternion
IDENTITY = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=Quaternion(w=1.0))


def _vector(v: np.ndarray) -> Vector3:
    x, y, z = (float(c) for c in v)
    return Vector3(x=x, y=y, z=z)


DRAWN = {
    int(k)
    for k in (
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_MESH,
    )
}


class Geometry:
    """The model's visible geoms (and the stand-in capsules) as Foxglove primitives in their
    body's frame.

    Geoms of the world body form one entity on :data:`pipeline.io.foxglove.BASE_TOPIC` in their
    model colours; every other body is one entity per trajectory, attached (``frame_locked``) to
    that trajectory's frame ``<trajectory>/<body>`` and drawn in the trajectory's colour.
    """

    def __init__(self, robot: Robot):
        m = robot.model
        self.bodies = body_names(robot)
        self.geoms: dict[int, list[int]] = {}  # body -> its drawn geoms
        for g in range(m.ngeom):
            if not visible_geom(m, g):
                continue
            kind = int(m.geom_type[g])
            if kind == mujoco.mjtGeom.mjGEOM_PLANE:
                continue  # a scene's floor: the 3D panel draws its own grid
            if kind not in DRAWN:
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
                what = mujoco.mjtGeom(kind).name.removeprefix("mjGEOM_").lower()
                warnings.warn(f"{robot.path}: geom {name!r} is a {what}, which is not drawn", stacklevel=3)
                continue
            self.geoms.setdefault(int(m.geom_bodyid[g]), []).append(g)
        self.stand_ins = stand_ins(m)
        self.model = m

    def _primitives(self, body: int, rgb: tuple[int, int, int] | None) -> dict[str, list]:
        m = self.model
        out: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": [], "triangles": []}
        for g in self.geoms.get(body, []):
            size, pos, quat = m.geom_size[g], m.geom_pos[g], m.geom_quat[g]
            rgba = m.geom_rgba[g]
            if rgb is None:  # the model's own colour, as it is
                c = Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))
            else:
                c = color(rgb, float(rgba[3]))
            kind = int(m.geom_type[g])
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                out["cubes"].append(CubePrimitive(pose=pose(pos, quat), size=_vector(2 * size), color=c))
            elif kind in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
                half = np.full(3, size[0]) if kind == mujoco.mjtGeom.mjGEOM_SPHERE else size
                out["spheres"].append(SpherePrimitive(pose=pose(pos, quat), size=_vector(2 * half), color=c))
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                out["cylinders"].append(_cylinder(pos, quat, float(size[0]), float(size[1]), c))
            elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                _capsule(out, pos, quat, float(size[0]), float(size[1]), c)
            elif kind == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = int(m.geom_dataid[g])
                v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
                f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
                points = [Point3(x=x, y=y, z=z) for x, y, z in m.mesh_vert[v0 : v0 + nv].astype(float).tolist()]
                indices = m.mesh_face[f0 : f0 + nf].astype(np.uint32).ravel().tolist()
                out["triangles"].append(
                    TriangleListPrimitive(pose=pose(pos, quat), points=points, indices=indices, color=c)
                )
        for stand_in in self.stand_ins.get(body, []):
            c = color(rgb if rgb is not None else (128, 128, 128))
            if stand_in.sphere:
                ball = _vector(np.full(3, 2 * stand_in.radius))
                out["spheres"].append(SpherePrimitive(pose=pose(stand_in.start, stand_in.quat), size=ball, color=c))
            else:
                _capsule(out, stand_in.center, stand_in.quat, stand_in.radius, stand_in.half_length, c)
        return out

    def link_entities(self, traj: str, ns: int, rgb: tuple[int, int, int]) -> list[SceneEntity]:
        """One entity per moving body with geoms or stand-ins, on that trajectory's body frames."""
        return [
            SceneEntity(
                timestamp=timestamp(ns),
                frame_id=f"{traj}/{self.bodies[body]}",
                id=f"{traj}/{self.bodies[body]}",
                frame_locked=True,  # moves with its frame at every later transform
                **self._primitives(body, rgb),
            )
            for body in sorted(set(self.geoms) | set(self.stand_ins))
            if body != 0
        ]

    def base_entity(self, ns: int) -> SceneEntity:
        """The world body's geoms (the base) in the world frame, in their model colours; without
        any, an entity with no primitives, so that every file has the scene topic."""
        primitives = self._primitives(0, None)
        return SceneEntity(timestamp=timestamp(ns), frame_id=WORLD_FRAME, id="base", **primitives)


def _cylinder(pos: np.ndarray, quat: np.ndarray, radius: float, half: float, c: Color) -> CylinderPrimitive:
    # top and bottom scale 1: a cylinder, not the cone an unset (zero) scale gives
    extent = _vector(np.array([2 * radius, 2 * radius, 2 * half]))
    return CylinderPrimitive(pose=pose(pos, quat), size=extent, bottom_scale=1.0, top_scale=1.0, color=c)


def _capsule(out: dict[str, list], pos: np.ndarray, quat: np.ndarray, radius: float, half: float, c: Color) -> None:
    """A capsule (axis along the frame's z, centred at ``pos``) as a cylinder and two spheres."""
    out["cylinders"].append(_cylinder(pos, quat, radius, half, c))
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, half]), np.asarray(quat, dtype=float))
    ball = _vector(np.full(3, 2 * radius))
    for end in (pos - axis, pos + axis):
        out["spheres"].append(SpherePrimitive(pose=pose(end, quat), size=ball, color=c))
