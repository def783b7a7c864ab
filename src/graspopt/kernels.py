"""Compiled per-tick steps around the solver (numba): the geometry before it, the polish after it.

- :func:`grip_transform_compiled`: contact frames and the grip transform, by the same rules
  as :func:`graspopt.contact.tangent_frames` (t1 from the world axis least aligned with n,
  t2 = n x t1) and :func:`graspopt.grasp.grip_transform` (the column layout of G), in one
  call: ForcePlanner's per-tick geometry and :func:`graspopt.plan_batch`'s per grasp
  geometry.  A test checks both against the Python functions.
- :func:`polish_compiled` and its parts: a solver's answer put exactly onto equilibrium and
  back inside the slip floors and normal-force limits (:func:`graspopt.solvers.base.polish`
  documents the rule; every backend and plan_batch call it).
- :func:`contact_figures_compiled`: one plan's per-contact figures (slip margins, eps), the
  arithmetic of :mod:`graspopt.analytic` to the bit (:meth:`graspopt.layout.Layout.figures`).
- :func:`singular_values_compiled`: a small matrix's singular values (one-sided Jacobi): plan_batch's
  full-rank test of each grip transform.
- :func:`torque_map_compiled`: a hand's torque map T from its fingertip Jacobians
  (:meth:`graspopt.robot.HandState.torque_map`).
- :func:`plan_rule_compiled`, :func:`equilibrium_residual_compiled`: the numbers the one rule
  (:func:`graspopt.solution.verdict`) decides on; :func:`tick_input_figures`: ForcePlanner's test
  that a tick's inputs are plannable.
"""

from __future__ import annotations

import math

import numpy as np

from graspopt._jit import njit
from graspopt.contact import unit_frame

__all__ = [
    "contact_figures_compiled", "equilibrium_residual_compiled", "force_limits_missed_compiled",
    "grip_transform_compiled", "max_eps_compiled", "moved_beyond", "plan_rule_compiled", "polish_compiled",
    "project_equilibrium_compiled", "singular_values_compiled", "slack_weights_compiled", "slip_slack_compiled",
    "tick_input_figures",
    "torque_limits_missed_compiled", "torque_map_compiled", "world_wrenches_compiled",
]


#: contact.unit_frame compiled: the frames of the per-tick geometry are those of Contact and Grasp
_unit_frame = njit(cache=True, error_model="numpy")(unit_frame)

@njit(cache=True, error_model="numpy")
def grip_transform_compiled(positions: np.ndarray, normals: np.ndarray, origin: np.ndarray, soft: np.ndarray,
                            offsets: np.ndarray, frames: np.ndarray, G: np.ndarray) -> None:
    """Write the frames [t1, t2, n] (k, 3, 3, as columns) and G (6, n_vars) of contacts at ``positions``.

    ``normals`` need not be unit (finite, non-zero: the caller checks); a normal
    whose squared norm overflows is scaled down first, so a huge normal keeps its
    direction.
    """
    G[:] = 0.0
    for i in range(normals.shape[0]):
        x, y, z, u, v, w, p, q, r = _unit_frame(normals[i, 0], normals[i, 1], normals[i, 2])
        F = frames[i]
        F[0, 0], F[1, 0], F[2, 0] = u, v, w
        F[0, 1], F[1, 1], F[2, 1] = p, q, r
        F[0, 2], F[1, 2], F[2, 2] = x, y, z
        rx = positions[i, 0] - origin[0]
        ry = positions[i, 1] - origin[1]
        rz = positions[i, 2] - origin[2]
        j = offsets[i]
        for a in range(3):
            fx, fy, fz = F[0, a], F[1, a], F[2, a]
            G[0, j + a] = fx
            G[1, j + a] = fy
            G[2, j + a] = fz
            G[3, j + a] = ry * fz - rz * fy
            G[4, j + a] = rz * fx - rx * fz
            G[5, j + a] = rx * fy - ry * fx
        if soft[i]:
            for r in range(3):
                G[3 + r, j + 3] = F[r, 2]


