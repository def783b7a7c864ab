"""Certificates: graspopt's own proof that a plan is optimal (a checked lower bound) or that none exists.

A solver's "solved" is a statement about its own scaled, regularised iterates.  Here the
proof is recomputed from the cone program of :mod:`graspopt.problem` alone,

    p* = min q'z   s.t.  A z + s = b,  s in K,

and a dual point y.  Weak duality with a box (Neumaier & Shcherbina 2004; Jansson, Chaykin &
Keil 2007; docs/theory.md, "Certificates"): for y in K* and r = A'y + q, every feasible z in
the box lo <= z <= hi has

    q'z = -b'y + s'y + r'z  >=  -b'y + sum_j min(r_j lo_j, r_j hi_j) =: LB,

because s'y >= 0.  The box holds every feasible point whose objective is at most the plan's
value V (:func:`box_bounds`: f_min <= f_n <= F_crush, |f_t| <= mu f_n, ...), so the optimum lies
in it and LB <= p* <= V: the plan is within V - LB of the optimum whatever the solver did.  The
rounding of these sums in floating point is bounded and subtracted (:func:`lower_bound`).

The dual point comes from the plan itself (:func:`recover_dual`): the constraints that bind at
the plan's tightest completion z (:func:`complete`) get non-negative multipliers by one
non-negative least-squares solve of A'y = -q on them (the KKT conditions of the cone program,
each binding cone contributing its normal direction).  Any y gives a valid bound; a plan that is
not optimal has no dual point on its binding constraints, and its bound stays weak.

Infeasibility (:func:`farkas_certificate`): y in K* with A'y = 0 and b'y < 0 proves the constraints
empty; with a residual r = A'y (after projecting y onto K*) the proof is
b'y < sum_j min(r_j lo_j, r_j hi_j) over a box the model alone implies.  Only the rows of the
forces take part (equilibrium, force limits, slip cones and their floors, torque limits): the
objective's epigraph rows can always be met, and without them every column is bounded.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from graspopt._certificate_kernels import (
    CONE_CODES,
    certify_compiled,
    certify_many_compiled,
    lower_bound_compiled,
    project_dual_compiled,
)
from graspopt.problem import NONNEG_CONE, SOC_CONE, ZERO_CONE, ConicProgram, eps_scale_of

__all__ = [
    "CERTIFY_ATOL", "CERTIFY_RTOL", "Certificate", "Certifier", "FarkasCertificate", "box_bounds",
    "candidate_rays", "complete", "dual_from_plan", "exact_lower_bound", "farkas_certificate", "force_rows",
    "lower_bound", "optimality_certificate", "project_dual", "value_resolution",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: A plan is proven optimal when V - LB <= CERTIFY_RTOL |V| + CERTIFY_ATOL (its objective's units).
CERTIFY_RTOL = 1e-6
CERTIFY_ATOL = 1e-9
#: how finely a plan's forces are known, relative (equilibrium projected in double precision): enters
#: value_resolution through the objective's size
FORCE_RTOL = 1e-12
#: unit round-off of float64
_U = np.finfo(float).eps / 2.0


def _within(gap: float, value: float) -> bool:
    return gap <= CERTIFY_RTOL * abs(value) + CERTIFY_ATOL


@dataclass(frozen=True)
class _Conic:
    """The numbers a certificate is checked from: A (CSR), b, q and the cones of one filled program."""

    indptr: IntArray
    indices: IntArray
    data: FloatArray
    b: FloatArray
    q: FloatArray
    cones: tuple[tuple[str, int], ...]
    #: per contact with a slip term u >= beta c / (c delta): (its u column, its c delta column, the first row
    #: of its slip cone); (0, 3) without any ("min_normal")
    slip_terms: IntArray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    #: how the plan's value combines the slip terms: "max" (minmax), "sum" or "none"
    combine: str = "none"
    #: the objective's a-priori size (problem.eps_scale_of; min_normal: the sum of F_crush), objective units
    objective_scale: float = 0.0

    @property
    def m(self) -> int:
        return len(self.b)

    @property
    def n(self) -> int:
        return len(self.q)

    def rows(self) -> IntArray:
        """The row of each stored entry of A."""
        return np.repeat(np.arange(self.m), np.diff(self.indptr))

    def at_y(self, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(A'y, |A|'|y|): the product and the size of its terms (for its rounding bound)."""
        rows = self.rows()
        prod = self.data * y[rows]
        aty = np.bincount(self.indices, weights=prod, minlength=self.n).astype(float, copy=False)
        size = np.bincount(self.indices, weights=np.abs(prod), minlength=self.n).astype(float, copy=False)
        return aty, size

    def dense(self) -> FloatArray:
        a = np.zeros((self.m, self.n))
        np.add.at(a, (self.rows(), self.indices), self.data)
        return a


