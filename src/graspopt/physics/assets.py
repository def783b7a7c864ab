"""What a MuJoCo scene is built from: the hand's URDF with its package:// meshes found, the object's inertia.

- :func:`hand_urdf_path`, :func:`resolve_package_uris`: the URDF text MuJoCo compiles, with
  ``package://`` URIs resolved to files (example-robot-data's Allegro meshes);
- :func:`object_inertia`: the solid's principal inertia and frame (closed forms);
- :func:`mujoco_available`: whether the ``sim`` extra is installed.

Units: SI (m, kg).
"""

from __future__ import annotations

import importlib.util
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt.contact import tangent_basis
from graspopt.exceptions import SceneError

__all__ = [
    "hand_urdf_path", "import_mujoco", "mujoco_available", "object_inertia", "quaternion_of", "resolve_package_uris",
    "with_compiler_options",
]

FloatArray = NDArray[np.float64]


def mujoco_available() -> bool:
    """True when the ``mujoco`` Python package (``graspopt[sim]``) can be imported."""
    return importlib.util.find_spec("mujoco") is not None


def import_mujoco() -> Any:
    """The ``mujoco`` module, or ImportError naming the ``sim`` extra that provides it."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - the [sim] extra is in [test]
        raise ImportError("graspopt.physics needs MuJoCo: pip install 'graspopt[sim]'") from exc
    return mujoco


# --------------------------------------------------------------------------- URDF


def hand_urdf_path(hand: Any) -> Path:
    """The URDF file of a built-in hand (``Hand.salisbury()``, ``Hand.allegro()``).

    Raises
    ------
    SceneError
        For another hand: pass its URDF to :func:`build_scene` as ``urdf``.
    """
    if hand.name == "salisbury_hand":
        from graspopt.robot import salisbury_urdf_path

        return salisbury_urdf_path()
    if hand.name == "allegro_right_hand":
        import example_robot_data

        return Path(example_robot_data.load("allegro_right_hand").urdf).resolve()
    raise SceneError(f"hand {hand.name!r}: not a built-in hand; pass urdf=PATH to build_scene")


def _package_dir(package: str, urdf: Path) -> Path | None:
    # ROS resolution: a folder named after the package above the URDF, or on ROS_PACKAGE_PATH
    for parent in urdf.resolve().parents:
        if parent.name == package:
            return parent
        if (parent / package).is_dir():
            return parent / package
    for root in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if root and (Path(root) / package).is_dir():
            return Path(root) / package
    return None


def resolve_package_uris(text: str, urdf: str | Path) -> tuple[str, list[Path]]:
    """Replace every mesh ``filename`` of a URDF by an absolute path; check the files exist.

    ``package://PKG/rest`` resolves to ``DIR/rest`` with ``DIR`` a folder named ``PKG``
    above the URDF file (or on ``ROS_PACKAGE_PATH``); a relative path resolves against
    the URDF's folder.

    Returns
    -------
    text : str
        The URDF with absolute mesh paths.
    meshes : list of Path
        The mesh files.

    Raises
    ------
    SceneError
        Naming the URDF, the URI and why it does not resolve (unknown package, missing file).
    """
    urdf = Path(urdf)
    meshes: list[Path] = []

    def replace(match: re.Match[str]) -> str:
        uri = match.group(2)
        if uri.startswith("package://"):
            package, _, rest = uri[len("package://"):].partition("/")
            root = _package_dir(package, urdf)
            if root is None:
                raise SceneError(f"{urdf}: mesh {uri!r}: package {package!r} not found above the URDF "
                                 "or on ROS_PACKAGE_PATH")
            path = root / rest
        elif uri.startswith("file://"):
            path = Path(uri[len("file://"):])
        else:
            path = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
        if not path.is_file():
            raise SceneError(f"{urdf}: mesh {uri!r}: file {str(path)!r} does not exist")
        meshes.append(path.resolve())
        return f"{match.group(1)}{path.resolve()}{match.group(3)}"

    out = re.sub(r'(<mesh\b[^>]*?\bfilename\s*=\s*")([^"]*)(")', replace, text)
    return out, meshes


# --------------------------------------------------------------------------- object


def object_inertia(obj: Any, mass: float) -> tuple[FloatArray, FloatArray]:
    """Principal moments of inertia of a solid object (kg*m^2) and its frame's rotation.

    Sphere 2/5 m r^2; cylinder m r^2 / 2 about its axis and m (3 r^2 + h^2) / 12 across;
    box m (b^2 + c^2) / 12 about each axis (a, b, c the edge lengths).

    Returns
    -------
    inertia : (3,) ndarray
        Diagonal inertia in the body frame.
    rotation : (3, 3) ndarray
        Body frame axes in the world frame (a cylinder's z is its axis, a box's axes its edges).
    """
    from graspopt.robot import Box, Cylinder, Sphere

    if isinstance(obj, Sphere):
        i = 0.4 * mass * obj.radius**2
        return np.full(3, i), np.eye(3)
    if isinstance(obj, Cylinder):
        r, h = obj.radius, obj.height
        across = mass * (3.0 * r * r + h * h) / 12.0
        # principal axes: any frame with the cylinder's axis third
        return np.array([across, across, 0.5 * mass * r * r]), tangent_basis(obj.axis)
    if isinstance(obj, Box):
        a, b, c = obj.size
        return mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]), np.array(obj.rotation)
    raise SceneError(f"object {obj!r}: must be a graspopt Sphere, Cylinder or Box")


def quaternion_of(rotation: FloatArray) -> FloatArray:
    """MuJoCo's quaternion (w, x, y, z) of a 3 x 3 rotation matrix."""
    mujoco = import_mujoco()
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rotation, dtype=float).reshape(9))
    return q


# --------------------------------------------------------------------------- scene


def with_compiler_options(text: str) -> str:
    """The URDF text with graspopt's ``<mujoco><compiler .../></mujoco>`` block (replacing any):
    paths kept, static bodies not fused, visual meshes kept, inertias balanced."""
    root = ET.fromstring(text)
    for old in root.findall("mujoco"):
        root.remove(old)
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", {"strippath": "false", "fusestatic": "false", "discardvisual": "false",
                                   "balanceinertia": "true"})
    root.insert(0, mj)
    return ET.tostring(root, encoding="unicode")
