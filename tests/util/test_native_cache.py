"""The compiled-library cache owns its children and its temporaries (issue 23).

On a library of a few lines (compiled in a fraction of a second), through
:mod:`pipeline.util.native` itself:

- the compiler runs in a process group of its own, killed whole at its timeout: a grandchild
  (as ``cc1`` is ``cc``'s) does not outlive the build;
- a build that ran out of time is remembered beside where the library would be (its name, the
  model's fingerprint for the dynamics kernels, and the seconds it had): later builds warn once
  and take the fallback (the dynamics kernels: CasADi's virtual machine, the same numbers,
  slower) without running the compiler, until it is given more time than it ran out of;
- the build folders and temporaries that killed runs left are removed by the next process that
  asks the cache for a library, even one that finds its library cached;
- a damaged cache entry (flipped bytes, truncated, another library copied over it with its
  checksum, a FIFO in place of the library or of its checksum) is rebuilt with one warning, never
  loaded (a truncated library is SIGBUS), never waited on.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
import warnings
from pathlib import Path

import pytest

from pipeline.util import native

SOURCE = """
const char pipeline_library_key[] = "pipeline-library-key:" PIPELINE_LIBRARY_KEY;
int answer(void) { return ANSWER; }
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder, warnings not yet given and no folder swept in this process, the
    system compiler, and the default timeout."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("PIPELINE_CACHE", str(folder))
    monkeypatch.delenv(native.COMPILE_TIMEOUT_ENV, raising=False)
    monkeypatch.setattr(native, "_WARNED", set())
    monkeypatch.setattr(native, "_SWEPT", set())
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("CC", "cc")
    return folder


def _recipe(tmp_path: Path, name: str = "tiny-0123abcd", answer: int = 42) -> native.Recipe:
    source = tmp_path / "tiny.c"
    source.write_text(SOURCE)
    return native.Recipe.of(name, sources=[source], defines={"ANSWER": answer})


