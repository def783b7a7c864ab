"""The grasp-force cone program, described once (no cvxpy): every solver reads it from here.

A contact layout (the contacts' models and parameters, the objective, the number
of joint-torque rows) becomes the canonical conic program

    minimise 1/2 z'Pz + q'z   s.t.  A z + s = b,  s in K

with z = [x, delta, s, u, (t | e)]:

* x, the scaled local contact vector (c = scale * x; per contact f_t1, f_t2, f_n
  and, soft, m / K', :func:`torsion_scale`);
* delta_i, a lower bound on contact i's distance from slip (eq. 10 / eq. 2):
  K' ||f_t|| <= K' mu f_n - mu |m| - N delta (eq. 9 moved inwards by delta); the
  program's column holds c_i delta_i (c = N / K' soft, sqrt(mu^2 + 1) point,
  :meth:`Layout.slack_over_distance`), the cone's slack in force units, so that
  every column of a contact has entries of order one (c ~ mu / K' ~ 100 for soft
  contacts: unscaled, it cost the native solver its last digits near slip);
* s_i >= |m_i / K'| (soft contacts), so one 3-D cone carries both signs of m;
* u_i >= beta_i / delta_i (active contacts with beta > 0): the rotated cone
  u delta >= beta, written balanced as ||(2 sqrt(beta), b u - delta / b)|| <= b u + delta / b;
* ``"minmax"``: t >= eps_i = alpha_i |f_n - F_nom| + u_i (two linear rows per active contact;
  a passive contact with beta > 0 keeps its slip term alone, t >= u_i);
  ``"sum"``: e_i >= |f_n - F_nom|, objective sum alpha e + u; ``"min_normal"``: sum f_n.

The cones, in row order: 6 equality rows (G S x = -w), the non-negative rows
(delta >= floor, f_min <= f_n <= F_crush, |m / K'| <= s, t >= 0, the epigraph
rows, +/- T S x <= tau_max), then one 3-D second-order cone per contact (slip)
and one per rotated cone.  Each tick changes only the numbers of the grip
transform (and torque map) block of A and the wrench (and torque limits) in b,
at positions fixed here.

Every column belongs to one contact except t (a *block* structure: each contact's
variables meet only their own cones and the coupling rows), which the native
solver exploits (:mod:`graspopt.solvers.ipm`).

The per-contact constants of the formulation (the slip-distance floor, the
variable scale, the nominal plan of the tie-break) live with the contact arrays
in :mod:`graspopt.layout` (re-exported here); the tie-break's weight lives here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from graspopt._linalg import same_bits
from graspopt.grasp import Grasp
from graspopt.layout import MARGIN_FLOOR, Layout, distance_floor, nominal_plan, torsion_scale
from graspopt.status import OBJECTIVES

__all__ = [
    "MARGIN_FLOOR", "OBJECTIVES", "STAGE2_ACCEPT", "STAGE2_ATOL", "TIE_BREAK_WEIGHT", "ConicProgram", "Layout",
    "build_program",    "TieBreakScale", "distance_floor", "meets_bound",
    "eps_scale", "eps_scale_of", "nominal_plan", "tie_break_terms", "tie_break_weight", "torsion_scale",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The one-solve tie-break t + w_tb R(x) uses w_tb = this times the size of eps
#: (docs/decisions.md, "Tie-break weight").
TIE_BREAK_WEIGHT = 5e-5


#: Absolute slack of a plan's max eps over its bound t (the second stage's level, the checks).
STAGE2_ATOL = 1e-9
#: A plan is accepted as optimal only if its true max eps is within this (relative) of its bound t.
STAGE2_ACCEPT = 1e-6


def meets_bound(eps: float, t: float) -> bool:
    """True when a plan's true max eps (eq. 3 evaluated) is within STAGE2_ACCEPT of the bound t."""
    return eps <= t * (1.0 + STAGE2_ACCEPT) + 2.0 * STAGE2_ATOL


