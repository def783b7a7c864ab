"""Candidate grasps: a hand's fingertips placed on a primitive object from random pre-shapes.

:func:`candidates` samples ``n`` start configurations around the hand's pre-shape
(``Hand.q_home``), optionally moves and turns the object a little for each, and runs the
hand's inverse kinematics (:meth:`graspopt.robot.Hand.grasp_configuration`) from each.
Those whose IK converges (every fingertip sphere on the object within the IK's tolerance)
are the candidates; the others are counted, with their reasons, never raised.  The result,
a :class:`CandidateSet`, holds the candidates as arrays (one row each) ready for a grasp
data set (:meth:`CandidateSet.to_dataset`) and for ranking.

The sampling scheme (all draws from one ``numpy.random.Generator`` made from ``seed``,
drawn up front in this order, so that a seed gives the same candidates whatever the
settings' values):

1. joint offsets: ``(n, nq)`` uniform in ``[-joint_spread, +joint_spread]`` rad, added to
   ``q_home`` and clipped to the joint limits: the IK's start ``q0``;
2. object shifts: ``(n, 3)`` uniform in ``[-object_shift, +object_shift]`` m per world axis;
3. object turns: an axis ``(n, 3)`` (a normal draw, normalised: uniform on the sphere) and an
   angle ``(n,)`` uniform in ``[0, object_tilt]`` rad, about the object's centre.

With the defaults (``object_shift = object_tilt = 0``) the object stays where it is given,
so the candidates differ in the pre-shape only: the damped least-squares IK lands each
fingertip near the object point closest to where it starts (docs/own_hand.md).

Cost: the IK is the bottleneck (per iteration one Pinocchio forward pass with the fingertip
Jacobians, and one ``Shape.project`` per finger, which is Python-level and more than half of
the IK's time on a Box).  Measured (1000 samples, ``joint_spread = 0.4``, one of two shared
cores): the Salisbury hand on a 4 x 6 x 4 cm box 1.2 ms CPU (1.6-1.9 ms wall) a sample, 3.1
iterations on average; the Allegro hand on a 5 x 5 x 10 cm box 1.9 ms CPU (3.4-3.8 ms wall),
3.6 iterations, 99.6 % converging.  1e5 Allegro samples on that box, shifted up to 1 cm and
turned up to 0.3 rad: 3 min 9 s, 98.7 % converging (``python examples/rank_allegro_box.py --n 100000``).  A failing
sample runs to ``max_iter``, hence the default 50 (converging ones need < 30; the IK's own
default, 300, makes a failure cost ~20 ms).  A warm start from a neighbour's solution would
save little: from a perturbed pre-shape the IK converges in 3-4 iterations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from graspopt._validate import nonnegative, positive, readonly, shown
from graspopt.exceptions import GraspConfigurationError
from graspopt.grasp import Grasp
from graspopt.robot.hand import Hand
from graspopt.robot.shapes import Box, Cylinder, Shape, Sphere, check_shape

__all__ = ["GRAVITY", "CandidateSet", "candidates"]

#: gravity acceleration in the hand's base (world) frame, m/s^2
GRAVITY = np.array([0.0, 0.0, -9.81])

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CandidateSet:
    """Sampled grasps of one hand on one object (see :func:`candidates`); row i is candidate i.

    Attributes
    ----------
    hand : str
        The hand's name (``Hand.name``).
    object : Shape
        The object as given (its nominal pose); candidate i's own pose is :meth:`object_at`.
    q : (n_ok, nq) numpy.ndarray
        Joint configurations, rad, each within the joint limits.
    positions : (n_ok, k, 3) numpy.ndarray
        Contact points (the object's surface point closest to each fingertip centre), world frame, m.
    normals : (n_ok, k, 3) numpy.ndarray
        Inward unit normals of the object there.
    origins : (n_ok, 3) numpy.ndarray
        Moment origin of each grasp: the object's centre (moved with it), m.
    wrench : (n_ok, 6) numpy.ndarray
        The external wrench to resist: the object's weight ``mass * GRAVITY`` (N) at its centre
        (zero moment, N*m).
    template : Grasp
        The contact parameters (finger i's contact is contact i); its positions are placeholders.
    n_requested : int
        Samples drawn (``n``).
    n_failed : int
        Samples whose IK did not converge (``n_ok + n_failed == n_requested``).
    failures : dict of str to int
        Why they failed: ``"<fingertip frame>: gap"`` (the worst finger stayed off the object) or
        ``": penetration"`` (stuck inside it), with counts.
    sample : (n_ok,) numpy.ndarray
        Index of each candidate among the ``n_requested`` samples.
    iterations : (n_ok,) numpy.ndarray
        IK iterations each took.
    rotations : (n_ok, 3, 3) numpy.ndarray
        The turn applied to the object for each candidate (identity without ``object_tilt``).
    ik_seconds : float
        Wall time spent in the IK, all samples, s.
    """

    hand: str
    object: Shape
    q: FloatArray
    positions: FloatArray
    normals: FloatArray
    origins: FloatArray
    wrench: FloatArray
    template: Grasp
    n_requested: int
    n_failed: int
    failures: dict[str, int] = field(default_factory=dict)
    sample: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    iterations: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    rotations: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    ik_seconds: float = 0.0

    @property
    def n_ok(self) -> int:
        """Number of candidates."""
        return int(self.q.shape[0])

    def __len__(self) -> int:
        return self.n_ok

    def __repr__(self) -> str:
        return (f"CandidateSet({self.hand!r}, {type(self.object).__name__}, n_ok={self.n_ok}, "
                f"n_failed={self.n_failed}, n_requested={self.n_requested})")

    @property
    def seconds_per_sample(self) -> float:
        """Mean IK wall time per sample drawn, s."""
        return self.ik_seconds / max(self.n_requested, 1)

    def _index(self, i: Any) -> int:
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not -self.n_ok <= i < self.n_ok:
            raise ValueError(f"i={shown(i)}: must be an integer in [0, {self.n_ok})")
        return int(i) % self.n_ok

    def object_at(self, i: int) -> Shape:
        """The object in candidate i's pose (moved by the shift and turn drawn for it)."""
        j = self._index(i)
        return moved(self.object, self.origins[j], self.rotations[j])

    def grasp(self, i: int) -> Grasp:
        """Candidate i as a :class:`~graspopt.grasp.Grasp` (the template's contact parameters).

        The same grasp as ``hand.grasp(q[i], object_at(i), **contact_params)``.
        """
        j = self._index(i)
        return Grasp.from_arrays(self.positions[j], self.normals[j], list(self.template.contacts), self.origins[j])

    def to_dataset(self, path: str | Path, **kw: Any) -> Any:
        """Write the candidates as a grasp data set (``graspopt.dataset.write_dataset``): one layout.

        Layout 0 is :attr:`template`; row i is candidate i with ``grasp_id`` ``sample[i]``
        (its index among the samples drawn), its positions, normals, wrench, origin, the
        hand's name and q.  ``**kw`` goes to ``write_dataset`` (``rows_per_group``,
        ``overwrite``).

        Returns
        -------
        graspopt.dataset.GraspDataset
        """
        from graspopt.dataset import write_dataset

        return write_dataset(
            path,
            {0: self.template},
            layout_ids=np.zeros(self.n_ok, dtype=np.int32),
            positions=self.positions,
            normals=self.normals,
            wrenches=self.wrench,
            origins=self.origins,
            grasp_ids=np.asarray(self.sample, dtype=np.int64),
            hand=self.hand,
            q=self.q,
            **kw,
        )


def moved(obj: Shape, center: FloatArray, rotation: FloatArray) -> Shape:
    """A Sphere, Cylinder or Box with its centre at ``center`` and turned by ``rotation`` about it."""
    if isinstance(obj, Sphere):
        return Sphere(center, obj.radius)
    if isinstance(obj, Cylinder):
        return Cylinder(center, rotation @ obj.axis, obj.radius, obj.height)
    if isinstance(obj, Box):
        return Box(center, rotation @ obj.rotation, obj.size)
    if np.array_equal(center, obj.center) and np.array_equal(rotation, np.eye(3)):
        return obj
    raise ValueError(f"obj={shown(obj)}: only a Sphere, Cylinder or Box can be moved (object_shift, object_tilt)")


def _generator(seed: Any) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed={shown(seed)}: must be an integer >= 0 or a numpy.random.Generator")
    return np.random.default_rng(int(seed))


def candidates(
    hand: Hand,
    obj: Shape,
    n: int,
    seed: int | np.random.Generator,
    *,
    mass: float = 0.1,
    joint_spread: float = 0.4,
    object_shift: float = 0.0,
    object_tilt: float = 0.0,
    tol: float = 1e-6,
    max_iter: int = 50,
    progress: bool = False,
    **contact_params: Any,
) -> CandidateSet:
    """Sample ``n`` grasps of ``hand`` on ``obj`` and keep those its IK can reach.

    The sampling scheme is in the module's notes (:mod:`graspopt.sampling`).

    Parameters
    ----------
    hand : Hand
        The hand; its ``q_home`` is the pre-shape the samples perturb.
    obj : Sphere, Cylinder, Box or another Shape
        The object, in the hand's base frame (any Shape without ``object_shift`` and
        ``object_tilt``; the primitives with them).
    n : int
        Samples to draw, >= 1.
    seed : int or numpy.random.Generator
        The random stream: an int >= 0 (``numpy.random.default_rng(seed)``) or a Generator
        (which is advanced).
    mass : float, default 0.1
        Object mass, kg: each candidate's wrench is its weight ``mass * GRAVITY`` at its centre.
    joint_spread : float, default 0.4
        Largest joint offset from ``q_home``, rad (offsets uniform, then clipped to the limits).
    object_shift : float, default 0
        Largest shift of the object's centre along each world axis, m.
    object_tilt : float, default 0
        Largest turn of the object about its centre, rad, in [0, pi].
    tol : float, default 1e-6
        The IK's tolerance: largest |gap| between a fingertip sphere and the object, m.
    max_iter : int, default 50
        IK iteration limit (a failing sample costs this many iterations).
    progress : bool, default False
        Show a tqdm bar (stderr).
    **contact_params
        Contact parameters of :meth:`Hand.grasp` (``mu``, ``f_nom``, ``f_crush``, ``torsion``,
        ...; a list gives one per finger), checked once before sampling.

    Returns
    -------
    CandidateSet
        ``n_ok + n_failed == n``.
    """
    if not isinstance(hand, Hand):
        raise ValueError(f"hand={shown(hand)}: must be a graspopt.Hand")
    check_shape(obj)
    if isinstance(n, bool | np.bool_) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n={shown(n)}: must be an integer >= 1 (the number of samples)")
    n = int(n)
    rng = _generator(seed)
    mass = positive("mass", mass, "kg")
    joint_spread = nonnegative("joint_spread", joint_spread, "rad")
    object_shift = nonnegative("object_shift", object_shift, "m")
    object_tilt = nonnegative("object_tilt", object_tilt, "rad")
    if object_tilt > np.pi:
        raise ValueError(f"object_tilt={shown(object_tilt)}: must be <= pi (rad)")
    tol = positive("tol", tol, "m")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
        raise ValueError(f"max_iter={shown(max_iter)}: must be an integer >= 1")
    if not isinstance(progress, bool):
        raise ValueError(f"progress={shown(progress)}: must be True or False")
    if (object_shift > 0.0 or object_tilt > 0.0) and not isinstance(obj, Sphere | Cylinder | Box):
        raise ValueError(f"obj={shown(obj)}: object_shift and object_tilt need a Sphere, Cylinder or Box")
    # the contact parameters, checked once (positions are placeholders: tol=None accepts any gap)
    try:
        template = hand.grasp(hand.q_home, obj, tol=None, **contact_params)
    except TypeError as exc:  # Contact's own: a missing or unknown parameter
        raise ValueError(f"contact_params={shown(contact_params)}: {exc} (Contact's parameters: mu, f_nom, "
                         "f_crush, torsion, ...)") from exc

    offsets = rng.uniform(-joint_spread, joint_spread, size=(n, hand.nq))
    shifts = rng.uniform(-object_shift, object_shift, size=(n, 3))
    axes = rng.normal(size=(n, 3))
    angles = rng.uniform(0.0, object_tilt, size=n)

    k = hand.n_fingers
    moving = object_shift > 0.0 or object_tilt > 0.0
    qs: list[FloatArray] = []
    pos: list[FloatArray] = []
    nrm: list[FloatArray] = []
    origins: list[FloatArray] = []
    rots: list[FloatArray] = []
    kept: list[int] = []
    iters: list[int] = []
    failures: dict[str, int] = {}
    from tqdm import tqdm

    ik_seconds = 0.0
    for s in tqdm(range(n), desc=f"candidates {hand.name}", disable=not progress, leave=False, unit="grasp"):
        if moving:
            norm = float(np.linalg.norm(axes[s]))
            axis = axes[s] / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])
            rot = pin.exp3(float(angles[s]) * axis)  # the rotation by the angle about the unit axis
            shape = moved(obj, obj.center + shifts[s], rot)
        else:
            rot, shape = np.eye(3), obj
        q0 = hand.clip(hand.q_home + offsets[s])
        t0 = time.perf_counter()
        try:
            q, info = hand.grasp_configuration(shape, q0=q0, tol=tol, max_iter=int(max_iter), return_info=True)
        except GraspConfigurationError as exc:
            ik_seconds += time.perf_counter() - t0
            reason = f"{exc.frame}: {'penetration' if exc.residual < 0.0 else 'gap'}"
            failures[reason] = failures.get(reason, 0) + 1
            continue
        ik_seconds += time.perf_counter() - t0
        if not np.max(np.abs(info["residuals"])) <= tol:  # the IK's own verdict, checked again
            failures["residual above tol"] = failures.get("residual above tol", 0) + 1
            continue
        centres = hand.state(q).fingertip_positions  # the IK's last forward pass (kept by the hand)
        p = np.empty((k, 3))
        nn = np.empty((k, 3))
        for i in range(k):
            p[i], n_out, _ = shape.project(centres[i])
            nn[i] = -n_out
        qs.append(q)
        pos.append(p)
        nrm.append(nn)
        origins.append(np.array(shape.center, dtype=float))
        rots.append(rot)
        kept.append(s)
        iters.append(int(info["iterations"]))

    n_ok = len(kept)
    weight = np.concatenate([mass * GRAVITY, np.zeros(3)])
    return CandidateSet(
        hand=hand.name,
        object=obj,
        q=readonly(np.array(qs, dtype=float).reshape(n_ok, hand.nq)),
        positions=readonly(np.array(pos, dtype=float).reshape(n_ok, k, 3)),
        normals=readonly(np.array(nrm, dtype=float).reshape(n_ok, k, 3)),
        origins=readonly(np.array(origins, dtype=float).reshape(n_ok, 3)),
        wrench=readonly(np.tile(weight, (n_ok, 1))),
        template=template,
        n_requested=n,
        n_failed=n - n_ok,
        failures=dict(sorted(failures.items())),
        sample=readonly(np.array(kept, dtype=np.int64)),  # type: ignore[arg-type]
        iterations=readonly(np.array(iters, dtype=np.int64)),  # type: ignore[arg-type]
        rotations=readonly(np.array(rots, dtype=float).reshape(n_ok, 3, 3)),
        ik_seconds=ik_seconds,
    )
