"""Bulk planning: thousands of grasps of one contact layout in one call, in parallel over the cores.

A grasp synthesiser ranks candidate grasps by the paper's robustness figure: the
min-max eps of each (lower is more robust).  :func:`plan_batch` plans B grasps
that share their contacts' parameters (mu, K', F_nom, F_crush, alpha, beta, ...)
but not their geometry: it builds every grasp's tangent frames and grip
transform and runs the native solver (:mod:`graspopt.solvers.ipm`) inside one
compiled loop (numba ``prange``), then evaluates and checks all plans with the
same code as a single plan (:class:`graspopt.solution.ContactArrays`).

Each grasp is planned as a fresh ``ForcePlanner(grasp, backend="native")``
would plan it (the same kernel, the same tie-break weight rule), so the batch
and one-at-a-time calls give the same plans; a grasp the kernel cannot certify
is re-planned one at a time (with the Clarabel fallback) and counted in
``BatchPlan.replanned``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt import problem
from graspopt._jit import njit, prange
from graspopt._validate import MAX_MAGNITUDE, float_array
from graspopt.certificate import CERTIFY_ATOL, CERTIFY_RTOL, Certificate, Certifier
from graspopt.contact import Contact
from graspopt.grasp import Grasp
from graspopt.kernels import grip_transform_compiled
from graspopt.problem import OBJECTIVES, Layout, TieBreakScale, build_program, meets_bound, tie_break_terms
from graspopt.solution import EQUILIBRIUM_RTOL, LIMIT_TOL, ContactArrays
from graspopt.solvers import ipm
from graspopt.solvers.base import polish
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
        a plan whose bound does not prove that is ``"optimal_inaccurate"`` with reason ``"not_certified"``.
    replanned : int
        Grasps re-planned one at a time because the kernel could not certify them.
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
    X = np.zeros((nb, program.n))
    frames = np.zeros((nb, k, 3, 3))
    G = np.zeros((nb, 6, layout.n_vars))
    info = np.zeros((nb, ipm.N_INFO))
    tb_q, tb_p = tie_break_terms(layout, 1.0)
    _batch_kernel(
        P[idx], N[idx], W[idx], origin_arr[idx], layout.soft, layout.offsets, layout.scale, program.indptr, kp.indices,
        program.data, program.b, kp.q, kp.p_diag, kp.cone_type, kp.cone_start, kp.cone_dim, kp.blk_start,
        kp.row_kind, kp.twin, kp.upos, program.g_pos, program.g_src[0], program.g_src[1], kp.x_new, tb_q, tb_p,
        int(kp.new_of[program.i_t]) if program.i_t >= 0 else -1, TieBreakScale(layout).fallback,
        problem.TIE_BREAK_WEIGHT, TieBreakScale.RESCALE, backend.tie_break, calibration_vector(backend.scale),
        backend.settings, X, frames, G, info,
    )
    Gs = G * layout.scale
    z = X[:, kp.new_of]
    x = z[:, : layout.n_vars].copy()
    codes = info[:, 0].astype(np.int64)
    # solved, or almost solved with a gap and dual residual that still prove it optimal
    # (NativeBackend's rule): the checks below decide
    solved = (codes == 0) | ((codes == 1) & dual_certified(info))
    # each answer polished as a single native call polishes it (solvers.base.polish:
    # equilibrium exactly, contacts back on their slip floor), then checked by the same rules
    rank = np.linalg.matrix_rank(Gs, tol=1e-9) if nb else np.zeros(0, dtype=int)
    ok_rank = rank == 6
    for g in np.flatnonzero(solved & ok_rank):
        polish(x[g], Gs[g], W[idx[g]], layout, z[g, program.i_delta])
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
        t = z[:, program.i_t]
        within &= np.array([meets_bound(float(e), float(tt)) for e, tt in zip(objective_values, t, strict=True)],
                           dtype=bool)
    kernel_status = np.array([STATUS_MAP[ipm.STATUS[ci]] for ci in codes], dtype=object)
    # a kernel answer that fails a check is not a solution: flagged (and re-planned below)
    status_good = np.where(solved & within & ok_rank, "optimal",
                           np.where(solved, "optimal_inaccurate", kernel_status))
    # graspopt's own proof of each plan (graspopt.certificate): a checked lower bound on the optimum
    lower = np.full(nb, np.nan)
    sure = np.flatnonzero(status_good == "optimal")
    bounds, values, resolution = Certifier(build_program(layout, objective)).lower_bounds(Gs[sure], W[idx[sure]],
                                                                                         c[sure])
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
    # a kernel answer that is not certified (and not a certificate of infeasibility): one at a time
    replan = [int(i) for i in idx[(status_good != "optimal") & (status_good != "infeasible")
                                  & (status_good != "not_certified")]]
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
