"""A task's obstacles: ``[[obstacles]]`` (each ``name``, ``shape`` = sphere, box or capsule,
``size`` in MuJoCo's convention (m: a sphere's radius; a box's half sizes; a capsule's radius
and half length along its z axis), ``pos`` (m) and ``quat`` (w, x, y, z) in ``frame``, a static
body of the model, default the world) and ``[clearance] distance`` (m, default
:data:`DEFAULT_CLEARANCE`), the least distance the arm keeps from each; and their binding to
the program (the :class:`~pipeline.problem.terms.clearance.Clearance` term, the stations checked)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import InputError, quote
from pipeline.model.obstacles import SHAPES, Obstacle
from pipeline.model.robot import state_scale
from pipeline.problem.terms.clearance import CartesianBounds, Clearance

DEFAULT_CLEARANCE = 0.01  # m
# m: a result keeps its clearance by MuJoCo's check to this (the exchange keeps the program's
# distances to CLEARANCE_EXCHANGE_ATOL, and MuJoCo's are at least those)
CLEARANCE_CHECK_ATOL = 2e-5
OBSTACLE_KEYS = ("name", "shape", "size", "pos", "quat", "frame")
CLEARANCE_KEYS = ("distance",)


def _numbers(where: str, value: Any, count: int, what: str) -> tuple[float, ...]:
    ok = isinstance(value, list) and len(value) == count
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok:
        raise InputError(f"{where}: expected {count} finite numbers ({what}), got {quote(value)}")
    return tuple(float(v) for v in value)


def cell_from(path: Path, raw: dict) -> dict:
    """The task's cell, as :class:`~pipeline.tasks.schema.Task` fields: ``obstacles``,
    ``clearance`` and ``cartesian`` (checked)."""
    obstacles, clearance = obstacles_from(path, raw)
    return {"obstacles": obstacles, "clearance": clearance, "cartesian": cartesian_from(path, raw)}


def obstacles_from(path: Path, raw: dict) -> tuple[tuple[Obstacle, ...], float]:
    """The obstacles and the clearance of a task file's tables (checked; the frames are checked
    against the model when it loads).

    Raises:
        InputError: one line naming the obstacle and the key.
    """
    table, given = raw.get("obstacles", []), raw.get("clearance", {})
    if not isinstance(table, list) or not all(isinstance(t, dict) for t in table):
        raise InputError(f"{path}: [[obstacles]] must be an array of tables (one per obstacle)")
    if not isinstance(given, dict):
        raise InputError(f"{path}: [clearance] must be a table")
    unknown = [k for k in given if k not in CLEARANCE_KEYS]
    if unknown:
        raise InputError(f"{path}: [clearance] {quote(unknown[0])}: unknown key (expected distance)")
    if given and not table:
        raise InputError(f"{path}: [clearance] needs [[obstacles]] to keep clear of")
    clearance = given.get("distance", DEFAULT_CLEARANCE)
    if isinstance(clearance, bool) or not isinstance(clearance, int | float) or not (0 <= clearance < math.inf):
        raise InputError(f"{path}: [clearance] distance: expected a distance >= 0 in metres, got {quote(clearance)}")
    out, names = [], set()
    for k, ob in enumerate(table):
        where = f"{path}: [[obstacles]] {k + 1}"
        unknown = [key for key in ob if key not in OBSTACLE_KEYS]
        if unknown:
            raise InputError(f"{where}: {quote(unknown[0])}: unknown key (expected one of {', '.join(OBSTACLE_KEYS)})")
        name = ob.get("name", f"obstacle {k + 1}")
        if not isinstance(name, str) or not name or name in names:
            raise InputError(f"{where}: name: expected a name of its own, got {quote(name)}")
        names.add(name)
        where = f"{path}: obstacle {name!r}"
        shape = ob.get("shape")
        if shape not in SHAPES:
            raise InputError(f"{where}: shape: expected one of {', '.join(SHAPES)}, got {quote(shape)}")
        if "size" not in ob:
            raise InputError(f"{where}: size: missing key (m)")
        size = _numbers(f"{where}: size", ob["size"], SHAPES[shape], "m")
        if not all(s > 0 for s in size):
            raise InputError(f"{where}: size: every size must be > 0 m, got {list(size)}")
        pos = _numbers(f"{where}: pos", ob.get("pos", [0.0, 0.0, 0.0]), 3, "x, y, z in metres")
        quat = np.array(_numbers(f"{where}: quat", ob.get("quat", [1.0, 0.0, 0.0, 0.0]), 4, "w, x, y, z"))
        if not np.linalg.norm(quat) > 1e-9:
            raise InputError(f"{where}: quat: a rotation's quaternion cannot be zero")
        frame = ob.get("frame", "world")
        if not isinstance(frame, str) or not frame:
            raise InputError(f"{where}: frame: expected a body's name, got {quote(frame)}")
        quat = quat / np.linalg.norm(quat)
        out.append(Obstacle(name, shape, size, pos, tuple(float(v) for v in quat), frame))
    return tuple(out), float(clearance)


def _stations(task) -> list[tuple[str, tuple[float, ...]]]:
    """Every configuration a task's motion must reach (task units), with how errors name it: its
    two ends and the stations it passes."""
    ends = [(task.where("boundary", key), getattr(task, key)) for key in ("q0", "qT")]
    return ends + [(f"{task.path}: the station passed at {f:.4g} of the motion", q) for f, q in task.via]


def clearance_term(task, robot) -> Clearance:
    """The task's clearance as a program term, its stations checked: each must keep the
    clearance already (with the covering spheres the program keeps clear, and by MuJoCo's
    distance between the geoms).

    Raises:
        InputError: a station is within the clearance of an obstacle (or inside it).
    """
    from pipeline.model.obstacles import clearance_function, least_clearance

    cm = clearance_function(robot.model)
    k = state_scale(robot)
    for where, station in _stations(task):  # before the term compiles: bad input costs no work
        q = (np.array(station, dtype=float) * k)[:, None]
        d = np.array(cm.distance(q[:, 0])).ravel()
        p = int(np.argmin(d))
        if d[p] < task.clearance:
            true = least_clearance(robot.model, q, np.zeros(1))
            inside = true is not None and true.distance < 0
            raise InputError(
                f"{where}: the station is {'inside' if inside else 'within the clearance of'} "
                f"obstacle {cm.obstacles[p]!r} ({true.geom}: {true.distance:.4g} m by MuJoCo, "
                f"{d[p]:.4g} m by the spheres that cover the arm; clearance {task.clearance:g} m)"
            )
    return Clearance(cm.distance, task.clearance, cm.obstacles, cm.key)


def clearance_record(task, robot, states, T: float) -> dict:
    """What a result says of its clearance: the obstacles, the distance asked, and the least
    distance MuJoCo finds between the arm's geoms and an obstacle on the continuous motion
    (``states(t)`` sampled at :data:`~pipeline.model.obstacles.CHECK_RATE`), and where."""
    from pipeline.model.obstacles import CHECK_RATE, check_times, least_clearance

    t = check_times(T)
    closest = least_clearance(robot.model, np.asarray(states(t))[0], t)
    return {
        "distance": task.clearance,
        "obstacles": [ob.to_dict() for ob in task.obstacles],
        "least": closest.to_dict() if closest is not None else None,
        "kept": closest is not None and closest.distance >= task.clearance - CLEARANCE_CHECK_ATOL,
        "checked_at_hz": CHECK_RATE,
    }


CARTESIAN_KEYS = {
    "above": ("kind", "normal", "point"),
    "box": ("kind", "lower", "upper"),
    "cone": ("kind", "axis", "direction", "angle"),
}


def _vector(where: str, value: Any, what: str, open_ends: bool = False) -> tuple[float, ...]:
    """Three numbers (``open_ends``: -inf / inf allowed, a box's open sides)."""
    ok = isinstance(value, list) and len(value) == 3
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v) for v in value)
    if not ok or (not open_ends and not all(math.isfinite(v) for v in value)):
        raise InputError(
            f"{where}: expected 3 {'numbers' if open_ends else 'finite numbers'} ({what}), got {quote(value)}"
        )
    return tuple(float(v) for v in value)