@njit(cache=True, error_model="numpy")
def project_equilibrium_compiled(x: np.ndarray, Gs: np.ndarray, w: np.ndarray, weight: np.ndarray) -> bool:
    """x -= M^-1 Gs' (Gs M^-1 Gs')^-1 (Gs x + w) in place, M = diag(weight); False (x kept) when singular.

    Gs has 6 rows (equilibrium) or more (equilibrium and rows held at a value, e.g. joint torques
    at their limit: solvers.base.hold_torque_limits).  The system is symmetric positive definite
    for rows of full rank (a grip transform of rank 6);
    a Cholesky pivot below 1e-14 of the largest diagonal entry means it is not, or that
    the metric's weights (up to 1e12 apart next to slip) made it numerically so: then the
    projection is made in the plain metric M = I, so that equilibrium still holds exactly
    (the soak found plans left 4e-9 N out of equilibrium by a refused weighted projection).
    """
    if _project(x, Gs, w, weight):
        return True
    return _project(x, Gs, w, np.ones_like(weight))


@njit(cache=True, error_model="numpy")
def _project(x: np.ndarray, Gs: np.ndarray, w: np.ndarray, weight: np.ndarray) -> bool:
    n = x.shape[0]
    nr = Gs.shape[0]
    r = np.empty(nr)
    for i in range(nr):
        acc = w[i]
        for j in range(n):
            acc += Gs[i, j] * x[j]
        r[i] = acc
    A = np.zeros((nr, nr))
    for i in range(nr):
        for k in range(i + 1):
            acc = 0.0
            for j in range(n):
                acc += Gs[i, j] * Gs[k, j] / weight[j]
            A[i, k] = acc
    top = 0.0
    for i in range(nr):
        top = max(top, A[i, i])
    for j in range(nr):  # Cholesky, lower triangle in place
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not (d > 1e-14 * top):
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, nr):
            acc = A[i, j]
            for k in range(j):
                acc -= A[i, k] * A[j, k]
            A[i, j] = acc / d
    for i in range(nr):  # A y = r
        acc = r[i]
        for k in range(i):
            acc -= A[i, k] * r[k]
        r[i] = acc / A[i, i]
    for i in range(nr - 1, -1, -1):
        acc = r[i]
        for k in range(i + 1, nr):
            acc -= A[k, i] * r[k]
        r[i] = acc / A[i, i]
    for j in range(n):
        acc = 0.0
        for i in range(nr):
            acc += Gs[i, j] * r[i]
        x[j] -= acc / weight[j]
    return True


@njit(cache=True, error_model="numpy")
def slip_slack_compiled(x: np.ndarray, offsets: np.ndarray, soft: np.ndarray, mu: np.ndarray, out: np.ndarray) -> None:
    """Per contact, the slip cone's slack mu f_n - mu |m / K'| - ||f_t|| at the scaled vector x (N)."""
    for i in range(offsets.shape[0]):
        o = offsets[i]
        m = abs(x[o + 3]) if soft[i] else 0.0
        out[i] = mu[i] * x[o + 2] - mu[i] * m - math.hypot(x[o], x[o + 1])


