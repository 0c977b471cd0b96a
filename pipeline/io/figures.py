"""Figures (PNG) that redraw the thesis's plots from plain trajectories. Matplotlib only here.

Three kinds cover the thesis's Figures 7-59: a joint quantity against time for several motions
(displacements, torques, the orientation of a link), end-effector paths in a plane, and bar
charts. Each function takes :class:`~pipeline.trajectory.Trajectory` objects (or plain numbers),
a title that cites the thesis's figure numbers, and a path; files are written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display

import matplotlib.pyplot as plt
import numpy as np

from pipeline.trajectory import Trajectory
from pipeline.util.files import atomic_path

DPI = 110
STYLES = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
QUANTITY = {
    "q": ("displacement", "deg", np.degrees),
    "tau": ("torque", "N m", lambda a: a),
    "qd": ("velocity", "deg/s", np.degrees),
}
PLANES = {"xz": (0, 2, "x [m]", "z [m]"), "xy": (0, 1, "x [m]", "y [m]"), "yz": (1, 2, "y [m]", "z [m]")}


def _finish(fig: plt.Figure, ax: plt.Axes, path: str | Path, title: str, xlabel: str, ylabel: str) -> Path:
    """Labels, title, grid and legend, then the file (every figure is finished the same way)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")
    finally:  # a refused path (a device, a full disk) still frees the figure
        plt.close(fig)
    return path


def joint_plot(
    path: str | Path,
    title: str,
    curves: Sequence[tuple[str, Trajectory]],
    joint: int,
    quantity: str = "q",
    slide: bool = False,
) -> Path:
    """One joint's displacement, velocity or torque against time for several labelled motions."""
    name, unit, conv = QUANTITY[quantity]
    if slide:  # prismatic joint: metres and newtons
        unit, conv = {"q": ("m", lambda a: a), "qd": ("m/s", lambda a: a), "tau": ("N", lambda a: a)}[quantity]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, (label, tr) in enumerate(curves):
        ax.plot(tr.t, conv(getattr(tr, quantity)[joint]), linestyle=STYLES[k % len(STYLES)], label=label)
    return _finish(fig, ax, path, title, "time [s]", f"joint {joint + 1} {name} [{unit}]")


def series_plot(
    path: str | Path, title: str, curves: Sequence[tuple[str, np.ndarray, np.ndarray]], ylabel: str
) -> Path:
    """Arbitrary labelled series (x, y) on one axis, e.g. the orientation of link 2 (Fig. 25)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, (label, x, y) in enumerate(curves):
        ax.plot(x, y, linestyle=STYLES[k % len(STYLES)], label=label)
    return _finish(fig, ax, path, title, "time [s]", ylabel)


def path_plot(
    path: str | Path,
    title: str,
    curves: Sequence[tuple[str, Trajectory]],
    plane: str = "xz",
    stations: dict[str, np.ndarray] | None = None,
) -> Path:
    """End-effector paths projected on a plane, with the workstations marked."""
    i, j, xl, yl = PLANES[plane]
    fig, ax = plt.subplots(figsize=(5.6, 5.0))
    for k, (label, tr) in enumerate(curves):
        ax.plot(tr.ee[i], tr.ee[j], linestyle=STYLES[k % len(STYLES)], label=label)
    for name, p in (stations or {}).items():
        ax.plot(p[i], p[j], "ko", ms=4)
        ax.annotate(name, (p[i], p[j]), textcoords="offset points", xytext=(5, 5), fontsize=9)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, path, title, xl, yl)


def convergence_plot(
    path: str | Path,
    title: str,
    series: dict[str, tuple[Sequence[int], Sequence[float]]],
    reference: float | None,
    ylabel: str,
) -> Path:
    """Objective against the number of terms per family, relative to a reference optimum."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for k, (label, (m, v)) in enumerate(series.items()):
        v = np.asarray(v, dtype=float)
        y = (v - reference) / abs(reference) if reference else v
        ax.semilogy(m, np.maximum(np.abs(y), 1e-10), marker="o", linestyle=STYLES[k % len(STYLES)], label=label)
    return _finish(fig, ax, path, title, "terms per joint", ylabel)
