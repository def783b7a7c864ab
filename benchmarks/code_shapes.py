"""The native kernel's block linear algebra in four code shapes: a C++ extension
was to be measured before any switch away from numba (docs/decisions.md).

One interior-point iteration's KKT work at 4 soft contacts, as ``graspopt.solvers.kkt`` does it
(dense 13 x 13 blocks, a Schur complement over 8 unknowns): per block L D L', V = L^-1 B,
S -= V' D^-1 V, the L D L' of S, then 4 solves (forward per block, y -= V' D^-1 u, the Schur
solves, back per block).  The same arithmetic, in the same order, as

- ``numba loops``: numba, loops over runtime sizes (the kernel's shape);
- ``C loops``: the same loops in C++ (g++ -O2, and -O3 -march=native), sizes at run time or
  fixed at compile time (templates);
- ``straight-line C``: C generated for this one layout, every loop unrolled (what a code
  generator such as QOCO's emits), g++ -O2;
- ``straight-line numba`` (``--numba-straight``): the same generated code as Python, compiled by
  numba (slow to compile: the compile time is reported).

Every shape must give the same bits (checked, no fast-math, no contraction); then each is timed
interleaved, best of the rounds.  Needs g++ (skipped shapes are reported).

    python benchmarks/code_shapes.py [--reps N] [--rounds N] [--numba-straight] [--json]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

NB, N, NY = 4, 13, 8  # blocks (contacts), block size (7 columns + 6 cone rows), Schur unknowns
SOLVES = 4  # solves an iteration (measured: 4.4 at 4 contacts)


@njit(cache=False)
def _ldl(K, D, ld):
    """L D L' of K in place (lower triangle), as graspopt.solvers.kkt._ldl (without its pivot guard)."""
    n = K.shape[0]
    for j in range(n):
        dj = K[j, j]
        for k in range(j):
            ld[k] = K[j, k] * D[k]
            dj -= K[j, k] * ld[k]
        D[j] = dj
        inv = 1.0 / dj
        for i in range(j + 1, n):
            acc = K[i, j]
            for k in range(j):
                acc -= K[i, k] * ld[k]
            K[i, j] = acc * inv


@njit(cache=False)
def _factor_loops(K, D, V, VD, S, Sd, ld, K0, B0, S0):
    nb, n, ny = K.shape[0], K.shape[1], S.shape[0]
    S[:, :] = S0
    for bk in range(nb):
        Kb, Db, Vb, VDb = K[bk], D[bk], V[bk], VD[bk]
        for i in range(n):
            for j in range(n):
                Kb[i, j] = K0[bk, i, j]
        _ldl(Kb, Db, ld)
        for i in range(n):
            ld[i] = 1.0 / Db[i]
        for c in range(ny):
            for i in range(n):
                acc = B0[bk, c, i]
                for k in range(i):
                    acc -= Kb[i, k] * Vb[c, k]
                Vb[c, i] = acc
            for i in range(n):
                VDb[c, i] = Vb[c, i] * ld[i]
        for i in range(ny):
            for j in range(i + 1):
                acc = 0.0
                for k in range(n):
                    acc += Vb[i, k] * VDb[j, k]
                S[i, j] -= acc
    _ldl(S, Sd, ld)


@njit(cache=False)
def _solve_loops(K, D, V, VD, S, Sd, u, y, rhs):
    nb, n, ny = K.shape[0], K.shape[1], S.shape[0]
    for i in range(ny):
        y[i] = rhs[nb * n + i]
    for bk in range(nb):
        Kb, ub, VDb = K[bk], u[bk], VD[bk]
        for i in range(n):
            acc = rhs[bk * n + i]
            for k in range(i):
                acc -= Kb[i, k] * ub[k]
            ub[i] = acc
        for c in range(ny):
            acc = 0.0
            for i in range(n):
                acc += VDb[c, i] * ub[i]
            y[c] -= acc
    for i in range(ny):
        acc = y[i]
        for k in range(i):
            acc -= S[i, k] * y[k]
        y[i] = acc
    for i in range(ny):
        y[i] /= Sd[i]
    for i in range(ny - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, ny):
            acc -= S[k, i] * y[k]
        y[i] = acc
    for bk in range(nb):
        Kb, Db, ub, Vb = K[bk], D[bk], u[bk], V[bk]
        for c in range(ny):
            yc = y[c]
            for i in range(n):
                ub[i] -= Vb[c, i] * yc
        for i in range(n):
            ub[i] /= Db[i]
        for i in range(n - 1, -1, -1):
            acc = ub[i]
            for k in range(i + 1, n):
                acc -= Kb[k, i] * ub[k]
            ub[i] = acc