@njit(cache=True, error_model="numpy")
def polish_compiled(x: np.ndarray, Gs: np.ndarray, w: np.ndarray, offsets: np.ndarray, soft: np.ndarray,
                    mu: np.ndarray, target: np.ndarray, f_min: np.ndarray, f_crush: np.ndarray,
                    slack: np.ndarray) -> None:
    """:func:`graspopt.solvers.base.polish` (see there), compiled: equilibrium, then the slip floors
    and the normal-force limits."""
    k = offsets.shape[0]
    weight = np.empty(x.shape[0])
    per = np.empty(k)
    slack_weights_compiled(slack, offsets, weight)
    project_equilibrium_compiled(x, Gs, w, weight)
    r = np.empty(k)
    held = np.zeros(k, dtype=np.bool_)  # contacts put back on their slip floor: held whole
    pinned = np.zeros(k, dtype=np.bool_)  # f_n put back on f_crush or f_min: f_n held
    for _ in range(3):
        slip_slack_compiled(x, offsets, soft, mu, r)
        moved = False
        for i in range(k):
            fn = offsets[i] + 2
            if x[fn] > f_crush[i]:
                x[fn] = f_crush[i]
                pinned[i] = moved = True
            elif x[fn] < f_min[i]:
                x[fn] = f_min[i]
                pinned[i] = moved = True
            elif r[i] < target[i]:
                x[fn] = min(x[fn] + (target[i] - r[i]) / mu[i], f_crush[i])
                held[i] = moved = True
        if not moved:
            return
        slip_slack_compiled(x, offsets, soft, mu, r)  # after this round's moves
        heaviest = 0.0
        for i in range(k):
            if not held[i]:
                heaviest = max(heaviest, 1.0 / (max(r[i], target[i]) ** 2))
        heavy = 1e8 * (heaviest if heaviest > 0.0 else 1.0)
        for i in range(k):
            per[i] = heavy if held[i] else 1.0 / (max(r[i], target[i]) ** 2)
        _spread(per, offsets, weight)
        for i in range(k):
            if pinned[i]:
                weight[offsets[i] + 2] = heavy
        project_equilibrium_compiled(x, Gs, w, weight)


@njit(cache=True, error_model="numpy")
def slack_weights_compiled(slack: np.ndarray, offsets: np.ndarray, out: np.ndarray) -> None:
    """out[j] = 1 / slack_i^2 for contact i's variables, slacks floored at 1e-6 of the largest
    (:func:`graspopt.solvers.base.slack_weights`)."""
    k = offsets.shape[0]
    per = np.empty(k)
    top = 0.0
    for i in range(k):
        top = max(top, abs(slack[i]))
    lo = 1e-6 * top if top > 0.0 else 1.0
    for i in range(k):
        s = max(abs(slack[i]), lo)
        per[i] = 1.0 / (s * s)
    _spread(per, offsets, out)


@njit(cache=True, error_model="numpy")
def _spread(per: np.ndarray, offsets: np.ndarray, out: np.ndarray) -> None:
    """out[j] = per[i] for every variable j of contact i."""
    k = offsets.shape[0]
    for i in range(k):
        end = offsets[i + 1] if i + 1 < k else out.shape[0]
        for j in range(offsets[i], end):
            out[j] = per[i]


@njit(cache=True, error_model="numpy")
def contact_figures_compiled(c: np.ndarray, offsets: np.ndarray, soft: np.ndarray, mu: np.ndarray,
                             torsion: np.ndarray, norm: np.ndarray, alpha: np.ndarray, beta: np.ndarray,
                             f_nom: np.ndarray, f_n: np.ndarray, f_t: np.ndarray, m: np.ndarray,
                             margins: np.ndarray, eps: np.ndarray, tol: float) -> None:
    """:meth:`graspopt.layout.Layout.figures` of one contact vector c, written into the output arrays.

    The same arithmetic in the same order as :func:`graspopt.analytic.slip_margin` (eq. 2 for a
    point contact, eq. 10 for a soft one with K' = ``torsion`` and N = ``norm``) and
    :func:`graspopt.analytic.error_from_margin` (eq. 3; ``alpha`` 0 for a passive contact; a margin
    within ``tol`` N of zero is on the slip boundary, its slip term beta / tol), so the figures
    equal the numpy ones to the bit (a test checks it).
    """
    for i in range(offsets.shape[0]):
        j = offsets[i]
        f_t[i, 0] = c[j]
        f_t[i, 1] = c[j + 1]
        fn = c[j + 2]
        f_n[i] = fn
        load = np.hypot(c[j], c[j + 1])
        if soft[i]:
            mi = c[j + 3]
            k = torsion[i]
            d = (k * mu[i] * fn - mu[i] * abs(mi) - k * load) / norm[i]
            if not math.isfinite(d):  # a product overflowed (slip_margin_3d's rule)
                d = (k * mu[i] / norm[i]) * fn - (mu[i] / norm[i]) * abs(mi) - (k / norm[i]) * load
        else:
            mi = 0.0
            h = np.hypot(mu[i], 1.0)
            d = (mu[i] * fn - load) / h
            if not math.isfinite(d):  # mu f_n overflowed (slip_margin_2d's rule)
                d = (mu[i] / h) * fn - load / h
        m[i] = mi
        margins[i] = d
        distance = d if (d > tol or d != d) else tol  # np.maximum(d, tol): the boundary band reads as tol
        if distance > 0.0:
            slip = beta[i] / distance
        elif beta[i] > 0.0:
            slip = math.inf
        else:
            slip = 0.0
        if d < -tol:
            slip = math.inf
        eps[i] = alpha[i] * abs(fn - f_nom[i]) + slip


