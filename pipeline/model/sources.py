"""Reading model files as they come: MJCF and URDF, with ``package://`` URIs and meshes MuJoCo
cannot read, into a ``mujoco.MjSpec`` the pipeline can edit and compile.

* MJCF goes to MuJoCo as it is (its includes and asset paths resolve against its folder).
* URDF goes through MuJoCo's own URDF compiler, after three edits of the XML: every
  ``package://NAME/...`` URI is resolved (:func:`resolve_package`); meshes MuJoCo cannot read
  (anything but STL, OBJ and MSH, e.g. COLLADA ``.dae``) are converted to STL once, into a cache
  (:mod:`pipeline.model.meshes`), and the URDF points at the converted files; a mesh that cannot
  be converted either is dropped from the link's ``<visual>`` with one warning (never from an
  ``<inertial>``, which URDF states apart from the geometry; a ``<collision>`` with such a mesh is
  dropped too); a link without ``<inertial>`` whose collision mesh is in such a format is refused
  (MuJoCo would take its inertia from that mesh, and a converted mesh carries no mass); and a
  ``<mujoco><compiler>`` element keeps the visual geoms and the fixed frames
  (``fusestatic="false"``: a tool frame such as ``tool0`` stays a body the task can name).
  MuJoCo turns ``<limit lower upper>`` into joint ranges and ``effort`` into the joint's actuator
  force range; ``velocity`` it drops, so it is read here and kept
  (:attr:`ModelSource.velocity_limits`) for the limits. After MuJoCo's compiler, the geoms of
  converted meshes get no mass (the inertias stay the URDF's ``<inertial>`` elements), and a
  link's collision geoms are hidden (group 3) where it has visual ones.
* Either way, bodies with mass and no visible geometry are named in a note: the viewers draw
  them as capsules between the joint frames (:func:`bare_bodies`).

A ``package://NAME/rest`` URI names the folder of package ``NAME``. It is looked for, in order:
among the folders above the file that refers to it (a folder called ``NAME``); under each entry
of ``ROS_PACKAGE_PATH`` (``ENTRY/NAME``, or the entry itself if it is called ``NAME``); and in the
``share`` folders of installed packages that ship robot descriptions (``PREFIX/share/NAME``, and
``PREFIX/share/*/robots/NAME`` as example-robot-data lays them out), for the prefixes of this
Python installation (including example-robot-data's ``cmeel.prefix``).
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco

from pipeline.errors import InputError, one_line
from pipeline.model.meshes import Conversion, MeshError, cache_folder, convert_mesh, convertible, parse_scale
from pipeline.model.repairs import repair_urdf_inertias
from pipeline.util.packages import PACKAGE_PREFIX, UnsafePathError, resolve_package, resolved

VISIBLE_GROUPS = 3  # MuJoCo's viewer shows geom groups 0-2 by default, and so do the recordings
HIDDEN_GROUP = 3  # where a URDF link's collision geoms go when it has visual geoms


@dataclass
class ModelSource:
    """A model file read into an editable spec, with what the reading found out."""

    path: Path
    spec: mujoco.MjSpec
    kind: str  # "mjcf" or "urdf"
    notes: list[str] = field(default_factory=list)
    velocity_limits: dict[str, float] = field(default_factory=dict)  # joint -> rad/s (m/s), from URDF
    effort_limits: dict[str, float] = field(default_factory=dict)  # joint -> N m (N), from URDF


def _is_urdf(path: Path) -> bool:
    if path.suffix.lower() == ".urdf":
        return True
    try:
        for _, elem in ET.iterparse(path, events=("start",)):
            return elem.tag == "robot"
    except ET.ParseError:
        return False
    return False


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def read_source(path: Path) -> ModelSource:
    """Read an MJCF or URDF file into an editable spec (nothing compiled yet).

    Raises:
        InputError: the file is missing, not valid XML, or MuJoCo's parser refuses it.
    """
    if not path.is_file():
        raise InputError(f"{path}: model file does not exist")
    if _is_urdf(path):
        return _read_urdf(path)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        raise InputError(f"{path}: model does not load: {_first_line(exc)}") from None
    return ModelSource(path, spec, "mjcf", _bare_bodies_note(spec))


def _read_urdf(path: Path) -> ModelSource:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"{path}: not valid XML: {exc}") from None
    notes: list[str] = []
    dropped: list[str] = []
    meshes = _MeshConversions(path)
    for link in root.iter("link"):
        has_inertial = link.find("inertial") is not None
        for kind in ("visual", "collision"):
            for elem in list(link.findall(kind)):
                for mesh in elem.iter("mesh"):
                    fn = mesh.get("filename", "")
                    if not convertible(fn):
                        continue
                    if kind == "collision" and not has_inertial:
                        # MuJoCo would compute the link's inertia from this mesh; a converted mesh
                        # carries no mass (the inertias are the URDF's), so there is none to be had
                        raise InputError(
                            f"{path}: link {link.get('name')!r} has no <inertial> and its collision mesh {fn!r} "
                            "is in a format MuJoCo cannot read, so its inertia cannot be computed (give the link "
                            "an <inertial>)"
                        )
                    converted = meshes.convert(fn, mesh.get("scale"), f"link {link.get('name')!r}")
                    if converted is not None:
                        mesh.set("filename", str(converted))
                        mesh.attrib.pop("scale", None)  # the converted file is at the URDF's scale
                        continue
                    link.remove(elem)
                    dropped.append(fn)
                    break
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith(PACKAGE_PREFIX):
            mesh.set("filename", str(resolve_package(fn, path.parent, str(path))))
        elif fn and not Path(fn).is_absolute():
            mesh.set("filename", str(resolved(path.parent / fn, f"{path}: mesh")))
    velocity, effort = _urdf_limits(root, path, notes)
    notes += repair_urdf_inertias(root, str(path))
    for old in root.findall("mujoco"):
        root.remove(old)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", discardvisual="false", fusestatic="false", strippath="false")
    if meshes.done:
        notes.append(meshes.note())
    if dropped:
        unique = sorted(set(dropped))
        why = one_line(meshes.failures.get(unique[0], ""))
        message = (
            f"{path}: {len(dropped)} mesh(es) that neither MuJoCo nor trimesh can read dropped from the visuals "
            f"(e.g. {unique[0]}{': ' + why if why else ''}); the inertias are the URDF's <inertial> elements"
        )
        warnings.warn(message, RuntimeWarning, stacklevel=3)
        notes.append(message)
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except Exception as exc:
        raise InputError(f"{path}: URDF does not load: {_first_line(exc)}") from None
    _settle_urdf_geoms(spec, {str(c.path) for c in meshes.done.values()})
    notes += _bare_bodies_note(spec)
    return ModelSource(path, spec, "urdf", notes, velocity, effort)


class _MeshConversions:
    """The URDF's meshes in formats MuJoCo cannot read, converted (once per file and scale)."""

    def __init__(self, urdf: Path):
        self.urdf = urdf
        self.done: dict[tuple[Path, tuple[float, float, float]], Conversion] = {}
        self.failures: dict[str, str] = {}  # filename as the URDF gives it -> why it was not converted
        self.references = 0  # <mesh> elements that point at a converted file

    def convert(self, filename: str, scale_text: str | None, where: str) -> Path | None:
        """The converted file for a ``<mesh filename scale>``, or None (the reason in :attr:`failures`)."""
        try:
            scale = parse_scale(scale_text)
        except ValueError as exc:
            raise InputError(f"{self.urdf}: {where}: mesh {filename!r}: {exc}") from None
        if not filename.startswith(PACKAGE_PREFIX):  # a symlink loop: one line, not "not found"
            local = Path(filename.removeprefix("file://"))
            resolved(local if local.is_absolute() else self.urdf.parent / local, f"{self.urdf}: {where}: mesh")
        try:
            if filename.startswith(PACKAGE_PREFIX):
                source = resolve_package(filename, self.urdf.parent, str(self.urdf))
            else:
                source = Path(filename.removeprefix("file://"))
                source = source if source.is_absolute() else (self.urdf.parent / source).resolve()
        except UnsafePathError:
            raise
        except InputError:
            self.failures[filename] = "file not found"
            return None
        key = (source, scale)
        if key not in self.done:
            try:
                self.done[key] = convert_mesh(source, scale)
            except MeshError as exc:
                self.failures[filename] = str(exc)
                return None
        self.references += 1
        return self.done[key].path

    def note(self) -> str:
        # the same words whether converted now or found in the cache: notes go into results, which
        # the same inputs must reproduce
        return (
            f"{self.references} mesh(es) in formats MuJoCo cannot read ({len(self.done)} file(s), e.g. "
            f"{next(iter(self.done))[0].name}) converted to STL, cached in {cache_folder()}; "
            "they carry no mass: the inertias are the URDF's <inertial> elements"
        )


