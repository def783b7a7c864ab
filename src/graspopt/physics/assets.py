"""What a MuJoCo scene is built from: the hand's URDF with its package:// meshes found, the object's inertia.

- :func:`hand_urdf_path`, :func:`resolve_package_uris`: the URDF text MuJoCo compiles, with
  its mesh files (``package://`` URIs: example-robot-data's Allegro meshes) resolved inside
  the URDF's package, none outside it;
- :func:`mujoco_warnings`: MuJoCo's warnings collected instead of printed and logged to a file;
- :func:`object_inertia`: the solid's principal inertia and frame (closed forms);
- :func:`mujoco_available`: whether the ``sim`` extra is installed.

Units: SI (m, kg).
"""

from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt.contact import tangent_basis
from graspopt.exceptions import SceneError

__all__ = [
    "collecting_warnings", "hand_urdf_path", "import_mujoco", "mujoco_available", "mujoco_warnings",
    "object_inertia", "quaternion_of", "resolve_package_uris", "resolved_meshes", "with_compiler_options",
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


def resolved_meshes(root: Any, urdf: str | Path) -> tuple[str, list[Path]]:
    """The URDF text MuJoCo compiles from a parsed URDF ``root``, every ``<mesh filename>`` an
    absolute path inside its package (:func:`graspopt.robot.urdf.mesh_file`), and the mesh files.

    ``root`` is changed in place.  SceneError names the URDF and the mesh's ``filename``.
    """
    from graspopt.robot.urdf import mesh_file

    urdf = Path(urdf)
    meshes: list[Path] = []
    for mesh in root.iter("mesh"):
        try:
            path = mesh_file(mesh.get("filename", ""), urdf)
        except ValueError as exc:
            raise SceneError(f"{urdf}: {exc}") from None
        mesh.set("filename", str(path))
        meshes.append(path)
    return ET.tostring(root, encoding="unicode"), meshes


def resolve_package_uris(text: str, urdf: str | Path) -> tuple[str, list[Path]]:
    """Replace every mesh ``filename`` of a URDF's text by an absolute path inside its package.

    ``package://PKG/rest`` resolves to ``rest`` inside package PKG (a ROS package: a folder
    named PKG holding a ``package.xml``, above the URDF, beside a folder above it, or on
    ``ROS_PACKAGE_PATH``); a relative path, an absolute one and a ``file://`` URL must name a
    file inside the URDF's package folder (the nearest folder at or above the URDF's holding a
    ``package.xml``, else the URDF's folder).  The text is parsed as :func:`read_urdf` parses a
    file (no DTD entities).

    Returns
    -------
    text : str
        The URDF with absolute mesh paths.
    meshes : list of Path
        The mesh files.

    Raises
    ------
    SceneError
        Naming the URDF and the mesh: an unknown package, or one message for a file that is
        missing or outside its folder (the error does not tell which).
    """
    import defusedxml.ElementTree as SafeET

    try:
        root = SafeET.fromstring(text)
    except Exception as exc:  # ParseError and defusedxml's EntitiesForbidden / DTDForbidden...
        raise SceneError(f"{urdf}: not a well-formed URDF without entity declarations "
                         f"({type(exc).__name__}: {str(exc)[:120]})") from None
    return resolved_meshes(root, urdf)


@contextmanager
def mujoco_warnings() -> Iterator[list[str]]:
    """MuJoCo's warnings (``mju_warning``: an unstable simulation, a full contact buffer...) while
    the block runs, collected in the list it yields instead of printed to stderr and appended to
    ``MUJOCO_LOG.TXT`` in the working directory (what MuJoCo's default handler does).

    The handler is MuJoCo's one process-wide ``mju_user_warning``; the previous one is put back
    on exit.  A block inside another shares the outer block's list.  MuJoCo reports each kind of
    warning once until ``mj_resetData``; ``MjData.warning`` counts them.
    """
    if _CAPTURES:
        yield _CAPTURES[-1]
        return
    mujoco = import_mujoco()
    caught: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(caught.append)
    _CAPTURES.append(caught)
    try:
        yield caught
    finally:
        _CAPTURES.pop()
        mujoco.set_mju_user_warning(previous)


#: The list of the :func:`mujoco_warnings` block running (at most one).
_CAPTURES: list[list[str]] = []


def collecting_warnings() -> bool:
    """Whether a :func:`mujoco_warnings` block is running (a new one would share its list)."""
    return bool(_CAPTURES)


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
