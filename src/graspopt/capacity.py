"""The grasp's load capacity along a direction: the paper's robustness as one number, certified.

:func:`load_capacity` answers "how far can this load grow before the grasp fails?":
the largest scale s >= 0 such that the external wrench ``base_wrench + s * direction``
can be held, i.e. some contact forces c satisfy

    G c = -(w0 + s d)                                (equilibrium, docs/theory.md sec. 3)
    c_i inside its limit surface                     (eq. 9 soft / eq. 7 point)
    f_min,i <= f_n,i <= F_crush,i
    |T(q) c| <= tau_max                              (with a hand: joint torque limits)

These are the force rows of graspopt's cone program (:func:`graspopt.problem.build_program`,
objective "min_normal", no slip-distance floor) with one more column, s: maximise s.  The
program is solved *scaled* (Clarabel, directly): each contact's columns divided by the range
the model gives them (mu F_crush for f_t and the slip slack, F_crush for f_n and m / K'), each
row (each cone) by its largest entry, and s by the load unit that makes its column's largest
entry 1; so a grasp with mu = 1e-12 or F_crush = 1e12, or a direction mixing 1 N with 1e-6 N*m,
is as well conditioned as one with mu = 0.5 and F_crush = 10 N.

The answer comes with two proofs (docs/theory.md, section 6):

- a *checked plan* (:class:`PlanCertificate`): contact forces that hold base_wrench +
  capacity * direction strictly inside every limit, so s* >= capacity.  It is found by
  solving the program twice, once exactly and once with every limit INNER_MARGIN inside,
  and taking the combination of the two answers closest to the exact one that passes;
- a *Farkas certificate* (:class:`graspopt.certificate.FarkasCertificate`) that the load
  ``upper_bound`` = capacity (1 + UPPER_RTOL) + UPPER_ATOL * load unit cannot be held, so
  s* < upper_bound; its dual point is the exact program's (the duals of the capacity
  program are a Farkas ray of every load beyond the optimum), checked by
  :class:`graspopt.certificate.Certifier`.

The status is "optimal" only when both hold, else "optimal_inaccurate" with the reason.

Because every F_crush is finite (Contact keeps it within 1e12 N), every contact force is
bounded (|f_t| <= mu f_n, |m| <= K' f_n), so the capacity is finite for every non-zero
direction, with or without a hand: there is no unbounded case.  A direction with a component
that no contact wrench can produce (a rank-deficient grip transform) has capacity 0, limited
by ``"geometry"``.

Which limit binds is read from the dual values of the exact program's rows (the sensitivity
ds/d(limit) of the capacity to each limit), confirmed by the limits' slacks at the plan: see
:class:`BindingLimit`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import load_direction, shown
from graspopt.certificate import Certifier, FarkasCertificate
from graspopt.exceptions import InfeasibleGraspError, SolverError
from graspopt.grasp import Grasp, as_wrench
from graspopt.layout import Layout, outside_force_limits, outside_torque_limits
from graspopt.planner import hand_torque_rows
from graspopt.problem import NONNEG_CONE, SOC_CONE, ZERO_CONE, ConicProgram, build_program
from graspopt.solution import ForcePlan, verdict
from graspopt.solvers.clarabel_conic import STATUS_MAP, clarabel_settings
from graspopt.status import ACCEPTED, INFEASIBLE, INFEASIBLE_INACCURATE, OPTIMAL, OPTIMAL_INACCURATE, SOLVER_ERROR

if TYPE_CHECKING:
    from graspopt.robot import Hand

__all__ = ["BindingLimit", "LoadCapacity", "PlanCertificate", "load_capacity", "parse_direction"]

FloatArray = NDArray[np.float64]
LimitKind = Literal["slip", "crush", "f_min", "torque", "geometry"]

#: Clarabel's tolerances on the scaled capacity program (every column and row of order one, so
#: these are relative to the grasp's own force scale).
CAPACITY_OPTIONS: dict[str, float] = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}

#: The inner program's limits lie this far inside the true ones, relative to each limit's scale
#: (mu F_crush of a slip cone's slack, F_crush of f_n, a joint row's largest entry): far above
#: the solver's tolerance, so its plan is strictly inside every limit even from an "almost solved"
#: answer; the checked plan is the combination of it and the exact answer closest to the latter.
INNER_MARGIN = 1e-6
#: Bisection steps on the weight of the exact answer in the checked plan (the weight to 2^-12).
WEIGHT_STEPS = 12

#: The upper bound proven: upper_bound = capacity (1 + UPPER_RTOL) + UPPER_ATOL * load unit
#: (the load unit: LoadCapacity.load_unit, the load per unit of the scaled program's s).
UPPER_RTOL = 1e-6
UPPER_ATOL = 1e-9

#: A limit is reported as binding when its normalised dual (see BindingLimit.sensitivity)
#: exceeds this fraction of the largest one, and its relative slack is below SLACK_TOL.
DUAL_RTOL = 1e-6
SLACK_TOL = 1e-6
#: When no limit's slack confirms its dual, the limits whose sensitivity exceeds this fraction of the
#: largest are reported (see _binding).
DUAL_ALONE = 1e-3


@dataclass(frozen=True)
class BindingLimit:
    """One limit that stops the load from growing further.

    Attributes
    ----------
    kind : {"slip", "crush", "f_min", "torque", "geometry"}
        ``"slip"``: contact ``contact`` is on its limit surface (eq. 9) or friction cone (eq. 7);
        ``"crush"``: its normal force is at F_crush; ``"f_min"``: at F_min (it would have to pull
        less hard than the sensor threshold, or pull); ``"torque"``: joint ``joint`` is at its
        torque limit; ``"geometry"``: the direction has a component no contact wrench produces.
    contact : int or None
        Index of the contact (contact limits).
    joint : int or None
        Velocity index of the joint (torque limits).
    name : str
        The contact's name (:attr:`graspopt.Contact.name`; ``"contact 2"`` for an unnamed one) or
        the joint's name (``Hand.dof_names``).
    dual : float
        The constraint's dual value at the optimum: d(capacity)/d(limit), per N of relaxation
        for contact limits (slip: per N added to mu f_n - |f_t| ...), per N*m for torque limits,
        in units of the capacity.
    sensitivity : float
        ``dual`` times the limit's scale: the capacity gained per unit *relative* relaxation of
        the parameter behind the limit (an elasticity), so limits of different units compare.
        Scales: mu f_n for slip (raising mu and K' by a fraction e widens the cone by e mu f_n;
        a contact at f_n = 0 gains nothing from friction), F_crush for crush, F_crush for
        f_min (F_min lowered by a fraction of F_crush; with F_min = 0 the finger would have to
        pull), the joint's limit for torque.  Binding limits are sorted by it, largest first.
    slack : float
        The limit's slack at the plan, relative to F_crush (contacts; slip: (mu f_n - ...
        - |f_t|) / (mu F_crush)) or to the torque limit (~0 when binding).
    """

    kind: LimitKind
    contact: int | None
    joint: int | None
    name: str
    dual: float
    sensitivity: float
    slack: float


@dataclass(frozen=True)
class PlanCertificate:
    """The proof that s* >= capacity: a plan that holds ``base_wrench + capacity * direction``.

    ``proven`` when the plan holds by :func:`graspopt.solution.verdict` (equilibrium within
    EQUILIBRIUM_RTOL, finite eps, every limit) and lies inside every limit with no tolerance at
    all, as computed: slip margin (eq. 2 / eq. 10) >= 0, f_min <= f_n <= F_crush, |tau_j| <=
    tau_max,j.  :meth:`check` recomputes all of it from the stored numbers.

    Attributes
    ----------
    capacity : float
        The load scale s the plan holds.
    slack : float
        The smallest slack of any limit at the plan, relative to its scale (mu F_crush for slip,
        F_crush for the normal force, the limit for a joint); >= 0 when proven.
    residual : float
        ||G c + w||_inf of the plan, N or N*m.
    reasons : tuple of str
        Why it is not proven (empty when it is).
    """

    capacity: float
    slack: float
    residual: float
    reasons: tuple[str, ...]
    grasp: Grasp = field(repr=False)
    contact_vector: FloatArray = field(repr=False)
    direction: FloatArray = field(repr=False)
    base_wrench: FloatArray = field(repr=False)
    torque_map: FloatArray | None = field(default=None, repr=False)
    torque_limits: FloatArray | None = field(default=None, repr=False)

    @property
    def proven(self) -> bool:
        return not self.reasons and math.isfinite(self.capacity)

    def check(self) -> bool:
        """Recompute the plan's figures and every check from the stored grasp, contact vector, load and
        torque map; True when the plan is proven and the stored figures are reproduced."""
        again = _plan_certificate(self.grasp, self.contact_vector, self.base_wrench, self.direction, self.capacity,
                                  self.torque_map, self.torque_limits)[1]
        return (again.proven and self.proven and again.slack == self.slack and again.residual == self.residual)

    def as_dict(self) -> dict[str, object]:
        return {"capacity": self.capacity, "slack": self.slack, "residual": self.residual, "proven": self.proven,
                "reasons": list(self.reasons)}


@dataclass(frozen=True)
class LoadCapacity:
    """Result of :func:`load_capacity`.

    Attributes
    ----------
    capacity : float
        The largest s >= 0 with ``base_wrench + s * direction`` holdable, proven from below by
        ``certificate`` (a plan holds it).  Units: those of the load per unit of ``direction``
        (a unit force direction gives N, a unit moment N*m; a direction of norm 2 halves the
        number).
    upper_bound : float
        capacity (1 + UPPER_RTOL) + UPPER_ATOL * load_unit: the load proven *not* holdable by
        ``upper_bound_certificate``; with both proofs, capacity <= s* < upper_bound.
    direction : (6,) ndarray
        The load direction as given [fx, fy, fz, mx, my, mz].
    base_wrench : (6,) ndarray
        The wrench already acting (N, N*m), moments about ``grasp.origin``.
    wrench : (6,) ndarray
        The limit load ``base_wrench + capacity * direction``.
    plan : ForcePlan
        Contact forces holding the limit load (``objective_name="capacity"``): the plan of
        ``certificate``, strictly inside every limit by a hair (below INNER_MARGIN of each
        limit's scale, the binding contacts' eq. 3 figures huge).  ``joint_torques`` filled in
        when planned with a hand; ``info``: the capacity, the upper bound, Clarabel's status.
    binding : tuple of BindingLimit
        The limits that stop the load, most sensitive first (never empty).
    status : str
        ``"optimal"`` when both certificates are proven, else ``"optimal_inaccurate"`` (``reason``
        says which is missing).
    solve_time : float
        Wall time of the call, s.
    certificate : PlanCertificate
        The proof s* >= capacity.
    upper_bound_certificate : FarkasCertificate
        The proof s* < upper_bound: no contact forces hold ``base_wrench + upper_bound * direction``
        (:meth:`FarkasCertificate.check` recomputes it).
    load_unit : float
        The load per unit of the scaled program's s (units of the capacity): the scale the
        absolute part of ``upper_bound`` and the solver's tolerances refer to.
    reason : str or None
        Why the status is not "optimal"; None when it is.
    """

    capacity: float
    direction: FloatArray
    base_wrench: FloatArray
    wrench: FloatArray
    plan: ForcePlan
    binding: tuple[BindingLimit, ...]
    status: str
    solve_time: float
    upper_bound: float = math.nan
    certificate: PlanCertificate | None = field(default=None, repr=False)
    upper_bound_certificate: FarkasCertificate | None = field(default=None, repr=False)
    load_unit: float = math.nan
    reason: str | None = None

    @property
    def limit(self) -> BindingLimit:
        """The most sensitive binding limit (``binding[0]``)."""
        return self.binding[0]

    @property
    def certified(self) -> bool:
        """Both proofs hold: capacity <= s* < upper_bound."""
        return bool(self.certificate is not None and self.certificate.proven
                    and self.upper_bound_certificate is not None and self.upper_bound_certificate.proven)

    def summary(self) -> str:
        """One line: the capacity and what binds, e.g. for the CLI (names as given: escape them
        before printing user-supplied joint names to a terminal)."""
        limits = ", ".join(f"{b.kind} at {b.name}" for b in self.binding)
        return f"capacity {self.capacity:.6g} per unit direction (limited by {limits})"

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (``json.dumps(..., allow_nan=False)`` works): the capacity and its upper
        bound, the load, the binding limits, the certificates' figures and the plan's per-contact forces,
        margins and joint torques.  Non-finite numbers (the eq. 3 figures of contacts at their limit)
        become None."""
        def num(x: Any) -> float | None:
            x = float(x)
            return x if math.isfinite(x) else None

        def nums(a: Any) -> list[Any]:
            return [nums(v) if np.ndim(v) else num(v) for v in np.asarray(a, dtype=float)]

        def figures(d: dict[str, object] | None) -> dict[str, object] | None:
            if d is None:
                return None
            return {k: bool(v) if isinstance(v, bool | np.bool_) else num(v) if isinstance(v, float | np.floating)
                    else v for k, v in d.items()}

        plan = self.plan
        return {
            "capacity": num(self.capacity), "upper_bound": num(self.upper_bound), "load_unit": num(self.load_unit),
            "direction": nums(self.direction), "base_wrench": nums(self.base_wrench), "wrench": nums(self.wrench),
            "binding": [{"kind": b.kind, "contact": b.contact, "joint": b.joint, "name": b.name, "dual": num(b.dual),
                         "sensitivity": num(b.sensitivity), "slack": num(b.slack)} for b in self.binding],
            "status": self.status, "reason": self.reason, "certified": self.certified,
            "certificate": figures(None if self.certificate is None else self.certificate.as_dict()),
            "upper_bound_certificate": figures(None if self.upper_bound_certificate is None
                                               else self.upper_bound_certificate.as_dict()),
            "normal_forces": nums(plan.normal_forces), "tangential_forces": nums(plan.tangential_forces),
            "torsional_moments": nums(plan.torsional_moments), "margins": nums(plan.margins),
            "epsilon": nums(plan.epsilon), "equilibrium_residual": num(plan.equilibrium_residual()),
            "joint_torques": None if plan.joint_torques is None else nums(plan.joint_torques),
            "solve_time": num(self.solve_time),
        }


