"""Cone algebra of the native solver: the zero, non-negative and second-order cones (numba).

Nesterov-Todd scaling (W z = W^-1 s = lambda), the Jordan product and its inverse,
the largest step that stays in a cone, per cone of a product cone given by
(type, first row, dimension) arrays.  Used by :mod:`graspopt.solvers.ipm`;
every function is ``numba.njit(cache=True, _nrt=False)`` on plain arrays (no allocation, so no
reference counts: :mod:`graspopt.solvers.kkt`).
"""

from __future__ import annotations

import math

import numpy as np

from graspopt._jit import njit

__all__ = [
    "NONNEG", "SOC", "ZERO", "jordan_product", "kernel", "lambda_solve", "max_step", "nt_scaling",
    "soc_nt_scaling", "soc_residual", "soc_step", "w_times",
]

#: The decorator of the kernel's functions that allocate nothing: compiled (cached) without
#: numba's reference-counting runtime (``_nrt=False``, numba's option for it), so no atomic
#: reference count per array argument or view (docs/decisions.md, "Native solver: the linear
#: algebra without reference counts").  An allocation in such a function fails to compile.
kernel = njit(cache=True, error_model="numpy", _nrt=False)  # type: ignore[call-overload]

#: cone type codes
ZERO, NONNEG, SOC = 0, 1, 2


@kernel
def soc_residual(x: np.ndarray, o: int, d: int) -> float:
    """x0 - ||x1|| of the cone x[o:o+d] (>= 0 inside)."""
    r = 0.0
    for i in range(1, d):
        r += x[o + i] * x[o + i]
    return x[o] - math.sqrt(r)


@kernel
def soc_nt_scaling(s: np.ndarray, z: np.ndarray, o: int, d: int, Wsoc: np.ndarray, Wisoc: np.ndarray, k: int,
                   lam: np.ndarray) -> bool:
    """Nesterov-Todd scaling of the cone rows o..o+d: W = Wsoc[k] (symmetric, W z = W^-1 s = lambda), Wisoc[k] = W^-1.

    W = eta (2 v v' - J), W^-1 = (2 J v v' J - J) / eta with J = diag(1, -1, ...),
    eta = (s'Js / z'Jz)^(1/4), v = (w + e) / sqrt(2 (w0 + 1)) and w the normalised
    scaling point (s/|s| + J z/|z|) / (2 gamma) (Vandenberghe, "The CVXOPT linear
    and quadratic cone program solvers", sec. 4.2).  False when s or z has left
    the cone interior (the caller stops).  The scalings are indexed in place, not
    sliced: a view costs an atomic reference count in compiled code, and this runs
    for every cone of every iteration.
    """
    ns = 0.0
    nz = 0.0
    for i in range(1, d):
        ns += s[o + i] * s[o + i]
        nz += z[o + i] * z[o + i]
    ns = math.sqrt(ns)
    nz = math.sqrt(nz)
    ss = (s[o] - ns) * (s[o] + ns)
    zz = (z[o] - nz) * (z[o] + nz)
    if not (ss > 0.0 and zz > 0.0 and s[o] > 0.0 and z[o] > 0.0):
        return False
    sn = math.sqrt(ss)
    zn = math.sqrt(zz)
    dot = 0.0
    for i in range(d):
        dot += s[o + i] * z[o + i]
    dot /= sn * zn
    gamma = math.sqrt(0.5 * (1.0 + dot))
    eta = math.sqrt(sn / zn)
    # v in lam[o:o+d] as scratch (lambda is written last)
    w0 = (s[o] / sn + z[o] / zn) / (2.0 * gamma)
    c = 1.0 / math.sqrt(2.0 * (w0 + 1.0))
    v1 = 0.0
    for i in range(1, d):
        lam[o + i] = c * (s[o + i] / sn - z[o + i] / zn) / (2.0 * gamma)
        v1 += lam[o + i] * lam[o + i]
    # v'Jv = 1 exactly (up to rounding), so that W and W^-1 below are inverses of each other
    # also where s or z is close to the cone boundary and s'Js has lost digits
    lam[o] = math.sqrt(1.0 + v1)
    for i in range(d):
        ji = 1.0 if i == 0 else -1.0
        for j in range(d):
            jj = 1.0 if j == 0 else -1.0
            J = ji if i == j else 0.0
            Wsoc[k, i, j] = eta * (2.0 * lam[o + i] * lam[o + j] - J)
            Wisoc[k, i, j] = (2.0 * ji * lam[o + i] * jj * lam[o + j] - J) / eta
    for i in range(d):
        acc = 0.0
        for j in range(d):
            acc += Wsoc[k, i, j] * z[o + j]
        lam[o + i] = acc
    return True


