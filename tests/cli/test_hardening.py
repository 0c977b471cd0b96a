"""Hardening (issue 15): nothing half-written, nothing stale.

- ``reproduce`` interrupted by SIGINT, SIGTERM and SIGKILL at several moments over an earlier
  complete output: ``manifest.json`` is absent or true of every file it lists; a rerun leaves no
  ``.part`` file and a true manifest; two runs into one folder at once do not mix.
- ``.rrd`` and ``.mcap`` files are read back before their rename: a file cut short is refused
  with one line (exit 2) and nothing is left under the final name.
- The compiled-kernel cache: a truncated library is rebuilt (never loaded: SIGBUS), also when
  two processes build the same kernel at once.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, ROOT, TASKS

from pipeline.errors import InputError
from pipeline.util import files as fileio

PYTHON = sys.executable


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("SOURCE_DATE_EPOCH", None)  # each run's MCAP differs: a stale manifest shows
    env.update(extra)
    return env


# ---------------------------------------------------------------------------------------------
# the manifest after interruptions
# ---------------------------------------------------------------------------------------------


def _manifest_problems(out: Path) -> list[str]:
    """What is wrong with ``out/manifest.json`` (absent is fine): files missing or different."""
    path = out / "manifest.json"
    if not path.exists():
        return []
    manifest = json.loads(path.read_text())
    problems = []
    for entry in manifest["files"]:
        f = out / entry["file"]
        if not f.is_file():
            problems.append(f"{entry['file']}: listed but missing")
        elif f.stat().st_size != entry["bytes"] or fileio.sha256(f) != entry["sha256"]:
            problems.append(f"{entry['file']}: differs from the manifest")
    return problems


def _reproduce(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [PYTHON, "-m", "pipeline", "reproduce", "--quick", "--out", str(out)],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _first_new_file(out: Path, since: float, proc: subprocess.Popen, timeout: float = 60) -> None:
    """Wait until a file in ``out`` (not the manifest) was replaced after ``since``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        for f in out.iterdir():
            try:
                if f.name != "manifest.json" and not f.name.endswith(".part") and f.stat().st_mtime > since:
                    return
            except FileNotFoundError:
                pass
        time.sleep(0.005)


def _complete(out: Path) -> None:
    proc = _reproduce(out)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert not list(out.rglob("*.part")), "a .part file survived a complete run"
    assert (out / "manifest.json").exists()
    assert _manifest_problems(out) == []


# (signal, when): seconds after the start, or "file" = as soon as a first output was replaced
KILLS = [
    (signal.SIGINT, 1.0),
    (signal.SIGTERM, "file"),
    (signal.SIGKILL, "file"),
    (signal.SIGKILL, 3.0),
]


def test_reproduce_interrupted_leaves_no_stale_manifest(tmp_path):
    out = tmp_path / "out"
    _complete(out)  # an earlier complete output: its manifest would turn stale
    before = json.loads((out / "manifest.json").read_text())
    hit_while_writing = 0
    for sig, when in KILLS:
        start = time.time()
        proc = _reproduce(out)
        if when == "file":
            _first_new_file(out, start, proc)
            hit_while_writing += proc.poll() is None
        else:
            time.sleep(when)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        # at any moment, the imports included (pipeline/__main__.py handles both signals first)
        assert proc.returncode in (0, -sig, 128 + sig), (sig, when, proc.returncode, err)
        if sig != signal.SIGKILL:
            errors = [line for line in err.splitlines() if line.startswith("error:")]
            assert "Traceback" not in err and len(errors) <= 1, err  # besides the progress lines
        assert _manifest_problems(out) == [], (sig.name, when)
    assert hit_while_writing >= 1, "no kill landed while files were being replaced"
    _complete(out)
    after = json.loads((out / "manifest.json").read_text())
    assert {e["file"] for e in after["files"]} == {e["file"] for e in before["files"]}


def _before_the_first_handler(err: str) -> bool:
    """The signal landed before pipeline/__main__.py's first line could install its handlers: in
    the interpreter's own start (site, runpy) or in ``python -m``'s import of the package itself
    (pipeline/__init__.py, which imports nothing heavy: about 15 ms)."""
    if "Fatal Python error: init_import_site" in err:
        return True
    if "Traceback" not in err:
        return False
    frames = re.findall(r'File "([^"]+)"', err)
    project = [f for f in frames if f.startswith(str(ROOT / "pipeline"))]
    early = (str(ROOT / "pipeline" / "__init__.py"), str(ROOT / "pipeline" / "version.py"))
    return all(f in early for f in project)


