"""Resolving ``package://NAME/rest`` URIs (ROS robot descriptions) to files. No MuJoCo here.

A ``package://NAME/rest`` URI names the folder of package ``NAME``. It is looked for, in order:
among the folders above the file that refers to it (a folder called ``NAME``); under each entry
of ``ROS_PACKAGE_PATH`` (``ENTRY/NAME``, or the entry itself if it is called ``NAME``); and in the
``share`` folders of installed packages that ship robot descriptions (``PREFIX/share/NAME``, and
``PREFIX/share/*/robots/NAME`` as example-robot-data lays them out), for the prefixes of this
Python installation (including example-robot-data's ``cmeel.prefix``); and last, the folder of
an installed Python package called ``NAME`` (``package://dm_control/suite/reacher.xml``).
"""

from __future__ import annotations

import importlib.util
import os
import site
import sys
import sysconfig
from pathlib import Path

from pipeline.errors import InputError

PACKAGE_PREFIX = "package://"


def _share_folders() -> list[Path]:
    prefixes = {Path(sys.prefix), Path(sys.base_prefix), Path(sysconfig.get_paths()["data"])}
    roots = [Path(p) for p in [*site.getsitepackages(), site.getusersitepackages()]]
    folders = [p / "share" for p in prefixes] + [r / "cmeel.prefix" / "share" for r in roots]
    return [f for f in dict.fromkeys(folders) if f.is_dir()]


def package_roots(name: str, base: Path | None) -> list[Path]:
    """Where package ``name`` may live, in search order (existing folders only)."""
    found: list[Path] = []
    if base is not None:
        found += [p for p in [base, *base.parents] if p.name == name]
    for entry in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        e = Path(entry)
        found += [e] if e.name == name else [e / name]
    for share in _share_folders():
        found.append(share / name)
        found += sorted(share.glob(f"*/robots/{name}"))
    found += _python_package(name)
    return [p for p in dict.fromkeys(found) if p.is_dir()]


def _python_package(name: str) -> list[Path]:
    """The folder of an installed Python package of that name (dm_control ships its suite's
    models, robot_descriptions and menagerie packages theirs), without importing it."""
    if not name.isidentifier():
        return []
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return []
    return [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []


class UnsafePathError(InputError):
    """A path that leaves its package or cannot be resolved (a symlink loop): refused, never
    taken for a missing file."""


def resolved(path: Path, where: str) -> Path:
    """``path.resolve()``, with a symlink loop (RuntimeError in Python 3.11, OSError ELOOP) as
    one line naming the path."""
    try:
        return path.resolve()
    except (RuntimeError, OSError) as exc:
        why = "is a symlink loop" if isinstance(exc, RuntimeError) else f"cannot be resolved: {exc.strerror or exc}"
        raise UnsafePathError(f"{where}: {str(path)!r} {why}") from None


def resolve_package(uri: str, base: Path | None, where: str) -> Path:
    """The file a ``package://NAME/rest`` URI names (see the module docstring). The file must lie
    inside its package's folder: a ``..`` component, an absolute path or a symlink out of it is
    refused (a URI names a file of that package, never another one).

    Raises:
        InputError: the package or the file is not found (the message lists where it looked), the
        path leaves the package, or it is a symlink loop.
    """
    rest = uri[len(PACKAGE_PREFIX) :]
    name, _, sub = rest.partition("/")
    if not name or not sub:
        raise InputError(f"{where}: {uri!r} is not a package://NAME/PATH URI")
    parts = sub.replace("\\", "/").split("/")
    if ".." in parts or sub.startswith("/") or name in (".", ".."):
        raise UnsafePathError(f"{where}: {uri!r}: a package:// path may not leave its package ({name!r}): '..' in it")
    roots = package_roots(name, base)
    for root in roots:
        candidate = root / sub
        if candidate.exists() or candidate.is_symlink():
            real, top = resolved(candidate, where), resolved(root, where)
            if not real.is_relative_to(top):
                raise UnsafePathError(
                    f"{where}: {uri!r}: resolves to {real}, outside the package {name!r} at {top} (a symlink out of it)"
                )
            return candidate
    if roots:
        raise InputError(f"{where}: {uri!r}: package {name!r} is at {roots[0]}, but it has no {sub}")
    raise InputError(
        f"{where}: {uri!r}: package {name!r} not found (looked above {base}, in ROS_PACKAGE_PATH and in the share "
        "folders of installed packages; `make install` installs example-robot-data)"
    )


def resolve_model_reference(reference: str, task_dir: Path, where: str) -> Path:
    """A task's ``model`` value as a file: a ``package://`` URI, or a path relative to the task."""
    if reference.startswith(PACKAGE_PREFIX):
        return resolve_package(reference, task_dir, where)
    path = Path(reference)
    return path if path.is_absolute() else resolved(task_dir / path, where)
