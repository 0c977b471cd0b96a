"""Saved results: the JSON ``solve --json`` prints, read back strictly.

:func:`load_result` checks a saved result against the task it is replayed with: the same model
file (path and content), the same joints, a known term family and base, weights of the right
shape, finite numbers, bounded sizes. Every problem is one :class:`~pipeline.errors.InputError`
line naming the file and the key.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import InputError, finite_number, quote
from pipeline.ritz.expansion import BASES, FAMILIES
from pipeline.status import SolveStatus

if TYPE_CHECKING:
    from pipeline.solvers.result import ProgramResult
    from pipeline.tasks.experiment import Experiment

MAX_RESULT_BYTES = 64 * 1024 * 1024  # a saved result is a few kilobytes; refuse anything absurd
MAX_TERMS = 10_000  # weights per joint a saved result may carry


MISSING = object()  # a result saved before payloads were recorded: its payload is not checked


@dataclass(frozen=True)
class SavedResult:
    """What a replay needs from a saved solve: the program and whether it converged."""

    path: Path
    weights: np.ndarray  # (n, m)
    T: float
    terms: str
    base: str
    converged: bool
    status: str
    payload: Any = None  # as saved (a dict or None); absent in results saved before payloads: MISSING
    objective: str | None = None  # the saved objective's name and value, where the file has them
    objective_value: float | None = None


def model_digest(path: str | Path) -> str:
    """SHA-256 of a model file's bytes (saved with every result, checked on replay)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _reject_constant(value: str) -> float:
    raise ValueError(f"{value} is not a JSON number")


class _DuplicateKeyError(ValueError):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object whose keys are unique: a key given twice (which value would count?) is refused."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKeyError(f"key {quote(key)} appears more than once in one object")
        out[key] = value
    return out