def test_a_signal_at_any_moment_of_the_start_ends_in_one_line(tmp_path):
    # the start is the fragile part: imports of numpy, casadi, mujoco (its compiled module turns
    # a KeyboardInterrupt into "ImportError: initialization failed"), the model's compilation
    task = ROOT / "tasks" / "task_puma560.toml"
    for i, delay in enumerate((0.05, 0.15, 0.3, 0.5, 0.8, 1.2, 1.8)):
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
        proc = subprocess.Popen(
            [PYTHON, "-m", "pipeline", "simulate", str(task), "--out", str(tmp_path / f"run{i}")],
            cwd=ROOT,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(delay)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        if _before_the_first_handler(err):
            continue
        # -sig: seen under load after the one "error: interrupted" line; CPython ends by SIGINT itself
        # when its unhandled-KeyboardInterrupt flag was set (by code run through PyRun_String, as C
        # extensions' imports do), even if the exception was caught later; a shell sees 128 + sig
        assert proc.returncode in (0, -sig, 128 + sig), (sig.name, delay, proc.returncode, err)
        assert "Traceback" not in err, (sig.name, delay, err)
        assert len([line for line in err.splitlines() if line.startswith("error:")]) <= 1, err
        assert not list(tmp_path.rglob("*.part")), (sig.name, delay)


def test_two_reproduce_runs_into_one_folder(tmp_path):
    out = tmp_path / "out"
    procs = [_reproduce(out) for _ in range(2)]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(rc for rc, _, _ in results)
    assert codes in ([0, 0], [0, 2]), results
    for rc, _, err in results:
        assert "Traceback" not in err
        if rc == 2:
            lines = err.strip().splitlines()
            assert lines[-1].startswith("error: ") and "another reproduce" in lines[-1], err
    assert not list(out.rglob("*.part"))
    assert (out / "manifest.json").exists()
    assert _manifest_problems(out) == []


def test_folder_lock_is_exclusive_and_released(tmp_path):
    with fileio.exclusive_folder(tmp_path / "d", "another reproduce"):
        code = (
            "import sys; from pipeline.util.files import exclusive_folder\n"
            "try:\n    with exclusive_folder(sys.argv[1], 'another reproduce'): pass\n"
            "except Exception as e: print(e); sys.exit(2)\n"
        )
        busy = subprocess.run([PYTHON, "-c", code, str(tmp_path / "d")], env=_env(), capture_output=True, text=True)
        assert busy.returncode == 2 and "another reproduce is writing" in busy.stdout
    free = subprocess.run([PYTHON, "-c", code, str(tmp_path / "d")], env=_env(), capture_output=True, text=True)
    assert free.returncode == 0, free.stdout + free.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["d"] and not list((tmp_path / "d").iterdir())


# ---------------------------------------------------------------------------------------------
# .rrd and .mcap read back before their rename
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def logged():
    from pipeline.model.robot import load_robot
    from pipeline.trajectory import Trajectory

    robot = load_robot(MODELS / "arm2r.xml")
    t = np.linspace(0.0, 1.0, 21)
    q = np.vstack([np.sin(t), 0.5 * t**2])
    qd = np.vstack([np.cos(t), t])
    qdd = np.vstack([-np.sin(t), np.ones_like(t)])
    from pipeline.model.dynamics import MujocoDynamics

    tau = MujocoDynamics(robot).torque(q, qd, qdd)
    ee = np.zeros((3, t.size))
    traj = Trajectory(name="plan", t=t, q=q, qd=qd, qdd=qdd, tau=tau, joint_names=tuple(robot.joint_names), ee=ee)
    return robot, [traj]


def _truncating_atomic_path(module, monkeypatch, keep: float = 0.5):
    """``atomic_path`` for ``module`` whose body's file is cut to ``keep`` of its size before
    the verification runs, as a full disk that the writer did not report would leave it."""
    real = fileio.atomic_path

    def atomic_path(path, verify=None):
        def cut_then_verify(tmp: Path) -> None:
            size = tmp.stat().st_size
            with open(tmp, "rb+") as f:
                f.truncate(int(size * keep))
            assert verify is not None, "written without a read-back"
            verify(tmp)

        return real(path, cut_then_verify)

    monkeypatch.setattr(module, "atomic_path", atomic_path)


@pytest.mark.parametrize("kind", ["rrd", "mcap"])
@pytest.mark.parametrize("keep", [0.0, 0.5, 0.99])
def test_a_recording_cut_short_is_refused(kind, keep, logged, tmp_path, monkeypatch):
    from pipeline.io import mcap_log, rerun_log

    robot, trajs = logged
    module, write = (rerun_log, rerun_log.write_rrd) if kind == "rrd" else (mcap_log, mcap_log.write_mcap)
    target = tmp_path / f"x.{kind}"
    write(target, robot, trajs, {"task": "t"})  # whole: verified and in place
    good = target.read_bytes()
    _truncating_atomic_path(module, monkeypatch, keep)
    with pytest.raises(InputError) as info:
        write(target, robot, trajs, {"task": "t"})
    message = str(info.value)
    assert "\n" not in message and str(target) in message, message
    assert target.read_bytes() == good  # the earlier file is untouched
    assert [p.name for p in tmp_path.iterdir()] == [target.name]  # no temporary left


def test_a_cut_short_rrd_is_refused_fresh(logged, tmp_path, monkeypatch):
    from pipeline.io import rerun_log

    robot, trajs = logged
    _truncating_atomic_path(rerun_log, monkeypatch, 0.9)
    with pytest.raises(InputError):
        rerun_log.write_rrd(tmp_path / "x.rrd", robot, trajs, {})
    assert list(tmp_path.iterdir()) == []


def test_verifiers_accept_whole_files(logged, tmp_path):
    from pipeline.io import mcap_log, rerun_log

    robot, trajs = logged
    rerun_log.verify_rrd(rerun_log.write_rrd(tmp_path / "a.rrd", robot, trajs, {}))
    p = mcap_log.write_mcap(tmp_path / "a.mcap", robot, trajs, {})
    with pytest.raises(OSError, match="messages"):  # the counts are checked, not only the format
        mcap_log.verify_mcap(p, messages=10**6, metadata=0, attachments=0)


def test_an_rrd_without_room_on_its_disk_is_refused_before_it_is_written(logged, tmp_path, monkeypatch):
    # the Rerun SDK blocks for ever on a full disk (below): the room is checked first

    from pipeline.io import rerun_log

    robot, trajs = logged
    full = shutil.disk_usage(tmp_path)._replace(free=1024)
    monkeypatch.setattr(fileio.shutil, "disk_usage", lambda _p: full)
    with pytest.raises(InputError) as info:
        rerun_log.write_rrd(tmp_path / "x.rrd", robot, trajs, {})
    assert "\n" not in str(info.value) and "free" in str(info.value) and "x.rrd" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_disk_full_on_a_small_tmpfs(logged, tmp_path):
    """A real full disk where the machine lets us mount one (root, no container limits).

    Only the MCAP here; the ``.rrd`` on a filling disk (where the Rerun SDK may block for ever)
    is the test below.
    """
    from pipeline.io import mcap_log

    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        robot, trajs = logged
        (mnt / "filler").write_bytes(b"\0" * (56 * 1024))  # 8 kB left: less than the file
        for write, name in ((mcap_log.write_mcap, "x.mcap"),):
            with pytest.raises(InputError) as info:
                write(mnt / name, robot, trajs, {})
            assert "\n" not in str(info.value)
            assert not (mnt / name).exists()
        assert [p.name for p in mnt.iterdir()] == ["filler"]
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


# ---------------------------------------------------------------------------------------------
# the compiled-kernel cache
# ---------------------------------------------------------------------------------------------

KERNEL_SCRIPT = """
import sys
import numpy as np
from pipeline.model.dynamics import MujocoDynamics, rnea_dynamics
from pipeline.model.robot import load_robot

robot = load_robot(sys.argv[1])
dyn = rnea_dynamics(robot)
rng = np.random.default_rng(3)
q, qd, qdd = (rng.uniform(-2, 2, (robot.n, 50)) for _ in range(3))
err = np.max(np.abs(dyn.torque(q, qd, qdd) - MujocoDynamics(robot).torque(q, qd, qdd)))
print(dyn.backend, err)
"""

KERNEL_MODEL = ROOT / "tests" / "data" / "arm2r_short.xml"


def _kernel_run(cache: Path, background: bool = False):
    cmd = [PYTHON, "-c", KERNEL_SCRIPT, str(KERNEL_MODEL)]
    env = _env(PIPELINE_CACHE=str(cache))
    if background:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)


