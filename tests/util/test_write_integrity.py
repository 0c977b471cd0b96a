"""Writes that never replace what they should not (issue 23).

An output path is a regular file or does not exist: a symbolic link is followed (its target gets
the new content, the link keeps pointing where it pointed); a device node, a FIFO, a socket, a
folder, a link loop and an empty path are refused in one line, before any computation where the
path is known early (``--out``). A refused write leaves nothing of the command behind, and the
files an earlier run left at the same paths as they were (``files.all_or_nothing``). The
``.rrd``'s room estimate is near the real file.

Everything here runs as root on the CI machine: a rename over ``/dev/null`` would replace the
machine's ``/dev/null``. The ``no_rename_into_dev`` guard turns such a rename into a failed test
instead, should the checks ever regress.
"""

from __future__ import annotations

import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, ROOT, TASKS

from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.util import files as fileio

TASK = TASKS / "task_a.toml"  # the 2R arm: solved in a fraction of a second
ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason="needs root (device nodes)")


@pytest.fixture(autouse=True)
def no_rename_into_dev(monkeypatch):
    """Fail, rather than replace a node of /dev, if a check regresses."""
    real = os.replace

    def guarded(src, dst, *args, **kwargs):
        if os.path.realpath(dst).startswith("/dev/"):
            raise AssertionError(f"a rename over {dst}")
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", guarded)


@pytest.fixture
def no_solve(monkeypatch):
    """A command that gets as far as preparing its task fails the test: the path is checked first."""
    from pipeline.tasks import experiment

    def prepare(*args, **kwargs):
        raise AssertionError("the task was prepared before --out was checked")

    monkeypatch.setattr(experiment, "prepare", prepare)


def _node(path: str | Path) -> tuple[int, int, int]:
    """What identifies a file system node: its type and permission bits, device, inode."""
    st = os.lstat(path)
    return st.st_mode, st.st_rdev, st.st_ino


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


# ---------------------------------------------------------------------------------------------
# export --out: device nodes, a FIFO, a socket, a link, an empty path
# ---------------------------------------------------------------------------------------------


@ROOT_ONLY
@pytest.mark.parametrize("device", ["/dev/null", "/dev/full"])
def test_export_refuses_a_device_node_and_leaves_it_as_it_was(device, no_solve, capsys):
    before = _node(device)
    assert main(["export", str(TASK), "--out", device]) == 2
    line = _one_error_line(capsys)
    assert line == f"error: --out: {device}: is a character device, not a regular file; refused " + (
        "(only a regular file is replaced)"
    )
    assert stat.S_ISCHR(os.lstat(device).st_mode) and _node(device) == before


@ROOT_ONLY
def test_a_real_process_refuses_a_device_node_of_its_own(tmp_path):
    # a character device like /dev/null (1, 3) made for the test: the command line as a user runs it
    node = tmp_path / "null.csv"
    os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    before = _node(node)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "export", str(TASK), "--out", str(node)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == "", proc.stderr
    assert proc.stderr == f"error: --out: {node}: is a character device, not a regular file; refused " + (
        "(only a regular file is replaced)\n"
    )
    assert _node(node) == before and sorted(tmp_path.iterdir()) == [node]


def test_export_refuses_a_fifo_and_leaves_it_a_fifo(tmp_path, no_solve, capsys):
    fifo = tmp_path / "motion.csv"
    os.mkfifo(fifo)
    before = _node(fifo)
    assert main(["export", str(TASK), "--out", str(fifo)]) == 2
    assert "is a FIFO (named pipe), not a regular file" in _one_error_line(capsys)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and _node(fifo) == before
    assert sorted(tmp_path.iterdir()) == [fifo]


def test_export_refuses_a_socket(tmp_path, no_solve, capsys):
    path = tmp_path / "motion.csv"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.bind(str(path))
        before = _node(path)
        assert main(["export", str(TASK), "--out", str(path)]) == 2
        assert "is a socket, not a regular file" in _one_error_line(capsys)
        assert stat.S_ISSOCK(os.lstat(path).st_mode) and _node(path) == before