@njit(cache=False)
def _iteration_loops(reps, K, D, V, VD, S, Sd, ld, K0, B0, S0, u, y, rhs):
    for _ in range(reps):
        _factor_loops(K, D, V, VD, S, Sd, ld, K0, B0, S0)
        for _s in range(SOLVES):
            _solve_loops(K, D, V, VD, S, Sd, u, y, rhs)


# The same loops in C++; Sz<0> reads the size at run time, Sz<13> / Sz<8> fix it at compile time.
C_LOOPS = r"""
template <int V> struct Sz { static constexpr int v = V; };
// L D L' of K[:n, :n] in place (row-major, lower triangle; unit diagonal implied): solvers.kkt._ldl's loops
template <int F> static inline void ldl(double* K, double* D, double* ld, int n_) {
    const int n = F > 0 ? F : n_;
    for (int j = 0; j < n; ++j) {
        double dj = K[j * n + j];
        for (int k = 0; k < j; ++k) { ld[k] = K[j * n + k] * D[k]; dj -= K[j * n + k] * ld[k]; }
        D[j] = dj; double inv = 1.0 / dj;
        for (int i = j + 1; i < n; ++i) {
            double acc = K[i * n + j];
            for (int k = 0; k < j; ++k) acc -= K[i * n + k] * ld[k];
            K[i * n + j] = acc * inv;
        }
    }
}
template <class TN, class TY> static inline void factor(double* K, double* D, double* V, double* VD, double* S,
        double* Sd, double* ld, int nb, int N_, int ny_, const double* K0, const double* B0, const double* S0) {
    const int N = TN::v > 0 ? TN::v : N_, ny = TY::v > 0 ? TY::v : ny_;
    for (int i = 0; i < ny * ny; ++i) S[i] = S0[i];
    for (int bk = 0; bk < nb; ++bk) {
        double *Kb = K + bk * N * N, *Db = D + bk * N, *Vb = V + bk * ny * N, *VDb = VD + bk * ny * N;
        for (int i = 0; i < N * N; ++i) Kb[i] = K0[bk * N * N + i];
        ldl<TN::v>(Kb, Db, ld, N);
        for (int i = 0; i < N; ++i) ld[i] = 1.0 / Db[i];
        for (int c = 0; c < ny; ++c) {
            for (int i = 0; i < N; ++i) {
                double acc = B0[bk * ny * N + c * N + i];
                for (int k = 0; k < i; ++k) acc -= Kb[i * N + k] * Vb[c * N + k];
                Vb[c * N + i] = acc;
            }
            for (int i = 0; i < N; ++i) VDb[c * N + i] = Vb[c * N + i] * ld[i];
        }
        for (int i = 0; i < ny; ++i) for (int j = 0; j <= i; ++j) {
            double acc = 0.0;
            for (int k = 0; k < N; ++k) acc += Vb[i * N + k] * VDb[j * N + k];
            S[i * ny + j] -= acc;
        }
    }
    ldl<TY::v>(S, Sd, ld, ny);
}
template <class TN, class TY> static inline void solve(const double* K, const double* D, const double* V,
        const double* VD, const double* S, const double* Sd, double* u, double* y, int nb, int N_, int ny_,
        const double* rhs) {
    const int N = TN::v > 0 ? TN::v : N_, ny = TY::v > 0 ? TY::v : ny_;
    for (int i = 0; i < ny; ++i) y[i] = rhs[nb * N + i];
    for (int bk = 0; bk < nb; ++bk) {
        const double *Kb = K + bk * N * N, *VDb = VD + bk * ny * N; double* ub = u + bk * N;
        for (int i = 0; i < N; ++i) {
            double acc = rhs[bk * N + i];
            for (int k = 0; k < i; ++k) acc -= Kb[i * N + k] * ub[k];
            ub[i] = acc;
        }
        for (int c = 0; c < ny; ++c) {
            double acc = 0.0;
            for (int i = 0; i < N; ++i) acc += VDb[c * N + i] * ub[i];
            y[c] -= acc;
        }
    }
    for (int i = 0; i < ny; ++i) {
        double acc = y[i];
        for (int k = 0; k < i; ++k) acc -= S[i * ny + k] * y[k];
        y[i] = acc;
    }
    for (int i = 0; i < ny; ++i) y[i] /= Sd[i];
    for (int i = ny - 1; i >= 0; --i) {
        double acc = y[i];
        for (int k = i + 1; k < ny; ++k) acc -= S[k * ny + i] * y[k];
        y[i] = acc;
    }
    for (int bk = 0; bk < nb; ++bk) {
        const double *Kb = K + bk * N * N, *Db = D + bk * N, *Vb = V + bk * ny * N; double* ub = u + bk * N;
        for (int c = 0; c < ny; ++c) { double yc = y[c]; for (int i = 0; i < N; ++i) ub[i] -= Vb[c * N + i] * yc; }
        for (int i = 0; i < N; ++i) ub[i] /= Db[i];
        for (int i = N - 1; i >= 0; --i) {
            double acc = ub[i];
            for (int k = i + 1; k < N; ++k) acc -= Kb[k * N + i] * ub[k];
            ub[i] = acc;
        }
    }
}
extern "C" void run(int fixed, int reps, int nb, int N, int ny, const double* K0, const double* B0, const double* S0,
        const double* rhs, double* K, double* D, double* V, double* VD, double* S, double* Sd, double* ld, double* u,
        double* y) {
    for (int r = 0; r < reps; ++r) {
        if (fixed) { factor<Sz<13>, Sz<8>>(K, D, V, VD, S, Sd, ld, nb, N, ny, K0, B0, S0);
                     for (int s = 0; s < SOLVES; ++s) solve<Sz<13>, Sz<8>>(K, D, V, VD, S, Sd, u, y, nb, N, ny, rhs); }
        else { factor<Sz<0>, Sz<0>>(K, D, V, VD, S, Sd, ld, nb, N, ny, K0, B0, S0);
               for (int s = 0; s < SOLVES; ++s) solve<Sz<0>, Sz<0>>(K, D, V, VD, S, Sd, u, y, nb, N, ny, rhs); }
    }
}
"""


