"""Task files (TOML): an arm, two workstations, boundary conditions and a motion program.

``load_task(path)`` parses and validates a file into a frozen :class:`Task`; every error is an
:class:`~pipeline.errors.InputError` whose one-line message names the file, the key and what is
wrong. Checks that need the model (the number of joints, hinge or slide units) are made by
:func:`pipeline.tasks.experiment.prepare`. No MuJoCo and no solver here.

The keys are documented in README.md ("Task files"); :data:`SCHEMA` is their machine form.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.errors import InputError, one_line, quote
from pipeline.model.payload import Payload, payload_from
from pipeline.motion.laws import DEFAULT_LAW, LAWS
from pipeline.problem.actuators import check_table
from pipeline.problem.objectives import OBJECTIVES
from pipeline.problem.spec import AUTO_TERMS_SECONDS, DEFAULT_BASE, DEFAULT_TERMS, HESSIANS, QUADRATURES, T_LIMIT
from pipeline.ritz.expansion import BASES, FAMILIES, RECOMMENDED_FAMILY, family_of
from pipeline.tasks.obstacles import cell_from
from pipeline.util import budget
from pipeline.util.packages import resolve_model_reference

DEFAULT_DYNAMICS = "rnea"  # pipeline.model.dynamics.DEFAULT_DYNAMICS (no MuJoCo import here)
CONTROLLERS = ("feedforward", "computed-torque")
INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast", "model")  # "model": the model's own


@dataclass(frozen=True)
class ProgramSettings:
    """The ``[program]`` table: how the motion program is expanded and optimised."""

    T: float
    free_T: bool = False
    T_starts: tuple[float, ...] = ()
    T_min: float = 0.0
    T_max: float | None = None
    base: str = DEFAULT_BASE
    terms: str = RECOMMENDED_FAMILY
    n_terms: int | str = DEFAULT_TERMS  # or "auto"
    objective: str = "effort"
    quadrature: str = "gauss-legendre"
    nodes: int = 0  # 0: automatic (see pipeline.solvers.ritz.auto_nodes)
    romberg_rtol: float = 1e-3
    peak_nodes: int = 101
    hessian: str = "auto"
    terms_seconds: float = AUTO_TERMS_SECONDS  # n_terms = "auto": the time the doubling may take


@dataclass(frozen=True)
class SimulationSettings:
    """The ``[simulation]`` table: defaults of the simulate command (None: the simulator's)."""

    controller: str | None = None
    dt: float | None = None  # s
    kp: float | None = None  # 1/s^2
    kd: float | None = None  # 1/s
    integrator: str | None = None  # "rk4", "euler", "implicit", "implicitfast", "model"; None: chosen from the model
    tolerance: float | None = None  # rad (m): tracking and end error beyond which the replay fails
    time_limit: float | None = None  # s: a replay predicted to take longer stops


@dataclass(frozen=True)
class StandardSettings:
    """The ``[standard]`` table: defaults of the standard command."""

    law: str = DEFAULT_LAW
    T: float | None = None  # s; default: [program] T
    T_sweep: tuple[float, ...] = ()


@dataclass(frozen=True)
class Task:
    """A validated task file. Boundary values are in task units: degrees (and degrees per
    second) for hinge joints, metres (and metres per second) for slide joints."""

    path: Path
    name: str
    model: Path
    dynamics: str
    q0: tuple[float, ...]
    qT: tuple[float, ...]
    qd0: tuple[float, ...]
    qdT: tuple[float, ...]
    program: ProgramSettings
    joints: tuple[str, ...] | None = None
    qdd0: tuple[float, ...] | None = None  # boundary accelerations (deg/s^2; m/s^2): zero by default
    qddT: tuple[float, ...] | None = None
    end_effector: str | None = None
    end_effector_offset: tuple[float, ...] | None = None
    frozen: dict[str, float] = field(default_factory=dict)  # joint -> value, task units
    limits: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)  # kind -> joint -> (lo, hi)
    enforce_limits: bool = True  # False: the limits are reported, not imposed
    limits_file: Path | None = None  # MoveIt's joint_limits.yaml ([limits] file), under the task's entries
    actuators: dict[str, dict[str, Any]] = field(default_factory=dict)  # joint -> drive fields
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    standard: StandardSettings = field(default_factory=StandardSettings)
    payload: Payload | None = None  # carried at the end effector for the whole motion
    cycle: bool = False  # the file lists [[stations]]: `cycle` runs it (this task: its first leg)
    obstacles: tuple = ()  # pipeline.model.obstacles.Obstacle, kept clear of by `clearance` (m)
    clearance: float = 0.0
    cartesian: tuple = ()  # pipeline.model.cartesian.CartesianBound on the end effector
    via: tuple = ()  # (fraction of T, q in task units): a cycle's stations passed without stopping

    def where(self, table: str | None, key: str) -> str:
        """How errors name a key of this file: ``path: [table] key``."""
        return f"{self.path}: {'[' + table + '] ' if table else ''}{key}"