def test_export_through_a_symlink_writes_its_target_and_keeps_the_link(tmp_path, capsys):
    target = tmp_path / "data" / "motion.csv"
    target.parent.mkdir()
    target.write_text("an earlier export\n")
    hop = tmp_path / "hop.csv"
    link = tmp_path / "link.csv"
    hop.symlink_to(Path("data") / "motion.csv")  # relative, and a link to a link
    link.symlink_to(hop)
    assert main(["export", str(TASK), "--out", str(link)]) == 0
    capsys.readouterr()
    assert link.is_symlink() and os.readlink(link) == str(hop)
    assert hop.is_symlink() and os.readlink(hop) == str(Path("data") / "motion.csv")
    text = target.read_text()
    assert text.startswith("time [s],joint1.position [rad]") and len(text.splitlines()) == 452  # 0.45 s at 1 kHz
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["data", "hop.csv", "link.csv", "motion.csv"]


@pytest.mark.parametrize(
    ("make", "words"),
    [
        ("loop", "Too many levels of symbolic links"),
        ("dangling", "the link points into a folder that does not exist"),
        ("link to a fifo", "is a FIFO (named pipe)"),
    ],
)
def test_export_refuses_links_that_lead_nowhere_writable(make, words, tmp_path, no_solve, capsys):
    path = tmp_path / "motion.csv"
    if make == "loop":
        path.symlink_to(tmp_path / "other.csv")
        (tmp_path / "other.csv").symlink_to(path)
    elif make == "dangling":
        path.symlink_to(tmp_path / "missing" / "motion.csv")
    else:
        os.mkfifo(tmp_path / "fifo")
        path.symlink_to(tmp_path / "fifo")
    nodes = {p: _node(p) for p in tmp_path.iterdir()}
    assert main(["export", str(TASK), "--out", str(path)]) == 2
    assert words in _one_error_line(capsys)
    assert {p: _node(p) for p in tmp_path.iterdir()} == nodes


@pytest.mark.parametrize(
    "argv",
    [
        ["export", str(TASK), "--out", ""],
        ["simulate", str(TASK), "--out", ""],
        ["standard", str(TASK), "--out", ""],
        ["layout", str(TASK), "--x", "-0.1", "0.1", "2", "--workers", "0", "--out", ""],
    ],
)
def test_an_empty_out_is_refused_in_one_line(argv, tmp_path, monkeypatch, no_solve, capsys):
    # Path("") is ".": simulate wrote its 8 files into the current folder without a word
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert "--out: an empty path; give a" in _one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# the library: every writer goes through atomic_path, which checks what is there
# ---------------------------------------------------------------------------------------------


def _writers():
    """Every kind of writer of the package, each as (name, write(path))."""
    from pipeline.io import figures
    from pipeline.layout.runner import write_parquet

    def png(path):
        fig, ax = figures.plt.subplots()
        ax.plot([0, 1], [0, 1])
        return figures._save(fig, path)

    def parquet(path):
        import pyarrow as pa

        return write_parquet(path, pa.table({"x": [1.0, 2.0]}))

    return [
        ("text", lambda p: fileio.write_text(p, "x\n")),
        ("json", lambda p: fileio.write_json(p, {"x": 1})),
        ("figure", png),
        ("parquet", parquet),
    ]


@pytest.mark.parametrize(("name", "write"), _writers(), ids=[n for n, _ in _writers()])
def test_every_writer_refuses_a_fifo_and_follows_a_link(name, write, tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(fileio.OutputError) as info:
        write(fifo)
    assert "\n" not in str(info.value) and "is a FIFO" in str(info.value) and str(fifo) in str(info.value)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    target, link = tmp_path / "target", tmp_path / "link"
    target.write_bytes(b"old")
    link.symlink_to(target.name)
    write(link)
    assert os.readlink(link) == target.name and target.read_bytes() != b"old" and target.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "link", "target"]  # no temporary left


def test_output_target_names_what_it_refuses(tmp_path):
    with pytest.raises(fileio.OutputError, match="an empty output path"):
        fileio.output_target("")
    with pytest.raises(fileio.OutputError, match="is a folder"):
        fileio.output_target(tmp_path)
    assert fileio.output_target(tmp_path / "new" / "file.csv") == (tmp_path / "new" / "file.csv").resolve()


