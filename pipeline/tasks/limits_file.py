"""MoveIt's ``joint_limits.yaml``: the kinematic limits ROS users already have for their arm.

The format (MoveIt 2, ``config/joint_limits.yaml`` of a MoveIt configuration package)::

    joint_limits:
      shoulder_pan_joint:
        has_velocity_limits: true
        max_velocity: 3.14          # rad/s (m/s for a prismatic joint)
        has_acceleration_limits: true
        max_acceleration: 5.0       # rad/s^2
        has_jerk_limits: false
        max_jerk: 0.0               # rad/s^3
        has_effort_limits: true
        max_effort: 150.0           # N m (N)
        has_position_limits: true   # optional, with min_position / max_position (rad, m)
        min_position: -6.28
        max_position: 6.28

Values are SI (radians, unlike a task file's degrees). A limit counts only where its
``has_*_limits`` is true (a ``max_*`` beside ``has_*: false`` is MoveIt's placeholder and is
ignored); a ``max_*`` limit is symmetric, ``[-max, max]``. Other keys (MoveIt's
``default_velocity_scaling_factor``, ``angle_wraps``, ...) are ignored; joints that the task does
not optimise (a gripper's fingers, frozen joints) are skipped. Anything malformed is refused in
one line naming the file, the joint and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline.errors import InputError, finite_number
from pipeline.model.robot import Robot

SOURCE = "joint_limits.yaml"
# MoveIt's key stem -> the project's limit kind
KEYS = {"velocity": "velocity", "acceleration": "acceleration", "jerk": "jerk", "effort": "torque"}
MAX_BYTES = 16 * 2**20  # a joint_limits.yaml is a few kB: refuse anything absurd before parsing


def read(path: Path, robot: Robot) -> dict[str, dict[str, tuple[float, float]]]:
    """The limits of ``path`` for the optimised joints of ``robot``: ``{kind: {joint: (lo, hi)}}``
    in SI units (the overrides :func:`pipeline.problem.limits.apply_overrides` takes).

    Raises:
        InputError: the file cannot be read, is not YAML, or holds a malformed entry.
    """
    import yaml

    try:
        if path.stat().st_size > MAX_BYTES:
            raise InputError(f"{path}: {path.stat().st_size} bytes, not a joint_limits.yaml (at most {MAX_BYTES})")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"[limits] file: {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"[limits] file: {path}: cannot be read ({e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise InputError(f"{path}: not valid YAML{at}: {getattr(e, 'problem', None) or e}") from None
    if not isinstance(data, dict) or not isinstance(data.get("joint_limits"), dict):
        raise InputError(f"{path}: expected MoveIt's format, a mapping 'joint_limits: {{joint: {{...}}}}'")
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for joint, entry in data["joint_limits"].items():
        name = str(joint)
        if not isinstance(entry, dict):
            raise InputError(f"{path}: joint_limits.{name}: expected a mapping of has_*_limits / max_* keys")
        if name not in robot.joint_names:
            continue
        for stem, kind in KEYS.items():
            if _flag(path, name, entry, f"has_{stem}_limits"):
                value = _positive(path, name, entry, f"max_{stem}")
                out.setdefault(kind, {})[name] = (-value, value)
        if _flag(path, name, entry, "has_position_limits"):
            lo, hi = (_number(path, name, entry, k) for k in ("min_position", "max_position"))
            if not lo < hi:
                raise InputError(f"{path}: joint_limits.{name}: min_position {lo:g} is not below max_position {hi:g}")
            out.setdefault("position", {})[name] = (lo, hi)
    return out


def _flag(path: Path, joint: str, entry: dict[str, Any], key: str) -> bool:
    value = entry.get(key, False)
    if not isinstance(value, bool):
        raise InputError(f"{path}: joint_limits.{joint}.{key}: expected true or false, got {value!r}")
    return value


def _number(path: Path, joint: str, entry: dict[str, Any], key: str) -> float:
    if key not in entry:
        raise InputError(f"{path}: joint_limits.{joint}: {key} missing (its has_*_limits is true)")
    return finite_number(f"{path}: joint_limits.{joint}.{key}", entry[key])


def _positive(path: Path, joint: str, entry: dict[str, Any], key: str) -> float:
    x = _number(path, joint, entry, key)
    if not x > 0:
        raise InputError(f"{path}: joint_limits.{joint}.{key}: must be > 0 (its has_*_limits is true), got {x:g}")
    return x
