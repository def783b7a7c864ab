"""The grasp's load capacity along a direction: the paper's robustness as one number.

:func:`load_capacity` answers "how far can this load grow before the grasp fails?":
the largest scale s >= 0 such that the external wrench ``base_wrench + s * direction``
can be held, i.e. some contact forces c satisfy

    G c = -(w0 + s d)                                (equilibrium, docs/theory.md sec. 3)
    c_i inside its limit surface                     (eq. 9 soft / eq. 7 point)
    f_min,i <= f_n,i <= F_crush,i
    |T(q) c| <= tau_max                              (with a hand: joint torque limits)

It is one second-order cone program, maximise s over (c, s) (cvxpy + Clarabel), not a
bisection on feasibility.  The slip distances are not bounded away from zero here: the
capacity is the load at which the first limit is reached, so at that load the binding
contacts sit on their limits (their eq. 3 error figure is infinite there when beta > 0).

Because every F_crush is finite, every contact force is bounded (f_t and m are bounded by
mu f_n and K' f_n), so the capacity is finite for every non-zero direction, with or
without a hand.  A direction with a component that no contact wrench can produce (a
rank-deficient grip transform) has capacity 0, limited by ``"geometry"``.

Which limit binds is read from the dual values of the cone program's constraints (the
sensitivity ds/d(limit) of the capacity to each limit), confirmed by the margins at the
solution: see :class:`BindingLimit`.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._validate import load_direction, shown
from graspopt.diagnosis import diagnose_infeasibility
from graspopt.exceptions import InfeasibleGraspError, SolverError
from graspopt.grasp import Grasp, as_wrench
from graspopt.planner import hand_torque_rows
from graspopt.problem import torsion_scale
from graspopt.socp import slip_constraints
from graspopt.solution import ForcePlan
from graspopt.status import ACCEPTED

if TYPE_CHECKING:
    from graspopt.robot import Hand

__all__ = ["BindingLimit", "LoadCapacity", "load_capacity", "parse_direction"]

LimitKind = Literal["slip", "crush", "f_min", "torque", "geometry"]

#: Tight Clarabel tolerances: the capacity is the optimum itself (not a plan inside a set),
#: so its accuracy is the solver's gap; 1e-10 is reached reliably on these small problems.
CAPACITY_OPTIONS: dict[str, float] = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}

#: A limit is reported as binding when its normalised dual (see BindingLimit.sensitivity)
#: exceeds this fraction of the largest one, and its relative slack is below SLACK_TOL.
DUAL_RTOL = 1e-6
SLACK_TOL = 1e-6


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
        The limit's slack at the solution, relative to F_crush (contacts; slip: (mu f_n - ...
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
class LoadCapacity:
    """Result of :func:`load_capacity`.

    Attributes
    ----------
    capacity : float
        The largest s >= 0 with ``base_wrench + s * direction`` holdable.  Units: those of the
        load per unit of ``direction`` (a unit force direction gives N, a unit moment N*m; a
        direction of norm 2 halves the number).  Accurate to the solver's gap, ~1e-8 relative.
    direction : (6,) ndarray
        The load direction as given [fx, fy, fz, mx, my, mz].
    base_wrench : (6,) ndarray
        The wrench already acting (N, N*m), moments about ``grasp.origin``.
    wrench : (6,) ndarray
        The limit load ``base_wrench + capacity * direction``.
    plan : ForcePlan
        Contact forces holding the limit load (``objective_name="capacity"``): equilibrium holds
        to the solver's tolerance and the binding limits are reached (margins ~ 0, so eps may be
        inf there).  ``joint_torques`` filled in when planned with a hand.
    binding : tuple of BindingLimit
        The limits that stop the load, most sensitive first (never empty for a solved problem).
    status : str
        The solver's status (``"optimal"`` or ``"optimal_inaccurate"``).
    solve_time : float
        Wall time of the call, s.
    """

    capacity: float
    direction: NDArray[np.float64]
    base_wrench: NDArray[np.float64]
    wrench: NDArray[np.float64]
    plan: ForcePlan
    binding: tuple[BindingLimit, ...]
    status: str
    solve_time: float

    @property
    def limit(self) -> BindingLimit:
        """The most sensitive binding limit (``binding[0]``)."""
        return self.binding[0]

    def summary(self) -> str:
        """One line: the capacity and what binds, e.g. for the CLI (names as given: escape them
        before printing user-supplied joint names to a terminal)."""
        limits = ", ".join(f"{b.kind} at {b.name}" for b in self.binding)
        return f"capacity {self.capacity:.6g} per unit direction (limited by {limits})"

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (``json.dumps(..., allow_nan=False)`` works): the capacity, the
        load, the binding limits and the plan's per-contact forces, margins and joint torques.
        Non-finite numbers (the eq. 3 figures of contacts on their limit) become None."""
        def num(x: Any) -> float | None:
            x = float(x)
            return x if math.isfinite(x) else None

        def nums(a: Any) -> list[Any]:
            return [nums(v) if np.ndim(v) else num(v) for v in np.asarray(a, dtype=float)]

        plan = self.plan
        return {
            "capacity": num(self.capacity),
            "direction": nums(self.direction), "base_wrench": nums(self.base_wrench), "wrench": nums(self.wrench),
            "binding": [{"kind": b.kind, "contact": b.contact, "joint": b.joint, "name": b.name, "dual": num(b.dual),
                         "sensitivity": num(b.sensitivity), "slack": num(b.slack)} for b in self.binding],
            "status": self.status,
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


def _solve(problem: cp.Problem) -> str:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # optimal_inaccurate: status handled
            problem.solve(solver=cp.CLARABEL, **CAPACITY_OPTIONS)
    except cp.error.SolverError as exc:
        raise SolverError(f"Clarabel failed on the load-capacity problem: {exc}", status="solver_error",
                          problem=problem) from exc
    return str(problem.status)


def _dual(constraint: cp.Constraint) -> NDArray[np.float64]:
    value = constraint.dual_value
    return np.zeros(1) if value is None else np.atleast_1d(np.asarray(value, dtype=float))


def load_capacity(
    grasp: Grasp,
    direction: ArrayLike,
    *,
    base_wrench: ArrayLike | None = None,
    hand: Hand | None = None,
    q: ArrayLike | None = None,
) -> LoadCapacity:
    """The largest load ``base_wrench + s * direction`` the grasp can hold, and what limits it.

    Parameters
    ----------
    grasp : Grasp
        The contacts on the object (every contact, active or passive, must stay within its
        limits).
    direction : (6,) array_like
        Load direction [fx, fy, fz, mx, my, mz] (N, N*m per unit s), world frame, moments about
        ``grasp.origin``; non-zero.  E.g. ``[0, 0, -1, 0, 0, 0]``: how heavy an object can be
        (in N of weight).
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
        ``capacity`` (finite, >= 0), the plan at the limit load, the binding limits.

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
        Clarabel failed for a reason other than infeasibility.
    """
    start = time.perf_counter()
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp={grasp!r}: must be a graspopt.Grasp")
    # a norm of at least MIN_MAGNITUDE: capacity = s / norm stays finite (a subnormal one gave inf)
    d, d_norm = load_direction("direction", direction, 6, "six finite numbers [fx, fy, fz, mx, my, mz]")
    w0 = np.zeros(6) if base_wrench is None else as_wrench(base_wrench, "base_wrench")
    if len(grasp) == 0:
        raise InfeasibleGraspError("grasp has no contacts: it can hold no load", reason="no_contacts",
                                   grasp=grasp, wrench=w0)
    torque_map, limits, names = hand_torque_rows(hand, q, grasp, "a load capacity")

    # the solver works with d / max|d| (a unit-sized load) and c = scale * x (m / K', a force)
    unit = d / d_norm
    scale = torsion_scale(grasp)
    x = cp.Variable(grasp.n_vars)
    s = cp.Variable(nonneg=True)
    cons: list[cp.Constraint] = [(grasp.G * scale) @ x + s * unit == -w0]
    slip: list[list[cp.Constraint]] = []
    for contact, j in zip(grasp.contacts, grasp.offsets, strict=True):
        m = x[j + 3] if contact.is_soft else None
        slip.append(slip_constraints(contact, x[j : j + 2], x[j + 2], m, cp.Constant(0.0)))  # on the limit
        cons += slip[-1]
    fn_index = np.array(grasp.offsets) + 2
    f_min = np.array([c.f_min for c in grasp.contacts])
    f_crush = np.array([c.f_crush for c in grasp.contacts])
    lower = x[fn_index] >= f_min
    upper = x[fn_index] <= f_crush
    cons += [lower, upper]
    torque_rows: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
    torque_cons: list[cp.Constraint] = []
    if torque_map is not None and limits is not None:
        torque_rows = np.flatnonzero(np.isfinite(limits))
        if torque_rows.size:
            tau = (torque_map[torque_rows] * scale) @ x
            torque_cons = [tau <= limits[torque_rows], -tau <= limits[torque_rows]]
            cons += torque_cons

    problem = cp.Problem(cp.Maximize(s), cons)
    status = _solve(problem)
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        error = diagnose_infeasibility(grasp, w0, status, torque_map, limits, names)
        raise InfeasibleGraspError(
            f"base_wrench={np.round(w0, 6).tolist()} cannot be held, so no load can be added: {error}",
            reason=error.reason, grasp=grasp, wrench=w0, details=error.details,
        ) from error
    if status not in ACCEPTED or s.value is None or x.value is None:
        # unbounded cannot happen (finite F_crush bounds every contact force); anything else
        # is the solver's failure
        raise SolverError(f"load capacity: Clarabel returned status {status!r}", status=status, problem=problem)

    s_unit = max(float(s.value), 0.0)
    c = scale * np.asarray(x.value, dtype=float)
    capacity = s_unit / d_norm
    wrench = w0 + capacity * d
    if not (math.isfinite(capacity) and np.isfinite(wrench).all()):  # (load_direction keeps d_norm >= 1e-12)
        raise SolverError(f"load capacity: a non-finite capacity {capacity!r} along {shown(d)}", status=status,
                          problem=problem)
    f_n = c[fn_index]

    found: list[BindingLimit] = []
    for i, contact in enumerate(grasp.contacts):
        ref = contact.f_crush
        ci = c[grasp.offsets[i] : grasp.offsets[i] + contact.dim]
        load = float(np.hypot(ci[0], ci[1]))
        if contact.is_soft:
            slack = (contact.mu * ci[2] - contact.mu * abs(ci[3]) / contact.k_torsion - load) / (contact.mu * ref)
        else:
            slack = (contact.mu * ci[2] - load) / (contact.mu * ref)
        label = f"contact {i}" if contact.name is None else contact.name
        dual = float(sum(_dual(k).sum() for k in slip[i]))
        # scale mu f_n: relaxing mu (and K') by a fraction e widens the cone by e mu f_n
        found.append(BindingLimit("slip", i, None, label, dual / d_norm,
                                  dual * contact.mu * max(float(ci[2]), 0.0) / d_norm, float(slack)))
        for kind, con, gap in (("crush", upper, f_crush[i] - f_n[i]), ("f_min", lower, f_n[i] - f_min[i])):
            dual = float(_dual(con)[i]) if _dual(con).size > i else 0.0
            found.append(BindingLimit(kind, i, None, label, dual / d_norm, dual * ref / d_norm,  # type: ignore[arg-type]
                                      float(gap) / ref))
    if torque_cons and torque_map is not None and limits is not None:
        tau_val = torque_map @ c
        both = _dual(torque_cons[0]) + _dual(torque_cons[1])
        for r, jnt in enumerate(torque_rows):
            lim = float(limits[jnt])
            name = names[jnt] if names else f"joint {jnt}"
            found.append(BindingLimit("torque", None, int(jnt), name, float(both[r]) / d_norm,
                                      float(both[r]) * lim / d_norm, (lim - abs(float(tau_val[jnt]))) / lim))
    top = max((b.sensitivity for b in found), default=0.0)
    binding = sorted((b for b in found if b.sensitivity > DUAL_RTOL * top and b.sensitivity > 0.0
                      and b.slack <= SLACK_TOL), key=lambda b: -b.sensitivity)
    if not binding:
        # no limit has a dual: the load cannot grow because the direction leaves the range of G
        # (or the solver's duals are all ~0 at s = 0); say so rather than return nothing
        binding = [BindingLimit("geometry", None, None, "grip transform", 0.0, 0.0, 0.0)]
    tau = torque_map @ c if torque_map is not None else None
    plan = ForcePlan.from_contact_vector(
        grasp, wrench, c, status=status, solve_time=time.perf_counter() - start,
        objective_name="capacity", joint_torques=tau, info={"capacity": capacity},
    )
    return LoadCapacity(capacity=capacity, direction=d, base_wrench=w0, wrench=wrench, plan=plan,
                        binding=tuple(binding), status=status, solve_time=time.perf_counter() - start)
