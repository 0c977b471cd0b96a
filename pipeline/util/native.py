"""Compiling C into a cached shared library, once, and what a failed or damaged build leaves.

A library is built by the system C compiler from C source files (package data), C text generated
at run time (CasADi's code of a model) and ``-D`` defines. It is cached under ``$PIPELINE_CACHE``
or ``~/.cache/pipeline`` as ``NAME-KEY.so``, KEY a hash of everything that goes into it (the text
of every source and header, the generated text, the defines, the compiler, the flags), with its
SHA-256 in ``NAME-KEY.so.sha256`` beside it.

* Several processes may build one library at once: each compiles in a temporary folder of its own
  and renames its whole library into place atomically, and only then the checksum.
* A library whose checksum does not match (truncated, flipped bytes, another library copied over
  it) is rebuilt, with one warning, never loaded: the missing pages of a truncated library crash
  the process with SIGBUS when they are touched.
* The compiler runs in a session (process group) of its own; at its timeout the whole group is
  killed (``cc`` and its ``cc1``, ``as``, ``ld``), not only ``cc``.
* A build that failed or timed out leaves ``NAME-KEY.so.failed`` (NAME: the model's fingerprint
  for its dynamics kernels; the reason on its first line, then the library and, for a timeout,
  the seconds it had): later processes warn once and take their fallback instead of compiling
  again (removing the file retries; so does a timeout of more seconds than the failed build had).
* A temporary build folder a killed run left (its process gone, or older than an hour) is removed
  by the next process that asks the cache folder for a library (cached or not), once per process.
* A cached library or checksum that is not a regular file (a FIFO would block its reader for
  ever) is damage like any other: rebuilt.

Loading returns ``None`` after one warning where no library can be had; the callers fall back
(the dynamics kernels to CasADi's virtual machine, the solver to its Python engine).

A compile takes from a second (a 2-joint arm) to about a minute (a 7-joint arm's generated C is
600 kB): before it starts, :func:`build` logs a :class:`CompileNotice` at INFO to :data:`LOG`
(what, where it is kept, about how long: :func:`compile_seconds`). Nothing shows it by default;
the command line prints it as one line.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import logging
import os
import re
import shutil
import signal
import socket
import stat
import subprocess
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from pipeline.util.files import OutputError, live_temporary, sweep_stale_parts, write_text
from pipeline.util.waits import duration, long_allowed

# -O3: the solver's assembly loops (rows of the band) vectorise; no -march=native, so a cached
# library also runs on another CPU of the same architecture sharing the home folder
CFLAGS = ("-O3",)
LINK_FLAGS = ("-fPIC", "-shared")
LIBS = ("-lm",)

COMPILE_TIMEOUT = 120.0  # seconds a build may take; $PIPELINE_CC_TIMEOUT overrides it
COMPILE_TIMEOUT_ENV = "PIPELINE_CC_TIMEOUT"
TIMEOUT_MARGIN = 3.0  # a large build's timeout over its estimate
COMPILE_WAIT_SECONDS = 120.0  # a build estimated past this runs only when long work is asked for
STALE_SECONDS = 3600.0  # a build folder this old is a killed run's, whatever its process id says

CHECKSUM_SUFFIX = ".sha256"  # NAME.so.sha256 beside each cached library: its SHA-256, hex
FAILED_SUFFIX = ".failed"  # NAME.so.failed: why the build of NAME.so failed (not retried)
KEY_PREFIX = "pipeline-library-key:"  # each library's sources embed this + its name and key

# what the sources of a library define from PIPELINE_LIBRARY_KEY (a string constant), so that a
# library copied over another's, checksum and all, is still told apart
KEY_DEFINE = "PIPELINE_LIBRARY_KEY"
_KEY_VERSION = b"pipeline.util.native 1"  # bump when the build itself changes


LOG = logging.getLogger(__name__)  # first-compile notices (INFO); the command line shows them


def cache_dir() -> Path:
    return Path(os.environ.get("PIPELINE_CACHE") or Path.home() / ".cache" / "pipeline")


def checksum_path(lib_path: Path) -> Path:
    """The file beside a cached library that holds its SHA-256."""
    return lib_path.with_name(lib_path.name + CHECKSUM_SUFFIX)


def failure_path(lib_path: Path) -> Path:
    """The file beside where a library would be that says why its build failed."""
    return lib_path.with_name(lib_path.name + FAILED_SUFFIX)


def compile_timeout(recipe: Recipe | None = None) -> float:
    """Seconds a build may take: ``$PIPELINE_CC_TIMEOUT``, else :data:`COMPILE_TIMEOUT` or, for
    a large ``recipe``, :data:`TIMEOUT_MARGIN` times its estimate (:func:`compile_seconds`): a
    loaded machine compiles several times slower than the estimate's, and a build cut short
    leaves nothing (CI's 2 cores, two compiles at once, ran a 107 s estimate past 120 s)."""
    value = os.environ.get(COMPILE_TIMEOUT_ENV)
    try:
        if value:
            return float(value)
    except ValueError:
        pass
    return max(COMPILE_TIMEOUT, TIMEOUT_MARGIN * compile_seconds(recipe)) if recipe is not None else COMPILE_TIMEOUT


def compiler() -> str | None:
    """The C compiler: ``$CC``, else the first of cc, gcc, clang on the PATH (None: none)."""
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


@dataclass(frozen=True)
class Recipe:
    """Everything that goes into one library.

    ``sources`` are compiled in place (their folders on the include path),
    ``headers`` only enter the key; ``generated`` are (file name, text) pairs written into the
    build folder and compiled first; ``defines`` reach every file as ``-DNAME=VALUE``.
    """

    name: str
    sources: tuple[Path, ...] = ()
    headers: tuple[Path, ...] = ()
    generated: tuple[tuple[str, str], ...] = ()
    defines: tuple[tuple[str, int | str], ...] = ()

    @classmethod
    def of(
        cls,
        name: str,
        sources: Sequence[Path] = (),
        headers: Sequence[Path] = (),
        generated: Mapping[str, str] | None = None,
        defines: Mapping[str, int | str] | None = None,
    ) -> Recipe:
        return cls(
            name,
            tuple(Path(p) for p in sources),
            tuple(Path(p) for p in headers),
            tuple((generated or {}).items()),
            tuple((defines or {}).items()),
        )

    def key(self, cc: str) -> str:
        """16 hex digits of a SHA-256 of everything that goes into the library.

        File names enter without their folders: the same sources installed elsewhere (an
        editable checkout, a wheel) share the cached library."""
        h = hashlib.sha256()

        def part(*items: bytes | str) -> None:
            for item in items:
                data = item.encode() if isinstance(item, str) else item
                h.update(len(data).to_bytes(8, "little"))
                h.update(data)

        part(_KEY_VERSION, cc, shutil.which(cc) or "", *CFLAGS, *LINK_FLAGS, *LIBS)
        for kind, paths in (("source", self.sources), ("header", self.headers)):
            for p in paths:
                part(kind, p.name, p.read_bytes())
        for name, text in self.generated:
            part("generated", name, text)
        for name, value in sorted(self.defines):
            part("define", name, str(value))
        return h.hexdigest()[:16]


class BuildError(Exception):
    """A build that gave no library; ``remember``: a compiler's failure (or timeout), which a
    later process would only repeat, as opposed to one of our own writes (a full disk)."""

    def __init__(self, reason: str, remember: bool, timeout: float | None = None):
        super().__init__(reason)
        self.reason = reason
        self.remember = remember
        self.timeout = timeout  # the seconds the compiler had, where it ran out of them


_WARNED: set[str] = set()


def warn_once(message: str) -> None:
    """One warning per message and process (the command line prints it as one line)."""
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def _identity(lib_path: Path) -> bytes:
    """What the library built as ``lib_path`` carries in its constant data (see KEY_DEFINE)."""
    return (KEY_PREFIX + lib_path.stem).encode()


def _damage(lib_path: Path) -> str | None:
    """None if the cached library is whole and is this one (its checksum and identity match),
    else what is wrong ("missing" where there is none to speak of)."""
    try:
        if not _regular(lib_path):
            return "it is not a regular file"
        data = lib_path.read_bytes()
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    try:
        # a FIFO in its place would block the read for ever
        expected = checksum_path(lib_path).read_text().strip() if _regular(checksum_path(lib_path)) else ""
    except FileNotFoundError:
        # a build renames its library into place before its checksum: likely one in progress
        # (or a copy without its checksum); rebuilt without a word
        return "missing"
    except (OSError, UnicodeDecodeError):
        expected = ""
    if not expected or hashlib.sha256(data).hexdigest() != expected:
        return "its SHA-256 differs from the one stored beside it"
    if _identity(lib_path) not in data:
        return "it is another library"
    return None


def _regular(path: Path) -> bool:
    """Whether ``path`` (followed if a link) is a regular file. Raises FileNotFoundError."""
    return stat.S_ISREG(os.stat(path).st_mode)


def _cached_library_is_whole(lib_path: Path) -> bool:
    """The cached library exists, its SHA-256 equals the one stored beside it, and it is the
    library of its name (not another copied over it with its checksum)."""
    return _damage(lib_path) is None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _host() -> str:
    """This machine's name as it goes into a build folder's name (letters and digits only)."""
    return re.sub(r"[^A-Za-z0-9]", "", socket.gethostname())[:32]


# .NAME-KEY.HOST-pidPID.XXXXXXXX (tempfile's suffix); before the pid was in it: .NAME-KEY.XXXXXXXX
_BUILD_FOLDER = re.compile(r"^\..+-[0-9a-f]{16}\.(?:(?P<host>[A-Za-z0-9]*)-pid(?P<pid>\d+)\.)?[a-z0-9_]+$")


def sweep_stale_builds(folder: Path) -> list[Path]:
    """Remove the temporary build folders in ``folder`` that killed runs left: those whose
    process (on this machine) is gone, and any older than :data:`STALE_SECONDS` (a process id
    can be reused; a folder of another machine sharing the cache has only its age)."""
    removed: list[Path] = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    limit = max(STALE_SECONDS, 2 * compile_timeout())
    host = _host()
    for entry in entries:
        m = _BUILD_FOLDER.match(entry.name)
        if m is None:
            continue
        try:
            if not entry.is_dir() or entry.is_symlink():
                continue
            stale = time.time() - entry.stat().st_mtime > limit
        except OSError:
            continue
        if not stale and m["pid"] is not None and m["host"] == host:
            stale = int(m["pid"]) != os.getpid() and not _pid_alive(int(m["pid"]))
        if stale:
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _kill_group(proc: subprocess.Popen) -> None:
    """Kill the compiler's whole process group (it leads it: start_new_session) and reap it."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=30)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()


def _first_error(stderr: bytes) -> str | None:
    lines = [line.strip() for line in stderr.decode(errors="replace").splitlines() if line.strip()]
    for line in lines:
        if "error" in line.lower():
            return line
    return lines[0] if lines else None


# the compiler's group leader: a shell that runs the compiler and, while it runs, checks that
# this process is alive; if it is gone (even SIGKILLed, which no handler sees) it kills its whole
# group (cc, cc1, as, ld); otherwise it exits with the compiler's status
_GROUP_LEADER = (
    'p=$PPID; "$@" & c=$!; '
    "while kill -0 $c 2>/dev/null; do kill -0 $p 2>/dev/null || kill -KILL 0; sleep 0.1; done; "
    "wait $c"
)


def _run_compiler(cmd: list[str], cwd: str, timeout: float) -> None:
    """Run the compiler in a session of its own; its whole group is killed at the timeout, on any
    interruption (Ctrl-C no longer reaches a process outside the terminal's group), and when this
    process dies, even by SIGKILL (its group leader sees it gone within 0.1 s)."""
    shell = shutil.which("sh")
    argv = [shell, "-c", _GROUP_LEADER, "sh", *cmd] if shell else cmd
    try:
        proc = subprocess.Popen(
            argv,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
    except OSError as exc:
        raise BuildError(f"cannot run {cmd[0]}: {exc.strerror or exc}", remember=True) from None
    try:
        _out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        raise BuildError(f"no library within {timeout:g} s", remember=True, timeout=timeout) from None
    except BaseException:
        _kill_group(proc)
        raise
    if proc.returncode != 0:
        if proc.returncode < 0:
            reason = f"{cmd[0]} was killed by signal {-proc.returncode}"
        else:
            reason = _first_error(err) or f"{cmd[0]} exited with status {proc.returncode}"
        raise BuildError(reason, remember=True)


def _compile_library(cc: str, recipe: Recipe, lib_path: Path) -> None:
    """Compile ``recipe`` into ``lib_path`` and store its checksum beside it.

    Safe with several processes building the same library at once: each compiles into its own
    temporary folder, renames its (whole) library into place atomically, and only then writes
    the checksum, itself atomically. A reader that sees a library and a checksum of different
    builds finds a mismatch and rebuilds; it never loads a file that is not whole.

    Raises:
        BuildError: the compiler failed or timed out, or a file could not be written.
    """
    try:
        lib_path.parent.mkdir(parents=True, exist_ok=True)
        sweep_stale_builds(lib_path.parent)
        prefix = f".{lib_path.stem}.{_host()}-pid{os.getpid()}."
        with (
            tempfile.TemporaryDirectory(dir=lib_path.parent, prefix=prefix) as d,
            live_temporary(d),
        ):
            for name, text in recipe.generated:
                Path(d, name).write_text(text)
            includes = dict.fromkeys(f"-I{p.parent}" for p in (*recipe.sources, *recipe.headers))
            cmd = [
                cc,
                *CFLAGS,
                *LINK_FLAGS,
                *includes,
                *(f"-D{name}={value}" for name, value in recipe.defines),
                f'-D{KEY_DEFINE}="{lib_path.stem}"',
                # generated files by their names in the build folder (the compiler's working
                # folder): the library's bytes do not depend on the folder's random name
                *(name for name, _ in recipe.generated),
                *(str(p) for p in recipe.sources),
                "-o",
                "lib.so",
                *LIBS,
            ]
            _run_compiler(cmd, d, compile_timeout(recipe))
            out = Path(d, "lib.so")
            with open(out, "rb+") as f:
                os.fsync(f.fileno())
            data = out.read_bytes()
            if _identity(lib_path) not in data:
                raise BuildError(f"the library does not carry its key (its sources define no {KEY_DEFINE})", True)
            sha_tmp = Path(d, "lib.sha256")
            sha_tmp.write_text(hashlib.sha256(data).hexdigest() + "\n")
            os.replace(out, lib_path)  # atomic: a reader sees the old file or the new, whole
            os.replace(sha_tmp, checksum_path(lib_path))
    except OSError as exc:
        raise BuildError(f"{exc.strerror or exc}", remember=False) from None
    with contextlib.suppress(OSError):
        failure_path(lib_path).unlink(missing_ok=True)


_TIMEOUT_FIELD = "timeout_s:"  # a failure marker's line: the seconds a build that ran out of time had


def _failure_text(lib_path: Path, exc: BuildError) -> str:
    """What a failure marker holds: the reason (one line), the library, the timeout it ran out of."""
    lines = [exc.reason, f"library: {lib_path.name}"]
    if exc.timeout is not None:
        lines.append(f"{_TIMEOUT_FIELD} {exc.timeout:g}")
    return "\n".join(lines) + "\n"


def _marker_lines(lib_path: Path) -> list[str] | None:
    """The failure marker's lines (None: there is none)."""
    marker = failure_path(lib_path)
    try:
        if not _regular(marker):
            return ["the failure marker is not a regular file"]
        text = marker.read_text(errors="replace").strip()
    except OSError:
        return None
    return text.splitlines() or ["no reason given"]


def _remembered_failure(lib_path: Path) -> str | None:
    lines = _marker_lines(lib_path)
    return None if lines is None else lines[0]


def _remembered_timeout(lib_path: Path) -> float | None:
    """The seconds a remembered build had when it ran out of time (None: it failed otherwise)."""
    for line in _marker_lines(lib_path) or ():
        if line.startswith(_TIMEOUT_FIELD):
            try:
                return float(line[len(_TIMEOUT_FIELD) :])
            except ValueError:
                return None
    return None


_SWEPT: set[Path] = set()  # the cache folders this process has swept


def sweep_once(folder: Path) -> None:
    """Remove what killed runs left in a cache folder (build folders, temporaries), once per
    process: the first library asked for there sweeps it, cached or not, so leftovers do not
    wait for the next compile, which may never come."""
    if folder in _SWEPT:
        return
    _SWEPT.add(folder)
    removed = sweep_stale_builds(folder) + sweep_stale_parts(folder)
    if removed:
        LOG.debug("removed %d leftovers of killed runs from %s", len(removed), folder)


def library_path(recipe: Recipe, cc: str) -> Path:
    """Where the library of ``recipe`` built by ``cc`` is cached: ``NAME-KEY.so`` (the name
    reduced to letters, digits, ``_``, ``.`` and ``-``: it also goes into a C string)."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", recipe.name) or "library"
    return cache_dir() / f"{name}-{recipe.key(cc)}.so"


# The time of a compile with -O3, measured (gcc 12, 2-core x86-64 VM) for the dynamics kernels of
# the 14 arms of models/ and tests/data (14 to 709 kB of CasADi's C: 0.7 to 55 s) and the SUMT
# stage (50 kB of the package's own C: 4.7 to 7.3 s), fitted by least squares in log space:
# seconds = 0.016 kB_generated^1.23 + 0.12 kB_sources, within 25 % of every measurement.
# Generated straight-line code is cheap per byte but its cost grows faster than its size; the
# package's loops are dearer per byte (-O3 vectorises them).
GENERATED_SECONDS, GENERATED_EXPONENT = 0.016, 1.23  # per kB of generated C, to the power
SOURCE_SECONDS_PER_KB = 0.12  # per kB of the sources and headers


def compile_seconds(recipe: Recipe) -> float:
    """About how long compiling ``recipe`` takes (the rule above: a guide, the machine and the
    compiler change it severalfold)."""
    generated = sum(len(text.encode()) for _, text in recipe.generated) / 1000.0
    sources = (source_bytes(recipe) - 1000.0 * generated) / 1000.0
    return GENERATED_SECONDS * generated**GENERATED_EXPONENT + SOURCE_SECONDS_PER_KB * sources


def source_bytes(recipe: Recipe) -> int:
    """The size of the C a recipe compiles: its generated text, sources and headers."""
    size = sum(len(text.encode()) for _, text in recipe.generated)
    for p in (*recipe.sources, *recipe.headers):
        with contextlib.suppress(OSError):
            size += p.stat().st_size
    return size


@dataclass(frozen=True)
class CompileNotice:
    """A library about to be compiled: :func:`build` logs one to :data:`LOG` (INFO) first."""

    what: str  # the library as the line names it, e.g. "the dynamics kernels of a 6-joint model"
    library: str  # the recipe's name (the dynamics kernels': the model's fingerprint)
    folder: Path  # the cache that keeps it
    source_bytes: int  # the C it compiles
    seconds: float  # about how long it takes (compile_seconds)
    reason: str  # "first use", or why the cached library is rebuilt

    def line(self, what: str | None = None) -> str:
        """``compiling WHAT (first use; cached for later runs in DIR): about N s``."""
        return (
            f"compiling {what or self.what} ({self.reason}; cached for later runs in {self.folder}): "
            f"about {max(1, round(self.seconds))} s"
        )


def _announce(recipe: Recipe, what: str, lib_path: Path, reason: str) -> None:
    if LOG.isEnabledFor(logging.INFO):
        notice = CompileNotice(
            what, recipe.name, lib_path.parent, source_bytes(recipe), compile_seconds(recipe), reason
        )
        LOG.info(notice.line(), extra={"compile_notice": notice})


def require_compiler(fallback: str) -> str | None:
    """:func:`compiler`, with one warning where there is none (``fallback``: what runs instead)."""
    cc = compiler()
    if cc is None:
        warn_once(f"no C compiler found (cc, gcc or clang; or $CC): {fallback}")
    return cc


def build(recipe: Recipe, what: str, fallback: str, notice: str | None = None) -> Path | None:
    """The cached library of ``recipe`` (built if need be), or None after one warning.

    ``what`` names the library in the warnings, ``fallback`` says what runs instead, ``notice``
    names it in the :class:`CompileNotice` logged before a compile (default: ``what``)."""
    cc = require_compiler(fallback)
    if cc is None:
        return None
    try:
        lib_path = library_path(recipe, cc)
    except OSError as exc:  # a source that cannot be read: the installation is broken
        warn_once(f"the sources of {what} cannot be read ({exc}): {fallback}")
        return None
    sweep_once(lib_path.parent)
    damage = _damage(lib_path)
    if damage is None:
        return lib_path
    earlier = _remembered_failure(lib_path)
    retry = None
    if earlier is not None:
        limit, now = _remembered_timeout(lib_path), compile_timeout(recipe)
        if limit is not None and now > limit:  # the compiler is given more time than it ran out of
            retry = f"the earlier build ran out of its {limit:g} s; {COMPILE_TIMEOUT_ENV} gives {now:g} s"
        else:
            more = f", or set {COMPILE_TIMEOUT_ENV} above {limit:g}" if limit is not None else ""
            warn_once(
                f"building {what} with {cc} failed in an earlier run ({earlier}); not retried "
                f"(remove {failure_path(lib_path)} to retry{more}): {fallback}"
            )
            return None
    if damage != "missing":
        warn_once(f"the cached {what.removeprefix('the ')} {lib_path} was damaged ({damage}): rebuilt")
    reason = retry or ("first use" if damage == "missing" else "the cached one was damaged")
    # the warnings' name as the notice's: "the compiled SUMT stage (6 joints)" -> "the SUMT stage for 6 joints"
    label = notice or re.sub(r" \((\d+ joints?)\)$", r" for \1", what.replace("the compiled ", "the ", 1))
    # a compile estimated beyond the bound is asked for (--long), never waited on in silence:
    # without it the fallback runs at once (a 30-joint chain: a 267 s compile, or 13 s in the VM)
    estimate = compile_seconds(recipe)
    if estimate > COMPILE_WAIT_SECONDS and not long_allowed():
        warn_once(
            f"building {what} would take about {duration(estimate)} ({source_bytes(recipe) / 1e6:.2g} MB of C), more "
            f"than the {duration(COMPILE_WAIT_SECONDS)} a command compiles without asking: not built; {fallback} "
            "(pass --long, or set PIPELINE_LONG=1, to build it once, cached for later runs)"
        )
        return None
    _announce(recipe, label, lib_path, reason)
    try:
        _compile_library(cc, recipe, lib_path)
    except BuildError as exc:
        if exc.remember:
            with contextlib.suppress(OutputError):
                write_text(failure_path(lib_path), _failure_text(lib_path, exc))
        warn_once(f"building {what} with {cc} failed ({exc.reason}): {fallback}")
        return None
    return lib_path


def load(recipe: Recipe, what: str, fallback: str, notice: str | None = None) -> ctypes.CDLL | None:
    """:func:`build`, then load the library (None after one warning where it cannot be)."""
    lib_path = build(recipe, what, fallback, notice)
    if lib_path is None:
        return None
    try:
        return ctypes.CDLL(str(lib_path))
    except OSError as exc:
        warn_once(f"loading {what} {lib_path} failed ({exc}): {fallback}")
        return None
