"""ForcePlanner: plan_forces' problem built once, re-solved every control tick.

:func:`graspopt.plan_forces` formulates its SOCP in cvxpy on every call (tens
of ms).  A hand's control loop re-plans at 300-1000 Hz with a new external
wrench and a new contact geometry each tick (the fingertip sensors re-estimate
the contact points and normals), while the number of contacts, their models
and parameters stay fixed.  ForcePlanner builds the conic data for that layout
once and, per tick, only overwrites the numbers that change (grip transform,
wrench, torque map) before calling the solver directly.  See
:class:`ForcePlanner` for the backends, the tie-break stage, the deadline and the
never-raise contract of :meth:`ForcePlanner.solve`.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from graspopt._linalg import same_bits
from graspopt._validate import MAX_MAGNITUDE, positive, real_array, real_or_why, shown
from graspopt.certificate import Certificate, Certifier
from graspopt.contact import Contact
from graspopt.exceptions import SolverError
from graspopt.grasp import Grasp
from graspopt.kernels import grip_transform_compiled, tick_input_figures
from graspopt.layout import ContactFigures, Layout
from graspopt.problem import build_program
from graspopt.solution import ForcePlan, verdict
from graspopt.solvers import make_backend
from graspopt.solvers.base import SECOND_OPINION_ROUNDS, certified_optimum
from graspopt.solvers.qp import DEFAULT_FACETS
from graspopt.status import (
    ACCEPTED,
    DEADLINE,
    FLAGGED,
    INFEASIBLE,
    INFEASIBLE_INACCURATE,
    OBJECTIVES,
    OPTIMAL,
    OPTIMAL_INACCURATE,
)

__all__ = ["DEADLINE_BASE", "DEADLINE_PER_CONTACT", "DEADLINE_RESERVE", "ForcePlanner", "FLAGGED_STATUSES",
           "default_deadline"]

FloatArray = NDArray[np.float64]

#: :data:`graspopt.status.FLAGGED` (a plan that is not a solution), under the name callers import.
FLAGGED_STATUSES = FLAGGED

#: ``deadline="auto"``: DEADLINE_BASE + DEADLINE_PER_CONTACT * k seconds for k contacts
#: (:func:`default_deadline`; docs/closed_loop.md, "Deadline", has the measurements behind it)
DEADLINE_BASE = 2e-3
DEADLINE_PER_CONTACT = 0.75e-3
#: the fraction of the deadline left for the work after the solver's last run (the polish, the
#: checks, the plan and its verdict): the solver's runs are budgeted to end by (1 - this) * deadline
DEADLINE_RESERVE = 0.2


def default_deadline(k: int) -> float:
    """ForcePlanner's default deadline for a grasp of ``k`` contacts, s: DEADLINE_BASE +
    DEADLINE_PER_CONTACT * k (5 ms for 4 contacts), the cost of an iteration being linear in k."""
    return DEADLINE_BASE + DEADLINE_PER_CONTACT * k


class _TickGrasp(Grasp):
    """A Grasp made from one tick's arrays; its Contact objects are built on first use.

    ForcePlanner makes one per tick for the plan it returns; most ticks never look at
    the contacts (building them cost ~6 us a tick for 4 contacts, measured), and ``positions``,
    ``normals`` and ``frames`` come straight from the arrays.
    """

    _tick: tuple[FloatArray, FloatArray, FloatArray, list[dict[str, Any]]]

    @cached_property
    def contacts(self) -> tuple[Contact, ...]:  # type: ignore[override]
        p, n, f, templates = self._tick
        out = []
        for i, d in enumerate(templates):
            c = object.__new__(Contact)
            c.__dict__.update(d)
            position, normal, frame = p[i].copy(), n[i].copy(), f[i].copy()
            for arr in (position, normal, frame):
                arr.flags.writeable = False
            c.__dict__.update(position=position, normal=normal, frame=frame)
            out.append(c)
        return tuple(out)

    def __len__(self) -> int:
        return len(self._tick[3])

    @property
    def positions(self) -> FloatArray:
        return self._tick[0].copy()

    @property
    def normals(self) -> FloatArray:
        return self._tick[1].copy()

    @property
    def frames(self) -> FloatArray:
        return self._tick[2].copy()


_MAX_SQUARED = MAX_MAGNITUDE**2
_NO_ROWS = np.zeros((0, 3))  # tick_input_figures' stand-ins for inputs a tick leaves out
_NO_VALUES = np.zeros(0)


class ForcePlanner:
    """A grasp-force planner built once for a contact layout and re-solved per control tick.

    Parameters
    ----------
    grasp : Grasp
        The contacts (their number, models, mu, K', F_nom, F_crush, f_min, alpha,
        beta, active flags are fixed for the planner's life) and the initial
        geometry; ``solve`` may replace positions and normals every call.
    objective : {"minmax", "sum", "min_normal"}
        As :func:`graspopt.plan_forces`.  The QP backend supports "minmax" only.
    backend : str
        ``"native"`` (default): plan_forces' cone program (:mod:`graspopt.problem`) solved by
        graspopt's own compiled interior-point method (:mod:`graspopt.solvers.ipm`: the KKT
        system factorised per contact block and a small Schur complement, cost linear in the
        number of contacts, infeasibility with a certificate); every answer is certified
        (equilibrium, limits, the bound) or re-solved by Clarabel (``backend.fallbacks`` counts
        them).  Each tick's kernel starts from the last certified answer (``backend.warm_start``,
        on by default: far fewer iterations than a cold start on a control loop's ticks).  The
        engine of :func:`graspopt.plan_batch`.  On new, unrelated geometry every call it is a little
        slower than "clarabel" (``graspopt bench`` measures both; the last run's numbers are in
        benchmarks/README.md), and faster on a control loop's slowly varying ticks, where the warm
        start pays (docs/theory.md, section 7).  numba compiles it on first use (once per
        installation, then cached; the README's "Install and quick start" gives the time).
        ``"clarabel"``: the same cone program assembled once as sparse conic data with a fixed
        pattern and solved by calling Clarabel directly (``solver.update`` of A's values and b
        each tick; Clarabel is an interior-point method, so there is no warm start of the
        iterate).  Same optimum as plan_forces; no compilation.
        ``"qp"`` / ``"qp:osqp"``: a QP on one persistent ``osqp.OSQP`` object (set up
        once, per tick ``update`` of A's values and the bounds, warm-started);
        ``"qp:daqp"``: one persistent DAQP model (dual active-set, the exact QP
        optimum, the fastest QP path); ``"qp:proxqp"``: one persistent ProxQP
        dense QP; ``"qp:<solver>"``: any other installed qpsolvers solver,
        through qpsolvers every tick.  Polyhedral inner approximation of the
        limit surface, slip-safe for the true conic surface, in equilibrium to
        machine precision; a sum-of-squares objective, so its worst eps is
        higher than the SOCP's (``graspopt bench``'s quality section measures the median
        loss with OSQP's loose solve and DAQP's exact one; the last run's numbers are in
        benchmarks/README.md); see
        :mod:`graspopt.solvers.qp` for which path each string takes and why.
    tie_break : bool, default True
        "clarabel" and "native", "minmax" only.  True: minimise t + w_tb R(x) in one solve, R the
        squared distance from the nominal plan (plan_forces' second-stage
        distance) and w_tb from :class:`graspopt.problem.TieBreakScale` (5e-5 times the
        optimum, calibrated by a pure min-max solve on the first tick): a unique plan
        whose max eps is the min-max optimum within 1e-6 relative (the tests hold it
        to that against plan_forces; docs/decisions.md has the measurements).
        plan_forces reaches its plan in two solves (min t, then the nearest plan at
        level t* (1 + 2e-7)); the two plans differ by the
        slack that level allows (measured up to 1.8e-2 N).
        False: min t only, the same optimum; when it is not unique (the
        non-worst contacts have slack) the plan is whichever optimal plan the
        interior-point method ends at.  Both cost one solve per tick.
    hand, q : graspopt.robot.Hand and its configuration, optional
        Add |T(q) c| <= hand.torque_limits (T = ``hand.torque_map(q, grasp)``)
        as linear rows and fill ``joint_torques``; ``solve(..., q=...)`` takes the
        tick's configuration (default: the last one given).
    facets : int, default 16
        QP backend: facets of the inscribed polygon of each tangential disc
        (:data:`graspopt.solvers.qp.DEFAULT_FACETS`).  ``facets``, ``regularization`` and
        ``solver_options`` are QP options: "native" and "clarabel" refuse them (ValueError).
    regularization : float, optional
        QP backend: weight of the distance-from-nominal term (default 10 with OSQP,
        :data:`graspopt.solvers.qp.DEFAULT_REGULARIZATION` otherwise: the adapter's
        ``default_regularization``).
    solver_options : dict, optional
        QP backend: extra keyword arguments for the qpsolvers solver.
    deadline : float, "auto" or None, default None
        "native" and "clarabel": the wall time, s, within which :meth:`solve` returns (for a
        control loop; a deadline makes which ticks are solved depend on the machine's speed).  Each
        solver run gets the time left before ``(1 - DEADLINE_RESERVE) * deadline`` (the rest is for
        the checks after it): the native kernel as an iteration limit (the time left over its
        measured cost per iteration; compiled code cannot be interrupted), Clarabel as its
        ``time_limit``, the native solver's Clarabel fallback also an iteration budget of its own
        (:data:`graspopt.solvers.native.FALLBACK_ITERATIONS`).  A tick that cannot finish is
        ``"deadline"``: the last good plan, flagged (never held: :func:`graspopt.solution.verdict`),
        ``info["reason"]`` saying so; the next tick with time enough solves normally.
        ``"auto"``: :func:`default_deadline` (5 ms for 4 contacts, 0.75 ms more a contact) for
        those two backends, None for the QP backends, which take no deadline (their solvers'
        own iteration limits bound them): a number with a QP backend is a ValueError.  None (the
        default): no deadline, every solve runs to its end, reproducibly (the cvxpy diagnosis of a
        tick at the load limit, ``info["reason"] == "at_load_limit"``, 10-50 ms, runs only then).
        With a deadline the constructor loads the kernel, measures an iteration and builds the
        fallback solver; a process's first ticks may still load a few compiled functions from
        numba's cache (~10-20 ms, once a process), which no budget bounds.

    Notes
    -----
    ``solve`` never raises for input of the right shapes.  Non-finite numbers
    (wrench, positions, normals, q), a zero normal, an infeasible problem or a
    solver failure give a ForcePlan whose ``status`` is ``"bad_input"``,
    ``"infeasible"`` or ``"solver_error"`` (``is_optimal()`` False), whose
    contact vector is a safe fallback: the last good plan's local contact
    vector (each finger keeps its last command in its contact frame) or zeros
    before the first good plan, ``info["fallback"]`` saying which, and
    ``info["reason"]`` / ``info["solver_status"]`` saying why.  A bad-input plan
    carries the last valid geometry.  :meth:`solve_checked` raises instead.
    Entries that are not real numbers (bools, complex numbers, strings, 10**400) are
    ``"bad_input"`` too, named in ``info["reason"]``.  Wrong shapes raise ValueError; bad
    constructor arguments raise ValueError; a QP solver that cannot set up its problem raises
    :class:`graspopt.SolverError`.
    """

    def __init__(
        self,
        grasp: Grasp,
        objective: str = "minmax",
        backend: str = "native",
        *,
        tie_break: bool = True,
        hand: object | None = None,
        q: ArrayLike | None = None,
        facets: int = DEFAULT_FACETS,
        solver_options: dict[str, Any] | None = None,
        regularization: float | None = None,
        deadline: float | Literal["auto"] | None = None,
    ) -> None:
        if not isinstance(grasp, Grasp):
            raise ValueError(f"grasp={grasp!r}: must be a graspopt.Grasp")
        if len(grasp) == 0:
            raise ValueError("grasp has no contacts: nothing to plan")
        if objective not in OBJECTIVES:
            raise ValueError(f"objective={objective!r}: must be one of {OBJECTIVES}")
        if not isinstance(tie_break, bool | np.bool_):
            raise ValueError(f"tie_break={shown(tie_break)}: must be True or False")
        self.objective = objective
        self.layout = Layout.from_grasp(grasp)
        self._hand = hand
        self._q: FloatArray | None = None
        self._limits: FloatArray | None = None
        n_torque = 0
        if hand is not None:
            if q is None:
                raise ValueError("q=None: planning with a hand needs its joint configuration q")
            for attr in ("torque_map", "torque_limits", "nv"):
                if not hasattr(hand, attr):
                    raise ValueError(f"hand={hand!r}: has no {attr!r} (expected a graspopt.robot.Hand)")
            self._q = self._check_q(q)
            self._limits = np.asarray(hand.torque_limits, dtype=np.float64)  # type: ignore[attr-defined]
            n_torque = int(hand.nv)  # type: ignore[attr-defined]
        elif q is not None:
            raise ValueError("q given without hand: joint limits need the hand model")
        self.backend = make_backend(
            backend, self.layout, objective, n_torque=n_torque, tie_break=bool(tie_break), facets=facets,
            solver_options=solver_options, Gs=grasp.G * self.layout.scale, regularization=regularization,
        )
        self.backend_name = self.backend.name
        self.tie_break = bool(self.backend.tie_break)
        # graspopt's own proof of each answer, on its own copy of the cone program (a QP backend solves
        # another problem: its plans carry the cone program's bound, which measures what the facets cost)
        self._certifier = Certifier(build_program(self.layout, objective, n_torque=n_torque))
        self._deadline = self._check_deadline(deadline, len(grasp))
        self._origin_arr = np.asarray(grasp.origin, dtype=float)
        self._template_dicts = [dict(c.__dict__) for c in grasp.contacts]
        # a tick's grasp: the template's attributes but its own G and (lazy) contacts
        self._grasp_dict = {key: v for key, v in grasp.__dict__.items() if key not in ("contacts", "G")}
        self._grasp = grasp
        self._Gs = grasp.G * self.layout.scale
        self._frames = grasp.frames
        self._normals = grasp.normals
        self._positions = grasp.positions
        self._last_c: FloatArray | None = None
        self._figures: tuple[FloatArray, FloatArray, ContactFigures] | None = None
        self._geometry(self._positions, self._normals)  # (loads the compiled grip transform now, not in a tick)
        if self._deadline is not None:
            self._prepare_deadline()

    def _prepare_deadline(self) -> None:
        """What the first tick under a deadline would otherwise pay for, now: the backend's and its second
        opinions' (Backend.prepare_deadline) and the tick's own compiled functions (its input check, the hand's
        torque map, a plan, its verdict, its certificate)."""
        Ts = None
        if self._hand is not None:
            Ts = np.asarray(self._hand.torque_map(self._q, self._grasp)) * self.layout.scale  # type: ignore[attr-defined]
        self.backend.prepare_deadline(self._Gs, Ts, self._limits)
        for backend in self.backend.second_opinions({}):
            backend.prepare_deadline(self._Gs, Ts, self._limits)
        tick_input_figures(np.zeros(6), _NO_ROWS, _NO_ROWS, _NO_VALUES)
        plan = self._plan(self._grasp, self._frames, np.zeros(6), np.zeros(self.layout.n_vars), "optimal",
                          time.perf_counter(), {}, None)
        verdict(plan, layout=self.layout)
        # the certificate's compiled functions (seen: the first tick under a deadline 21 ms over it, loading them)
        nominal = np.zeros(self.layout.n_vars)
        nominal[self.layout.fn_index] = self.layout.f_nom  # (every contact at F_nom: finite figures)
        self._certifier.fill(self._Gs, np.zeros(6), Ts, self._limits)
        self._certifier.optimal(nominal)

    # -- properties -------------------------------------------------------------------------
    @property
    def grasp(self) -> Grasp:
        """The current geometry (the last valid positions and normals given)."""
        return self._grasp

    @property
    def deadline(self) -> float | None:
        """The wall time within which :meth:`solve` returns, s (None: no deadline); settable between
        ticks (a number, "auto" or None, as the constructor's ``deadline``)."""
        return self._deadline

    @deadline.setter
    def deadline(self, value: float | Literal["auto"] | None) -> None:
        had = self._deadline
        self._deadline = self._check_deadline(value, self.layout.k)
        if self._deadline is None:
            self.backend.deadline_at = None
        elif had is None:
            self._prepare_deadline()

    def __repr__(self) -> str:
        return (f"ForcePlanner({len(self.layout.soft)} contacts, objective={self.objective!r}, "
                f"backend={self.backend_name!r}, tie_break={self.tie_break}, deadline={self._deadline!r})")

    def _check_deadline(self, deadline: object, k: int) -> float | None:
        """The constructor's ``deadline`` as seconds or None; ValueError for anything else."""
        keeps = self.backend.keeps_deadline
        if deadline is None:
            return None
        if isinstance(deadline, str) and deadline == "auto":
            return default_deadline(k) if keeps else None
        if isinstance(deadline, str):
            raise ValueError(f"deadline={deadline!r}: must be a number of seconds > 0, 'auto' or None")
        value = positive("deadline", deadline, "s")
        if not keeps:
            raise ValueError(f"deadline={shown(deadline)}: backend={self.backend_name!r} keeps no deadline (its "
                             "solver's own iteration limits bound it); use 'auto' or None")
        return value

    # -- input ------------------------------------------------------------------------------
    def _check_q(self, q: ArrayLike) -> FloatArray:
        return self._q_shaped(real_array("q", q).reshape(-1))

    def _q_shaped(self, arr: FloatArray) -> FloatArray:
        """``arr`` (a flat float array) if it has the hand's nq entries, else ValueError."""
        nq = getattr(self._hand, "nq", None)
        if nq is not None and arr.shape != (int(nq),):
            raise ValueError(f"q: shape {arr.shape}, expected ({int(nq)},)")
        return arr

    @staticmethod
    def _shaped(value: ArrayLike, shape: tuple[int, ...], name: str) -> tuple[FloatArray, str | None]:
        """(``value`` as a float array of ``shape``, None), or (NaNs of ``shape``, why it cannot be
        planned) for entries that are not real numbers (bools, complex numbers, strings, 10**400:
        :func:`graspopt._validate.real_or_why`, a dtype-kind test on a float array): a flagged tick,
        never an exception.  ValueError for a wrong shape."""
        try:
            raw, why = real_or_why(value)
        except ValueError as exc:
            raise ValueError(f"{name}={shown(value)}: must be numbers of shape {shape}") from exc.__cause__
        if raw.shape != shape:
            if raw.size != math.prod(shape):
                raise ValueError(f"{name}: shape {raw.shape}, expected {shape}")
            raw = raw.reshape(shape)
        if why is not None:
            return np.full(shape, np.nan), f"{name} must be {why}"
        return raw, None

    # -- geometry ---------------------------------------------------------------------------
    def _geometry(self, positions: FloatArray, normals: FloatArray) -> tuple[Grasp, FloatArray, FloatArray]:
        """Grasp, scaled G and frames for new positions/normals, without re-validation.

        Equivalent to ``Grasp.from_arrays(positions, normals, contacts, origin)`` (a
        test checks it) at a fraction of the cost: the inputs were checked finite
        and non-zero by the caller, the contact parameters when the planner was built.
        """
        frames = np.empty((self.layout.k, 3, 3))
        G = np.empty((6, self.layout.n_vars))
        grip_transform_compiled(positions, normals, self._origin_arr, self.layout.soft, self.layout.offsets, frames, G)
        n = frames[:, :, 2].copy()
        Gs = G * self.layout.scale
        grasp = object.__new__(_TickGrasp)
        grasp.__dict__.update(self._grasp_dict)
        grasp.__dict__.update(G=G, _tick=(positions.copy(), n, frames.copy(), self._template_dicts))
        return grasp, Gs, frames

    def _true_objective(self, x: FloatArray) -> float:
        """The true max eps of a scaled solution (Layout.max_eps), strictly: inf when any contact,
        passive ones included, is outside its limit surface (an "almost solved" tie-break can be)."""
        c = self.layout.scale * x
        figures = self.layout.figures(c)
        self._figures = (x.copy(), c, figures)  # the plan of this x reuses them (solve)
        return self.layout.max_eps(figures, tolerance=0.0)

    def _plan(
        self, grasp: Grasp, frames: FloatArray, w: FloatArray, c: FloatArray, status: str,
        start: float, info: dict[str, object], tau: FloatArray | None, figures: ContactFigures | None = None,
    ) -> ForcePlan:
        return ForcePlan.from_contact_vector(
            grasp, w, c, status=status, solve_time=time.perf_counter() - start,
            objective_name=self.objective, joint_torques=tau, info=info, layout=self.layout,
            frames=frames, figures=figures,
        )

    def _fallback(self, grasp: Grasp, frames: FloatArray, w: FloatArray, status: str, start: float,
                  info: dict[str, object]) -> ForcePlan:
        if self._last_c is not None:
            c, info["fallback"] = self._last_c.copy(), "last_good"
        else:
            c, info["fallback"] = np.zeros(self.layout.n_vars), "zeros"
        return self._plan(grasp, frames, w, c, status, start, info, None)

    def _at_load_limit(self, grasp: Grasp, w: FloatArray, info: dict[str, object]) -> None:
        """A flagged SOCP plan of a wrench within diagnosis.AT_LOAD_LIMIT_RTOL of the grasp's load capacity
        says so: info["reason"] = "at_load_limit" and info["capacity_ratio"] (plan_forces' rule,
        diagnosis.note_load_limit: one load_capacity solve, ~10-25 ms, on flagged ticks only, never on a
        certificate of infeasibility; bare grasps; without a deadline only)."""
        if self.objective != "minmax" or self._hand is not None or self.backend_name not in ("native", "clarabel") \
                or self._deadline is not None:  # (a cvxpy solve, 10-50 ms: no deadline could hold it)
            return
        from graspopt.diagnosis import note_load_limit  # cvxpy: only on this path

        try:
            note_load_limit(grasp, w, info)
        except Exception:  # noqa: BLE001 - never raise in the loop: the plan stays flagged without it
            return

    # -- public -----------------------------------------------------------------------------
    def solve(
        self,
        wrench: ArrayLike,
        positions: ArrayLike | None = None,
        normals: ArrayLike | None = None,
        q: ArrayLike | None = None,
    ) -> ForcePlan:
        """Plan for one tick: external wrench, optionally new contact geometry and joint configuration.

        Parameters
        ----------
        wrench : (6,) array_like
            External wrench on the object [N, N*m], moments about the grasp's origin.
        positions, normals : (k, 3) array_like, optional
            New contact points (m) and inward normals (normalised here), world
            frame; the current ones when omitted.  The local frames follow
            :func:`graspopt.contact.tangent_basis` of the new normals.
        q : (nq,) array_like, optional
            With a hand: this tick's joint configuration (default: the last one).

        Returns
        -------
        ForcePlan
            As plan_forces; ``info`` has ``backend``, ``iterations``,
            ``t`` (the solver's bound on max eps; ``unique`` and ``tie_break_weight``
            with the tie-break, ``refined`` after a re-solve).  Never raises for
            right-shaped input: see the class notes for the flagged statuses.
        """
        start = time.perf_counter()
        k = self.layout.k
        w, bad = self._shaped(wrench, (6,), "wrench")
        w = np.array(w)  # a copy: the plan keeps it
        P = N = qq = None
        if positions is not None:
            P, why = self._shaped(positions, (k, 3), "positions")
            bad = bad or why
        if normals is not None:
            N, why = self._shaped(normals, (k, 3), "normals")
            bad = bad or why
        if q is not None:
            if self._hand is None:
                raise ValueError("q given but the planner was built without a hand")
            qq, why = self._shaped(q, (np.size(q),), "q")
            qq = self._q_shaped(qq)  # (real numbers already: _shaped checked them)
            bad = bad or why
        grasp, Gs, frames = self._grasp, self._Gs, self._frames
        if bad is not None:  # not real numbers: flagged before any of them is looked at
            return self._fallback(grasp, frames, w, "bad_input", start, {"reason": bad})
        # one finite sum of squares proves every input finite and plannable (the usual tick);
        # else find the culprit.  Magnitudes above _validate.MAX_MAGNITUDE (1e12 N, N*m, m, rad)
        # are refused here: they cannot be planned at LIMIT_TOL (N).  Normals only need to be
        # finite and non-zero (a huge one is scaled down in the compiled geometry).  No NumPy
        # warning may reach the console from a control loop.
        total, smallest, normals_finite = tick_input_figures(
            w, _NO_ROWS if P is None else P, _NO_ROWS if N is None else N, _NO_VALUES if qq is None else qq)
        if total <= _MAX_SQUARED and smallest >= 1e-24 and normals_finite:
            pass
        elif not np.all(np.isfinite(w)):
            bad = "wrench is not finite"
        elif P is not None and not np.all(np.isfinite(P)):
            bad = "positions are not finite"
        elif N is not None and not np.all(np.isfinite(N)):
            bad = "normals are not finite"
        elif smallest < 1e-24:
            bad = "a normal is zero"
        elif qq is not None and not np.all(np.isfinite(qq)):
            bad = "q is not finite"
        else:
            bad = f"an input's magnitude exceeds {MAX_MAGNITUDE:g} (N, N*m, m or rad): it cannot be planned"
        if bad is not None:
            return self._fallback(grasp, frames, w, "bad_input", start, {"reason": bad})
        if P is not None or N is not None:
            grasp, Gs, frames = self._geometry(self._positions if P is None else P,
                                               self._normals if N is None else N)
            self._grasp, self._Gs, self._frames = grasp, Gs, frames
            if P is not None:
                self._positions = P.copy()
            if N is not None:
                self._normals = frames[:, :, 2].copy()
        if qq is not None:
            self._q = qq
        Ts = T = None
        if self._hand is not None:
            try:
                T = np.asarray(self._hand.torque_map(self._q, grasp))  # type: ignore[attr-defined]
            except Exception as exc:  # noqa: BLE001 - never raise in the loop
                return self._fallback(grasp, frames, w, "bad_input", start,
                                      {"reason": f"torque_map failed: {exc}"})
            Ts = T * self.layout.scale
        deadline = self._deadline
        if deadline is not None:
            self.backend.deadline_at = start + (1.0 - DEADLINE_RESERVE) * deadline
        result = self.backend.solve(Gs, w, Ts, self._limits,
                                    true_eps=self._true_objective)
        info = result.info
        if result.status == DEADLINE and deadline is not None:
            info["solver_reason"] = info.get("reason")
            info["reason"] = (f"deadline: no plan within the deadline of {deadline * 1e3:.3g} ms "
                              f"({time.perf_counter() - start:.3g} s spent)")
            info["solver_status"] = result.status
            return self._fallback(grasp, frames, w, DEADLINE, start, info)
        if result.status not in ("optimal", "infeasible"):  # a certificate of infeasibility needs no capacity
            self._at_load_limit(grasp, w, info)
        if result.status not in ACCEPTED or result.x is None:
            info["solver_status"] = result.status
            flag = "infeasible" if result.status.startswith("infeasible") else "solver_error"
            plan = self._fallback(grasp, frames, w, flag, start, info)
            return self._proof_of_infeasibility(plan, Gs, w, Ts) if flag == "infeasible" else plan
        plan, checked = self._checked_plan(result.x, result.status, info, grasp, frames, w, T, start)
        if not checked.held:
            info["solver_status"] = result.status
            checks = "solver returned a plan that fails its checks: " + "; ".join(checked.reasons)
            if info.get("reason") == "at_load_limit":
                info["solver_reason"] = checks
            else:
                info["reason"] = checks
                if result.status == "optimal":
                    self._at_load_limit(grasp, w, info)
            return self._fallback(grasp, frames, w, "solver_error", start, info)
        self._last_c = plan.contact_vector
        plan = self._proof_of_optimality(plan, Gs, w, Ts)
        if plan.status == OPTIMAL or plan.certificate is None or self.backend_name.startswith("qp"):
            return plan
        return self._second_opinion(plan, grasp, frames, Gs, w, T, Ts, start)

    def _checked_plan(self, x: FloatArray, status: str, info: dict[str, object], grasp: Grasp, frames: FloatArray,
                      w: FloatArray, T: FloatArray | None, start: float) -> tuple[ForcePlan, Any]:
        """The plan of a backend's answer ``x`` (scaled) and its verdict: a plan is returned only when it passes
        the one rule (solution.verdict: every limit, equilibrium to EQUILIBRIUM_RTOL, finite eps)."""
        cached, self._figures = self._figures, None
        # the answer's own c and figures were computed by its check (_true_objective): kept
        if cached is not None and same_bits(cached[0], x):
            _x, c, figures = cached
        else:
            c, figures = self.layout.scale * x, None
        tau = T @ c if T is not None else None
        plan = self._plan(grasp, frames, w, c, status, start, info, tau, figures)
        return plan, verdict(plan, torque_limits=self._limits, layout=self.layout)

    def _second_opinion(self, plan: ForcePlan, grasp: Grasp, frames: FloatArray, Gs: FloatArray, w: FloatArray,
                        T: FloatArray | None, Ts: FloatArray | None, start: float) -> ForcePlan:
        """A plan the certificate could not prove optimal, given the other ways to the optimum in turn, each
        answer checked by the same verdict and certificate: the active set's Newton steps from the plan
        itself (solvers.base.certified_optimum, with the hand's torque rows; min-max), then the backend's
        second opinions (Backend.second_opinions: the native backend's Clarabel fallback, the pure min-max
        program without the tie-break), then, without a deadline, plan_forces.  The first proven plan is
        returned (``info["second_opinion"]`` names it,
        ``info["first_opinion"]`` keeps the first answer's status and gap), else the first plan, flagged as it
        was.  Near the load limit only: a solver's bound t above the optimum, or the tie-break's thin level
        set, leaves a plan that meets its own bound but not the optimum.  Within the deadline, if any."""
        cert = plan.certificate
        first = {"status": plan.info.get("kernel_status", plan.info.get("native_status", plan.status)),
                 "certificate_gap": cert.relative_gap if isinstance(cert, Certificate) else None}
        tried: list[str] = []

        def accepted(x: FloatArray | None, info: dict[str, object], name: str) -> ForcePlan | None:
            tried.append(name)
            if x is None:
                return None
            info.update(backend=self.backend_name, second_opinion=name, first_opinion=first)
            candidate, checked = self._checked_plan(x, OPTIMAL, info, grasp, frames, w, T, start)
            if not checked.held:
                return None
            candidate = self._proof_of_optimality(candidate, Gs, w, Ts)
            return candidate if candidate.status == OPTIMAL else None

        deadline_at = self.backend.deadline_at
        if self.objective == "minmax":
            x0 = plan.contact_vector / self.layout.scale
            # (more Newton rounds than a tick's first try: a limit the set's optimum breaks joins the set, and
            # Newton's method starts again from that infeasible point)
            found = certified_optimum(x0, plan.objective, Gs, w, self.layout, self._true_objective,
                                      deadline=deadline_at, rounds=SECOND_OPINION_ROUNDS, Ts=Ts,
                                      torque_limits=self._limits)
            if found is None:
                tried.append("active_set")
            elif proven := accepted(found[0], {"t": found[1], "active_set": True, "unique": False}, "active_set"):
                self._last_c = proven.contact_vector
                return proven
        for backend in self.backend.second_opinions(plan.info):
            if deadline_at is not None and time.perf_counter() >= deadline_at:
                break
            backend.deadline_at = deadline_at
            result = backend.solve(Gs, w, Ts, self._limits, true_eps=self._true_objective)
            name = backend.name if backend.tie_break or not self.tie_break else f"{backend.name} (pure min-max)"
            if result.status not in ACCEPTED:
                tried.append(name)
                if result.status == DEADLINE:
                    break
            elif proven := accepted(result.x, result.info, name):
                self._last_c = proven.contact_vector
                return proven
        if deadline_at is None and self.objective == "minmax":
            # last, without a deadline only: plan_forces' cvxpy model (the slowest opinion; seen near the load limit:
            # its plan proven where the active set's KKT point of the same optimum was not, 1.2e-9 apart)
            x = self._plan_forces_opinion(grasp, w)
            if x is None:
                tried.append("plan_forces")
            elif proven := accepted(x, {"unique": False}, "plan_forces"):
                self._last_c = proven.contact_vector
                return proven
        plan.info["second_opinions"] = tried
        return plan

    def _plan_forces_opinion(self, grasp: Grasp, w: FloatArray) -> FloatArray | None:
        """plan_forces' proven min-max plan of this tick (scaled x), or None (it raised, or is not proven)."""
        from graspopt.planner import plan_forces  # cvxpy: only on this path

        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # (nothing reaches the console from a control loop)
                answer = plan_forces(grasp, w, hand=self._hand, q=self._q)  # type: ignore[arg-type]
        except Exception:  # noqa: BLE001 - never raise in the loop: the plan stays flagged without it
            return None
        if answer.status != OPTIMAL:
            return None
        return answer.contact_vector / self.layout.scale

    def _proof_of_optimality(self, plan: ForcePlan, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None
                             ) -> ForcePlan:
        """The plan with its certificate (graspopt.certificate): "optimal" only when the checked lower bound
        proves it within CERTIFY_RTOL of the optimum; else "optimal_inaccurate", with the gap in
        ``info["certificate_gap"]`` and ``info["reason"] = "not_certified"``."""
        self._certifier.fill(Gs, w, Ts, self._limits)
        cert = self._certifier.optimal(plan.contact_vector)
        status = plan.status
        if self.backend_name.startswith("qp"):
            # the QP solver's status is about its own problem (the limit surface as facets): kept; the
            # certificate's gap is how far the plan is from the cone program's optimum
            plan.info["certified"] = "own_problem"
        elif status == OPTIMAL and not cert.proven:
            status = OPTIMAL_INACCURATE
            plan.info.update(reason="not_certified", certificate_gap=cert.relative_gap)
        return dataclasses.replace(plan, status=status, certificate=cert)

    def _proof_of_infeasibility(self, plan: ForcePlan, Gs: FloatArray, w: FloatArray, Ts: FloatArray | None
                                ) -> ForcePlan:
        """A flagged "infeasible" tick with graspopt's Farkas certificate (from the solver's, ``info["farkas_y"]``,
        or its own); "infeasible_inaccurate" when none could be proven.  ``info["infeasible_because"]``:
        the rows that carry it."""
        self._certifier.fill(Gs, w, Ts, self._limits)
        y = plan.info.pop("farkas_y", None)
        cert = self._certifier.infeasible(y if isinstance(y, np.ndarray) else None)
        plan.info["infeasible_because"] = list(cert.reasons)
        status = INFEASIBLE if cert.proven else INFEASIBLE_INACCURATE
        return dataclasses.replace(plan, status=status, certificate=cert)

    def solve_checked(
        self,
        wrench: ArrayLike,
        positions: ArrayLike | None = None,
        normals: ArrayLike | None = None,
        q: ArrayLike | None = None,
    ) -> ForcePlan:
        """As :meth:`solve`, but raise like plan_forces instead of returning a flagged plan.

        Raises
        ------
        ValueError
            Non-finite input or a zero normal ("bad_input").
        SolverError
            No plan within the deadline ("deadline").
        InfeasibleGraspError
            No plan (or the solver failed): the reason from
            :func:`graspopt.diagnosis.diagnose_infeasibility` (cvxpy, only on this path).
        """
        from graspopt.diagnosis import diagnose_infeasibility  # cvxpy: only on this path

        plan = self.solve(wrench, positions, normals, q)
        if plan.status == "bad_input":
            raise ValueError(f"bad input: {plan.info.get('reason')}")
        if plan.status == DEADLINE:
            raise SolverError(str(plan.info.get("reason")))
        if plan.status in FLAGGED:
            T = None
            if self._hand is not None:
                T = np.asarray(self._hand.torque_map(self._q, plan.grasp))  # type: ignore[attr-defined]
            raise diagnose_infeasibility(plan.grasp, plan.wrench,
                                         str(plan.info.get("solver_status", plan.status)), T,
                                         self._limits)
        return plan