def _read(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise InputError(f"{path}: result file does not exist")
    if not path.is_file():
        raise InputError(f"{path}: not a file (expected the output of `solve --json`)")
    try:
        size = path.stat().st_size
        if size > MAX_RESULT_BYTES:
            raise InputError(f"{path}: {size} bytes is far too large for a saved result (limit {MAX_RESULT_BYTES})")
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file (expected the output of `solve --json`)") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    try:
        saved = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except RecursionError:
        raise InputError(f"{path}: nested too deeply to be a result of `solve --json`") from None
    except ValueError as exc:
        raise InputError(f"{path}: not a JSON result of `solve --json`: {str(exc).splitlines()[0]}") from None
    if not isinstance(saved, dict):
        raise InputError(f"{path}: not a JSON result of `solve --json` (expected an object)")
    return saved


def _number(path: Path, key: str, value: Any) -> float:
    return finite_number(f"{path}: {key}", value)


def load_result(path: str | Path, model: Path, joints: tuple[str, ...]) -> SavedResult:
    """Read a saved ``solve --json`` output for a replay on ``model`` with ``joints``.

    Raises:
        InputError: the file is not such an output, or was saved for another model or joints.
    """
    path = Path(path)
    saved = _read(path)
    for key in ("weights", "T", "terms", "base", "joints", "converged", "status"):
        if key not in saved:
            raise InputError(f"{path}: {key}: missing key (expected the output of `solve --json`)")
    names = saved["joints"]
    if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
        raise InputError(f"{path}: joints: expected a list of joint names, got {quote(names)}")
    if tuple(names) != tuple(joints):
        raise InputError(f"{path}: joints: {quote(names)} do not match the task's joints {quote(list(joints))}")
    if "model" in saved:
        if not isinstance(saved["model"], str):
            raise InputError(f"{path}: model: expected a file name, got {quote(saved['model'])}")
        if Path(saved["model"]).resolve() != Path(model).resolve():
            raise InputError(f"{path}: model: saved for {quote(saved['model'])}, but the task's model is {model}")
    digest = saved.get("model_sha256")
    if digest is not None and digest != model_digest(model):
        raise InputError(f"{path}: model_sha256: {model} has changed since the result was saved")
    for key, choices in (("terms", FAMILIES), ("base", BASES)):
        if not isinstance(saved[key], str) or saved[key] not in choices:
            raise InputError(f"{path}: {key}: unknown value {quote(saved[key])} (expected one of {', '.join(choices)})")
    if not isinstance(saved["converged"], bool):
        raise InputError(f"{path}: converged: expected true or false, got {quote(saved['converged'])}")
    statuses = [m.value for m in SolveStatus]
    if not isinstance(saved["status"], str) or saved["status"] not in statuses:
        raise InputError(f"{path}: status: expected one of {', '.join(statuses)}, got {quote(saved['status'])}")
    if saved["converged"] != (saved["status"] == SolveStatus.CONVERGED.value):
        raise InputError(f"{path}: converged: {quote(saved['converged'])} contradicts status {quote(saved['status'])}")
    T = _number(path, "T", saved["T"])
    if not T > 0:
        raise InputError(f"{path}: T: must be > 0, got {quote(saved['T'])}")
    rows = saved["weights"]
    n = len(joints)
    if not isinstance(rows, list) or len(rows) != n or not all(isinstance(r, list) for r in rows):
        raise InputError(f"{path}: weights: expected {n} lists of numbers (one per joint)")
    m = len(rows[0])
    if any(len(r) != m for r in rows):
        raise InputError(f"{path}: weights: every joint needs the same number of weights")
    if m > MAX_TERMS:
        raise InputError(f"{path}: weights: {m} weights per joint is beyond the limit of {MAX_TERMS}")
    weights = np.array(
        [[_number(path, f"weights[{i}][{j}]", v) for j, v in enumerate(r)] for i, r in enumerate(rows)], dtype=float
    ).reshape(n, m)
    objective = saved.get("objective")
    if objective is not None and not isinstance(objective, str):
        raise InputError(f"{path}: objective: expected an objective's name, got {quote(objective)}")
    value = saved.get("objective_value")
    value = None if value is None else _number(path, "objective_value", value)
    return SavedResult(
        path,
        weights,
        T,
        saved["terms"],
        saved["base"],
        saved["converged"],
        saved["status"],
        saved.get("payload", MISSING),
        objective,
        value,
    )


# a saved value and the one its own motion gives: the same within this (both on friction's fine
# panels now; results saved before were off by up to 1.2e-3 on arms with dry friction, TIAGo
# 142.029 against 142.148; a relabelled base differs by 3 %)
VALUE_RTOL = 1e-2


def _check_saved_value(saved: SavedResult, spec, exp: Experiment) -> None:
    """The saved objective value is the one the saved motion (weights, family, base, T) has: a
    file whose fields were changed apart (a half-cosine result relabelled cubic, replayed on a
    cubic task: a different motion, effort 1446.8 where the file says 1494.3) is refused."""
    from pipeline.problem.objectives import OBJECTIVES
    from pipeline.solvers.result import objective_value

    if saved.objective is None or saved.objective_value is None or not saved.converged:
        return
    if saved.objective not in OBJECTIVES:
        raise InputError(f"{saved.path}: objective: unknown objective {quote(saved.objective)}")
    if saved.objective == "time":
        value = saved.T
    else:
        try:
            value = objective_value(spec, exp.dynamics, saved.weights, saved.T, objective=saved.objective)
        except InputError:  # an objective this task cannot evaluate (no drive data): not checked
            return
    if abs(value - saved.objective_value) > VALUE_RTOL * max(abs(value), abs(saved.objective_value), 1e-12):
        raise InputError(
            f"{saved.path}: objective_value: {saved.objective_value:.10g} saved, but its own motion "
            f"({saved.base} base, {saved.terms} weights, T = {saved.T:g} s) gives {value:.10g} on the task's model: "
            "the file does not describe one motion"
        )


def saved_program(saved: SavedResult, exp: Experiment) -> ProgramResult:
    """A saved result as the :class:`~pipeline.solvers.result.ProgramResult` of the experiment it
    is replayed with: the task's problem (boundary conditions, objective, limits) with the saved
    expansion (family, base, weights) and traveling time, torques from the experiment's dynamics."""
    from dataclasses import replace

    from pipeline.solvers.result import ProgramResult

    for key, label in (("base", "base"), ("terms", "term family")):
        task_value = getattr(exp.spec, key)
        if getattr(saved, key) != task_value:
            raise InputError(
                f"{saved.path}: {key}: {quote(getattr(saved, key))}, but the task {exp.task.path} has {label} "
                f"{quote(task_value)}: the same weights under another {label} are another motion"
            )
    task_payload = exp.task.payload.to_dict() if exp.task.payload is not None else None
    if saved.payload is not MISSING and saved.payload != task_payload:
        said = "none" if saved.payload is None else quote(saved.payload)
        carried = "none" if exp.task.payload is None else exp.task.payload.describe()
        raise InputError(
            f"{saved.path}: payload: saved for payload {said}, but the task {exp.task.path} carries "
            f"{carried}: the motion was optimised for another load"
        )
    spec = replace(
        exp.spec, terms=saved.terms, base=saved.base, n_terms=saved.weights.shape[1], T=saved.T, free_T=False
    )
    _check_saved_value(saved, spec, exp)
    return ProgramResult(
        spec=spec,
        status=SolveStatus(saved.status),
        objective_value=math.nan,
        T=saved.T,
        weights=saved.weights,
        iterations=0,
        outer_iterations=0,
        solve_seconds=0.0,
        start_T=saved.T,
        start_weights=saved.weights,
        message=f"saved in {saved.path}",
        dynamics=exp.dynamics,
    )
