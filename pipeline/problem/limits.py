"""The robot's limits, from its model and the task, and how much of each a motion uses.

Five kinds per joint, in SI units (rad, rad/s, rad/s^2, N m, rad/s^3; m, m/s, m/s^2, N, m/s^3
for slides):

* ``position``: the joint range (MJCF ``range``, URDF ``lower``/``upper``);
* ``velocity``: URDF ``<limit velocity>``, or the model's ``<custom><numeric
  name="joint_velocity_limit">`` (one value per joint), or the task's ``[limits]``;
* ``acceleration``: the model's ``joint_acceleration_limit`` numeric, or the task's;
* ``torque``: what the actuators can produce at the joint: for each actuator on it, its
  ``forcerange`` (or, for an actuator whose force does not depend on the state, its
  ``ctrlrange`` through ``gain * ctrl + bias``) times its gear, summed over the actuators, and
  within the joint's ``actuatorfrcrange`` (URDF ``effort``); or the model's
  ``joint_torque_limit`` numeric; or the task's;
* ``jerk``: the model's ``joint_jerk_limit`` numeric, or the task's (no model format has one).

The task's ``[limits]`` table overrides any of them per joint (:func:`apply_overrides`).

:func:`usage` measures a motion against its limits: for each kind and joint the largest use as
a fraction of the limit over the whole motion (found on a dense grid and refined between its
points, so it is the motion's true maximum to about 1e-9 of it, not a sampled one), when it
occurs, and whether every use is at most 1 (``within_limits``, to :data:`WITHIN_RTOL`).
A position's use is how far the joint goes from the middle of its range towards either end
(1 at an end); a torque's, its value over the bound on its side (ranges need not be symmetric).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pipeline.errors import InputError
from pipeline.model.robot import per_joint_numeric

KINDS = ("position", "velocity", "acceleration", "torque", "jerk")
UNITS = {
    "hinge": {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "torque": "N m", "jerk": "rad/s^3"},
    "slide": {"position": "m", "velocity": "m/s", "acceleration": "m/s^2", "torque": "N", "jerk": "m/s^3"},
}
JERK_STEP = 1e-4  # of T: the difference step of a jerk taken from the accelerations (see _jerk_of)
# a use up to 1 + this counts as within the limit: the accuracy to which the solvers keep a limit
# between their nodes (pipeline.solvers.ritz.BOUND_EXCHANGE_RTOL is half of it)
WITHIN_RTOL = 1e-4
USAGE_SAMPLES = 1001  # dense grid of the usage check, refined between its points


@dataclass(frozen=True, eq=False)
class Limits:
    """Per joint, each kind's bounds ``(lo, hi)`` (``-inf``/``inf`` where there is none); ``source``
    says where each came from (``"model range"``, ``"URDF velocity"``, ``"task"`` ...)."""

    joints: tuple[str, ...]
    kinds: tuple[str, ...]  # hinge / slide per joint
    lo: dict[str, np.ndarray]
    hi: dict[str, np.ndarray]
    source: dict[str, list[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # a kind not given is no limit (callers written before a kind existed keep working)
        for kind in KINDS:
            self.lo.setdefault(kind, np.full(len(self.joints), -np.inf))
            self.hi.setdefault(kind, np.full(len(self.joints), np.inf))

    @property
    def n(self) -> int:
        return len(self.joints)

    def _key(self) -> tuple:
        return (self.joints, *(self.lo[k].tobytes() + self.hi[k].tobytes() for k in KINDS))

    def __eq__(self, other: object) -> bool:  # by content (the sources are commentary)
        return isinstance(other, Limits) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def limited(self, kind: str) -> np.ndarray:
        """Which joints have a bound of this kind (either side)."""
        return np.isfinite(self.lo[kind]) | np.isfinite(self.hi[kind])

    def any(self) -> bool:
        return any(np.any(self.limited(k)) for k in KINDS)

    def without(self, *kinds: str) -> Limits:
        """The same limits with some kinds dropped."""
        lo = {k: (np.full(self.n, -np.inf) if k in kinds else v) for k, v in self.lo.items()}
        hi = {k: (np.full(self.n, np.inf) if k in kinds else v) for k, v in self.hi.items()}
        return replace(self, lo=lo, hi=hi)

    def bounds(self):
        """The limits as the solvers take them (:class:`pipeline.problem.spec.Bounds`), or None
        when there is none."""
        from pipeline.problem.spec import BOUND_KINDS, Bounds

        assert len(BOUND_KINDS) == len(KINDS)  # the same rows: position, velocity, acceleration, torque, jerk
        if not self.any():
            return None
        return Bounds(np.stack([self.lo[k] for k in KINDS]), np.stack([self.hi[k] for k in KINDS]))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for kind in KINDS:
            rows = {}
            for i, name in enumerate(self.joints):
                if self.limited(kind)[i]:
                    rows[name] = {
                        "lo": _finite_or_none(self.lo[kind][i]),
                        "hi": _finite_or_none(self.hi[kind][i]),
                        "unit": UNITS[self.kinds[i]][kind],
                        "source": self.source.get(kind, [""] * self.n)[i],
                    }
            if rows:
                out[kind] = rows
        return out


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _check_model_ranges(robot) -> None:
    """Refuse (one line naming the joint or actuator and the attribute) a model's range that is
    NaN, inverted or of zero width, and a limit numeric that is NaN, zero or negative, where
    MuJoCo's compiler would drop it without a word (an MJCF ``range="3 -3"`` leaves the joint
    unlimited). MuJoCo's default range ``0 0`` means "no range" and is not refused."""
    import mujoco

    m = robot.model
    n = robot.n
    where = str(robot.path)

    def bad(pair) -> str | None:
        a, b = float(pair[0]), float(pair[1])
        if np.isnan(a) or np.isnan(b):
            return "is NaN"
        if a == 0.0 and b == 0.0:
            return None
        if a > b:
            return "is inverted (lower above upper)"
        if a == b:
            return "has zero width"
        return None

    for j in range(n):
        name = robot.joint_names[j]
        why = bad(m.jnt_range[j])
        if why:
            raise InputError(f"{where}: joint {name!r}: range {list(map(float, m.jnt_range[j]))} {why}")
        why = bad(m.jnt_actfrcrange[j])  # limited or not: MuJoCo's "auto" drops an inverted one
        if why:
            raise InputError(
                f"{where}: joint {name!r}: actuatorfrcrange {list(map(float, m.jnt_actfrcrange[j]))} {why}"
            )
    for a in range(m.nu):
        for attr, values in (("forcerange", m.actuator_forcerange[a]), ("ctrlrange", m.actuator_ctrlrange[a])):
            why = bad(values)
            if why:
                aname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
                raise InputError(f"{where}: actuator {aname!r}: {attr} {list(map(float, values))} {why}")
    for numeric in ("joint_velocity_limit", "joint_acceleration_limit", "joint_jerk_limit", "joint_torque_limit"):
        values = per_joint_numeric(m, numeric, n)
        if values is None:
            continue
        for j in range(n):
            if not values[j] > 0:  # NaN, zero, negative: a limit of none of them is a limit
                raise InputError(
                    f"{where}: joint {robot.joint_names[j]!r}: <numeric name={numeric!r}> value {float(values[j])!r} "
                    "must be a positive number"
                )


