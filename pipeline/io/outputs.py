"""The writers, behind one registry: what an experiment's trajectories become on disk (the MCAP
log with its Foxglove layout, the Rerun recording, figures) and the manifest of an output
folder. The command line, the report and the layout study all write through :func:`write`, so a
new format is one :class:`Writer` here; exports of one motion sampled at a controller's rate
(csv, npz, json, ROS JointTrajectory) are :mod:`pipeline.io.export`'s ``FORMATS``.

:func:`write` is all or nothing: every file is renamed into place only when all writers have
finished; when one fails (a full disk, a refused path), none is, so a refused command leaves
nothing half done behind and an earlier run's files as they were.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.model.robot import Robot
from pipeline.trajectory import Trajectory
from pipeline.util import files as fileio
from pipeline.version import __version__

SAMPLES = 401  # samples of a planned motion in figures and logs
MANIFEST = "manifest.json"

WriteFn = Callable[[Path, str, Robot, list[Trajectory], dict], list[Path]]


@dataclass(frozen=True)
class Writer:
    """One output format of an experiment: ``write(out_dir, stem, robot, trajectories,
    metadata)`` writes its files (named after ``stem``) and returns their paths."""

    name: str
    description: str
    write: WriteFn


def _mcap(out_dir: Path, stem: str, robot: Robot, trajectories: list[Trajectory], metadata: dict) -> list[Path]:
    from pipeline.io import mcap_log

    return [mcap_log.write_mcap(out_dir / f"{stem}.mcap", robot, trajectories, metadata)]


def _foxglove(out_dir: Path, stem: str, robot: Robot, trajectories: list[Trajectory], metadata: dict) -> list[Path]:
    from pipeline.io import foxglove

    return [foxglove.write_foxglove_layout(out_dir / f"{stem}.foxglove.json", robot, trajectories)]


def _rrd(out_dir: Path, stem: str, robot: Robot, trajectories: list[Trajectory], metadata: dict) -> list[Path]:
    from pipeline.io import rerun_log

    return [rerun_log.write_rrd(out_dir / f"{stem}.rrd", robot, trajectories, metadata)]


def _figures(out_dir: Path, stem: str, robot: Robot, trajectories: list[Trajectory], metadata: dict) -> list[Path]:
    """Joint displacements and torques of every trajectory, one figure per joint and quantity,
    and the end-effector paths (xz; xy where the path leaves the plane)."""
    from pipeline.io import figures

    files = []
    curves = [(t.name, t) for t in trajectories]
    for j, name in enumerate(robot.joint_names):
        slide = robot.joint_kinds[j] == "slide"
        for quantity in ("q", "tau"):
            files.append(
                figures.joint_plot(
                    out_dir / f"{stem}_{name}_{quantity}.png", f"{stem}: {name}", curves, j, quantity, slide
                )
            )
    ee = np.concatenate([t.ee for t in trajectories], axis=1)
    spread = np.ptp(ee, axis=1) if np.all(np.isfinite(ee)) else None  # no end-effector point: no path
    for plane in figures.PLANES if spread is not None else ():
        if plane == "xz" or (plane == "xy" and spread[1] > 1e-6):
            files.append(
                figures.path_plot(out_dir / f"{stem}_paths_{plane}.png", f"{stem}: end-effector paths", curves, plane)
            )
    return files


WRITERS: dict[str, Writer] = {
    w.name: w
    for w in (
        Writer("mcap", "MCAP log with Foxglove's messages (<stem>.mcap)", _mcap),
        Writer("foxglove", "the Foxglove layout that shows it (<stem>.foxglove.json)", _foxglove),
        Writer("rrd", "Rerun recording (<stem>.rrd)", _rrd),
        Writer("figures", "joint displacements, torques and end-effector paths (<stem>_*.png)", _figures),
    )
}
RECORDINGS = ("mcap", "foxglove", "rrd")  # the logs of an experiment
EVERYTHING = (*RECORDINGS, "figures")


def planned_files(out_dir: Path, stem: str, robot: Robot, kinds: Sequence[str] = EVERYTHING) -> list[Path]:
    """The files the built-in writers ``kinds`` would write in ``out_dir`` (a registered writer's
    are not known before it runs): what a command checks before it computes anything."""
    names = {
        "mcap": [f"{stem}.mcap"],
        "foxglove": [f"{stem}.foxglove.json"],
        "rrd": [f"{stem}.rrd"],
        "figures": [f"{stem}_{j}_{q}.png" for j in robot.joint_names for q in ("q", "tau")]
        + [f"{stem}_paths_{plane}.png" for plane in ("xz", "xy")],
    }
    return [Path(out_dir) / name for kind in kinds for name in names.get(kind, [])]


def check_targets(out_dir: Path, stem: str, robot: Robot, kinds: Sequence[str] = EVERYTHING) -> None:
    """Refuse, before any work, a planned file that is not a regular file (a FIFO, a device, a
    socket, a folder, a link loop) in ``out_dir``: the write would refuse it only at its end.

    Raises:
        OutputError: one line naming the path (:func:`pipeline.util.files.output_target`).
    """
    for path in planned_files(out_dir, stem, robot, kinds):
        fileio.output_target(path)


def register_writer(writer: Writer) -> None:
    """Add an output format (its name must be new)."""
    if writer.name in WRITERS:
        raise ValueError(f"writer {writer.name!r} is already registered")
    WRITERS[writer.name] = writer


def write(
    out_dir: str | Path,
    stem: str,
    robot: Robot,
    trajectories: list[Trajectory],
    metadata: dict,
    kinds: Sequence[str] = EVERYTHING,
) -> list[Path]:
    """One experiment's files in ``out_dir`` by the writers ``kinds`` (:data:`WRITERS`), the paths
    written. All or nothing (:func:`pipeline.util.files.all_or_nothing`): every file is renamed
    into place only once every writer has finished; if one fails (a full disk, a refused path),
    none is, and the files of an earlier run at these paths are left as they were."""
    unknown = [k for k in kinds if k not in WRITERS]
    if unknown:
        raise ValueError(f"unknown writer {', '.join(unknown)}: expected one of {', '.join(WRITERS)}")
    out_dir = Path(out_dir)
    created = not out_dir.exists()  # a refused write removes the folder it made (left empty)
    written: list[Path] = []
    try:
        with fileio.all_or_nothing() as stage:
            try:
                for kind in kinds:
                    written.extend(WRITERS[kind].write(out_dir, stem, robot, trajectories, metadata))
            except BaseException:
                # a registered writer that wrote its file itself, not through atomic_path: removed as
                # before (a staged path is not in place yet, and may be an earlier run's file)
                staged = stage.targets
                for p in written:
                    if Path(os.path.realpath(p)) not in staged:
                        with contextlib.suppress(fileio.OutputError):  # the first failure is the one to report
                            fileio.remove(p)
                raise
    except BaseException:
        if created:  # the folder this write made, empty again: nothing of the refused write is left
            with contextlib.suppress(OSError):
                out_dir.rmdir()
        raise
    return written


def write_recordings(
    out_dir: Path, stem: str, robot: Robot, trajectories: list[Trajectory], metadata: dict
) -> list[Path]:
    """One experiment's recordings in ``out_dir``: ``<stem>.mcap``, its Foxglove layout
    ``<stem>.foxglove.json`` and ``<stem>.rrd``; the paths written."""
    return write(out_dir, stem, robot, trajectories, metadata, RECORDINGS)


def write_experiment_files(
    out_dir: Path, stem: str, robot: Robot, trajectories: list[Trajectory], metadata: dict
) -> list[Path]:
    """One experiment's recordings and figures in ``out_dir`` (every writer); the paths written."""
    return write(out_dir, stem, robot, trajectories, metadata, EVERYTHING)


def write_manifest(out_dir: Path, paths: list[Path]) -> Path:
    """``manifest.json``: every output file with its size and SHA-256, written atomically.

    Write it last, after every file it lists, and remove the old one (:func:`files.remove`)
    before replacing the first: then it is either absent or true of every file it lists.
    """
    entries = []
    for p in sorted(set(paths)):
        entries.append(
            {"file": p.relative_to(out_dir).as_posix(), "bytes": p.stat().st_size, "sha256": fileio.sha256(p)}
        )
    return fileio.write_json(out_dir / MANIFEST, {"version": __version__, "files": entries})