def cartesian_from(path: Path, raw: dict) -> tuple:
    """The end effector's Cartesian bounds, ``[[cartesian]]`` (checked; the stations are checked
    against them when the model loads).

    Raises:
        InputError: one line naming the bound and the key.
    """
    from pipeline.model.cartesian import CartesianBound

    table = raw.get("cartesian", [])
    if not isinstance(table, list) or not all(isinstance(t, dict) for t in table):
        raise InputError(f"{path}: [[cartesian]] must be an array of tables (one per bound)")
    out = []
    for k, b in enumerate(table, 1):
        where = f"{path}: [[cartesian]] {k}"
        kind = b.get("kind")
        if kind not in CARTESIAN_KEYS:
            raise InputError(f"{where}: kind: expected one of {', '.join(CARTESIAN_KEYS)}, got {quote(kind)}")
        keys = CARTESIAN_KEYS[kind]
        unknown = [key for key in b if key not in keys]
        if unknown:
            raise InputError(
                f"{where}: {quote(unknown[0])}: unknown key for kind {kind!r} (expected {', '.join(keys)})"
            )
        missing = [key for key in keys if key not in b]
        if missing:
            raise InputError(f"{where}: {missing[0]}: missing key")
        if kind == "above":
            normal = _vector(f"{where}: normal", b["normal"], "the plane's normal")
            if not np.linalg.norm(normal) > 1e-12:
                raise InputError(f"{where}: normal: cannot be zero")
            out.append(CartesianBound(kind, normal=normal, point=_vector(f"{where}: point", b["point"], "m")))
        elif kind == "box":
            lo = _vector(f"{where}: lower", b["lower"], "m; -inf for an open side", open_ends=True)
            hi = _vector(f"{where}: upper", b["upper"], "m; inf for an open side", open_ends=True)
            if not all(a < c for a, c in zip(lo, hi, strict=True)):
                raise InputError(f"{where}: lower must be below upper on every axis, got {list(lo)} and {list(hi)}")
            out.append(CartesianBound(kind, lower=lo, upper=hi))
        else:
            axis = _vector(f"{where}: axis", b["axis"], "the tool axis in the end effector's frame")
            direction = _vector(f"{where}: direction", b["direction"], "world")
            if not (np.linalg.norm(axis) > 1e-12 and np.linalg.norm(direction) > 1e-12):
                raise InputError(f"{where}: axis and direction cannot be zero")
            angle = b["angle"]
            if isinstance(angle, bool) or not isinstance(angle, int | float) or not 0 < angle < 180:
                raise InputError(f"{where}: angle: expected degrees in (0, 180), got {quote(angle)}")
            out.append(CartesianBound(kind, axis=axis, direction=direction, angle=float(angle)))
    return tuple(out)