_AXES = {"x": 0, "y": 1, "z": 2, "mx": 3, "my": 4, "mz": 5}


def parse_direction(spec: str) -> NDArray[np.float64]:
    """A load direction from text, e.g. for ``graspopt plan --capacity``.

    ``"+x"``, ``"-z"``, ``"y"`` (a unit force along a world axis, N), ``"+mx"``, ``"-mz"`` (a unit
    moment, N*m), or six comma-separated numbers ``"fx,fy,fz,mx,my,mz"``.  ValueError for anything
    else (the message quotes at most 80 characters of it).
    """
    if not isinstance(spec, str) or len(spec) > 400:
        raise ValueError(f"direction={shown(spec)}: must be an axis (+x, -z, +mx...) or six numbers fx,...,mz")
    text = spec.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    axis = text.lstrip("+-")
    if axis in _AXES and len(text) - len(axis) <= 1:
        out = np.zeros(6)
        out[_AXES[axis]] = sign
        return out
    parts = text.split(",")
    if len(parts) != 6:
        raise ValueError(f"direction={shown(spec)}: must be an axis (+x, -z, +mx...) or six numbers fx,...,mz")
    try:
        values = [float(p) for p in parts]
    except ValueError as exc:
        raise ValueError(f"direction={shown(spec)}: must be an axis (+x, -z, +mx...) or six numbers fx,...,mz") from exc
    return as_wrench(values, "direction")