def _urdf_limits(root: ET.Element, path: Path, notes: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    """The URDF's ``<limit>`` attributes, distrusted: a NaN, a negative velocity or effort, an
    inverted range (``lower > upper``) is refused in one line naming the joint and the attribute
    (MuJoCo's URDF compiler would drop the range silently, or take the effort's magnitude). An
    ``effort`` or ``velocity`` of 0 means "not specified", as MuJoCo's URDF compiler (no force
    range) and MoveIt (``velocity_bounded_`` only where > 0) take it: no limit, with a note; the
    attribute is removed before MuJoCo reads the file. ``lower == upper`` is no range (MuJoCo's
    URDF convention, and the URDF's default of 0, 0), noted where both are given and differ from
    that default. Returns the velocity and effort limits (joint -> rad/s or m/s, N m or N)."""
    velocity: dict[str, float] = {}
    effort: dict[str, float] = {}
    unspecified: list[str] = []
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is None or joint.get("type") in ("fixed", "floating", "planar"):
            continue
        name = joint.get("name")

        def number(key: str, limit: ET.Element = limit, name: str | None = name) -> float | None:
            value = limit.get(key)
            if value is None:
                return None
            try:
                v = float(value)
            except ValueError:
                raise InputError(f"{path}: joint {name!r}: <limit {key}={value!r}> is not a number") from None
            if math.isnan(v):
                raise InputError(f"{path}: joint {name!r}: <limit {key}={value!r}> is not a number (NaN)")
            return v

        for key, into in (("velocity", velocity), ("effort", effort)):
            v = number(key)
            if v is None or (math.isinf(v) and v > 0):  # inf: no limit
                continue
            if v < 0:
                raise InputError(f"{path}: joint {name!r}: <limit {key}={limit.get(key)!r}> is negative")
            if v == 0:
                unspecified.append(f"{name}.{key}")
                del limit.attrib[key]
                continue
            into[name] = v
        lower, upper = number("lower"), number("upper")
        if joint.get("type") == "continuous":
            continue
        if lower is not None and upper is not None:
            if lower > upper:
                raise InputError(
                    f"{path}: joint {name!r}: <limit lower={limit.get('lower')!r} upper={limit.get('upper')!r}> "
                    "is inverted (lower above upper)"
                )
            if lower == upper and lower != 0:
                unspecified.append(f"{name}.lower = upper")
    if unspecified:
        notes.append(
            f"{path}: limits of 0 (effort, velocity) or lower = upper taken as not specified, as MuJoCo's URDF "
            f"compiler and MoveIt take them (no limit): {', '.join(unspecified)}"
        )
    return velocity, effort


def _settle_urdf_geoms(spec: mujoco.MjSpec, converted: set[str]) -> None:
    """After MuJoCo's URDF compiler: geoms of converted meshes get no mass (density 0; MuJoCo gives
    its visual geoms none already), so no inertia is computed from a converted mesh; and where a
    link has visual geoms, its collision geoms move to group 3, which viewers hide by default
    (the visuals are the arm's real look, the collision meshes a coarser copy in the same place;
    contacts are disabled anyway)."""
    names = {m.name for m in spec.meshes if m.file in converted}
    for body in spec.bodies:
        geoms = list(body.geoms)
        for g in geoms:
            if g.type == mujoco.mjtGeom.mjGEOM_MESH and g.meshname in names:
                g.density = 0.0
        # MuJoCo's URDF compiler marks a <visual> geom as group 1 that collides with nothing
        visual = [g for g in geoms if g.group == 1 and g.contype == 0 and g.conaffinity == 0]
        if visual:
            for g in geoms:
                if g.group == 0 and (g.contype or g.conaffinity):
                    g.group = HIDDEN_GROUP


def bare_bodies(spec: mujoco.MjSpec) -> list[str]:
    """The bodies with mass and no geometry a viewer shows by default (groups below
    :data:`VISIBLE_GROUPS`, not fully transparent): the viewers draw them as capsules between
    the joint frames (:func:`pipeline.io.viewing.stand_ins`, the same rule on the compiled model)."""
    out = []
    for i, body in enumerate(spec.bodies[1:], start=1):
        geoms = list(body.geoms)
        if any(g.group < VISIBLE_GROUPS and g.rgba[3] > 0 for g in geoms):
            continue
        massive = (body.explicitinertial and body.mass > 0) or any(g.density > 0 or g.mass > 0 for g in geoms)
        if massive:
            out.append(body.name or f"body{i}")
    return out


def _bare_bodies_note(spec: mujoco.MjSpec) -> list[str]:
    bare = bare_bodies(spec)
    if not bare:
        return []
    shown = ", ".join(bare[:4]) + (", ..." if len(bare) > 4 else "")
    return [
        f"{len(bare)} of {len(spec.bodies) - 1} bodies ({shown}) have no visual geometry: the viewers draw them as "
        "capsules between the joint frames (a sphere where a body has no child)"
    ]