def cartesian_term(task, robot) -> CartesianBounds:
    """The task's Cartesian bounds as a program term, its stations checked first.

    Raises:
        InputError: the model has no end effector, or a station breaks a bound.
    """
    from pipeline.model.cartesian import cartesian_function

    ee = robot.require_end_effector("[[cartesian]]")
    fn, labels, owners, key = cartesian_function(robot.model, ee, task.cartesian)
    k = state_scale(robot)
    for where, station in _stations(task):
        rows = np.array(fn(np.array(station, dtype=float) * k)).ravel()
        j = int(np.argmin(rows))
        if rows[j] < 0:
            bound = task.cartesian[owners[j]]
            raise InputError(
                f"{where}: the station breaks [[cartesian]] {owners[j] + 1}: {bound.describe()} (by {-rows[j]:.4g})"
            )
    return CartesianBounds(fn, labels, key)


def cartesian_record(exp, states, T: float) -> dict:
    """What a result says of its Cartesian bounds: each bound, and its least margin on the
    continuous motion (``states(t)`` at :data:`~pipeline.model.obstacles.CHECK_RATE`) and when:
    ``kept`` where no margin is below 0 by more than the exchange's tolerance."""
    from pipeline.model.obstacles import CHECK_RATE, check_times

    term = next(t for t in exp.spec.constraints if isinstance(t, CartesianBounds))
    t = check_times(T)
    rows = term.distances(np.asarray(states(t))[0])
    out = []
    for k, bound in enumerate(exp.task.cartesian):
        mine = [j for j, label in enumerate(term.labels) if label.startswith(f"cartesian {k + 1}:")]
        j, i = np.unravel_index(int(np.argmin(rows[mine])), rows[mine].shape)
        out.append({**bound.to_dict(), "least_margin": float(rows[mine][j, i]), "t": float(t[i])})
    kept = all(b["least_margin"] >= -2 * term.atol for b in out)
    return {"bounds": out, "kept": kept, "checked_at_hz": CHECK_RATE}