# checked by the model, layout, cycle, obstacles
FREE_TABLES = ("frozen", "limits", "actuators", "layout", "stations", "legs", "obstacles", "clearance", "cartesian")
LIMIT_KINDS = ("position", "velocity", "acceleration", "torque", "jerk")
LIMIT_UNITS = "degrees, deg/s, deg/s^2, deg/s^3 for hinges; m, m/s, m/s^2, m/s^3 for slides; N m or N for torques"

# key -> (kind, required). Kinds: str, bool, number, posnumber, int, numlist, posnumlist, strlist
SCHEMA: dict[str | None, dict[str, tuple[str, bool]]] = {
    None: {
        "name": ("str", False),
        "model": ("str", True),
        "dynamics": ("str", False),
        "joints": ("strlist", False),
        "end_effector": ("str", False),
        "end_effector_offset": ("numlist", False),
    },
    "boundary": {
        "q0": ("numlist", True),
        "qT": ("numlist", True),
        "qd0": ("numlist", False),
        "qdT": ("numlist", False),
        "qdd0": ("numlist", False),
        "qddT": ("numlist", False),
    },
    "program": {
        "T": ("posnumber", True),
        "free_T": ("bool", False),
        "T_starts": ("posnumlist", False),
        "T_min": ("nonnegnumber", False),
        "T_max": ("posnumber", False),
        "base": ("str", False),
        "terms": ("str", False),
        "n_terms": ("terms", False),
        "objective": ("str", False),
        "quadrature": ("str", False),
        "nodes": ("posint", False),
        "romberg_rtol": ("posnumber", False),
        "peak_nodes": ("posint", False),
        "hessian": ("str", False),
        "terms_seconds": ("posnumber", False),
    },
    "simulation": {
        "controller": ("str", False),
        "dt": ("posnumber", False),
        "kp": ("posnumber", False),
        "kd": ("posnumber", False),
        "integrator": ("str", False),
        "tolerance": ("posnumber", False),
        "time_limit": ("posnumber", False),
    },
    # [payload] mass is required where the table is given (load_task)
    "payload": {"mass": ("posnumber", False), "com": ("numlist", False), "inertia": ("numlist", False)},
    "standard": {"law": ("str", False), "T": ("posnumber", False), "T_sweep": ("posnumlist", False)},
}
CHOICES = {
    ("simulation", "controller"): CONTROLLERS,
    ("simulation", "integrator"): INTEGRATORS,
    ("standard", "law"): tuple(LAWS),
    ("program", "base"): BASES,
    ("program", "terms"): tuple(FAMILIES),
    ("program", "objective"): tuple(OBJECTIVES),
    ("program", "quadrature"): QUADRATURES,
    ("program", "hessian"): HESSIANS,
}


T_FLOOR = 1e-6  # s: the shortest traveling time a task may ask for (no arm moves in less)


