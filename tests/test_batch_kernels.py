"""plan_batch's compiled steps after the solves, each against the plain Python it replaces.

The reference in each test is the code a single ForcePlanner call runs (numpy's matrix_rank and svd,
solvers.base.polish, certificate.complete, Certifier.lower_bounds), applied row by row to the same
kernel answers; the batch's compiled path must give the same numbers to the bit.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from graspopt import batch, plan_batch
from graspopt.certificate import Certifier, complete
from graspopt.kernels import singular_values_compiled
from graspopt.problem import Layout, build_program
from graspopt.solvers.base import polish
from graspopt.solvers.native import NativeBackend, dual_certified
from graspopt.testing import random_grasp, random_wrench


def _matrices(rng: np.random.Generator) -> list[np.ndarray]:
    """6 x n matrices: random, of rank 1 to 5, scaled from 1e-6 to 1e9, with a smallest singular value
    just above or below plan_batch's 1e-9, and taller than wide."""
    out = []
    for n in (6, 7, 12, 16, 24):
        out.append(rng.normal(size=(6, n)))
        for r in (1, 3, 4, 5):
            out.append(rng.normal(size=(6, r)) @ rng.normal(size=(r, n)))
        for s in (1e-6, 1e9):
            out.append(s * rng.normal(size=(6, n)))
        U, _, Vt = np.linalg.svd(rng.normal(size=(6, n)), full_matrices=False)
        for smallest in (1e-9 * (1 + 1e-4), 1e-9 * (1 - 1e-4), 1e-12, 0.0):
            out.append(U @ np.diag([3.0, 2.0, 1.0, 0.5, 0.1, smallest]) @ Vt)
    out += [rng.normal(size=(6, 3)), rng.normal(size=(6, 4)), np.zeros((6, 8))]
    return out


def test_compiled_singular_values_and_rank_equal_lapacks():
    rng = np.random.default_rng(0)
    for A in _matrices(rng):
        sv = np.empty(min(A.shape))
        singular_values_compiled(np.ascontiguousarray(A), sv)
        reference = np.linalg.svd(A, compute_uv=False)
        np.testing.assert_allclose(sv, reference, rtol=0.0, atol=64 * np.finfo(float).eps * reference[0] + 1e-300)
        # numpy.linalg.matrix_rank's rule, the decision plan_batch takes from these values
        assert int((sv > batch.RANK_TOL).sum()) == np.linalg.matrix_rank(A, tol=batch.RANK_TOL)


def _kernel_answers(seed: int, k: int, model: str | None, passive: bool, objective: str, B: int = 60):
    """A batch's kernel answers (batch._solve) with two rows whose grip transform has rank < 6."""
    rng = np.random.default_rng(seed)
    grasp = random_grasp(rng, k, model=model, passive=passive)
    P = grasp.positions + rng.normal(scale=3e-3, size=(B, k, 3))
    N = grasp.normals + rng.normal(scale=0.1, size=(B, k, 3))
    N /= np.linalg.norm(N, axis=2, keepdims=True)
    W = np.stack([random_wrench(rng, force=1.0, moment=0.01) for _ in range(B)]) * rng.uniform(0.1, 30, size=(B, 1))
    for row in (4, 9):  # every contact at one point: rank 3 (point) or 4 (soft)
        P[row] = P[row, 0]
        N[row] = N[row, 0]
    layout = Layout.from_grasp(grasp)
    backend = NativeBackend(layout, objective)
    origins = np.ascontiguousarray(np.broadcast_to(grasp.origin, (B, 3)))
    X, _frames, G, info = batch._solve(P, N, W, origins, layout, backend)
    codes = info[:, 0].astype(np.int64)
    solved = (codes == 0) | ((codes == 1) & dual_certified(info))
    return layout, backend, X, G, W, solved


CASES = [(1, 4, "soft", False, "minmax"), (2, 3, None, True, "minmax"), (3, 4, "point", False, "minmax"),
         (4, 4, "soft", True, "sum"), (5, 3, None, False, "min_normal")]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[2]}-{c[4]}")
def test_compiled_rank_polish_and_completion_equal_the_python_steps(case):
    layout, backend, X, G, W, solved = _kernel_answers(*case)
    program = backend.program
    cert_program = build_program(layout, case[4])
    x, Gs, full_rank, Z = batch._finish(X, G, W, solved, layout, backend.kp.new_of, program, cert_program)
    # the reference: what plan_batch did row by row in Python
    z = X[:, backend.kp.new_of]
    x_ref = z[:, : layout.n_vars].copy()
    Gs_ref = G * layout.scale
    rank_ref = np.linalg.matrix_rank(Gs_ref, tol=1e-9) == 6
    for g in np.flatnonzero(solved & rank_ref):
        polish(x_ref[g], Gs_ref[g], W[g], layout, z[g, program.i_delta])
    with np.errstate(divide="ignore", invalid="ignore"):
        Z_ref = np.array([complete(cert_program, layout.scale * row) for row in x_ref])
    assert not rank_ref[[4, 9]].any() and rank_ref.sum() >= len(rank_ref) - 2 and solved.any()
    np.testing.assert_array_equal(full_rank, rank_ref)
    np.testing.assert_array_equal(Gs, Gs_ref)
    np.testing.assert_array_equal(x, x_ref)
    np.testing.assert_array_equal(Z, Z_ref)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[2]}-{c[4]}")
def test_compiled_certificates_equal_certifier_lower_bounds(case):
    layout, backend, X, G, W, solved = _kernel_answers(*case)
    cert_program = build_program(layout, case[4])
    x, Gs, full_rank, Z = batch._finish(X, G, W, solved, layout, backend.kp.new_of, backend.program, cert_program)
    rows = np.flatnonzero(solved & full_rank)
    c = layout.scale * x[rows]
    fast = batch._lower_bounds(cert_program, Gs[rows], W[rows], c, Z[rows])
    reference = Certifier(build_program(layout, case[4])).lower_bounds(Gs[rows], W[rows], c)
    assert np.isfinite(reference[0]).sum() >= len(rows) // 2
    for got, want in zip(fast, reference, strict=True):
        np.testing.assert_array_equal(got, want)


def test_plan_batch_is_the_same_on_one_thread_and_on_all():
    """Each grasp's work is its own (its workspaces, its polish, its certificate): the thread count
    cannot change a bit of any plan."""
    rng = np.random.default_rng(8)
    grasp = random_grasp(rng, 4, model="soft")
    B = 64
    P = grasp.positions + rng.normal(scale=3e-3, size=(B, 4, 3))
    N = grasp.normals + rng.normal(scale=0.1, size=(B, 4, 3))
    W = np.stack([random_wrench(rng, force=1.0, moment=0.01) for _ in range(B)])
    many = plan_batch(P, N, W, grasp)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = plan_batch(P, N, W, grasp)
    finally:
        numba.set_num_threads(threads)
    assert many.is_optimal().sum() >= B // 2
    for name in ("objective", "contact_vector", "forces_world", "lower_bound", "equilibrium_residual", "iterations"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)
    np.testing.assert_array_equal(one.status, many.status)
