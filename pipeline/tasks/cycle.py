"""A work cycle: the arm through several stations, stopping at each, with a payload on the legs
that carry one.

A task file lists its stations as ``[[stations]]`` tables (``q``, task units as ``[boundary]``;
``dwell``, seconds held there before the next leg leaves, default 0) in the order the arm
visits them (to close the cycle, list the first again last), and optionally one ``[[legs]]``
table per leg (``T``, its traveling time, default ``[program] T``; ``payload``, a table as
``[payload]``, carried on that leg only, default the task's ``[payload]`` or none).

Every leg starts and ends at rest, so the legs are independent programs: the cycle's optimum is
each leg's optimum (the task's objective and settings, each leg on the model with its own
payload), its objective the sum of the legs', its cycle time the legs' times and the dwells.
A leg is an :class:`~pipeline.tasks.experiment.Experiment` like any task's, so it solves,
collocates, exports and replays as one. Passing a station without stopping (a velocity there,
the legs then one program) is not built.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pipeline.errors import InputError
from pipeline.model.payload import Payload, payload_from
from pipeline.tasks.experiment import Experiment, prepare
from pipeline.tasks.schema import Task, _check, load_task

STATION_KEYS = ("q", "dwell")
LEG_KEYS = ("T", "payload")
PAYLOAD_KEYS = ("mass", "com", "inertia")


@dataclass(frozen=True)
class Station:
    q: tuple[float, ...]  # task units
    dwell: float = 0.0  # s held here before the next leg leaves


@dataclass(frozen=True)
class Leg:
    index: int  # 1-based
    T: float
    payload: Payload | None
    experiment: Experiment  # the leg's program (stations index-1 -> index, at rest)


@dataclass(frozen=True)
class Cycle:
    task: Task
    stations: tuple[Station, ...]
    legs: tuple[Leg, ...]

    @property
    def dwell(self) -> float:
        return float(sum(s.dwell for s in self.stations))


def _table(where: str, value: Any, keys: tuple[str, ...]) -> dict:
    if not isinstance(value, dict):
        raise InputError(f"{where}: expected a table")
    unknown = [k for k in value if k not in keys]
    if unknown:
        raise InputError(f"{where} {unknown[0]}: unknown key (expected one of {', '.join(keys)})")
    return value


def _payload(where: str, value: Any) -> Payload:
    t = _table(where, value, PAYLOAD_KEYS)
    if "mass" not in t:
        raise InputError(f"{where} mass: missing key (kg)")
    mass = _check(f"{where} mass", "posnumber", t["mass"])
    com = _check(f"{where} com", "numlist", t["com"]) if "com" in t else None
    inertia = _check(f"{where} inertia", "numlist", t["inertia"]) if "inertia" in t else None
    return payload_from(mass, com, inertia, where)


def read_cycle(path: str | Path) -> tuple[Task, tuple[Station, ...], list[dict]]:
    """The task (its first leg's boundary), its stations and its legs' settings, checked.

    Raises:
        InputError: one line naming the table and key: fewer than two stations, a station of the
            wrong length, a negative dwell, two successive stations alike (a leg that goes
            nowhere), legs that do not match the stations, a leg's T or payload.
    """
    path = Path(path)
    task = load_task(path)
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    if "stations" not in raw:
        raise InputError(f"{path}: [[stations]]: missing (a cycle lists its stations; this task has a [boundary])")
    n = len(task.q0)
    stations = []
    for i, s in enumerate(raw["stations"], 1):
        where = f"{path}: [[stations]] {i}:"
        s = _table(where.rstrip(":"), s, STATION_KEYS)
        if "q" not in s:
            raise InputError(f"{where} q: missing key (the station's configuration)")
        q = _check(f"{where} q", "numlist", s["q"])
        if len(q) != n:
            raise InputError(f"{where} q: expected {n} values (as the first station), got {len(q)}")
        dwell = _check(f"{where} dwell", "nonnegnumber", s["dwell"]) if "dwell" in s else 0.0
        stations.append(Station(q, dwell))
    for i in range(1, len(stations)):
        if stations[i].q == stations[i - 1].q:
            raise InputError(
                f"{path}: [[stations]] {i + 1}: q: the same configuration as station {i}: the leg between them "
                "goes nowhere"
            )
    legs_raw = raw.get("legs", [{}] * (len(stations) - 1))
    if not isinstance(legs_raw, list) or len(legs_raw) != len(stations) - 1:
        count = len(legs_raw) if isinstance(legs_raw, list) else "not a list"
        raise InputError(
            f"{path}: [[legs]]: expected {len(stations) - 1} legs (one per pair of successive stations), got {count}"
        )
    legs = []
    for i, leg in enumerate(legs_raw, 1):
        where = f"{path}: [[legs]] {i}:"
        leg = _table(where.rstrip(":"), leg, LEG_KEYS)
        T = _check(f"{where} T", "posnumber", leg["T"]) if "T" in leg else task.program.T
        payload = _payload(f"{where} payload", leg["payload"]) if "payload" in leg else task.payload
        legs.append({"T": T, "payload": payload})
    return task, tuple(stations), legs


def prepare_cycle(path: str | Path) -> Cycle:
    """Every leg of a cycle as a prepared experiment (one model per payload, shared by the legs
    that carry the same).

    Raises:
        InputError: as :func:`read_cycle`, or as :func:`~pipeline.tasks.experiment.prepare` for a leg.
    """
    task, stations, settings = read_cycle(path)
    zeros = (0.0,) * len(task.q0)
    robots: dict[Payload | None, Any] = {}
    legs = []
    for i, leg in enumerate(settings, 1):
        a, b = stations[i - 1], stations[i]
        program = replace(task.program, T=leg["T"])
        leg_task = replace(
            task,
            q0=a.q,
            qT=b.q,
            qd0=zeros,
            qdT=zeros,
            qdd0=zeros,
            qddT=zeros,
            payload=leg["payload"],
            program=program,
            cycle=False,
        )
        try:
            exp = prepare(leg_task, robots.get(leg["payload"]))
        except InputError as exc:
            raise InputError(f"[[legs]] {i} (stations {i} -> {i + 1}): {exc}") from None
        robots.setdefault(leg["payload"], exp.robot)
        legs.append(Leg(i, leg["T"], leg["payload"], exp))
    return Cycle(task, stations, tuple(legs))