def _load(recipe: native.Recipe) -> tuple[object, list[str]]:
    """native.load and the warnings it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lib = native.load(recipe, "the test library", "the fallback runs")
    return lib, [str(w.message) for w in caught]


def _live(pid: int) -> bool:
    """The process runs (a zombie does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _slow_compiler(tmp_path: Path) -> tuple[Path, Path, Path]:
    """A compiler that, while ``slow`` exists, starts a long grandchild and waits for it (as cc
    waits for cc1), and otherwise is cc; it records every run and the pids it started."""
    runs, slow, cc = tmp_path / "runs", tmp_path / "slow", tmp_path / "fakecc"
    cc.write_text(
        "#!/bin/sh\n"
        f'echo run >> "{runs}"\n'
        f'if [ -e "{slow}" ]; then\n'
        f'  echo $$ >> "{tmp_path / "pids"}"\n'
        "  sleep 600 &\n"
        f'  echo $! >> "{tmp_path / "pids"}"\n'
        "  wait\n"
        "fi\n"
        'exec cc "$@"\n'
    )
    cc.chmod(0o755)
    slow.touch()
    return cc, runs, slow


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_a_timed_out_compile_leaves_no_process_and_is_not_retried_until_given_more_time(cache, tmp_path, monkeypatch):
    cc, runs, slow = _slow_compiler(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv(native.COMPILE_TIMEOUT_ENV, "1")
    recipe = _recipe(tmp_path)
    start = time.monotonic()
    lib, said = _load(recipe)
    assert lib is None and len(said) == 1 and "failed (no library within 1 s): the fallback runs" in said[0]
    assert time.monotonic() - start < 20
    shell, grandchild = (int(x) for x in (tmp_path / "pids").read_text().split())
    deadline = time.monotonic() + 5  # an orphan is reaped by init
    while (_live(shell) or _live(grandchild)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _live(shell) and not _live(grandchild)  # the whole group: the sleep too
    # the marker: why, which library (the recipe's name: a model's fingerprint), the seconds it had
    lib_path = native.library_path(recipe, str(cc))
    marker = native.failure_path(lib_path)
    assert sorted(p.name for p in cache.iterdir()) == [marker.name]  # no build folder left
    assert marker.read_text() == f"no library within 1 s\nlibrary: {lib_path.name}\ntimeout_s: 1\n"
    assert lib_path.name.startswith("tiny-0123abcd-")

    # the next process, with the same time: one warning, the compiler not run
    monkeypatch.setattr(native, "_WARNED", set())
    slow.unlink()  # it would now compile: that it is not asked shows in `runs`
    lib, said = _load(recipe)
    assert lib is None and len(said) == 1
    assert f"failed in an earlier run (no library within 1 s); not retried (remove {marker} to retry" in said[0]
    assert f"or set {native.COMPILE_TIMEOUT_ENV} above 1)" in said[0]
    assert runs.read_text().split() == ["run"]

    # more time than it ran out of: built, the marker gone
    monkeypatch.setenv(native.COMPILE_TIMEOUT_ENV, "60")
    lib, said = _load(recipe)
    assert lib is not None and lib.answer() == 42 and said == []
    assert runs.read_text().split() == ["run", "run"] and not marker.exists()


def test_a_build_that_failed_otherwise_is_not_retried_with_more_time(cache, tmp_path, monkeypatch):
    cc = tmp_path / "badcc"
    runs = tmp_path / "runs"
    cc.write_text(f'#!/bin/sh\necho run >> "{runs}"\necho "tiny.c:1: error: broken" >&2\nexit 1\n')
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    recipe = _recipe(tmp_path)
    assert _load(recipe)[0] is None
    monkeypatch.setattr(native, "_WARNED", set())
    monkeypatch.setenv(native.COMPILE_TIMEOUT_ENV, "600")
    lib, said = _load(recipe)
    assert lib is None and len(said) == 1 and "failed in an earlier run (tiny.c:1: error: broken)" in said[0]
    assert native.COMPILE_TIMEOUT_ENV not in said[0]
    assert runs.read_text().split() == ["run"]


def test_leftovers_of_killed_runs_are_swept_by_a_run_whose_library_is_cached(cache, tmp_path, monkeypatch):
    recipe = _recipe(tmp_path)
    lib_path = native.build(recipe, "the test library", "the fallback runs")
    assert lib_path is not None
    ended = subprocess.Popen(["true"])
    ended.wait()
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        key, host = lib_path.stem.rsplit("-", 1)[1], native._host()
        dead = cache / f".rnea-a-{key}.{host}-pid{ended.pid}.abc_1234"  # SIGKILLed mid-compile
        old = cache / f".rnea-b-{key}.{host}-pid{sleeper.pid}.def_5678"  # a pid in use again, but old
        live = cache / f".rnea-c-{key}.{host}-pid{sleeper.pid}.ghi_9012"  # a build in progress
        for d in (dead, old, live):
            d.mkdir()
            (d / "casadi.c").write_text("int x;\n")
        hours = time.time() - 2 * native.STALE_SECONDS
        os.utime(old, (hours, hours))
        part = cache / f".{lib_path.name}.failed.pid{ended.pid}.x1y2.part"  # a marker being written
        part.write_text("")
        monkeypatch.setattr(native, "_SWEPT", set())  # the next process
        compiled = []
        monkeypatch.setattr(native, "_compile_library", lambda *a: compiled.append(a))
        assert native.build(recipe, "the test library", "the fallback runs") == lib_path
        assert compiled == []  # cached: nothing compiled, and still swept
        names = sorted(p.name for p in cache.iterdir())
        assert names == sorted([lib_path.name, native.checksum_path(lib_path).name, live.name])
    finally:
        sleeper.kill()
        sleeper.wait()


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 64):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _damage(kind: str, lib: Path, other: Path) -> None:
    if kind == "flipped bytes":
        _flip(lib)
    elif kind == "truncated":
        with open(lib, "rb+") as f:
            f.truncate(lib.stat().st_size // 3)
    elif kind == "another library":  # copied over it with its checksum
        shutil.copyfile(other, lib)
        shutil.copyfile(native.checksum_path(other), native.checksum_path(lib))
    elif kind == "a FIFO for the library":
        lib.unlink()
        os.mkfifo(lib)
    elif kind == "a FIFO for the checksum":
        native.checksum_path(lib).unlink()
        os.mkfifo(native.checksum_path(lib))
    else:
        raise AssertionError(kind)


@pytest.mark.parametrize(
    "kind",
    ["flipped bytes", "truncated", "another library", "a FIFO for the library", "a FIFO for the checksum"],
)
def test_a_damaged_cache_entry_is_rebuilt_with_one_warning(kind, cache, tmp_path):
    recipe = _recipe(tmp_path, "tiny-0123abcd", 42)
    other = _recipe(tmp_path, "tiny-4567ef01", 7)
    lib = native.build(recipe, "the test library", "the fallback runs")  # built, not loaded here
    other_lib = native.build(other, "the other library", "the fallback runs")
    whole = lib.read_bytes()
    _damage(kind, lib, other_lib)
    result: list = []
    # in a thread: a FIFO read would block for ever; the test must fail, not hang
    worker = threading.Thread(target=lambda: result.append(_load(recipe)), daemon=True)
    worker.start()
    worker.join(60)
    assert not worker.is_alive(), "loading blocked on the damaged entry"
    loaded, said = result[0]
    assert loaded is not None and loaded.answer() == 42  # this library, not the other (7)
    assert len(said) == 1 and "was damaged" in said[0] and "rebuilt" in said[0] and lib.name in said[0], said
    assert lib.is_file() and native._damage(lib) is None
    assert len(lib.read_bytes()) == len(whole)
    assert sorted(p.name for p in cache.iterdir()) == sorted(
        [lib.name, native.checksum_path(lib).name, other_lib.name, native.checksum_path(other_lib).name]
    )


def test_a_compile_estimated_beyond_the_bound_needs_long(cache, tmp_path, monkeypatch):
    """A first compile estimated past COMPILE_WAIT_SECONDS is not started unless long work is
    asked for: one warning with the estimate, the fallback at once (nothing cached, nothing
    remembered as failed, so a later --long builds it); with long work asked for it is built,
    and a large build's timeout is its estimate's multiple."""
    from pipeline.util import waits

    recipe = _recipe(tmp_path)
    monkeypatch.setattr(native, "compile_seconds", lambda r: 1500.0)
    monkeypatch.delenv(waits.LONG_ENV, raising=False)
    lib, said = _load(recipe)
    assert lib is None and len(said) == 1
    assert said[0].startswith("building the test library would take about 25 min (")
    assert "not built; the fallback runs (pass --long" in said[0]
    assert not any(cache.glob("*.so")) and not any(cache.glob("*.failed"))
    assert native.compile_timeout(recipe) == native.TIMEOUT_MARGIN * 1500.0
    monkeypatch.setenv(waits.LONG_ENV, "1")
    lib, said = _load(recipe)
    assert lib is not None and lib.answer() == 42 and said == []


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_a_sigkilled_process_leaves_no_compiler_behind(cache, tmp_path):
    """SIGKILL reaches no handler: the compiler's group leader sees its parent gone and kills the
    group (before, cc and cc1 ran on under init after `timeout -s KILL`)."""
    import signal
    import sys

    cc, _runs, _slow = _slow_compiler(tmp_path)
    recipe_dir = tmp_path / "r"
    recipe_dir.mkdir()
    script = (
        "import sys\n"
        "from pathlib import Path\n"
        "from pipeline.util import native\n"
        f"source = Path({str(recipe_dir / 'tiny.c')!r}); source.write_text({SOURCE!r})\n"
        "native.load(native.Recipe.of('tiny-kill', sources=[source], defines={'ANSWER': 1}), 'x', 'y')\n"
    )
    env = {**os.environ, "CC": str(cc), "PIPELINE_CACHE": str(cache)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    pids = tmp_path / "pids"
    deadline = time.monotonic() + 30
    while (not pids.exists() or len(pids.read_text().split()) < 2) and time.monotonic() < deadline:
        time.sleep(0.05)
    shell, grandchild = (int(x) for x in pids.read_text().split())
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 5
    while (_live(shell) or _live(grandchild)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _live(shell) and not _live(grandchild)