def _as_float(v: Any) -> float | None:
    """``v`` as a float, or None where it is not a number or does not fit one (OverflowError)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    try:
        return float(v)
    except OverflowError:
        return None


def _is_number(v: Any) -> bool:
    """A finite number that fits a float."""
    x = _as_float(v)
    return x is not None and math.isfinite(x)


def _describe(v: Any) -> str:
    """How a message names a value: an integer beyond float range by its size, not its digits."""
    if isinstance(v, int) and not isinstance(v, bool) and _as_float(v) is None:
        digits = len(str(abs(v))) if abs(v) < 10**4000 else "over 4000"
        return f"an integer of {digits} digits, beyond a float's range (1.8e308)"
    return quote(v)


def _check(where: str, kind: str, v: Any) -> Any:
    def bad(expected: str) -> InputError:
        return InputError(f"{where}: expected {expected}, got {_describe(v)}")

    if kind == "str":
        if not isinstance(v, str) or not v:
            raise bad("a non-empty string")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise bad("true or false")
        return v
    if kind in ("number", "posnumber", "nonnegnumber"):
        if not _is_number(v):
            raise bad("a number")
        if kind == "posnumber" and not v > 0:
            raise InputError(f"{where}: must be > 0, got {v!r}")
        if kind == "nonnegnumber" and not v >= 0:
            raise InputError(f"{where}: must be >= 0, got {v!r}")
        return float(v)
    if kind == "terms":  # a count, or "auto" (the solver picks it)
        if v == "auto":
            return v
        if not isinstance(v, int) or isinstance(v, bool) or v < 0 or _as_float(v) is None:
            raise bad('an integer >= 0 or "auto"')
        return v
    if kind in ("posint", "nonnegint"):
        if not isinstance(v, int) or isinstance(v, bool):
            raise bad("an integer")
        if _as_float(v) is None:
            raise bad("an integer within a float's range")
        if kind == "posint" and v < 1:
            raise InputError(f"{where}: must be >= 1, got {v!r}")
        if kind == "nonnegint" and v < 0:
            raise InputError(f"{where}: must be >= 0, got {v!r}")
        return v
    if kind in ("numlist", "posnumlist"):
        if not isinstance(v, list) or not v:
            raise bad("a non-empty list of numbers")
        for item in v:
            if not _is_number(item):
                raise InputError(f"{where}: expected numbers, got {_describe(item)} in {quote(v)}")
            if kind == "posnumlist" and not item > 0:
                raise InputError(f"{where}: every value must be > 0, got {item!r}")
        return tuple(float(item) for item in v)
    if kind == "strlist":
        if not isinstance(v, list) or not v or not all(isinstance(s, str) and s for s in v):
            raise bad("a non-empty list of strings")
        return tuple(v)
    raise AssertionError(kind)


def load_task(path: str | Path) -> Task:
    """Read and validate a task file.

    Raises:
        InputError: one line naming the file, the key and what is wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: task file does not exist")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    except ValueError as exc:  # tomllib's own: an integer of more than 4300 digits
        raise InputError(f"{path}: not a readable TOML file: {one_line(exc)}") from None

    if "stations" in raw:  # a cycle: its first leg stands for the task ([boundary] beside it refused)
        raw = {**raw, "boundary": _first_leg(path, raw["stations"], "boundary" in raw)}
    values: dict[str | None, dict[str, Any]] = {}
    for table, keys in SCHEMA.items():
        src = raw if table is None else raw.get(table, {})
        if table is not None and not isinstance(src, dict):
            raise InputError(f"{path}: [{table}] must be a table")
        if table is None:
            unknown = [k for k in src if k not in keys and k not in SCHEMA and k not in FREE_TABLES]
        else:
            unknown = [k for k in src if k not in keys]
        if unknown:
            where = f"[{table}] " if table else ""
            raise InputError(f"{path}: {where}{one_line(unknown[0])}: unknown key (expected one of {', '.join(keys)})")
        if table is None:
            # a cycle ([[stations]]) has its stations instead: its first leg stands for the task
            needed = ("program",) if "stations" in raw else ("boundary", "program")
            missing_tables = [t for t in needed if t not in raw]
            if missing_tables:
                raise InputError(f"{path}: [{missing_tables[0]}]: missing table")
        got: dict[str, Any] = {}
        for key, (kind, required) in keys.items():
            where = f"{path}: {'[' + table + '] ' if table else ''}{key}"
            if key not in src:
                if required:
                    raise InputError(f"{where}: missing key")
                continue
            got[key] = _check(where, kind, src[key])
            choices = CHOICES.get((table, key))
            if choices and got[key] not in choices:
                raise InputError(f"{where}: unknown value {got[key]!r} (expected one of {', '.join(choices)})")
        values[table] = got

    top, bnd, prog = values[None], values["boundary"], values["program"]
    model = resolve_model_reference(top["model"], path.parent, f"{path}: model")
    if not model.is_file():
        raise InputError(f"{path}: model: file {top['model']!r} does not exist (looked for {model})")

    n = len(bnd["q0"])
    for key in ("qT", "qd0", "qdT", "qdd0", "qddT"):
        if key in bnd and len(bnd[key]) != n:
            raise InputError(f"{path}: [boundary] {key}: expected {n} values (as q0), got {len(bnd[key])}")
    zeros = (0.0,) * n
    joints = top.get("joints")
    if joints is not None and len(joints) != n:
        raise InputError(f"{path}: joints: expected {n} names (as [boundary] q0), got {len(joints)}")
    frozen = raw.get("frozen", {})
    if not isinstance(frozen, dict):
        raise InputError(f"{path}: [frozen] must be a table of joint = value (degrees; metres for slides)")
    for key, value in frozen.items():
        if not _is_number(value):
            raise InputError(
                f"{path}: [frozen] {quote(key)}: expected a number (degrees; metres for slides), got {_describe(value)}"
            )
    if frozen and joints is None:
        raise InputError(f"{path}: [frozen] needs joints = [...]: the joints to optimise (the others are frozen)")
    limits, enforce, limits_file = _limits_table(path, raw.get("limits", {}))
    _check_actuator_numbers(path, raw.get("actuators", {}))
    actuators = check_table(str(path), raw.get("actuators", {}))
    offset = top.get("end_effector_offset")
    if offset is not None and len(offset) != 3:
        raise InputError(f"{path}: end_effector_offset: expected 3 numbers (x, y, z in metres), got {len(offset)}")

    payload = None
    if "payload" in raw:
        given = values["payload"]
        if "mass" not in given:
            raise InputError(f"{path}: [payload] mass: missing key (kg)")
        payload = payload_from(given["mass"], given.get("com"), given.get("inertia"), f"{path}: [payload]")

    if prog.get("objective") == "time":
        # the least time is what it minimises: T is free by itself (its T the start)
        if prog.get("free_T") is False:
            raise InputError(f"{path}: [program] free_T: objective time minimises T, which free_T = false fixes")
        prog["free_T"] = True
    settings = ProgramSettings(**{k: v for k, v in prog.items()})
    cell = cell_from(path, raw)  # [[obstacles]], [clearance], [[cartesian]]
    task = Task(
        path=path,
        name=top.get("name", path.stem),
        model=model,
        dynamics=top.get("dynamics", DEFAULT_DYNAMICS),
        q0=bnd["q0"],
        qT=bnd["qT"],
        qd0=bnd.get("qd0", zeros),
        qdT=bnd.get("qdT", zeros),
        qdd0=bnd.get("qdd0", zeros),
        qddT=bnd.get("qddT", zeros),
        program=settings,
        joints=joints,
        end_effector=top.get("end_effector"),
        end_effector_offset=offset,
        frozen={str(k): float(v) for k, v in frozen.items()},
        limits=limits,
        enforce_limits=enforce,
        limits_file=limits_file,
        actuators=actuators,
        simulation=SimulationSettings(**values["simulation"]),
        standard=StandardSettings(**values["standard"]),
        payload=payload,
        cycle="stations" in raw,
        **cell,
    )
    validate_program(task)
    return task


