"""A compiled primal-dual interior-point method for block-structured cone programs.

Solves

    minimise 1/2 z'Pz + q'z   s.t.  A z + s = b,  s in K

(P diagonal, K a product of zero, non-negative and second-order cones) through
the homogeneous self-dual embedding with Nesterov-Todd scaling and Mehrotra's
predictor-corrector, as Clarabel does (Goulart & Chen 2024), so infeasibility
comes back with a certificate.  What is particular is the linear algebra: the
columns of z fall into *blocks* (one per contact) and a few *global* columns (the
min-max bound t), and the rows into

* local rows, whose entries lie in one block (and the global columns): every
  cone of one contact, the contact's rows of the epigraph max_i eps_i <= t;
* coupling rows, with entries in several blocks: the 6 equilibrium rows (zero
  cone) and the joint-torque rows (non-negative cone).

A Newton step solves the reduced KKT system [H A_C'; A_C -D_C] (H = P + the
local rows' A' W^-2 A).  H is block diagonal apart from the global columns, so
each block is factorised on its own (a Cholesky of ~7x7) and eliminated, leaving
a dense Schur complement over (global columns, coupling rows): 7 x 7 for a bare
grasp, 7 + nv with a hand (a joint's two torque-limit rows are one unknown).  The
cost of an iteration grows linearly with the number of contacts (docs/theory.md,
"The native solver"; Boyd & Wegbreit, IEEE T-RO 2007, eliminate the same way for
point contacts).  Each solve is refined against the unregularised system.

The cone algebra is in :mod:`graspopt.solvers.cones`, the KKT system's factorisation and
solves in :mod:`graspopt.solvers.kkt`; this module is the iteration.  Everything is
``numba.njit(cache=True)`` on plain arrays; no Python objects.  :func:`conic_solve` derives
the block structure and allocates every work array; the iteration itself (``_iterate`` and
its refined solves) is compiled without numba's reference counts, like the KKT and cone
functions (:data:`graspopt.solvers.cones.kernel`), and so allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np

from graspopt._jit import njit
from graspopt.solvers.cones import (
    NONNEG,
    SOC,
    ZERO,
    jordan_product,
    kernel,
    lambda_solve,
    max_step,
    nt_scaling,
    soc_nt_scaling,
    soc_residual,
    w_times,
)
from graspopt.solvers.kkt import factor_kkt, kkt_multiply, solve_kkt

__all__ = ["ZERO", "NONNEG", "SOC", "SETTINGS", "STATUS", "conic_solve", "soc_nt_scaling"]

#: status codes of conic_solve (info[0]) and their names
STATUS = ("solved", "almost_solved", "primal_infeasible", "dual_infeasible", "max_iterations", "numerical_error")
SOLVED, ALMOST, PINF, DINF, MAXIT, NUMERR = 0, 1, 2, 3, 4, 5

#: settings vector layout: name -> (index, default)
SETTINGS: dict[str, tuple[int, float]] = {
    "tol_gap_abs": (0, 1e-8), "tol_gap_rel": (1, 1e-8), "tol_feas": (2, 1e-9), "tol_infeas": (3, 1e-8),
    "max_iter": (4, 60.0), "static_reg": (5, 1e-8), "refine_steps": (6, 6.0),
    "reduced_tol_gap": (7, 5e-5), "reduced_tol_feas": (8, 1e-5), "step_fraction": (9, 0.99),
    # > 0: start from the x, s, z passed in (the last solve's), s and z moved this far into their cones
    "warm_start": (10, 0.0),
}
N_INFO = 12  # status, iterations, pobj, dobj, gap_abs, res_primal, res_dual, tau, kappa, mu, kkt error, weight


def default_settings() -> np.ndarray:
    out = np.zeros(len(SETTINGS))
    for idx, value in SETTINGS.values():
        out[idx] = value
    return out


@njit(cache=True, error_model="numpy")
def conic_solve(indptr, indices, data, b, q, pdiag, tb_index, tb_q, tb_p, calibration, cone_type, cone_start,
                cone_dim, blk_start, row_kind, twin, upos_in, settings, x, s, z, info):
    """Solve min 1/2 z'Pz + q'z s.t. A z + s = b, s in K; write x, s, z (unscaled by tau) and info.

    A is CSR (indptr, indices, data), m x n, its columns ordered block by block
    (block bk owns columns blk_start[bk]:blk_start[bk+1]; columns from blk_start[-1]
    on are global); row_kind[r] is the block of a local row, -1 for a row of the
    global columns only, -2 for a coupling row (every equality row is one), -3 for the
    *twin* of a non-negative coupling row r (twin[r] >= 0): the row -a'z <= b' beside
    a'z <= b (a joint's two torque limits), which enters the Schur complement with r as
    one unknown (:func:`graspopt.solvers.kkt.factor_kkt`).
    upos (n + m) is each block unknown's place in its block's elimination order: its
    columns (upos[j]) and the local rows it keeps (upos[n + r]); a local row with
    upos[n + r] < 0 is eliminated first (a non-negative row: a_r a_r' / W_r^2 into the
    columns' block; never a second-order cone's rows).  The
    cones (type, first row, dimension) cover the rows in order.  info receives
    (status code, iterations, primal objective, dual objective, duality gap,
    primal residual, dual residual, tau, kappa, mu, refinement error, tie-break weight);
    on primal infeasibility z is the certificate (A'z = 0, b'z = -1, z in K*).

    The tie-break calibrated inside the solve (``calibration`` = (tolerance, factor,
    fallback); tolerance 0: off): the iteration starts on the pure min-max problem
    (q = the bound t, no P on x) and, the first time its residuals and relative gap are
    below the tolerance, sets the weight w = factor * t (t its primal objective, or
    ``fallback`` where t <= 0), writes the tie-break w R(x) into q and P in place
    (q[tb_index] = w tb_q, pdiag[tb_index] = w tb_p) and goes on from the same iterate.
    This replaces a separate calibration solve (:class:`graspopt.problem.TieBreakScale`):
    the weight only needs t*'s size (its t there was 1.00-1.5 t*, median 1.004, on ~300
    random grasps; later ticks accept 2.5x, TieBreakScale.RESCALE) (docs/decisions.md,
    "Native solver: the tie-break calibrated inside the solve").
    """
    m = b.shape[0]
    n = q.shape[0]
    nb = blk_start.shape[0] - 1
    ng = n - blk_start[nb]
    reg = settings[5]
    nc = cone_type.shape[0]

    # structure: cone of each row, SOC numbering, column -> (block, local index), coupling rows
    cone_of_row = np.empty(m, dtype=np.int64)
    soc_index = -np.ones(nc, dtype=np.int64)
    nsoc = 0
    maxd = 1
    degree = 0
    for c in range(nc):
        for r in range(cone_start[c], cone_start[c] + cone_dim[c]):
            cone_of_row[r] = c
        if cone_type[c] == SOC:
            soc_index[c] = nsoc
            nsoc += 1
            maxd = max(maxd, cone_dim[c])
            degree += 1
        elif cone_type[c] == NONNEG:
            degree += cone_dim[c]
    col_block = -np.ones(n, dtype=np.int64)
    col_local = np.empty(n, dtype=np.int64)
    maxw = 1
    for bk in range(nb):
        maxw = max(maxw, blk_start[bk + 1] - blk_start[bk])
        for j in range(blk_start[bk], blk_start[bk + 1]):
            col_block[j] = bk
            col_local[j] = j - blk_start[bk]
    for j in range(blk_start[nb], n):
        col_local[j] = j - blk_start[nb]
    # coupling rows (equalities, rows touching several blocks, rows of the global columns only)
    # and each block's local rows, in row order
    nC = 0
    for r in range(m):
        if row_kind[r] == -1 or row_kind[r] == -2:
            nC += 1
    coupling = np.empty(nC, dtype=np.int64)
    # a block's unknowns (columns and kept rows, upos >= 0) and its eliminated rows (upos < 0)
    upos = upos_in.copy()
    blk_rows_ptr = np.zeros(nb + 1, dtype=np.int64)
    elim_ptr = np.zeros(nb + 1, dtype=np.int64)
    for r in range(m):
        if row_kind[r] >= 0:
            if upos[n + r] >= 0:
                blk_rows_ptr[row_kind[r] + 1] += 1
            else:
                elim_ptr[row_kind[r] + 1] += 1
    for bk in range(nb):
        blk_rows_ptr[bk + 1] += blk_rows_ptr[bk]
        elim_ptr[bk + 1] += elim_ptr[bk]
    blk_rows = np.empty(blk_rows_ptr[nb], dtype=np.int64)
    elim_rows = np.empty(elim_ptr[nb], dtype=np.int64)
    fill = blk_rows_ptr[:nb].copy()
    fill_e = elim_ptr[:nb].copy()
    k = 0
    for r in range(m):
        if row_kind[r] == -3:  # a twin: eliminated with its coupling row
            continue
        if row_kind[r] < 0:
            coupling[k] = r
            k += 1
        elif upos[n + r] >= 0:
            blk_rows[fill[row_kind[r]]] = r
            fill[row_kind[r]] += 1
        else:
            elim_rows[fill_e[row_kind[r]]] = r
            fill_e[row_kind[r]] += 1
    maxN = 1
    for bk in range(nb):
        maxN = max(maxN, blk_start[bk + 1] - blk_start[bk] + blk_rows_ptr[bk + 1] - blk_rows_ptr[bk])
    ny = ng + nC
    for j in range(blk_start[nb], n):
        upos[j] = j - blk_start[nb]
    # each block's pivot signs (+ columns, - rows: quasi-definite), and in row nb the Schur complement's
    psign = np.zeros((nb + 1, max(maxN, ny, 1)))
    for i in range(ny):
        psign[nb, i] = 1.0 if i < ng else -1.0
    for bk in range(nb):
        for j in range(blk_start[bk], blk_start[bk + 1]):
            psign[bk, upos[j]] = 1.0
        for li in range(blk_rows_ptr[bk], blk_rows_ptr[bk + 1]):
            psign[bk, upos[n + blk_rows[li]]] = -1.0
    first = np.zeros((max(nb, 1), max(ny, 1)), dtype=np.int64)
    # coupling rows restricted to the blocks and to the global columns (fixed during the solve)
    ACb = np.zeros((max(nb, 1), maxN, max(nC, 1)))
    ACg = np.zeros((max(ng, 1), max(nC, 1)))
    for ci in range(nC):
        r = coupling[ci]
        for p in range(indptr[r], indptr[r + 1]):
            j = indices[p]
            if col_block[j] >= 0:
                ACb[col_block[j], upos[j], ci] += data[p]
            else:
                ACg[col_local[j], ci] += data[p]

    # work arrays: the iteration (_iterate) runs without numba's reference counts and so cannot
    # allocate; everything it writes is allocated here, once a solve
    wn = np.zeros((_N_VEC_N, n))  # n-vectors, rows named in _iterate
    wm = np.zeros((_N_VEC_M, m))  # m-vectors, rows named in _iterate
    Wsoc = np.zeros((3, max(nsoc, 1), maxd, maxd))  # W, W^-1, W'W of each second-order cone
    Kb = np.zeros((max(nb, 1), maxN, maxN))
    Db = np.zeros((max(nb, 1), maxN))
    # B_b, V_b and D_b^-1 V_b column by column (row j: Schur unknown j), so the loops run along rows
    Bb = np.zeros((max(nb, 1), max(ny, 1), maxN))
    V = np.zeros((max(nb, 1), max(ny, 1), maxN))
    VD = np.zeros((max(nb, 1), max(ny, 1), maxN))
    S = np.zeros((ny, ny))
    Sd = np.zeros(max(ny, 1))
    ub = np.zeros((max(nb, 1), maxN))
    y = np.zeros(max(ny, 1))
    rt = np.zeros(n)
    ld = np.zeros(max(maxN, ny, 1))
    # merit, tau, kappa, pobj, dobj, gap, res_p, res_d of the best iterate; the largest refinement error
    best = np.zeros(9)
    wdiag = wm[_WDIAG]
    W2soc = Wsoc[2]
    structure = (cone_type, cone_start, cone_dim, cone_of_row, soc_index, degree)
    fargs = (indptr, indices, data, pdiag, cone_type, cone_start, cone_of_row, soc_index, col_block, upos, blk_start,
           blk_rows_ptr, blk_rows, elim_ptr, elim_rows, coupling, twin, ACb, ACg, wdiag, W2soc, reg, Kb, Db, Bb, V,
           VD, S, Sd, ng, ld, psign, first)
    sargs = (indptr, indices, data, wdiag, blk_start, blk_rows_ptr, blk_rows, elim_ptr, elim_rows, coupling, twin, Kb,
           Db, V, VD, S, Sd, ng, ub, y, rt, upos, first)
    margs = (n, m, indptr, indices, data, pdiag, cone_type, cone_start, cone_dim, soc_index, wdiag, W2soc)
    _iterate(indptr, indices, data, b, q, pdiag, tb_index, tb_q, tb_p, calibration, settings, x, s, z, info,
             structure, fargs, sargs, margs, wn, wm, Wsoc, best)


#: rows of conic_solve's work arrays wn (n-vectors) and wm (m-vectors)
_N_VEC_N = 8
_N_VEC_M = 15
_WDIAG = 14  # the non-negative cones' NT scalings


@kernel
def _residual_norm(rhs_x, rhs_z, out_x, out_z, ex, ez, margs):
    """ex, ez = rhs - K [out_x; out_z]; returns (max |residual|, max |rhs|); margs: kkt_multiply's first arguments."""
    kkt_multiply(*margs, out_x, out_z, ex, ez)
    n, m = ex.shape[0], ez.shape[0]
    # (conditional expressions, not max(): numba compiles max() to a call in these loops)
    err = 0.0
    scale = 1e-300
    for j in range(n):
        ex[j] = rhs_x[j] - ex[j]
        e, v = abs(ex[j]), abs(rhs_x[j])
        err = e if e > err else err
        scale = v if v > scale else scale
    for r in range(m):
        ez[r] = rhs_z[r] - ez[r]
        e, v = abs(ez[r]), abs(rhs_z[r])
        err = e if e > err else err
        scale = v if v > scale else scale
    return err, scale