# ---------------------------------------------------------------------------------------- the program

_CONES = {ZERO_CONE: clarabel.ZeroConeT, NONNEG_CONE: clarabel.NonnegativeConeT, SOC_CONE: clarabel.SecondOrderConeT}
#: the rows that are limits (tightened in the inner program): their labels in problem.build_program
_LIMIT_ROWS = ("slip-distance floor of ", "f_min of ", "f_crush of ", "torque limit of ")


@dataclass(frozen=True)
class _Scaled:
    """The capacity program, scaled: rows D_r A D_c (z = D_c z^) of the program's force rows and the column of s.

    ``program``/``data``/``b``: the cone program filled with the grasp and the base wrench (its A
    values and b), what the Certifier is built from; ``a`` (m, n+1) and ``b_hat`` the scaled rows,
    ``col`` and ``row`` the scales, ``unit`` the load per unit of the scaled s, ``limit`` the limit rows.
    """

    program: ConicProgram
    data: FloatArray
    b: FloatArray
    a: FloatArray
    b_hat: FloatArray
    col: FloatArray
    row: FloatArray
    unit: float
    limit: NDArray[np.bool_]


def _column_scales(program: ConicProgram) -> FloatArray:
    """The range the model gives each column: mu F_crush for f_t and the slip slack, F_crush for f_n,
    m / K' and s >= |m / K'| (box_bounds' widths, without the solver's help)."""
    lay = program.layout
    col = np.ones(program.n)
    o = lay.offsets
    mu_f = lay.mu * lay.f_crush
    col[o], col[o + 1], col[o + 2] = mu_f, mu_f, lay.f_crush
    soft = lay.soft
    col[o[soft] + 3] = lay.f_crush[soft]
    col[program.i_s[soft]] = lay.f_crush[soft]
    col[program.i_delta] = mu_f
    return col