def _first_leg(path: Path, stations: Any, boundary: bool) -> dict[str, Any]:
    """A cycle's first leg as [boundary] (the cycle: :mod:`pipeline.tasks.cycle`)."""
    if boundary or not isinstance(stations, list) or len(stations) < 2 or not all("q" in s for s in stations[:2]):
        why = "stations are its boundary; give one" if boundary else "needs two stations or more, each q = [...]"
        raise InputError(f"{path}: {'[boundary] and ' * boundary}[[stations]]: a cycle's {why}")
    return {"q0": stations[0]["q"], "qT": stations[1]["q"]}


def _check_actuator_numbers(path: Path, table: Any) -> None:
    """An integer beyond a float's range in ``[actuators]``, refused before
    :func:`~pipeline.problem.actuators.check_table` converts it."""
    if not isinstance(table, dict):
        return
    for joint, row in table.items():
        for key, value in row.items() if isinstance(row, dict) else ():
            if isinstance(value, int) and not isinstance(value, bool) and _as_float(value) is None:
                raise InputError(
                    f"{path}: [actuators] {one_line(joint)}.{one_line(key)}: "
                    f"expected a finite number, got {_describe(value)}"
                )


def _limits_table(path: Path, table: Any) -> tuple[dict[str, dict[str, tuple[float, float]]], bool, Path | None]:
    """The ``[limits]`` table: ``enforce``, ``file`` (MoveIt's ``joint_limits.yaml``, relative to
    the task file; read by :func:`pipeline.tasks.limits_file.read`) and, per kind, ``joint =
    limit`` (symmetric, > 0) or ``joint = [lo, hi]`` (lo < hi; ``inf`` for none), in task units.
    Joint names are checked against the model by :func:`pipeline.tasks.experiment.prepare`."""
    if not isinstance(table, dict):
        raise InputError(f"{path}: [limits] must be a table")
    out: dict[str, dict[str, tuple[float, float]]] = {}
    enforce = True
    limits_file = None
    for key, value in table.items():
        where = f"{path}: [limits] {quote(key)}"
        if key == "enforce":
            if not isinstance(value, bool):
                raise InputError(f"{where}: expected true or false, got {quote(value)}")
            enforce = value
            continue
        if key == "file":
            if not isinstance(value, str) or not value.strip():
                raise InputError(f"{where}: expected the path of a MoveIt joint_limits.yaml, got {quote(value)}")
            limits_file = (path.parent / value).resolve() if not Path(value).is_absolute() else Path(value)
            continue
        if key not in LIMIT_KINDS:
            raise InputError(f"{where}: unknown key (expected one of enforce, file, {', '.join(LIMIT_KINDS)})")
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected a table of joint = limit ({LIMIT_UNITS})")
        rows = {}
        for joint, bound in value.items():
            w = f"{path}: [limits] {key}.{quote(joint)}"
            if isinstance(bound, int) and not isinstance(bound, bool) and _as_float(bound) is None:
                raise InputError(f"{w}: expected a number, got {_describe(bound)}")
            if isinstance(bound, list) and any(
                isinstance(b, int) and not isinstance(b, bool) and _as_float(b) is None for b in bound
            ):
                big = next(b for b in bound if isinstance(b, int) and _as_float(b) is None)
                raise InputError(f"{w}: expected numbers, got {_describe(big)}")
            if _is_number(bound) or (isinstance(bound, float) and math.isinf(bound)):
                if key == "position":
                    raise InputError(f"{w}: a position limit is a range [lo, hi], got {quote(bound)}")
                if not bound > 0:
                    raise InputError(f"{w}: must be > 0, got {quote(bound)}")
                rows[str(joint)] = (-float(bound), float(bound))
            elif (
                isinstance(bound, list)
                and len(bound) == 2
                and all(isinstance(b, int | float) and not isinstance(b, bool) and not math.isnan(b) for b in bound)
            ):
                lo, hi = float(bound[0]), float(bound[1])
                if not lo < hi:
                    raise InputError(f"{w}: expected [lo, hi] with lo < hi, got {quote(bound)}")
                rows[str(joint)] = (lo, hi)
            else:
                raise InputError(f"{w}: expected a positive number or [lo, hi] ({LIMIT_UNITS}), got {quote(bound)}")
        out[key] = rows
    return out, enforce, limits_file