@njit(cache=True, error_model="numpy")
def torque_map_compiled(J: np.ndarray, origins: np.ndarray, positions: np.ndarray, frames: np.ndarray,
                        offsets: np.ndarray, T: np.ndarray) -> None:
    """Write T (nv, n_vars), tau = T c, from the fingertip frames' Jacobians J (k, 6, nv, LOCAL_WORLD_ALIGNED at
    the frame origins ``origins``): :meth:`graspopt.robot.HandState.torque_map`'s rule, one finger per contact.

    The linear rows moved to the contact point p: v_p = v_o + w x (p - o); column j + a of contact i
    (f_t1, f_t2, f_n) is J_p' frames[i][:, a], column j + 3 of a soft contact J_w' n_i (a contact
    with 4 columns: offsets[i + 1] - offsets[i], T's width after the last).
    """
    T[:] = 0.0
    nv = J.shape[2]
    k = offsets.shape[0]
    for i in range(k):
        j = offsets[i]
        soft = (offsets[i + 1] if i + 1 < k else T.shape[1]) - j == 4
        r0 = positions[i, 0] - origins[i, 0]
        r1 = positions[i, 1] - origins[i, 1]
        r2 = positions[i, 2] - origins[i, 2]
        for col in range(nv):
            w0, w1, w2 = J[i, 3, col], J[i, 4, col], J[i, 5, col]
            v0 = J[i, 0, col] - (r1 * w2 - r2 * w1)
            v1 = J[i, 1, col] - (r2 * w0 - r0 * w2)
            v2 = J[i, 2, col] - (r0 * w1 - r1 * w0)
            for a in range(3):
                T[col, j + a] = v0 * frames[i, 0, a] + v1 * frames[i, 1, a] + v2 * frames[i, 2, a]
            if soft:
                T[col, j + 3] = w0 * frames[i, 0, 2] + w1 * frames[i, 1, 2] + w2 * frames[i, 2, 2]


@njit(cache=True, error_model="numpy")
def equilibrium_residual_compiled(G: np.ndarray, c: np.ndarray, w: np.ndarray) -> float:
    """||G c + w||_inf (N or N*m), NaN when any entry is NaN
    (:meth:`graspopt.solution.ForcePlan.equilibrium_residual`)."""
    residual = 0.0
    for r in range(G.shape[0]):
        acc = w[r]
        for j in range(G.shape[1]):
            acc += G[r, j] * c[j]
        v = abs(acc)
        if v != v:
            return math.nan
        if v > residual:
            residual = v
    return residual


@njit(cache=True, error_model="numpy")
def _outside_force_limit(f_n: float, f_min: float, f_crush: float, tol: float) -> bool:
    """:func:`graspopt.layout.outside_force_limits`' rule for one contact (NaN is not outside)."""
    return f_n < f_min - tol or f_n > f_crush + tol


