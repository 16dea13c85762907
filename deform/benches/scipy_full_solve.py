#!/usr/bin/env python3
"""The reference full solve (K + ΘHᵀH) U = ΘHᵀD of the elastic-fit benchmark done by
scipy, on the matrix exported by `deform/benches/elastic_fit.rs` (.npy CSC arrays).

usage: python3 deform/benches/scipy_full_solve.py DIR [--cg-maxiter N] [--spsolve]
Prints the time, iterations/residual and the relative max difference to the Rust
solution, and the ratio to the Rust full-solve time stored in DIR.
"""
import sys, time
import numpy as np
import scipy, scipy.sparse as sp, scipy.sparse.linalg as sla

d = sys.argv[1]
maxiter = int(sys.argv[sys.argv.index("--cg-maxiter") + 1]) if "--cg-maxiter" in sys.argv else 20000
A = sp.csc_matrix((np.load(f"{d}/data.npy"), np.load(f"{d}/indices.npy"), np.load(f"{d}/indptr.npy")))
b = np.load(f"{d}/rhs.npy")
u_rust = np.load(f"{d}/u_rust.npy")
t_rust = float(open(f"{d}/rust_full_solve_s.txt").read())
print(f"scipy {scipy.__version__}: n = {A.shape[0]}, nnz = {A.nnz}")
rel = lambda u: np.abs(u - u_rust).max() / np.abs(u_rust).max()
if "--spsolve" in sys.argv:
    t = time.perf_counter()
    u = sla.spsolve(A, b)
    t = time.perf_counter() - t
    print(f"spsolve: {t:.1f} s, rel. max diff to Rust {rel(u):.2e}, ratio scipy/Rust {t / t_rust:.1f}")
# Jacobi-preconditioned CG, relative residual 1e-10
dinv = 1.0 / A.diagonal()
M = sla.LinearOperator(A.shape, matvec=lambda x: dinv * x)
it = [0]
def cb(_):
    it[0] += 1
t = time.perf_counter()
u, info = sla.cg(A, b, rtol=1e-10, maxiter=maxiter, M=M, callback=cb)
t = time.perf_counter() - t
res = np.linalg.norm(A @ u - b) / np.linalg.norm(b)
print(f"cg (Jacobi): {t:.1f} s, {it[0]} iterations, info {info}, rel. residual {res:.2e}, "
      f"rel. max diff to Rust {rel(u):.2e}, ratio scipy/Rust {t / t_rust:.1f} (Rust {t_rust:.1f} s)")