@kernel
def _solve(rhs_x, rhs_z, out_x, out_z, refine, ex, ez, cx, cz, best, sargs, margs):
    """[out_x; out_z] = K^-1 [rhs_x; rhs_z] (solve_kkt with the arguments sargs), refined up to
    ``refine`` times against the unregularised K (kkt_multiply with margs); best[8] keeps the
    largest relative residual left."""
    solve_kkt(rhs_x, rhs_z, out_x, out_z, *sargs)
    if refine <= 0:  # far from the solution an inexact direction costs nothing
        return
    n, m = out_x.shape[0], out_z.shape[0]
    # iterative refinement against the unregularised system, while it helps
    err, scale = _residual_norm(rhs_x, rhs_z, out_x, out_z, ex, ez, margs)
    for _ in range(refine):
        if err <= 1e-10 * scale:
            break
        solve_kkt(ex, ez, cx, cz, *sargs)
        for j in range(n):
            out_x[j] += cx[j]
        for r in range(m):
            out_z[r] += cz[r]
        new_err, scale = _residual_norm(rhs_x, rhs_z, out_x, out_z, ex, ez, margs)
        if new_err > 0.5 * err:
            if new_err > err:  # undo a step that made it worse
                for j in range(n):
                    out_x[j] -= cx[j]
                for r in range(m):
                    out_z[r] -= cz[r]
                new_err = err
            err = new_err
            break
        err = new_err
    best[8] = max(best[8], err / scale)


