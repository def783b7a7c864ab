"""Compiled per-tick geometry: contact frames and the grip transform (numba).

The same rules as :func:`graspopt.contact.tangent_frames` (t1 from the world axis
least aligned with n, t2 = n x t1) and :func:`graspopt.grasp.grip_transform` (the
column layout of G), in one compiled call: ForcePlanner's per tick geometry and
:func:`graspopt.plan_batch`'s per grasp geometry.  A test checks both against
the Python functions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["grip_transform_compiled"]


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
        x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
        sq = x * x + y * y + z * z
        if not (sq < 1e300 and sq > 1e-300):
            big = max(abs(x), abs(y), abs(z))
            x, y, z = x / big, y / big, z / big
            sq = x * x + y * y + z * z
        s = 1.0 / math.sqrt(sq)
        x, y, z = x * s, y * s, z * s
        ax, ay, az = abs(x), abs(y), abs(z)
        if ax <= ay and ax <= az:
            u, v, w = 1.0 - x * x, -x * y, -x * z
        elif ay <= az:
            u, v, w = -y * x, 1.0 - y * y, -y * z
        else:
            u, v, w = -z * x, -z * y, 1.0 - z * z
        s = 1.0 / math.sqrt(u * u + v * v + w * w)
        u, v, w = u * s, v * s, w * s
        F = frames[i]
        F[0, 0], F[1, 0], F[2, 0] = u, v, w
        F[0, 1], F[1, 1], F[2, 1] = y * w - z * v, z * u - x * w, x * v - y * u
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
