"""Result types of the planners."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt.certificate import Certificate, FarkasCertificate
from graspopt.grasp import Grasp, local_to_world
from graspopt.layout import (
    LIMIT_TOL,
    ContactFigures,
    Layout,
    on_slip_boundary,
    outside_force_limits,
    outside_torque_limits,
)
from graspopt.status import NO_SOLUTION

__all__ = ["EQUILIBRIUM_RTOL", "LIMIT_TOL", "ContactArrays", "ForcePlan", "SingleFingerPlan", "Verdict",
           "contact_figures", "verdict"]

FloatArray = NDArray[np.float64]

#: :class:`graspopt.layout.Layout` under its former name here (plan_batch imports it so).
ContactArrays = Layout
#: Largest equilibrium residual ||G c + w||_inf of a plan that holds, relative to
#: 1 + the largest |wrench| or |contact force| component (N, N*m).  Every planner
#: projects its plan onto equilibrium (solvers.base.project_equilibrium), so its plans
#: balance to ~1e-15; 1e-9 is what every plan returned as a solution promises.
EQUILIBRIUM_RTOL = 1e-9


def contact_figures(grasp: Grasp, c: ArrayLike) -> dict[str, FloatArray]:
    """Per-contact quantities of a stacked local contact vector ``c``.

    Returns normal forces (k,), tangential forces (k, 2; local t1, t2),
    torsional moments (k,), signed slip margins (k,; eq. 2/eq. 10 distances, >= 0
    when slip-safe) and error figures eps_i (k,; eq. 3, inf outside the slip-safe
    region).  Uses :mod:`graspopt.analytic`, the one implementation of the law,
    vectorised over the contacts (:meth:`graspopt.layout.Layout.figures`).
    """
    return Layout.from_grasp(grasp).figures(np.asarray(c, dtype=float))._asdict()


@dataclass(frozen=True)
class ForcePlan:
    """A grasp-force plan: what each finger applies on the object.

    Attributes
    ----------
    grasp : Grasp
        The grasp planned for.
    wrench : (6,) ndarray
        External wrench on the object [N, N*m], moments about ``grasp.origin``.
    contact_vector : (n_vars,) ndarray
        Stacked local contact coordinates (f_t1, f_t2, f_n[, m]) per contact.
    forces_world : (k, 3) ndarray
        Force finger i applies on the object, world frame, N.
    moments_world : (k, 3) ndarray
        Torsional moment finger i applies on the object, along its normal, N*m.
    normal_forces : (k,) ndarray
        f_n, N (>= 0, along the inward normal).
    tangential_forces : (k, 2) ndarray
        Tangential force in the local frame (t1, t2), N.
    torsional_moments : (k,) ndarray
        Signed moment about the inward normal, N*m (0 for point contacts).
    epsilon : (k,) ndarray
        Error figure eps_i of eq. 3 per contact; for a passive contact its slip term
        beta N / d alone (what the plan keeps small for it: docs/theory.md).  A contact on its
        slip boundary (:attr:`on_slip_boundary`) has the slip term beta / LIMIT_TOL, whichever
        side of zero its margin rounded to; inf only beyond LIMIT_TOL outside it.
    margins : (k,) ndarray
        Distance of each contact state from its slip boundary (eq. 2 / eq. 10), >= 0 when safe.
    objective : float
        max eps_i over the active contacts and the passive ones with beta > 0 (0 when none).
    status : str
        ``"optimal"`` or the solver's status (``"optimal_inaccurate"``...).
    solve_time : float
        Wall time of the whole planning call, s.
    objective_name : str
        The objective that was minimised: ``"minmax"``, ``"sum"`` or ``"min_normal"``.
    joint_torques : (nv,) ndarray or None
        Actuator torques realising the plan when planned with a hand, N*m (or N).
    certificate : Certificate, FarkasCertificate or None
        graspopt's own proof (:mod:`graspopt.certificate`): for a plan, a checked lower bound on the
        optimum (``status == "optimal"`` only when it proves the plan within 1e-6 of it); for a
        flagged ``"infeasible"`` tick, the Farkas certificate that no plan exists.  ``check()``
        recomputes it from its stored numbers.  A QP backend's plan carries the cone program's
        certificate without its status depending on it (its gap: what the facets cost).  None where
        nothing was computed (flagged ticks other than infeasible, the analytic baselines).
    """

    grasp: Grasp
    wrench: FloatArray
    contact_vector: FloatArray
    forces_world: FloatArray
    moments_world: FloatArray
    normal_forces: FloatArray
    tangential_forces: FloatArray
    torsional_moments: FloatArray
    epsilon: FloatArray
    margins: FloatArray
    objective: float
    status: str
    solve_time: float
    objective_name: str = "minmax"
    joint_torques: FloatArray | None = None
    info: dict[str, object] = field(default_factory=dict, repr=False, compare=False)
    certificate: Certificate | FarkasCertificate | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_contact_vector(
        cls,
        grasp: Grasp,
        wrench: ArrayLike,
        c: ArrayLike,
        *,
        status: str,
        solve_time: float,
        objective_name: str = "minmax",
        joint_torques: FloatArray | None = None,
        info: dict[str, object] | None = None,
        layout: Layout | None = None,
        frames: FloatArray | None = None,
        figures: ContactFigures | None = None,
    ) -> ForcePlan:
        """Build a plan (and all its per-contact figures) from a solver's vector c.

        ``layout`` (``Layout.from_grasp(grasp)``), ``frames`` (``grasp.frames``) and
        ``figures`` (``layout.figures(c)``) may be given by a caller that already has
        them (a ForcePlanner, every tick); they are computed otherwise.
        """
        c = np.array(c, dtype=float)
        if layout is None:
            layout = Layout.from_grasp(grasp)
        if frames is None:
            frames = grasp.frames
        if figures is None:
            figures = layout.figures(c)
        f_n, f_t, m, margins, eps = figures
        k = layout.k
        if (f_n.dtype == np.float64 and frames.dtype == np.float64 and frames.shape == (k, 3, 3)
                and f_t.shape == (k, 2) and f_n.shape == (k,) and m.shape == (k,)):  # (every tick) one compiled call
            from graspopt.kernels import world_wrenches_compiled  # numba: not at ``import graspopt``

            forces, moments = np.empty((k, 3)), np.empty((k, 3))
            world_wrenches_compiled(frames, f_t, f_n, m, forces, moments)
        else:
            local = np.empty((k, 3))
            local[:, :2] = f_t
            local[:, 2] = f_n
            forces, moments = local_to_world(frames, local, m)
        return cls(
            grasp=grasp, wrench=np.asarray(wrench, dtype=float), contact_vector=c,
            forces_world=forces, moments_world=moments, normal_forces=f_n, tangential_forces=f_t,
            torsional_moments=m, epsilon=eps, margins=margins,
            # the eps it has: whether the plan holds is the verdict's question
            objective=layout.max_eps(figures, tolerance=math.inf),
            status=status, solve_time=solve_time, objective_name=objective_name,
            joint_torques=joint_torques, info={} if info is None else info,
        )

    @property
    def contact_names(self) -> tuple[str | None, ...]:
        """Each contact's name (:attr:`graspopt.Contact.name`; None: unnamed, known by its index)."""
        return self.grasp.names

    def contact_labels(self) -> list[str]:
        """Each contact's name, or ``"contact i"`` for an unnamed one (the CLI's and JSON's labels)."""
        return [f"contact {i}" if n is None else n for i, n in enumerate(self.contact_names)]

    def equilibrium_residual(self) -> float:
        """||G c + wrench||_inf, N or N*m: how far the plan is from balancing the wrench (NaN when any entry is)."""
        from graspopt.kernels import equilibrium_residual_compiled  # numba: not at ``import graspopt``

        return float(equilibrium_residual_compiled(*_equilibrium_arrays(self)))

    @property
    def on_slip_boundary(self) -> NDArray[np.bool_]:
        """(k,) bool: each contact's margin within LIMIT_TOL of zero, on either side (layout's
        :func:`~graspopt.layout.on_slip_boundary`): slip-safe, with no reserve against more load.
        A plan with such contacts holds; :attr:`Verdict.on_slip_boundary` names them."""
        return on_slip_boundary(np.asarray(self.margins, dtype=float))

    def is_slip_safe(self, tol: float = LIMIT_TOL) -> bool:
        """True when every contact (active or passive) is inside its slip limit."""
        return bool(np.all(self.margins >= -tol))

    def within_force_limits(self, tol: float = LIMIT_TOL) -> bool:
        """True when f_min <= f_n <= f_crush at every contact."""
        lo = np.array([c.f_min for c in self.grasp.contacts])
        hi = np.array([c.f_crush for c in self.grasp.contacts])
        return bool(np.all(self.normal_forces >= lo - tol) and np.all(self.normal_forces <= hi + tol))

    def is_optimal(self) -> bool:
        """True when the solver reported an optimal solution."""
        return self.status == "optimal"

    def verdict(self, torque_limits: ArrayLike | None = None) -> Verdict:
        """Does this plan hold the object? :func:`verdict`, the rule the CLI and its JSON use."""
        return verdict(self, torque_limits=torque_limits)

    def is_held(self, torque_limits: ArrayLike | None = None) -> bool:
        """True when the plan holds: every contact inside its limits (on its slip boundary included), finite
        eps (:func:`verdict`)."""
        return verdict(self, torque_limits=torque_limits).held

    def table(self) -> str:
        """Per-contact table: index (and name, when a contact has one), f_n, |f_t|, m, eps, margin (SI units)."""
        names = ["" if n is None else n for n in self.contact_names]
        width = max(4, *(len(n) for n in names)) if any(names) else 0
        name_col = f" {'name':<{width}}" if width else ""
        lines = [f"{'#':>2}{name_col} {'model':>5} {'act':>3} {'f_n [N]':>9} {'|f_t| [N]':>9} "
                 f"{'m [N*m]':>10} {'eps':>10} {'margin':>10}"]
        for i, c in enumerate(self.grasp.contacts):
            name = f" {names[i]:<{width}}" if width else ""
            lines.append(
                f"{i:>2}{name} {c.model:>5} {'yes' if c.active else 'no':>3} {self.normal_forces[i]:9.4f} "
                f"{np.hypot(*self.tangential_forces[i]):9.4f} {self.torsional_moments[i]:10.2e} "
                f"{self.epsilon[i]:10.4g} {self.margins[i]:10.3e}"
            )
        return "\n".join(lines)


