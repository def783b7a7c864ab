"""graspopt.metrics against independent computations: brute-force facet enumeration, LPs, a hand-built G.

Tolerance: the epsilons are compared to 1e-9 absolute on wrenches of norm ~1 (the primitive
wrenches are per N of normal force, moments over the torque scale): both sides compute the same
hyperplanes from the same points in double precision (rounding ~1e-14), so 1e-9 leaves a wide
margin; the LP comparisons (HiGHS, feasibility ~1e-9) are made where the answer is not near a
boundary.
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from graspopt import Contact, Grasp, load_capacity
from graspopt import metrics as M

ATOL = 1e-9


def point(mu: float = 0.5) -> Contact:
    return Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=mu, f_nom=1.0, f_crush=10.0, model="point")


def soft(mu: float = 0.5, torsion: float = 0.01) -> Contact:
    return Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=mu, f_nom=1.0, f_crush=10.0, torsion=torsion)


def on_sphere(rng: np.random.Generator, B: int, k: int, radius: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Contacts on a sphere about the origin, inward normals."""
    v = rng.normal(size=(B, k, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    return radius * v, -v


def cube_grasp() -> tuple[np.ndarray, np.ndarray]:
    """Six contacts at the centres of a cube's faces (half-width 1), inward normals."""
    p = np.array([s * e for e in np.eye(3) for s in (1.0, -1.0)])
    return p[None], -p[None]


# ------------------------------------------------------------------------------------------------
# independent references


def primitives_by_hand(contacts, p, n, origin, L, edges):
    """The primitive wrenches of one grasp written out from their definition (docs/metrics.md),
    contact frames from graspopt.Contact (the frames every plan uses)."""
    g = Grasp.from_arrays(p, n, list(contacts), origin)
    rows = []
    for c in g.contacts:
        t1, t2, nn = c.frame[:, 0], c.frame[:, 1], c.frame[:, 2]
        r = c.position - origin
        for j in range(edges):
            th = 2 * math.pi * j / edges
            f = nn + c.mu * (math.cos(th) * t1 + math.sin(th) * t2)
            rows.append(np.concatenate([f, np.cross(r, f) / L]))
        if c.model == "soft":
            for sign in (1.0, -1.0):
                rows.append(np.concatenate([nn, (np.cross(r, nn) + sign * c.torsion * nn) / L]))
    return np.array(rows)


def epsilon_by_enumeration(W: np.ndarray, tol: float = 1e-9) -> float:
    """The largest origin-centred ball in conv(W), origin strictly inside, by brute force: every
    6-subset of the points spans a hyperplane a.x = 1 (a plane through the origin would put the
    origin on the boundary); those with every point on the side a.x <= 1 are exactly the facets'
    planes, at distance 1 / |a| from the origin.  No hull algorithm involved."""
    idx = np.array(list(itertools.combinations(range(len(W)), 6)))
    A = W[idx]  # (C, 6, 6)
    det = np.linalg.det(A)
    scale = np.prod(np.linalg.norm(A, axis=2), axis=1)
    A = A[np.abs(det) > 1e-10 * scale]
    a = np.linalg.solve(A, np.ones((len(A), 6, 1)))[:, :, 0]
    supporting = (W @ a.T <= 1.0 + tol).all(axis=0)
    assert supporting.any()
    return float((1.0 / np.linalg.norm(a[supporting], axis=1)).min())


def closure_by_lp(W: np.ndarray) -> bool:
    """Origin strictly inside conv(W) iff W spans R^6 and sum_j l_j w_j = 0 has a solution with
    every l_j >= 1 (a strictly positive combination, scaled)."""
    if np.linalg.matrix_rank(W) < 6:
        return False
    res = linprog(np.zeros(len(W)), A_eq=W.T, b_eq=np.zeros(6), bounds=[(1.0, None)] * len(W), method="highs")
    return bool(res.status == 0)


def support_linf(blocks: list[np.ndarray], u: np.ndarray) -> np.ndarray:
    """h(u) of the L-infinity set sum_i conv({0} U W_i): sum_i max(0, max_j u.w_ij), u (m, 6)."""
    return sum(np.maximum(0.0, (u @ Wi.T).max(axis=1)) for Wi in blocks)


def ray_linf(blocks: list[np.ndarray], u: np.ndarray) -> float:
    """max t with t u in {sum_ij l_ij w_ij : l >= 0, sum_j l_ij <= 1 per contact}: the L-infinity set
    as an LP (no Minkowski sum, no hull)."""
    Wall = np.concatenate(blocks)
    n = len(Wall)
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_eq = np.hstack([Wall.T, -u[:, None]])
    A_ub = np.zeros((len(blocks), n + 1))
    start = 0
    for i, Wi in enumerate(blocks):
        A_ub[i, start:start + len(Wi)] = 1.0
        start += len(Wi)
    res = linprog(c, A_ub=A_ub, b_ub=np.ones(len(blocks)), A_eq=A_eq, b_eq=np.zeros(6),
                  bounds=[(0, None)] * (n + 1), method="highs",
                  options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0
    return float(-res.fun)


# ------------------------------------------------------------------------------------------------
# the primitives


def test_primitive_wrenches_are_the_documented_linearisation(rng):
    contacts = [soft(0.4, 0.02), point(0.7), soft(1.1, 0.005)]
    p, n = on_sphere(rng, 3, 3)
    n *= rng.uniform(0.5, 3.0, size=(3, 3, 1))  # normals of any length are normalised
    o = rng.normal(scale=0.01, size=(3, 3))
    W = M.primitive_wrenches(contacts, p, n, o, edges=5, torque_scale=0.07)
    assert W.shape == (3, 5 + 7 + 7, 6)
    for b in range(3):
        np.testing.assert_allclose(W[b], primitives_by_hand(contacts, p[b], n[b], o[b], 0.07, 5), atol=1e-15)
    L = M.torque_scales(p, o, None)
    np.testing.assert_allclose(L, np.linalg.norm(p - o[:, None], axis=-1).max(axis=1), rtol=1e-15)


# ------------------------------------------------------------------------------------------------
# Ferrari-Canny L1 and force closure


@pytest.mark.parametrize("layout, edges", [
    ((point(0.6), point(0.8), point(0.5)), 4),
    ((soft(0.5, 0.02), soft(0.9, 0.01)), 4),
    ((point(0.7), point(0.4), point(1.0), point(0.6)), 3),
    ((soft(0.6, 0.03), point(0.8), point(0.5)), 4),
])
def test_l1_epsilon_equals_facet_enumeration(rng, layout, edges):
    B = 12
    p, n = on_sphere(rng, B, len(layout))
    o = rng.normal(scale=0.005, size=(B, 3))
    eps = M.ferrari_canny(layout, p, n, o, edges=edges)
    closure = M.force_closure(layout, p, n, o, edges=edges)
    np.testing.assert_array_equal(closure, eps > 0)
    L = M.torque_scales(p, o, None)
    assert closure.any()
    for b in range(B):
        W = primitives_by_hand(layout, p[b], n[b], o[b], L[b], edges)
        assert closure[b] == closure_by_lp(W)
        if closure[b]:
            assert eps[b] == pytest.approx(epsilon_by_enumeration(W), abs=ATOL)
        else:
            assert eps[b] == 0.0


@pytest.mark.parametrize("mu", [0.2, 0.5, 1.0])
def test_cube_closed_form(mu):
    """Six point contacts on a cube's faces (L = 1): the support function in the torque direction
    u = (0, (1, 1, 1) / sqrt 3) is mu max_j u.(e_a x s_j): mu / sqrt 3 with 4 edges (s = +-e_b),
    mu sqrt(2/3) with 8 (s also (+-e_b +-e_c) / sqrt 2), an upper bound on epsilon that is the
    nearest facet (the enumeration says so, for mu up to 1 at least)."""
    p, n = cube_grasp()
    o = np.zeros((1, 3))
    for edges, closed in ((4, mu / math.sqrt(3)), (8, mu * math.sqrt(2 / 3))):
        eps = M.ferrari_canny([point(mu)] * 6, p, n, o, edges=edges)
        assert eps[0] == pytest.approx(closed, abs=ATOL)
        if edges == 4:
            W = primitives_by_hand([point(mu)] * 6, p[0], n[0], o[0], 1.0, edges)
            assert epsilon_by_enumeration(W) == pytest.approx(closed, abs=ATOL)


@pytest.mark.long  # a 6-D hull of the 5^6 Minkowski candidates: ~10 s
def test_cube_closed_form_linf():
    """The L-infinity set of the cube grasp (each contact its own maximum, h = 6 mu / sqrt 3 in the
    same torque direction: an upper bound); for mu = 0.2 it is the nearest facet.  (For mu = 1 a
    mixed force-torque direction is nearer: epsilon 3.0 < 6 / sqrt 3.)"""
    p, n = cube_grasp()
    o = np.zeros((1, 3))
    for mu in (0.2, 1.0):
        eps = M.ferrari_canny([point(mu)] * 6, p, n, o, edges=4, norm="Linf")[0]
        assert eps <= 6 * mu / math.sqrt(3) + ATOL
        if mu == 0.2:
            assert eps == pytest.approx(6 * mu / math.sqrt(3), abs=ATOL)


def test_degenerate_grasps_are_zero_not_an_exception():
    o = np.zeros((1, 3))
    # two antipodal point contacts: no moment about their axis (every wrench has m_x = 0): flat hull
    p = np.array([[[0.05, 0, 0], [-0.05, 0, 0]]])
    assert M.ferrari_canny([point()] * 2, p, -p, o)[0] == 0.0
    assert not M.force_closure([point()] * 2, p, -p, o)[0]
    assert not closure_by_lp(primitives_by_hand([point()] * 2, p[0], -p[0], o[0], 0.05, 8))
    # with soft fingers the torsion resists that moment: force closure
    assert M.force_closure([soft()] * 2, p, -p, o)[0]
    # every contact at the origin: no moments at all (a 3-D hull in 6-D)
    z = np.zeros((1, 3, 3))
    table = M.metrics_table([point()] * 3, z, -np.eye(3)[None], o, capacity=False, norms=("L1", "Linf"))
    assert table["epsilon_L1"][0] == table["epsilon_Linf"][0] == 0.0 and not table["force_closure"][0]
    assert table["torque_scale"][0] == 1.0
    # fewer primitives than a 6-D simplex needs
    assert M.ferrari_canny([point()], p[:, :1], -p[:, :1], o, edges=3)[0] == 0.0


def test_epsilon_is_unit_consistent(rng):
    """Scaling the whole grasp by s (default torque scale, point contacts) leaves epsilon unchanged."""
    layout = [point(0.6)] * 4
    p, n = on_sphere(rng, 8, 4)
    o = rng.normal(scale=0.005, size=(8, 3))
    np.testing.assert_allclose(M.ferrari_canny(layout, 37.0 * p, n, 37.0 * o),
                               M.ferrari_canny(layout, p, n, o), atol=ATOL)


# ------------------------------------------------------------------------------------------------
# Ferrari-Canny L-infinity


@pytest.mark.parametrize("layout, edges", [
    ((soft(0.5, 0.02), point(0.8)), 3),
    ((point(0.6), point(0.8), point(0.5)), 3),
])
def test_linf_epsilon_against_support_function_and_lp(rng, layout, edges):
    B = 6
    p, n = on_sphere(rng, B, len(layout))
    if len(layout) == 2:  # near-antipodal: a two-finger grasp that can be force closure
        p[:, 1] = -p[:, 0] + rng.normal(scale=0.003, size=(B, 3))
        n[:, 1] = -n[:, 0] + rng.normal(scale=0.1, size=(B, 3))
    o = np.zeros((B, 3))
    eps = M.ferrari_canny(layout, p, n, o, edges=edges, norm="Linf")
    eps1 = M.ferrari_canny(layout, p, n, o, edges=edges, norm="L1")
    np.testing.assert_array_equal(eps > 0, eps1 > 0)  # the same force closure
    assert np.all(eps >= eps1 - ATOL)  # the L1 set lies inside the L-infinity one
    assert (eps > 0).any()
    L = M.torque_scales(p, o, None)
    u = rng.normal(size=(4000, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for b in np.flatnonzero(eps > 0):
        W = primitives_by_hand(layout, p[b], n[b], o[b], L[b], edges)
        sizes = [edges + 2 * (c.model == "soft") for c in layout]
        blocks = np.split(W, np.cumsum(sizes)[:-1])
        # the ball of radius eps lies inside: h(u) >= eps for every direction
        assert support_linf(blocks, u).min() >= eps[b] - ATOL
        if len(layout) == 2:  # 6 x 4 candidates: enumerate the facets, then the LP along the nearest one
            cand = (np.concatenate([np.zeros((1, 6)), blocks[0]])[:, None]
                    + np.concatenate([np.zeros((1, 6)), blocks[1]])[None]).reshape(-1, 6)
            assert eps[b] == pytest.approx(epsilon_by_enumeration(cand), abs=ATOL)
        # the ray along the direction where h is least among the samples leaves the LP's set at
        # h(u) or less... and never before eps
        best = u[np.argmin(support_linf(blocks, u))]
        assert ray_linf(blocks, best) >= eps[b] - 1e-8


def test_linf_ray_lp_on_the_cube():
    """The LP form of the L-infinity set (no Minkowski sum) meets the torque direction at 6 mu / sqrt 3."""
    mu = 0.5
    p, n = cube_grasp()
    W = primitives_by_hand([point(mu)] * 6, p[0], n[0], np.zeros(3), 1.0, 4)
    u = np.r_[0, 0, 0, 1, 1, 1] / math.sqrt(3)
    assert ray_linf(np.split(W, 6), u) == pytest.approx(6 * mu / math.sqrt(3), abs=1e-8)


def test_linf_size_limit():
    p, n = on_sphere(np.random.default_rng(0), 1, 5)
    with pytest.raises(ValueError, match="LINF_MAX_POINTS"):
        M.ferrari_canny([soft()] * 5, p, n, np.zeros((1, 3)), norm="Linf")


# ------------------------------------------------------------------------------------------------
# singular values


def test_singular_values_against_a_hand_built_G(rng):
    layout = [soft(0.5, 0.02), point(0.7), soft(0.9, 0.01), point(0.3)]
    B = 10
    p, n = on_sphere(rng, B, 4)
    o = rng.normal(scale=0.01, size=(B, 3))
    for scale in (None, 0.3, 1.0):
        smin, iso = M.grasp_matrix_singular_values(layout, p, n, o, torque_scale=scale)
        L = M.torque_scales(p, o, scale)
        for b in range(B):
            cols = []
            for c, pi, ni in zip(layout, p[b], n[b], strict=True):
                nn = ni / np.linalg.norm(ni)
                # any orthonormal tangents: the singular values do not depend on which
                a = np.linalg.svd(np.eye(3) - np.outer(nn, nn))[0][:, :2] @ np.linalg.qr(rng.normal(size=(2, 2)))[0]
                r = pi - o[b]
                for t in (a[:, 0], a[:, 1], nn):
                    cols.append(np.concatenate([t, np.cross(r, t) / L[b]]))
                if c.model == "soft":
                    cols.append(np.concatenate([np.zeros(3), nn]))  # the torsion, as m / L, on moments / L
            s = np.linalg.svd(np.array(cols).T, compute_uv=False)
            assert smin[b] == pytest.approx(s[5], abs=1e-12)
            assert iso[b] == pytest.approx(s[5] / s[0], abs=1e-12)
    # with L = 1: graspopt's own G in SI
    smin, _ = M.grasp_matrix_singular_values(layout, p, n, o, torque_scale=1.0)
    g = Grasp.from_arrays(p[0], n[0], layout, o[0])
    assert smin[0] == pytest.approx(np.linalg.svd(g.G, compute_uv=False)[5], abs=1e-12)
    # fewer than six contact coordinates
    assert M.grasp_matrix_singular_values([point()], p[:, :1], n[:, :1], o)[0].tolist() == [0.0] * B


# ------------------------------------------------------------------------------------------------
# load capacity, the table, bulk = loop


def test_capacity_matches_load_capacity_and_reports_failures(rng):
    layout = [soft(0.6, 0.01)] * 3
    p, n = on_sphere(rng, 3, 3)
    o = np.zeros((3, 3))
    # grasp 2: every finger on the top pushing down with f_min > 0: cannot even hold no load
    firm = [Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.6, f_nom=1.0, f_crush=10.0, torsion=0.01,
                    f_min=0.5)] * 3
    p[2] = [[0.01, 0, 0.05], [-0.01, 0, 0.05], [0, 0.01, 0.05]]
    n[2] = [[0, 0, -1]] * 3
    res = M.load_capacity_along_gravity(firm, p, n, o)
    for b in range(2):
        ref = load_capacity(Grasp.from_arrays(p[b], n[b], firm, o[b]), [0, 0, -1, 0, 0, 0])
        assert res.capacity[b] == ref.capacity and res.status[b] == ref.status and res.limit[b] == ref.limit.kind
    assert math.isnan(res.capacity[2]) and res.status[2].startswith("infeasible:") and res.limit[2] == ""
    kg = M.load_capacity_along_gravity(layout, p[:1], n[:1], o[:1], gravity=(0, 0, -9.81))
    one = M.load_capacity_along_gravity(layout, p[:1], n[:1], o[:1])
    assert kg.capacity[0] == pytest.approx(one.capacity[0] / 9.81, rel=1e-6)


def test_table_is_the_functions_and_bulk_is_the_loop(rng):
    layout = [soft(0.5, 0.01), point(0.8), soft(0.7, 0.02)]
    B = 5
    p, n = on_sphere(rng, B, 3)
    o = rng.normal(scale=0.005, size=(B, 3))
    table = M.metrics_table(layout, p, n, o, edges=4, norms=("L1", "Linf"))
    assert set(table) == {"torque_scale", "force_closure", "epsilon_L1", "epsilon_Linf", "sigma_min", "isotropy",
                          "capacity_gravity", "capacity_status", "capacity_limit"}
    assert all(len(v) == B for v in table.values())
    np.testing.assert_array_equal(table["epsilon_L1"], M.ferrari_canny(layout, p, n, o, edges=4))
    np.testing.assert_array_equal(table["epsilon_Linf"], M.ferrari_canny(layout, p, n, o, edges=4, norm="Linf"))
    np.testing.assert_array_equal(table["force_closure"], M.force_closure(layout, p, n, o, edges=4))
    smin, iso = M.grasp_matrix_singular_values(layout, p, n, o)
    np.testing.assert_array_equal(table["sigma_min"], smin)
    np.testing.assert_array_equal(table["isotropy"], iso)
    for b in range(B):
        one = M.metrics_table(Grasp(layout), p[b:b + 1], n[b:b + 1], o[b:b + 1], edges=4, norms=("Linf", "L1"))
        for key, col in table.items():
            if key in ("sigma_min", "isotropy"):  # a batched SVD may round differently from a single one
                assert one[key][0] == pytest.approx(col[b], abs=1e-14)
            else:
                assert one[key][0] == col[b] or (np.isnan(one[key][0]) and np.isnan(col[b])), key
    empty = M.metrics_table(layout, p[:0], n[:0], o[:0])
    assert all(len(v) == 0 for v in empty.values())


# ------------------------------------------------------------------------------------------------
# validation


@pytest.mark.parametrize("change, match", [
    ({"positions": np.zeros((2, 2, 3))}, r"positions of shape \(2, 2, 3\): must be \(B, 3, 3\)"),
    ({"normals": np.ones((2, 3, 2))}, r"normals of shape \(2, 3, 2\): must be \(2, 3, 3\)"),
    ({"origins": np.zeros(3)}, r"origins of shape \(3,\): must be \(2, 3\)"),
    ({"positions": np.full((2, 3, 3), np.nan)}, "positions: entries must be finite"),
    ({"normals": np.zeros((2, 3, 3))}, r"normals\[0, 0\]=\[0.0, 0.0, 0.0\]: must be a non-zero vector"),
    ({"norm": "L2"}, "norm='L2': must be 'L1' or 'Linf'"),
    ({"edges": 2}, "edges=2: must be >= 3"),
    ({"edges": 4.0}, "edges=4.0: must be an integer >= 3"),
    ({"torque_scale": -1.0}, "torque_scale=-1.0: must be one length or 2 lengths"),
    ({"torque_scale": [1.0, 2.0, 3.0]}, "torque_scale=.*2 lengths"),
    ({"grasp_template": []}, "grasp_template: has no contacts"),
    ({"grasp_template": "soft"}, "grasp_template='soft': must be a graspopt.Grasp"),
])
def test_bad_input_is_a_value_error_naming_it(change, match):
    p, n = on_sphere(np.random.default_rng(1), 2, 3)
    args = {"grasp_template": [point()] * 3, "positions": p, "normals": n, "origins": np.zeros((2, 3)),
            "norm": "L1", "edges": 4, "torque_scale": None} | change
    with pytest.raises(ValueError, match=match):
        M.ferrari_canny(**args)


def test_table_refuses_bad_norms_and_gravity():
    p, n = on_sphere(np.random.default_rng(1), 1, 3)
    with pytest.raises(ValueError, match="norms='L1': must be a non-empty sequence"):
        M.metrics_table([point()] * 3, p, n, np.zeros((1, 3)), norms="L1")
    with pytest.raises(ValueError, match="gravity=.*not all zero"):
        M.load_capacity_along_gravity([point()] * 3, p, n, np.zeros((1, 3)), gravity=(0, 0, 0))


def test_docs_page_snippet_runs():
    page = (Path(__file__).parents[1] / "docs" / "metrics.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", page, flags=re.S)
    namespace: dict = {}
    exec(code.replace("print(", "(lambda *a: None)("), namespace)  # noqa: S102 - the page's own code
    table = namespace["table"]
    assert len(table["epsilon_L1"]) == 100 and table["force_closure"].any()
