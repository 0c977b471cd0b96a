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
collocates, exports and replays as one. A station may be passed without stopping
(``stop = false``): the legs either side are then one motion through it
(:mod:`pipeline.ritz.via`), at the time the legs' T give it (their shares of the motion's
time; a least time scales the motion, shares kept), its velocity and acceleration free and
continuous.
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

STATION_KEYS = ("q", "dwell", "stop")
LEG_KEYS = ("T", "payload")
PAYLOAD_KEYS = ("mass", "com", "inertia")


@dataclass(frozen=True)
class Station:
    q: tuple[float, ...]  # task units
    dwell: float = 0.0  # s held here before the next leg leaves
    stop: bool = True  # False: passed through without stopping (the legs either side one motion)


@dataclass(frozen=True)
class Leg:
    """One motion of the cycle, from rest to rest: a leg, or the legs joined by stations it
    passes through (``spans``, their 1-based numbers)."""

    index: int  # 1-based: its first leg's
    T: float
    payload: Payload | None
    experiment: Experiment  # its program (station index - 1 to the station after its last leg)
    spans: tuple[int, ...] = ()

    def passed(self, T: float, t0: float = 0.0) -> list[dict]:
        """The stations it passes (1-based numbers) and when, for a motion of duration ``T``
        starting at ``t0``."""
        via = self.experiment.task.via
        return [{"station": i + 1, "t": t0 + f * T} for i, (f, _q) in zip(self.spans[:-1], via, strict=True)]

    @property
    def name(self) -> str:
        legs = self.spans or (self.index,)
        if len(legs) == 1:
            return f"leg {legs[0]}"
        through = ", ".join(str(i + 1) for i in legs[:-1])
        return f"legs {legs[0]}-{legs[-1]} (through station{'s' * (len(legs) > 2)} {through})"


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
        stop = _check(f"{where} stop", "bool", s["stop"]) if "stop" in s else True
        if not stop and i in (1, len(raw["stations"])):
            raise InputError(f"{where} stop: a cycle starts and ends at rest; only a station between may be passed")
        if not stop and dwell:
            raise InputError(f"{where} dwell: a station passed without stopping has no dwell")
        stations.append(Station(q, dwell, stop))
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
    for i, st in enumerate(stations[1:-1], 2):
        if not st.stop and legs[i - 2]["payload"] != legs[i - 1]["payload"]:
            raise InputError(
                f"{path}: [[stations]] {i}: stop: the payload changes there (legs {i - 1} and {i}): "
                "a part is picked or placed at rest"
            )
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
    for spans in _motions(stations):
        first, last = spans[0], spans[-1]
        times = [settings[i - 1]["T"] for i in spans]
        T = float(sum(times))
        # a passed station at its leg's share of the motion's time (the legs' T set the shares)
        via = tuple((float(sum(times[: k + 1])) / T, stations[i].q) for k, i in enumerate(spans[:-1]))
        payload = settings[first - 1]["payload"]
        leg_task = replace(
            task,
            q0=stations[first - 1].q,
            qT=stations[last].q,
            qd0=zeros,
            qdT=zeros,
            qdd0=zeros,
            qddT=zeros,
            payload=payload,
            program=replace(task.program, T=T),
            cycle=False,
            via=via,
        )
        try:
            exp = prepare(leg_task, robots.get(payload))
        except InputError as exc:
            what = f"[[legs]] {first}" if len(spans) == 1 else f"[[legs]] {first}-{last}"
            raise InputError(f"{what} (stations {first} -> {last + 1}): {exc}") from None
        robots.setdefault(payload, exp.robot)
        legs.append(Leg(first, T, payload, exp, tuple(spans)))
    return Cycle(task, stations, tuple(legs))


def _motions(stations: tuple[Station, ...]) -> list[list[int]]:
    """The cycle's motions from rest to rest: runs of legs (1-based) joined by passed stations."""
    out: list[list[int]] = [[]]
    for i in range(1, len(stations)):
        out[-1].append(i)
        if stations[i].stop and i < len(stations) - 1:
            out.append([])
    return out
