"""What the viewers share: one colour per trajectory, which geoms are drawn, the capsules that
stand in for bodies without geometry, and the camera that frames a scene (the Rerun recording,
the MCAP file and its Foxglove layout all use them).

The hues are matplotlib's ``tab10`` (distinct for most colour-blind readers). The trajectories the
commands write have fixed colours; any other name takes the next unused fallback hue, so the
trajectories of one file never share a colour (up to ten of them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.model.kinematics import link_frames
from pipeline.model.robot import Robot
from pipeline.model.sources import VISIBLE_GROUPS
from pipeline.trajectory import Trajectory

RGB = tuple[int, int, int]

COLORS: dict[str, RGB] = {  # RGB 0-255
    "optimal": (31, 119, 180),  # blue
    "simulation": (255, 127, 14),  # orange
    "standard": (44, 160, 44),  # green
    "best_known": (214, 39, 40),  # red
}
FALLBACK: list[RGB] = [
    (148, 103, 189),  # purple
    (140, 86, 75),  # brown
    (227, 119, 194),  # pink
    (127, 127, 127),  # grey
    (188, 189, 34),  # olive
    (23, 190, 207),  # cyan
]
ANALYTIC: RGB = (40, 40, 40)  # a second torque carried for comparison (Trajectory.tau_analytic)


def trajectory_colors(names: list[str]) -> list[RGB]:
    """A colour for each trajectory name, in order: its own, else the next unused fallback."""
    spare = list(FALLBACK)
    out = []
    for name in names:
        if name in COLORS:
            out.append(COLORS[name])
        else:
            out.append(spare.pop(0) if spare else FALLBACK[len(out) % len(FALLBACK)])
    return out


def hex_color(rgb: RGB) -> str:
    """``#rrggbb``, as Foxglove layouts write colours."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def visible_geom(m: mujoco.MjModel, g: int) -> bool:
    """Whether MuJoCo's viewer draws geom ``g`` by default (groups 0-2: :data:`VISIBLE_GROUPS`;
    3-5 hold collision meshes and the like), and so do the recordings."""
    return bool(m.geom_rgba[g][3] > 0 and m.geom_group[g] < VISIBLE_GROUPS)


@dataclass(frozen=True)
class StandIn:
    """A capsule from ``start`` to ``end`` (a sphere about ``start`` where they meet), in the frame
    of a body that has no geometry to draw, so that the arm is still seen (not a MuJoCo geom: it
    has no mass and no part in the dynamics)."""

    start: np.ndarray
    end: np.ndarray
    radius: float

    @property
    def sphere(self) -> bool:
        return bool(np.linalg.norm(self.end - self.start) <= _STAND_IN_MIN_LENGTH)

    @property
    def half_length(self) -> float:
        return float(np.linalg.norm(self.end - self.start)) / 2

    @property
    def center(self) -> np.ndarray:
        return (self.start + self.end) / 2

    @property
    def quat(self) -> np.ndarray:
        """The rotation (wxyz) that turns +z onto the capsule's axis, from ``start`` to ``end``."""
        if self.sphere:
            return np.array([1.0, 0.0, 0.0, 0.0])
        q = np.zeros(4)
        mujoco.mju_quatZ2Vec(q, np.asarray(self.end - self.start, dtype=float))
        return q


_STAND_IN_MIN_LENGTH = 1e-6  # metres: a child this close to its parent's origin makes no capsule
_STAND_IN_RADIUS = (0.025, 0.004, 0.04)  # fraction of the arm's size at its reference pose, floor, cap (m)


