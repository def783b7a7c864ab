"""Hand models from URDF files: safe parsing, fingertip spheres, the bundled and the Allegro hand.

A URDF file is read with a size bound and parsed by defusedxml (no DTD entities,
no external references) before Pinocchio builds a model from it, so a hostile
file is refused with a ValueError instead of expanding in memory.
"""

from __future__ import annotations

import importlib.resources
import os
import urllib.parse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import read_bounded, shown

__all__ = [
    "ALLEGRO_HOME", "MAX_URDF_BYTES", "allegro_model", "load_hand_model", "mesh_file", "package_folder", "read_urdf",
    "salisbury_urdf_path", "sphere_radii_from_urdf",
]

def salisbury_urdf_path() -> Path:
    """Path of the bundled Salisbury-style hand URDF (``graspopt/data/salisbury_hand.urdf``)."""
    return Path(str(importlib.resources.files("graspopt") / "data" / "salisbury_hand.urdf"))


#: Largest URDF file read, bytes (the Allegro hand's is ~30 kB; meshes are separate files).
MAX_URDF_BYTES = 16 << 20


def read_urdf(path: Path) -> Any:
    """The parsed XML root of a URDF file, or ValueError: bounded size, no DTD entities.

    defusedxml refuses entity declarations and external references (billion laughs,
    XXE) before anything expands; the file is checked here before Pinocchio reads it.
    """
    try:
        raw = read_bounded(path, MAX_URDF_BYTES)
    except ValueError as exc:
        raise ValueError(f"path={str(path)!r}: URDF file: {exc}") from None
    try:
        return SafeET.fromstring(raw)
    except Exception as exc:  # ParseError and defusedxml's EntitiesForbidden / DTDForbidden...
        raise ValueError(f"path={str(path)!r}: not a well-formed URDF without entity declarations "
                         f"({type(exc).__name__}: {str(exc)[:120]})") from None


def _urdf_numbers(link: str, attribute: str, text: str | None, n: int) -> list[float]:
    """``n`` finite numbers from a URDF attribute, or ValueError naming the link and the attribute."""
    try:
        values = [float(x) for x in (text or "").split()]
    except ValueError:
        values = []
    if len(values) != n or not all(np.isfinite(values)):
        raise ValueError(f"link {link!r}: {attribute}={text!r}: must be {n} finite number{'s' if n > 1 else ''}")
    return values


def sphere_radii_from_urdf(root: Any, links: Sequence[str]) -> list[float | None]:
    """Radius of a collision sphere centred on each named link's origin, or None.

    ValueError names the link and the attribute when a sphere's ``radius`` or its origin's
    ``xyz`` is not finite numbers (the radius's range is the hand's check).
    """
    out: list[float | None] = []
    for name in links:
        radius: float | None = None
        for link in root.iter("link"):
            if link.get("name") != name:
                continue
            for col in link.iter("collision"):
                sphere = col.find("geometry/sphere")
                if sphere is None:
                    continue
                origin = col.find("origin")
                xyz = [0.0, 0.0, 0.0]
                if origin is not None and origin.get("xyz"):
                    xyz = _urdf_numbers(name, "collision origin xyz", origin.get("xyz"), 3)
                if np.allclose(xyz, 0.0, atol=1e-9):
                    radius = _urdf_numbers(name, "collision sphere radius", sphere.get("radius"), 1)[0]
                    break
        out.append(radius)
    return out


# --------------------------------------------------------------------------- mesh files


def _is_package(folder: Path) -> bool:
    """A ROS package: a folder holding a ``package.xml``."""
    return (folder / "package.xml").is_file()


def package_folder(urdf: str | Path) -> Path:
    """The URDF's package folder (resolved): the nearest folder at or above the URDF's own that
    holds a ``package.xml`` (a ROS package), else the URDF's own folder.

    A relative, absolute or ``file://`` mesh path of the URDF must name a file inside it.
    """
    here = Path(urdf).resolve().parent
    for folder in (here, *here.parents):
        if _is_package(folder):
            return folder
    return here


def _named_package(package: str, urdf: Path) -> Path | None:
    """The folder of ``package://PKG``: a ROS package (a folder holding a ``package.xml``) named
    PKG that is a folder above the URDF, or beside one, or on ``ROS_PACKAGE_PATH``; None if none."""
    if not package or package in (".", "..") or "/" in package or "\\" in package:
        return None
    for parent in urdf.resolve().parents:
        for folder in (parent, parent / package):
            if folder.name == package and _is_package(folder):
                return folder
    for root in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if not root:
            continue
        for folder in (Path(root), Path(root) / package):
            if folder.name == package and _is_package(folder):
                return folder.resolve()
    return None


