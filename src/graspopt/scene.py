"""Scene files: contacts (or a hand and an object), parameters and a wrench, in TOML.

The format (docs/scenes.md documents it for users; :data:`SCHEMA` is the
machine-readable version every file is checked against)::

    [object]                  # the grasped object; without it the scene has no weight (a warning)
    mass = 0.1                # kg: adds gravity m * gravity at the origin
    origin = [0, 0, 0]        # m: moment origin (centre of mass); default: center, else 0
    gravity = [0, 0, -9.81]   # m/s^2
    shape = "cylinder"        # only with [hand]: sphere | cylinder | box
    center = [0, 0, 0.1]      # m
    radius = 0.03             # m (sphere, cylinder)
    axis = [0, 1, 0]          # cylinder
    height = 0.08             # m (cylinder)
    size = [0.04, 0.07, 0.04] # m (box); rotation = 3x3 (box, default identity)

    [hand]                    # contacts from IK on a hand model (then no [[contacts]])
    name = "salisbury"        # salisbury | allegro | path to a URDF (relative to the scene file)
    fingertips = ["tip1"]     # URDF only: fingertip frame (link) names, one per finger
    fingertip_radii = 0.01    # m: one number or one per finger (URDF default: collision spheres)
    q_home = [0.0, 0.3]       # rad: the pre-shape the IK starts from (nq numbers)
    torque_limits = 0.7       # N*m: one number or one per joint (default: the URDF's)

    [planner]
    objective = "minmax"      # minmax | sum | min_normal

    [defaults]                # fields of graspopt.Contact applied to every contact
    mu = 0.5
    torsion = 0.004
    f_nom = 2.0
    f_crush = 20.0

    [[contacts]]              # without [hand]: one table per contact
    name = "thumb"
    position = [0.03, 0, 0]
    normal = [-1, 0, 0]       # inward: the direction the finger pushes
    active = true             # any Contact field overrides [defaults]

    [wrench]                  # external wrench besides gravity, world frame
    force = [0, 0, 0]         # N
    moment = [0, 0, 0]        # N*m about origin

    [sweep]                   # optional: a disturbance sweep
    wrench = [1, 0, 0, 0, 0, 0]
    amplitudes = [0.0, 0.5, 1.0]

Every section and key is checked: an unknown one is an error with a
did-you-mean, a missing required one is named as such, and each message names
the file, the key (``defaults.mu``, ``contacts[2].normal``), the value and the
rule (:class:`graspopt.SceneError`).  Files are bounded (:data:`MAX_SCENE_BYTES`,
values at most two levels deep, :data:`MAX_LIST` entries a list) and echoed values
are shortened, so a hostile file gives one short error line.

The schema is written out here rather than with a validation library: every rule
is one table entry, messages follow the project's "file: key = value: rule"
form without translation, and nothing is added to ``import graspopt``'s time.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt._validate import MAX_MAGNITUDE, point3, read_bounded, shown
from graspopt.contact import Contact
from graspopt.exceptions import GraspOptError, SceneError
from graspopt.grasp import Grasp

__all__ = ["MAX_LIST", "MAX_SCENE_BYTES", "SCHEMA", "Scene", "demo_scene_path", "load_scene", "parse_scene",
           "shorten"]

#: Largest scene file read, bytes (1 MiB: thousands of contacts).
MAX_SCENE_BYTES = 1 << 20
#: Largest number of entries in one list of a scene (contacts, amplitudes, joints).
MAX_LIST = 10_000
#: Longest contact name, characters.
MAX_NAME = 64
#: Longest echo of a value in an error message, characters.
MAX_ECHO = 80


def shorten(value: Any, limit: int = MAX_ECHO) -> str:
    """``value`` as an error message shows it (:func:`graspopt._validate.shown`: plain numbers and
    lists), cut to ``limit`` characters: error messages never echo a whole file."""
    return shown(value, limit)


class _Bad(Exception):
    """A value broke its key's rule; the message is the rule ("must be ...")."""


# --------------------------------------------------------------------------- value kinds
# Each kind checks one value and returns it converted; it inspects at most two list levels,
# so a value nested a thousand deep is refused without recursing into it.


