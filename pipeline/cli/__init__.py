"""Command line: ``python -m pipeline COMMAND ...``.

Exit status: 0 success; 1 a solve that did not converge (its result is still printed);
2 bad input (one line on stderr naming the file, key or flag and what is wrong); 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM): within seconds, even inside a long compiled call (see
:mod:`pipeline.cli.watchdog`).

The library's commands are the modules named in :data:`BUILTIN`; applications add theirs through
the entry-point group :data:`COMMAND_GROUP` (the thesis's ``reproduce``), with the same interface:
``register(sub)`` adds the command's parser to ``sub``. A command's module is imported only when
its parser is needed (the command on the command line; all of them for ``pipeline --help``), so
``pipeline --version`` and ``pipeline COMMAND --help`` stay quick and a command never imports
another's dependencies.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from collections.abc import Callable, Iterator, MutableMapping, Sequence
from typing import TYPE_CHECKING

from pipeline.cli import common, watchdog
from pipeline.errors import InputError, NotConvergedError, one_line
from pipeline.version import __version__

if TYPE_CHECKING:
    from importlib.metadata import EntryPoint

COMMAND_GROUP = "pipeline.commands"
# the library's commands (modules of this package), in the order `pipeline --help` lists them
BUILTIN = ("solve", "simulate", "standard", "collocate", "export", "retime", "cycle", "bench", "layout")


def command_entry_points() -> dict[str, EntryPoint]:
    """Every command by name: the library's, then the installed plug-ins' (group
    :data:`COMMAND_GROUP`, by name; one cannot replace a library command). No command's module
    is imported."""
    # imported here: importlib.metadata takes 20-35 ms to import, a third of `pipeline --version`
    from importlib import metadata

    found = {name: metadata.EntryPoint(name, f"pipeline.cli.{name}:register", COMMAND_GROUP) for name in BUILTIN}
    for ep in sorted(metadata.entry_points(group=COMMAND_GROUP), key=lambda ep: ep.name):
        found.setdefault(ep.name, ep)
    return found


class _Parsers(MutableMapping[str, argparse.ArgumentParser]):
    """The commands' parsers by name, each built when argparse first reads it: the command on the
    command line when parsing, all of them for ``dict(choices)``. Membership and the names (the
    choices in an error message) come from the entry points without building any."""

    def __init__(self, sub: argparse._SubParsersAction, find: Callable[[], dict[str, EntryPoint]]):
        self._sub, self._find = sub, find
        self._unbuilt: dict[str, EntryPoint] | None = None  # found on first need (--version never needs it)
        self._parsers: dict[str, argparse.ArgumentParser] = {}
        self._names: list[str] = []  # every name in order, built or not

    def _pending(self) -> dict[str, EntryPoint]:
        if self._unbuilt is None:
            self._unbuilt = {n: ep for n, ep in self._find().items() if n not in self._parsers}
            self._names += [n for n in self._unbuilt if n not in self._names]
        return self._unbuilt

    def build(self, name: str) -> None:
        """Import the command's module and add its parser (nothing if built or unknown)."""
        ep = self._pending().pop(name, None)  # popped first: add_parser refuses a name already here
        if ep is None:
            return
        ep.load()(self._sub)
        if name not in self._parsers:
            raise RuntimeError(f"the command {name!r} ({ep.value}) added no parser of that name")

    def build_all(self) -> None:
        for name in list(self._pending()):
            self.build(name)

    def __getitem__(self, name: str) -> argparse.ArgumentParser:
        self.build(name)
        return self._parsers[name]

    def __setitem__(self, name: str, parser: argparse.ArgumentParser) -> None:  # add_parser's
        if name not in self._names:
            self._names.append(name)
        self._parsers[name] = parser

    def __delitem__(self, name: str) -> None:
        del self._parsers[name]
        self._names.remove(name)

    def __contains__(self, name: object) -> bool:
        return name in self._parsers or name in self._pending()

    def __iter__(self) -> Iterator[str]:
        self._pending()
        return iter(list(self._names))

    def __len__(self) -> int:
        self._pending()
        return len(self._names)


class _Commands(argparse._SubParsersAction):
    """argparse's sub-commands, with the parsers built lazily (:class:`_Parsers`)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.choices = self._name_parser_map = _Parsers(self, command_entry_points)

    def _get_subactions(self) -> list[argparse.Action]:
        # the list in `pipeline --help`: every command's one-line help, so every command's module
        parsers = self._name_parser_map
        parsers.build_all()
        order = list(parsers)
        return sorted(self._choices_actions, key=lambda action: order.index(action.dest))


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: every command (:func:`command_entry_points`), built lazily."""
    parser = common.Parser(prog="pipeline", description="Optimal motion programming of robot arms")
    parser.add_argument("--version", action="version", version=f"pipeline {__version__}")
    parser.add_subparsers(action=_Commands, dest="command", required=True, parser_class=common.Parser)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {one_line(message)}", file=sys.stderr, flush=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM (what timeout, CI cancellation and docker stop send), handled as Ctrl-C: the
    temporary files of the writes in progress are removed on the way out."""


def _terminate(signum, frame) -> None:
    raise Terminated()


def _interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM behind an exception, if one is: a signal that lands while a
    compiled extension initialises (mujoco's first import, run lazily by some commands) comes
    out as an ImportError caused by the KeyboardInterrupt, not as the KeyboardInterrupt."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def _stopped(interrupt: KeyboardInterrupt) -> int:
    """The one line and the exit status of a command a signal stopped (the line only if the
    watchdog is not already saying it while it ends the process)."""
    line, code = watchdog.stop_line(isinstance(interrupt, Terminated))
    if watchdog.claim_exit():
        print(line, file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    warnings.showwarning = _show_warning
    with watchdog.watching():
        code = _main(argv)
    # the file writers' module, if this command imported it (not imported here: numpy's import would
    # double the time of `pipeline --version`; a command that never imported it wrote nothing)
    files = sys.modules.get("pipeline.util.files")
    if files is not None and files.stuck_writers():
        # a writer blocked in C (the Rerun SDK on a full disk) would block the interpreter's
        # shutdown for ever too: its temporary was removed on the way out, the line is printed
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _main(argv: Sequence[str] | None) -> int:
    previous = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        # inside the try: a signal between the two handlers and the try would escape as a traceback
        # (pipeline/__main__.py's import-time handlers stay until here)
        signal.signal(signal.SIGTERM, _terminate)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        args = build_parser().parse_args(argv)
        if getattr(args, "long", False):
            from pipeline.util.waits import allow_long

            allow_long()
        with common.compile_notices():  # a library's first compile says so (pipeline.util.native)
            return args.func(args)
    except InputError as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return common.EXIT_INPUT
    except NotConvergedError as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return common.EXIT_NOT_CONVERGED
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM as Terminated
        return _stopped(exc)
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): end quietly, and keep Python from complaining
        # again when it flushes stdout at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return common.EXIT_OK
    except Exception as exc:
        interrupt = _interruption(exc)
        if interrupt is None:
            raise
        return _stopped(interrupt)
    finally:
        for signum, handler in zip((signal.SIGTERM, signal.SIGINT), previous, strict=True):
            if handler is not None:  # None: set outside Python, cannot be put back from it
                signal.signal(signum, handler)


if __name__ == "__main__":
    sys.exit(main())