def eps_scale(grasp: Grasp) -> float:
    """An a-priori size of eps: max over active contacts of alpha F_ref + beta slip_norm / (mu F_ref).

    F_ref = F_nom (F_crush where F_nom = 0); 1.0 when no active contact has a weight.
    For a point contact the second term is eq. 2's eps_s at (F_ref, no load); for a
    soft contact it is K' times eq. 10's.  The tie-break weight starts from it and is
    re-scaled by the optimum itself where the two differ (docs/theory.md).
    """
    return eps_scale_of(Layout.from_grasp(grasp))


def eps_scale_of(layout: Layout) -> float:
    """:func:`eps_scale` of a layout's contacts."""
    f_ref = np.where(layout.f_nom > 0, layout.f_nom, layout.f_crush)
    sizes = (layout.alpha * f_ref + layout.beta * layout.slip_norm / (layout.mu * f_ref))[layout.active]
    scale = float(sizes.max()) if sizes.size else 0.0
    return scale if scale > 0 else 1.0


def tie_break_weight(grasp: Grasp) -> float:
    """The tie-break weight before calibration (TieBreakScale.fallback): TIE_BREAK_WEIGHT * eps_scale."""
    return TIE_BREAK_WEIGHT * eps_scale(grasp)


#: cone kinds of ConicProgram.cones
ZERO_CONE, NONNEG_CONE, SOC_CONE = "zero", "nonneg", "soc"