def validate_program(task: Task) -> None:
    """Checks across keys of a task (also re-run after command-line overrides)."""
    p = task.program
    if p.base == "half-cosine" and (any(task.qd0) or any(task.qdT)):
        which = "qd0" if any(task.qd0) else "qdT"
        raise InputError(
            f'{task.where("program", "base")}: "half-cosine" has zero velocity at both ends, '
            f'but [boundary] {which} = {list(getattr(task, which))}; use base = "quintic" or "cubic"'
        )
    given = [k for k in ("qdd0", "qddT") if any(getattr(task, k) or ())]
    if given and p.base != "quintic":
        raise InputError(
            f'{task.where("boundary", given[0])}: base "{p.base}" meets positions and velocities only; '
            'boundary accelerations need base = "quintic"'
        )
    try:
        family_of(p.terms, p.base)
    except InputError as exc:
        raise InputError(f"{task.where('program', 'terms')}: {exc}") from None
    for key in ("T", "T_max"):
        value = getattr(p, key)
        if value is not None and value > T_LIMIT:
            raise InputError(f"{task.where('program', key)}: at most {T_LIMIT:g} s, got {value:g}")
    for T0 in p.T_starts or ():
        if T0 > T_LIMIT:
            raise InputError(f"{task.where('program', 'T_starts')}: at most {T_LIMIT:g} s, got {T0:g}")
    if p.T_max is not None and p.T_max <= p.T_min:
        raise InputError(f"{task.where('program', 'T_max')}: must be > T_min = {p.T_min}, got {p.T_max}")
    if p.free_T:
        for T0 in p.T_starts or (p.T,):
            if not (p.T_min < T0 and (p.T_max is None or p.T_max > T0)):
                raise InputError(
                    f"{task.where('program', 'T_starts')}: starting time {T0} s is outside "
                    f"T_min < T < T_max ({p.T_min}, {p.T_max})"
                )
    if p.objective == "peak" and p.peak_nodes < 2:
        raise InputError(f"{task.where('program', 'peak_nodes')}: must be >= 2, got {p.peak_nodes}")
    _check_times(task)
    _check_sizes(task)


