"""Writing files so that a killed run never leaves a half-written file under its final name.

Every writer of the package goes through :func:`atomic_path` (or :func:`write_text` and
:func:`write_json` on it): an output path must be a regular file or not exist
(:func:`output_target`): a symbolic link is followed and its target replaced, the link left as
it was; a device node, FIFO, socket or folder is refused in one line. :func:`all_or_nothing`
holds the renames of several writes back until all have finished, so that a refused one leaves
none of them in place, and the files of an earlier run as they were."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import shutil
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import InputError

PART_SUFFIX = ".part"
# the temporaries of the writes in progress in this process: what remove_live_parts() removes when
# a signal must end the process at once (pipeline.cli.watchdog), without the finally blocks
_LIVE_PARTS: set[Path] = set()


# writers that blocked and could not be stopped (a C library's thread): the interpreter's shutdown
# would wait for them for ever, so a command that saw one ends with os._exit (pipeline.cli.main)
_STUCK_WRITERS: list[str] = []


def mark_stuck_writer(what: str) -> None:
    """Note that ``what`` blocked in a write this process cannot interrupt."""
    _STUCK_WRITERS.append(what)


def stuck_writers() -> list[str]:
    return list(_STUCK_WRITERS)


def remove_live_parts() -> None:
    """Remove the temporaries of every write in progress (the process is about to end)."""
    for part in list(_LIVE_PARTS):
        with contextlib.suppress(OSError):
            if part.is_dir():
                shutil.rmtree(part, ignore_errors=True)
            else:
                part.unlink()


@contextlib.contextmanager
def live_temporary(path: str | Path) -> Iterator[Path]:
    """Register a temporary file or folder (e.g. a build folder) for :func:`remove_live_parts`
    while the body runs; its owner still removes it as usual."""
    path = Path(path)
    _LIVE_PARTS.add(path)
    try:
        yield path
    finally:
        _LIVE_PARTS.discard(path)


class OutputError(InputError):
    """A file could not be written (disk full, permissions, a folder in the way): one line."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def sweep_stale_parts(folder: str | Path) -> list[Path]:
    """Remove the temporary files (``.NAME.pidPID.XXXX.part``) that killed runs left in ``folder``:
    those whose process is gone. A running process's temporaries are left alone."""
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    for part in folder.glob(f".*{PART_SUFFIX}"):
        pids = [int(x[3:]) for x in part.name.split(".") if x.startswith("pid") and x[3:].isdigit()]
        if not pids or not _pid_alive(pids[-1]):
            with contextlib.suppress(OSError):
                part.unlink()
                removed.append(part)
    return removed


