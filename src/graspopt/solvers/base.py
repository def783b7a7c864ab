"""What every ForcePlanner backend shares: the backend interface and the polish of an answer.

A backend is built once for a contact layout (count, models and parameters of
the contacts, the objective) and then solves one tick at a time from the
numbers that change: the scaled grip transform ``Gs = G * scale`` (6, n), the
external wrench and, with a hand, the scaled torque map ``Ts = T * scale``.
It works in the planner's scaled local variables x (c = scale * x, see
:func:`graspopt.planner.torsion_scale`) and returns x, never raising for
numerical trouble: failures come back as a status string (:mod:`graspopt.status`).
A backend is made known to ForcePlanner by :func:`graspopt.solvers.register_backend`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt.kernels import (
    polish_compiled,
    project_equilibrium_compiled,
    slack_weights_compiled,
    slip_slack_compiled,
)
from graspopt.layout import Layout
from graspopt.status import ACCEPTED

__all__ = ["ACCEPTED", "Backend", "BackendResult", "Layout", "polish", "project_equilibrium", "slack_weights",
           "slip_slack"]

FloatArray = NDArray[np.float64]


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
    #: ticks this backend handed to another solver because it could not certify its own answer
    fallbacks: int = 0
    #: True when the backend's plans are unique by the one-solve tie-break (problem.TieBreakScale)
    tie_break: bool = False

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


def project_equilibrium(x: FloatArray, Gs: FloatArray, w: FloatArray, weight: FloatArray | None = None) -> None:
    """x -= M^-1 Gs' (Gs M^-1 Gs')^-1 (Gs x + w) in place: the closest point (metric M) that balances w exactly.

    An interior-point iterate balances the wrench only to the solver's tolerance; the
    correction is of that order.  ``weight`` (the diagonal of M) keeps it off the
    contacts close to their slip boundary, whose eps a small move changes most.
    A rank-deficient Gs leaves x as it is (the caller's checks decide).  Compiled:
    :func:`graspopt.kernels.project_equilibrium_compiled`.
    """
    project_equilibrium_compiled(x, np.ascontiguousarray(Gs, dtype=float), np.asarray(w, dtype=float),
                                 np.ones_like(x) if weight is None else np.asarray(weight, dtype=float))


def slack_weights(layout: Layout, slack: FloatArray) -> FloatArray:
    """Per-variable weights 1 / slack_i^2 of contact i's variables (project_equilibrium's metric).

    The slacks are floored at 1e-6 of the largest, so that the 6 x 6 system of the
    projection stays well conditioned (a contact on its floor next to one far from
    slip made it singular: a 1e17 weight ratio, and the correction was lost).
    """
    out = np.empty(layout.n_vars)
    slack_weights_compiled(np.asarray(slack, dtype=float), layout.offsets, out)
    return out


def polish(x: FloatArray, Gs: FloatArray, w: FloatArray, layout: Layout, slack: FloatArray) -> None:
    """A solver's answer put exactly onto equilibrium and back inside every slip floor, in place.

    1. :func:`project_equilibrium` in the metric of :func:`slack_weights` (``slack``: the
       solver's c delta per contact), so the correction goes to contacts far from slip;
    2. a contact that the tolerances left short of its floor (the cone's slack
       r_i = mu f_n - mu |m / K'| - ||f_t|| below c_i delta_floor_i, with a 1e-6 relative
       margin) gets the missing f_n, the smallest change that restores it, and equilibrium
       is projected again with that contact held (weight 1e8 x the heaviest other);
    3. a normal force the projection left above F_crush or below f_min is put back on the
       limit and held there (its f_n weighted as a held contact) in the next projection;
    at most three rounds.
    The caller's checks (ForcePlanner: solution.verdict) judge the result.  Compiled
    (:func:`graspopt.kernels.polish_compiled`): it runs every tick.
    """
    target = layout.floor * layout.slack_over_distance() * (1.0 + 1e-6)
    polish_compiled(x, np.ascontiguousarray(Gs, dtype=float), np.asarray(w, dtype=float), layout.offsets,
                    layout.soft, layout.mu, target, layout.f_min, layout.f_crush, np.asarray(slack, dtype=float))


def slip_slack(layout: Layout, x: FloatArray) -> FloatArray:
    """Per contact, the slack of the program's slip cone at x: mu f_n - mu |m / K'| - ||f_t|| (N)."""
    out = np.empty(layout.k)
    slip_slack_compiled(np.asarray(x, dtype=float), layout.offsets, layout.soft, layout.mu, out)
    return out