def _row_scales(a: FloatArray, cones: tuple[tuple[str, int], ...]) -> FloatArray:
    """1 / the largest entry of each row (of each second-order cone, one factor: the cone is kept).

    An equilibrium row with no entry (a wrench component no contact produces) takes the scale of its
    kind's other rows (forces or moments), so that its part of the direction keeps its units."""
    size = np.abs(a).max(axis=1)
    row = np.ones(len(size))
    o = 0
    for kind, dim in cones:
        block = size[o:o + dim]
        if kind == SOC_CONE:
            top = float(block.max())
            row[o:o + dim] = 1.0 / top if top > 0 else 1.0
        else:
            row[o:o + dim] = np.where(block > 0, 1.0 / np.where(block > 0, block, 1.0), 1.0)
        o += dim
    for rows in (slice(0, 3), slice(3, 6)):
        block = size[rows]
        if (block == 0).any():
            fill = 1.0 / float(block.max()) if block.max() > 0 else 1.0 / float(size[:6].max(initial=0) or 1.0)
            row[rows] = np.where(block > 0, row[rows], fill)
    return row


def _scaled(grasp: Grasp, layout: Layout, d: FloatArray, w0: FloatArray, torque_map: FloatArray | None,
            limits: FloatArray | None) -> _Scaled:
    n_torque = 0 if torque_map is None else int(torque_map.shape[0])
    program = build_program(layout, "min_normal", n_torque=n_torque)
    data, b = program.data.copy(), program.b.copy()
    Ts = None if torque_map is None else torque_map * layout.scale
    program.fill(data, b, grasp.G * layout.scale, w0, Ts, limits)
    dense = sp.csr_matrix((data, program.indices, program.indptr), shape=(program.m, program.n)).toarray()
    col = _column_scales(program)
    a = dense * col
    row = _row_scales(a, program.cones)
    sigma = np.zeros(program.m)
    sigma[:6] = row[:6] * d
    unit = 1.0 / float(np.abs(sigma).max())
    limit = np.array([label.startswith(_LIMIT_ROWS) for label in program.row_labels], dtype=bool)
    return _Scaled(program, data, b, np.column_stack([a * row[:, None], sigma * unit]), b * row, col, row, unit,
                   limit)


