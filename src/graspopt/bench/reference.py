"""The references the benchmark measures against: the cvxpy DPP problem and the closed form.

:class:`DPPMinMax` is the reference every speed target is judged against: the min-max
stage-one problem written once in cvxpy with Parameters, re-solved by Clarabel every call.
:func:`closed_form_normal_force` is the paper's single-finger law (eq. 4-5, 11-12), the
reference of the accuracy section.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import NDArray

from graspopt import analytic
from graspopt.contact import Contact, tangent_frames
from graspopt.grasp import Grasp
from graspopt.grasp import grip_transform as grasp_grip_transform
from graspopt.problem import distance_floor, torsion_scale
from graspopt.socp import error_expression, slip_constraints
from graspopt.solvers.settings import PLAN_OPTIONS

__all__ = ["DPPMinMax", "closed_form_normal_force", "grip_transform"]

FloatArray = NDArray[np.float64]


def grip_transform(grasp: Grasp, positions: FloatArray, normals: FloatArray) -> FloatArray:
    """G of ``grasp``'s layout at new positions/normals (equal to Grasp.from_arrays(...).G)."""
    return grasp_grip_transform(positions, tangent_frames(normals)[1], tuple(c.is_soft for c in grasp.contacts),
                                grasp.origin)


class DPPMinMax:
    """The speed targets' reference: the min-max stage-one problem written once in cvxpy (DPP).

    Parameters: ``Gs`` (6 x n_vars), the grip transform scaled as in the planner
    (c = torsion_scale * x), and ``w`` (6,); everything else (the contacts'
    mu, K', F_nom, F_crush, f_min, alpha, beta) is constant.  Every
    :meth:`solve` sets both parameters and re-solves with Clarabel at
    plan_forces' stage-one tolerances (cvxpy re-uses the compiled problem).
    """

    def __init__(self, grasp: Grasp) -> None:
        import cvxpy as cp

        self._cp = cp
        self.grasp = grasp
        self.scale = torsion_scale(grasp)
        n, k = grasp.n_vars, len(grasp)
        self.Gs = cp.Parameter((6, n), name="Gs")
        self.w = cp.Parameter(6, name="w")
        self.x = cp.Variable(n)
        delta = cp.Variable(k)
        self.t = cp.Variable(nonneg=True)
        cons = [self.Gs @ self.x == -self.w]
        for i, (c, j) in enumerate(zip(grasp.contacts, grasp.offsets, strict=True)):
            f_n = self.x[j + 2]
            cons += slip_constraints(c, self.x[j : j + 2], f_n, self.x[j + 3] if c.is_soft else None,
                                     delta[i])
            cons += [delta[i] >= distance_floor(c), f_n >= c.f_min, f_n <= c.f_crush]
            if c.active or c.beta > 0:
                e, extra, _ = error_expression(c, f_n, delta[i])
                cons += extra + [e <= self.t]
        self.problem = cp.Problem(cp.Minimize(self.t), cons)
        if not self.problem.is_dpp():  # pragma: no cover - a formulation error
            raise RuntimeError("the reference problem is not DPP")

    def solve(self, wrench: FloatArray, positions: FloatArray, normals: FloatArray) -> tuple[str, float]:
        """Set the parameters (new geometry) and re-solve; returns (status, t*)."""
        self.Gs.value = grip_transform(self.grasp, positions, normals) * self.scale
        self.w.value = wrench
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            self.problem.solve(solver=self._cp.CLARABEL, **PLAN_OPTIONS)
        value = self.t.value
        return str(self.problem.status), float(value) if value is not None else math.inf


def closed_form_normal_force(contact: Contact, load: float, m: float) -> float:
    """The optimal normal force (N) of eq. 4-5 (point) or eq. 11-12 (soft) for the tangential
    load ``load`` (N) and torsional moment ``m`` (N*m; ignored for a point contact)."""
    common = {"mu": contact.mu, "f_nom": contact.f_nom, "f_crush": contact.f_crush,
              "alpha": contact.alpha, "beta": contact.beta, "f_min": contact.f_min}
    if contact.is_soft:
        return float(analytic.optimal_normal_force_3d(load, m, torsion=contact.k_torsion, **common))
    return float(analytic.optimal_normal_force_2d(load, **common))
