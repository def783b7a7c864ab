"""What every ForcePlanner backend shares: the contact layout and the backend interface.

A backend is built once for a contact layout (count, models and parameters of
the contacts, the objective) and then solves one tick at a time from the
numbers that change: the scaled grip transform ``Gs = G * scale`` (6, n), the
external wrench and, with a hand, the scaled torque map ``Ts = T * scale``.
It works in the planner's scaled local variables x (c = scale * x, see
:func:`graspopt.planner.torsion_scale`) and returns x, never raising for
numerical trouble: failures come back as a status string.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt.grasp import Grasp
from graspopt.planner import distance_floor, nominal_plan, tie_break_weight, torsion_scale

__all__ = ["Backend", "BackendResult", "Layout", "ACCEPTED"]

FloatArray = NDArray[np.float64]

#: Statuses whose x is a usable plan (plan_forces accepts the same two).
ACCEPTED = ("optimal", "optimal_inaccurate")


@dataclass(frozen=True)
class Layout:
    """Per-contact parameters of a grasp as arrays, in contact order."""

    k: int
    n_vars: int
    offsets: NDArray[np.int64]
    soft: NDArray[np.bool_]
    active: NDArray[np.bool_]
    mu: FloatArray
    torsion: FloatArray  # 1.0 for point contacts (unused there)
    slip_norm: FloatArray  # N of eq. 10 (soft) or sqrt(mu^2 + 1)
    f_nom: FloatArray
    f_crush: FloatArray
    f_min: FloatArray
    alpha: FloatArray
    beta: FloatArray
    floor: FloatArray  # planner.distance_floor per contact
    scale: FloatArray  # planner.torsion_scale (n_vars,)
    nominal: FloatArray  # planner.nominal_plan (scaled x)
    weight: FloatArray  # planner.nominal_plan weights (n_vars,)
    tie_break_weight: float  # planner.tie_break_weight

    @classmethod
    def from_grasp(cls, grasp: Grasp) -> Layout:
        cs = grasp.contacts
        nominal, weight = nominal_plan(grasp)

        def arr(values: list[float]) -> FloatArray:
            return np.array(values, dtype=float)

        return cls(
            k=len(cs), n_vars=grasp.n_vars, offsets=np.array(grasp.offsets, dtype=np.int64),
            soft=np.array([c.is_soft for c in cs], dtype=bool),
            active=np.array([c.active for c in cs], dtype=bool),
            mu=arr([c.mu for c in cs]),
            torsion=arr([float(c.torsion) if c.is_soft else 1.0 for c in cs]),  # type: ignore[arg-type]
            slip_norm=arr([c.slip_norm for c in cs]), f_nom=arr([c.f_nom for c in cs]),
            f_crush=arr([c.f_crush for c in cs]), f_min=arr([c.f_min for c in cs]),
            alpha=arr([c.alpha for c in cs]), beta=arr([c.beta for c in cs]),
            floor=arr([distance_floor(c) for c in cs]), scale=torsion_scale(grasp),
            nominal=nominal, weight=weight, tie_break_weight=tie_break_weight(grasp),
        )

    @property
    def fn_index(self) -> NDArray[np.int64]:
        """Index of each contact's f_n in x."""
        return self.offsets + 2

    def slack_over_distance(self) -> FloatArray:
        """Coefficient of delta in the scaled slip cones: N / K' (soft) or sqrt(mu^2+1) (point)."""
        return np.where(self.soft, self.slip_norm / self.torsion, self.slip_norm)


@dataclass
class BackendResult:
    """One tick's answer: the scaled local vector x (None when unusable) and a status."""

    x: FloatArray | None
    status: str
    info: dict[str, object] = field(default_factory=dict)


class Backend:
    """Interface of a ForcePlanner backend (one per file in :mod:`graspopt.solvers`)."""

    #: backend name as given to ForcePlanner ("clarabel", "qp:osqp"...)
    name: str = "base"

    def __init__(self, layout: Layout, objective: str, *, n_torque: int = 0) -> None:
        self.layout = layout
        self.objective = objective
        self.n_torque = n_torque

    def solve(
        self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
        torque_limits: FloatArray | None = None, *, true_eps: Any = None,
    ) -> BackendResult:  # pragma: no cover - interface
        """Plan for the scaled grip transform ``Gs`` and wrench ``w``; never raises on bad numbers.

        ``true_eps(x)``, when given, evaluates the exact max eps (eq. 3) of a solution, so a
        backend can check its own answer against the cone program's optimum.
        """
        raise NotImplementedError