# the largest rate a motion may reach, in task units per second^k: its square (the effort's
# integrand) must stay a float
RATE_MAX = 1e150


def _check_times(task: Task) -> None:
    """Every traveling time at least :data:`T_FLOOR`, and none that makes a rate of the motion
    (velocity, acceleration, jerk of the base from the boundary values) overflow."""
    p, s = task.program, task.standard
    times = [("program", "T", p.T), ("program", "T_max", p.T_max), ("standard", "T", s.T)]
    times += [("program", "T_starts", T0) for T0 in p.T_starts or ()]
    times += [("standard", "T_sweep", T0) for T0 in s.T_sweep or ()]
    if p.T_min:
        times.append(("program", "T_min", p.T_min))
    for table, key, T in times:
        if T is not None and T < T_FLOOR:
            raise InputError(
                f"{task.where(table, key)}: at least {T_FLOOR:g} s (no arm moves between two configurations "
                f"faster), got {T:g}"
            )
    dq = max((abs(b - a) for a, b in zip(task.q0, task.qT, strict=False)), default=0.0)
    qd = max((abs(v) for v in task.qd0 + task.qdT), default=0.0)
    qdd = max((abs(v) for v in (task.qdd0 or ()) + (task.qddT or ())), default=0.0)
    T = min(T for table, key, T in times if T is not None and table == "program" and key in ("T", "T_starts"))
    for what, rate in (
        ("position change", dq / T**3),  # float division: inf where it overflows, never an exception
        ("boundary velocity", qd / T**2),
        ("boundary acceleration", qdd / T),
    ):
        if not (math.isfinite(rate) and rate <= RATE_MAX):
            raise InputError(
                f"{task.where('program', 'T')}: with T = {T:g} s the {what} gives a jerk of "
                f"{rate:.3g} (task units per s^3), beyond {RATE_MAX:g}: the motion's rates would overflow"
            )


