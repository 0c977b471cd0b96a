"""A planned motion sampled for controllers and other programs.

Two samplings (:func:`sample_for` picks by format):

*Uniform samples* (``csv``, ``npz``, ``json``, and ``joint-trajectory`` with a rate): from t = 0
at ``rate`` Hz (``t_k = k / rate``, default 1 kHz), and t = T is always the last sample: when T is
not a whole number of steps, the last step is shorter than ``1/rate`` (a grid point within a
millionth of a step of T is moved onto T instead).

*Waypoints* (``joint-trajectory`` by default): the few points through which a spline-interpolating
controller reproduces the motion. A controller given positions, velocities and accelerations at
every point (ros2_control's joint trajectory controller) interpolates each interval by the
quintic that matches them at both ends (:func:`quintic`). On an interval of length h its error is
``q(t) - p(t) = q^(6)(xi) / 6! (t - t0)^3 (t - t1)^3``, at most ``h^6 max|q^(6)| / 46080`` in
position (at mid-interval); about ``3.43 e / h`` in velocity and ``24 e / h^2`` in acceleration for
a position error e. :func:`choose_waypoints` measures ``q^(6)`` on a trial partition, places the
waypoints at the density that puts every interval at half the tolerance (denser where the motion
bends most; always at the motion's own element edges, between which a B-spline motion is a
polynomial of degree 5 that the quintic reproduces exactly), then checks the interpolant against
the exact motion at 31 points inside every interval and halves any interval still beyond the
tolerance. The measured errors are in the export's metadata.

Every quantity is in SI units: time s; positions rad (m for a slide joint), velocities rad/s
(m/s), accelerations rad/s^2 (m/s^2), efforts N m (N). At the first and the last sample a
velocity or acceleration within round-off of zero (below 1e-12 of that quantity's largest value in
the export) is written as 0: a rest-to-rest motion starts and ends at rest exactly, as controllers
check (the motion's other values are its own). Formats (:data:`FORMATS`):

``csv``
    One header row, then one row per sample: ``time [s]``, then ``<joint>.position [rad]`` for
    every joint, then the velocities, accelerations and efforts in the same joint order. Numbers
    are written with Python's shortest round-trip representation, so reading them back gives the
    same float64 values.
``npz``
    NumPy arrays ``time`` (N,), ``position``, ``velocity``, ``acceleration``, ``effort`` (N, n),
    ``joint_names`` (n,) and ``<quantity>_units`` (n,) as strings, and ``meta``, a JSON string.
    ``numpy.load(path)`` reads it without pickles.
``json``
    One object: ``format``, ``joint_names``, ``joint_kinds``, ``units``, ``rate_hz``,
    ``duration_s``, ``samples``, ``sampling``, ``meta``, and ``time``, ``position``, ``velocity``,
    ``acceleration``, ``effort`` (lists of rows, one per sample).
``joint-trajectory``
    A ROS ``trajectory_msgs/JointTrajectory`` as JSON: ``header`` (zero stamp, empty frame),
    ``joint_names``, and ``points``, each with ``positions``, ``velocities``, ``accelerations``,
    ``effort`` and ``time_from_start`` ``{sec, nanosec}`` (the time rounded to the nanosecond);
    beside the message, ``meta`` (not a field of the message: drop it before filling one) says how
    the points were chosen (``sampling``: the tolerance, the count, the spacing, the measured
    interpolation errors per joint).

Files are written atomically (:func:`pipeline.util.files.atomic_path`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import InputError
from pipeline.util import budget
from pipeline.util.files import atomic_path
from pipeline.version import __version__

if TYPE_CHECKING:  # annotations only: `export --help` reads FORMATS without importing MuJoCo
    from pipeline.model.dynamics import Dynamics
    from pipeline.model.robot import Robot

FORMATS = ("csv", "npz", "json", "joint-trajectory")
SUFFIXES = {".csv": "csv", ".npz": "npz", ".json": "json"}  # a file name's suffix -> its default format
DEFAULT_RATE = 1000.0  # Hz: a common joint-controller rate
QUANTITIES = ("position", "velocity", "acceleration", "effort")
# values one export may hold (samples x columns): 50 million float64 is 400 MB in memory and about
# 1 GB of CSV; a motion of seconds at kilohertz rates is thousands of samples
MAX_VALUES = 50_000_000
_SNAP = 1e-6  # a grid point within this fraction of a step of T is moved onto T
# an end velocity or acceleration below this share of the quantity's largest value is round-off of
# a zero (round-off is ~1e-15 of it; a real value at an end is not a millionth of the largest)
ROUND_OFF_ZERO = 1e-12

DEFAULT_TOLERANCE = 1e-5  # rad (m for a slide joint): the waypoints' interpolation error in position
# below this the check measures the round-off of positions of order one, not the interpolation
MIN_TOLERANCE = 1e-9
DESIGN_SHARE = 0.5  # waypoints are placed for half the tolerance; the check holds them to all of it
TRIAL_INTERVALS = 64  # q^(6) is measured on intervals of T/64 at most
CHECK_SPLIT = 32  # the interpolant is compared with the motion at 31 points inside every interval
MAX_HALVINGS = 30  # rounds of halving the intervals that fail the check
MIN_SPACING = 1e-4  # s: no interval is halved below this (10 kHz, beyond any joint controller's rate)

_UNITS = {
    "hinge": {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "effort": "N m"},
    "slide": {"position": "m", "velocity": "m/s", "acceleration": "m/s^2", "effort": "N"},
}

States = Callable[[np.ndarray], np.ndarray]  # times (N,) -> positions, velocities, accelerations (3, n, N)


def sample_times(T: float, rate: float = DEFAULT_RATE) -> np.ndarray:
    """``t_k = k / rate`` from 0, with T itself as the last sample (see the module docstring)."""
    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
    if not (math.isfinite(T) and T > 0):
        raise InputError(f"T must be a positive number of seconds, got {T!r}")
    K = math.floor(T * rate + _SNAP)
    t = np.arange(K + 1, dtype=float) / rate
    if T - t[-1] <= _SNAP / rate:
        t[-1] = T
    else:
        t = np.append(t, T)
    return t


def check_size(T: float, rate: float, n_joints: int) -> int:
    """The number of samples an export at ``rate`` would hold, refused beyond :data:`MAX_VALUES`."""
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
    samples = math.floor(T * rate + _SNAP) + 2
    values = samples * (1 + len(QUANTITIES) * n_joints)
    if values > MAX_VALUES:
        raise InputError(
            f"{samples} samples at {rate:g} Hz over {T:g} s ({values} values) exceed the limit of "
            f"{MAX_VALUES} values per export: lower the rate"
        )
    budget.check(budget.samples(n_joints, samples, 2 * len(QUANTITIES), f"{samples} samples at {rate:g} Hz"))
    return samples


def check_tolerance(tolerance: float) -> float:
    """The waypoints' tolerance, refused (InputError) unless finite and at least :data:`MIN_TOLERANCE`."""
    if not (isinstance(tolerance, int | float) and math.isfinite(tolerance) and tolerance >= MIN_TOLERANCE):
        raise InputError(
            f"tolerance must be a number of rad (m) of at least {MIN_TOLERANCE:g} (below it the check "
            f"measures round-off), got {tolerance!r}"
        )
    return float(tolerance)


