"""The one exception type the command line turns into a one-line message and exit status 2, and
the helpers that keep every message on one line."""

from __future__ import annotations

import re
from typing import Any

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")
QUOTE_LIMIT = 80  # characters of a quoted value shown in a message


class InputError(Exception):
    """Bad input: a task file, a model, or a command-line value that cannot be used.

    The message is a single line that names what was wrong (the file, the key, the value and
    what was expected), ready to print after ``error:``.
    """


class NotConvergedError(Exception):
    """A solve that found no result to go on with (e.g. no start of a multi-start converged):
    the command line prints its one-line message and exits with status 1, as for any result
    that did not converge."""


def one_line(text: str) -> str:
    """``text`` with every control character escaped (``\\n`` -> ``\\\\n``): exactly one line."""
    return _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), str(text))


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """A value as it appears in a message: its repr, on one line, shortened beyond ``limit``."""
    try:
        text = repr(value)
    except Exception:  # a repr that fails (e.g. an integer too long to print) still gets named
        text = f"<{type(value).__name__}>"
    text = one_line(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def finite_number(where: str, value: Any) -> float:
    """A number read from a file (JSON, YAML): a finite float, or an :class:`InputError` naming
    ``where`` (an integer beyond a float's range, a bool, a string, NaN or infinity)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: expected a number, got {quote(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise InputError(f"{where}: {quote(value)} is beyond the range of floating point") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise InputError(f"{where}: expected a finite number, got {quote(value)}")
    return x
