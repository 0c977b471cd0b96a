"""Bounded waits: work whose estimate exceeds :data:`LONG_WAIT_SECONDS` (a large model's first
compile, a layout over a huge grid, a long benchmark) is refused in one line that gives the
estimate, before it starts, unless the user asked for long work (``--long`` on any command, or
``$PIPELINE_LONG=1``, which the processes a command starts inherit)."""

from __future__ import annotations

import os

from pipeline.errors import InputError

LONG_WAIT_SECONDS = 600.0  # an estimate beyond this needs --long
LONG_ENV = "PIPELINE_LONG"


def allow_long() -> None:
    """Let this process (and the ones it starts: Dask workers, a compiler's caller) run long work."""
    os.environ[LONG_ENV] = "1"


def long_allowed() -> bool:
    return os.environ.get(LONG_ENV, "") not in ("", "0")


def duration(seconds: float) -> str:
    """``42 s``, ``7 min``, ``5 h 41 min``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    minutes = round(seconds / 60)
    return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60} min"


def check_wait(what: str, seconds: float, how: str = "") -> None:
    """Refuse ``what`` (estimated at ``seconds``) when it is long and long work was not asked for.

    Raises:
        InputError: ``WHAT: about N (HOW), more than the 10 min a command starts without --long; ...``.
    """
    if seconds <= LONG_WAIT_SECONDS or long_allowed():
        return
    detail = f" ({how})" if how else ""
    shown = duration(seconds)
    if shown == duration(LONG_WAIT_SECONDS):  # "about 10 min, more than the 10 min" says nothing
        shown = f"{seconds / 60:.1f} min"
    raise InputError(
        f"{what}: about {shown}{detail}, more than the {duration(LONG_WAIT_SECONDS)} a command "
        f"starts without asking; pass --long (or set {LONG_ENV}=1) to run it"
    )