def _check_kernel_output(rc: int, stdout: str, stderr: str) -> None:
    assert rc == 0, stderr  # a truncated library loaded would be -SIGBUS
    backend, err = stdout.split()
    assert backend == "c", stderr
    assert float(err) < 1e-9


def _libraries(cache: Path) -> list[Path]:
    return sorted(cache.glob("*.so"))


@pytest.mark.parametrize("damage", ["truncate", "checksum", "no-checksum"])
def test_a_damaged_cached_kernel_is_rebuilt(tmp_path, damage):
    from pipeline.model.kernels import checksum_path

    cache = tmp_path / "cache"
    r = _kernel_run(cache)
    _check_kernel_output(r.returncode, r.stdout, r.stderr)
    (lib,) = _libraries(cache)
    whole = lib.read_bytes()
    assert checksum_path(lib).read_text().strip() == fileio.sha256(lib)
    if damage == "truncate":
        with open(lib, "rb+") as f:
            f.truncate(len(whole) // 3)
    elif damage == "checksum":
        checksum_path(lib).write_text("0" * 64 + "\n")
    else:
        checksum_path(lib).unlink()
    r = _kernel_run(cache)
    _check_kernel_output(r.returncode, r.stdout, r.stderr)
    assert _libraries(cache) == [lib]
    assert checksum_path(lib).read_text().strip() == fileio.sha256(lib)
    assert lib.stat().st_size == len(whole)


def test_two_processes_build_one_kernel_at_once(tmp_path):
    from pipeline.model.kernels import checksum_path

    cache = tmp_path / "cache"
    procs = [_kernel_run(cache, background=True) for _ in range(2)]
    for p in procs:
        out, err = p.communicate(timeout=300)
        _check_kernel_output(p.returncode, out, err)
    (lib,) = _libraries(cache)
    assert checksum_path(lib).read_text().strip() == fileio.sha256(lib)
    assert sorted(p.name for p in cache.iterdir()) == sorted([lib.name, checksum_path(lib).name])


def _command_runs(monkeypatch, func) -> None:
    """Make every command of pipeline.cli.main run ``func(args)`` instead of its own."""
    from pipeline import cli

    parser = cli.build_parser()
    real_parse = parser.parse_args

    def parse(argv):
        args = real_parse(argv)
        args.func = func
        return args

    monkeypatch.setattr(parser, "parse_args", parse)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)


