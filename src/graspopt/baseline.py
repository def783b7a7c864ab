"""The analytic-law baseline: the paper's closed form applied finger by finger.

This is what a hand running the paper's single-finger law on every finger
would do, and the reference the multi-finger min-max planner is measured
against (``graspopt bench``'s quality section).  It is a heuristic, not an optimiser:

1. start from the minimum-norm equilibrium solution ``c = grasp.particular_solution(w)``
   (least squares, ``G c = -w``): it gives every finger its tangential load
   ``f_t`` and torsional moment ``m``;
2. set every finger's normal force by the closed form from that load:
   eq. 11-12 (:func:`graspopt.analytic.optimal_normal_force_3d`) for a soft
   contact, eq. 4-5 (:func:`graspopt.analytic.optimal_normal_force_2d`) for a
   point contact, clipped to ``[f_min, F_crush]``;
3. restore equilibrium with the smallest correction ``dc = -G^+ (G c + w)``
   (the orthogonal projection onto ``G c = -w``, which changes the contact
   vector as little as possible; see *metric* below);
4. the correction changes the tangential loads, so repeat 2-3 until the
   contact vector settles: ``c`` is a fixed point of T = (project o law),
   ``||T(c) - c||_inf <= tol (1 + ||c||_inf)``, or ``max_iter`` is reached.

The plain repetition c <- T(c) contracts slowly (often hundreds of rounds to
1e-9), so during the first half of ``max_iter`` rounds it is accelerated by
Anderson mixing (memory ``anderson``, history dropped whenever the residual
grows); the second half takes plain steps, which settle in the few cases where
the mixing oscillates between the law's kinks.  Either way the result is a
fixed point of the same T (``anderson=0`` gives the plain repetition).  T need
not have a unique fixed point (the law has kinks at F_nom and F_crush): in
a few per cent of random grasps the mixed and the plain repetition settle on
different ones.

The returned plan is always the last *corrected* vector, so it is in
equilibrium whenever ``G`` can balance the wrench at all; whether the normal
forces then still follow the law is reported, not hidden: ``info["converged"]``,
``info["iterations"]`` and ``info["law_residual"]`` (max |f_n - law(f_t, m)|
over the contacts, N, at the returned plan).  A plan that does not converge is
still returned (status ``"not_converged"``); the law never looks at the other
fingers, so it can also be slip-unsafe or crush-limited: the plan's margins and
eps (computed by :meth:`ForcePlan.from_contact_vector`, exactly as for the
planners) show it.

Decisions (documented because the paper has only one finger):

- **Passive contacts** (``active=False``: no sensing, no eps in the objective)
  get the law with beta = 0 (regime a, alpha/beta = infinity): f_n =
  max{F_nom, f_t/mu + |m|/K'} clipped to [f_min, F_crush], i.e. they keep F_nom
  unless the friction load needs more, and then sit on the slip boundary.
  A passive finger has no tactile sensor to know its slip distance, so it
  cannot ask for a safety margin; but it must still push hard enough to hold.
- **Metric** of the "smallest correction": the torsion-scaled coordinates
  the planner uses (``m / K'`` instead of ``m`` for soft contacts, so every
  coordinate is a force in N; :func:`graspopt.layout.torsion_scale`).  In raw
  coordinates a torsional moment costs as little as a force of the same number
  but a moment of 1 N*m needs f_n >= 1/K' ~ 200 N, so the raw least-squares
  solution loads the torsion and the law then asks for huge normal forces.
  The starting point (step 1) is the minimum-norm solution in the same metric;
  ``metric="raw"`` uses ``grasp.particular_solution`` and the raw projection.
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt import analytic
from graspopt._validate import shown
from graspopt.grasp import Grasp, as_wrench
from graspopt.layout import Layout
from graspopt.solution import ForcePlan
from graspopt.status import CONVERGED, NOT_CONVERGED

__all__ = ["analytic_law_normal_forces", "analytic_law_plan"]

FloatArray = NDArray[np.float64]

#: Anderson history is dropped when the fixed-point residual grows by more than this factor.
ANDERSON_RESTART = 2.0


def analytic_law_normal_forces(
    grasp: Grasp, f_t: ArrayLike, m: ArrayLike, _layout: Layout | None = None
) -> FloatArray:
    """Each contact's normal force by the paper's closed form, given its load.

    ``f_t`` (k,) tangential-force magnitudes, N; ``m`` (k,) torsional moments,
    N*m (ignored for point contacts).  Soft contacts: eq. 11-12; point
    contacts: eq. 4-5; passive contacts: the beta = 0 law (see the module
    docstring).  Clipped to [f_min, F_crush].
    """
    a = Layout.from_grasp(grasp) if _layout is None else _layout
    f_t = np.abs(np.asarray(f_t, dtype=float))
    m = np.abs(np.asarray(m, dtype=float))
    # a passive contact follows the beta = 0 law (module notes)
    common = {"mu": a.mu, "f_nom": a.f_nom, "f_crush": a.f_crush, "alpha": np.where(a.active, a.alpha, 1.0),
              "beta": np.where(a.active, a.beta, 0.0), "f_min": a.f_min}
    soft = np.asarray(analytic.optimal_normal_force_3d(f_t, m, torsion=a.torsion, **common))
    point = np.asarray(analytic.optimal_normal_force_2d(f_t, **common))
    return np.where(a.soft, soft, point)


def _loads(c: FloatArray, normal_idx: NDArray[np.intp],
           moment_idx: NDArray[np.intp], soft: NDArray[np.bool_]) -> tuple[FloatArray, FloatArray]:
    f_t = np.hypot(c[normal_idx - 2], c[normal_idx - 1])
    m = np.where(soft, c[moment_idx], 0.0)
    return f_t, m


def analytic_law_plan(
    grasp: Grasp,
    wrench: ArrayLike,
    *,
    max_iter: int = 50,
    tol: float = 1e-9,
    metric: Literal["scaled", "raw"] = "scaled",
    anderson: int = 5,
) -> ForcePlan:
    """The analytic-law baseline plan (module docstring): closed form per finger + equilibrium projection.

    Parameters
    ----------
    grasp : Grasp
    wrench : (6,) array_like
        External wrench on the object [N, N*m], moments about ``grasp.origin``.
    max_iter : int
        Most law + projection rounds.
    tol : float
        Convergence: ``||T(c) - c||_inf <= tol * (1 + ||c||_inf)`` (c in N and N*m).
    metric : {"scaled", "raw"}
        Norm of the smallest correction: torsion-scaled coordinates (default) or raw ones.
    anderson : int
        Anderson memory for the first ``max_iter // 2`` rounds; 0 for the plain repetition.

    Returns
    -------
    ForcePlan
        ``objective_name="analytic_law"``; ``status`` is ``"converged"`` or
        ``"not_converged"``; ``info`` holds ``iterations``, ``converged``,
        ``law_residual`` (N; max |f_n - law(f_t, m)| at the returned plan, which
        is not 0 in general: the projection moves the normal forces too),
        ``equilibrium_residual``, ``accelerated_steps`` and ``metric``.
    """
    start = time.perf_counter()
    w = as_wrench(wrench)
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp={grasp!r}: must be a graspopt.Grasp")
    if max_iter < 1:
        raise ValueError(f"max_iter={shown(max_iter)}: must be >= 1")
    if anderson < 0:
        raise ValueError(f"anderson={shown(anderson)}: must be >= 0")
    if metric not in ("scaled", "raw"):
        raise ValueError(f"metric={metric!r}: must be 'scaled' or 'raw'")
    if len(grasp) == 0:
        raise ValueError("grasp has no contacts")
    layout = Layout.from_grasp(grasp)
    soft = layout.soft
    offsets = layout.offsets
    normal_idx = layout.fn_index
    moment_idx = np.where(soft, offsets + 3, offsets)  # point contacts: a dummy index, masked

    scale = layout.scale if metric == "scaled" else np.ones(grasp.n_vars)
    G_s = grasp.G * scale  # G c = G_s x with c = scale * x
    G_pinv = np.linalg.pinv(G_s)

    def project(c: FloatArray) -> FloatArray:
        return c - scale * (G_pinv @ (grasp.G @ c + w))

    def law_step(c: FloatArray) -> FloatArray:
        f_t, m = _loads(c, normal_idx, moment_idx, soft)
        law = c.copy()
        law[normal_idx] = analytic_law_normal_forces(grasp, f_t, m, layout)
        return project(law)

    c = scale * (G_pinv @ -w)  # minimum-norm equilibrium solution in the chosen metric
    converged = False
    iterations = 0
    xs: list[FloatArray] = []  # Anderson history: iterates and their residuals T(x) - x
    gs: list[FloatArray] = []
    accelerated = 0
    for iterations in range(1, max_iter + 1):  # noqa: B007 - the count is reported
        t_c = law_step(c)
        g = t_c - c
        step = float(np.abs(g).max())
        if step <= tol * (1.0 + float(np.abs(c).max())):
            c = t_c
            converged = True
            break
        if gs and step > ANDERSON_RESTART * float(np.abs(gs[-1]).max()):
            xs.clear()  # the residual grew: drop the history, take a plain step
            gs.clear()
        xs.append(c)
        gs.append(g)
        del xs[:-anderson - 1], gs[:-anderson - 1]
        c = t_c
        if anderson and len(gs) > 1 and iterations <= max_iter // 2:
            dX = np.column_stack([xs[i + 1] - xs[i] for i in range(len(xs) - 1)])
            dG = np.column_stack([gs[i + 1] - gs[i] for i in range(len(gs) - 1)])
            gamma = np.linalg.lstsq(dG / scale[:, None], g / scale, rcond=None)[0]
            candidate = xs[-1] + g - (dX + dG) @ gamma
            if np.all(np.isfinite(candidate)):
                # an affine combination of points on G c = -w; re-projected against rounding
                c = project(candidate)
                accelerated += 1
    f_t, m = _loads(c, normal_idx, moment_idx, soft)
    law_residual = float(np.abs(c[normal_idx] - analytic_law_normal_forces(grasp, f_t, m, layout)).max())
    info: dict[str, object] = {
        "iterations": iterations,
        "converged": converged,
        "law_residual": law_residual,
        "equilibrium_residual": float(np.abs(grasp.G @ c + w).max()),
        "accelerated_steps": accelerated,
        "metric": metric,
    }
    return ForcePlan.from_contact_vector(
        grasp, w, c, status=CONVERGED if converged else NOT_CONVERGED,
        solve_time=time.perf_counter() - start, objective_name="analytic_law", info=info, layout=layout,
    )