# -- waypoints ---------------------------------------------------------------------------------


def quintic(t0: np.ndarray, t1: np.ndarray, z0: np.ndarray, z1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The quintic with positions, velocities and accelerations ``z0`` at ``t0`` and ``z1`` at
    ``t1`` (how a joint trajectory controller interpolates between two points), at times ``t``.

    ``z0`` and ``z1`` have a leading axis of 3 (position, velocity, acceleration); every array
    broadcasts against the others. Returns the interpolant's three quantities, ``(3, ...)``.
    """
    h = t1 - t0
    (p0, v0, a0), (p1, v1, a1) = z0, z1
    d = p1 - p0
    # the coefficients of s^3, s^4, s^5 (s = t - t0) that match the six end values
    c3 = (20 * d - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h**2) / (2 * h**3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h**2) / (2 * h**4)
    c5 = (12 * d - 6 * (v1 + v0) * h + (a1 - a0) * h**2) / (2 * h**5)
    s = t - t0
    p = p0 + s * (v0 + s * (a0 / 2 + s * (c3 + s * (c4 + s * c5))))
    v = v0 + s * (a0 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))
    a = a0 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))
    return np.stack(np.broadcast_arrays(p, v, a))


def interpolation_errors(states: States, knots: np.ndarray, split: int = CHECK_SPLIT) -> np.ndarray:
    """Per interval of ``knots``, the largest |interpolant - motion| of each quantity and joint at
    ``split - 1`` equally spaced points inside it: ``(3, n, len(knots) - 1)``."""
    inside = knots[:-1, None] + np.diff(knots)[:, None] * (np.arange(1, split) / split)
    z = np.asarray(states(np.concatenate([knots, inside.ravel()])), dtype=float)
    M = knots.size
    zk, exact = z[..., :M], z[..., M:].reshape(*z.shape[:2], *inside.shape)
    approx = quintic(knots[:-1, None], knots[1:, None], zk[..., :-1, None], zk[..., 1:, None], inside)
    return np.abs(approx - exact).max(axis=-1)


@dataclass(frozen=True)
class WaypointReport:
    """How waypoints were chosen and how closely their quintic interpolation follows the motion.

    ``max_error`` is ``(3, n)``: the largest position, velocity and acceleration error of each
    joint (its units) at the ``check_points`` where the interpolant was compared with the motion.
    """

    tolerance: float
    times: np.ndarray
    max_error: np.ndarray
    check_points: int
    breakpoints: int  # the motion's own element edges among the waypoints (0 and T aside)

    @property
    def count(self) -> int:
        return int(self.times.size)

    @property
    def spacing(self) -> np.ndarray:
        return np.diff(self.times)

    @property
    def within(self) -> bool:
        return bool(self.max_error[0].max() <= self.tolerance)

    def to_dict(self) -> dict[str, Any]:
        h = self.spacing
        return {
            "kind": "waypoints",
            "interpolation": "quintic through positions, velocities and accelerations at every point",
            "tolerance": self.tolerance,
            "count": self.count,
            "per_second": self.count / float(self.times[-1]),
            "spacing_s": {"min": float(h.min()), "max": float(h.max()), "mean": float(h.mean())},
            "breakpoints": self.breakpoints,
            "max_error": {q: self.max_error[k].tolist() for k, q in enumerate(QUANTITIES[:3])},
            "check_points": self.check_points,
            "within_tolerance": self.within,
        }


def _segment_waypoints(a: float, b: float, need: np.ndarray) -> np.ndarray:
    """Interior waypoints of [a, b] from the intervals ``need[i]`` each of its equal trial
    intervals needs: equally many of them in every waypoint interval (equidistribution)."""
    need = np.maximum(need, np.concatenate([need[1:], [0.0]]))  # the largest q^(6) nearby: xi may
    need = np.maximum(need, np.concatenate([[0.0], need[:-1]]))  # lie anywhere in the interval
    need = np.maximum(need, 1e-9)  # strictly increasing cumulative count (a polynomial piece needs none)
    cumulative = np.concatenate([[0.0], np.cumsum(need)])
    count = max(1, math.ceil(cumulative[-1] - 1e-9))
    edges = np.linspace(a, b, need.size + 1)
    return np.interp(cumulative[-1] * np.arange(1, count) / count, cumulative, edges)


def choose_waypoints(
    states: States, T: float, tolerance: float = DEFAULT_TOLERANCE, breakpoints: np.ndarray | None = None
) -> WaypointReport:
    """Waypoints from 0 to T whose quintic interpolation stays within ``tolerance`` (rad, m) of
    the motion in position (see the module docstring for the rule and the check).

    Args:
        states: the motion: times ``(N,)`` to positions, velocities, accelerations ``(3, n, N)``.
        T: its duration (s).
        tolerance: the largest position error allowed between the waypoints (rad; m for slides).
        breakpoints: times where the motion is not analytic (element edges), all waypoints.
    """
    tolerance = check_tolerance(tolerance)
    if not (math.isfinite(T) and T > 0):
        raise InputError(f"T must be a positive number of seconds, got {T!r}")
    cuts = np.asarray([] if breakpoints is None else breakpoints, dtype=float)
    edges = np.unique(np.concatenate([[0.0, T], cuts[(cuts > 0) & (cuts < T)]]))
    # the trial partition: q^(6) from the error of the interpolant on intervals of T/64 at most
    counts = np.ceil(np.diff(edges) * TRIAL_INTERVALS / T - 1e-9).astype(int)
    segments = list(zip(edges[:-1], edges[1:], counts, strict=True))
    trial = np.append(np.concatenate([np.linspace(a, b, k + 1)[:-1] for a, b, k in segments]), T)
    error = interpolation_errors(states, trial)[0].max(axis=0)
    # e = h^6 max|q^(6)| / 46080 (6! 2^6) on a trial interval of length h: intervals of h (s / e)^(1/6)
    # keep within s = share x tolerance, so each trial interval needs (e / s)^(1/6) of them
    need = (error / (DESIGN_SHARE * tolerance)) ** (1 / 6)
    parts, at = [edges[:1]], 0
    for a, b, k in segments:
        parts += [_segment_waypoints(a, b, need[at : at + k]), [b]]
        at += k
    knots = np.concatenate(parts)
    # the check, and halving where it fails
    for _ in range(MAX_HALVINGS):
        err = interpolation_errors(states, knots)
        bad = (err[0].max(axis=0) > tolerance) & (np.diff(knots) > 2 * MIN_SPACING)
        if not bad.any():
            break
        knots = np.sort(np.concatenate([knots, 0.5 * (knots[:-1] + knots[1:])[bad]]))
    else:
        err = interpolation_errors(states, knots)
    return WaypointReport(
        tolerance=tolerance,
        times=knots,
        max_error=err.max(axis=-1),
        check_points=(knots.size - 1) * (CHECK_SPLIT - 1),
        breakpoints=int(edges.size - 2),
    )


# -- samples -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Samples:
    """A motion at a controller's rate, or at waypoints. Arrays are time-major: ``position[k, i]``
    is joint i at ``time[k]``; SI units (see :meth:`units`). ``rate_hz`` is None for waypoints,
    whose choice ``waypoints`` describes."""

    time: np.ndarray  # (N,) s
    position: np.ndarray  # (N, n)
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]  # "hinge" or "slide"
    rate_hz: float | None
    waypoints: WaypointReport | None = None

    @property
    def duration_s(self) -> float:
        return float(self.time[-1])

    def units(self) -> dict[str, list[str]]:
        """Per quantity, the unit of each joint's column."""
        return {q: [_UNITS[kind][q] for kind in self.joint_kinds] for q in QUANTITIES}

    def sampling(self) -> dict[str, Any]:
        """How the times were chosen (JSON-ready)."""
        if self.waypoints is not None:
            return self.waypoints.to_dict()
        t = self.time
        return {
            "kind": "uniform",
            "rate_hz": self.rate_hz,
            "count": int(t.size),
            "last_step_s": float(t[-1] - t[-2]) if t.size > 1 else 0.0,
        }


def _at_rest_ends(z: np.ndarray) -> np.ndarray:
    """``z`` (3, n, N) with the velocities and accelerations of its first and last sample that are
    round-off of zero (below :data:`ROUND_OFF_ZERO` of the quantity's largest value) set to 0."""
    z = z.copy()
    for k in (1, 2):
        ends = z[k][:, [0, -1]]
        ends[np.abs(ends) <= ROUND_OFF_ZERO * np.abs(z[k]).max()] = 0.0
        z[k][:, [0, -1]] = ends
    return z


def _samples(
    t: np.ndarray,
    z: np.ndarray,
    dynamics: Dynamics,
    robot: Robot,
    rate: float | None,
    report: WaypointReport | None = None,
) -> Samples:
    z = _at_rest_ends(np.asarray(z, dtype=float))
    tau = np.asarray(dynamics.torque(z[0], z[1], z[2]), dtype=float)
    return Samples(
        time=t,
        position=z[0].T.copy(),
        velocity=z[1].T.copy(),
        acceleration=z[2].T.copy(),
        effort=tau.T.copy(),
        joint_names=tuple(robot.joint_names),
        joint_kinds=tuple(robot.joint_kinds),
        rate_hz=None if rate is None else float(rate),
        waypoints=report,
    )


def sample_motion(states: States, dynamics: Dynamics, T: float, robot: Robot, rate: float = DEFAULT_RATE) -> Samples:
    """Sample a motion at ``rate``: ``states(t)`` gives ``(3, n, N)`` positions, velocities and
    accelerations; the efforts are ``dynamics.torque`` of them."""
    check_size(T, rate, robot.n)
    t = sample_times(T, rate)
    return _samples(t, states(t), dynamics, robot, rate)


def sample_waypoints(
    states: States,
    dynamics: Dynamics,
    T: float,
    robot: Robot,
    tolerance: float = DEFAULT_TOLERANCE,
    breakpoints: np.ndarray | None = None,
) -> Samples:
    """A motion at its waypoints (:func:`choose_waypoints`), efforts as :func:`sample_motion`."""
    report = choose_waypoints(states, T, tolerance, breakpoints)
    return _samples(report.times, states(report.times), dynamics, robot, None, report)


def program_breakpoints(result) -> np.ndarray | None:
    """The element edges (s) of a program's expansion (a family of local support), else None."""
    try:
        edges = result.spec.expansion().breakpoints()
    except (AttributeError, ValueError):
        return None
    return None if edges is None else np.asarray(edges, dtype=float) * result.T


def sample_program(result, robot: Robot, rate: float = DEFAULT_RATE) -> Samples:
    """A solved program (:class:`~pipeline.solvers.result.ProgramResult`) sampled at ``rate``:
    see :func:`sample_motion`."""
    return sample_motion(result.states, result.dynamics, result.T, robot, rate)


def program_waypoints(result, robot: Robot, tolerance: float = DEFAULT_TOLERANCE) -> Samples:
    """A solved program at its waypoints: see :func:`sample_waypoints`."""
    return sample_waypoints(result.states, result.dynamics, result.T, robot, tolerance, program_breakpoints(result))


def sample_for(result, robot: Robot, format: str, rate: float | None = None, tolerance: float | None = None) -> Samples:
    """What an export of ``format`` holds: waypoints within ``tolerance`` (default
    :data:`DEFAULT_TOLERANCE`) for ``joint-trajectory`` unless a ``rate`` is given, otherwise
    uniform samples at ``rate`` (default :data:`DEFAULT_RATE`)."""
    return sample_motion_for(
        result.states, result.dynamics, result.T, robot, format, rate, tolerance, program_breakpoints(result)
    )


def sample_motion_for(
    states: States,
    dynamics: Dynamics,
    T: float,
    robot: Robot,
    format: str,
    rate: float | None = None,
    tolerance: float | None = None,
    breakpoints: np.ndarray | None = None,
) -> Samples:
    """:func:`sample_for` of any motion (``states``: t -> (q, qd, qdd), torques from ``dynamics``;
    ``breakpoints``: times where it is not smooth, which become waypoints)."""
    if format == "joint-trajectory" and rate is None:
        tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
        return sample_waypoints(states, dynamics, T, robot, tol, breakpoints)
    if tolerance is not None:
        raise InputError(
            "tolerance: sets the waypoints of the joint-trajectory format without a rate; "
            + ("a rate gives uniform samples" if format == "joint-trajectory" else f"{format} has uniform samples")
        )
    return sample_motion(states, dynamics, T, robot, DEFAULT_RATE if rate is None else rate)


def export_program(
    result,
    robot: Robot,
    path: str | Path,
    format: str | None = None,
    rate: float | None = None,
    meta: dict[str, Any] | None = None,
    tolerance: float | None = None,
) -> Path:
    """Sample a solved program (:func:`sample_for`) and write it to ``path`` (atomically).

    Args:
        result: a :class:`~pipeline.solvers.result.ProgramResult` (``states``, ``dynamics``, ``T``).
        robot: the arm it moves (joint names and kinds, hence units).
        path: the file to write; its folder must exist or be creatable.
        format: one of :data:`FORMATS`; default from the suffix of ``path`` (``.csv``, ``.npz``,
            ``.json``).
        rate: samples per second (default 1000; ``joint-trajectory``: waypoints unless given).
        meta: JSON-serialisable description stored in the npz, json and joint-trajectory formats.
        tolerance: the position error (rad; m for slides) of the waypoints' quintic interpolation
            (``joint-trajectory`` without a rate; default :data:`DEFAULT_TOLERANCE`).

    Example::

        exp = pipeline.prepare("tasks/task_cd.toml")
        result = pipeline.solve(exp.spec, exp.dynamics)
        export_program(result, exp.robot, "task_cd_1khz.csv")
        export_program(result, exp.robot, "task_cd_ros.json", format="joint-trajectory")
    """
    fmt = resolve_format(path, format)
    value = result.objective_value  # NaN for a saved program (not re-evaluated): null in JSON
    info = {"objective": result.spec.objective, "objective_value": value if math.isfinite(value) else None}
    info |= {"status": result.status.value, "T": result.T}
    return write_samples(path, sample_for(result, robot, fmt, rate, tolerance), fmt, {**info, **(meta or {})})


def export_motion(
    states: States,
    dynamics: Dynamics,
    T: float,
    robot: Robot,
    path: str | Path,
    format: str | None = None,
    rate: float | None = None,
    meta: dict[str, Any] | None = None,
    tolerance: float | None = None,
) -> Path:
    """Any motion (``states``: t -> (q, qd, qdd), torques from ``dynamics``) written as
    :func:`export_program` writes a solved program: a retimed path, a standard motion."""
    fmt = resolve_format(path, format)
    samples = sample_motion_for(states, dynamics, T, robot, fmt, rate, tolerance)
    return write_samples(path, samples, fmt, {"T": T, **(meta or {})})


def resolve_format(path: str | Path | None, format: str | None) -> str:
    """The format asked for, or the one the file name's suffix implies."""
    if format is not None:
        if format not in FORMATS:
            raise InputError(f"unknown format {format!r}: expected one of {', '.join(FORMATS)}")
        return format
    if path is None:
        return "csv"
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"cannot tell the format from the file name {str(path)!r}: give one of {', '.join(FORMATS)}")
    return SUFFIXES[suffix]