@kernel
def _iterate(indptr, indices, data, b, q, pdiag, tb_index, tb_q, tb_p, calibration, settings, x, s, z, info,
             structure, fargs, sargs, margs, wn, wm, Wsoc, best):
    """The iteration of :func:`conic_solve` (its arguments, then the structure and work arrays it
    prepared), compiled without numba's reference counts (:data:`graspopt.solvers.cones.kernel`).

    perf put ~40% of the solve on NRT_incref / NRT_decref while the iteration was part of
    conic_solve: every call of a kernel function and every view counts references there.
    structure = (cone_type, cone_start, cone_dim, cone_of_row, soc_index, degree); fargs, sargs
    and margs are the matrix arguments of factor_kkt, solve_kkt and kkt_multiply; wn, wm hold
    the n- and m-vectors (rows as named below), Wsoc the NT scalings W, W^-1 and W'W of the
    second-order cones; best receives the best iterate's figures (conic_solve's notes).
    """
    cone_type, cone_start, cone_dim, cone_of_row, soc_index, degree = structure
    m = b.shape[0]
    n = q.shape[0]
    nc = cone_type.shape[0]
    tol_gap_abs, tol_gap_rel, tol_feas, tol_infeas = settings[0], settings[1], settings[2], settings[3]
    max_iter, refine = int(settings[4]), int(settings[6])
    red_gap, red_feas, frac = settings[7], settings[8], settings[9]
    ex, cx, x1, x2, dxa, rx, hx, bx = wn[0], wn[1], wn[2], wn[3], wn[4], wn[5], wn[6], wn[7]
    ez, cz, z1, z2, dza, dsa, rz, d_s = wm[0], wm[1], wm[2], wm[3], wm[4], wm[5], wm[6], wm[7]
    t1, t2, hz, bs, bzv, lam = wm[8], wm[9], wm[10], wm[11], wm[12], wm[13]
    wdiag = wm[_WDIAG]
    Wn, Wi, W2 = Wsoc[0], Wsoc[1], Wsoc[2]
    best[0] = 1e300  # the best iterate so far (by its distance from the tolerances): near the solution
    best[8] = 0.0  # the Newton systems lose digits and a run can end (stalled or worse) after passing it

    # -- initial point -----------------------------------------------------------------------
    for c in range(nc):
        if cone_type[c] == SOC:
            k = soc_index[c]
            Wn[k][:] = 0.0
            Wi[k][:] = 0.0
            W2[k][:] = 0.0
            for i in range(cone_dim[c]):
                Wn[k, i, i] = 1.0
                Wi[k, i, i] = 1.0
                W2[k, i, i] = 1.0
    wdiag[:] = 1.0
    warm = settings[10]
    if warm > 0.0:
        # a warm start (a control loop's next tick): the x, s, z passed in, s and z moved `warm` into
        # the interior of their cones (docs/decisions.md, "Native solver: warm start from the last tick")
        for c in range(nc):
            o, d = cone_start[c], cone_dim[c]
            if cone_type[c] == ZERO:
                for r in range(o, o + d):
                    s[r] = 0.0
            elif cone_type[c] == NONNEG:
                for r in range(o, o + d):
                    s[r] = (s[r] if s[r] > 0.0 else 0.0) + warm
                    z[r] = (z[r] if z[r] > 0.0 else 0.0) + warm
            else:
                for which in range(2):
                    v = s if which == 0 else z
                    norm = 0.0
                    for e in range(o + 1, o + d):
                        norm += v[e] * v[e]
                    norm = math.sqrt(norm)
                    v[o] = (v[o] if v[o] > norm else norm) + warm
    else:
        # the cold initial point: [P A'; A -I] [x; z] = [-q; b], s = -z, both shifted into the cones
        factor_kkt(*fargs)
        for j in range(n):
            rx[j] = -q[j]
        _solve(rx, b, x, z, 0, ex, ez, cx, cz, best, sargs, margs)
        for r in range(m):
            s[r] = 0.0 if cone_type[cone_of_row[r]] == ZERO else -z[r]
        for vec_is_s in (True, False):
            v = s if vec_is_s else z
            worst = -1e300
            for c in range(nc):
                o, d = cone_start[c], cone_dim[c]
                if cone_type[c] == NONNEG:
                    for r in range(o, o + d):
                        worst = max(worst, -v[r])
                elif cone_type[c] == SOC:
                    worst = max(worst, -soc_residual(v, o, d))
            shift = max(0.0, 1.0 + worst)  # every cone at least 1 inside
            for c in range(nc):
                o, d = cone_start[c], cone_dim[c]
                if cone_type[c] == NONNEG:
                    for r in range(o, o + d):
                        v[r] += shift
                elif cone_type[c] == SOC:
                    v[o] += shift
    tau = 1.0
    kappa = 1.0

    nrm_b = 0.0
    for r in range(m):
        nrm_b = max(nrm_b, abs(b[r]))
    nrm_q = 0.0
    for j in range(n):
        nrm_q = max(nrm_q, abs(q[j]))
    status = MAXIT
    it = 0
    pobj = dobj = gap = res_p = res_d = mu = mu0 = 0.0
    calibrating = calibration[0] > 0.0
    info[11] = 0.0
    for it in range(max_iter + 1):
        # residuals of the embedding
        for j in range(n):
            rx[j] = pdiag[j] * x[j] + q[j] * tau
        xPx = 0.0
        qx = 0.0
        for j in range(n):
            xPx += pdiag[j] * x[j] * x[j]
            qx += q[j] * x[j]
        bz = 0.0
        sz = 0.0
        for r in range(m):
            acc = s[r] - b[r] * tau
            zr = z[r]
            for p in range(indptr[r], indptr[r + 1]):
                acc += data[p] * x[indices[p]]
                rx[indices[p]] += data[p] * zr
            rz[r] = acc
            bz += b[r] * zr
            sz += s[r] * zr
        r_tau = qx + bz + kappa + xPx / tau
        mu = (sz + tau * kappa) / (degree + 1)
        if it == 0:
            mu0 = mu
        # convergence, in the unscaled variables x/tau, z/tau, s/tau
        nx = 0.0
        nrx = 0.0
        for j in range(n):  # (max norms without max(): _residual_norm)
            v, w = abs(x[j]), abs(rx[j])
            nx = v if v > nx else nx
            nrx = w if w > nrx else nrx
        ns = 0.0
        nz = 0.0
        nrz = 0.0
        for r in range(m):
            v, w, u = abs(s[r]), abs(z[r]), abs(rz[r])
            ns = v if v > ns else ns
            nz = w if w > nz else nz
            nrz = u if u > nrz else nrz
        pobj = (0.5 * xPx / tau + qx) / tau
        dobj = (-0.5 * xPx / tau - bz) / tau
        gap = abs(pobj - dobj)
        res_p = nrz / tau / max(1.0, nrm_b + (nx + ns) / tau)
        res_d = nrx / tau / max(1.0, nrm_q + (nx + nz) / tau)
        rel = gap / max(1.0, min(abs(pobj), abs(dobj)))
        if calibrating and kappa <= tau and res_p <= calibration[0] and res_d <= calibration[0] \
                and rel <= calibration[0]:
            calibrating = False
            weight = calibration[1] * (pobj if pobj > 0.0 and math.isfinite(pobj) else calibration[2])
            for e in range(tb_index.shape[0]):
                q[tb_index[e]] = weight * tb_q[e]
                pdiag[tb_index[e]] = weight * tb_p[e]
                nrm_q = max(nrm_q, abs(q[tb_index[e]]))
            info[11] = weight
            continue  # this iterate's residuals again, for the problem with the tie-break
        if not calibrating and res_p <= tol_feas and res_d <= tol_feas and (gap <= tol_gap_abs or rel <= tol_gap_rel):
            status = SOLVED
            break
        merit = max(res_p / tol_feas, res_d / tol_feas, min(gap / tol_gap_abs, rel / tol_gap_rel))
        if merit < best[0] and kappa <= tau and not calibrating:
            best[0], best[1], best[2], best[3], best[4], best[5], best[6], best[7] = (
                merit, tau, kappa, pobj, dobj, gap, res_p, res_d)
            for j in range(n):  # (element loops: a slice copy needs numba's runtime)
                bx[j] = x[j]
            for r in range(m):
                bs[r] = s[r]
                bzv[r] = z[r]
        # infeasibility certificates (Clarabel's tests, on the unnormalised iterate, once kappa > tau)
        if kappa > tau:
            if bz < -tol_infeas:
                aty = 0.0  # ||A'z||: rx = P x + A'z + q tau
                for j in range(n):
                    aty = max(aty, abs(rx[j] - pdiag[j] * x[j] - q[j] * tau))
                if aty < -tol_infeas * bz:
                    status = PINF
                    break
            if qx < -tol_infeas:
                ax = 0.0  # ||A x + s|| and ||P x||
                for r in range(m):
                    ax = max(ax, abs(rz[r] + b[r] * tau))
                for j in range(n):
                    ax = max(ax, abs(pdiag[j] * x[j]))
                if ax < -tol_infeas * qx:
                    status = DINF
                    break
        if it == max_iter:
            break
        # scaling and factorisation; refined solves once the iterate is close (mu small)
        refine_now = refine if (mu < 1e-3 * mu0 or it >= 6) else 0
        if not nt_scaling(s, z, cone_type, cone_start, cone_dim, wdiag, Wn, Wi, W2, soc_index, lam):
            status = NUMERR
            break
        factor_kkt(*fargs)
        # the constant direction: K [x1; z1] = [-q; b]
        for j in range(n):
            hx[j] = -q[j]
        _solve(hx, b, x1, z1, refine_now, ex, ez, cx, cz, best, sargs, margs)
        xi_P_x1 = 0.0
        xi_P_xi = 0.0
        for j in range(n):
            xi_P_x1 += (2.0 * pdiag[j] * x[j] / tau + q[j]) * x1[j]
            xi_P_xi += pdiag[j] * x[j] * x[j] / (tau * tau)
        b_z1 = 0.0
        for r in range(m):
            b_z1 += b[r] * z1[r]
        denom = xi_P_x1 + b_z1 - xi_P_xi - kappa / tau
        dtau_a = 0.0
        dkap_a = 0.0
        sigma = 0.0
        alpha = 0.0
        for phase in range(2):
            if phase == 0:
                jordan_product(lam, lam, d_s, cone_type, cone_start, cone_dim)
                d_kap = kappa * tau
                fac = 1.0
            else:
                # Mehrotra: (W^-T ds_a) o (W dz_a) - sigma mu e
                w_times(dsa, t1, True, cone_type, cone_start, cone_dim, soc_index, wdiag, Wn, Wi)
                w_times(dza, t2, False, cone_type, cone_start, cone_dim, soc_index, wdiag, Wn, Wi)
                jordan_product(lam, lam, d_s, cone_type, cone_start, cone_dim)
                jordan_product(t1, t2, hz, cone_type, cone_start, cone_dim)
                for c in range(nc):
                    o, d = cone_start[c], cone_dim[c]
                    if cone_type[c] == NONNEG:
                        for r in range(o, o + d):
                            d_s[r] += hz[r] - sigma * mu
                    elif cone_type[c] == SOC:
                        for r in range(o, o + d):
                            d_s[r] += hz[r]
                        d_s[o] -= sigma * mu
                d_kap = kappa * tau + dkap_a * dtau_a - sigma * mu
                fac = 1.0 - sigma
            # rhs: [-fac rx; -fac rz + W'(lambda \ d_s)]
            lambda_solve(lam, d_s, t1, cone_type, cone_start, cone_dim)
            w_times(t1, t2, False, cone_type, cone_start, cone_dim, soc_index, wdiag, Wn, Wi)
            for j in range(n):
                hx[j] = -fac * rx[j]
            for r in range(m):
                hz[r] = -fac * rz[r] + t2[r]
            _solve(hx, hz, x2, z2, refine_now, ex, ez, cx, cz, best, sargs, margs)
            num = d_kap / tau - fac * r_tau
            for j in range(n):
                num -= (2.0 * pdiag[j] * x[j] / tau + q[j]) * x2[j]
            for r in range(m):
                num -= b[r] * z2[r]
            dtau = num / denom
            for j in range(n):
                dxa[j] = x2[j] + dtau * x1[j]
            for r in range(m):
                dza[r] = z2[r] + dtau * z1[r]
            # ds = -W'(lambda \ d_s) - W'W dz
            w_times(dza, t1, False, cone_type, cone_start, cone_dim, soc_index, wdiag, Wn, Wi)
            w_times(t1, hz, False, cone_type, cone_start, cone_dim, soc_index, wdiag, Wn, Wi)
            for r in range(m):
                dsa[r] = -t2[r] - hz[r]
            dkap = -(d_kap + kappa * dtau) / tau
            alpha = max_step(s, dsa, z, dza, cone_type, cone_start, cone_dim)
            if dtau < 0.0:
                alpha = min(alpha, -tau / dtau)
            if dkap < 0.0:
                alpha = min(alpha, -kappa / dkap)
            if phase == 0:
                alpha = min(alpha, 1.0)
                sigma = (1.0 - alpha) ** 3
                dtau_a = dtau
                dkap_a = dkap
            else:
                alpha = min(1.0, frac * alpha)
        if not (alpha > 1e-12) or not math.isfinite(dtau):
            status = NUMERR
            break
        for j in range(n):
            x[j] += alpha * dxa[j]
        for r in range(m):
            s[r] += alpha * dsa[r]
            z[r] += alpha * dza[r]
        tau += alpha * dtau
        kappa += alpha * dkap
    if (status == MAXIT or status == NUMERR) and best[0] < 1e300:
        for j in range(n):
            x[j] = bx[j]
        for r in range(m):
            s[r] = bs[r]
            z[r] = bzv[r]
        tau, kappa, pobj, dobj, gap, res_p, res_d = best[1], best[2], best[3], best[4], best[5], best[6], best[7]
    if status == MAXIT or status == NUMERR:
        rel = gap / max(1.0, min(abs(pobj), abs(dobj)))
        if res_p <= red_feas and res_d <= red_feas and (gap <= red_gap or rel <= red_gap):
            status = ALMOST
    if status == PINF:
        bz = 0.0
        for r in range(m):
            bz += b[r] * z[r]
        for r in range(m):
            z[r] /= -bz
        for r in range(m):
            s[r] = 0.0
        for j in range(n):
            x[j] = 0.0
    elif status != DINF:
        for j in range(n):
            x[j] /= tau
        for r in range(m):
            s[r] /= tau
            z[r] /= tau
    info[0] = status
    info[1] = it
    info[2] = pobj
    info[3] = dobj
    info[4] = gap
    info[5] = res_p
    info[6] = res_d
    info[7] = tau
    info[8] = kappa
    info[9] = mu
    info[10] = best[8]
