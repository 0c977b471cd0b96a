"""Meshes MuJoCo cannot read (COLLADA ``.dae`` and the other formats trimesh loads), converted
once to binary STL in a cache, so that a URDF's real geometry reaches the model and the viewers.

A conversion (:func:`convert_mesh`) loads the file with trimesh (pycollada for COLLADA), joins
every triangle mesh of its scene into one (each placed by its scene node's transform), scales it
to metres by the file's unit (COLLADA's ``<unit meter>``: trimesh records it but leaves the
vertices as they are) and by the URDF's ``scale``, and writes it as
``cache_folder() / "<key>.stl"``, where the key is the SHA-256 of the source file's bytes, the
scale and :data:`CONVERSION_VERSION`. The write is atomic (:func:`pipeline.util.files.atomic_path`),
so processes that convert the same file at once each leave a whole file; a file whose key is
already cached (and whose size fits its triangle count) is used as it is.

COLLADA's ``<up_axis>`` is not applied: ROS tools (RViz, MoveIt's geometric_shapes) ignore it
too, and the robot descriptions are drawn for them (their files say ``Z_UP`` anyway, or state
a ``Y_UP`` that RViz discards).
"""

from __future__ import annotations

import errno
import hashlib
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.util.files import atomic_path
from pipeline.util.native import cache_dir

READABLE_MESHES = (".stl", ".obj", ".msh")  # mesh formats MuJoCo's compiler reads
CONVERSION_VERSION = 1  # part of every cache key: bump it when a conversion would come out otherwise
_STL_HEADER = 80  # bytes of a binary STL's header, then a uint32 count and 50 bytes per triangle
_STL_TRIANGLE = 50

_conversions = 0  # conversions done by this process (the cache's misses), for tests and reports


class MeshError(Exception):
    """A mesh that cannot be converted; the message is one line (why)."""


@dataclass(frozen=True)
class Conversion:
    """A mesh as MuJoCo reads it: the cached STL, and how it came to be there."""

    source: Path
    path: Path
    triangles: int
    cached: bool  # found in the cache (no conversion this time)
    seconds: float  # of the conversion (or of the cache look-up)


def cache_folder() -> Path:
    """Where converted meshes are kept (``$PIPELINE_CACHE/meshes``, beside the compiled libraries)."""
    return cache_dir() / "meshes"


def conversions_done() -> int:
    """How many meshes this process has converted (cache misses) so far."""
    return _conversions


def convertible(filename: str) -> bool:
    """Whether a mesh file's format is one MuJoCo cannot read (and so is converted)."""
    return Path(filename.split("?")[0]).suffix.lower() not in READABLE_MESHES


def parse_scale(text: str | None) -> tuple[float, float, float]:
    """A URDF ``<mesh scale>``: three factors, or one for every axis (default 1 1 1).

    Raises:
        ValueError: not one or three finite numbers.
    """
    if text is None or not text.strip():
        return (1.0, 1.0, 1.0)
    values = [float(v) for v in text.split()]
    if len(values) == 1:
        values *= 3
    if len(values) != 3 or not all(np.isfinite(values)):
        raise ValueError(f"scale {text!r} is not three numbers")
    return (values[0], values[1], values[2])


def cache_key(data: bytes, scale: tuple[float, float, float]) -> str:
    """The cache key of a source file's bytes at a scale (hex SHA-256)."""
    h = hashlib.sha256()
    h.update(f"pipeline.model.meshes {CONVERSION_VERSION} scale {scale[0]!r} {scale[1]!r} {scale[2]!r}\0".encode())
    h.update(hashlib.sha256(data).digest())
    return h.hexdigest()


def convert_mesh(source: Path, scale: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Conversion:
    """The binary STL of ``source`` at ``scale`` (metres), from the cache or converted now.

    Raises:
        MeshError: the file cannot be read, holds no triangles, or the cache cannot be written.
    """
    global _conversions
    began = time.perf_counter()
    try:
        data = source.read_bytes()
    except OSError as exc:
        raise MeshError(exc.strerror or type(exc).__name__) from None
    path = cache_folder() / f"{cache_key(data, scale)}.stl"
    triangles = _stl_triangles(path)
    if triangles is not None:
        return Conversion(source, path, triangles, True, time.perf_counter() - began)
    vertices, faces = _load_triangles(source, scale)
    stl = _binary_stl(vertices, faces)

    def whole(tmp: Path) -> None:
        if tmp.stat().st_size != len(stl):
            raise OSError(errno.EIO, "the converted mesh read back is cut short")

    try:
        with atomic_path(path, whole) as tmp:
            tmp.write_bytes(stl)
    except Exception as exc:  # OutputError (a full disk, a read-only cache): the mesh cannot be had
        raise MeshError(str(exc)) from None
    _conversions += 1
    return Conversion(source, path, len(faces), False, time.perf_counter() - began)


def _stl_triangles(path: Path) -> int | None:
    """The triangle count of a whole binary STL at ``path``, else None (missing or cut short)."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            f.seek(_STL_HEADER)
            head = f.read(4)
    except OSError:
        return None
    if len(head) != 4:
        return None
    (n,) = struct.unpack("<I", head)
    return n if n > 0 and size == _STL_HEADER + 4 + _STL_TRIANGLE * n else None


def _load_triangles(source: Path, scale: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle of the file's scene in one mesh, in metres, scaled: (vertices, faces)."""
    import trimesh  # only on a cache miss: importing it costs a few tenths of a second
    from trimesh import units

    try:
        scene = trimesh.load_scene(str(source))
    except Exception as exc:  # trimesh and pycollada raise anything from ValueError to KeyError
        text = str(exc).strip().splitlines()
        raise MeshError(f"trimesh cannot load it ({text[0] if text else type(exc).__name__})") from None
    # triangle meshes only: a COLLADA file may also hold lines or points (trimesh Path3D, PointCloud)
    meshes = []
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geometry = scene.geometry[name]
        if isinstance(geometry, trimesh.Trimesh) and len(geometry.faces):
            meshes.append(geometry.copy().apply_transform(transform))
    if not meshes:
        raise MeshError("it holds no triangles")
    mesh = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    factor = 1.0
    if scene.units:  # e.g. "0.001 * meters" from COLLADA's <unit meter="0.001">; None: metres
        try:
            factor = float(units.unit_conversion(scene.units, "meters"))
        except Exception:
            raise MeshError(f"its unit {scene.units!r} is not a length trimesh knows") from None
    vertices = np.asarray(mesh.vertices, dtype=float) * factor * np.asarray(scale, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if np.prod(np.sign(scale)) < 0:  # a mirroring scale turns the faces inside out: turn them back
        faces = faces[:, ::-1]
    if not np.all(np.isfinite(vertices)):
        raise MeshError("its vertices are not all finite")
    return vertices, faces


def _binary_stl(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A binary STL of the triangles (float32, normals from the vertices' order)."""
    corners = vertices[faces].astype(np.float32)  # (n, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    record = np.zeros(len(faces), dtype=[("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    record["normal"], record["corners"] = normals, corners
    header = b"pipeline.model.meshes: converted for MuJoCo".ljust(_STL_HEADER, b" ")
    return header + struct.pack("<I", len(faces)) + record.tobytes()