def project_dual(y: FloatArray, cones: tuple[tuple[str, int], ...]) -> FloatArray:
    """y projected onto the dual cone K* block by block: free rows kept, non-negative rows max(0, y),
    each second-order block onto the cone (kept, zero, or ((y0 + |y1|) / 2) (1, y1 / |y1|))."""
    out = np.array(y, dtype=float)
    o = 0
    for kind, d in cones:
        block = out[o:o + d]
        if kind == NONNEG_CONE:
            np.maximum(block, 0.0, out=block)
        elif kind == SOC_CONE:
            head, tail = block[0], block[1:]
            norm = float(np.linalg.norm(tail))
            if norm <= head:
                pass
            elif norm <= -head:
                block[:] = 0.0
            else:
                half = 0.5 * (head + norm)
                block[0] = half
                block[1:] = tail * (half / norm)
            # the closed form rounds: shrink the tail until |y1| <= y0 holds in floating point
            while float(np.linalg.norm(block[1:])) > block[0]:
                block[1:] *= 1.0 - 4.0 * _U * d
        o += d
    return out


def lower_bound(conic: _Conic, y: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[float, FloatArray]:
    """(LB, r): the bound -b'y + sum_j min(r_j lo_j, r_j hi_j) of a y in K* (r = A'y + q), less a bound on
    its floating-point rounding, so LB <= min {q'z : A z + s = b, s in K, lo <= z <= hi} holds as computed."""
    aty, size = conic.at_y(y)
    r = aty + conic.q
    width = max(int(np.diff(conic.indptr).max(initial=0)), 1) + 2
    r_err = 2.0 * width * _U * (size + np.abs(conic.q))  # |computed r - exact r| (Higham's gamma_n)
    by = conic.b * y
    box = np.minimum(r * lo, r * hi) - r_err * np.maximum(np.abs(lo), np.abs(hi))
    value = -float(by.sum()) + float(box.sum())
    terms = float(np.abs(by).sum() + np.abs(box).sum())
    return value - 2.0 * (conic.m + conic.n + 2) * _U * terms, r


_SPLIT = 134217729.0  # 2^27 + 1: Dekker's splitting constant for float64


def _two_product(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(p, e) with p + e == a * b exactly (Dekker's TwoProduct), elementwise; exact unless a product
    under- or overflows (|a b| below 1e-290 or above 1e290; :func:`exact_lower_bound` allows for the first)."""
    p = a * b
    ca, cb = _SPLIT * a, _SPLIT * b
    ah, bh = ca - (ca - a), cb - (cb - b)
    al, bl = a - ah, b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def exact_lower_bound(conic: _Conic, y: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """:func:`lower_bound`'s bound with the sums done exactly: every product split error-free
    (:func:`_two_product`) and every sum correctly rounded (math.fsum), so the allowance shrinks to the
    rounding of r itself (u |r_j| max(|lo_j|, |hi_j|) a column) and of the result.  Near the load limit
    the multipliers reach ~1e8 and lower_bound's worst-case allowance (gamma_n times the terms' sizes)
    costs more than the 1e-6 the plan must be proven within; this one does not."""
    rows = conic.rows()
    p, e = _two_product(conic.data, y[rows])
    order = np.argsort(conic.indices, kind="stable")
    cols = conic.indices[order]
    bounds = np.searchsorted(cols, np.arange(conic.n + 1))
    pe = np.stack([p[order], e[order]], axis=1)
    r = np.array([math.fsum([float(conic.q[j]), *pe[bounds[j]:bounds[j + 1]].ravel().tolist()])
                  for j in range(conic.n)])
    terms: list[float] = []
    for values in _two_product(-conic.b, y):
        terms += values.tolist()
    lo_p, lo_e = _two_product(r, lo)
    hi_p, hi_e = _two_product(r, hi)
    pick_lo = (lo_p + lo_e) <= (hi_p + hi_e)
    terms += np.where(pick_lo, lo_p, hi_p).tolist() + np.where(pick_lo, lo_e, hi_e).tolist()
    value = math.fsum(terms)
    allowance = float(_U * (np.abs(r) * np.maximum(np.abs(lo), np.abs(hi))).sum())  # r's own rounding
    allowance += 2.0 * _U * abs(value) + 1e-290 * (len(terms) + len(p))  # the result's; underflowed products
    return value - allowance * (1.0 + 8.0 * _U * (conic.n + 2))  # (the allowance's own sum, rounded up)


def complete(program: ConicProgram, c: FloatArray) -> FloatArray:
    """The tightest point z of the cone program at a contact vector c (N, N*m): every auxiliary column
    at its least value (s = |m / K'|, c delta = the slip cone's slack, u = beta c / (c delta),
    e = |f_n - F_nom|, t = max of the epigraph rows)."""
    lay = program.layout
    z = np.zeros(program.n)
    x = np.asarray(c, dtype=float) / lay.scale
    z[: lay.n_vars] = x
    f_n = x[lay.fn_index]
    load = np.hypot(x[lay.ft_index[:, 0]], x[lay.ft_index[:, 1]])
    s = np.where(lay.soft, np.abs(x[lay.m_index]), 0.0)
    has_s = program.i_s >= 0
    z[program.i_s[has_s]] = s[has_s]
    slack = lay.mu * f_n - lay.mu * s - load
    z[program.i_delta] = slack
    u = np.zeros(lay.k)
    has_u = program.i_u >= 0
    c_delta = lay.slack_over_distance()
    with np.errstate(divide="ignore", invalid="ignore"):
        u[has_u] = lay.beta[has_u] * c_delta[has_u] / slack[has_u]
    z[program.i_u[has_u]] = u[has_u]
    err = np.abs(f_n - lay.f_nom)
    has_e = program.i_e >= 0
    z[program.i_e[has_e]] = err[has_e]
    if program.i_t >= 0:
        eps = np.where(lay.active, lay.alpha * err, 0.0) + u
        counted = lay.active | has_u
        z[program.i_t] = float(eps[counted].max()) if counted.any() else 0.0
    return z


def box_bounds(program: ConicProgram, value: float, *, forces_only: bool = False) -> tuple[FloatArray, FloatArray]:
    """(lo, hi) per column: bounds every feasible point with q'z <= ``value`` satisfies, from the model alone.

    f_min <= f_n <= F_crush; |f_t| <= mu f_n (the slip cone, c delta >= 0); |m / K'| <= s <= f_n;
    floor c <= c delta <= mu F_crush; 0 <= u, t <= value (every u_i enters a row t >= ... + u_i, or
    the sum objective); 0 <= e_i <= value / alpha_i.  ``forces_only``: the columns of the epigraph
    (u, e, t) get (0, 0): a Farkas certificate over the force rows leaves them out.
    """
    lay = program.layout
    lo, hi = np.zeros(program.n), np.zeros(program.n)
    fc = lay.f_crush
    o = lay.offsets
    for j in (0, 1):
        lo[o + j], hi[o + j] = -lay.mu * fc, lay.mu * fc
    lo[o + 2], hi[o + 2] = lay.f_min, fc
    soft = lay.soft
    lo[o[soft] + 3], hi[o[soft] + 3] = -fc[soft], fc[soft]
    has_s = program.i_s >= 0
    hi[program.i_s[has_s]] = fc[has_s]
    c_delta = lay.slack_over_distance()
    lo[program.i_delta], hi[program.i_delta] = lay.floor * c_delta, lay.mu * fc
    if not forces_only:
        top = max(float(value), 0.0)
        has_u = program.i_u >= 0
        hi[program.i_u[has_u]] = top
        has_e = program.i_e >= 0
        hi[program.i_e[has_e]] = top / lay.alpha[has_e]
        if program.i_t >= 0:
            hi[program.i_t] = top
    return lo, hi


#: angles (rad) of the rays of K* beside a cone's normal that :func:`dual_from_plan` offers
RAY_ANGLES = (0.0, *(sign * 10.0**e for e in range(-7, 0) for sign in (-1.0, 1.0)))
#: rays of K* around the circle offered for every cone (a cone at or near its apex)
CIRCLE_RAYS = 8
#: added to each column's box width in dual_from_plan's weights (a fixed column still counts a little)
WIDTH_PAD = 1e-12


def candidate_rays(conic: _Conic, s: FloatArray) -> list[tuple[int, FloatArray]]:
    """The generators dual_from_plan combines: (first row, direction) of each free row (both signs),
    each non-negative row, and per cone CIRCLE_RAYS rays (1, cos, sin) around the circle plus rays at
    RAY_ANGLES from its normal (1, -s1 / |s1|) at the slack ``s``."""
    out: list[tuple[int, FloatArray]] = []
    o = 0
    for kind, d in conic.cones:
        if kind == ZERO_CONE:
            for r in range(o, o + d):
                out += [(r, np.array([1.0])), (r, np.array([-1.0]))]
        elif kind == NONNEG_CONE:
            out += [(r, np.array([1.0])) for r in range(o, o + d)]
        else:
            angles = [2.0 * math.pi * i / CIRCLE_RAYS for i in range(CIRCLE_RAYS)]
            if s[o + 1] != 0.0 or s[o + 2] != 0.0:
                theta = math.atan2(-s[o + 2], -s[o + 1])
                angles += [theta + a for a in RAY_ANGLES]
            out += [(o, np.array([1.0, math.cos(t), math.sin(t)])) for t in angles]
        o += d
    return out


def dual_from_plan(conic: _Conic, z: FloatArray, width: FloatArray) -> FloatArray:
    """A dual point y in K* for the plan's completion z: the one non-negative combination of
    :func:`candidate_rays` that minimises what the bound loses,

        || (A'y + q) * width ||^2 + (s'y)^2,   s = b - A z,

    (the residual costs |r_j| width_j in the bound, and s'y is the gap's complementarity part), by
    one non-negative least-squares solve (scipy's Lawson-Hanson).  At an optimal plan the binding
    constraints carry a dual point and the loss is ~0; the rays beside each cone's normal let the
    optimum's normals differ a little from the plan's (a tie-break plan lies ~1e-9 off the pure
    optimum), inside K* by O(angle^2).
    """
    a = conic.dense()
    s = conic.b - a @ z
    rays = candidate_rays(conic, s)
    mat = np.stack([a[r:r + len(d)].T @ d for r, d in rays], axis=1) * width[:, None]
    comp = np.maximum([s[r:r + len(d)] @ d for r, d in rays], 0.0)
    mat = np.vstack([mat, comp[None, :]])
    rhs = np.concatenate([-conic.q * width, [0.0]])
    norms = np.linalg.norm(mat, axis=0)
    norms[norms == 0] = 1.0
    lam, _ = nnls(mat / norms, rhs, maxiter=50 * mat.shape[1])
    y = np.zeros(conic.m)
    for (r, d), value in zip(rays, lam / norms, strict=True):
        y[r:r + len(d)] += value * d
    return project_dual(y, conic.cones)


@dataclass(frozen=True)
class Certificate:
    """graspopt's proof that a plan's objective ``value`` is within ``gap`` of the optimum.

    ``lower_bound`` <= the optimum of the cone program <= ``value`` (the plan's own true
    objective: max eps for "minmax", in its units).  ``proven`` is True when
    value - lower_bound <= CERTIFY_RTOL |value| + CERTIFY_ATOL.  :meth:`check` recomputes the bound
    from the stored numbers (A, b, q, the cones, the box, y).
    """

    value: float
    lower_bound: float
    y: FloatArray = field(repr=False)
    lo: FloatArray = field(repr=False)
    hi: FloatArray = field(repr=False)
    conic: _Conic = field(repr=False)
    #: the plan's completion (:func:`complete`), from which ``value`` and ``resolution`` are recomputed
    z: FloatArray | None = field(default=None, repr=False)

    @cached_property
    def resolution(self) -> float:
        """:func:`value_resolution` of the plan: how finely its value is known in double precision."""
        return 0.0 if self.z is None else value_resolution(self.conic, self.z)

    @property
    def gap(self) -> float:
        """value - lower_bound (>= 0 up to rounding), the objective's units."""
        return self.value - self.lower_bound

    @property
    def relative_gap(self) -> float:
        return self.gap / max(abs(self.value), CERTIFY_ATOL / CERTIFY_RTOL)

    @property
    def proven(self) -> bool:
        """The gap within CERTIFY_RTOL |value| + CERTIFY_ATOL + :attr:`resolution` on both sides: a plan more
        than that below its own lower bound is outside the program (feasible only to looser tolerances) and
        proves nothing."""
        return math.isfinite(self.lower_bound) and _within(abs(self.gap) - self.resolution, self.value)

    def check(self) -> bool:
        """Recompute the bound from the stored numbers: y in K*, the box holds ``value``'s level set,
        LB as stored; True when all hold and the gap is within tolerance."""
        y = self.y
        if not (np.isfinite(y).all() and np.array_equal(project_dual(y, self.conic.cones), y)):
            return False
        lo, hi = self.lo, self.hi
        if not (lo <= hi).all():
            return False
        # the stored bound is no more than what the exact sums prove from the stored numbers (it is either
        # theirs or the compiled kernel's worst-case one, lower_bound's, which never exceeds them); the value
        # is the plan's completion's
        if self.z is not None and float(self.conic.q @ self.z) != self.value:
            return False
        return bool(self.lower_bound <= exact_lower_bound(self.conic, y, lo, hi)) and self.proven

    def as_dict(self) -> dict[str, object]:
        return {"value": self.value, "lower_bound": self.lower_bound, "gap": self.gap,
                "relative_gap": self.relative_gap, "resolution": self.resolution, "proven": self.proven}


def conic_of(program: ConicProgram, data: FloatArray, b: FloatArray) -> _Conic:
    """The certificate's copy of one filled program (its A values ``data`` and ``b``), q of the pure problem."""
    lay = program.layout
    scale = float(lay.f_crush.sum()) if program.objective == "min_normal" else eps_scale_of(lay)
    return _Conic(program.indptr, program.indices, np.array(data, dtype=float), np.array(b, dtype=float),
                  program.q.copy(), program.cones, _slip_terms(program),
                  {"minmax": "max", "sum": "sum"}.get(program.objective, "none"), scale)


@lru_cache(maxsize=64)
def _slip_cone_rows(cones: tuple[tuple[str, int], ...]) -> IntArray:
    """The first row of every second-order cone, in order (the slip cones come first, one a contact)."""
    rows, o = [], 0
    for kind, d in cones:
        if kind == SOC_CONE:
            rows.append(o)
        o += d
    return np.array(rows, dtype=np.int64)


def _slip_terms(program: ConicProgram) -> IntArray:
    """(u column, c delta column, slip cone's first row) of each contact with a slip term."""
    heads = _slip_cone_rows(program.cones)[: program.layout.k]
    has_u = program.i_u >= 0
    return np.stack([program.i_u[has_u], program.i_delta[has_u], heads[has_u]], axis=1).astype(np.int64)


def value_resolution(conic: _Conic, z: FloatArray) -> float:
    """How finely double precision resolves the plan's value at its completion z, objective units.

    A slip term u = beta c / (c delta) divides by the slip cone's slack c delta = mu f_n - mu s - |f_t|,
    a difference of forces of the order of the cone row's terms: it is known to ~4u (the sum of
    |A_rj z_j| over that row), and u to u times that over c delta.  Near the load limit (slacks of
    1e-10 N beside forces of newtons) this exceeds 1e-6 of the value: no plan computed in double
    precision can be proven closer.  "max" takes the largest over the contacts, "sum" the sum.

    Plus FORCE_RTOL times the objective's a-priori size (``conic.objective_scale``): a plan's forces come
    out of an equilibrium projection known to ~1e-12 of themselves, which alpha |f_n - F_nom| carries
    into the value (1.3e-8 at alpha = 100 / N with forces of 900 N: far above CERTIFY_ATOL, far below any
    sensor).
    """
    terms = conic.slip_terms
    base = FORCE_RTOL * conic.objective_scale
    if conic.combine == "none" or not len(terms):
        return base
    rows = conic.rows()
    size = np.bincount(rows, weights=np.abs(conic.data * z[conic.indices]), minlength=conic.m)
    u, slack = z[terms[:, 0]], z[terms[:, 1]]
    with np.errstate(divide="ignore", invalid="ignore"):
        each = np.where(slack > 0, np.abs(u) * 4.0 * _U * size[terms[:, 2]] / slack, math.inf)
    return base + float(each.max() if conic.combine == "max" else each.sum())


def _balanced_at(program: ConicProgram, data: FloatArray, z: FloatArray) -> FloatArray:
    """A's values with each rotated cone balanced at the plan (b u = c delta / b there:
    ConicProgram.balance_at): the same feasible set, rows of the plan's own size.  With the default
    balance a slip term of 1e5 (beta at the top of its range) made the cone's rows ~7e7 where their
    difference is ~1e2, and the products s_i y_i of 3e16 cancelled to rounding noise of ~70."""
    if not len(program.bal_contacts) or not np.isfinite(z).all():
        return data
    out = np.array(data, dtype=float)
    program.set_balance(out, program.balance_at(z))
    return out


def _plan_and_box(program: ConicProgram, data: FloatArray, b: FloatArray,
                  c: FloatArray) -> tuple[_Conic, FloatArray, float, FloatArray, FloatArray]:
    """(conic, z, V, lo, hi) of :func:`optimality_certificate`: the program's copy, the plan's completion,
    its value and the box of the level V (1 + CERTIFY_RTOL) + CERTIFY_ATOL."""
    z = complete(program, c)
    conic = conic_of(program, _balanced_at(program, data, z), b)
    value = float(conic.q @ z)
    top = value * (1.0 + CERTIFY_RTOL) + CERTIFY_ATOL
    lo, hi = box_bounds(program, top if math.isfinite(top) else 0.0)
    return conic, z, value, lo, hi


@lru_cache(maxsize=64)
def _cone_arrays(cones: tuple[tuple[str, int], ...]) -> tuple[IntArray, IntArray, IntArray, bool]:
    """(kinds as CONE_CODES, first rows, sizes, whether the compiled path takes them: every
    second-order cone 3-D) of a program's cones."""
    kinds = np.array([CONE_CODES[kind] for kind, _ in cones], dtype=np.int64)
    dims = np.array([d for _, d in cones], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(dims)[:-1]]).astype(np.int64)
    return kinds, starts, dims, all(d == 3 for kind, d in cones if kind == SOC_CONE)


_RAY_ANGLES = np.array(RAY_ANGLES)


def _compiled_dual(conic: _Conic, z: FloatArray, lo: FloatArray, hi: FloatArray,
                   start: FloatArray | None) -> tuple[FloatArray, float]:
    """(y, LB): ``start`` projected onto K* or (None) dual_from_plan's point, and lower_bound's bound of it,
    computed by the compiled kernels (:mod:`graspopt._certificate_kernels`); the reference functions
    where the kernels do not take the cones."""
    kinds, starts, dims, compiled = _cone_arrays(conic.cones)
    if not compiled:
        point = project_dual(start, conic.cones) if start is not None else dual_from_plan(conic, z, hi - lo + WIDTH_PAD)
        return point, lower_bound(conic, point, lo, hi)[0]
    if start is not None:
        point = np.array(start, dtype=float)
        project_dual_compiled(kinds, starts, dims, point)
        return point, lower_bound_compiled(conic.indptr, conic.indices, conic.data, conic.b, conic.q, lo, hi, point)
    point = np.empty(conic.m)
    bound = certify_compiled(conic.indptr, conic.indices, conic.data, conic.b, conic.q, kinds, starts, dims,
                             z, lo, hi, WIDTH_PAD, _RAY_ANGLES, CIRCLE_RAYS, point)
    return point, bound


def optimality_certificate(program: ConicProgram, data: FloatArray, b: FloatArray, c: FloatArray,
                           y: FloatArray | None = None) -> Certificate:
    """The certificate of a plan (contact vector ``c``, N, N*m) of the program filled with ``data`` and ``b``.

    The plan's value V is q'z at its completion (:func:`complete`: the true max eps for "minmax").  The
    box is that of the level V (1 + CERTIFY_RTOL) + CERTIFY_ATOL (the optimum lies in it whenever the
    plan is feasible to within the certificate's own tolerance); the dual point is ``y`` (a solver's, of
    shape (m,); a non-finite one is passed over) or, when that does not prove the plan,
    :func:`dual_from_plan`'s.  The better bound is kept.  Computed by the compiled kernels
    (:mod:`graspopt._certificate_kernels`), which compute what the reference functions do.
    """
    conic, z, value, lo, hi = _plan_and_box(program, data, b, c)
    if not (np.isfinite(z).all() and math.isfinite(value)):
        return Certificate(value, -math.inf, np.zeros(conic.m), lo, hi, conic, z)
    if y is not None:
        y = np.asarray(y, dtype=float)
        if y.shape != (conic.m,):
            raise ValueError(f"y: shape {y.shape} must be the program's ({conic.m},): one multiplier a row")
    best: Certificate | None = None
    for start in ([y] if y is not None and np.isfinite(y).all() else []) + [None]:
        point, bound = _compiled_dual(conic, z, lo, hi, start)
        cert = Certificate(value, bound, point, lo, hi, conic, z)
        if not cert.proven and np.isfinite(point).all():
            # the worst-case rounding allowance may be what is missing (multipliers of ~1e8 near the load
            # limit): the same point's bound with exact sums
            cert = Certificate(value, max(bound, exact_lower_bound(conic, point, lo, hi)), point, lo, hi, conic, z)
        if best is None or cert.lower_bound > best.lower_bound:
            best = cert
        if cert.proven:
            break
    assert best is not None
    return best


def force_rows(program: ConicProgram) -> NDArray[np.bool_]:
    """The rows a plan's forces must meet (equilibrium, force limits, slip cones and their floors, the
    torsion bounds, torque limits): every row that touches no column of the objective's epigraph (u, e,
    t), whole cones only.  Without the epigraph every column has a bound in the model (box_bounds)."""
    epigraph = np.zeros(program.n, dtype=bool)
    for cols in (program.i_u, program.i_e):
        epigraph[cols[cols >= 0]] = True
    if program.i_t >= 0:
        epigraph[program.i_t] = True
    touches = np.array([epigraph[program.indices[program.indptr[r]:program.indptr[r + 1]]].any()
                        for r in range(program.m)], dtype=bool)
    out = ~touches
    o = 0
    for _kind, d in program.cones:
        if _kind == SOC_CONE and touches[o:o + d].any():
            out[o:o + d] = False
        o += d
    return out


@dataclass(frozen=True)
class FarkasCertificate:
    """graspopt's proof that no plan exists: y in K*, zero outside the force rows, with

        margin = sum_j min(r_j lo_j, r_j hi_j) - b'y > 0,   r = A'y,

    over the box the model alone implies (rounding subtracted).  Any z meeting the force rows has
    0 <= y's = b'y - r'z < 0, a contradiction.  ``reasons`` name the rows that carry y (its
    largest components first): "f_crush of contact 1", "slip limit of contact 0" (its cone, floor or torsion
    bound), "torque limit of joint 3 (+)".
    """

    margin: float
    reasons: tuple[str, ...]
    y: FloatArray = field(repr=False)
    lo: FloatArray = field(repr=False)
    hi: FloatArray = field(repr=False)
    conic: _Conic = field(repr=False)

    @property
    def proven(self) -> bool:
        return math.isfinite(self.margin) and self.margin > 0.0

    def check(self) -> bool:
        """Recompute the margin from the stored numbers; True when y is in K* and the margin is as stored and > 0."""
        y = self.y
        if not (np.isfinite(y).all() and np.array_equal(project_dual(y, self.conic.cones), y)):
            return False
        return bool((self.lo <= self.hi).all()) and _farkas_margin(self.conic, y, self.lo, self.hi) == self.margin \
            and self.proven

    def as_dict(self) -> dict[str, object]:
        return {"margin": self.margin, "proven": self.proven, "reasons": list(self.reasons)}


def _farkas_margin(conic: _Conic, y: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """min over the box of (A'y)'z - b'y, less its rounding: lower_bound of the program with q = 0."""
    zero_q = dataclasses.replace(conic, q=np.zeros(conic.n))
    return lower_bound(zero_q, y, lo, hi)[0]


def _farkas_from_clarabel(conic: _Conic, rows: NDArray[np.bool_]) -> FloatArray | None:
    """A Farkas point without a solver's: Clarabel on the force rows alone with no objective, whose
    dual z is its certificate of primal infeasibility (None when it reports anything else)."""
    import clarabel  # (only on this rare path)
    import scipy.sparse as sp

    keep = np.flatnonzero(rows)
    a = sp.csr_matrix((conic.data, conic.indices, conic.indptr), shape=(conic.m, conic.n))[keep].tocsc()
    cones: list[object] = []
    o = 0
    for kind, d in conic.cones:
        n_in = int(rows[o:o + d].sum())
        if n_in:
            cones.append({ZERO_CONE: clarabel.ZeroConeT, NONNEG_CONE: clarabel.NonnegativeConeT,
                          SOC_CONE: clarabel.SecondOrderConeT}[kind](n_in))
        o += d
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    try:
        sol = clarabel.DefaultSolver(sp.csc_matrix((conic.n, conic.n)), np.zeros(conic.n), a, conic.b[keep],
                                     cones, settings).solve()
    except Exception:  # noqa: BLE001 - no certificate is an answer too
        return None
    if str(sol.status) not in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return None
    y = np.zeros(conic.m)
    y[keep] = np.asarray(sol.z, dtype=float)
    return y


def farkas_certificate(program: ConicProgram, data: FloatArray, b: FloatArray,
                       y: FloatArray | None = None) -> FarkasCertificate:
    """The certificate that the program filled with ``data`` and ``b`` has no plan: from a solver's Farkas
    point ``y`` (its rows outside the force rows dropped) or, when that proves nothing, from the force
    rows alone solved by Clarabel (:func:`_farkas_from_clarabel`); the larger margin is kept."""
    conic = conic_of(program, data, b)
    rows = force_rows(program)
    lo, hi = box_bounds(program, 0.0, forces_only=True)
    best: FarkasCertificate | None = None
    for start in ([y] if y is not None else []) + [None]:
        raw = start if start is not None else _farkas_from_clarabel(conic, rows)
        if raw is None or raw.shape != (conic.m,) or not np.isfinite(raw).all():
            continue
        point = project_dual(np.where(rows, raw, 0.0), conic.cones)
        margin = _farkas_margin(conic, point, lo, hi)
        cert = FarkasCertificate(margin, _carriers(program, point), point, lo, hi, conic)
        if best is None or cert.margin > best.margin:
            best = cert
        if cert.proven:
            break
    if best is None:
        return FarkasCertificate(-math.inf, (), np.zeros(conic.m), lo, hi, conic)
    return best


def _carriers(program: ConicProgram, y: FloatArray, share: float = 1e-3) -> tuple[str, ...]:
    """The labels of the rows (other than equilibrium) whose |y_r| is at least ``share`` of the largest,
    largest first, each label once."""
    size = np.abs(y)
    top = float(size.max(initial=0.0))
    out: list[str] = []
    for r in np.argsort(-size, kind="stable"):
        if size[r] < share * top or top == 0.0:
            break
        label = program.row_labels[r].split(" (f_t")[0] if program.row_labels else f"row {r}"
        for part in ("slip-distance floor of", "slip cone of", "torsion bound of"):  # one limit surface
            label = label.replace(part, "slip limit of")
        if not label.startswith("equilibrium") and label not in out:
            out.append(label)
    return tuple(out)


def level_boxes(program: ConicProgram, values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(lo, hi), each (B, n): :func:`box_bounds` of the level V (1 + CERTIFY_RTOL) + CERTIFY_ATOL for each of
    B plan values V (a non-finite value: the level 0), from one pair of box_bounds calls."""
    lo0, hi0 = box_bounds(program, 0.0)
    per_unit = box_bounds(program, 1.0)[1] - hi0  # the columns whose upper bound is the level (u, e, t)
    top = np.where(np.isfinite(values), values * (1.0 + CERTIFY_RTOL) + CERTIFY_ATOL, 0.0)
    return np.repeat(lo0[None], len(values), axis=0), hi0[None] + top[:, None] * per_unit[None]


class Certifier:
    """The certificates of one contact layout's plans, tick after tick: its own copy of the cone program
    (:func:`graspopt.problem.build_program`), refilled with each tick's grip transform, wrench and torque
    map, so that a certificate never depends on what a solver did to its own copy."""

    def __init__(self, program: ConicProgram) -> None:
        self.program = program
        self._data = program.data.copy()
        self._b = program.b.copy()

    def fill(self, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None = None,
             limits: FloatArray | None = None) -> None:
        """This tick's numbers (:meth:`graspopt.problem.ConicProgram.fill`)."""
        self.program.fill(self._data, self._b, Gs, w, Ts, limits)

    def optimal(self, c: FloatArray, y: FloatArray | None = None) -> Certificate:
        """:func:`optimality_certificate` of the plan ``c`` on the last filled numbers."""
        return optimality_certificate(self.program, self._data, self._b, c, y)

    def lower_bounds(self, Gs: FloatArray, w: FloatArray, c: FloatArray
                     ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(lower bounds, plan values, their resolutions; each (B,)) of B plans of this layout at once
        (no torque rows; :func:`value_resolution`): grip
        transforms ``Gs`` (B, 6, n_vars), wrenches ``w`` (B, 6), contact vectors ``c`` (B, n_vars); the
        compiled certificate of each, in parallel, and the exact-sum bound of the same point where that
        does not prove a plan (:func:`optimality_certificate`'s rule, without keeping the certificates)."""
        program = self.program
        B = len(c)
        data = np.repeat(program.data[None], B, axis=0)
        data[:, program.g_pos] = Gs[:, program.g_src[0], program.g_src[1]]
        b = np.repeat(program.b[None], B, axis=0)
        b[:, :6] = -w
        z = np.array([complete(program, row) for row in c]) if B else np.zeros((0, program.n))
        for row in range(B):  # each plan's rotated cones balanced at the plan (_balanced_at)
            data[row] = _balanced_at(program, data[row], z[row])
        values = z @ program.q
        lo, hi = level_boxes(program, values)
        bounds = np.full(B, -math.inf)
        kinds, starts, dims, compiled = _cone_arrays(program.cones)
        good = np.isfinite(z).all(axis=1) & np.isfinite(values)
        rows = np.flatnonzero(good)
        y = np.zeros((len(rows), program.m))
        if compiled and len(rows):
            out = np.empty(len(rows))
            certify_many_compiled(program.indptr, program.indices, data[rows], b[rows], program.q, kinds, starts,
                                  dims, z[rows], lo[rows], hi[rows], WIDTH_PAD, _RAY_ANGLES, CIRCLE_RAYS, y, out)
            bounds[rows] = out
        resolution = np.full(B, math.inf)
        for i, p in enumerate(rows):
            conic = conic_of(program, data[p], b[p])
            resolution[p] = value_resolution(conic, z[p])
            if compiled and _within(abs(values[p] - bounds[p]) - resolution[p], values[p]):
                continue
            point = y[i] if compiled else dual_from_plan(conic, z[p], hi[p] - lo[p] + WIDTH_PAD)
            bounds[p] = max(bounds[p], exact_lower_bound(conic, point, lo[p], hi[p]))
        return bounds, values, resolution

    def infeasible(self, y: FloatArray | None = None) -> FarkasCertificate:
        """:func:`farkas_certificate` on the last filled numbers."""
        return farkas_certificate(self.program, self._data, self._b, y)