def test_the_recordings_refuse_a_fifo_before_any_work(tmp_path):
    from pipeline.io import mcap_log, rerun_log

    robot, trajs = _short_experiment()
    for write, name in ((mcap_log.write_mcap, "x.mcap"), (rerun_log.write_rrd, "x.rrd")):
        fifo = tmp_path / name
        os.mkfifo(fifo)
        with pytest.raises(InputError) as info:
            write(fifo, robot, trajs, {"task": "t"})
        assert "is a FIFO" in str(info.value) and "\n" not in str(info.value)
        assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap", "x.rrd"]


# ---------------------------------------------------------------------------------------------
# a refused write removes what the command wrote, and leaves an earlier run's files as they were
# ---------------------------------------------------------------------------------------------


def _short_experiment():
    from pipeline.model.dynamics import MujocoDynamics
    from pipeline.model.robot import load_robot
    from pipeline.trajectory import Trajectory

    robot = load_robot(MODELS / "arm2r.xml")
    t = np.linspace(0.0, 1.0, 21)
    q = np.vstack([np.sin(t), 0.5 * t**2])
    qd = np.vstack([np.cos(t), t])
    qdd = np.vstack([-np.sin(t), np.ones_like(t)])
    tau = MujocoDynamics(robot).torque(q, qd, qdd)
    traj = Trajectory(
        name="plan", t=t, q=q, qd=qd, qdd=qdd, tau=tau, joint_names=tuple(robot.joint_names), ee=np.zeros((3, t.size))
    )
    return robot, [traj]


def _no_room_for_the_rrd(monkeypatch) -> None:
    """The disk has 1 kB free: the .rrd's room check refuses it (the .mcap and layout, written
    first, have no such check and are written)."""
    import shutil

    real = shutil.disk_usage
    monkeypatch.setattr(fileio.shutil, "disk_usage", lambda p: real(p)._replace(free=1024))


def test_a_refused_rrd_leaves_an_earlier_runs_files_as_they_were(tmp_path, monkeypatch):
    from pipeline.io import outputs

    robot, trajs = _short_experiment()
    out = tmp_path / "out"
    earlier = outputs.write(out, "x", robot, trajs, {"task": "earlier"})
    assert {p.suffix for p in earlier} == {".mcap", ".json", ".rrd", ".png"}
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    _no_room_for_the_rrd(monkeypatch)
    with pytest.raises(InputError) as info:
        outputs.write(out, "x", robot, trajs, {"task": "later"})
    assert "x.rrd: the Rerun recording needs about" in str(info.value) and "\n" not in str(info.value)
    # the .mcap and .foxglove.json of this call were never put in place: the earlier ones are
    # there, byte for byte, and no temporary is left
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    fresh = tmp_path / "fresh"
    with pytest.raises(InputError):
        outputs.write(fresh, "x", robot, trajs, {"task": "later"})
    assert not fresh.exists()  # nothing, not even the folder the refused write made