@pytest.mark.parametrize("signal_kind", ["interrupt", "terminate"])
def test_a_signal_inside_an_extensions_import_ends_in_one_line(signal_kind, monkeypatch, capsys):
    # CI caught this: Ctrl-C while mujoco's compiled module initialised (imported lazily by a
    # command) came out as "ImportError: initialization failed" with a traceback and exit 1
    from pipeline import cli

    interrupt = KeyboardInterrupt() if signal_kind == "interrupt" else cli.Terminated()

    def lazy_import(args):
        try:
            raise interrupt
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc

    _command_runs(monkeypatch, lazy_import)
    code = cli.main(["solve", str(ROOT / "tasks" / "task_a.toml")])
    err = capsys.readouterr().err
    assert code == (130 if signal_kind == "interrupt" else 128 + signal.SIGTERM)
    assert err.strip() == ("error: interrupted" if signal_kind == "interrupt" else "error: terminated")


def test_an_import_error_of_its_own_is_not_taken_for_a_signal(monkeypatch):
    from pipeline import cli

    def broken(args):
        raise ImportError("no module named nothing")

    _command_runs(monkeypatch, broken)
    with pytest.raises(ImportError):
        cli.main(["solve", str(ROOT / "tasks" / "task_a.toml")])


# ---------------------------------------------------------------------------------------------
# a signal inside a long foreign call
# ---------------------------------------------------------------------------------------------

