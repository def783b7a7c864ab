"""The compiled per-finger step of :meth:`graspopt.control.GraspController.tick` (numba).

Imported on first use by the controller (numba: not at ``import graspopt``).  It calls
:func:`graspopt.kernels.contact_figures_compiled` (numba's cache tracks only this file: after
editing kernels.py, ``find src -name '*.nb[ic]' -delete``).  A test checks it against the numpy
rule it replaced, to the bit.
"""

from __future__ import annotations

import math

import numpy as np

from graspopt._jit import njit
from graspopt.kernels import contact_figures_compiled
from graspopt.sensing.estimation import NO_CONTACT_STATUS, OK_STATUS

__all__ = ["BAD", "LOST", "SLIP", "world_contacts_compiled"]

#: the bits of world_contacts_compiled's result: some finger's reading refused / without contact / slipping
BAD, LOST, SLIP = 1, 2, 4


@njit(cache=True, error_model="numpy")
def world_contacts_compiled(status: np.ndarray, point_s: np.ndarray, normal_s: np.ndarray, f_n: np.ndarray,
                            f_t: np.ndarray, torsion: np.ndarray, rotations: np.ndarray, tips: np.ndarray,
                            origin: np.ndarray, offsets: np.ndarray, soft: np.ndarray, mu: np.ndarray,
                            k_torsion: np.ndarray, norm: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                            total: np.ndarray, c: np.ndarray, margins: np.ndarray, bad: np.ndarray,
                            lost: np.ndarray, slip: np.ndarray) -> int:
    """The sensed contacts (sensor frame) in the world frame, their summed wrench, slip margins and flags.

    For each finger i whose estimate has a contact (``status`` OK), with R, t its fingertip
    rotation and position: positions[i] = t + R point_s, normals[i] = R normal_s (the other rows
    are left as they are: the last valid geometry), and its force R (f_n normal_s + f_t) and moment
    (p - origin) x force + torsion n enter ``total`` (6,), N and N*m, the sum over those fingers.
    ``c`` (n_vars) gets the measured state in :class:`graspopt.layout.Layout`'s stacked layout,
    (|f_t|, 0, f_n[, torsion]) at offsets[i] (zeros without a contact), and ``margins`` (k,) its
    slip margins by :func:`graspopt.kernels.contact_figures_compiled` (hypot(|f_t|, 0) = |f_t|
    exactly; ``norm``: :func:`graspopt.analytic.limit_surface_norm` of mu, K').  Flags per
    finger: ``bad`` (refused reading), ``lost`` (no contact), ``slip`` (a contact with margin
    < 0); returns BAD | LOST | SLIP of those that any finger has.

    R v is summed in the order of ``np.einsum("kij,kj->ki", R, v)`` ((x0 + x2) + x1), the
    finger sums in row order and |f_t| as np.linalg.norm: the numbers of the numpy rule.
    """
    k = status.shape[0]
    total[:] = 0.0
    c[:] = 0.0
    first = True
    wf, wn, wp = np.empty(3), np.empty(3), np.empty(3)
    for i in range(k):
        if status[i] != OK_STATUS:
            continue
        ps0, ps1, ps2 = point_s[i, 0], point_s[i, 1], point_s[i, 2]
        ns0, ns1, ns2 = normal_s[i, 0], normal_s[i, 1], normal_s[i, 2]
        fn, m = f_n[i], torsion[i]
        g0, g1, g2 = fn * ns0 + f_t[i, 0], fn * ns1 + f_t[i, 1], fn * ns2 + f_t[i, 2]
        for a in range(3):
            r0, r1, r2 = rotations[i, a, 0], rotations[i, a, 1], rotations[i, a, 2]
            wp[a] = tips[i, a] + ((r0 * ps0 + r2 * ps2) + r1 * ps1)
            wn[a] = (r0 * ns0 + r2 * ns2) + r1 * ns1
            wf[a] = (r0 * g0 + r2 * g2) + r1 * g1
            positions[i, a] = wp[a]
            normals[i, a] = wn[a]
        d0, d1, d2 = wp[0] - origin[0], wp[1] - origin[1], wp[2] - origin[2]
        t0 = (d1 * wf[2] - d2 * wf[1]) + m * wn[0]
        t1 = (d2 * wf[0] - d0 * wf[2]) + m * wn[1]
        t2 = (d0 * wf[1] - d1 * wf[0]) + m * wn[2]
        if first:
            total[0], total[1], total[2], total[3], total[4], total[5] = wf[0], wf[1], wf[2], t0, t1, t2
            first = False
        else:
            total[0] += wf[0]
            total[1] += wf[1]
            total[2] += wf[2]
            total[3] += t0
            total[4] += t1
            total[5] += t2
        j = offsets[i]
        c[j] = math.sqrt((f_t[i, 0] * f_t[i, 0] + f_t[i, 1] * f_t[i, 1]) + f_t[i, 2] * f_t[i, 2])
        c[j + 2] = fn
        if soft[i]:
            c[j + 3] = m
    # the margins alone are wanted: no eps terms (alpha = beta = 0)
    zeros = np.zeros(k)
    contact_figures_compiled(c, offsets, soft, mu, k_torsion, norm, zeros, zeros, zeros, np.empty(k),
                             np.empty((k, 2)), np.empty(k), margins, np.empty(k), 0.0)
    flags = 0
    for i in range(k):
        ok = status[i] == OK_STATUS
        lost[i] = status[i] == NO_CONTACT_STATUS
        bad[i] = not (ok or lost[i])
        slip[i] = ok and margins[i] < 0.0
        flags |= (BAD if bad[i] else 0) | (LOST if lost[i] else 0) | (SLIP if slip[i] else 0)
    return flags