def model_limits(robot) -> Limits:
    """The limits a compiled :class:`~pipeline.model.robot.Robot` states (see the module docstring)."""
    import mujoco

    m = robot.model
    n = robot.n
    _check_model_ranges(robot)
    lo = {k: np.full(n, -np.inf) for k in KINDS}
    hi = {k: np.full(n, np.inf) for k in KINDS}
    source = {k: [""] * n for k in KINDS}
    for j in range(n):
        if m.jnt_limited[j]:
            lo["position"][j], hi["position"][j] = m.jnt_range[j]
            source["position"][j] = "model range"
    for j, name in enumerate(robot.joint_names):
        v = robot.velocity_limits.get(name)
        if v:
            lo["velocity"][j], hi["velocity"][j] = -v, v
            source["velocity"][j] = "URDF velocity"
    numerics = (
        ("velocity", "joint_velocity_limit"),
        ("acceleration", "joint_acceleration_limit"),
        ("jerk", "joint_jerk_limit"),
    )
    for kind, numeric in numerics:
        values = per_joint_numeric(m, numeric, n)
        if values is not None:
            for j in range(n):
                if values[j] > 0 and not np.isfinite(hi[kind][j]):
                    lo[kind][j], hi[kind][j] = -values[j], values[j]
                    source[kind][j] = f"model custom {numeric}"
    # torque: the actuators' reach at each joint
    reach_lo, reach_hi = np.zeros(n), np.zeros(n)
    bounded = np.ones(n, dtype=bool)
    driven = np.zeros(n, dtype=bool)
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) not in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            continue
        j = int(m.actuator_trnid[a, 0])
        gear = float(m.actuator_gear[a, 0])
        driven[j] = True
        force = None
        if m.actuator_forcelimited[a]:
            force = np.array(m.actuator_forcerange[a], dtype=float)
        elif m.actuator_ctrllimited[a] and _state_independent(m, a):
            gain, bias = float(m.actuator_gainprm[a, 0]), float(m.actuator_biasprm[a, 0])
            force = np.sort(gain * np.array(m.actuator_ctrlrange[a], dtype=float) + bias)
        if force is None:
            bounded[j] = False
            continue
        torque = np.sort(gear * force)
        reach_lo[j] += torque[0]
        reach_hi[j] += torque[1]
    for j in range(n):
        if driven[j] and bounded[j]:
            lo["torque"][j], hi["torque"][j] = reach_lo[j], reach_hi[j]
            source["torque"][j] = "actuator range"
        if m.jnt_actfrclimited[j]:
            a_lo, a_hi = m.jnt_actfrcrange[j]
            if a_lo > lo["torque"][j] or a_hi < hi["torque"][j]:
                lo["torque"][j], hi["torque"][j] = max(lo["torque"][j], a_lo), min(hi["torque"][j], a_hi)
                source["torque"][j] = "joint actuatorfrcrange"
    values = per_joint_numeric(m, "joint_torque_limit", n)
    if values is not None:
        for j in range(n):
            if values[j] > 0 and not np.isfinite(hi["torque"][j]):
                lo["torque"][j], hi["torque"][j] = -values[j], values[j]
                source["torque"][j] = "model custom joint_torque_limit"
    return Limits(robot.joint_names, robot.joint_kinds, lo, hi, source)