def _clarabel_solve(a: FloatArray, b: FloatArray, cones: list[tuple[str, int]]) -> tuple[str, FloatArray, FloatArray]:
    """Clarabel on: minimise -s (the last column) s.t. a z + slack = b, slack in the cones; (status, z, y)."""
    q = np.zeros(a.shape[1])
    q[-1] = -1.0
    solver = clarabel.DefaultSolver(sp.csc_matrix((a.shape[1], a.shape[1])), q, sp.csc_matrix(a), b,
                                    [_CONES[kind](dim) for kind, dim in cones], clarabel_settings(CAPACITY_OPTIONS))
    sol = solver.solve()
    return STATUS_MAP.get(str(sol.status), SOLVER_ERROR), np.asarray(sol.x, dtype=float), np.asarray(sol.z, dtype=float)


def _what_to_do(grasp: Grasp, d: FloatArray) -> str:
    mu_f = [c.mu * c.f_crush for c in grasp.contacts]
    return (f"the grasp's mu F_crush spans [{min(mu_f):.3g}, {max(mu_f):.3g}] N and the direction is {shown(d)}; "
            "if its numbers span more decades than float64 can plan together, bring them closer (units of the "
            "direction, mu, F_crush), else please report it with the grasp (graspopt.testing reproduces a seed)")


# ---------------------------------------------------------------------------------------- the proofs


def _plan_certificate(grasp: Grasp, c: FloatArray, w0: FloatArray, d: FloatArray, capacity: float,
                      torque_map: FloatArray | None, limits: FloatArray | None,
                      layout: Layout | None = None) -> tuple[ForcePlan, PlanCertificate]:
    """The plan of contact vector ``c`` at ``w0 + capacity d`` and its PlanCertificate (verdict, then every
    limit with no tolerance)."""
    layout = Layout.from_grasp(grasp) if layout is None else layout
    wrench = w0 + capacity * d
    tau = None if torque_map is None else torque_map @ c
    plan = ForcePlan.from_contact_vector(grasp, wrench, c, status=OPTIMAL, solve_time=0.0, objective_name="capacity",
                                         joint_torques=tau, layout=layout)
    reasons = list(verdict(plan, torque_limits=limits, layout=layout).reasons)
    f_n = plan.normal_forces
    low, high = outside_force_limits(f_n, layout.f_min, layout.f_crush, 0.0)
    for i in np.flatnonzero(plan.margins < 0).tolist():
        reasons.append(f"contact {i} is outside its slip limit by {-plan.margins[i]:.3g} N")
    for i in np.flatnonzero(low | high).tolist():
        reasons.append(f"contact {i}: f_n = {f_n[i]:.17g} N outside [{layout.f_min[i]:g}, {layout.f_crush[i]:g}] N")
    slacks = [np.minimum(f_n - layout.f_min, layout.f_crush - f_n) / layout.f_crush,
              _slip_slack(layout, c) / (layout.mu * layout.f_crush)]
    if tau is not None and limits is not None:
        for j in np.flatnonzero(outside_torque_limits(tau, limits, 0.0)).tolist():
            reasons.append(f"joint {j}: |tau| = {abs(tau[j]):.17g} N*m above its limit {limits[j]:g} N*m")
        finite = np.isfinite(limits)
        slacks.append((limits[finite] - np.abs(tau[finite])) / limits[finite])
    slack = float(np.concatenate(slacks).min())
    if not (math.isfinite(capacity) and capacity >= 0.0):
        reasons.append(f"capacity {capacity!r} is not a finite number >= 0")
    cert = PlanCertificate(float(capacity), slack, plan.equilibrium_residual(), tuple(reasons), grasp,
                           np.array(c, dtype=float), np.array(d, dtype=float), np.array(w0, dtype=float),
                           torque_map, limits)
    return plan, cert


