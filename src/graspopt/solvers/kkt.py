"""The block-structured KKT system of the native solver: factorisation, solves, products (numba).

The reduced KKT system [P A'; A -W'W] of a cone program whose columns fall into
*blocks* (one per contact) and a few *global* columns, and whose rows are local
(one block) or coupling (several blocks: equilibrium, joint torques).  Each
block's unknowns (its columns and the second-order cone rows it keeps; its
non-negative rows are eliminated first) are factorised on their own as a
quasi-definite L D L', leaving a dense Schur complement over (global columns,
coupling rows) (:mod:`graspopt.solvers.ipm` notes; docs/theory.md, "The native
solver").  Every function is ``numba.njit(cache=True, _nrt=False)`` on plain arrays:
without numba's reference-counting runtime, which these functions do not need (they
allocate nothing), the compiled code skips the atomic reference counts it otherwise
puts on every array argument and view (measured: 21% of the 4-contact solve;
docs/decisions.md, "Native solver: the linear algebra without reference counts").
"""

from __future__ import annotations

from graspopt.solvers.cones import NONNEG, SOC, kernel

__all__ = ["factor_kkt", "kkt_multiply", "solve_kkt", "twin_rhs"]


@kernel
def _lower(K, a, b, v):
    """K[a, b] += v into the lower triangle."""
    if a >= b:
        K[a, b] += v
    else:
        K[b, a] += v


@kernel
def factor_kkt(indptr, indices, data, pdiag, cone_type, cone_start, cone_of_row, soc_index, col_block, upos,
            blk_start, blk_rows_ptr, blk_rows, elim_ptr, elim_rows, coupling, twin, ACb, ACg, wdiag, W2soc, reg, Kb,
            Db, Bb, V, VD, S, Sd, ng, ld, psign, first):
    """Factorise the KKT system [P A'; A -W'W] through its blocks (see the module notes).

    Block bk's unknowns are its columns and its cone rows (its non-negative rows are
    eliminated first: adding a_r a_r' / W_r^2 is harmless, eliminating a cone's rows is
    not, as measured in docs/decisions.md); upos gives each one's place in the block's
    elimination order.  The local system K_b = [H_b, A_b'; A_b, -W_b'W_b] is factorised
    as L D L' with the static regularisation +/- reg (quasi-definite: every pivot has a
    known sign, psign).  The Schur complement on y = (global columns, coupling rows),
    S = C - sum_b B_b' K_b^-1 B_b, is factorised the same way.  With the unknowns that
    meet the coupling rows last in each block, V_b = L_b^-1 B_b is zero above them
    (first[bk, col] is its first non-zero row) and costs little.

    Layout: Kb[bk] holds K_b and then L_b (lower triangle, row-major), Db[bk] its pivots;
    Bb[bk], V[bk] and VD[bk] (= D_b^-1 V_b) are stored by Schur unknown: row col is column
    col of B_b, V_b, D_b^-1 V_b (ny x N), so every loop over a block's unknowns runs along
    a row, not down a column with a stride of ny.

    A coupling row r with a twin t = twin[r] (a'z <= b_r and -a'z <= b_t, a joint's two
    torque limits) is one unknown y = dz_r - dz_t: a'dx - y / d = rho with
    d = 1/W_r^2 + 1/W_t^2 (:func:`twin_rhs`), so a hand adds nv, not 2 nv, to the Schur
    complement (7 + nv: the design note's count).
    """
    nb = blk_start.shape[0] - 1
    ny = S.shape[0]
    nC = coupling.shape[0]
    n = pdiag.shape[0]
    S[:] = 0.0
    for i in range(ng):
        S[i, i] = pdiag[blk_start[nb] + i] + reg
    for ci in range(nC):
        r = coupling[ci]
        c = cone_of_row[r]
        if twin[r] >= 0:
            S[ng + ci, ng + ci] = -1.0 / (1.0 / (wdiag[r] * wdiag[r]) + 1.0 / (wdiag[twin[r]] * wdiag[twin[r]])) - reg
        else:
            S[ng + ci, ng + ci] = -(wdiag[r] * wdiag[r] if cone_type[c] == NONNEG else 0.0) - reg
        for i in range(ng):
            S[ng + ci, i] = ACg[i, ci]
    for bk in range(nb):
        o = blk_start[bk]
        nx = blk_start[bk + 1] - o
        r0 = blk_rows_ptr[bk]
        mr = blk_rows_ptr[bk + 1] - r0
        N = nx + mr
        K = Kb[bk]
        B = Bb[bk]
        for i in range(N):
            for j in range(N):
                K[i, j] = 0.0
        for j in range(ny):
            for i in range(N):
                B[j, i] = 0.0
        for j in range(o, o + nx):
            pj = upos[j]
            K[pj, pj] = pdiag[j] + reg
            for ci in range(nC):
                B[ng + ci, pj] = ACb[bk, pj, ci]
        for e in range(elim_ptr[bk], elim_ptr[bk + 1]):
            r = elim_rows[e]
            coef = 1.0 / (wdiag[r] * wdiag[r])
            for p in range(indptr[r], indptr[r + 1]):
                c1 = indices[p]
                v1 = coef * data[p]
                g1 = col_block[c1] != bk
                for pq in range(indptr[r], indptr[r + 1]):
                    c2 = indices[pq]
                    v = v1 * data[pq]
                    g2 = col_block[c2] != bk
                    if not g1 and not g2:
                        if upos[c2] <= upos[c1]:
                            K[upos[c1], upos[c2]] += v
                    elif not g1 and g2:
                        B[upos[c2], upos[c1]] += v
                    elif g1 and g2 and upos[c2] <= upos[c1]:
                        S[upos[c1], upos[c2]] += v
        for li in range(mr):
            r = blk_rows[r0 + li]
            row = upos[n + r]
            for p in range(indptr[r], indptr[r + 1]):
                col = indices[p]
                if col_block[col] == bk:
                    _lower(K, row, upos[col], data[p])
                else:
                    B[upos[col], row] += data[p]
            # -W^2 of the row's cone (a second-order cone's rows are all among the block's unknowns)
            c = cone_of_row[r]
            if cone_type[c] == NONNEG:
                K[row, row] -= wdiag[r] * wdiag[r]
            else:
                W2 = W2soc[soc_index[c]]
                i = r - cone_start[c]
                for j in range(i + 1):
                    _lower(K, row, upos[n + cone_start[c] + j], -W2[i, j])
            K[row, row] -= reg
        D = Db[bk]
        _ldl(K, D, N, psign[bk], ld)
        # V = L^-1 B from each column's first non-zero row, VD = D^-1 V; S -= V' D^-1 V
        Vb = V[bk]
        VDb = VD[bk]
        fb = first[bk]
        for i in range(N):
            ld[i] = 1.0 / D[i]  # (a multiplication is cheaper than a division in the loop below)
        for col in range(ny):
            st = N
            for i in range(N):
                if B[col, i] != 0.0:
                    st = i
                    break
            fb[col] = st
            for i in range(st):
                Vb[col, i] = 0.0
            for i in range(st, N):
                acc = B[col, i]
                for k in range(st, i):
                    acc -= K[i, k] * Vb[col, k]
                Vb[col, i] = acc
            for i in range(N):
                VDb[col, i] = Vb[col, i] * ld[i]
        for i in range(ny):
            for j in range(i + 1):
                acc = 0.0
                for k in range(max(fb[i], fb[j]), N):
                    acc += Vb[i, k] * VDb[j, k]
                S[i, j] -= acc
    _ldl(S, Sd, ny, psign[nb], ld)