def stand_ins(m: mujoco.MjModel) -> dict[int, list[StandIn]]:
    """Capsules for the bodies with mass and no visible geometry (:func:`visible_geom`; the model's
    notes name them, :func:`pipeline.model.sources.bare_bodies`): body id -> capsules in its frame,
    one from its origin to each child's origin, a sphere at its origin where it has no child (or
    every child sits there). The radius follows the arm's size at its reference pose."""
    shown = {int(m.geom_bodyid[g]) for g in range(m.ngeom) if visible_geom(m, g)}
    bare = [b for b in range(1, m.nbody) if b not in shown and m.body_mass[b] > 0]
    if not bare:
        return {}
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    origins = d.xpos[1:]
    size = float(np.linalg.norm(origins.max(axis=0) - origins.min(axis=0)))
    fraction, floor, cap = _STAND_IN_RADIUS
    radius = min(max(fraction * size, floor), cap)
    out: dict[int, list[StandIn]] = {}
    for b in bare:
        children = [c for c in range(b + 1, m.nbody) if m.body_parentid[c] == b]
        ends = [np.array(m.body_pos[c], dtype=float) for c in children]
        segments = [StandIn(np.zeros(3), e, radius) for e in ends if np.linalg.norm(e) > _STAND_IN_MIN_LENGTH]
        out[b] = segments or [StandIn(np.zeros(3), np.zeros(3), radius)]
    return out


@dataclass(frozen=True)
class Framing:
    """A camera that shows a whole scene: look at ``center`` from ``center + distance * direction``,
    with ``up`` upwards (world coordinates, metres)."""

    center: np.ndarray
    radius: float  # of a sphere about center that holds every link, geom and path
    direction: np.ndarray  # unit vector from center towards the eye
    up: np.ndarray

    def distance(self, fov_deg: float) -> float:
        """How far the eye must be for the sphere to fit a field of view of ``fov_deg``."""
        return self.radius / math.sin(math.radians(fov_deg) / 2)

    def eye(self, fov_deg: float) -> np.ndarray:
        """Where the eye sits for a view with a vertical field of view of ``fov_deg``."""
        return self.center + self.distance(fov_deg) * self.direction


FOV_DEG = 45.0  # the vertical field of view the eye distance is computed for (Foxglove's default)
_ELEVATION_DEG = 20.0  # the eye looks slightly down on a motion in a vertical plane
_TOP_ELEVATION_DEG = 60.0  # and well down on a motion in a horizontal plane
_FRAMING_SAMPLES = 60  # poses per trajectory whose links bound the scene


def framing(robot: Robot, trajectories: list[Trajectory]) -> Framing:
    """The camera that frames every pose of the arm along ``trajectories`` with its base and paths.

    The eye looks along the normal of the plane the motion spans best (the smallest principal
    axis of every link origin and path point), from the side of -y (so that a motion in the x-z
    plane reads with x to the right and z up), lifted by a few degrees for depth.
    """
    m = robot.model
    points = [np.zeros((1, 3))]
    for traj in trajectories:
        N = np.shape(traj.t)[0]
        pick = np.unique(np.linspace(0, N - 1, min(N, _FRAMING_SAMPLES)).astype(int))
        points += [pos for pos, _ in link_frames(robot, np.asarray(traj.q)[:, pick]).values()]
        if np.all(np.isfinite(traj.ee)):
            points.append(np.asarray(traj.ee, dtype=float).T)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    drawn = [g for g in range(m.ngeom) if visible_geom(m, g) and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
    world = [g for g in drawn if m.geom_bodyid[g] == 0]
    if world:
        points.append(d.geom_xpos[world])
    cloud = np.concatenate(points)
    center = (cloud.min(axis=0) + cloud.max(axis=0)) / 2
    margin = max((float(m.geom_rbound[g]) for g in drawn), default=0.05)
    radius = float(np.max(np.linalg.norm(cloud - center, axis=1))) + margin
    # the plane of the motion: its normal is the principal axis of least spread
    spread = cloud - cloud.mean(axis=0)
    _, vectors = np.linalg.eigh(spread.T @ spread)
    normal = vectors[:, 0]
    up = np.array([0.0, 0.0, 1.0])
    horizontal = normal - normal @ up * up
    flat = abs(normal @ up) > 0.8  # the motion lies in a horizontal plane: look down on it
    if np.linalg.norm(horizontal) < 1e-6 or flat:
        horizontal = np.array([0.3, -1.0, 0.0])
    horizontal /= np.linalg.norm(horizontal)
    if horizontal @ np.array([0.0, -1.0, 0.0]) < 0:
        horizontal = -horizontal
    elevation = math.radians(_TOP_ELEVATION_DEG if flat else _ELEVATION_DEG)
    direction = math.cos(elevation) * horizontal + math.sin(elevation) * up
    return Framing(center=center, radius=max(radius, 0.1), direction=direction, up=up)