def straight_line(lang: str) -> str:
    """The factor and solve above with every loop unrolled for (NB, N, NY): C or Python (numba) source.

    Flat row-major arrays; the sums keep the loops' order (0.0 + a + b + ... for the dot products),
    so the results are the same bits.
    """
    out: list[str] = []
    c = lang == "c"
    local = "double " if c else ""
    end = ";" if c else ""
    ind = "  " if c else "    "

    def e(text: str) -> None:
        out.append(ind + text + end)

    out.append("static void factor(double* K, double* D, double* V, double* VD, double* S, double* Sd, "
               "const double* K0, const double* B0, const double* S0) {" if c
               else "def factor(K, D, V, VD, S, Sd, K0, B0, S0):")
    for i in range(NY * NY):
        e(f"S[{i}] = S0[{i}]")
    for bk in range(NB):
        k0, b0, d0 = bk * N * N, bk * NY * N, bk * N
        for i in range(N * N):
            e(f"K[{k0 + i}] = K0[{k0 + i}]")
        for j in range(N):
            for k in range(j):
                e(f"{local}l{bk}_{j}_{k} = K[{k0 + j * N + k}] * D[{d0 + k}]")
            terms = [f"K[{k0 + j * N + j}]"] + [f"K[{k0 + j * N + k}] * l{bk}_{j}_{k}" for k in range(j)]
            e(f"D[{d0 + j}] = " + " - ".join(terms))
            e(f"{local}v{bk}_{j} = 1.0 / D[{d0 + j}]")
            for i in range(j + 1, N):
                terms = [f"K[{k0 + i * N + j}]"] + [f"K[{k0 + i * N + k}] * l{bk}_{j}_{k}" for k in range(j)]
                e(f"K[{k0 + i * N + j}] = (" + " - ".join(terms) + f") * v{bk}_{j}")
        for i in range(N):
            e(f"{local}r{bk}_{i} = 1.0 / D[{d0 + i}]")
        for col in range(NY):
            for i in range(N):
                terms = [f"B0[{b0 + col * N + i}]"] + [f"K[{k0 + i * N + k}] * V[{b0 + col * N + k}]" for k in range(i)]
                e(f"V[{b0 + col * N + i}] = " + " - ".join(terms))
            for i in range(N):
                e(f"VD[{b0 + col * N + i}] = V[{b0 + col * N + i}] * r{bk}_{i}")
        for i in range(NY):
            for j in range(i + 1):
                terms = ["0.0"] + [f"V[{b0 + i * N + k}] * VD[{b0 + j * N + k}]" for k in range(N)]
                e(f"S[{i * NY + j}] -= " + " + ".join(terms))
    for j in range(NY):
        for k in range(j):
            e(f"{local}s_{j}_{k} = S[{j * NY + k}] * Sd[{k}]")
        e(f"Sd[{j}] = " + " - ".join([f"S[{j * NY + j}]"] + [f"S[{j * NY + k}] * s_{j}_{k}" for k in range(j)]))
        e(f"{local}sv{j} = 1.0 / Sd[{j}]")
        for i in range(j + 1, NY):
            terms = [f"S[{i * NY + j}]"] + [f"S[{i * NY + k}] * s_{j}_{k}" for k in range(j)]
            e(f"S[{i * NY + j}] = (" + " - ".join(terms) + f") * sv{j}")
    if c:
        out.append("}")
    out.append("static void solve(const double* K, const double* D, const double* V, const double* VD, "
               "const double* S, const double* Sd, double* u, double* y, const double* rhs) {" if c
               else "def solve(K, D, V, VD, S, Sd, u, y, rhs):")
    for i in range(NY):
        e(f"y[{i}] = rhs[{NB * N + i}]")
    for bk in range(NB):
        k0, b0, u0 = bk * N * N, bk * NY * N, bk * N
        for i in range(N):
            terms = [f"rhs[{u0 + i}]"] + [f"K[{k0 + i * N + k}] * u[{u0 + k}]" for k in range(i)]
            e(f"u[{u0 + i}] = " + " - ".join(terms))
        for col in range(NY):
            e(f"y[{col}] -= " + " + ".join(["0.0"] + [f"VD[{b0 + col * N + i}] * u[{u0 + i}]" for i in range(N)]))
    for i in range(NY):
        e(f"y[{i}] = " + " - ".join([f"y[{i}]"] + [f"S[{i * NY + k}] * y[{k}]" for k in range(i)]))
    for i in range(NY):
        e(f"y[{i}] /= Sd[{i}]")
    for i in range(NY - 1, -1, -1):
        e(f"y[{i}] = " + " - ".join([f"y[{i}]"] + [f"S[{k * NY + i}] * y[{k}]" for k in range(i + 1, NY)]))
    for bk in range(NB):
        k0, b0, u0 = bk * N * N, bk * NY * N, bk * N
        for col in range(NY):
            for i in range(N):
                e(f"u[{u0 + i}] -= V[{b0 + col * N + i}] * y[{col}]")
        for i in range(N):
            e(f"u[{u0 + i}] /= D[{u0 + i}]")
        for i in range(N - 1, -1, -1):
            e(f"u[{u0 + i}] = " + " - ".join([f"u[{u0 + i}]"] + [f"K[{k0 + k * N + i}] * u[{u0 + k}]"
                                                                 for k in range(i + 1, N)]))
    if c:
        out.append("}")
        out.append("extern \"C\" void run(int reps, const double* K0, const double* B0, const double* S0, "
                   "const double* rhs, double* K, double* D, double* V, double* VD, double* S, double* Sd, "
                   "double* u, double* y) {")
        out.append(f"  for (int r = 0; r < reps; ++r) {{ factor(K, D, V, VD, S, Sd, K0, B0, S0); "
                   f"for (int s = 0; s < {SOLVES}; ++s) solve(K, D, V, VD, S, Sd, u, y, rhs); }}")
        out.append("}")
    return "\n".join(out) + "\n"