@kernel
def _ldl(K, D, N, sign, ld):
    """L D L' of K[:N, :N] in place (lower triangle; unit diagonal implied).

    Quasi-definite: pivot j has the sign sign[j]; a pivot of the wrong sign or below
    1e-13 (rounding) is replaced by +/- 2e-7, as Clarabel's dynamic regularisation
    does, and refinement absorbs the change.
    """
    for j in range(N):
        dj = K[j, j]
        for k in range(j):
            ld[k] = K[j, k] * D[k]
            dj -= K[j, k] * ld[k]
        if not (dj * sign[j] > 1e-13):
            dj = sign[j] * 2e-7
        D[j] = dj
        inv = 1.0 / dj
        for i in range(j + 1, N):
            acc = K[i, j]
            for k in range(j):
                acc -= K[i, k] * ld[k]
            K[i, j] = acc * inv


@kernel
def twin_rhs(rz_r, rz_t, w_r, w_t):
    """rho of a twin pair's row a'dx - y / d = rho: (rz_r / W_r^2 - rz_t / W_t^2) / d."""
    a, b = 1.0 / (w_r * w_r), 1.0 / (w_t * w_t)
    return (rz_r * a - rz_t * b) / (a + b)


@kernel
def _eliminated_dz(r, rz, dx, dz, indptr, indices, data, wdiag):
    """dz_r = W_r^-2 (a_r'dx - rz_r) of an eliminated row (or of a twin pair's rows), from dx."""
    acc = -rz[r]
    for p in range(indptr[r], indptr[r + 1]):
        acc += data[p] * dx[indices[p]]
    dz[r] = acc / (wdiag[r] * wdiag[r])