def _slip_slack(layout: Layout, c: FloatArray) -> FloatArray:
    """mu f_n - mu |m| / K' - |f_t| per contact (N): the slack of the limit surface (eq. 9 / eq. 7)."""
    f_n = c[layout.fn_index]
    load = np.hypot(c[layout.ft_index[:, 0]], c[layout.ft_index[:, 1]])
    m = np.where(layout.soft, np.abs(c[layout.m_index]), 0.0)
    return layout.mu * f_n - layout.mu * m / layout.torsion - load  # type: ignore[no-any-return]


def _equilibrium(s: _Scaled, z: FloatArray, sigma: float) -> FloatArray:
    """The scaled point z^ (columns of the program) moved onto the scaled equilibrium rows at s = sigma,
    by the least change (the rows' pseudo-inverse)."""
    a = s.a[:6, :-1]
    r = s.b_hat[:6] - s.a[:6, -1] * sigma - a @ z
    return z + np.linalg.lstsq(a, r, rcond=1e-13)[0]  # type: ignore[no-any-return]


def _upper_certificate(s: _Scaled, Gs: FloatArray, d: FloatArray, w0: FloatArray, Ts: FloatArray | None,
                       limits: FloatArray | None, upper: float, duals: list[FloatArray]) -> FarkasCertificate:
    """graspopt.certificate's Farkas certificate that ``w0 + upper d`` cannot be held, from the scaled
    programs' dual points (mapped back to the program's rows: y = D_r y^), best margin kept."""
    certifier = Certifier(s.program)
    certifier.fill(Gs, w0 + upper * d, Ts, limits)
    best: FarkasCertificate | None = None
    for y_hat in duals:
        cert = certifier.infeasible(s.row * y_hat[: s.program.m])
        if best is None or cert.margin > best.margin:
            best = cert
        if cert.proven:
            break
    assert best is not None
    return best


# ---------------------------------------------------------------------------------------- load_capacity