def _problem(seed: int) -> dict[str, np.ndarray]:
    """Positive definite blocks (the values do not change the work; the kernel's are quasi-definite)."""
    rng = np.random.default_rng(seed)
    K0 = np.empty((NB, N, N))
    for b in range(NB):
        M = rng.standard_normal((N, N))
        K0[b] = M @ M.T + N * np.eye(N)
    return {"K0": K0, "B0": 0.1 * rng.standard_normal((NB, NY, N)), "S0": 100.0 * np.eye(NY),
            "rhs": rng.standard_normal(NB * N + NY)}


def _gxx(source: str, flags: list[str], folder: Path, name: str) -> ctypes.CDLL:
    src = folder / f"{name}.cpp"
    src.write_text(f"#define SOLVES {SOLVES}\n" + source)
    lib = folder / f"{name}.so"
    # no fast-math, no contraction into FMAs: the same roundings as numba's code
    subprocess.run(["g++", *flags, "-ffp-contract=off", "-fno-fast-math", "-shared", "-fPIC", "-o", str(lib),
                    str(src)], check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


def measure(reps: int = 20000, rounds: int = 5, numba_straight: bool = False, seed: int = 0) -> dict[str, Any]:
    """Time per iteration's factor + SOLVES solves of every code shape (us, best of ``rounds``), their
    speed-up over numba loops, and whether each gave numba loops' bits."""
    p = _problem(seed)
    K0, B0, S0, rhs = p["K0"], p["B0"], p["S0"], p["rhs"]
    K, D = np.zeros((NB, N, N)), np.zeros((NB, N))
    V, VD = np.zeros((NB, NY, N)), np.zeros((NB, NY, N))
    S, Sd, ld, u, y = np.zeros((NY, NY)), np.zeros(NY), np.zeros(64), np.zeros((NB, N)), np.zeros(NY)
    ptr = ctypes.POINTER(ctypes.c_double)

    def c_args(*arrays: np.ndarray) -> list[Any]:
        return [a.ctypes.data_as(ptr) for a in arrays]

    shapes: dict[str, Callable[[int], None]] = {
        "numba loops": lambda r: _iteration_loops(r, K, D, V, VD, S, Sd, ld, K0, B0, S0, u, y, rhs)}
    notes: dict[str, Any] = {}
    folder = Path(tempfile.mkdtemp(prefix="graspopt-shapes-"))
    try:
        if shutil.which("g++"):
            for tag, flags in (("-O2", ["-O2"]), ("-O3 -march=native", ["-O3", "-march=native"])):
                lib = _gxx(C_LOOPS, flags, folder, "loops" + tag.replace(" ", "").replace("=", ""))
                for fixed in (0, 1):
                    shapes[f"C loops {tag}, sizes {'fixed' if fixed else 'at run time'}"] = (
                        lambda r, lib=lib, fixed=fixed: lib.run(fixed, r, NB, N, NY, *c_args(
                            K0, B0, S0, rhs, K, D, V, VD, S, Sd, ld, u, y)))
            start = time.perf_counter()
            lib = _gxx(straight_line("c"), ["-O2"], folder, "straight")
            notes["straight-line C compile s"] = time.perf_counter() - start
            shapes["straight-line C -O2"] = lambda r, lib=lib: lib.run(
                r, *c_args(K0, B0, S0, rhs, K, D, V, VD, S, Sd, u, y))
        else:
            notes["skipped"] = "g++ not found: the C shapes were not measured"
        if numba_straight:
            namespace: dict[str, Any] = {}
            exec(straight_line("python"), namespace)  # noqa: S102 - our own generated source
            fac, sol = njit(namespace["factor"]), njit(namespace["solve"])

            @njit
            def run_straight(r, K, D, V, VD, S, Sd, K0, B0, S0, u, y, rhs):
                for _ in range(r):
                    fac(K, D, V, VD, S, Sd, K0, B0, S0)
                    for _s in range(SOLVES):
                        sol(K, D, V, VD, S, Sd, u, y, rhs)

            start = time.perf_counter()
            flat = [a.reshape(-1) for a in (K, D, V, VD, S, Sd, K0, B0, S0, u, y, rhs)]
            run_straight(1, *flat)
            notes["straight-line numba compile s"] = time.perf_counter() - start
            shapes["straight-line numba"] = lambda r: run_straight(r, *flat)
        same: dict[str, bool] = {}
        reference = None
        for name, fn in shapes.items():
            y[:] = 0.0
            fn(1)
            reference = y.copy() if reference is None else reference
            same[name] = bool(np.array_equal(y, reference))
        best = {name: np.inf for name in shapes}
        for _ in range(rounds):
            for name, fn in shapes.items():  # interleaved: each round times every shape once
                start = time.perf_counter()
                fn(reps)
                best[name] = min(best[name], (time.perf_counter() - start) / reps * 1e6)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    base = best["numba loops"]
    return {"layout": f"{NB} blocks of {N}, Schur {NY}, factor + {SOLVES} solves",
            "us": best, "speedup_over_numba_loops": {k: base / v for k, v in best.items()},
            "same_bits_as_numba_loops": same, **notes}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=20000, help="iterations per timing (default 20000)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds, best kept (default 5)")
    parser.add_argument("--numba-straight", action="store_true", help="also the straight-line code under numba")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    if args.reps < 1 or args.rounds < 1:
        parser.error(f"--reps {args.reps} / --rounds {args.rounds}: each must be >= 1")
    result = measure(args.reps, args.rounds, args.numba_straight)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(result["layout"])
        for name, us in result["us"].items():
            print(f"  {name:45s} {us:7.2f} us  {result['speedup_over_numba_loops'][name]:5.2f}x"
                  f"{'' if result['same_bits_as_numba_loops'][name] else '  (DIFFERENT BITS)'}")
        for key in ("straight-line C compile s", "straight-line numba compile s", "skipped"):
            if key in result:
                print(f"  {key}: {result[key]}")
    return 0 if all(result["same_bits_as_numba_loops"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