@njit(cache=True, error_model="numpy")
def plan_rule_compiled(c: np.ndarray, f_n: np.ndarray, margins: np.ndarray, eps: np.ndarray, active: np.ndarray,
                       f_min: np.ndarray, f_crush: np.ndarray, tol: float, G: np.ndarray,
                       w: np.ndarray) -> tuple[bool, int, float, float, int]:
    """The numbers :func:`graspopt.solution.verdict` decides on, in one pass:
    (every entry of c, f_n, margins finite; how many contacts fail a contact rule; ||G c + w||_inf; the
    equilibrium scale 1 + max(|w|, |c|); how many contacts are on their slip boundary, |margin| <= tol:
    :func:`graspopt.layout.on_slip_boundary`).

    A contact fails when it slips (margin < -tol), sits on its slip limit (active, margin >= -tol, eps
    not finite) or has f_n outside [f_min - tol, f_crush + tol]: the verdict's rules (layout's
    :func:`~graspopt.layout.outside_force_limits`), which say which one when any fails.
    """
    for v in c:
        if not math.isfinite(v):
            return False, 0, math.nan, math.nan, 0
    for i in range(f_n.shape[0]):
        if not (math.isfinite(f_n[i]) and math.isfinite(margins[i])):
            return False, 0, math.nan, math.nan, 0
    fails = 0
    boundary = 0
    for i in range(f_n.shape[0]):
        if abs(margins[i]) <= tol:
            boundary += 1
        slips = margins[i] < -tol
        on_limit = not slips and active[i] and not math.isfinite(eps[i])
        if slips or on_limit or _outside_force_limit(f_n[i], f_min[i], f_crush[i], tol):
            fails += 1
    big = 0.0
    for v in w:
        a = abs(v)
        if a != a:
            big = math.nan
            break
        big = a if a > big else big
    for v in c:
        a = abs(v)
        big = a if a > big else big
    return True, fails, equilibrium_residual_compiled(G, c, w), 1.0 + big, boundary


@njit(cache=True, error_model="numpy")
def tick_input_figures(w: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                       q: np.ndarray) -> tuple[float, float, bool]:
    """One tick's inputs in one pass: (the sum of squares of w, positions and q, inf on overflow;
    the smallest squared norm of a normal row, inf without normals; every normal finite).

    ForcePlanner.solve's test that a tick is plannable (a finite sum proves every entry finite and
    below MAX_MAGNITUDE); compiled code raises no floating-point warning on overflow.
    """
    total = 0.0
    for v in w:
        total += v * v
    for i in range(positions.shape[0]):
        for a in range(positions.shape[1]):
            total += positions[i, a] * positions[i, a]
    for v in q:
        total += v * v
    smallest = math.inf
    finite = True
    for i in range(normals.shape[0]):
        s = 0.0
        for a in range(normals.shape[1]):
            finite = finite and math.isfinite(normals[i, a])
            s += normals[i, a] * normals[i, a]
        smallest = s if s < smallest else smallest
    return total, smallest, finite


@njit(cache=True, error_model="numpy")
def max_eps_compiled(margins: np.ndarray, eps: np.ndarray, counted: np.ndarray, tolerance: float) -> float:
    """:meth:`graspopt.layout.Layout.max_eps` of one plan: inf when a margin is below -``tolerance``
    (N), else the largest eps over the ``counted`` contacts (0 when none is)."""
    for v in margins:
        if v < -tolerance:
            return math.inf
    out = -math.inf
    anyone = False
    for i in range(eps.shape[0]):
        if counted[i]:
            anyone = True
            v = eps[i]
            if v > out or v != v:  # NaN propagates, as numpy's max does
                out = v
                if v != v:
                    break
    return out if anyone else 0.0


@njit(cache=True, error_model="numpy")
def moved_beyond(new: np.ndarray, old: np.ndarray, tolerance: float) -> bool:
    """max |new - old| > tolerance * max |new| over every entry (any shape, the same for both):
    whether a tick's data moved relative to the last (solvers.native's warm start)."""
    a = new.ravel()
    b = old.ravel()
    change = 0.0
    size = 0.0
    for i in range(a.shape[0]):
        d = abs(a[i] - b[i])
        change = d if d > change else change
        v = abs(a[i])
        size = v if v > size else size
    return change > tolerance * size