def load_capacity(
    grasp: Grasp,
    direction: ArrayLike,
    *,
    base_wrench: ArrayLike | None = None,
    hand: Hand | None = None,
    q: ArrayLike | None = None,
) -> LoadCapacity:
    """The largest load ``base_wrench + s * direction`` the grasp can hold, what limits it, and two proofs.

    Parameters
    ----------
    grasp : Grasp
        The contacts on the object (every contact, active or passive, must stay within its
        limits).
    direction : (6,) array_like
        Load direction [fx, fy, fz, mx, my, mz] (N, N*m per unit s), world frame, moments about
        ``grasp.origin``; non-zero.  E.g. ``[0, 0, -1, 0, 0, 0]``: how heavy an object can be
        (in N of weight).  Its entries may differ by many decades (a moment of 1e-6 N*m beside
        a force of 1 N): each takes part in the units of its own row.
    base_wrench : (6,) array_like, optional
        A wrench already acting (N, N*m), e.g. the object's weight; default zero.  It must be
        holdable on its own.
    hand, q : graspopt.robot.Hand and its configuration (nq,), optional
        With a hand, |tau_j| <= ``hand.torque_limits`` is a limit too (joints without a limit
        add none).  A grasp from :meth:`Hand.grasp <graspopt.robot.Hand.grasp>` does not carry
        its hand: without ``hand`` and ``q`` the capacity is the contacts' alone (torque
        limits left out, so it can be far above what the actuators hold).

    Returns
    -------
    LoadCapacity
        ``capacity`` (finite, >= 0) with its proofs: ``certificate`` (a plan holds it) and
        ``upper_bound_certificate`` (``upper_bound`` cannot be held); ``status`` "optimal" when
        both are proven, else "optimal_inaccurate" with ``reason``.  The plan at the limit
        load; the binding limits.

    Raises
    ------
    ValueError
        ``direction`` or ``base_wrench`` is not six finite real numbers, ``direction`` is zero or
        has a norm (largest |entry|) below ``MIN_MAGNITUDE`` (1e-12),
        ``grasp`` is not a Grasp, ``hand`` is not a Hand, or ``q`` is missing or malformed.
    InfeasibleGraspError
        The grasp cannot hold ``base_wrench`` itself (``reason`` as :func:`graspopt.plan_forces`
        gives it), or it has no contacts (``"no_contacts"``).
    SolverError
        Clarabel failed on the scaled program (``status`` says how: "user_limit", "solver_error",
        "unbounded", which no grasp is); the message says what to try.
    """
    start = time.perf_counter()
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp={grasp!r}: must be a graspopt.Grasp")
    # a norm of at least MIN_MAGNITUDE ([0, 0, -1e-320, 0, 0, 0] is refused by name)
    d, _norm = load_direction("direction", direction, 6, "six finite numbers [fx, fy, fz, mx, my, mz]")
    w0 = np.zeros(6) if base_wrench is None else as_wrench(base_wrench, "base_wrench")
    if len(grasp) == 0:
        raise InfeasibleGraspError("grasp has no contacts: it can hold no load", reason="no_contacts",
                                   grasp=grasp, wrench=w0)
    torque_map, limits, names = hand_torque_rows(hand, q, grasp, "a load capacity")

    # the exact limits: no slip-distance floor (the capacity is where the first limit is reached)
    exact = Layout.from_grasp(grasp)
    layout = dataclasses.replace(exact, floor=np.zeros(exact.k))
    s = _scaled(grasp, layout, d, w0, torque_map, limits)
    cones = list(s.program.cones)
    # the exact program, with s >= 0 (one more non-negative row), and the inner one (s free)
    a_exact = np.vstack([s.a, np.eye(1, s.a.shape[1], s.a.shape[1] - 1) * -1.0])
    status, z_e, y_e = _clarabel_solve(a_exact, np.append(s.b_hat, 0.0), [*cones, (NONNEG_CONE, 1)])
    if status in (INFEASIBLE, INFEASIBLE_INACCURATE):
        from graspopt.diagnosis import diagnose_infeasibility  # cvxpy: only on this path

        error = diagnose_infeasibility(grasp, w0, status, torque_map, limits, names)
        raise InfeasibleGraspError(
            f"base_wrench={np.round(w0, 6).tolist()} cannot be held, so no load can be added: {error}",
            reason=error.reason, grasp=grasp, wrench=w0, details=error.details,
        ) from error
    if status not in ACCEPTED or not (np.isfinite(z_e).all() and np.isfinite(y_e).all()):
        what = ("unbounded, which no grasp is (every contact force is bounded by its F_crush)"
                if status.startswith("unbounded") else f"status {status!r}")
        raise SolverError(f"load capacity: Clarabel stopped on the scaled capacity program with {what}; "
                          + _what_to_do(grasp, d), status=status if status not in ACCEPTED else SOLVER_ERROR)
    status_i, z_i, y_i = _clarabel_solve(s.a, s.b_hat - INNER_MARGIN * s.limit, cones)
    inner = status_i in ACCEPTED and np.isfinite(z_i).all()

    # the checked plan: the combination closest to the exact answer that is strictly inside every limit
    def candidate(weight: float) -> tuple[ForcePlan, PlanCertificate]:
        z = weight * z_e + (1.0 - weight) * z_i if weight < 1.0 else z_e
        sigma = max(float(z[-1]), 0.0)
        x = _equilibrium(s, z[:-1], sigma) * s.col
        return _plan_certificate(grasp, layout.scale * x[: layout.n_vars], w0, d, sigma * s.unit, torque_map,
                                 limits, exact)

    plan, lower = candidate(1.0)
    if not lower.proven and inner and math.isfinite(lower.capacity):
        # every limit's slack is concave along the segment, so the weights that pass form an interval
        # [0, w*]: bisect for w* (the capacity lost is (1 - w*) of the exact-inner gap, ~ the solver's
        # tolerance times the elasticity, whatever INNER_MARGIN)
        inside = candidate(0.0)
        if inside[1].proven:
            plan, lower = inside
            lo, hi = 0.0, 1.0
            for _ in range(WEIGHT_STEPS):
                mid = 0.5 * (lo + hi)
                got = candidate(mid)
                if got[1].proven:
                    lo, (plan, lower) = mid, got
                else:
                    hi = mid
    if not (math.isfinite(lower.capacity) and np.isfinite(plan.wrench).all()):
        raise SolverError(f"load capacity: Clarabel's answer ({status!r}) gives a capacity that is not a finite "
                          f"number along {shown(d)}; " + _what_to_do(grasp, d), status=SOLVER_ERROR)
    capacity = lower.capacity

    # the upper bound: a Farkas certificate from the exact program's duals (the inner one's next)
    upper = capacity * (1.0 + UPPER_RTOL) + UPPER_ATOL * s.unit
    Ts = None if torque_map is None else torque_map * layout.scale
    farkas = _upper_certificate(s, grasp.G * layout.scale, d, w0, Ts, limits, upper,
                                [y_e, y_i] if inner else [y_e])

    binding = (_GEOMETRY,) if capacity <= UPPER_ATOL * s.unit and _outside_range(s) else \
        _binding(grasp, layout, s, y_e, plan.contact_vector, plan.joint_torques, limits, names)
    reasons = []
    if not lower.proven:
        reasons.append("the plan at the capacity is not strictly inside every limit: " + "; ".join(lower.reasons))
    if not farkas.proven:
        reasons.append(f"no Farkas certificate proves the load {upper:.9g} beyond the grasp "
                       f"(best margin {farkas.margin:.3g})")
    final = OPTIMAL if not reasons else OPTIMAL_INACCURATE
    info: dict[str, object] = {"capacity": capacity, "upper_bound": upper, "solver_status": status}
    plan = dataclasses.replace(plan, status=final, info=info, solve_time=time.perf_counter() - start)
    return LoadCapacity(capacity=capacity, direction=d, base_wrench=w0, wrench=plan.wrench, plan=plan,
                        binding=binding, status=final, solve_time=time.perf_counter() - start, upper_bound=upper,
                        certificate=lower, upper_bound_certificate=farkas, load_unit=s.unit,
                        reason="; ".join(reasons) or None)


