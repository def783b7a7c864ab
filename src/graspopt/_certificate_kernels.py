"""The plan certificate compiled (numba): :func:`graspopt.certificate.dual_from_plan`, ``project_dual`` and
``lower_bound`` in one call on the program's raw arrays, for the per-tick path.

- :func:`certify_compiled`: the slack s = b - A z of the plan's completion, the candidate rays of
  :func:`graspopt.certificate.candidate_rays` (free rows both signs, non-negative rows, per 3-D cone
  ``n_circle`` circle rays and the rays at ``angles`` beside its normal), the non-negative least-squares
  combination of their width-weighted columns and complementarity row (Lawson-Hanson, the passive
  set's QR factors updated by one Householder reflection per added column and Givens rotations per
  removed one), the projection onto K* and the bound.
- :func:`project_dual_compiled`: the projection onto K* alone; every second-order block's tail is left
  short of its head by a margin that no evaluation of its norm can round away, so that the reference
  projection keeps the point as it is (``Certificate.check``).
- :func:`lower_bound_compiled`: ``lower_bound`` to the bit: A'y in the order of numpy's ``bincount`` and
  the sums in the order of numpy's pairwise summation (``np.add.reduce``), so that ``Certificate.check``,
  which recomputes the bound with the reference, finds the same number.

The candidate columns are never formed as a matrix: each is A's rows of its cone times the ray's
direction, so a column's product with a residual comes from one sparse product v = A (width * r) per
iteration and the ray's (at most 3) numbers.  The mathematics is that of the reference functions
(:mod:`graspopt.certificate`, whose tests compare the two).

plan_batch's entry points: :func:`complete_compiled` (a plan's completion, :func:`graspopt.certificate.complete`
to the bit) and :func:`certify_batch_compiled` (the fill, the balance at the plan, the certificate and the
value's resolution of every plan of a batch, in parallel).
"""

from __future__ import annotations

import math

import numpy as np

from graspopt._jit import njit, prange

__all__ = ["CONE_CODES", "certify_batch_compiled", "certify_compiled", "certify_many_compiled", "complete_compiled",
           "lower_bound_compiled", "project_dual_compiled"]

#: the integer code of each cone kind in the kernels' ``kinds`` array
CONE_CODES = {"zero": 0, "nonneg": 1, "soc": 2}
_ZERO, _NONNEG, _SOC = 0, 1, 2
#: unit round-off of float64
_U = np.finfo(float).eps / 2.0
#: a column whose new diagonal is below this share of the rest of it is numerically dependent (Lawson-Hanson)
_LH_FACTOR = 0.01
#: a candidate whose unit column's complementarity entry is at most this starts in the passive set
BINDING = 1e-6