@njit(cache=True, error_model="numpy")
def force_limits_missed_compiled(x: np.ndarray, fn_index: np.ndarray, f_min: np.ndarray, f_crush: np.ndarray,
                                 tolerance: float) -> bool:
    """Whether any f_n = x[fn_index] lies outside [f_min - tolerance, f_crush + tolerance] (N):
    :func:`graspopt.layout.outside_force_limits`' rule, any contact, one call (NaN is not outside)."""
    for i in range(fn_index.shape[0]):
        if _outside_force_limit(x[fn_index[i]], f_min[i], f_crush[i], tolerance):
            return True
    return False


@njit(cache=True, error_model="numpy")
def torque_limits_missed_compiled(Ts: np.ndarray, x: np.ndarray, limits: np.ndarray, tolerance: float
                                  ) -> tuple[int, bool]:
    """(how many joints of tau = Ts x lie outside their limit, whether every tau_j is finite):
    :func:`graspopt.layout.outside_torque_limits`' rule (|tau_j| above limits[j] by more than
    ``tolerance`` N*m; NaN counts as outside), one call instead of a matrix product and four ufuncs."""
    outside = 0
    finite = True
    for j in range(Ts.shape[0]):
        acc = 0.0
        for i in range(Ts.shape[1]):
            acc += Ts[j, i] * x[i]
        if not (abs(acc) <= limits[j] + tolerance):
            outside += 1
        if not math.isfinite(acc):
            finite = False
    return outside, finite


@njit(cache=True, error_model="numpy")
def world_wrenches_compiled(frames: np.ndarray, f_t: np.ndarray, f_n: np.ndarray, m: np.ndarray,
                            forces: np.ndarray, moments: np.ndarray) -> None:
    """:func:`graspopt.grasp.local_to_world` written into forces and moments (k, 3):
    f = f_t1 t1 + f_t2 t2 + f_n n, moment m n, frames (k, 3, 3) with [t1, t2, n] as columns."""
    for i in range(frames.shape[0]):
        for a in range(3):
            forces[i, a] = frames[i, a, 0] * f_t[i, 0] + frames[i, a, 1] * f_t[i, 1] + frames[i, a, 2] * f_n[i]
            moments[i, a] = m[i] * frames[i, a, 2]


@njit(cache=True, error_model="numpy")
def singular_values_compiled(A: np.ndarray, out: np.ndarray) -> None:
    """Write the singular values of A (m x n) into ``out`` (min(m, n),), largest first: one-sided
    (Hestenes) Jacobi rotations of the shorter side's vectors until every pair is orthogonal to
    within double precision, the values then being their norms.

    The rank rule of :func:`numpy.linalg.matrix_rank` (``S > tol``) decided on these is
    plan_batch's full-rank test of each grip transform, compiled; the values agree with LAPACK's
    (``numpy.linalg.svd``) to a few units of rounding of the largest (a test checks both).
    """
    m, n = A.shape
    rows = m <= n
    p = m if rows else n
    length = n if rows else m
    U = np.empty((p, length))
    for i in range(p):
        for j in range(length):
            U[i, j] = A[i, j] if rows else A[j, i]
    tiny = np.finfo(np.float64).eps
    for _sweep in range(64):
        rotated = False
        for i in range(p - 1):
            for k in range(i + 1, p):
                a = 0.0
                b = 0.0
                g = 0.0
                for j in range(length):
                    a += U[i, j] * U[i, j]
                    b += U[k, j] * U[k, j]
                    g += U[i, j] * U[k, j]
                if g == 0.0 or abs(g) <= tiny * math.sqrt(a) * math.sqrt(b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta)) \
                    if abs(zeta) < 1e150 else 0.5 / zeta
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for j in range(length):
                    ui, uk = U[i, j], U[k, j]
                    U[i, j] = cs * ui - sn * uk
                    U[k, j] = sn * ui + cs * uk
        if not rotated:
            break
    for i in range(p):
        acc = 0.0
        for j in range(length):
            acc += U[i, j] * U[i, j]
        out[i] = math.sqrt(acc)
    for i in range(1, p):  # largest first (insertion sort: p <= 6 here)
        v = out[i]
        j = i - 1
        while j >= 0 and out[j] < v:
            out[j + 1] = out[j]
            j -= 1
        out[j + 1] = v
