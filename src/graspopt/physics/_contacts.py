"""MuJoCo's fingertip-object contacts read as arrays, and the slip they integrate: compiled (numba).

:meth:`PhysicsScene.contacts` and :func:`graspopt.physics.simulate` (every physics step) read
MuJoCo's contact list through one :class:`ContactReader`: ``data.contact``'s fields as arrays
(one read each) and the contact forces from ``efc_force`` (what ``mj_contactForce`` copies for
elliptic cones, the scenes' cones), combined per fingertip by one compiled call, instead of a
Python loop over the contacts with one ``mj_contactForce`` and its matrix products each.  The
slip rate uses the Jacobians ``mj_jac`` would give, from ``cdof`` and ``subtree_com``.
``tests/test_physics_fast_path.py`` checks both against the Python loops they replaced.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspopt._jit import njit

__all__ = ["ContactReader", "combine_contacts", "integrate_slip"]

FloatArray = NDArray[np.float64]


@njit(cache=True)
def combine_contacts(geom1: np.ndarray, geom2: np.ndarray, efc_address: np.ndarray, dim: np.ndarray,
                     pos: np.ndarray, frame: np.ndarray, dist: np.ndarray, efc_force: np.ndarray,
                     decoded: np.ndarray, finger_of_geom: np.ndarray, object_geom: int, force: np.ndarray,
                     torsion: np.ndarray, point: np.ndarray, normal: np.ndarray, normal_force: np.ndarray,
                     depth: np.ndarray, in_contact: np.ndarray) -> None:
    """MuJoCo's active contacts between each fingertip and the object, combined per fingertip.

    For contact j (``efc_address`` >= 0) between the object's geom and fingertip i's
    (``finger_of_geom``, -1 for other geoms), its force in the contact frame (normal, two
    tangents, torsion) is ``efc_force[efc_address[j]:][:dim[j]]``, or ``decoded[j]`` where given
    (``mj_contactForce`` of a pyramidal cone); sign s = +1 when the fingertip is geom1, else -1.
    Fingertip i gets force += s frame' f (the force it applies on the object, world), torsion +=
    f[3], normal += f_n s frame[0] (the object's inward normal), point: the f_n-weighted mean of
    the contact positions, depth: the largest penetration.  ``in_contact``: some contact with
    sum f_n > 0; point and normal (normalised) are NaN, normal_force (force . normal) 0 elsewhere.
    Every output (k, ...) is overwritten.
    """
    k = force.shape[0]
    force[:] = 0.0
    torsion[:] = 0.0
    normal[:] = 0.0
    depth[:] = 0.0
    weighted = np.zeros((k, 3))
    fn = np.zeros(k)
    hits = np.zeros(k, dtype=np.bool_)
    local = np.zeros(6)
    for j in range(geom1.shape[0]):
        adr = efc_address[j]
        if adr < 0:
            continue
        g1, g2 = geom1[j], geom2[j]
        if g2 == object_geom and finger_of_geom[g1] >= 0:
            i, sign = finger_of_geom[g1], 1.0
        elif g1 == object_geom and finger_of_geom[g2] >= 0:
            i, sign = finger_of_geom[g2], -1.0
        else:
            continue
        local[:] = 0.0
        if decoded.shape[0] > 0:
            local[:] = decoded[j]
        else:
            for a in range(dim[j]):
                local[a] = efc_force[adr + a]
        f0, f1, f2 = local[0], local[1], local[2]
        for r in range(3):  # frame' f, the force geom1 applies on geom2 in the world frame
            force[i, r] += sign * (frame[j, r] * f0 + frame[j, 3 + r] * f1 + frame[j, 6 + r] * f2)
            weighted[i, r] += f0 * pos[j, r]
            normal[i, r] += f0 * (sign * frame[j, r])
        torsion[i] += local[3]
        fn[i] += f0
        depth[i] = max(depth[i], -dist[j])
        hits[i] = True
    for i in range(k):
        in_contact[i] = hits[i] and fn[i] > 0.0
        if in_contact[i]:
            n0, n1, n2 = normal[i, 0], normal[i, 1], normal[i, 2]
            length = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            for r in range(3):
                point[i, r] = weighted[i, r] / fn[i]
                normal[i, r] = normal[i, r] / length
            # summed as np.einsum("ki,ki->k") sums three terms, (x0 + x2) + x1: MujocoContact's numbers
            normal_force[i] = (force[i, 0] * normal[i, 0] + force[i, 2] * normal[i, 2]) + force[i, 1] * normal[i, 1]
        else:
            point[i, :] = np.nan
            normal[i, :] = np.nan
            normal_force[i] = 0.0


@njit(cache=True)
def _point_velocity(cdof: np.ndarray, qvel: np.ndarray, dofs: np.ndarray, n_dofs: int, p: np.ndarray,
                    com: np.ndarray, out: np.ndarray) -> None:
    """out = J(p) qvel, J the translational Jacobian mj_jac gives of point p on a body whose dof
    chain is ``dofs[:n_dofs]`` and whose subtree root's centre of mass is ``com``."""
    o0, o1, o2 = p[0] - com[0], p[1] - com[1], p[2] - com[2]
    out[:] = 0.0
    for a in range(n_dofs):
        d = dofs[a]
        c = cdof[d]
        v = qvel[d]
        out[0] += (c[3] + (c[1] * o2 - c[2] * o1)) * v
        out[1] += (c[4] + (c[2] * o0 - c[0] * o2)) * v
        out[2] += (c[5] + (c[0] * o1 - c[1] * o0)) * v


@njit(cache=True)
def integrate_slip(point: np.ndarray, normal: np.ndarray, in_contact: np.ndarray, cdof: np.ndarray,
                   subtree_com: np.ndarray, qvel: np.ndarray, object_dofs: np.ndarray, object_root: int,
                   tip_dofs: np.ndarray, tip_n_dofs: np.ndarray, tip_roots: np.ndarray, dt: float,
                   slip: np.ndarray) -> None:
    """slip[i] += |tangential part of v_object(p_i) - v_tip_i(p_i)| dt for each fingertip in contact.

    v_b(p): the velocity of body b's material point at the contact point p_i (MuJoCo's
    translational Jacobian of p on b times ``qvel``), tangential: less its part along the
    contact normal (``normal`` unit, from :func:`combine_contacts`).
    """
    vo = np.empty(3)
    vf = np.empty(3)
    for i in range(point.shape[0]):
        if not in_contact[i]:
            continue
        p = point[i]
        _point_velocity(cdof, qvel, object_dofs, object_dofs.shape[0], p, subtree_com[object_root], vo)
        _point_velocity(cdof, qvel, tip_dofs[i], tip_n_dofs[i], p, subtree_com[tip_roots[i]], vf)
        r0, r1, r2 = vo[0] - vf[0], vo[1] - vf[1], vo[2] - vf[2]
        n0, n1, n2 = normal[i, 0], normal[i, 1], normal[i, 2]
        along = r0 * n0 + r1 * n1 + r2 * n2
        t0, t1, t2 = r0 - along * n0, r1 - along * n1, r2 - along * n2
        slip[i] += math.sqrt(t0 * t0 + t1 * t1 + t2 * t2) * dt


def _dof_chain(model: Any, body: int) -> NDArray[np.intp]:
    """The dofs that move ``body`` (mj_jac's chain: its own and its ancestors'), in descending order."""
    while body and not model.body_dofnum[body]:
        body = int(model.body_parentid[body])
    if not body:
        return np.zeros(0, dtype=np.intp)
    chain = []
    i = int(model.body_dofadr[body] + model.body_dofnum[body] - 1)
    while i >= 0:
        chain.append(i)
        i = int(model.dof_parentid[i])
    return np.array(chain, dtype=np.intp)


class ContactReader:
    """One scene's fingertip-object contacts, read from MuJoCo's data into arrays it keeps.

    :meth:`read` fills ``in_contact`` (k,), ``point``, ``normal``, ``force`` (k, 3),
    ``torsion``, ``normal_force``, ``penetration`` (k,) (the fields of
    :class:`graspopt.physics.scene.MujocoContact`, overwritten on each read);
    :meth:`add_slip` integrates the slip of the contacts last read over one step.
    """

    def __init__(self, scene: Any) -> None:
        import mujoco

        m = scene.model
        self.model, self.data = m, scene.data
        k = scene.n_fingers
        self.finger_of_geom = np.full(m.ngeom, -1, dtype=np.intp)
        self.finger_of_geom[np.asarray(scene.tip_geoms, dtype=np.intp)] = np.arange(k)
        self.object_geom = int(scene.object_geom)
        self.elliptic = int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)
        self._no_decoded = np.zeros((0, 6))
        self._local = np.zeros(6)
        self.in_contact = np.zeros(k, dtype=bool)
        self.point = np.zeros((k, 3))
        self.normal = np.zeros((k, 3))
        self.force = np.zeros((k, 3))
        self.torsion = np.zeros(k)
        self.normal_force = np.zeros(k)
        self.penetration = np.zeros(k)
        # the slip's Jacobian chains (mj_jac's), each body's subtree root
        body = int(scene.object_body)
        self.object_dofs = _dof_chain(m, body)
        self.object_root = int(m.body_rootid[body])
        chains = [_dof_chain(m, int(b)) for b in scene.tip_bodies]
        self.tip_n_dofs = np.array([len(c) for c in chains], dtype=np.intp)
        self.tip_dofs = np.zeros((k, max(1, int(self.tip_n_dofs.max(initial=0)))), dtype=np.intp)
        for i, c in enumerate(chains):
            self.tip_dofs[i, :len(c)] = c
        self.tip_roots = np.array([int(m.body_rootid[int(b)]) for b in scene.tip_bodies], dtype=np.intp)
        self._cdof, self._subtree_com, self._qvel = self.data.cdof, self.data.subtree_com, self.data.qvel

    def read(self) -> None:
        """Read the contacts of MuJoCo's current data (after a step or ``mj_forward``)."""
        d = self.data
        con = d.contact
        decoded = self._no_decoded
        if not self.elliptic:  # pyramidal cones: MuJoCo decodes the pyramid's forces
            import mujoco

            adr = con.efc_address
            decoded = np.zeros((len(adr), 6))
            for j in np.flatnonzero(adr >= 0):
                mujoco.mj_contactForce(self.model, d, int(j), self._local)
                decoded[j] = self._local
        combine_contacts(con.geom1, con.geom2, con.efc_address, con.dim, con.pos, con.frame, con.dist, d.efc_force,
                         decoded, self.finger_of_geom, self.object_geom, self.force, self.torsion, self.point,
                         self.normal, self.normal_force, self.penetration, self.in_contact)

    def add_slip(self, slip: FloatArray, dt: float) -> None:
        """slip += each contact's tangential sliding speed (the contacts last read) times ``dt``
        (:func:`integrate_slip`, with the velocities of MuJoCo's current data)."""
        integrate_slip(self.point, self.normal, self.in_contact, self._cdof, self._subtree_com, self._qvel,
                       self.object_dofs, self.object_root, self.tip_dofs, self.tip_n_dofs, self.tip_roots,
                       dt, slip)
