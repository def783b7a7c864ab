"""Bulk planning: thousands of grasps of one contact layout in one call, in parallel over the cores.

A grasp synthesiser ranks candidate grasps by the paper's robustness figure: the
min-max eps of each (lower is more robust).  :func:`plan_batch` plans B grasps
that share their contacts' parameters (mu, K', F_nom, F_crush, alpha, beta, ...)
but not their geometry: it builds every grasp's tangent frames and grip
transform and runs the native solver (:mod:`graspopt.solvers.ipm`) inside one
compiled loop (numba ``prange``); a second compiled loop tests each grip transform's
rank, polishes each answer and completes it for its certificate; the plans are
evaluated and checked with the same code as a single plan
(:class:`graspopt.solution.ContactArrays`), and certified in a third compiled loop
(:func:`graspopt._certificate_kernels.certify_batch_compiled`).

Each grasp is planned as a fresh ``ForcePlanner(grasp, backend="native")``
would plan it (the same kernel, the same tie-break weight rule), so the batch
and one-at-a-time calls give the same plans; a grasp the kernel cannot certify
is re-planned one at a time (with the Clarabel fallback) and counted in
``BatchPlan.replanned``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt import problem
from graspopt._certificate_kernels import certify_batch_compiled, complete_compiled
from graspopt._jit import njit, prange
from graspopt._validate import MAX_MAGNITUDE, float_array
from graspopt.certificate import (
    _RAY_ANGLES,
    CERTIFY_ATOL,
    CERTIFY_RTOL,
    CIRCLE_RAYS,
    FORCE_RTOL,
    WIDTH_PAD,
    Certificate,
    Certifier,
    _cone_arrays,
    conic_of,
    level_boxes,
)
from graspopt.contact import Contact
from graspopt.grasp import Grasp
from graspopt.kernels import grip_transform_compiled, polish_compiled, singular_values_compiled
from graspopt.problem import (
    OBJECTIVES,
    ConicProgram,
    Layout,
    TieBreakScale,
    build_program,
    meets_bound,
    tie_break_terms,
)
from graspopt.solution import EQUILIBRIUM_RTOL, LIMIT_TOL, ContactArrays
from graspopt.solvers import ipm
from graspopt.solvers.native import STATUS_MAP, NativeBackend, calibration_vector, dual_certified
from graspopt.status import BAD_INPUT, INFEASIBLE

__all__ = ["REASONS", "BatchPlan", "flag_reason", "plan_batch", "plan_grasps"]

FloatArray = NDArray[np.float64]



@dataclass(frozen=True)
class BatchPlan:
    """Plans of B grasps, as arrays (grasp index first).  SI units, world frame.

    Attributes
    ----------
    objective : (B,) ndarray
        max eps_i over the active contacts (inf without a plan): lower is more robust.
    status : (B,) ndarray of str
        ``"optimal"`` (checked: equilibrium, limits, the bound), ``"infeasible"``, or the
        solver's flag for a plan that is not a solution (``"solver_error"``...).
    reason : (B,) ndarray of str
        Why a grasp has no optimal plan (:data:`REASONS`); ``""`` when it has one.
        ``"at_load_limit"``: the wrench is within diagnosis.AT_LOAD_LIMIT_RTOL (1e-4) of the
        grasp's load capacity along its direction, where the slip distances vanish (ForcePlanner's
        rule, diagnosis.note_load_limit); ``"bound_missed"``: the best plan found exceeds the
        solver's bound on max eps by more than problem.STAGE2_ACCEPT; ``"checks_failed"``: it misses
        a limit or equilibrium (solution.verdict); ``"infeasible"``: the solver's certificate that
        no plan exists; ``"bad_input"``: non-finite numbers, a zero normal or magnitudes beyond
        1e12 (N, N*m, m: ForcePlanner's rule, docs/conventions.md); otherwise the
        solver's status (``"solver_error"``, ``"optimal_inaccurate"``...).
    contact_vector : (B, n_vars) ndarray
        Local contact coordinates (f_t1, f_t2, f_n[, m]) per contact; NaN without a plan.
    forces_world, moments_world : (B, k, 3) ndarray
        What each finger applies on the object, N and N*m.
    normal_forces, torsional_moments, epsilon, margins : (B, k) ndarray
        Per-contact f_n (N), m (N*m), eps (eq. 3) and slip margin (>= 0 when safe).
    tangential_forces : (B, k, 2) ndarray
        Local tangential force, N.
    equilibrium_residual : (B,) ndarray
        ||G c + w||_inf, N or N*m.
    iterations : (B,) ndarray
        Interior-point iterations per grasp (both solves of a re-scaled tie-break).
    lower_bound : (B,) ndarray
        graspopt's checked lower bound on each grasp's optimum (:mod:`graspopt.certificate`; NaN
        without a plan): an ``"optimal"`` grasp's objective is within 1e-6 (relative) of it, and
        a plan whose bound does not prove that is re-planned by ForcePlanner (its second opinions), and
        ``"optimal_inaccurate"`` with reason ``"not_certified"`` if that one is not proven either.
    replanned : int
        Grasps re-planned one at a time because the kernel could not certify them or the certificate
        could not prove them.
    """

    objective: FloatArray
    status: NDArray[np.str_]
    reason: NDArray[np.str_]
    contact_vector: FloatArray
    forces_world: FloatArray
    moments_world: FloatArray
    normal_forces: FloatArray
    tangential_forces: FloatArray
    torsional_moments: FloatArray
    epsilon: FloatArray
    margins: FloatArray
    equilibrium_residual: FloatArray
    iterations: NDArray[np.int64]
    lower_bound: FloatArray
    replanned: int = 0
    info: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.objective)

    def is_optimal(self) -> NDArray[np.bool_]:
        """(B,) mask of the grasps with a checked optimal plan."""
        return np.asarray(self.status == "optimal")

    def ranking(self) -> NDArray[np.int64]:
        """Grasp indices from the most robust (lowest max eps) to the least; grasps without a plan last."""
        return np.argsort(np.where(self.is_optimal(), self.objective, np.inf), kind="stable")


@njit(cache=True, parallel=True, error_model="numpy")
def _batch_kernel(positions, normals, wrenches, origins, soft, offsets, scale, indptr, indices, data0, b0, q0, p0,
                  cone_type, cone_start, cone_dim, blk_start, row_kind, twin, upos, g_pos, g_row, g_col, x_new, tb_q,
                  tb_p, i_t, t_ref0, tie_weight, rescale, tie_break, calibration, settings, X, frames, G, info):
    """Frames, grip transform and the native solve of every grasp (prange over the batch).

    The tie-break weight follows a fresh ForcePlanner's first tick: set inside the first
    solve (w = tie_weight t*, ipm.conic_solve's ``calibration``); a solve whose t is off that
    reference by more than ``rescale`` is repeated at w(t) (problem.TieBreakScale).
    """
    B = positions.shape[0]
    no_calibration = np.zeros(3)
    for g in prange(B):
        data = data0.copy()
        b = b0.copy()
        q = q0.copy()
        p = p0.copy()
        grip_transform_compiled(positions[g], normals[g], origins[g], soft, offsets, frames[g], G[g])
        for e in range(g_pos.shape[0]):
            data[g_pos[e]] = G[g, g_row[e], g_col[e]] * scale[g_col[e]]
        for r in range(6):
            b[r] = -wrenches[g, r]
        x = X[g]
        s = np.zeros(b.shape[0])
        z = np.zeros(b.shape[0])
        # problem.TieBreakScale's rule, as a fresh ForcePlanner applies it: the first solve sets the
        # weight inside the solve (w(t*), ipm.conic_solve), again at w(t) when t is off by > rescale
        t_ref = -1.0
        its = 0.0
        for _attempt in range(2 if tie_break else 1):
            if tie_break and t_ref > 0.0:
                weight = tie_weight * t_ref
                for e in range(x_new.shape[0]):
                    q[x_new[e]] = weight * tb_q[e]
                    p[x_new[e]] = weight * tb_p[e]
            ipm.conic_solve(indptr, indices, data, b, q, p, x_new, tb_q, tb_p,
                            calibration if tie_break and t_ref < 0.0 else no_calibration, cone_type, cone_start,
                            cone_dim, blk_start, row_kind, twin, upos, settings, x, s, z, info[g])
            its += info[g, 1]
            if not tie_break:
                break
            t = x[i_t] if info[g, 0] == 0 else -1.0
            if t_ref < 0.0:
                t_ref = info[g, 11] / tie_weight if info[g, 11] > 0.0 else t_ref0
            if info[g, 0] != 0 or not (t > 0.0) or (t_ref / rescale <= t <= t_ref * rescale):
                break
            t_ref = t
        info[g, 1] = its


@njit(cache=True, parallel=True, error_model="numpy")
def _finish_kernel(X, G, W, solved, x_cols, delta_cols, scale, rank_tol, offsets, soft, mu, target, f_min, f_crush,
                   beta, c_delta, alpha, active, f_nom, i_s, i_delta, i_u, i_e, i_t, x_out, Gs_out, full_rank, Z):
    """After the solves, per grasp (prange): the scaled grip transform Gs = G * scale, the answer x (the
    kernel's columns ``x_cols``), the rank test (numpy.linalg.matrix_rank's rule: 6 singular values of Gs
    above ``rank_tol``), the polish of a solved answer of full rank (polish_compiled, the slack from the
    columns ``delta_cols``: solvers.base.polish's call) and the completion of the plan c = scale x
    (certificate.complete, for its certificate)."""
    B = X.shape[0]
    k = offsets.shape[0]
    nv = x_cols.shape[0]
    for g in prange(B):
        Gs = Gs_out[g]
        for r in range(6):
            for j in range(nv):
                Gs[r, j] = G[g, r, j] * scale[j]
        x = x_out[g]
        for j in range(nv):
            x[j] = X[g, x_cols[j]]
        sv = np.empty(min(6, nv))
        singular_values_compiled(Gs, sv)
        rank = 0
        for v in sv:
            if v > rank_tol:
                rank += 1
        full_rank[g] = rank == 6
        if solved[g] and rank == 6:
            slack = np.empty(k)
            for i in range(k):
                slack[i] = X[g, delta_cols[i]]
            polish_compiled(x, Gs, W[g], offsets, soft, mu, target, f_min, f_crush, slack)
        c = np.empty(nv)
        for j in range(nv):
            c[j] = scale[j] * x[j]
        complete_compiled(c, scale, offsets, soft, mu, beta, c_delta, alpha, active, f_nom, i_s, i_delta, i_u, i_e,
                          i_t, Z[g])


#: the kernel's status codes (ipm.STATUS) as BatchPlan statuses
_STATUS_NAMES = np.array([STATUS_MAP[name] for name in ipm.STATUS], dtype=object)
#: numpy.linalg.matrix_rank's tolerance for a grip transform of full rank (the polish needs rank 6)
RANK_TOL = 1e-9


def _finish(X: FloatArray, G: FloatArray, W: FloatArray, solved: NDArray[np.bool_], layout: Layout,
            new_of: NDArray[np.int64], program: ConicProgram, cert_program: ConicProgram
            ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray]:
    """(x, Gs, full rank, completion) of every grasp from the kernel's answers X (:func:`_finish_kernel`)."""
    nb, nv = X.shape[0], layout.n_vars
    x = np.empty((nb, nv))
    Gs = np.empty((nb, 6, nv))
    full_rank = np.zeros(nb, dtype=bool)
    Z = np.empty((nb, cert_program.n))
    if nb:
        target = layout.floor * layout.slack_over_distance() * (1.0 + 1e-6)  # polish's
        L, cp = layout, cert_program
        _finish_kernel(X, G, W, solved, new_of[:nv], new_of[program.i_delta], L.scale, RANK_TOL, L.offsets, L.soft,
                       L.mu, target, L.f_min, L.f_crush, L.beta, L.slack_over_distance(), L.alpha, L.active,
                       L.f_nom, cp.i_s, cp.i_delta, cp.i_u, cp.i_e, cp.i_t, x, Gs, full_rank, Z)
    return x, Gs, full_rank, Z


def _lower_bounds(program: ConicProgram, Gs: FloatArray, w: FloatArray, c: FloatArray, z: FloatArray
                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:meth:`graspopt.certificate.Certifier.lower_bounds` of the plans c (their completions z), its numbers:
    the compiled certificates of all plans in one parallel call (certify_batch_compiled), and
    Certifier.lower_bounds itself for the plans that bound does not prove (its exact-sum bound)."""
    B = len(c)
    values = z @ program.q
    lo, hi = level_boxes(program, values)
    bounds = np.full(B, -math.inf)
    resolution = np.full(B, math.inf)
    rows = np.flatnonzero(np.isfinite(z).all(axis=1) & np.isfinite(values))
    kinds, starts, dims, compiled = _cone_arrays(program.cones)
    if not len(rows):
        return bounds, values, resolution
    if not compiled:  # (cones the kernels do not take: the reference throughout)
        return Certifier(program).lower_bounds(Gs, w, c)
    conic = conic_of(program, program.data, program.b)
    combine = {"max": 1, "sum": 2}.get(conic.combine, 0)
    y = np.empty((len(rows), program.m))
    out, res = np.empty(len(rows)), np.empty(len(rows))
    certify_batch_compiled(program.indptr, program.indices, program.data, program.b, program.q, kinds, starts, dims,
                           program.g_pos, program.g_src[0], program.g_src[1], Gs[rows], w[rows], z[rows], lo[rows],
                           hi[rows], program.bal_pos, program.bal_contacts, program.i_u, program.i_delta, WIDTH_PAD,
                           _RAY_ANGLES, CIRCLE_RAYS, conic.slip_terms, combine,
                           FORCE_RTOL * conic.objective_scale, y, out, res)
    bounds[rows], resolution[rows] = out, res
    # Certifier.lower_bounds' rule: a bound that does not prove its plan gets the exact sums of its point
    unproven = rows[~(np.abs(values[rows] - out) - res <= CERTIFY_RTOL * np.abs(values[rows]) + CERTIFY_ATOL)]
    if len(unproven):
        bounds[unproven] = Certifier(program).lower_bounds(Gs[unproven], w[unproven], c[unproven])[0]
    return bounds, values, resolution


def _solve(P: FloatArray, N: FloatArray, W: FloatArray, origins: FloatArray, layout: Layout, backend: NativeBackend
           ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(X, frames, G, info): every grasp's kernel answer (the kernel's columns), contact frames, grip
    transform and ipm info, from :func:`_batch_kernel` (rows already checked plannable)."""
    kp, program = backend.kp, backend.program
    nb, k = P.shape[0], layout.k
    X = np.zeros((nb, program.n))
    frames = np.zeros((nb, k, 3, 3))
    G = np.zeros((nb, 6, layout.n_vars))
    info = np.zeros((nb, ipm.N_INFO))
    tb_q, tb_p = tie_break_terms(layout, 1.0)
    _batch_kernel(
        P, N, W, origins, layout.soft, layout.offsets, layout.scale, program.indptr, kp.indices,
        program.data, program.b, kp.q, kp.p_diag, kp.cone_type, kp.cone_start, kp.cone_dim, kp.blk_start,
        kp.row_kind, kp.twin, kp.upos, program.g_pos, program.g_src[0], program.g_src[1], kp.x_new, tb_q, tb_p,
        int(kp.new_of[program.i_t]) if program.i_t >= 0 else -1, TieBreakScale(layout).fallback,
        problem.TIE_BREAK_WEIGHT, TieBreakScale.RESCALE, backend.tie_break, calibration_vector(backend.scale),
        backend.settings, X, frames, G, info,
    )
    return X, frames, G, info


def _check_shapes(positions: ArrayLike, normals: ArrayLike, wrenches: ArrayLike, k: int
                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
    out = []
    inputs = (("positions", positions, (k, 3)), ("normals", normals, (k, 3)), ("wrenches", wrenches, (6,)))
    for name, value, tail in inputs:
        arr = np.ascontiguousarray(float_array(name, value, f"numbers of shape (B, {', '.join(map(str, tail))})"))
        if arr.ndim != 1 + len(tail) or arr.shape[1:] != tail:
            raise ValueError(f"{name}: shape {arr.shape}, expected (B, {', '.join(map(str, tail))})")
        out.append(arr)
    if not out[0].shape[0] == out[1].shape[0] == out[2].shape[0]:
        raise ValueError(f"positions, normals, wrenches: batch sizes {out[0].shape[0]}, {out[1].shape[0]}, "
                         f"{out[2].shape[0]} differ")
    return out[0], out[1], out[2]


def plan_batch(
    positions: ArrayLike,
    normals: ArrayLike,
    wrenches: ArrayLike,
    contacts: Grasp | Sequence[Contact],
    *,
    origins: ArrayLike | None = None,
    objective: str = "minmax",
    tie_break: bool = True,
) -> BatchPlan:
    """Plan B grasps of one contact layout at once (the native solver, parallel over the cores).

    Parameters
    ----------
    positions, normals : (B, k, 3) array_like
        Contact points (m) and inward normals (normalised here), world frame, per grasp.
    wrenches : (B, 6) array_like
        External wrench on each object [N, N*m], moments about its origin.
    contacts : Grasp or sequence of k Contact
        The contacts' parameters (their own positions and normals are not used); a
        Grasp's origin is every grasp's origin unless ``origins`` is given.
    origins : (B, 3) array_like, optional
        Per-grasp origin of the wrench moments, m.
    objective : {"minmax", "sum", "min_normal"}
    tie_break : bool
        As ForcePlanner's (minmax only).

    Returns
    -------
    BatchPlan
        Arrays per grasp; ``status`` flags grasps without a checked plan (infeasible,
        non-finite or degenerate input).  Never raises for numbers of the right shapes.

    Raises
    ------
    ValueError
        Wrong shapes, no contacts, an unknown objective.
    """
    if isinstance(contacts, Grasp):
        template = contacts
    else:
        cs = list(contacts)
        if not cs or not all(isinstance(c, Contact) for c in cs):
            raise ValueError("contacts: must be a Grasp or a non-empty sequence of graspopt.Contact")
        template = Grasp(cs)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective={objective!r}: must be one of {OBJECTIVES}")
    k = len(template)
    P, N, W = _check_shapes(positions, normals, wrenches, k)
    B = P.shape[0]
    origin_arr = np.broadcast_to(template.origin, (B, 3)) if origins is None else float_array("origins", origins)
    if origin_arr.shape != (B, 3):
        raise ValueError(f"origins: shape {origin_arr.shape}, expected ({B}, 3)")
    origin_arr = np.ascontiguousarray(origin_arr, dtype=float)
    layout = Layout.from_grasp(template)
    backend = NativeBackend(layout, objective, tie_break=tie_break)
    kp, program = backend.kp, backend.program
    # ForcePlanner.solve's input rule, row by row (a single call flags these rows "bad_input" too):
    # the squares of a row's wrench and positions sum to at most MAX_MAGNITUDE^2 (finite, plannable),
    # its normals are finite and non-zero; and its origin lies within +-MAX_MAGNITUDE (Grasp's rule).
    # Flagged rows never reach the kernel.
    with np.errstate(over="ignore", invalid="ignore"):  # (an overflowing row is flagged, silently)
        squares = np.einsum("bi,bi->b", W, W) + np.einsum("bki,bki->b", P, P)
        norms = np.einsum("bki,bki->bk", N, N)
    good = ((squares <= MAX_MAGNITUDE**2) & np.isfinite(N).all(axis=(1, 2)) & (norms.min(axis=1) >= 1e-24)
            & (np.abs(origin_arr) <= MAX_MAGNITUDE).all(axis=1))
    idx = np.flatnonzero(good)
    nb = len(idx)
    X, frames, G, info = _solve(P[idx], N[idx], W[idx], origin_arr[idx], layout, backend)
    codes = info[:, 0].astype(np.int64)
    # solved, or almost solved with a gap and dual residual that still prove it optimal
    # (NativeBackend's rule): the checks below decide
    solved = (codes == 0) | ((codes == 1) & dual_certified(info))
    # each answer polished as a single native call polishes it (solvers.base.polish: equilibrium
    # exactly, contacts back on their slip floor) where its grip transform has rank 6, and completed
    # for its certificate: one compiled call per grasp, in parallel
    cert_program = build_program(layout, objective)
    x, Gs, ok_rank, zc = _finish(X, G, W[idx], solved, layout, kp.new_of, program, cert_program)
    c = layout.scale * x
    arrays = ContactArrays.from_grasp(template)
    f_n, f_t, m, margins, eps = arrays.figures(c)
    objective_values = arrays.objectives(eps) if objective == "minmax" else (
        np.array([arrays.objective(e) for e in eps]) if nb else np.zeros(0))
    residual = np.abs(np.einsum("bij,bj->bi", G, c) + W[idx]).max(axis=1) if nb else np.zeros(0)
    scale_w = 1.0 + np.maximum(np.abs(W[idx]).max(axis=1), np.abs(c).max(axis=1)) if nb else np.zeros(0)
    # solution.verdict's rule (limits, finite eps at active contacts, equilibrium), vectorised
    active_eps = np.where(layout.active, eps, 0.0)
    low, high = layout.force_limits_missed(f_n)
    within = ((margins >= -LIMIT_TOL).all(axis=1) & ~(low | high).any(axis=1)
              & (residual <= EQUILIBRIUM_RTOL * scale_w)
              & np.isfinite(c).all(axis=1) & np.isfinite(active_eps).all(axis=1))
    if objective == "minmax" and layout.active.any():
        within &= np.vectorize(meets_bound, otypes=[bool])(objective_values, X[:, kp.new_of[program.i_t]])
    kernel_status = _STATUS_NAMES[codes]
    # a kernel answer that fails a check is not a solution: flagged (and re-planned below)
    status_good = np.where(solved & within & ok_rank, "optimal",
                           np.where(solved, "optimal_inaccurate", kernel_status)).astype(object)
    # graspopt's own proof of each plan (graspopt.certificate): a checked lower bound on the optimum
    lower = np.full(nb, np.nan)
    sure = np.flatnonzero(status_good == "optimal")
    bounds, values, resolution = _lower_bounds(cert_program, Gs[sure], W[idx[sure]], c[sure], zc[sure])
    lower[sure] = bounds
    # (the rule of Certificate.proven; a NaN gap: unproven)
    proven = np.abs(values - bounds) - resolution <= CERTIFY_RTOL * np.abs(values) + CERTIFY_ATOL
    status_good[sure[~proven]] = "not_certified"
    # assemble (B, ...) outputs; grasps without a kernel solve keep NaN
    out = _empty(B, layout, k)
    out["status"][:] = "bad_input"
    out["reason"][:] = "bad_input"
    out["status"][idx] = np.where(status_good == "not_certified", "optimal_inaccurate", status_good)
    out["reason"][idx] = np.where(status_good == "optimal", "", status_good)
    out["lower_bound"][idx] = lower
    out["iterations"][idx] = info[:, 1].astype(np.int64)
    forces = np.einsum("bkij,bkj->bki", frames, np.concatenate([f_t, f_n[:, :, None]], axis=2)) if nb else \
        np.zeros((0, k, 3))
    moments = m[:, :, None] * frames[:, :, :, 2]
    for name, value in (("contact_vector", c), ("forces_world", forces), ("moments_world", moments),
                        ("normal_forces", f_n), ("tangential_forces", f_t), ("torsional_moments", m),
                        ("epsilon", eps), ("margins", margins), ("equilibrium_residual", residual),
                        ("objective", objective_values)):
        out[name][idx] = value
    # a kernel answer that is not certified or not proven (and not a certificate of infeasibility): one at a
    # time, by ForcePlanner with its second opinions (rare away from the load limit)
    replan = [int(i) for i in idx[(status_good != "optimal") & (status_good != "infeasible")]]
    if replan:
        _replan(out, replan, template, objective, tie_break, P, N, W, origin_arr)
    bad = out["status"] != "optimal"
    out["objective"][bad] = np.inf
    return BatchPlan(replanned=len(replan), **out)  # type: ignore[arg-type]


#: BatchPlan.reason's codes (besides "" and the solver statuses of graspopt.status)
REASONS: tuple[str, ...] = ("at_load_limit", "bound_missed", "checks_failed", "infeasible", "bad_input",
                            "not_certified")


def flag_reason(status: str, info: dict[str, object]) -> str:
    """BatchPlan.reason's code for a flagged ForcePlanner plan (its ``status`` and ``info``)."""
    reason = str(info.get("reason", ""))
    if reason in REASONS:
        return reason
    if reason.startswith("solver returned a plan that fails its checks"):
        return "checks_failed"
    if "bound_gap" in info or info.get("native_status") == "bound_missed":
        return "bound_missed"
    if status in (BAD_INPUT, INFEASIBLE):
        return status
    return str(info.get("solver_status", status))


def _empty(B: int, layout: Layout, k: int) -> dict[str, np.ndarray]:
    nan = np.nan
    return {
        "objective": np.full(B, np.inf), "status": np.empty(B, dtype=object), "reason": np.full(B, "", dtype=object),
        "contact_vector": np.full((B, layout.n_vars), nan), "forces_world": np.full((B, k, 3), nan),
        "moments_world": np.full((B, k, 3), nan), "normal_forces": np.full((B, k), nan),
        "tangential_forces": np.full((B, k, 2), nan), "torsional_moments": np.full((B, k), nan),
        "epsilon": np.full((B, k), nan), "margins": np.full((B, k), nan),
        "equilibrium_residual": np.full(B, nan), "iterations": np.zeros(B, dtype=np.int64),
        "lower_bound": np.full(B, nan),
    }


def _replan(out: dict[str, np.ndarray], which: list[int], template: Grasp, objective: str, tie_break: bool,
            P: FloatArray, N: FloatArray, W: FloatArray, origin_arr: FloatArray) -> None:
    from graspopt.force_planner import ForcePlanner

    for i in which:  # as a fresh planner of the template at this origin would plan it (the same geometry code)
        grasp = Grasp(template.contacts, origin=origin_arr[i])
        plan = ForcePlanner(grasp, objective, "native", tie_break=tie_break).solve(W[i], P[i], N[i])
        if plan.status != "optimal":
            out["status"][i] = plan.status
            out["reason"][i] = flag_reason(plan.status, plan.info)
            continue
        out["status"][i] = "optimal"
        out["reason"][i] = ""
        for name in ("contact_vector", "forces_world", "moments_world", "normal_forces", "tangential_forces",
                     "torsional_moments", "epsilon", "margins"):
            out[name][i] = getattr(plan, name)
        out["objective"][i] = plan.objective
        out["equilibrium_residual"][i] = plan.equilibrium_residual()
        if isinstance(plan.certificate, Certificate):
            out["lower_bound"][i] = plan.certificate.lower_bound


def plan_grasps(grasps: Sequence[Grasp], wrenches: ArrayLike, *, objective: str = "minmax",
                tie_break: bool = True) -> BatchPlan:
    """:func:`plan_batch` for a list of Grasps of one layout (same contact parameters, any geometry).

    Raises
    ------
    ValueError
        An empty list, a non-Grasp, or grasps whose contacts differ in a parameter.
    """
    gs = list(grasps)
    if not gs or not all(isinstance(g, Grasp) for g in gs):
        raise ValueError("grasps: must be a non-empty sequence of graspopt.Grasp")
    key = _layout_key(gs[0])
    for i, g in enumerate(gs):
        if _layout_key(g) != key:
            raise ValueError(f"grasps[{i}]: its contacts' parameters differ from grasps[0]'s; plan_batch plans "
                             "one contact layout at a time (group the grasps by layout)")
    return plan_batch(np.stack([g.positions for g in gs]), np.stack([g.normals for g in gs]), wrenches, gs[0],
                      origins=np.stack([g.origin for g in gs]), objective=objective, tie_break=tie_break)


def _layout_key(grasp: Grasp) -> tuple[tuple[object, ...], ...]:
    return tuple((c.model, c.mu, c.torsion, c.f_nom, c.f_crush, c.f_min, c.alpha, c.beta, c.active)
                 for c in grasp.contacts)