def csv_header(samples: Samples) -> list[str]:
    u = samples.units()
    return ["time [s]"] + [f"{name}.{q} [{u[q][j]}]" for q in QUANTITIES for j, name in enumerate(samples.joint_names)]


def render(samples: Samples, format: str, meta: dict[str, Any] | None = None) -> bytes:
    """The bytes of an export in ``format``."""
    meta = {"pipeline_version": __version__, **(meta or {})}
    if format == "csv":
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(csv_header(samples))
        table = np.column_stack([samples.time, *(getattr(samples, q) for q in QUANTITIES)])
        writer.writerows(table.tolist())  # floats as repr: the shortest exact form
        return buffer.getvalue().encode("utf-8")
    if format == "npz":
        buffer = io.BytesIO()
        u = samples.units()
        arrays = {key: np.asarray(getattr(samples, key)) for key in ("time", *QUANTITIES)}
        arrays["joint_names"] = np.array(samples.joint_names, dtype=str)
        arrays |= {f"{q}_units": np.array(u[q], dtype=str) for q in QUANTITIES}
        arrays["meta"] = np.array(json.dumps(_header(samples, meta), sort_keys=True))
        np.savez(buffer, **arrays)
        return buffer.getvalue()
    if format == "json":
        body = _header(samples, meta) | {key: getattr(samples, key).tolist() for key in ("time", *QUANTITIES)}
        return (json.dumps(body, allow_nan=False) + "\n").encode("utf-8")
    if format == "joint-trajectory":
        info = {
            **meta,
            "joint_kinds": list(samples.joint_kinds),
            "units": {"time": "s", **samples.units()},
            "duration_s": samples.duration_s,
            "sampling": samples.sampling(),
        }
        return (json.dumps(joint_trajectory(samples) | {"meta": info}, allow_nan=False) + "\n").encode("utf-8")
    raise InputError(f"unknown format {format!r}: expected one of {', '.join(FORMATS)}")


