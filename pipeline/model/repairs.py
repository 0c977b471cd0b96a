"""Repairs of model files as shipped, each with a note: what MuJoCo's compiler would refuse but
is a rounding slip of the file's author, not a different body.

* Inertias (URDF ``<inertial><inertia>``): a tensor whose principal moments are slightly negative
  or break the triangle inequality (``A + B >= C``, which every rigid body meets) is replaced by
  the nearest tensor that meets both, in its own principal axes (the smallest moment raised), when
  the change is at most :data:`INERTIA_RTOL` of the model's largest principal moment; beyond that
  the file is refused in one line naming the link. (TIAGo's antenna links, 1e-6 kg each, have
  moments of -3.5e-8 kg m^2 against the arm's 0.1.)
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from pipeline.errors import InputError

INERTIA_RTOL = 1e-6  # a repair may move a principal moment by this share of the model's largest
_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def _tensor(elem: ET.Element) -> np.ndarray:
    a = {k: float(elem.get(k, "0")) for k in _KEYS}
    return np.array([[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]], [a["ixz"], a["iyz"], a["izz"]]])


def repair_urdf_inertias(root: ET.Element, where: str) -> list[str]:
    """Repair the inertias of a URDF tree in place (see the module docstring); the notes."""
    inertias = []
    for link in root.iter("link"):
        elem = link.find("inertial/inertia")
        if elem is None:
            continue
        try:
            inertias.append((link.get("name"), elem, _tensor(elem)))
        except ValueError:
            raise InputError(f"{where}: link {link.get('name')!r}: an <inertia> value is not a number") from None
    if not inertias:
        return []
    scale = max(float(np.max(np.abs(np.linalg.eigvalsh(I)))) for _n, _e, I in inertias)
    repaired = []
    for name, elem, I in inertias:
        lam, V = np.linalg.eigh(I)  # ascending
        excess = max(-lam[0], lam[2] - lam[0] - lam[1])
        if excess <= 0:
            continue
        if excess > INERTIA_RTOL * scale:
            raise InputError(
                f"{where}: link {name!r}: the principal moments of its <inertia> ({', '.join(f'{x:.3g}' for x in lam)} "
                f"kg m^2) are no rigid body's, by {excess:.3g} kg m^2: beyond what a repair may change "
                f"({INERTIA_RTOL:g} of the model's largest moment, {scale:.3g}); correct the <inertia> element"
            )
        fixed = np.maximum(lam, 0.0)
        fixed[0] = max(fixed[0], fixed[2] - fixed[1])  # the triangle inequality, the largest kept
        fixed = np.maximum(fixed, 1e-12 * scale)  # strictly positive, as MuJoCo asks
        J = V @ np.diag(fixed) @ V.T
        values = {"ixx": J[0, 0], "iyy": J[1, 1], "izz": J[2, 2], "ixy": J[0, 1], "ixz": J[0, 2], "iyz": J[1, 2]}
        for k, v in values.items():
            elem.set(k, repr(float(v)))
        repaired.append((name, float(excess)))
    if not repaired:
        return []
    worst = max(e for _n, e in repaired)
    names = ", ".join(repr(n) for n, _e in repaired[:4]) + (", ..." if len(repaired) > 4 else "")
    return [
        f"inertias of {len(repaired)} link(s) ({names}) made those of a rigid body: principal moments moved by at "
        f"most {worst:.3g} kg m^2 ({worst / scale:.2g} of the model's largest, {scale:.3g})"
    ]