def _num(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _Bad("must be a number")
    try:
        out = float(v)
    except OverflowError:
        raise _Bad("must be a finite number (|x| < 1.8e308)") from None
    if not math.isfinite(out):
        raise _Bad("must be a finite number")
    return out


def _numbers(n: int | None) -> Callable[[Any], NDArray[np.float64]]:
    what = f"{n} finite numbers" if n else "a non-empty list of finite numbers"

    def check(v: Any) -> NDArray[np.float64]:
        if not isinstance(v, list) or not v or len(v) > MAX_LIST or (n is not None and len(v) != n):
            raise _Bad(f"must be {what}")
        try:
            return np.array([_num(x) for x in v], dtype=float)
        except _Bad:
            raise _Bad(f"must be {what}") from None
    return check


def _matrix3(v: Any) -> NDArray[np.float64]:
    rows = v if isinstance(v, list) and len(v) == 3 else None
    try:
        if rows is None:
            raise _Bad
        return np.array([_numbers(3)(r) for r in rows])
    except _Bad:
        raise _Bad("must be a 3x3 matrix (three rows of three finite numbers)") from None


def _num_or_numbers(v: Any) -> float | NDArray[np.float64]:
    if isinstance(v, list):
        try:
            return _numbers(None)(v)
        except _Bad:
            raise _Bad("must be a finite number or a list of them") from None
    return _num(v)


def _text(v: Any) -> str:
    if not isinstance(v, str):
        raise _Bad("must be a string")
    if len(v) > 4096:
        raise _Bad("must be a string of at most 4096 characters")
    return v


def _name(v: Any) -> str:
    if not isinstance(v, str) or not v or len(v) > MAX_NAME or not v.isprintable():
        raise _Bad(f"must be printable text of 1 to {MAX_NAME} characters")
    return v


def _names(v: Any) -> list[str]:
    if not isinstance(v, list) or not v or len(v) > MAX_LIST:
        raise _Bad("must be a non-empty list of frame names")
    try:
        return [_name(x) for x in v]
    except _Bad:
        raise _Bad(f"must be a list of frame names (printable, 1 to {MAX_NAME} characters each)") from None


def _bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise _Bad("must be true or false")
    return v


def _choice(*options: str) -> Callable[[Any], str]:
    def check(v: Any) -> str:
        if v not in options:
            raise _Bad("must be " + " | ".join(repr(o) for o in options))
        return str(v)
    return check


@dataclass(frozen=True)
class Key:
    """One key of a scene section: its check, whether it is required, and what it means."""

    check: Callable[[Any], Any]
    doc: str
    required: bool = False


_CONTACT_KEYS: dict[str, Key] = {
    "mu": Key(_num, "static friction coefficient, > 0"),
    "torsion": Key(_num, "K' of the soft-finger limit surface (eq. 8'), m; soft contacts"),
    "f_nom": Key(_num, "nominal normal force F_nom, N"),
    "f_crush": Key(_num, "largest normal force F_crush, N"),
    "f_min": Key(_num, "smallest normal force F_min (sensor threshold), N"),
    "alpha": Key(_num, "weight of |f_n - F_nom| in eps (eq. 3)"),
    "beta": Key(_num, "weight of the inverse slip distance in eps (eq. 3)"),
    "model": Key(_choice("soft", "point"), "contact model"),
    "active": Key(_bool, "in the objective (true) or only kept slip-safe (false)"),
}
#: Contact fields without a default in :class:`graspopt.Contact`.
_CONTACT_REQUIRED = ("mu", "f_nom", "f_crush")

#: Every section and key a scene may have.  ``contacts`` is an array of tables.
SCHEMA: dict[str, dict[str, Key]] = {
    "object": {
        "mass": Key(_num, "kg"), "origin": Key(_numbers(3), "moment origin (centre of mass), m"),
        "gravity": Key(_numbers(3), "m/s^2"), "shape": Key(_choice("sphere", "cylinder", "box"), "with [hand]"),
        "center": Key(_numbers(3), "m"), "radius": Key(_num, "m"), "axis": Key(_numbers(3), "cylinder axis"),
        "height": Key(_num, "m"), "size": Key(_numbers(3), "box edge lengths, m"),
        "rotation": Key(_matrix3, "box orientation"),
    },
    "hand": {
        "name": Key(_text, "salisbury | allegro | a URDF path", required=True),
        "fingertips": Key(_names, "URDF fingertip frames, one per finger"),
        "fingertip_radii": Key(_num_or_numbers, "fingertip sphere radii, m"),
        "q_home": Key(_numbers(None), "pre-shape the IK starts from, rad"),
        "torque_limits": Key(_num_or_numbers, "N*m, one number or one per joint"),
    },
    "planner": {"objective": Key(_choice("minmax", "sum", "min_normal"), "what the plan minimises")},
    "defaults": _CONTACT_KEYS,
    "contacts": {
        "name": Key(_name, "label"), "position": Key(_numbers(3), "m", required=True),
        "normal": Key(_numbers(3), "inward, the direction the finger pushes", required=True),
        **_CONTACT_KEYS,
    },
    "wrench": {"force": Key(_numbers(3), "N"), "moment": Key(_numbers(3), "N*m about the origin")},
    "sweep": {"wrench": Key(_numbers(6), "N, N*m", required=True),
              "amplitudes": Key(_numbers(None), "scale of each level", required=True)},
}


def _did_you_mean(word: str, options: list[str]) -> str:
    """``"; did you mean 'x'?"`` for the option ``word`` is closest to (case aside first), else ``""``."""
    same = [o for o in options if o.lower() == word.lower()]
    close = same or difflib.get_close_matches(word.lower(), [o.lower() for o in options], n=1, cutoff=0.6)
    if close and not same:
        close = [next(o for o in options if o.lower() == close[0])]
    return f"; did you mean {close[0]!r}?" if close else ""


def _check_table(source: str, where: str, section: str, table: Any) -> dict[str, Any]:
    """Check one table against SCHEMA[section]; return its converted values."""
    if not isinstance(table, dict):
        raise SceneError(f"{source}: {where}: must be a table")
    keys = SCHEMA[section]
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in keys:
            hint = _did_you_mean(key, list(keys))
            if not hint:  # a key of another section?
                owners = [s for s, ks in SCHEMA.items() if key in ks and s != section]
                hint = f"; it belongs in [{owners[0]}]" if owners else ""
            raise SceneError(f"{source}: {where}.{shorten(key, 40)[1:-1]}: unknown key "
                             f"(known: {', '.join(keys)}){hint}")
        try:
            out[key] = keys[key].check(value)
        except _Bad as exc:
            raise SceneError(f"{source}: {where}.{key} = {shorten(value)}: {exc}") from None
    for key, spec in keys.items():
        if spec.required and key not in out:
            raise SceneError(f"{source}: {where}.{key}: required ({spec.doc}) but missing")
    return out


def _located(source: str, exc: Exception, where: Callable[[str], str | None], fallback: str) -> SceneError:
    """A library ValueError ("field=value: rule") re-worded with the scene key it came from."""
    message = str(exc)
    m = re.match(r"(\w+)[=:\[ ]", message)
    key = where(m.group(1)) if m else None
    text = f"{source}: {key}{message[len(m.group(1)):]}" if m and key else f"{source}: {fallback}: {message}"
    return SceneError(text if len(text) < 400 else text[:397] + "...")


# --------------------------------------------------------------------------- scene


@dataclass
class Scene:
    """A parsed scene: everything needed to plan.

    Attributes
    ----------
    grasp : Grasp
    wrench : (6,) ndarray
        External wrench including the object's weight, N and N*m.
    objective : str
    names : list of str
        One label per contact.
    hand, q : graspopt.robot.Hand and its configuration, or None
    sweep_wrench, sweep_amplitudes : optional disturbance sweep
    source : str
        The file the scene came from.
    warnings : list of str
        Things that are allowed but probably not meant (no [object], outward normals...).
    """

    grasp: Grasp
    wrench: NDArray[np.float64]
    objective: str = "minmax"
    names: list[str] = field(default_factory=list)
    hand: Any = None
    q: NDArray[np.float64] | None = None
    sweep_wrench: NDArray[np.float64] | None = None
    sweep_amplitudes: NDArray[np.float64] | None = None
    source: str = "<scene>"
    warnings: list[str] = field(default_factory=list)


def demo_scene_path(hand: str | None = None) -> Path:
    """Path of the packaged demo scene (three fingers on a cylinder, or on a hand)."""
    name = "demo.toml" if hand is None else f"demo_{hand}.toml"
    path = Path(str(resources.files("graspopt") / "data" / name))
    if not path.exists():
        raise ValueError(f"hand={hand!r}: no demo scene for it (known: salisbury, allegro)")
    return path


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (at most :data:`MAX_SCENE_BYTES`); errors name the file and key."""
    path = Path(path)
    source = shorten(str(path), 200)[1:-1]
    return parse_scene(_read_toml(path, source), source=source)


def _read_toml(path: Path, source: str) -> dict[str, Any]:
    """The TOML document of a scene file (UTF-8, a byte-order mark allowed); SceneError naming ``source``."""
    try:
        raw = read_bounded(path, MAX_SCENE_BYTES)
    except ValueError as exc:
        raise SceneError(f"{source}: scene file: {exc}") from None
    try:
        text = raw.decode("utf-8-sig")  # -sig: a BOM (Windows editors write one) is not part of the TOML
    except UnicodeDecodeError:
        raise SceneError(f"{source}: not UTF-8 text") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{source}: not valid TOML: {shorten(str(exc), 200)[1:-1]}") from None
    except RecursionError:
        raise SceneError(f"{source}: not a scene: values nested too deeply (at most 2 levels)") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's int/str digit limit
        raise SceneError(f"{source}: not a scene: {shorten(str(exc), 200)[1:-1]}") from None


#: The hands ``[hand] name`` knows by name (anything else is a URDF path).
_HANDS = ("salisbury", "allegro")


def _hand(source: str, spec: dict[str, Any]) -> Any:
    from graspopt.robot import Hand

    name = spec["name"]
    builtin = name in _HANDS
    path = Path(name) if Path(name).is_absolute() else Path(source).parent / name
    if not builtin and not path.is_file():
        raise SceneError(f"{source}: hand.name = {shorten(name)}: must be a built-in hand ({' | '.join(_HANDS)}) "
                         f"or the path of a URDF file (relative to the scene file); there is no file "
                         f"{shorten(str(path), 200)}{_did_you_mean(name, list(_HANDS))}")
    if builtin and "fingertips" in spec:
        raise SceneError(f"{source}: hand.fingertips: only with a URDF path (the {name} hand has its own)")
    if not builtin and "fingertips" not in spec:
        raise SceneError(f"{source}: hand.fingertips: required with a URDF path (hand.name = {shorten(name)}) "
                         "but missing")

    def where(key: str) -> str | None:
        return "hand.name" if key == "path" else (f"hand.{key}" if key in SCHEMA["hand"] else None)

    try:
        if builtin:
            hand = Hand.salisbury() if name == "salisbury" else Hand.allegro()
        else:
            hand = Hand.from_urdf(path, fingertips=spec["fingertips"], fingertip_radii=spec.get("fingertip_radii"))
        if {"fingertip_radii", "q_home", "torque_limits"} & spec.keys():
            hand = Hand(hand.model, hand.fingertip_frames, spec.get("fingertip_radii", hand.fingertip_radii),
                        torque_limits=spec.get("torque_limits", hand.torque_limits),
                        q_home=spec.get("q_home", hand.q_home), name=hand.name)
    except (ValueError, TypeError, OSError) as exc:
        raise _located(source, exc, where, "[hand]") from None
    return hand


def _shape(source: str, obj: dict[str, Any]) -> Any:
    from graspopt.robot import Box, Cylinder, Sphere

    kind = obj.get("shape")
    needs = {"sphere": ("center", "radius"), "cylinder": ("center", "radius", "height"),
             "box": ("center", "size")}
    if kind is None:
        raise SceneError(f"{source}: object.shape: required with [hand] (sphere | cylinder | box) but missing")
    for key in needs[kind]:
        if key not in obj:
            raise SceneError(f"{source}: object.{key}: required by shape = {kind!r} but missing")
    unused = {"center", "radius", "axis", "height", "size", "rotation"} - set(needs[kind]) - {
        "cylinder": {"axis"}, "box": {"rotation"}, "sphere": set()}[kind]
    for key in sorted(unused & obj.keys()):
        raise SceneError(f"{source}: object.{key}: not a parameter of shape = {kind!r}")

    def where(key: str) -> str | None:
        return f"object.{key}" if key in SCHEMA["object"] else None

    try:
        if kind == "sphere":
            return Sphere(obj["center"], obj["radius"])
        if kind == "cylinder":
            return Cylinder(obj["center"], obj.get("axis", [0.0, 0.0, 1.0]), obj["radius"], obj["height"])
        return Box(obj["center"], obj.get("rotation", np.eye(3)), obj["size"])
    except (ValueError, TypeError) as exc:
        raise _located(source, exc, where, "[object]") from None


def _planned_wrench(source: str, mass: float, gravity: NDArray[np.float64], wrench_spec: dict[str, Any],
                    sweep: dict[str, Any] | None) -> NDArray[np.float64]:
    """The scene wrench, [wrench] plus the weight (at the origin, the centre of mass); SceneError
    naming the key when it, or a sweep level, leaves the range a wrench can be planned in.

    Each value passes its key's rule alone; a product or sum of them can still be beyond
    ``MAX_MAGNITUDE`` (or overflow), which the planner would refuse without naming the key.
    """
    rule = (f"a planned wrench's entries must be within +-{MAX_MAGNITUDE:g} (N, N*m); larger loads cannot be "
            "planned reliably in double precision")

    def approx(v: NDArray[np.float64]) -> str:  # a computed wrench, to 6 digits (its inputs are echoed exactly)
        return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"

    force, moment = wrench_spec.get("force", np.zeros(3)), wrench_spec.get("moment", np.zeros(3))
    for key, value in (("wrench.force", force), ("wrench.moment", moment)):
        if np.abs(value).max() > MAX_MAGNITUDE:
            raise SceneError(f"{source}: {key} = {shorten(value)}: {rule}")
    with np.errstate(over="ignore", invalid="ignore"):  # beyond the range (or inf): reported below
        weight = mass * gravity
        wrench = np.concatenate([force + weight, moment])
    if not np.abs(weight).max() <= MAX_MAGNITUDE:
        key, value = ("object.gravity", gravity) if np.abs(gravity).max() > mass else ("object.mass", mass)
        raise SceneError(f"{source}: {key} = {shorten(value)}: the weight object.mass x object.gravity is "
                         f"{approx(weight)} N; {rule}")
    if not np.abs(wrench).max() <= MAX_MAGNITUDE:
        raise SceneError(f"{source}: wrench.force = {shorten(force)}: with the weight {approx(weight)} N "
                         f"(object.mass x object.gravity) it is {approx(wrench[:3])} N; {rule}")
    if sweep is None:
        return wrench
    amplitudes, direction = sweep["amplitudes"], sweep["wrench"]
    with np.errstate(over="ignore", invalid="ignore"):
        levels = wrench + amplitudes[:, None] * direction
    bad = ~(np.abs(levels).max(axis=1) <= MAX_MAGNITUDE)
    if bad.any():
        i = int(np.argmax(bad))
        key, value = (("sweep.amplitudes", amplitudes) if abs(amplitudes[i]) > np.abs(direction).max()
                      else ("sweep.wrench", direction))
        raise SceneError(f"{source}: {key} = {shorten(value)}: level {i} (amplitude {amplitudes[i]:g}) plans the "
                         f"wrench {approx(levels[i])} (the scene wrench + amplitude x sweep.wrench); {rule}")
    return wrench


def parse_scene(data: dict[str, Any], source: str = "<scene>") -> Scene:
    """Build a :class:`Scene` from a parsed TOML document (checked against :data:`SCHEMA`)."""
    for key in data:
        if key not in SCHEMA:
            raise SceneError(f"{source}: [{shorten(key, 40)[1:-1]}]: unknown section "
                             f"(known: {', '.join(SCHEMA)}){_did_you_mean(key, list(SCHEMA))}")
    sections = {s: _check_table(source, s, s, data[s]) for s in SCHEMA if s != "contacts" and s in data}
    obj, defaults = sections.get("object", {}), sections.get("defaults", {})
    warnings: list[str] = []
    has_hand, has_contacts = "hand" in data, "contacts" in data
    if has_hand and has_contacts:
        raise SceneError(f"{source}: [[contacts]] and [hand] are exclusive: with [hand] the contacts come from "
                         "the fingertips (IK onto the object); remove one of them")
    if not has_hand and not has_contacts:
        raise SceneError(f"{source}: [[contacts]]: at least one contact table is needed (or a [hand])")
    if not has_hand:
        for key in ("shape", "radius", "axis", "height", "size", "rotation"):
            if key in obj:
                raise SceneError(f"{source}: object.{key}: only with [hand] (the shape is where the fingertips go)")
    if "object" not in data:
        warnings.append("no [object]: the object has no weight; the planned wrench is [wrench] alone")

    mass = obj.get("mass", 0.0)
    if mass < 0:
        raise SceneError(f"{source}: object.mass = {shorten(mass)}: must be >= 0 (kg)")
    origin_key = "object.origin" if "origin" in obj else "object.center"
    try:  # checked here, where its key is known: the grasp would refuse it without naming the file
        origin = point3("origin", obj.get("origin", obj.get("center", np.zeros(3))))
    except ValueError as exc:
        raise _located(source, exc, lambda k: origin_key if k == "origin" else None, origin_key) from None
    gravity = obj.get("gravity", np.array([0.0, 0.0, -9.81]))
    objective = sections.get("planner", {}).get("objective", "minmax")

    hand = q = None
    if has_hand:
        hand = _hand(source, sections["hand"])
        shape = _shape(source, obj)
        missing = [k for k in _CONTACT_REQUIRED if k not in defaults]
        if missing:
            raise SceneError(f"{source}: defaults.{missing[0]}: required with [hand] (the contact fields of "
                             "every fingertip come from [defaults]) but missing")
        try:
            q = hand.grasp_configuration(shape)
        except GraspOptError as exc:
            raise SceneError(f"{source}: [hand]: the fingertips cannot all reach the object: {exc}") from None
        try:
            grasp = hand.grasp(q, shape, origin=origin, **defaults)
        except (ValueError, TypeError) as exc:
            raise _located(source, exc, lambda k: f"defaults.{k}" if k in defaults else None, "[hand]") from None
        names = list(hand.fingertip_frames)
    else:
        tables = data["contacts"]
        if not isinstance(tables, list) or not tables or len(tables) > MAX_LIST:
            raise SceneError(f"{source}: [[contacts]]: must be 1 to {MAX_LIST} contact tables")
        contacts, names = [], []
        for i, table in enumerate(tables):
            key = f"contacts[{i}]"
            spec = _check_table(source, key, "contacts", table)
            params = {**defaults, **{k: v for k, v in spec.items() if k in _CONTACT_KEYS}}
            for needed in _CONTACT_REQUIRED:
                if needed not in params:
                    raise SceneError(f"{source}: {key}.{needed}: required (in this [[contacts]] table or in "
                                     "[defaults]) but missing")

            def where(k: str, spec: dict[str, Any] = spec, key: str = key) -> str | None:
                if k in spec:
                    return f"{key}.{k}"
                return f"defaults.{k}" if k in defaults else (f"{key}.{k}" if k in _CONTACT_KEYS else None)

            try:
                contact = Contact(position=spec["position"], normal=spec["normal"], name=spec.get("name"), **params)
            except (ValueError, TypeError) as exc:
                raise _located(source, exc, where, key) from None
            if np.dot(contact.normal, origin - contact.position) < -1e-9 * (1 + np.linalg.norm(contact.position)):
                warnings.append(f"{key}.normal points away from the object's origin: normals are inward "
                                "(the direction the finger pushes on the object)")
            contacts.append(contact)
            names.append(spec.get("name", f"contact {i}"))
        grasp = Grasp(contacts, origin=origin)

    wrench_spec = sections.get("wrench", {})
    sweep = sections.get("sweep")
    sweep_wrench = sweep["wrench"] if sweep else None
    sweep_amplitudes = sweep["amplitudes"] if sweep else None
    wrench = _planned_wrench(source, mass, gravity, wrench_spec, sweep)
    if not np.any(wrench) and (sweep_wrench is None or not np.any(sweep_wrench)):
        warnings.append("the wrench is zero (no weight, no [wrench], no [sweep]): only the squeeze is planned")
    return Scene(grasp=grasp, wrench=wrench, objective=objective, names=names, hand=hand, q=q,
                 sweep_wrench=sweep_wrench, sweep_amplitudes=sweep_amplitudes, source=source, warnings=warnings)