def test_simulate_refused_at_its_rrd_writes_nothing_and_keeps_the_earlier_run(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(TASK), "--out", str(out)]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"task_a.mcap", "task_a.foxglove.json", "task_a.rrd"} <= set(before)
    _no_room_for_the_rrd(monkeypatch)
    assert main(["simulate", str(TASK), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"error: {out / 'task_a.rrd'}: the Rerun recording needs about"), err
    assert "Traceback" not in "\n".join(err)
    # the new .mcap, .foxglove.json and figures were never put in place: the earlier run's are
    # there as they were (each run's MCAP differs: its start time), and no temporary is left
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    fresh = tmp_path / "fresh"
    assert main(["simulate", str(TASK), "--out", str(fresh)]) == 2
    capsys.readouterr()
    assert not fresh.exists()  # nothing, not even the folder the refused write made


RESULTS = (".parquet", ".png", ".rrd", "summary.json")  # a layout study's results (beside its chunks)


def test_a_layout_refused_at_its_rrd_keeps_the_earlier_results_and_its_chunks(tmp_path, monkeypatch, capsys):
    out = tmp_path / "study"
    argv = ["layout", str(TASK), "--x", "-0.1", "0.1", "2", "--no-standard", "--workers", "0", "--out", str(out)]
    assert main(argv) == 0
    capsys.readouterr()

    def results_of(folder):  # study.json, like the chunks, is the state --resume goes on from
        return {p.name: (p.stat().st_ino, p.read_bytes()) for p in folder.iterdir() if p.name.endswith(RESULTS)}

    results = results_of(out)
    assert {"layout.parquet", "summary.json", "layout.rrd", "objective.png"} <= set(results)
    _no_room_for_the_rrd(monkeypatch)
    assert main([*argv, "--resume"]) == 2
    assert "layout.rrd: the Rerun recording needs about" in _one_error_line_last(capsys)
    # the table, maps and summary of this run were held back with the recording: the earlier
    # run's are there as they were, not even replaced by equal bytes (the same inodes); the
    # chunks (the state --resume goes on from) stay
    assert results_of(out) == results
    assert len(list((out / "chunks").glob("chunk-*.parquet"))) == 1


def _one_error_line_last(capsys) -> str:
    """The command's one error line, after its progress lines."""
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "Traceback" not in err and err.strip().splitlines()[-1] == errors[0], err
    return errors[0]


def test_a_rename_that_fails_half_way_puts_the_earlier_files_back(tmp_path, monkeypatch):
    a, b, c = (tmp_path / n for n in ("a", "b", "c"))
    a.write_text("old a")
    b.write_text("old b")
    real = os.replace

    def fail_at_c(src, dst, *args, **kwargs):
        if Path(dst) == c:
            raise OSError(28, "No space left on device")
        return real(src, dst, *args, **kwargs)

    with pytest.raises(fileio.OutputError, match="No space left on device"), fileio.all_or_nothing():
        fileio.write_text(a, "new a")
        fileio.write_text(b, "new b")
        fileio.write_text(c, "new c")
        assert a.read_text() == "old a"  # held back until the end
        monkeypatch.setattr(os, "replace", fail_at_c)
    assert a.read_text() == "old a" and b.read_text() == "old b" and not c.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]


# ---------------------------------------------------------------------------------------------
# the .rrd's room: near the real file
# ---------------------------------------------------------------------------------------------


def _moving(robot, name: str, N: int, seed: int, analytic: bool = False):
    from pipeline.trajectory import Trajectory

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, N)
    a = rng.uniform(-1.0, 1.0, (robot.n, 1))
    q = a * np.sin(np.pi * t)
    qd = a * np.pi * np.cos(np.pi * t)
    qdd = -a * np.pi**2 * np.sin(np.pi * t)
    extra = {"tau_analytic": rng.standard_normal((robot.n, N))} if analytic else {}
    return Trajectory(
        name=name,
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=rng.standard_normal((robot.n, N)),  # random: compresses least
        joint_names=tuple(robot.joint_names),
        ee=np.vstack([np.cos(t), np.sin(t), t]),
        **extra,
    )


@pytest.mark.parametrize(("model", "count", "samples"), [("arm2r.xml", 1, 401), ("puma560.xml", 2, 401)])
def test_the_rrd_room_estimate_is_near_the_real_file(model, count, samples, tmp_path, monkeypatch):
    from pipeline.io import rerun_log
    from pipeline.model.robot import load_robot

    robot = load_robot(MODELS / model)
    trajs = [_moving(robot, f"t{i}", samples, i, analytic=i == 1) for i in range(count)]
    asked = []
    real = rerun_log.require_room
    monkeypatch.setattr(rerun_log, "require_room", lambda p, need, what: (asked.append(need), real(p, need, what)))
    size = rerun_log.write_rrd(tmp_path / "x.rrd", robot, trajs, {"task": "t"}).stat().st_size
    # measured 1.3-1.7 times the file on 72 recordings (the old rule: 10-20 times)
    assert 1.1 * size <= asked[0] <= 2.0 * size, (asked[0], size)