def write_samples(
    path: str | Path, samples: Samples, format: str | None = None, meta: dict[str, Any] | None = None
) -> Path:
    """Write sampled motion (from :func:`sample_motion`) to ``path`` atomically; ``format`` as
    :func:`export_program`."""
    data = render(samples, resolve_format(path, format), meta)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def joint_trajectory(samples: Samples) -> dict[str, Any]:
    """The motion as a ROS ``trajectory_msgs/JointTrajectory`` message in JSON form."""
    ns = np.rint(samples.time * 1e9).astype(np.int64).tolist()
    rows = [getattr(samples, q).tolist() for q in QUANTITIES]
    points = [
        {
            "positions": p,
            "velocities": v,
            "accelerations": a,
            "effort": e,
            "time_from_start": {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000},
        }
        for t, p, v, a, e in zip(ns, *rows, strict=True)
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(samples.joint_names),
        "points": points,
    }


def _header(samples: Samples, meta: dict[str, Any]) -> dict[str, Any]:
    t = samples.time
    return {
        "format": "pipeline-trajectory/1",
        "joint_names": list(samples.joint_names),
        "joint_kinds": list(samples.joint_kinds),
        "units": {"time": "s", **samples.units()},
        "rate_hz": samples.rate_hz,
        "duration_s": samples.duration_s,
        "samples": int(t.size),
        "last_step_s": float(t[-1] - t[-2]) if t.size > 1 else 0.0,
        "sampling": samples.sampling(),
        "meta": meta,
    }