#: A direction whose scaled column is farther than this from the range of the scaled grip transform
#: (its largest entry is 1) has a component no contact wrench produces.
GEOMETRY_TOL = 1e-9
_GEOMETRY = BindingLimit("geometry", None, None, "grip transform", 0.0, 0.0, 0.0)


def _outside_range(s: _Scaled) -> bool:
    """True when the direction leaves the range of G (in the scaled rows, by more than GEOMETRY_TOL): the
    capacity is 0 whatever the limits (two opposed point contacts and a moment about their axis).  Asked only
    of a capacity ~0: a positive one is itself a proof that the direction lies in the range."""
    a, d = s.a[:6, :-1], s.a[:6, -1]
    fit = a @ np.linalg.lstsq(a, d, rcond=1e-13)[0]
    return bool(np.abs(fit - d).max() > GEOMETRY_TOL)


def _binding(grasp: Grasp, layout: Layout, s: _Scaled, y_hat: FloatArray, c: FloatArray, tau: FloatArray | None,
             limits: FloatArray | None, names: tuple[str, ...] | None) -> tuple[BindingLimit, ...]:
    """The binding limits: each limit row's dual d(capacity)/d(b_r) = unit D_r y^_r, confirmed by its slack at c."""
    labels = s.program.row_labels
    rows = {label: r for r, label in enumerate(labels) if label.startswith(_LIMIT_ROWS)}
    dual = s.unit * s.row * y_hat[: s.program.m]
    f_n = c[layout.fn_index]
    slip = _slip_slack(layout, c)
    found: list[BindingLimit] = []
    for i, contact in enumerate(grasp.contacts):
        ref = contact.f_crush
        label = f"contact {i}" if contact.name is None else contact.name
        y = float(dual[rows[f"slip-distance floor of contact {i}"]])
        # scale mu f_n: relaxing mu (and K') by a fraction e widens the cone by e mu f_n
        found.append(BindingLimit("slip", i, None, label, y, y * contact.mu * max(float(f_n[i]), 0.0),
                                  float(slip[i]) / (contact.mu * ref)))
        for kind, row, gap in (("crush", "f_crush", contact.f_crush - f_n[i]),
                               ("f_min", "f_min", f_n[i] - contact.f_min)):
            y = float(dual[rows[f"{row} of contact {i}"]])
            found.append(BindingLimit(kind, i, None, label, y, y * ref, float(gap) / ref))  # type: ignore[arg-type]
    if tau is not None and limits is not None:
        for jnt in np.flatnonzero(np.isfinite(limits)).tolist():
            y = float(dual[rows[f"torque limit of joint {jnt} (+)"]] + dual[rows[f"torque limit of joint {jnt} (-)"]])
            lim = float(limits[jnt])
            name = names[jnt] if names else f"joint {jnt}"
            found.append(BindingLimit("torque", None, int(jnt), name, y, y * lim, (lim - abs(float(tau[jnt]))) / lim))
    top = max((b.sensitivity for b in found), default=0.0)
    with_dual = [b for b in found if b.sensitivity > DUAL_RTOL * top and b.sensitivity > 0.0]
    # confirmed by the slack; when none is (a contact 1e8 times weaker than the others, whose forces the
    # solver resolves only coarsely, is what binds) the duals above DUAL_ALONE of the largest are the evidence
    binding = [b for b in with_dual if b.slack <= SLACK_TOL] or \
        [b for b in with_dual if b.sensitivity > DUAL_ALONE * top]
    if not binding:  # (no dual at all: only at a solver's degenerate answer)
        return (_GEOMETRY,)
    return tuple(sorted(binding, key=lambda b: -b.sensitivity))
