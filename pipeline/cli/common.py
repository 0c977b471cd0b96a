"""What the commands share: the argument parser, the program flags, binding a task, output."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from pipeline.errors import InputError, quote

# numpy and the library are imported where used, not here: every command, and `pipeline --version`,
# imports this module

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INPUT = 0, 1, 2


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2 (no usage dump); every command
    takes ``--long`` (:mod:`pipeline.util.waits`)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if " " in self.prog:  # a command's parser ("pipeline solve"), not the program's
            self.add_argument(
                "--long",
                action="store_true",
                help="run long work: a first compile estimated past 2 minutes, a layout or benchmark past 10",
            )

    def error(self, message: str):  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {quote(text)}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {quote(text)}")
    return v


def n_terms_arg(text: str) -> int | str:
    """``--n-terms``: a count, or ``auto``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer or "auto", got {quote(text)}') from None


OBJECTIVE_HELP = (
    "effort | abs | peak | energy (thesis objectives 1-4) | time (least traveling time within the limits; "
    "with --free-T) | electrical-energy (the drives' energy; needs their torque constants and resistances)"
)


def add_task_flags(p: argparse.ArgumentParser) -> None:
    """The task and the problem: what every solving command reads."""
    p.add_argument("task", help="task file (TOML)")
    p.add_argument("--objective", help=OBJECTIVE_HELP)
    p.add_argument("--dynamics", help="rnea (compiled, default), mujoco (mj_inverse), or a plug-in (analytic)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--T", type=finite_float, metavar="SECONDS", help="fixed traveling time")
    group.add_argument("--free-T", action="store_true", help="optimise the traveling time too")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


# (attribute, flag): what a fresh solve reads and a saved result fixes, refused beside one
# (simulate --result, export RESULT); --dynamics is not among them: a saved program's torques
# come from the task's dynamics
FIXED_BY_A_RESULT = (
    ("objective", "--objective"),
    ("T", "--T"),
    ("free_T", "--free-T"),
    ("n_terms", "--n-terms"),
    ("terms", "--terms"),
    ("base", "--base"),
    ("quadrature", "--quadrature"),
    ("nodes", "--nodes"),
    ("T_start", "--T-start"),
    ("multistart", "--multistart"),
    ("terms_seconds", "--terms-seconds"),
)


def add_ritz_flags(p: argparse.ArgumentParser) -> None:
    """How the Ritz expansion represents the motion (solve, simulate)."""
    from pipeline.ritz.expansion import FAMILIES

    p.add_argument(
        "--n-terms",
        type=n_terms_arg,
        metavar="N|auto",
        help="terms added to the base, per joint (0 = base only; auto = doubled until the optimum settles)",
    )
    p.add_argument("--terms", metavar="FAMILY", help=f"term family: {', '.join(FAMILIES)} (described above)")
    p.add_argument(
        "--base",
        help="base function: quintic (default: positions, velocities, accelerations at both ends), "
        "cubic (Eq. 18) or half-cosine (appendix)",
    )
    p.add_argument(
        "--terms-seconds",
        type=finite_float,
        metavar="S",
        help="with --n-terms auto: do not start a count predicted to end past this (default 300)",
    )
    p.add_argument("--quadrature", help="gauss-legendre (default) or romberg (the appendix's)")
    p.add_argument("--nodes", type=int, help="Gauss-Legendre nodes (checked by doubling)")
    p.add_argument(
        "--T-start",
        type=finite_float,
        nargs="+",
        metavar="S",
        help="starting times for --free-T (multi-start)",
    )
    p.add_argument(
        "--multistart",
        action="store_true",
        help="with --free-T: systematic multi-start (each starting time, or a spread from T/4 to 4T, "
        "with zero and random weights), distinct local minima listed",
    )


def experiment(args: argparse.Namespace):
    """The task of ``args`` with the command line's overrides, bound to its model."""
    from pipeline.tasks.experiment import prepare
    from pipeline.tasks.schema import load_task, with_overrides

    task = load_task(args.task)
    T_start = getattr(args, "T_start", None)
    objective = args.objective or task.program.objective
    if T_start is not None and not (args.free_T or objective == "time" or (task.program.free_T and args.T is None)):
        raise InputError("--T-start: needs --free-T (or objective time)")
    task = with_overrides(
        task,
        n_terms=getattr(args, "n_terms", None),
        terms=getattr(args, "terms", None),
        base=getattr(args, "base", None),
        terms_seconds=getattr(args, "terms_seconds", None),
        objective=args.objective,
        dynamics=args.dynamics,
        quadrature=getattr(args, "quadrature", None),
        nodes=getattr(args, "nodes", None),
        T=args.T,
        free_T=True if args.free_T else (False if args.T is not None else None),
        T_starts=T_start,
    )
    exp = prepare(task)
    name_kernels(exp)
    return exp


def fmt_row(values: Sequence[float], fmt: str = "{:11.5f}") -> str:
    return " ".join(fmt.format(v) for v in values)