def mesh_file(uri: str, urdf: str | Path) -> Path:
    """The mesh file (resolved) a URDF's ``<mesh filename="uri"/>`` names, confined to its package.

    ``package://PKG/rest`` is ``rest`` inside package PKG's folder (:func:`_named_package`); a
    relative path is taken from the URDF's folder, an absolute path or a ``file://`` URL as it
    is; those three must lie inside :func:`package_folder`.  Symbolic links are followed before
    the check, so a link out of the folder is outside.

    Raises
    ------
    ValueError
        One message for a file that is missing, not a regular file or outside its folder (so
        that the error does not tell which); another for an unknown package.
    """
    urdf = Path(urdf)
    root: Path | None
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        root = _named_package(package, urdf)
        if root is None:
            raise ValueError(f"mesh filename={uri!r}: package {package!r} not found: package://PKG/... must name a "
                             "ROS package (a folder named PKG holding a package.xml) above the URDF, beside a "
                             "folder above it, or on ROS_PACKAGE_PATH")
        candidate: Path | None = root / rest if rest else None
        where = f"package {package!r} ({root})"
    else:
        root = package_folder(urdf)
        where = f"the URDF's package folder ({root})"
        candidate = None
        if uri.startswith("file://"):
            url = urllib.parse.urlsplit(uri)
            if url.netloc in ("", "localhost") and not url.query and not url.fragment:
                candidate = Path(urllib.parse.unquote(url.path))
        elif uri and "://" not in uri:
            candidate = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
    rule = (f"mesh filename={uri!r}: must name an existing regular file inside {where}; mesh files outside "
            "it are not read")
    try:
        path = candidate.resolve() if candidate is not None else None
        inside = path is not None and path.is_relative_to(root) and path.is_file()
    except (OSError, ValueError):  # an embedded NUL byte, a loop of links, a name too long
        inside = False
    if not inside or path is None:
        raise ValueError(rule)
    return path



def load_hand_model(
    path: str | Path, fingertips: Sequence[str], fingertip_radii: ArrayLike | None
) -> tuple[pin.Model, list[str], ArrayLike]:
    """A fixed-base Pinocchio model, its fingertip frames and their radii, from a URDF file.

    ``fingertip_radii=None`` reads each fingertip's radius off a ``<collision><sphere>`` of
    its link centred on the link origin (see :meth:`graspopt.robot.Hand.from_urdf`).
    ValueError names a bad path, an unreadable file, a missing frame or sphere.
    """
    if not isinstance(path, str | Path):
        raise ValueError(f"path={shown(path)}: must be a file path (str or pathlib.Path)")
    if isinstance(fingertips, str):
        fingertips = [fingertips]
    if not isinstance(fingertips, Sequence) or not all(isinstance(f, str) for f in fingertips):
        raise ValueError(f"fingertips={shown(fingertips)}: must be a sequence of fingertip link names (str)")
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path={str(path)!r}: no such URDF file")
    root = read_urdf(path)
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"path={str(path)!r}: Pinocchio cannot build a model from it ({str(exc)[:200]})") from None
    for f in fingertips:
        if not model.existFrame(f):
            raise ValueError(f"fingertips: frame {f!r} is not in {str(path)!r}")
    if fingertip_radii is None:
        found = sphere_radii_from_urdf(root, list(fingertips))
        missing = [f for f, r in zip(fingertips, found, strict=True) if r is None]
        if missing:
            raise ValueError(
                f"fingertip_radii=None: links {missing!r} of {str(path)!r} have no collision "
                "sphere centred on their origin; pass fingertip_radii (m)"
            )
        fingertip_radii = [float(r) for r in found]  # type: ignore[arg-type]
    return model, list(fingertips), fingertip_radii


#: The Allegro hand's home pose (joint name: angle, rad; the others 0).
ALLEGRO_HOME = {
    "joint_1.0": 0.5,
    "joint_2.0": 0.6,
    "joint_3.0": 0.5,
    "joint_5.0": 0.5,
    "joint_6.0": 0.6,
    "joint_7.0": 0.5,
    "joint_9.0": 0.5,
    "joint_10.0": 0.6,
    "joint_11.0": 0.5,
    "joint_12.0": 1.2,
    "joint_13.0": 0.6,
    "joint_14.0": 0.6,
    "joint_15.0": 0.6,
}


def allegro_model() -> tuple[pin.Model, list[str], list[float], NDArray[np.float64]]:
    """The Allegro right hand of ``example-robot-data``: model, fingertip frames, radii (m), q_home (rad).

    See :meth:`graspopt.robot.Hand.allegro`; the radii are the URDF's fingertip collision spheres.
    """
    import example_robot_data

    robot = example_robot_data.load("allegro_right_hand")
    tips = ["link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip"]
    radii = sphere_radii_from_urdf(read_urdf(Path(robot.urdf)), tips)
    if any(r is None for r in radii):
        raise ValueError(f"allegro: fingertip collision spheres not found in {robot.urdf!r}")
    model = robot.model
    q_home = np.zeros(model.nq)
    for j, value in ALLEGRO_HOME.items():
        q_home[model.joints[model.getJointId(j)].idx_q] = value
    return model, tips, [float(r) for r in radii if r is not None], q_home