@kernel
def soc_step(x: np.ndarray, dx: np.ndarray, o: int, d: int) -> float:
    """Largest alpha >= 0 with x + alpha dx in the cone (x interior); 1e300 when unbounded."""
    a = dx[o] * dx[o]
    b = x[o] * dx[o]
    c = x[o] * x[o]
    for i in range(1, d):
        a -= dx[o + i] * dx[o + i]
        b -= x[o + i] * dx[o + i]
        c -= x[o + i] * x[o + i]
    b *= 2.0
    best = 1e300
    if dx[o] < 0.0:
        best = -x[o] / dx[o]
    if c <= 0.0:
        return 0.0
    if a == 0.0:
        if b < 0.0:
            best = min(best, -c / b)
        return best
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return best
    sq = math.sqrt(disc)
    qq = -0.5 * (b + sq) if b >= 0.0 else -0.5 * (b - sq)
    for root in (qq / a, c / qq if qq != 0.0 else 1e300):
        if root > 0.0 and root < best:
            best = root
    return best


@kernel
def nt_scaling(s, z, cone_type, cone_start, cone_dim, wdiag, Wsoc, Wisoc, W2soc, soc_index, lam) -> bool:
    """W (nonneg: sqrt(s/z) per row; SOC: a d x d block, and W'W = W^2) and lambda = W z for every cone."""
    for c in range(cone_type.shape[0]):
        o, d = cone_start[c], cone_dim[c]
        if cone_type[c] == NONNEG:
            for r in range(o, o + d):
                if not (s[r] > 0.0 and z[r] > 0.0):
                    return False
                wdiag[r] = math.sqrt(s[r] / z[r])
                lam[r] = math.sqrt(s[r] * z[r])
        elif cone_type[c] == SOC:
            k = soc_index[c]
            if not soc_nt_scaling(s, z, o, d, Wsoc, Wisoc, k, lam):
                return False
            for i in range(d):
                for j in range(i + 1):
                    acc = 0.0
                    for p in range(d):
                        acc += Wsoc[k, i, p] * Wsoc[k, p, j]
                    W2soc[k, i, j] = acc
                    W2soc[k, j, i] = acc
    return True


@kernel
def max_step(s, ds, z, dz, cone_type, cone_start, cone_dim) -> float:
    alpha = 1e300
    for c in range(cone_type.shape[0]):
        o, d = cone_start[c], cone_dim[c]
        if cone_type[c] == NONNEG:
            for r in range(o, o + d):
                if ds[r] < 0.0:  # (a comparison, not min(): numba compiles min() to a call here)
                    a = -s[r] / ds[r]
                    alpha = a if a < alpha else alpha
                if dz[r] < 0.0:
                    a = -z[r] / dz[r]
                    alpha = a if a < alpha else alpha
        elif cone_type[c] == SOC:
            alpha = min(alpha, soc_step(s, ds, o, d))
            alpha = min(alpha, soc_step(z, dz, o, d))
    return alpha


@kernel
def jordan_product(a, b, out, cone_type, cone_start, cone_dim):
    """out = a o b (Jordan product per cone; equality rows: 0)."""
    for c in range(cone_type.shape[0]):
        o, d = cone_start[c], cone_dim[c]
        if cone_type[c] == NONNEG:
            for r in range(o, o + d):
                out[r] = a[r] * b[r]
        elif cone_type[c] == SOC:
            acc = 0.0
            for i in range(d):
                acc += a[o + i] * b[o + i]
            out[o] = acc
            for i in range(1, d):
                out[o + i] = a[o] * b[o + i] + b[o] * a[o + i]
        else:
            for r in range(o, o + d):
                out[r] = 0.0


@kernel
def w_times(v, out, inverse, cone_type, cone_start, cone_dim, soc_index, wdiag, Wsoc, Wisoc):
    """out = W v (or W^-1 v) per cone; equality rows: 0."""
    for c in range(cone_type.shape[0]):
        o, d = cone_start[c], cone_dim[c]
        if cone_type[c] == NONNEG:
            for r in range(o, o + d):
                out[r] = v[r] / wdiag[r] if inverse else v[r] * wdiag[r]
        elif cone_type[c] == SOC:
            k = soc_index[c]
            W = Wisoc[k] if inverse else Wsoc[k]  # (chosen once, not in the inner loop)
            for i in range(d):
                acc = 0.0
                for j in range(d):
                    acc += W[i, j] * v[o + j]
                out[o + i] = acc
        else:
            for r in range(o, o + d):
                out[r] = 0.0


@kernel
def lambda_solve(lam, v, out, cone_type, cone_start, cone_dim):
    """out = lambda \\ v: the u with lambda o u = v, per cone; equality rows: 0."""
    for c in range(cone_type.shape[0]):
        o, d = cone_start[c], cone_dim[c]
        if cone_type[c] == NONNEG:
            for r in range(o, o + d):
                out[r] = v[r] / lam[r]
        elif cone_type[c] == SOC:
            rho = lam[o] * lam[o]
            dot = 0.0
            for i in range(1, d):
                rho -= lam[o + i] * lam[o + i]
                dot += lam[o + i] * v[o + i]
            u0 = (lam[o] * v[o] - dot) / rho
            out[o] = u0
            for i in range(1, d):
                out[o + i] = (v[o + i] - u0 * lam[o + i]) / lam[o]
        else:
            for r in range(o, o + d):
                out[r] = 0.0