def _check_sizes(task: Task) -> None:
    """The sizes the task's numbers imply (quadrature nodes, the peak and constraint grid) through
    the memory and work budget (:mod:`pipeline.util.budget`) before any model is loaded."""
    p = task.program
    joints = len(task.q0)
    terms = p.n_terms if isinstance(p.n_terms, int) else family_of(p.terms, p.base).first_terms
    needs = []
    if p.peak_nodes > ProgramSettings.peak_nodes:  # the default grid the solver's own estimate counts
        needs.append(
            budget.peak_grid(joints, terms, p.peak_nodes, f"{task.where('program', 'peak_nodes')} = {p.peak_nodes}")
        )
    if p.nodes:
        where = f"{task.where('program', 'nodes')}" + (f" = {p.nodes}" if p.nodes < 10**12 else "")
        budget.check_rule(p.nodes, where)
        needs.append(budget.ritz(joints, terms, p.nodes, where))
    if needs:
        budget.check(*needs)


def with_overrides(task: Task, **changes: Any) -> Task:
    """A copy of ``task`` with ``[program]`` values replaced (None means keep), re-validated.

    Values come from the command line, so errors name the flag.
    """
    clean = {k: v for k, v in changes.items() if v is not None}
    for key, value in clean.items():
        flag = "--" + key.replace("_", "-")
        if key in ("T", "T_max", "romberg_rtol", "terms_seconds") and not (_is_number(value) and value > 0):
            raise InputError(f"{flag}: must be a positive number, got {value}")
        if key == "n_terms" and value != "auto" and value < 0:
            raise InputError(f"{flag}: must be >= 0 or auto, got {value}")
        if key == "T_starts":
            for T0 in value:
                if not (_is_number(T0) and T0 > 0):
                    raise InputError(f"{flag}: every starting time must be > 0, got {T0}")
            clean[key] = tuple(float(x) for x in value)
        if key == "nodes" and value < 1:
            raise InputError(f"{flag}: must be >= 1, got {value}")
        if key == "nodes":
            budget.check_rule(value, f"{flag} {value}" if value < 10**12 else flag)
        if key in ("T", "T_max") and value < T_FLOOR:
            raise InputError(
                f"{flag}: at least {T_FLOOR:g} s (no arm moves between two configurations faster), got {value:g}"
            )
        if key == "T_starts" and any(T0 < T_FLOOR for T0 in value):
            raise InputError(f"{flag}: every starting time at least {T_FLOOR:g} s, got {min(value):g}")
        if ("program", key) in CHOICES:
            choices = CHOICES[("program", key)]
            if value not in choices:
                raise InputError(f"{flag}: unknown value {value!r} (expected one of {', '.join(choices)})")
    top = {k: clean.pop(k) for k in ("dynamics",) if k in clean}
    if clean.get("objective", task.program.objective) == "time":
        # --objective time frees T by itself (a --T is then its start); --free-T is not needed
        if "objective" in clean and "free_T" in clean and not clean["free_T"] and "T" not in clean:
            raise InputError("--objective time: it minimises T, so T cannot be fixed")
        clean["free_T"] = True
    new = replace(task, program=replace(task.program, **clean), **top)
    validate_program(new)
    return new