_STUCK = """
import signal, sys, time
from pathlib import Path
from pipeline.cli import watchdog
from pipeline.util import files
with watchdog.watching():
    with files.atomic_path(Path(sys.argv[1])) as tmp:
        tmp.write_text("half")
        # a foreign call that neither returns nor lets Python's handler act (as a long compiled
        # SUMT stage or BLAS call): the handler here only swallows the signal
        signal.signal(signal.SIGINT, lambda *a: None)
        print("ready", flush=True)
        time.sleep(60)
"""


def test_the_watchdog_ends_a_command_stuck_in_a_foreign_call(tmp_path):
    target = tmp_path / "out.txt"
    proc = subprocess.Popen(
        [PYTHON, "-c", _STUCK, str(target)],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "ready"
    start = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    took = time.monotonic() - start
    assert proc.returncode == 130 and err.strip() == "error: interrupted", (proc.returncode, err)
    assert took < 30, took  # the grace (3 s) plus a loaded machine's slack, not the 60 s call
    assert not target.exists() and not list(tmp_path.glob("*.part")), list(tmp_path.iterdir())


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_a_solver_swallowed_is_raised_after_it(signum):
    from pipeline import cli
    from pipeline.util.interrupts import raised_after

    previous = signal.signal(signal.SIGTERM, cli._terminate)
    try:
        swallowed = []
        with pytest.raises(KeyboardInterrupt) as caught, raised_after():
            try:  # what CasADi does with an exception raised in IPOPT's callbacks
                os.kill(os.getpid(), signum)
                time.sleep(1.0)
            except KeyboardInterrupt as exc:
                swallowed.append(exc)
        assert len(swallowed) == 1
        assert isinstance(caught.value, cli.Terminated) == (signum == signal.SIGTERM)
    finally:
        signal.signal(signal.SIGTERM, previous)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_collocation_stopped_by_a_signal_prints_no_result(signum):
    # IPOPT stops at a signal and returned as a failed solve: collocate printed its JSON, exit 1
    task = ROOT / "tasks" / "task_panda.toml"
    proc = subprocess.Popen(
        [PYTHON, "-m", "pipeline", "collocate", str(task), "--mesh", "400", "--json"],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(4.0)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode in (-signum, 128 + signum), (proc.returncode, err)
    assert out == "" and "Traceback" not in err
    assert [line for line in err.splitlines() if line.startswith("error:")] == [
        "error: terminated" if signum == signal.SIGTERM else "error: interrupted"
    ], err


_RRD_ON_A_FULL_DISK = """
import sys
from pathlib import Path
from pipeline.io import mcap_log, rerun_log
rerun_log.require_room = lambda *a, **k: None  # the room check would refuse before writing
rerun_log.WRITE_SECONDS = 2.0
mcap_log.write_mcap = lambda path, *a, **k: Path(path)  # only the .rrd meets the full disk
from pipeline.cli import main
sys.exit(main(["simulate", sys.argv[1], "--out", sys.argv[2]]))
"""


def test_an_rrd_on_a_disk_that_fills_ends_in_one_line(tmp_path):
    # the Rerun SDK, when the disk fills during its write, fails, or blocks for ever in save(), a
    # log call or disconnect() (seen: at random) and again at the interpreter's exit
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        for run in range(3):
            (mnt / "filler").write_bytes(b"\0" * (24 * 1024))
            out = mnt / f"out{run}"
            proc = subprocess.run(
                [PYTHON, "-c", _RRD_ON_A_FULL_DISK, str(ROOT / "tasks" / "task_a.toml"), str(out)],
                cwd=ROOT,
                env=_env(RUST_LOG="off"),
                capture_output=True,
                text=True,
                timeout=120,
            )
            # simulate's one line on its integrator and step, then the error
            lines = [x for x in proc.stderr.strip().splitlines() if not x.startswith("simulate: rk4, dt = ")]
            assert proc.returncode == 2 and len(lines) == 1, proc.stderr
            assert lines[0].startswith(f"error: {out / 'task_a.rrd'}: cannot be written"), proc.stderr
            assert not out.exists()  # nothing of the refused write: not even the folder it made
            (mnt / "filler").unlink()
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def test_a_layout_estimated_beyond_the_bound_needs_long(tmp_path, capsys):
    """A 1000 x 1000 grid (13 h at one placement in 0.05 s) is refused in one line with its
    estimate before any placement runs, and nothing is written."""
    from pipeline.cli import main

    out = tmp_path / "big"
    argv = ["layout", str(TASKS / "task_a.toml"), "--x", "-0.2", "0.1", "1000", "--z", "-0.1", "0.1", "1000"]
    code = main([*argv, "--workers", "0", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("error: layout of 1000000 placements: about ")
    assert "pass --long" in err[-1] and not out.exists()


@pytest.mark.parametrize("command", ["simulate", "standard"])
def test_a_fifo_where_an_output_goes_is_refused_before_any_work(tmp_path, capsys, command):
    """simulate / standard --out DIR with a FIFO at one of the files they would write: one line,
    exit 2, before the replay or the plan (not at the write, after the work), the FIFO untouched."""
    from pipeline.cli import main

    out = tmp_path / "out"
    out.mkdir()
    stem = "task_a" if command == "simulate" else "task_a_standard"
    fifo = out / f"{stem}.rrd"
    os.mkfifo(fifo)
    code = main([command, str(TASKS / "task_a.toml"), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and str(fifo) in err[0], err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and sorted(out.iterdir()) == [fifo]


def test_a_refused_write_removes_the_folder_it_made(logged, tmp_path, monkeypatch):
    """An experiment's files refused on a full disk (the .rrd's room checked first) leave nothing:
    not the .mcap written before it, nor the --out folder the write created."""

    from pipeline.io import outputs

    robot, trajs = logged
    real = shutil.disk_usage

    def room(path):
        usage = real(tmp_path)
        return usage._replace(free=1024) if "out" in str(path) else usage

    monkeypatch.setattr(fileio.shutil, "disk_usage", room)
    out = tmp_path / "out"
    with pytest.raises(InputError):
        outputs.write(out, "x", robot, trajs, {}, outputs.RECORDINGS)
    assert not out.exists() and list(tmp_path.iterdir()) == []
    kept = tmp_path / "kept"
    kept.mkdir()  # a folder that was there stays, empty
    with pytest.raises(InputError):
        outputs.write(kept / "out", "x", robot, trajs, {}, outputs.RECORDINGS)
    assert kept.is_dir() and list(kept.iterdir()) == []


def test_a_result_relabelled_to_the_task_s_base_is_refused_by_its_own_value(tmp_path, capsys):
    """A half-cosine result relabelled ``cubic`` and replayed on a cubic copy of its task: the
    fields agree with the task, the motion is another (effort 1446.8 where the file says 1494.3);
    its saved value, recomputed from its own motion, gives it away."""
    from pipeline.cli import main

    assert main(["solve", str(TASKS / "task_a.toml"), "--json"]) == 0
    saved = json.loads(capsys.readouterr().out)
    saved["base"] = "cubic"
    result = tmp_path / "relabelled.json"
    result.write_text(json.dumps(saved))
    task = tmp_path / "task_a_cubic.toml"
    text = (TASKS / "task_a.toml").read_text().replace('base = "half-cosine"', 'base = "cubic"')
    task.write_text(text.replace('"../models/arm2r.xml"', f'"{ROOT / "models" / "arm2r.xml"}"'))
    for argv in (["simulate", str(task), "--result", str(result)], ["export", str(result), "--task", str(task)]):
        assert main([*argv, "--out", str(tmp_path / "out.csv")] if argv[0] == "export" else argv) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()[-1:]
        assert "objective_value: 1494.31" in line and "the file does not describe one motion" in line, line
    assert not (tmp_path / "out.csv").exists()


def test_a_bench_estimated_beyond_the_bound_needs_long(capsys, monkeypatch):
    """A benchmark estimated past the bound is refused in one line with its estimate before any
    solve; with --long it would start (the estimate is the bench's own, here made long)."""
    from pipeline import bench
    from pipeline.bench.estimate import Estimate
    from pipeline.cli import main
    from pipeline.util import waits

    monkeypatch.delenv(waits.LONG_ENV, raising=False)
    monkeypatch.setattr(bench, "estimate", lambda *a, **k: Estimate(5000.0, 1, 1, 0, 0, False))
    monkeypatch.setattr(bench, "run", lambda *a, **k: pytest.fail("the bench ran"))
    assert main(["bench", "--task", str(TASKS / "task_a.toml"), "--no-layout"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: bench: about 1 h 23 min (") and "pass --long" in line