def _problem(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


_KINDS = (  # what an output path must not be, by its st_mode test, as a message names it
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a folder"),
)


def output_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or, where it is a symbolic link
    (or lies in a linked folder), the file the link leads to, so that the link keeps pointing
    where it pointed and its target gets the new content.

    A write must never replace anything but a regular file: renaming a temporary over
    ``/dev/null`` (as root) or a FIFO would replace the node for every other user of it.

    Raises:
        OutputError: ``path`` is empty, or it (or its link's target) is a device node, a FIFO, a
            socket or a folder, or its links loop, or a link points into a folder that does not
            exist. One line, naming the path.
    """
    text = os.fspath(path)
    if text == "":
        raise OutputError("an empty output path: give a file name")
    path = Path(text)
    try:
        is_link = path.is_symlink()
        target = Path(os.path.realpath(path))
        st = os.stat(target)  # follows: ELOOP for a loop that realpath left unresolved
    except (FileNotFoundError, NotADirectoryError):  # not there (yet): its folder's check says the rest
        st = None
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written: {_problem(exc)}") from None
    shown = f"{path} (a link to {target})" if is_link else str(path)
    if st is None:
        if is_link and not target.parent.is_dir():
            raise OutputError(f"{shown}: cannot be written: the link points into a folder that does not exist")
        return target
    for test, kind in _KINDS:
        if test(st.st_mode):
            raise OutputError(f"{shown}: is {kind}, not a regular file; refused (only a regular file is replaced)")
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{shown}: is not a regular file; refused (only a regular file is replaced)")
    return target


class _Stage:
    """The renames that :func:`all_or_nothing` holds back: (temporary, target) in write order."""

    def __init__(self) -> None:
        self.pending: list[tuple[Path, Path]] = []

    @property
    def targets(self) -> set[Path]:
        return {target for _, target in self.pending}

    def discard(self) -> None:
        for tmp, _ in self.pending:
            _LIVE_PARTS.discard(tmp)
            with contextlib.suppress(OSError):
                tmp.unlink()
        self.pending.clear()

    def commit(self) -> None:
        """Rename every temporary into place. Each old file is first hard-linked to a backup
        (a ``.part`` name, swept like any temporary if the process is killed here), so that a
        rename that fails half way puts back the files already replaced, and removes the ones
        that did not exist."""
        done: list[tuple[Path, Path | None]] = []  # (target, its backup: None where it was new)
        backups: list[Path] = []
        try:
            for tmp, target in self.pending:
                backup = None
                if os.path.lexists(target):
                    backup = target.with_name(f".{target.name}.pid{os.getpid()}.{os.urandom(4).hex()}.old{PART_SUFFIX}")
                    try:
                        os.link(target, backup)
                    except OSError:  # no hard links here (or none allowed): the old file cannot come back
                        backup = None
                    else:
                        _LIVE_PARTS.add(backup)
                        backups.append(backup)
                os.replace(tmp, target)
                _LIVE_PARTS.discard(tmp)
                done.append((target, backup))
        except OSError as exc:
            for old, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is not None:
                        os.replace(backup, old)
                    else:
                        old.unlink()
            self.discard()
            raise OutputError(f"{target}: cannot be written: {_problem(exc)}") from None
        finally:
            for backup in backups:
                _LIVE_PARTS.discard(backup)
                with contextlib.suppress(OSError):
                    backup.unlink()
        self.pending.clear()


_STAGE = threading.local()  # the open all_or_nothing of this thread (a writer's own threads see none)


@contextlib.contextmanager
def all_or_nothing() -> Iterator[_Stage]:
    """Hold back the final renames of every :func:`atomic_path` write the body makes (in this
    thread) until the body has ended: then all are made together; on any exception none is,
    the temporaries are removed, and every file the body would have replaced is left as it was
    (a refused command writes nothing, and leaves no mix of new files and old). Nested, the
    inner one joins the outer.

    Yields the stage, whose ``targets`` are the paths written so far (not yet in place).
    """
    outer = getattr(_STAGE, "stage", None)
    if outer is not None:
        yield outer
        return
    stage = _Stage()
    _STAGE.stage = stage
    try:
        yield stage
    except BaseException:
        stage.discard()
        raise
    else:
        stage.commit()
    finally:
        _STAGE.stage = None
        stage.discard()  # the commit's leftovers, if it failed


@contextlib.contextmanager
def atomic_path(path: str | Path, verify: Callable[[Path], None] | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is checked and renamed to ``path``.

    ``verify(tmp)`` (optional) reads the finished file back and raises if it is not whole: a
    writer that reported no error is not proof (Rerun's SDK, for one, swallows a full disk). The
    data is flushed to the disk before the rename. On any exception (or interruption) the
    temporary file is removed and ``path`` is untouched; a temporary that a killed process left
    is removed by the next write into the folder (:func:`sweep_stale_parts`).

    ``path`` must be a regular file or not exist (:func:`output_target`): a symbolic link is
    followed, and its target replaced; anything else is refused before the temporary exists.
    Inside :func:`all_or_nothing` the rename waits for the end of its body.

    Raises:
        OutputError: the path is not a regular file, the folder cannot be created or written,
            or the disk is full.
    """
    path = Path(path)
    target = output_target(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        sweep_stale_parts(target.parent)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.pid{os.getpid()}.", suffix=PART_SUFFIX, dir=target.parent)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written: {_problem(exc)}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp makes the file owner-only; give the final file the usual permissions
    umask = os.umask(0)
    os.umask(umask)
    stage: _Stage | None = getattr(_STAGE, "stage", None)
    staged = False
    _LIVE_PARTS.add(tmp_path)
    try:
        os.chmod(tmp_path, 0o666 & ~umask)
        yield tmp_path
        if verify is not None:
            verify(tmp_path)
        with open(tmp_path, "rb+") as f:
            os.fsync(f.fileno())
        if stage is not None:
            stage.pending.append((tmp_path, target))
            staged = True
        else:
            os.replace(tmp_path, target)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written: {_problem(exc)}") from None
    finally:
        if not staged:
            _LIVE_PARTS.discard(tmp_path)
            with contextlib.suppress(OSError):
                tmp_path.unlink()


def require_room(path: str | Path, need: float, what: str) -> None:
    """Refuse (one line) to write ``what`` (about ``need`` bytes) at ``path`` when the disk it goes
    to has less free space: some writers cannot be trusted to fail cleanly on a full disk (the
    Rerun SDK's file sink blocks for ever)."""
    folder = Path(os.path.realpath(path)).parent  # a link's target's disk
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return  # cannot tell: the write itself will say
    if free < need:
        raise InputError(
            f"{path}: {what} needs about {need / 2**20:.3g} MiB, but its disk has {free / 2**20:.3g} MiB free"
        )


def remove(path: str | Path) -> None:
    """Remove ``path`` if it exists, and flush the removal to the disk (the folder's entry), so
    that a later rename cannot reach the disk before it.

    Raises:
        OutputError: the file exists and cannot be removed.
    """
    path = Path(path)
    try:
        path.unlink(missing_ok=True)
        _fsync_folder(path.parent)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be removed: {_problem(exc)}") from None


def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def exclusive_folder(folder: str | Path, what: str = "another run") -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` (created if needed) while the body writes into it.

    The lock is an advisory ``flock`` on the folder itself: no lock file is left behind, and the
    kernel releases it when the process ends, however it ends (SIGKILL included), so a killed
    run never leaves the folder locked. A second process asking for the same folder fails at
    once instead of interleaving its files with the first's.

    Raises:
        OutputError: the folder cannot be created or opened, or ``what`` is writing into it.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot be written: {_problem(exc)}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(f"{folder}: {what} is writing into this folder; wait for it or choose another") from None
        except OSError as exc:  # a file system without flock: no lock, as before
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                raise OutputError(f"{folder}: cannot be locked: {_problem(exc)}") from None
        yield folder
    finally:
        os.close(fd)


def write_text(path: str | Path, text: str) -> Path:
    data = text.encode("utf-8")

    def whole(tmp: Path) -> None:
        if tmp.read_bytes() != data:
            raise OSError(errno.EIO, "the file read back differs from what was written")

    with atomic_path(path, whole) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_json(path: str | Path, obj: Any) -> Path:
    return write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def json_default(value: Any) -> Any:
    """``json.dumps(default=...)`` for results that carry numpy scalars, arrays and paths."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable: {value!r}")
