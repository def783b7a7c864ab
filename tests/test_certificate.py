"""graspopt.certificate: the plan certificate's bound, checked against an independent optimum."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

import graspopt
from graspopt._certificate_kernels import _pairwise_sum, project_dual_compiled
from graspopt.certificate import (
    CERTIFY_RTOL,
    WIDTH_PAD,
    _cone_arrays,
    _plan_and_box,
    dual_from_plan,
    lower_bound,
    optimality_certificate,
    project_dual,
)
from graspopt.problem import NONNEG_CONE, SOC_CONE, ZERO_CONE, build_program
from graspopt.testing import random_grasp, random_wrench


def _pure_optimum(prog, data, b) -> float:
    """p* of the filled cone program (no tie-break) by Clarabel at tight tolerances: the independent optimum."""
    a = sp.csc_matrix(sp.csr_matrix((data, prog.indices, prog.indptr), shape=(prog.m, prog.n)))
    kinds = {ZERO_CONE: clarabel.ZeroConeT, NONNEG_CONE: clarabel.NonnegativeConeT, SOC_CONE: clarabel.SecondOrderConeT}
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    sol = clarabel.DefaultSolver(sp.csc_matrix((prog.n, prog.n)), prog.q, a, b,
                                 [kinds[kind](d) for kind, d in prog.cones], settings).solve()
    assert str(sol.status) in ("Solved", "AlmostSolved"), sol.status
    return float(sol.obj_val)


def _optimal_plans(seed: int, count: int):
    """(program, data, b, contact vector) of ``count`` random grasps (2-6 contacts, some with a passive
    contact) whose Clarabel plan is optimal."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        k = int(rng.integers(2, 7))
        g = random_grasp(rng, k, passive=bool(rng.random() < 0.3))
        w = random_wrench(rng)
        fp = graspopt.ForcePlanner(g, backend="clarabel")
        plan = fp.solve(w)
        if plan.status != "optimal":
            continue
        prog = build_program(fp.layout, "minmax")
        data, b = prog.data.copy(), prog.b.copy()
        prog.fill(data, b, g.G * fp.layout.scale, w)
        out.append((prog, data, b, plan.contact_vector))
    return out


class TestCompiledMatchesReference:
    """optimality_certificate's compiled kernels (graspopt._certificate_kernels) against the plain
    reference functions (dual_from_plan, project_dual, lower_bound) and an independent optimum."""

    def test_pairwise_sum_is_numpys_to_the_bit(self):
        """The bound's sums in numpy's order: Certificate.check recomputes them with np.sum."""
        rng = np.random.default_rng(0)
        for size in [*range(0, 300), 511, 512, 1000, 1023, 4097]:
            a = rng.standard_normal(size) * 10.0 ** rng.integers(-8, 8, size)
            assert _pairwise_sum(a) == float(a.sum()), size

    def test_projection_is_the_references_and_stays_in_the_cone(self):
        """Random points (most outside K*): the compiled projection is the reference's up to rounding, and
        the reference projection keeps it as it is (in K* however its norms round)."""
        prog, *_ = _optimal_plans(1, 1)[0]
        kinds, starts, dims, _ = _cone_arrays(prog.cones)
        rng = np.random.default_rng(2)
        for _ in range(200):
            y = rng.standard_normal(prog.m) * 10.0 ** rng.integers(-6, 6)
            mine = y.copy()
            project_dual_compiled(kinds, starts, dims, mine)
            ref = project_dual(y, prog.cones)
            assert np.abs(mine - ref).max() <= 1e-14 * np.abs(y).max()
            assert np.array_equal(project_dual(mine, prog.cones), mine)

    @pytest.mark.parametrize("seed,count", [(0, 25)])
    def test_compiled_bound_is_a_bound_and_as_tight_as_the_reference(self, seed, count):
        self._compare(seed, count)

    @pytest.mark.long
    def test_compiled_bound_on_300_grasps(self):
        self._compare(7, 300)

    @staticmethod
    def _compare(seed: int, count: int) -> None:
        """Both bounds below the independent optimum p* (Clarabel on the pure program); the compiled one
        within 1e-6 of the plan's value (as the reference's is) and recomputed to the bit by check()."""
        for prog, data, b, c in _optimal_plans(seed, count):
            p_star = _pure_optimum(prog, data, b)
            slack = 1e-8 * abs(p_star) + 1e-9  # Clarabel's own accuracy
            cert = optimality_certificate(prog, data, b, c)
            conic, z, value, lo, hi = _plan_and_box(prog, data, b, c)
            ref, _ = lower_bound(conic, dual_from_plan(conic, z, hi - lo + WIDTH_PAD), lo, hi)
            assert cert.value == value
            assert cert.lower_bound <= p_star + slack and ref <= p_star + slack
            assert p_star <= value + slack
            assert cert.relative_gap <= CERTIFY_RTOL, (cert.relative_gap, (value - ref) / value)
            assert cert.check()

    def test_a_solvers_dual_point_is_projected_and_bounded_as_the_reference_does(self):
        """y given: the compiled projection and bound agree with project_dual + lower_bound (to rounding),
        and the bound is below the independent optimum."""
        rng = np.random.default_rng(3)
        for prog, data, b, c in _optimal_plans(4, 5):
            p_star = _pure_optimum(prog, data, b)
            conic, _, value, lo, hi = _plan_and_box(prog, data, b, c)
            y = rng.standard_normal(prog.m)  # far from optimal: its own (weak) bound is kept only if better
            cert = optimality_certificate(prog, data, b, c, y=y)
            ref, _ = lower_bound(conic, project_dual(y, conic.cones), lo, hi)
            assert cert.lower_bound >= ref - 1e-12 * max(1.0, abs(ref))
            assert cert.lower_bound <= p_star + 1e-8 * abs(p_star) + 1e-9
            assert cert.check()

    def test_a_dual_point_of_the_wrong_shape_is_refused(self):
        prog, data, b, c = _optimal_plans(5, 1)[0]
        with pytest.raises(ValueError, match="y: shape"):
            optimality_certificate(prog, data, b, c, y=np.zeros(prog.m + 1))