@kernel
def solve_kkt(rx, rz, dx, dz, indptr, indices, data, wdiag, blk_start, blk_rows_ptr, blk_rows, elim_ptr,
                elim_rows, coupling, twin, Kb, Db, V, VD, S, Sd, ng, u, y, rt, upos, first):
    """dx, dz with [P A'; A -W'W] [dx; dz] = [rx; rz] (regularised), from _factor's factors."""
    nb = blk_start.shape[0] - 1
    ny = S.shape[0]
    nC = coupling.shape[0]
    n = rx.shape[0]
    # eliminated rows: rt = rx + A_E' W_E^-2 rz_E
    for j in range(n):
        rt[j] = rx[j]
    for e in range(elim_ptr[nb]):
        r = elim_rows[e]
        coef = rz[r] / (wdiag[r] * wdiag[r])
        for p in range(indptr[r], indptr[r + 1]):
            rt[indices[p]] += data[p] * coef
    for i in range(ng):
        y[i] = rt[blk_start[nb] + i]
    for ci in range(nC):
        r = coupling[ci]
        y[ng + ci] = rz[r] if twin[r] < 0 else twin_rhs(rz[r], rz[twin[r]], wdiag[r], wdiag[twin[r]])
    # u_b = L_b^-1 r_b;  y -= V_b' D_b^-1 u_b
    for bk in range(nb):
        o = blk_start[bk]
        nx = blk_start[bk + 1] - o
        r0 = blk_rows_ptr[bk]
        N = nx + blk_rows_ptr[bk + 1] - r0
        K = Kb[bk]
        ub = u[bk]
        for j in range(o, o + nx):
            ub[upos[j]] = rt[j]
        for li in range(r0, blk_rows_ptr[bk + 1]):
            ub[upos[n + blk_rows[li]]] = rz[blk_rows[li]]
        for i in range(N):
            acc = ub[i]
            for k in range(i):
                acc -= K[i, k] * ub[k]
            ub[i] = acc
        VDb = VD[bk]
        fb = first[bk]
        for col in range(ny):
            acc = 0.0
            for i in range(fb[col], N):
                acc += VDb[col, i] * ub[i]
            y[col] -= acc
    for i in range(ny):
        acc = y[i]
        for k in range(i):
            acc -= S[i, k] * y[k]
        y[i] = acc
    for i in range(ny):
        y[i] /= Sd[i]
    for i in range(ny - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, ny):
            acc -= S[k, i] * y[k]
        y[i] = acc
    for i in range(ng):
        dx[blk_start[nb] + i] = y[i]
    for ci in range(nC):
        if twin[coupling[ci]] < 0:
            dz[coupling[ci]] = y[ng + ci]
    # [dx_b; dz_b] = L_b^-T D_b^-1 (u_b - V_b y)
    for bk in range(nb):
        o = blk_start[bk]
        nx = blk_start[bk + 1] - o
        r0 = blk_rows_ptr[bk]
        N = nx + blk_rows_ptr[bk + 1] - r0
        K = Kb[bk]
        D = Db[bk]
        ub = u[bk]
        Vb = V[bk]
        fb = first[bk]
        for col in range(ny):
            yc = y[col]
            for i in range(fb[col], N):
                ub[i] -= Vb[col, i] * yc
        for i in range(N):
            ub[i] /= D[i]
        for i in range(N - 1, -1, -1):
            acc = ub[i]
            for k in range(i + 1, N):
                acc -= K[k, i] * ub[k]
            ub[i] = acc
        for j in range(o, o + nx):
            dx[j] = ub[upos[j]]
        for li in range(r0, blk_rows_ptr[bk + 1]):
            dz[blk_rows[li]] = ub[upos[n + blk_rows[li]]]
    # eliminated rows: dz_E = W_E^-2 (A_E dx - rz_E); both rows of a twin pair the same way
    for e in range(elim_ptr[nb]):
        _eliminated_dz(elim_rows[e], rz, dx, dz, indptr, indices, data, wdiag)
    for ci in range(nC):
        r0 = coupling[ci]
        if twin[r0] >= 0:
            _eliminated_dz(r0, rz, dx, dz, indptr, indices, data, wdiag)
            _eliminated_dz(twin[r0], rz, dx, dz, indptr, indices, data, wdiag)


@kernel
def kkt_multiply(n, m, indptr, indices, data, pdiag, cone_type, cone_start, cone_dim, soc_index, wdiag, W2soc,
                  dx, dz, ox, oz):
    """[ox; oz] = [P A'; A -W'W] [dx; dz] (unregularised; W'W = 0 on the equality rows)."""
    for j in range(n):
        ox[j] = pdiag[j] * dx[j]
    for r in range(m):
        acc = 0.0
        zr = dz[r]
        for p in range(indptr[r], indptr[r + 1]):
            acc += data[p] * dx[indices[p]]
            ox[indices[p]] += data[p] * zr
        oz[r] = acc
    for c in range(cone_type.shape[0]):
        o, d = cone_start[c], cone_dim[c]
        if cone_type[c] == NONNEG:
            for r in range(o, o + d):
                oz[r] -= wdiag[r] * wdiag[r] * dz[r]
        elif cone_type[c] == SOC:
            W2 = W2soc[soc_index[c]]
            for i in range(d):
                acc = 0.0
                for j in range(d):
                    acc += W2[i, j] * dz[o + j]
                oz[o + i] -= acc