@njit(cache=True, error_model="numpy")
def _block_sum(a: np.ndarray, start: int, n: int) -> float:
    """sum(a[start:start + n]), n <= 128, in the order of numpy's pairwise summation's leaves."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    while i < n - n % 8:
        j = start + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")
def _pairwise_sum(a: np.ndarray) -> float:
    """sum(a) in numpy's pairwise order (np.add.reduce of a contiguous float64 array: halves, each a
    multiple of 8 long, down to blocks of at most 128), by an explicit stack (numba's cache does not
    keep recursive functions)."""
    n = a.shape[0]
    if n <= 128:
        return _block_sum(a, 0, n)
    st_start = np.empty(64, dtype=np.int64)
    st_n = np.empty(64, dtype=np.int64)
    st_stage = np.zeros(64, dtype=np.int64)  # 0: nothing summed, 1: left half pushed, 2: right half pushed
    st_left = np.zeros(64)
    st_start[0], st_n[0], st_stage[0] = 0, n, 0
    sp = 1
    result = 0.0
    while sp > 0:
        top = sp - 1
        s, length = st_start[top], st_n[top]
        half = length // 2
        half -= half % 8
        done = False
        value = 0.0
        if length <= 128:
            value, done = _block_sum(a, s, length), True
        elif st_stage[top] == 0:
            st_stage[top] = 1
            st_start[sp], st_n[sp], st_stage[sp] = s, half, 0
            sp += 1
        elif st_stage[top] == 1:
            st_stage[top] = 2
            st_start[sp], st_n[sp], st_stage[sp] = s + half, length - half, 0
            sp += 1
        if not done:
            continue
        sp -= 1
        while True:  # hand the value to the parent: its left half, or its right half (then its own sum)
            if sp == 0:
                result = value
                break
            parent = sp - 1
            if st_stage[parent] == 1:
                st_left[parent] = value
                break
            value = st_left[parent] + value
            sp -= 1
    return result


@njit(cache=True, error_model="numpy")
def lower_bound_compiled(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, b: np.ndarray,
                         q: np.ndarray, lo: np.ndarray, hi: np.ndarray, y: np.ndarray) -> float:
    """:func:`graspopt.certificate.lower_bound`'s LB of y (in K*): -b'y + sum_j min(r_j lo_j, r_j hi_j),
    r = A'y + q, less the bound on its rounding, in the reference's order of operations."""
    m = b.shape[0]
    n = q.shape[0]
    aty = np.zeros(n)
    size = np.zeros(n)
    longest = 0
    for i in range(m):
        longest = max(longest, indptr[i + 1] - indptr[i])
        for k in range(indptr[i], indptr[i + 1]):
            p = data[k] * y[i]
            aty[indices[k]] += p
            size[indices[k]] += abs(p)
    coef = 2.0 * (max(longest, 1) + 2) * _U
    box = np.empty(n)
    abs_box = np.empty(n)
    for j in range(n):
        r = aty[j] + q[j]
        r_err = coef * (size[j] + abs(q[j]))
        box[j] = min(r * lo[j], r * hi[j]) - r_err * max(abs(lo[j]), abs(hi[j]))
        abs_box[j] = abs(box[j])
    by = np.empty(m)
    abs_by = np.empty(m)
    for i in range(m):
        by[i] = b[i] * y[i]
        abs_by[i] = abs(by[i])
    value = -_pairwise_sum(by) + _pairwise_sum(box)
    terms = _pairwise_sum(abs_by) + _pairwise_sum(abs_box)
    return value - 2.0 * (m + n + 2) * _U * terms


@njit(cache=True, error_model="numpy")
def project_dual_compiled(kinds: np.ndarray, starts: np.ndarray, dims: np.ndarray, y: np.ndarray) -> None:
    """y onto K* in place (:func:`graspopt.certificate.project_dual`'s rule), every second-order block left
    with |y1| (1 + 4 d u) <= y0 as computed, so that any rounding of |y1| keeps it in the cone."""
    for c in range(kinds.shape[0]):
        o, d = starts[c], dims[c]
        if kinds[c] == _NONNEG:
            for i in range(o, o + d):
                if not y[i] >= 0.0:
                    y[i] = 0.0
        elif kinds[c] == _SOC:
            head = y[o]
            sq = 0.0
            for i in range(o + 1, o + d):
                sq += y[i] * y[i]
            norm = math.sqrt(sq)
            if norm <= head:
                pass
            elif norm <= -head:
                for i in range(o, o + d):
                    y[i] = 0.0
            else:
                half = 0.5 * (head + norm)
                y[o] = half
                for i in range(o + 1, o + d):
                    y[i] *= half / norm
            margin = 1.0 + 4.0 * _U * d
            inside = False
            for _ in range(64):
                sq = 0.0
                for i in range(o + 1, o + d):
                    sq += y[i] * y[i]
                if math.sqrt(sq) * margin <= y[o]:
                    inside = True
                    break
                for i in range(o + 1, o + d):
                    y[i] *= 1.0 - 4.0 * _U * d
            if not inside:  # (not reached from a finite y: one or two shrinks suffice)
                for i in range(o + 1, o + d):
                    y[i] = 0.0
                if not y[o] >= 0.0:
                    y[o] = 0.0


@njit(cache=True, error_model="numpy")
def _givens(a: float, b: float) -> tuple[float, float, float]:
    """(c, s, h) with [c s; -s c] (a, b) = (h, 0)."""
    h = math.hypot(a, b)
    if h == 0.0:
        return 1.0, 0.0, 0.0
    return a / h, b / h, h


@njit(cache=True, error_model="numpy")
def _drop(p: int, k: int, R: np.ndarray, Qt: np.ndarray, qtb: np.ndarray, passive: np.ndarray,
          xp: np.ndarray) -> None:
    """Remove the passive set's column ``p`` of ``k``: shift the later columns left, then Givens rotations
    of rows (i, i + 1), i = p..k - 2, make R triangular again (Q' and Q'rhs rotated alike)."""
    M = Qt.shape[0]
    for c in range(p, k - 1):
        passive[c] = passive[c + 1]
        xp[c] = xp[c + 1]
    for i in range(k):
        for c in range(max(p, i - 1), k - 1):
            R[i, c] = R[i, c + 1]
        R[i, k - 1] = 0.0
    for i in range(p, k - 1):
        cs, sn, h = _givens(R[i, i], R[i + 1, i])
        R[i, i] = h
        R[i + 1, i] = 0.0
        for c in range(i + 1, k - 1):
            a, bb = R[i, c], R[i + 1, c]
            R[i, c] = cs * a + sn * bb
            R[i + 1, c] = -sn * a + cs * bb
        a, bb = qtb[i], qtb[i + 1]
        qtb[i] = cs * a + sn * bb
        qtb[i + 1] = -sn * a + cs * bb
        for r in range(M):
            a, bb = Qt[i, r], Qt[i + 1, r]
            Qt[i, r] = cs * a + sn * bb
            Qt[i + 1, r] = -sn * a + cs * bb


@njit(cache=True, error_model="numpy")
def _solve_r(k: int, R: np.ndarray, qtb: np.ndarray, out: np.ndarray) -> None:
    """out[:k] = R[:k, :k]^-1 qtb[:k] (back substitution)."""
    for i in range(k - 1, -1, -1):
        acc = qtb[i]
        for c in range(i + 1, k):
            acc -= R[i, c] * out[c]
        out[i] = acc / R[i, i]


@njit(cache=True, error_model="numpy")
def _add(j: int, k: int, need_positive: bool, indptr: np.ndarray, indices: np.ndarray, dw: np.ndarray,
         c_row: np.ndarray, c_len: np.ndarray, c_dir: np.ndarray, c_comp: np.ndarray, c_norm: np.ndarray,
         R: np.ndarray, Qt: np.ndarray, qtb: np.ndarray, nz: np.ndarray, seen: np.ndarray, a: np.ndarray,
         u: np.ndarray, acc: np.ndarray) -> bool:
    """Append candidate ``j``'s unit column to the k passive ones: a Householder reflection of Q''s rows
    k.. zeroes its part below row k.  Refused (False, nothing changed) when the column is numerically
    in the others' span (Lawson-Hanson's test) or, ``need_positive``, when its least-squares coefficient
    with them would not be positive."""
    M = Qt.shape[0]
    n = M - 1
    if k >= M:
        return False
    # the column (its few non-zeros)
    n_nz = 0
    o = c_row[j]
    inv = 1.0 / c_norm[j]
    for t in range(c_len[j]):
        d = c_dir[j, t] * inv
        for kk in range(indptr[o + t], indptr[o + t + 1]):
            col = indices[kk]
            if not seen[col]:
                seen[col] = True
                nz[n_nz] = col
                n_nz += 1
            a[col] += d * dw[kk]
    nz[n_nz] = n
    n_nz += 1
    a[n] = c_comp[j] * inv
    for c in range(M):
        s = 0.0
        for t in range(n_nz):
            s += Qt[c, nz[t]] * a[nz[t]]
        u[c] = s
    for t in range(n_nz):
        a[nz[t]] = 0.0
        seen[nz[t]] = False
    above = 0.0
    for i in range(k):
        above += u[i] * u[i]
    above = math.sqrt(above)
    below = 0.0
    for i in range(k, M):
        below += u[i] * u[i]
    below = math.sqrt(below)
    if not (below > 0.0 and (above + below * _LH_FACTOR) - above > 0.0):
        return False
    alpha = -below if u[k] >= 0.0 else below
    vk = u[k] - alpha  # the reflection's vector: (vk, u[k+1:])
    half = below * (below + abs(u[k]))  # its squared norm / 2
    dot = vk * qtb[k]
    for i in range(k + 1, M):
        dot += u[i] * qtb[i]
    if need_positive and not (qtb[k] - vk * dot / half) / alpha > 0.0:
        return False
    u_k = u[k]
    u[k] = vk
    f = dot / half
    for i in range(k, M):
        qtb[i] -= f * u[i]
    acc[:] = 0.0
    for i in range(k, M):
        ui = u[i]
        for r in range(M):
            acc[r] += ui * Qt[i, r]
    for i in range(k, M):
        g = u[i] / half
        for r in range(M):
            Qt[i, r] -= g * acc[r]
    u[k] = u_k
    for i in range(k):
        R[i, k] = u[i]
    R[k, k] = alpha
    for i in range(k + 1, M):
        R[i, k] = 0.0
    return True


@njit(cache=True, error_model="numpy")
def certify_compiled(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, b: np.ndarray, q: np.ndarray,
                     kinds: np.ndarray, starts: np.ndarray, dims: np.ndarray, z: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray, pad: float, angles: np.ndarray, n_circle: int, y: np.ndarray) -> float:
    """Write :func:`graspopt.certificate.dual_from_plan`'s dual point (width = hi - lo + ``pad``) of the
    completion ``z`` into ``y`` and return its :func:`graspopt.certificate.lower_bound` over the box.

    y = sum_j lam_j d_j over the candidate rays d_j, lam >= 0 minimising
    || (A'y + q) * width ||^2 + (s'y)^2 (columns scaled to unit norm), by Lawson-Hanson.  A free row is
    one unrestricted multiplier (the reference's two opposite rays, one of which is zero at the optimum;
    its complementarity entry is s_r, ~0), always in the passive set.  The passive set starts from the
    constraints the plan makes binding (free rows, non-negative rows and cone normals whose unit column's
    complementarity entry is below BINDING), which leaves the optimum as it is and saves most of the
    iterations.  Second-order blocks must be 3-D (the program's cones are).
    """
    m = b.shape[0]
    n = q.shape[0]
    M = n + 1
    n_ang = angles.shape[0]
    width = np.empty(n)
    for j in range(n):
        width[j] = hi[j] - lo[j] + pad
    nnz = indptr[m]
    dw = np.empty(nnz)  # A's entries times their column's width
    for kk in range(nnz):
        dw[kk] = data[kk] * width[indices[kk]]
    s = np.empty(m)
    for i in range(m):
        acc = 0.0
        for kk in range(indptr[i], indptr[i + 1]):
            acc += data[kk] * z[indices[kk]]
        s[i] = b[i] - acc

    # the candidates: first row, length, direction, complementarity entry, column norm; free; a first guess
    n_cand = 0
    for c in range(kinds.shape[0]):
        n_cand += dims[c] if kinds[c] != _SOC else n_circle + n_ang
    c_row = np.empty(n_cand, dtype=np.int64)
    c_len = np.empty(n_cand, dtype=np.int64)
    c_dir = np.zeros((n_cand, 3))
    c_comp = np.empty(n_cand)
    c_norm = np.empty(n_cand)
    c_free = np.zeros(n_cand, dtype=np.bool_)
    guess = np.empty(n_cand, dtype=np.int64)
    n_guess = 0
    dense = np.zeros((3, n))
    gram = np.zeros((3, 3))
    j = 0
    for c in range(kinds.shape[0]):
        o, d = starts[c], dims[c]
        if kinds[c] == _SOC:
            dense[:, :] = 0.0
            for t in range(3):
                for kk in range(indptr[o + t], indptr[o + t + 1]):
                    dense[t, indices[kk]] += dw[kk]
            for t in range(3):
                for tt in range(t, 3):
                    acc = 0.0
                    for col in range(n):
                        acc += dense[t, col] * dense[tt, col]
                    gram[t, tt] = acc
                    gram[tt, t] = acc
            first = j
            for i in range(n_circle):
                ang = 2.0 * math.pi * i / n_circle
                c_dir[j, 0], c_dir[j, 1], c_dir[j, 2] = 1.0, math.cos(ang), math.sin(ang)
                j += 1
            beside = j
            if s[o + 1] != 0.0 or s[o + 2] != 0.0:
                theta = math.atan2(-s[o + 2], -s[o + 1])
                for i in range(n_ang):
                    ang = theta + angles[i]
                    c_dir[j, 0], c_dir[j, 1], c_dir[j, 2] = 1.0, math.cos(ang), math.sin(ang)
                    j += 1
            closest = -1
            for jj in range(first, j):
                c_row[jj], c_len[jj] = o, 3
                sd = s[o] * c_dir[jj, 0] + s[o + 1] * c_dir[jj, 1] + s[o + 2] * c_dir[jj, 2]
                c_comp[jj] = max(sd, 0.0)
                sq = 0.0
                for t in range(3):
                    for tt in range(3):
                        sq += c_dir[jj, t] * gram[t, tt] * c_dir[jj, tt]
                sq = max(sq, 0.0) + c_comp[jj] * c_comp[jj]
                c_norm[jj] = math.sqrt(sq) if sq > 0.0 else 1.0
                if jj >= beside and (closest < 0 or c_comp[jj] < c_comp[closest]):
                    closest = jj
            if closest >= 0 and c_comp[closest] <= BINDING * c_norm[closest]:
                guess[n_guess] = closest
                n_guess += 1
        else:
            for r in range(o, o + d):
                sq = 0.0
                for kk in range(indptr[r], indptr[r + 1]):
                    sq += dw[kk] * dw[kk]
                c_row[j], c_len[j] = r, 1
                c_dir[j, 0] = 1.0
                c_free[j] = kinds[c] == _ZERO
                c_comp[j] = s[r] if c_free[j] else max(s[r], 0.0)
                tot = sq + c_comp[j] * c_comp[j]
                c_norm[j] = math.sqrt(tot) if tot > 0.0 else 1.0
                if c_free[j] or c_comp[j] <= BINDING * c_norm[j]:
                    guess[n_guess] = j
                    n_guess += 1
                j += 1
    n_cand = j  # (cones at their apex have no rays beside the normal)

    # Lawson-Hanson on the unit columns, the passive set's QR (Q' explicit) kept up to date
    rhs = np.empty(M)
    for col in range(n):
        rhs[col] = -q[col] * width[col]
    rhs[n] = 0.0
    Qt = np.eye(M)
    R = np.zeros((M, M))
    qtb = rhs.copy()
    passive = np.empty(M, dtype=np.int64)
    xp = np.zeros(M)  # the passive columns' coefficients
    zz = np.zeros(M)
    in_p = np.zeros(n_cand, dtype=np.bool_)
    out = np.zeros(n_cand, dtype=np.bool_)  # free rows in the span of the others: never in
    w = np.empty(n_cand)
    res = np.empty(M)
    v = np.empty(m)
    a = np.zeros(M)
    u = np.empty(M)
    acc_m = np.empty(M)
    nz = np.empty(M, dtype=np.int64)
    seen = np.zeros(M, dtype=np.bool_)
    k = 0
    for g in range(n_guess):
        jj = guess[g]
        if _add(jj, k, False, indptr, indices, dw, c_row, c_len, c_dir, c_comp, c_norm, R, Qt, qtb, nz, seen, a,
                u, acc_m):
            passive[k] = jj
            in_p[jj] = True
            k += 1
        elif c_free[jj]:
            out[jj] = True
    while True:  # the guess's least-squares point, less its non-positive multipliers
        _solve_r(k, R, qtb, zz)
        dropped = False
        for p in range(k - 1, -1, -1):
            if not c_free[passive[p]] and not zz[p] > 0.0:
                in_p[passive[p]] = False
                _drop(p, k, R, Qt, qtb, passive, xp)
                k -= 1
                dropped = True
        if not dropped:
            break
    for p in range(k):
        xp[p] = zz[p]

    iters = 0
    max_iter = 3 * n_cand
    while iters < max_iter:
        # the least-squares residual from the factors (Q's columns k.. times Q'rhs's): the explicit
        # rhs - A_P x of nearly parallel columns with large coefficients would cancel to noise
        res[:] = 0.0
        for c in range(k, M):
            f = qtb[c]
            for i in range(M):
                res[i] += f * Qt[c, i]
        # w = the columns' products with it: v = A (width * res), then per ray
        for i in range(m):
            acc = 0.0
            for kk in range(indptr[i], indptr[i + 1]):
                acc += dw[kk] * res[indices[kk]]
            v[i] = acc
        res_n = res[n]
        for jj in range(n_cand):
            o = c_row[jj]
            acc = c_comp[jj] * res_n + c_dir[jj, 0] * v[o]
            if c_len[jj] == 3:
                acc += c_dir[jj, 1] * v[o + 1] + c_dir[jj, 2] * v[o + 2]
            w[jj] = -math.inf if (in_p[jj] or c_free[jj]) else acc / c_norm[jj]
        added = False
        while not added:
            best = -1
            top = 0.0
            for jj in range(n_cand):
                if w[jj] > top:
                    top, best = w[jj], jj
            if best < 0:
                break
            if _add(best, k, True, indptr, indices, dw, c_row, c_len, c_dir, c_comp, c_norm, R, Qt, qtb, nz,
                    seen, a, u, acc_m):
                passive[k] = best
                xp[k] = 0.0
                in_p[best] = True
                k += 1
                added = True
            else:
                w[best] = -math.inf
        if not added:
            break
        # the inner loop: back towards the feasible least-squares point while a multiplier is <= 0
        while iters < max_iter:
            iters += 1
            _solve_r(k, R, qtb, zz)
            worst = -1
            step = math.inf
            for p in range(k):
                if not c_free[passive[p]] and zz[p] <= 0.0:
                    ratio = xp[p] / (xp[p] - zz[p])
                    if ratio < step:
                        step, worst = ratio, p
            if worst < 0:
                for p in range(k):
                    xp[p] = zz[p]
                break
            for p in range(k):
                xp[p] += step * (zz[p] - xp[p])
            xp[worst] = 0.0
            for p in range(k - 1, -1, -1):
                if not c_free[passive[p]] and xp[p] <= 0.0:
                    in_p[passive[p]] = False
                    _drop(p, k, R, Qt, qtb, passive, xp)
                    k -= 1

    y[:] = 0.0
    for p in range(k):
        jj = passive[p]
        lam = xp[p] / c_norm[jj]
        o = c_row[jj]
        for t in range(c_len[jj]):
            y[o + t] += lam * c_dir[jj, t]
    project_dual_compiled(kinds, starts, dims, y)
    return lower_bound_compiled(indptr, indices, data, b, q, lo, hi, y)


@njit(cache=True, parallel=True)
def certify_many_compiled(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, b: np.ndarray, q: np.ndarray,
                          kinds: np.ndarray, starts: np.ndarray, dims: np.ndarray, z: np.ndarray, lo: np.ndarray,
                          hi: np.ndarray, pad: float, angles: np.ndarray, n_circle: int, y: np.ndarray,
                          bound: np.ndarray) -> None:
    """:func:`certify_compiled` of many plans of one layout at once, in parallel over the plans: row p of
    ``data``, ``b``, ``z``, ``lo``, ``hi`` is plan p's; its dual point goes to ``y[p]`` and its bound to
    ``bound[p]`` (plan_batch's certificates)."""
    for p in prange(z.shape[0]):
        bound[p] = certify_compiled(indptr, indices, data[p], b[p], q, kinds, starts, dims, z[p], lo[p], hi[p],
                                    pad, angles, n_circle, y[p])


@njit(cache=True, error_model="numpy")
def complete_compiled(c: np.ndarray, scale: np.ndarray, offsets: np.ndarray, soft: np.ndarray, mu: np.ndarray,
                      beta: np.ndarray, c_delta: np.ndarray, alpha: np.ndarray, active: np.ndarray,
                      f_nom: np.ndarray, i_s: np.ndarray, i_delta: np.ndarray, i_u: np.ndarray, i_e: np.ndarray,
                      i_t: int, z: np.ndarray) -> None:
    """:func:`graspopt.certificate.complete` of the contact vector c written into z, to the bit (the same
    operations in the same order; ``c_delta``: Layout.slack_over_distance; a column index < 0: none)."""
    z[:] = 0.0
    nv = c.shape[0]
    for j in range(nv):
        z[j] = c[j] / scale[j]
    top = -math.inf
    counted = False
    for i in range(offsets.shape[0]):
        o = offsets[i]
        f_n = z[o + 2]
        load = np.hypot(z[o], z[o + 1])
        s = abs(z[o + 3]) if soft[i] else 0.0
        if i_s[i] >= 0:
            z[i_s[i]] = s
        slack = mu[i] * f_n - mu[i] * s - load
        z[i_delta[i]] = slack
        u = 0.0
        if i_u[i] >= 0:
            u = beta[i] * c_delta[i] / slack
            z[i_u[i]] = u
        err = abs(f_n - f_nom[i])
        if i_e[i] >= 0:
            z[i_e[i]] = err
        if active[i] or i_u[i] >= 0:  # the max over the counted contacts, NaN kept (numpy's max)
            eps = (alpha[i] * err if active[i] else 0.0) + u
            if not counted:
                top = eps
            elif top == top and (eps > top or eps != eps):
                top = eps
            counted = True
    if i_t >= 0:
        z[i_t] = top if counted else 0.0


@njit(cache=True, parallel=True, error_model="numpy")
def certify_batch_compiled(indptr: np.ndarray, indices: np.ndarray, data0: np.ndarray, b0: np.ndarray,
                           q: np.ndarray, kinds: np.ndarray, starts: np.ndarray, dims: np.ndarray,
                           g_pos: np.ndarray, g_row: np.ndarray, g_col: np.ndarray, Gs: np.ndarray, w: np.ndarray,
                           z: np.ndarray, lo: np.ndarray, hi: np.ndarray, bal_pos: np.ndarray,
                           bal_contacts: np.ndarray, i_u: np.ndarray, i_delta: np.ndarray, pad: float,
                           angles: np.ndarray, n_circle: int, terms: np.ndarray, combine: int, base: float,
                           y: np.ndarray, bound: np.ndarray, resolution: np.ndarray) -> None:
    """plan_batch's certificates, in parallel over its plans: plan p's program filled with its scaled grip
    transform ``Gs[p]`` and wrench ``w[p]``, its rotated cones balanced at its completion ``z[p]``
    (``ConicProgram.balance_at``), :func:`certify_compiled`'s dual point (``y[p]``) and bound (``bound[p]``)
    over the box ``lo[p]``, ``hi[p]``, and :func:`graspopt.certificate.value_resolution` (``resolution[p]``;
    ``terms``: (u column, c delta column, cone row) a slip term, ``combine`` 0 none, 1 max, 2 sum,
    ``base``: FORCE_RTOL times the objective's scale).  Every number is the one
    :meth:`graspopt.certificate.Certifier.lower_bounds` computes before its exact-sum fallback (a test
    checks it bit for bit); every row's z must be finite."""
    for p in prange(z.shape[0]):
        data = data0.copy()
        for e in range(g_pos.shape[0]):
            data[g_pos[e]] = Gs[p, g_row[e], g_col[e]]
        b = b0.copy()
        for r in range(6):
            b[r] = -w[p, r]
        zp = z[p]
        for e in range(bal_contacts.shape[0]):
            i = bal_contacts[e]
            bal = 1.0
            if i_u[i] >= 0:
                bal = math.sqrt(max(zp[i_delta[i]], 1e-15) / max(zp[i_u[i]], 1e-15))
            data[bal_pos[e, 0]] = -bal
            data[bal_pos[e, 1]] = -1.0 / bal
            data[bal_pos[e, 2]] = -bal
            data[bal_pos[e, 3]] = 1.0 / bal
        bound[p] = certify_compiled(indptr, indices, data, b, q, kinds, starts, dims, zp, lo[p], hi[p], pad, angles,
                                    n_circle, y[p])
        if combine == 0 or terms.shape[0] == 0:
            resolution[p] = base
            continue
        each = np.empty(terms.shape[0])
        for t in range(terms.shape[0]):
            row = terms[t, 2]
            size = 0.0
            for kk in range(indptr[row], indptr[row + 1]):
                size += abs(data[kk] * zp[indices[kk]])
            u, slack = zp[terms[t, 0]], zp[terms[t, 1]]
            each[t] = abs(u) * 4.0 * _U * size / slack if slack > 0 else math.inf
        if combine == 1:
            top = each[0]
            for t in range(1, each.shape[0]):
                if top == top and (each[t] > top or each[t] != each[t]):
                    top = each[t]
            resolution[p] = base + top
        else:
            resolution[p] = base + _pairwise_sum(each)