@dataclass(frozen=True)
class ConicProgram:
    """The cone program of one layout: A (CSR, row by row), b, q, P's diagonal, the cones.

    ``data``/``b`` hold the values built in (zeros where a tick writes); use
    :meth:`fill` and :meth:`set_balance` on copies.  ``column_block[j]`` is the
    contact that owns column j (-1: the shared bound t).
    """

    layout: Layout
    objective: str
    n_torque: int
    n: int
    m: int
    indptr: IntArray
    indices: IntArray
    data: FloatArray
    b: FloatArray
    q: FloatArray
    p_diag: FloatArray
    cones: tuple[tuple[str, int], ...]
    column_block: IntArray
    i_delta: IntArray  # columns of c * delta (Layout.slack_over_distance)
    i_s: IntArray  # -1 for point contacts
    i_u: IntArray  # -1 without u
    i_e: IntArray  # "sum": -1 without e
    i_t: int  # "minmax": the bound t; -1 otherwise
    g_pos: IntArray  # data positions of the grip-transform entries
    g_src: tuple[IntArray, IntArray]  # (row, col) in Gs of each
    t_pos: IntArray  # data positions of the torque entries: +T rows then -T rows
    t_src: tuple[IntArray, IntArray]
    t_sign: FloatArray
    t_rows: IntArray  # rows of b holding the torque limits (2 nv)
    bal_pos: IntArray  # rotated cones: data positions (u row0, delta row0, u row2, delta row2)
    bal_contacts: IntArray
    #: what each row says, for people ("equilibrium fx", "f_crush of contact 2", "torque limit of joint 3 (+)")
    row_labels: tuple[str, ...] = ()
    _limits_cache: list[FloatArray] = field(default_factory=list, repr=False, compare=False)

    def fill(self, data: FloatArray, b: FloatArray, Gs: FloatArray, w: FloatArray,
             Ts: FloatArray | None = None, limits: FloatArray | None = None) -> None:
        """Write one tick's numbers: Gs (6, n_vars), the wrench w, and with a hand Ts and the limits.

        A joint without a limit (inf) gets an empty row 0 <= 1, so no solver sees an infinity.
        """
        data[self.g_pos] = Gs[self.g_src]
        b[:6] = -w
        if Ts is not None and limits is not None and len(self.t_pos):
            signs, rows = self._limit_terms(limits)
            data[self.t_pos] = signs * Ts[self.t_src]
            b[self.t_rows] = rows

    def _limit_terms(self, limits: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(the torque entries' signs, 0 for a joint without a limit; b's torque rows) of ``limits``,
        kept for the next tick while the limits stay the same (a hand's usually do)."""
        cached = self._limits_cache
        limits = np.asarray(limits, dtype=float)
        if cached and same_bits(cached[0], limits):
            return cached[1], cached[2]
        finite = np.isfinite(limits)
        terms = (self.t_sign * finite[self.t_src[0]], np.tile(np.where(finite, limits, 1.0), 2))
        cached[:] = [np.array(limits, dtype=float), *terms]
        return terms

    def set_balance(self, data: FloatArray, balance: FloatArray) -> None:
        """Balance the rotated cones: b u and delta / b (per contact b, :meth:`Layout.default_balance`)."""
        if len(self.bal_contacts) == 0:
            return
        bal = balance[self.bal_contacts]
        data[self.bal_pos[:, 0]] = -bal
        data[self.bal_pos[:, 1]] = -1.0 / bal
        data[self.bal_pos[:, 2]] = -bal
        data[self.bal_pos[:, 3]] = 1.0 / bal

    def balance_at(self, z: FloatArray) -> FloatArray:
        """sqrt(delta / u) per contact at a solution z: the balance that makes b u = delta / b there."""
        balance = np.ones(self.layout.k)
        has_u = self.i_u >= 0
        d = np.maximum(z[self.i_delta[has_u]], 1e-15)
        balance[has_u] = np.sqrt(d / np.maximum(z[self.i_u[has_u]], 1e-15))
        return balance

    def cone_of_rows(self) -> IntArray:
        """Index of the cone (in self.cones) of each row."""
        return np.repeat(np.arange(len(self.cones)), [d for _, d in self.cones])


class _Rows:
    """Accumulates the rows of A (CSR) and b."""

    def __init__(self) -> None:
        self.indptr = [0]
        self.indices: list[int] = []
        self.data: list[float] = []
        self.b: list[float] = []
        self.labels: list[str] = []

    def row(self, entries: list[tuple[int, float]], rhs: float, label: str) -> int:
        for col, val in entries:
            self.indices.append(col)
            self.data.append(val)
        self.indptr.append(len(self.indices))
        self.b.append(rhs)
        self.labels.append(label)
        return len(self.b) - 1

    @property
    def next_entry(self) -> int:
        return len(self.data)


def build_program(layout: Layout, objective: str, *, n_torque: int = 0) -> ConicProgram:
    """The cone program of ``layout`` for ``objective`` (see the module notes), its per-tick slots empty.

    P is zero: a backend that adds the tie-break writes weight * R(x) into its own copies
    of ``q`` and P (:func:`tie_break_terms`, the weight from :class:`TieBreakScale`).
    """
    n, k = layout.n_vars, layout.k
    i_delta = n + np.arange(k)
    i_s = -np.ones(k, dtype=np.int64)
    i_s[layout.soft] = n + k + np.arange(int(layout.soft.sum()))
    nz = n + k + int(layout.soft.sum())
    with_u = layout.with_u(objective)
    i_u = -np.ones(k, dtype=np.int64)
    i_u[with_u] = nz + np.arange(int(with_u.sum()))
    nz += int(with_u.sum())
    i_t = -1
    i_e = -np.ones(k, dtype=np.int64)
    if objective == "minmax":
        i_t = nz
        nz += 1
    elif objective == "sum":
        with_e = layout.active & (layout.alpha > 0)
        i_e[with_e] = nz + np.arange(int(with_e.sum()))
        nz += int(with_e.sum())
    q = np.zeros(nz)
    p_diag = np.zeros(nz)
    if objective == "minmax":
        q[i_t] = 1.0
    elif objective == "sum":
        for i in range(k):
            if i_e[i] >= 0:
                q[i_e[i]] = layout.alpha[i]
            if i_u[i] >= 0:
                q[i_u[i]] = 1.0
    else:
        q[layout.fn_index] = 1.0
    column_block = -np.ones(nz, dtype=np.int64)
    for i in range(k):
        j = int(layout.offsets[i])
        column_block[j : j + (4 if layout.soft[i] else 3)] = i
        for extra in (i_delta[i], i_s[i], i_u[i], i_e[i]):
            if extra >= 0:
                column_block[extra] = i

    rows = _Rows()
    g_idx, g_r, g_c = [], [], []
    # equilibrium G S x = -w: dense 6 x dim blocks (rows 0-2 of a moment column stay empty)
    for r in range(6):
        entries: list[tuple[int, float]] = []
        for i in range(k):
            j = int(layout.offsets[i])
            for col in range(j, j + (4 if layout.soft[i] else 3)):
                if r < 3 and col == j + 3:
                    continue
                g_idx.append(rows.next_entry + len(entries))
                g_r.append(r)
                g_c.append(col)
                entries.append((col, 0.0))
        rows.row(entries, 0.0, f"equilibrium {('fx', 'fy', 'fz', 'mx', 'my', 'mz')[r]}")
    cones: list[tuple[str, int]] = [(ZERO_CONE, 6)]
    first_nonneg = len(rows.b)
    fn = layout.fn_index
    c_delta = layout.slack_over_distance()
    for i in range(k):
        rows.row([(int(i_delta[i]), -1.0)], -float(layout.floor[i] * c_delta[i]), f"slip-distance floor of contact {i}")
        rows.row([(int(fn[i]), -1.0)], -float(layout.f_min[i]), f"f_min of contact {i}")
        rows.row([(int(fn[i]), 1.0)], float(layout.f_crush[i]), f"f_crush of contact {i}")
        if layout.soft[i]:  # |m / K'| <= s_i as two linear rows
            j, si = int(layout.offsets[i]), int(i_s[i])
            rows.row([(j + 3, 1.0), (si, -1.0)], 0.0, f"torsion bound of contact {i}")
            rows.row([(j + 3, -1.0), (si, -1.0)], 0.0, f"torsion bound of contact {i}")
    if objective == "minmax":
        rows.row([(i_t, -1.0)], 0.0, "t >= 0")
        for i in range(k):
            if not layout.active[i]:  # a passive contact: its slip term alone, u_i <= t
                if i_u[i] >= 0:
                    rows.row([(int(i_u[i]), 1.0), (i_t, -1.0)], 0.0, f"eps of contact {i}")
                continue
            a = float(layout.alpha[i])
            u = [(int(i_u[i]), 1.0)] if i_u[i] >= 0 else []
            if a > 0:
                rows.row([(int(fn[i]), a), *u, (i_t, -1.0)], a * float(layout.f_nom[i]), f"eps of contact {i}")
                rows.row([(int(fn[i]), -a), *u, (i_t, -1.0)], -a * float(layout.f_nom[i]), f"eps of contact {i}")
            else:
                rows.row([*u, (i_t, -1.0)], 0.0, f"eps of contact {i}")
    elif objective == "sum":
        for i in range(k):
            if i_e[i] >= 0:
                e = int(i_e[i])
                rows.row([(int(fn[i]), 1.0), (e, -1.0)], float(layout.f_nom[i]), f"eps of contact {i}")
                rows.row([(int(fn[i]), -1.0), (e, -1.0)], -float(layout.f_nom[i]), f"eps of contact {i}")
    t_idx, t_r, t_c, t_sign, t_rows = [], [], [], [], []
    for sign in (1.0, -1.0):
        for r in range(n_torque):
            entries = []
            for col in range(n):
                t_idx.append(rows.next_entry + len(entries))
                t_r.append(r)
                t_c.append(col)
                t_sign.append(sign)
                entries.append((col, 0.0))
            t_rows.append(rows.row(entries, 0.0, f"torque limit of joint {r} ({'+' if sign > 0 else '-'})"))
    cones.append((NONNEG_CONE, len(rows.b) - first_nonneg))
    for i in range(k):  # the slip cone: ||f_t|| <= mu f_n - mu s - c delta
        j = int(layout.offsets[i])
        head = [(j + 2, -float(layout.mu[i])), (int(i_delta[i]), 1.0)]
        if layout.soft[i]:
            head.append((int(i_s[i]), float(layout.mu[i])))
        for entries, row in ((head, 0), ([(j, -1.0)], 1), ([(j + 1, -1.0)], 2)):
            rows.row(entries, 0.0, f"slip cone of contact {i}" + ("" if row == 0 else f" (f_t{row})"))
        cones.append((SOC_CONE, 3))
    bal_idx, bal_contacts = [], []
    for i in range(k):  # u delta >= beta, balanced
        if i_u[i] < 0:
            continue
        ui, di = int(i_u[i]), int(i_delta[i])
        e0 = rows.next_entry
        rows.row([(ui, -1.0), (di, -1.0)], 0.0, f"eps of contact {i} (slip term)")
        # u (c delta) >= beta c
        rows.row([], 2.0 * float(np.sqrt(layout.beta[i] * c_delta[i])), f"eps of contact {i} (slip term)")
        rows.row([(ui, -1.0), (di, 1.0)], 0.0, f"eps of contact {i} (slip term)")
        bal_idx.append([e0, e0 + 1, e0 + 2, e0 + 3])
        bal_contacts.append(i)
        cones.append((SOC_CONE, 3))
    ints = np.int64
    program = ConicProgram(
        layout=layout, objective=objective, n_torque=n_torque, n=nz, m=len(rows.b),
        indptr=np.asarray(rows.indptr, dtype=ints), indices=np.asarray(rows.indices, dtype=ints),
        data=np.asarray(rows.data, dtype=float), b=np.asarray(rows.b, dtype=float), q=q, p_diag=p_diag,
        cones=tuple(cones), column_block=column_block, i_delta=i_delta, i_s=i_s, i_u=i_u, i_e=i_e, i_t=i_t,
        g_pos=np.asarray(g_idx, dtype=ints), g_src=(np.asarray(g_r, dtype=ints), np.asarray(g_c, dtype=ints)),
        t_pos=np.asarray(t_idx, dtype=ints), t_src=(np.asarray(t_r, dtype=ints), np.asarray(t_c, dtype=ints)),
        t_sign=np.asarray(t_sign, dtype=float), t_rows=np.asarray(t_rows, dtype=ints),
        bal_pos=np.asarray(bal_idx, dtype=ints).reshape(-1, 4), bal_contacts=np.asarray(bal_contacts, dtype=ints),
        row_labels=tuple(rows.labels),
    )
    program.set_balance(program.data, layout.default_balance())
    return program


class TieBreakScale:
    """The weight w of the tie-break t + w R(x): TIE_BREAK_WEIGHT times the size of eps at the optimum.

    The excess of max eps over the pure min-max optimum grows as (w / t*)^2 (docs/theory.md,
    section 7), so w follows the optimum itself.  A backend's first tick *calibrates* it:
    one solve of the pure min-max problem (w = 0) gives t*, then the tie-break is solved
    with w = TIE_BREAK_WEIGHT t*.  Every later tick uses the last solved bound, which
    changes smoothly with the grasp (plans stay continuous in the wrench); a tick whose t
    is off the reference by more than ``RESCALE`` is solved again at w(t).  (A weight from
    eps_scale alone shifted the optimum by up to 2% where eps* << eps_scale.)
    """

    RESCALE = 2.5

    def __init__(self, layout: Layout) -> None:
        self.reference: float | None = None
        self.fallback = eps_scale_of(layout)  # used only if calibration fails

    @property
    def calibrated(self) -> bool:
        return self.reference is not None

    @property
    def weight(self) -> float:
        return TIE_BREAK_WEIGHT * (self.reference if self.reference is not None else self.fallback)

    def calibrate(self, t: float | None) -> None:
        """Set the reference from a pure min-max solve's bound t (None or bad: eps_scale)."""
        ok = t is not None and t > 0.0 and math.isfinite(t)
        self.reference = float(t) if ok else self.fallback  # type: ignore[arg-type]

    def rescale(self, t: float) -> bool:
        """Record a solved tick's bound t; True when the tick must be solved again (its weight was off)."""
        if not (t > 0.0 and math.isfinite(t)):
            return False
        ref = self.reference if self.reference is not None else self.fallback
        off = not (ref / self.RESCALE <= t <= ref * self.RESCALE)
        self.reference = t
        return off


def tie_break_terms(layout: Layout, weight: float) -> tuple[FloatArray, FloatArray]:
    """(q_x, P diagonal on x) of weight * R(x), R(x) = sum_j (w_j (x_j - nominal_j))^2, up to a constant.

    Computed as weight times the unit terms, the same arithmetic as plan_batch's kernel.
    """
    w2 = layout.weight**2
    return weight * (-2.0 * w2 * layout.nominal), weight * (2.0 * w2)