def jsonable(obj: Any) -> Any:
    """A JSON-ready copy: numpy types as Python ones, paths as strings, non-finite floats as null."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def print_json(obj: Any) -> None:
    """One JSON object on stdout (strict JSON: never a bare NaN or Infinity)."""
    print(json.dumps(jsonable(obj), allow_nan=False))


def check_out_dir(flag: str, value: str | None) -> Path | None:
    """``--out DIR``, checked before any computation: a folder, or one that can be created, and
    writable. Raises InputError (exit 2) naming the flag and the problem."""
    if value is None:
        return None
    if value == "":  # Path("") is the current folder: files would land there without a word
        raise InputError(f"{flag}: an empty path; give a folder")
    path = Path(value)
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag}: {path} is not a folder")
    if not probe.is_dir():
        raise InputError(f"{flag}: {path} cannot be created: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{flag}: {probe} is not writable")
    return path


def check_out_file(flag: str, value: str | None) -> Path | None:
    """``--out FILE``, checked before any computation: a regular file or none yet (a symbolic
    link is followed: its target is what gets replaced), never a device node, FIFO, socket or
    folder, in a folder that exists or can be created and is writable. Raises InputError (exit
    2) naming the flag and the problem."""
    from pipeline.util.files import OutputError, output_target

    if value is None:
        return None
    if value == "":
        raise InputError(f"{flag}: an empty path; give a file name")
    path = Path(value)
    if path.is_dir():
        raise InputError(f"{flag}: {path} is a folder; give a file name")
    try:
        target = output_target(path)
    except OutputError as exc:
        raise InputError(f"{flag}: {exc}") from None
    check_out_dir(flag, str(target.parent))
    return path


def say(message: str) -> None:
    """One line of progress on stderr."""
    print(message, file=sys.stderr, flush=True)


def unlimited_joints(exp) -> tuple[str, ...]:
    """The joints a least time leaves without a velocity or acceleration limit (see
    :func:`pipeline.problem.limits.kinematically_unlimited`); () for other objectives."""
    from pipeline.problem.limits import kinematically_unlimited

    return kinematically_unlimited(exp.limits) if exp.spec.objective == "time" else ()


def warn_unlimited(exp) -> None:
    """One warning line before a least time whose joints have no velocity or acceleration limit."""
    joints = unlimited_joints(exp)
    if joints:
        say(
            f"warning: least time: {', '.join(joints)} {'has' if len(joints) == 1 else 'have'} no velocity or "
            "acceleration limit: a speed bounded by torque alone (add [limits] velocity / acceleration, "
            "or [limits] file = a MoveIt joint_limits.yaml)"
        )


# -- why a command exits non-zero: one `error:` line ----------------------------------------------

_STATUS_WHY = {  # what each status says about where a Ritz solve stopped
    "max_iterations": "an iteration limit ended it",
    "line_search_stalled": "no step lowered the merit function",
    "round_off": "no step lowered the merit function, with the Newton decrement at round-off",
    "quadrature_not_settled": "doubling the quadrature rule still changes the value",
    "exchange_not_settled": "the constraint exchange still finds limits exceeded between nodes",
    "not_finite": "a value or derivative was NaN or infinite",
    "infeasible": "no motion of the program within the limits was found",
    "diverged": "the iterates ran away",
    "terms_not_settled": "the automatic terms stopped before the optimum settled to the accuracy asked",
}


def not_converged(result) -> str:
    """Where a Ritz solve (a :class:`~pipeline.solvers.result.ProgramResult`) that did not
    converge stopped, in one line (for ``error:``): its status, the SUMT stages and Newton
    iterations, the term count, T, and the solver's message."""
    s, status = result.spec, result.status.value
    terms = f"{s.n_terms} {s.terms} term(s) per joint"
    history = result.extra.get("terms_history")
    if result.extra.get("auto_terms") and history:
        terms += f" (automatic; tried {', '.join(str(h['n_terms']) for h in history)})"
    why = _STATUS_WHY.get(status, status)
    says = f"; the solver says: {result.message}" if result.message else ""
    return (
        f"the solve did not converge: {status} ({why}) after {result.outer_iterations} SUMT stage(s) and "
        f"{result.iterations} Newton iterations, with {terms}, T = {result.T:.6g} s{says}"
    )


# -- the first compile of a library: one line before it starts -----------------------------------

# the kernels' library name (CompiledDynamics.key) -> the model file it was made from, so that the
# line names the model, not a hash
_KERNEL_MODELS: dict[str, str] = {}


def name_kernels(exp) -> None:
    """Remember which model the compiled kernels of ``exp``'s dynamics (if any) belong to."""
    key = getattr(exp.dynamics, "key", None)
    if key is not None:
        _KERNEL_MODELS[key] = exp.task.model.name


def _compile_line(record) -> None:
    """One of pipeline.util.native's first-compile notices (a logging record) as a line on stderr."""
    notice = getattr(record, "compile_notice", None)
    if notice is None:
        say(record.getMessage())
        return
    model = _KERNEL_MODELS.get(notice.library)
    say(notice.line(f"the dynamics kernels of {model}" if model else None))


@contextlib.contextmanager
def compile_notices() -> Iterator[None]:
    """While a command runs: a library's first compile (seconds to a minute, silent otherwise)
    says what it builds, where it keeps it and about how long it takes. Only the command line
    shows them: the library logs them at INFO to ``pipeline.util.native``, which nothing shows
    by default."""
    import logging  # here: `pipeline --version` imports this module, and logging takes milliseconds

    log = logging.getLogger("pipeline.util.native")
    handler, before = logging.Handler(logging.INFO), (log.level, log.propagate)
    handler.emit = _compile_line  # type: ignore[method-assign]
    log.addHandler(handler)
    # its own line only: not again through a root handler that an imported package configured
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(before[0])  # setLevel, not .level: it clears the loggers' cached levels
        log.propagate = before[1]