def kinematically_unlimited(limits: Limits) -> tuple[str, ...]:
    """The joints with neither a velocity nor an acceleration limit: in a least time their speed
    is bounded by the torque limits alone (a model's torque reach is often far beyond what the
    real arm's controller allows: a UR10e's base turns 90 degrees in 0.23 s on its torques, where
    the real arm turns at 120 deg/s)."""
    free = ~(limits.limited("velocity") | limits.limited("acceleration"))
    return tuple(j for j, f in zip(limits.joints, free, strict=True) if f)


def _state_independent(m, a: int) -> bool:
    import mujoco

    fixed = int(m.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
    affine_bias = int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
    return fixed and (not affine_bias or not np.any(m.actuator_biasprm[a, 1:3]))


def apply_overrides(
    limits: Limits, overrides: dict[str, dict[str, tuple[float, float]]], source: str = "task"
) -> Limits:
    """Replace bounds by the task's (or another ``source``'s): ``{kind: {joint: (lo, hi)}}`` in SI
    units (``inf`` removes)."""
    lo = {k: v.copy() for k, v in limits.lo.items()}
    hi = {k: v.copy() for k, v in limits.hi.items()}
    sources = {k: list(v) for k, v in limits.source.items()}
    for kind, rows in overrides.items():
        for name, (a, b) in rows.items():
            j = limits.joints.index(name)
            lo[kind][j], hi[kind][j] = a, b
            sources.setdefault(kind, [""] * limits.n)[j] = source if math.isfinite(a) or math.isfinite(b) else ""
    return replace(limits, lo=lo, hi=hi, source=sources)


# ---------------------------------------------------------------------------------------------
# Usage of a motion
# ---------------------------------------------------------------------------------------------


def _use(limits: Limits, kind: str, values: np.ndarray) -> np.ndarray:
    """Use of the limit (fraction, 1 at the bound) of ``values`` (n, N); 0 where unlimited, NaN
    where a value is not a number (never "0 % used"). A position's use is its distance from the
    middle of its range towards either end (1 at an end); against a one-sided range, 1 at the
    bound and ``1 + excess / (1 + |bound|)`` either side of it (below 1 inside, floored at 0)."""
    lo, hi = limits.lo[kind][:, None], limits.hi[kind][:, None]
    values = np.asarray(values, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if kind == "position":
            both = np.isfinite(lo) & np.isfinite(hi)
            mid = np.where(both, 0.5 * (lo + hi), 0.0)
            span = np.where(both, 0.5 * (hi - lo), 1.0)
            two = np.abs(values - mid) / span
            above = np.where(np.isfinite(hi), 1.0 + (values - hi) / (1.0 + np.abs(hi)), -np.inf)
            below = np.where(np.isfinite(lo), 1.0 + (lo - values) / (1.0 + np.abs(lo)), -np.inf)
            use = np.where(both, two, np.maximum(np.maximum(above, below), 0.0))
        else:
            up = np.where((hi > 0) & np.isfinite(hi), values / hi, 0.0)
            down = np.where((lo < 0) & np.isfinite(lo), values / lo, 0.0)
            use = np.maximum(up, down)
    use = np.where(np.isnan(values), np.nan, use)
    return np.where(limits.limited(kind)[:, None], use, 0.0)


@dataclass(frozen=True)
class Usage:
    """Per kind and joint: the largest use of the limit over the motion, when, and the value."""

    limits: Limits
    use: dict[str, np.ndarray]  # kind -> (n,), 0 where unlimited
    time: dict[str, np.ndarray]
    value: dict[str, np.ndarray]

    @property
    def within_limits(self) -> bool:
        """Every use at most 1 (to WITHIN_RTOL); a use that is not a number is not within."""
        return all(
            not np.any(np.isnan(u)) and float(np.max(u, initial=0.0)) <= 1.0 + WITHIN_RTOL for u in self.use.values()
        )

    def binding(self) -> tuple[str, str, float, float] | None:
        """The limit used most: (kind, joint, use, time), or None if the motion has no limits."""
        best = None
        for kind in KINDS:
            limited = self.limits.limited(kind)
            for j in np.nonzero(limited)[0]:
                u = float(self.use[kind][j])
                if best is None or u > best[2] or math.isnan(u):
                    best = (kind, self.limits.joints[j], u, float(self.time[kind][j]))
        return best

    def violations(self) -> list[tuple[str, str, float, float]]:
        """Every (kind, joint, use, time) beyond its limit, worst first."""
        out = [
            (kind, self.limits.joints[j], float(self.use[kind][j]), float(self.time[kind][j]))
            for kind in KINDS
            for j in np.nonzero(self.limits.limited(kind) & ~(self.use[kind] <= 1.0 + WITHIN_RTOL))[0]
        ]
        return sorted(out, key=lambda v: -v[2])

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"within_limits": self.within_limits}
        for kind in KINDS:
            rows = {}
            for j in np.nonzero(self.limits.limited(kind))[0]:
                name = self.limits.joints[j]
                rows[name] = {
                    "use": float(self.use[kind][j]),
                    "at": float(self.time[kind][j]),
                    "value": float(self.value[kind][j]),
                    "lo": _finite_or_none(self.limits.lo[kind][j]),
                    "hi": _finite_or_none(self.limits.hi[kind][j]),
                    "unit": UNITS[self.limits.kinds[j]][kind],
                }
            if rows:
                out[kind] = rows
        b = self.binding()
        out["binding"] = None if b is None else {"kind": b[0], "joint": b[1], "use": b[2], "at": b[3]}
        return out

    def describe(self) -> str:
        """One line for the text output: which limit binds (or is violated)."""
        b = self.binding()
        if b is None:
            return "no limits"
        kind, joint, use, at = b
        used = "not a number" if math.isnan(use) else f"{100 * use:.2f} % used"
        where = f"{joint}'s {kind} limit, {used} at t = {at:.4g} s"
        if self.within_limits:
            return f"within every limit; the most used is {where}"
        return f"BEYOND {len(self.violations())} limit(s); the worst is {where}"


def usage(
    limits: Limits,
    states: Callable[[np.ndarray], np.ndarray],
    dynamics,
    T: float,
    samples: int = USAGE_SAMPLES,
    jerks: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Usage:
    """How much of each limit the motion ``states`` (t -> (q, qd, qdd)) uses over ``[0, T]``.

    Each limited quantity's use is maximised on a uniform grid and refined between grid points by
    successive parabolic interpolation (the same search as the peak torques), so the maximum is
    the continuous motion's, not a sampled one. Jerks come from ``jerks`` (t -> (n, N)) where
    given, else from the accelerations by second-order differences (:func:`_jerk_of`)."""
    from pipeline.problem.objectives import maxima

    kinds = [k for k in KINDS if np.any(limits.limited(k))]
    use, time, value = {}, {}, {}
    for kind in KINDS:
        use[kind], time[kind], value[kind] = np.zeros(limits.n), np.zeros(limits.n), np.zeros(limits.n)
    if not kinds:
        return Usage(limits, use, time, value)

    def quantities(t: np.ndarray) -> dict[str, np.ndarray]:
        z = states(t)
        out = {"position": z[0], "velocity": z[1], "acceleration": z[2]}
        if "torque" in kinds:
            out["torque"] = dynamics.torque(z[0], z[1], z[2])
        if "jerk" in kinds:
            out["jerk"] = jerks(t) if jerks is not None else _jerk_of(states, np.atleast_1d(t), T)
        return out

    for kind in kinds:
        found = maxima(lambda t, kind=kind: _use(limits, kind, quantities(t)[kind]), T, samples)
        use[kind], time[kind] = found.value, found.time
        at = quantities(np.asarray(found.time))[kind]
        value[kind] = at[np.arange(limits.n), np.arange(limits.n)]
    return Usage(limits, use, time, value)


def _jerk_of(states: Callable[[np.ndarray], np.ndarray], t: np.ndarray, T: float) -> np.ndarray:
    """The jerks ``(n, N)`` of a motion at ``t`` from its accelerations, by second-order
    differences of step :data:`JERK_STEP` T within ``[0, T]`` (central inside, one-sided within a
    step of an end: a rest-to-rest motion's jerk is often largest there). Their error, about
    ``h^2 / 6`` times the fifth derivative and ``1e-16 |qdd| / h``, is some 1e-8 of the jerk on
    smooth motions; across a knot of a spline whose jerk jumps they give a value between its two
    sides."""
    h = JERK_STEP * T
    t = np.clip(np.asarray(t, dtype=float), 0.0, T)
    fwd, bwd = t - h < 0.0, t + h > T
    mid = ~(fwd | bwd)
    out = np.empty((states(t[:1]).shape[1], len(t)))
    if np.any(mid):
        tm = t[mid]
        out[:, mid] = (states(tm + h)[2] - states(tm - h)[2]) / (2.0 * h)
    for side, sign in ((fwd, 1.0), (bwd & ~fwd, -1.0)):
        if np.any(side):
            ts = t[side]
            a0, a1, a2 = (states(ts + sign * k * h)[2] for k in range(3))
            out[:, side] = sign * (-3.0 * a0 + 4.0 * a1 - a2) / (2.0 * h)
    return out


def usage_of_samples(
    limits: Limits,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    tau: np.ndarray | None,
    jerk: np.ndarray | None = None,
) -> Usage:
    """Use of each limit by a sampled motion (a simulation, a collocation mesh): the largest over
    the samples, which is what those samples show (no refinement between them)."""
    values = {"position": q, "velocity": qd, "acceleration": qdd, "torque": tau, "jerk": jerk}
    use, time, value = {}, {}, {}
    for kind in KINDS:
        use[kind], time[kind], value[kind] = np.zeros(limits.n), np.zeros(limits.n), np.zeros(limits.n)
        if values[kind] is None or not np.any(limits.limited(kind)):
            continue
        u = _use(limits, kind, np.asarray(values[kind], dtype=float))
        k = np.argmax(u, axis=1)
        rows = np.arange(limits.n)
        use[kind], time[kind], value[kind] = u[rows, k], np.asarray(t)[k], values[kind][rows, k]
    return Usage(limits, use, time, value)