@dataclass(frozen=True)
class Verdict:
    """Whether a plan holds the object, and if not, why.

    Attributes
    ----------
    held : bool
        True when every check of :func:`verdict` passed.
    reasons : tuple of str
        One sentence per failed check (empty when held), naming the contact or joint.
    on_slip_boundary : tuple of str
        The contacts on their slip boundary (|margin| <= LIMIT_TOL), by name (``"contact i"`` for an
        unnamed one), held or not: slip-safe to the tolerance, with no reserve against more load.
    """

    held: bool
    reasons: tuple[str, ...] = ()
    on_slip_boundary: tuple[str, ...] = ()

    def __str__(self) -> str:
        text = "held" if self.held else "not held: " + "; ".join(self.reasons)
        if self.on_slip_boundary:
            text += " (on the slip boundary: " + ", ".join(self.on_slip_boundary) + ")"
        return text


def _equilibrium_arrays(plan: ForcePlan) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(G, c, wrench) of a plan as float arrays, their shapes checked against each other (the compiled
    residual reads them by G's shape)."""
    G = np.asarray(plan.grasp.G, dtype=float)
    c = np.asarray(plan.contact_vector, dtype=float)
    w = np.asarray(plan.wrench, dtype=float)
    if G.ndim != 2 or c.shape != G.shape[1:] or w.shape != G.shape[:1]:
        raise ValueError(f"plan: contact_vector shape {c.shape} and wrench shape {w.shape} do not fit the grasp's "
                         f"G {G.shape}: expected ({G.shape[-1]},) and ({G.shape[0]},)")
    return G, c, w


def verdict(plan: ForcePlan, *, torque_limits: ArrayLike | None = None,
            names: Sequence[str | None] | None = None, joint_names: Sequence[str] | None = None,
            layout: Layout | None = None) -> Verdict:
    """The one rule for "this plan holds the object" (CLI, its JSON and :meth:`ForcePlan.is_held`).

    A plan holds when all of these are true:

    - its status is not one that says it is no solution (:data:`graspopt.status.NO_SOLUTION`:
      ``"bad_input"``, ``"infeasible"``, ``"solver_error"``...: a flagged tick's fallback);
    - every number of the plan is finite, its wrench and equilibrium residual included;
    - every contact, active or passive, is inside its slip limit: margin >= -LIMIT_TOL
      (eq. 2 / eq. 10 distances, N).  A contact within LIMIT_TOL of its slip limit on either
      side is *on the slip boundary*: it holds (Coulomb friction holds at equality; the
      boundary belongs to the slip-safe set, as :func:`graspopt.analytic.classify_contact` and
      regime (a) have it), and the verdict names it in ``on_slip_boundary``;
    - every active contact has a finite error figure eps (eq. 3; on the slip boundary its
      slip term is beta / LIMIT_TOL, so this fails only for a hand-made plan);
    - f_min - LIMIT_TOL <= f_n <= f_crush + LIMIT_TOL at every contact (N);
    - equilibrium: ||G c + w||_inf <= EQUILIBRIUM_RTOL (1 + the largest |w| or |c| entry);
    - with ``torque_limits`` (N*m, one per joint) and joint torques in the plan:
      |tau_j| <= limit_j + LIMIT_TOL.

    The solver's status is not part of the rule: an ``optimal_inaccurate`` plan that
    passes every check holds (the checks are on the plan itself, not on the solver's
    claim), and an ``optimal`` one that fails a check does not.  ``names`` and
    ``joint_names`` label contacts and joints in the reasons (default: the contacts' own
    names, :attr:`ForcePlan.contact_names`, else their indices; the joints' indices).
    ``layout`` (``Layout.from_grasp(plan.grasp)``), when the caller has it, saves reading
    the contacts' parameters one by one (a ForcePlanner, every tick).
    """
    from graspopt.kernels import plan_rule_compiled  # numba: not at ``import graspopt``

    reasons: list[str] = []
    if layout is None:
        contacts = plan.grasp.contacts
        active = np.array([c.active for c in contacts], dtype=bool)
        f_min = np.array([c.f_min for c in contacts], dtype=float)
        f_crush = np.array([c.f_crush for c in contacts], dtype=float)
    else:
        active, f_min, f_crush = layout.active, layout.f_min, layout.f_crush
    per_contact = []
    for name in ("margins", "normal_forces", "epsilon"):
        value = np.asarray(getattr(plan, name), dtype=float)
        if value.shape != active.shape:  # (the compiled pass reads them by the grasp's contact count)
            raise ValueError(f"plan.{name}: shape {value.shape}, expected {active.shape} (one per contact)")
        per_contact.append(value)
    margins, normal, epsilon = per_contact
    G, c, w = _equilibrium_arrays(plan)
    # the rule's numbers in one compiled pass; the reasons are spelled out only for a failing plan
    finite, failing, residual, scale, boundary = plan_rule_compiled(c, normal, margins, epsilon, active, f_min,
                                                                    f_crush, LIMIT_TOL, G, w)
    if not finite:
        return Verdict(False, ("the plan has non-finite forces or margins",))
    if not (math.isfinite(scale) and math.isfinite(residual)):  # (c is finite here: the wrench is not)
        return Verdict(False, ("the plan's wrench is not finite",))
    if plan.status in NO_SOLUTION:
        reasons.append(f"its status is {plan.status!r}: no solution (the planner's fallback)")
    if names is None and (failing or boundary):
        names = plan.contact_names
    on_boundary: tuple[str, ...] = ()
    if boundary:
        assert names is not None
        on_boundary = tuple(str(names[i]) if i < len(names) and names[i] is not None else f"contact {i}"
                            for i in np.flatnonzero(on_slip_boundary(margins)).tolist())
    if failing:
        assert names is not None
        slips = margins < -LIMIT_TOL
        no_eps = ~slips & active & ~np.isfinite(epsilon)
        low, high = outside_force_limits(normal, f_min, f_crush)
        for i in np.flatnonzero(slips | no_eps | low | high).tolist():
            label = repr(names[i]) if i < len(names) and names[i] is not None else str(i)
            margin, f_n = float(margins[i]), float(normal[i])
            if slips[i]:
                reasons.append(f"contact {label} slips (margin {margin:.3g} N < -{LIMIT_TOL:g} N)")
            elif no_eps[i]:
                reasons.append(f"contact {label} has no finite eps (margin {margin:.3g} N, eps = {epsilon[i]:g})")
            if low[i]:
                reasons.append(f"contact {label}: f_n = {f_n:.6g} N < f_min = {f_min[i]:g} N")
            if high[i]:
                reasons.append(f"contact {label}: f_n = {f_n:.6g} N > f_crush = {f_crush[i]:g} N")
    if not residual <= EQUILIBRIUM_RTOL * scale:
        reasons.append(f"out of equilibrium by {residual:.3g} (N or N*m)")
    if torque_limits is not None and plan.joint_torques is not None:
        tau = np.abs(plan.joint_torques)
        limits = np.asarray(torque_limits, dtype=float)  # one per joint, or one for all (broadcast)
        for j in np.flatnonzero(outside_torque_limits(tau, limits)).tolist():
            joint = repr(joint_names[j]) if joint_names is not None and j < len(joint_names) else str(j)
            limit = float(np.broadcast_to(limits, tau.shape)[j])
            reasons.append(f"joint {joint}: |tau| = {tau[j]:.4g} N*m > limit {limit:.4g} N*m")
    return Verdict(not reasons, tuple(reasons), on_boundary)


@dataclass(frozen=True)
class SingleFingerPlan:
    """Result of :func:`graspopt.solve_single_finger`.

    Attributes
    ----------
    normal_force : float
        Chosen f_n, N.  F_crush when the required force is above it.
    epsilon : float
        eps of eq. 3 at the chosen f_n (inf when slipping).
    margin : float
        Signed distance from the slip boundary (eq. 2 / eq. 10).
    crush_limited : bool
        True when the unconstrained optimum f_n^ lies above F_crush, so f_n = F_crush.
    slipping : bool
        True when even F_crush cannot keep the contact slip-safe.
    status : str
        Solver status (``"optimal"``, or ``"infeasible"`` when slipping).
    solve_time : float
        Wall time, s.
    """

    normal_force: float
    epsilon: float
    margin: float
    crush_limited: bool
    slipping: bool
    status: str
    solve_time: float
