#!/usr/bin/env python3
"""Discrete dispersion of Q1 vs Q2 Galerkin FEM for the Helmholtz equation, per unknown.

Issue: "higher order (Q2) if it buys accuracy per unknown -- measure it". This script
measures the part of the question that needs no 3-D Q2 solver: the numerical phase error
(dispersion) of the element-periodic Galerkin discretisation of -u'' - k^2 u = 0 on a
uniform mesh, counted per degree of freedom, and the stencil cost per unknown in 3-D.

What is computed (numpy only, runs in well under a second):

* 1-D element matrices of P1 and P2 Lagrange elements (equispaced nodes) by Gauss
  quadrature; checked against the textbook matrices.
* Bloch-wave analysis: u at the vertex of cell j+1 = e^{i theta} u at the vertex of cell j,
  theta = k_h H (H = element size). The cell has 1 dof (P1) or 2 dofs (P2: vertex +
  midpoint, handled as a 2-dof cell, NOT condensed). The Bloch matrices K(theta), M(theta)
  (1x1 or 2x2 Hermitian) give the generalised eigenvalues (kH)^2 = lambda(theta); the
  lowest ("acoustic") branch is inverted by bisection: for given kH find theta, then
  k_h/k = theta/(kH). Relative wavenumber error |k_h - k|/k.
  The P2 result is cross-checked against the statically condensed closed form (the
  2x2 determinant is linear in cos theta).
* Masses: consistent (Galerkin) mass for Q1 and Q2; in addition, because the project's
  solver does NOT use the consistent Q1 mass, the project's actual scheme: Q1 with the
  1-D mass blended (1-a) M_consistent + a M_lumped, a = 1/2 (acoustics/src/stencil.rs,
  `templates`, default `SolverParams::blend = 0.5`), and, for information only, Q2 with
  the analogous blend of consistent and Gauss-Lobatto (Simpson) lumped mass, weight
  a = 2/3 on the lumped part (Ainsworth & Wajid 2010's optimal p/(p+1)).
* Dofs per wavelength N: P1 dof spacing h = H, so kH = 2 pi / N; P2 has 2 dofs per
  element in 1-D (dof spacing H/2), so kH = 4 pi / N. The same N means the same number of
  unknowns per wavelength^d in d dimensions, so the comparison is per unknown.
* 3-D: for tensor-product Q1/Q2 with a tensor-product mass (consistent, lumped, or a blend
  applied to the 1-D mass in every factor -- the project's case), the 3-D cell Bloch
  matrices are K = Kx(x)My(x)Mz + Mx(x)Ky(x)Mz + Mx(x)My(x)Kz and M = Mx(x)My(x)Mz, so the
  3-D generalised eigenvalues are sums of 1-D ones and the acoustic branch satisfies
  F(theta_x) + F(theta_y) + F(theta_z) = (kH)^2, F = 1-D acoustic branch. Along an axis
  this IS the 1-D relation. The script (a) verifies the Kronecker-sum statement against a
  3-D element matrix built by 3x3x3 Gauss quadrature of the 27 (Q2) / 8 (Q1) trilinear /
  triquadratic basis functions, and (b) scans plane-wave directions over the sphere
  octant, finding the worst direction (asserted to be an axis), so the table's numbers
  are the worst case over directions in 3-D as well.
* Couplings per dof in 3-D (stencil size): assembled on a small periodic lattice, counted
  from the sparsity of the assembled Helmholtz matrix (K - k^2 M), not from a formula.

Verification (nonzero exit on failure):
  - P1 consistent: cos(k_h h) = (1 - (kh)^2/3) / (1 + (kh)^2/6), to 1e-12;
  - P2: bisection eigen-solution vs condensed closed form, to 1e-12;
  - observed log-log slopes of the relative phase error vs h: P1 consistent 2 +- 0.1,
    P2 consistent 4 +- 0.2 (Ainsworth 2004: O((kh)^{2p})); also the project's blended Q1
    4 +- 0.2 and blended Q2 6 +- 0.3 (Ainsworth & Wajid 2010: O((kh)^{2p+2}));
  - leading constants of P1/P2 consistent vs Ainsworth's (1/2)[p!/(2p)!]^2/(2p+1), 1 %;
  - 3-D Kronecker-sum identity vs quadrature-built 3-D matrices, to 1e-10 relative;
  - Q1 couplings per node = 27.

Usage: python3 validation/dispersion/q1_q2_dispersion.py
"""

import sys

import numpy as np

FAILURES = []


def check(cond, msg):
    print(("  ok    " if cond else "  FAIL  ") + msg)
    if not cond:
        FAILURES.append(msg)


# ----------------------------------------------------------------------------------------
# 1-D Lagrange elements on the reference element [0, 1] (H = 1; everything scales).
# ----------------------------------------------------------------------------------------

def lagrange_1d(p):
    """Equispaced nodes of degree p on [0,1] in the order (left vertex, interior..., right
    vertex); returns functions phi(x) -> (n, len(x)) and dphi."""
    nodes = np.linspace(0.0, 1.0, p + 1)
    order = [0] + list(range(1, p)) + [p]
    nodes = nodes[order]

    def phi(x):
        x = np.atleast_1d(x)
        out = np.ones((p + 1, x.size))
        for i in range(p + 1):
            for j in range(p + 1):
                if j != i:
                    out[i] *= (x - nodes[j]) / (nodes[i] - nodes[j])
        return out

    def dphi(x):
        x = np.atleast_1d(x)
        out = np.zeros((p + 1, x.size))
        for i in range(p + 1):
            for m in range(p + 1):
                if m == i:
                    continue
                term = np.full(x.size, 1.0 / (nodes[i] - nodes[m]))
                for j in range(p + 1):
                    if j != i and j != m:
                        term *= (x - nodes[j]) / (nodes[i] - nodes[j])
                out[i] += term
        return out

    return nodes, phi, dphi


def element_matrices_1d(p):
    """Stiffness and consistent mass of the unit element, by 6-point Gauss quadrature
    (exact for these polynomial degrees). Local order: left vertex, interior, right."""
    xg, wg = np.polynomial.legendre.leggauss(6)
    xg, wg = 0.5 * (xg + 1.0), 0.5 * wg
    _, phi, dphi = lagrange_1d(p)
    f, df = phi(xg), dphi(xg)
    return (df * wg) @ df.T, (f * wg) @ f.T


def lumped_mass_1d(p):
    """Gauss-Lobatto (nodal) quadrature mass: P1 trapezoid diag(1/2, 1/2), P2 Simpson
    diag(1/6, 4/6, 1/6) -- for equispaced P2 nodes the Lobatto points coincide."""
    return {1: np.diag([0.5, 0.5]), 2: np.diag([1.0, 4.0, 1.0]) / 6.0}[p]


def bloch_1d(Ae, p, theta):
    """Element-periodic Bloch reduction of an element matrix: returns (..., n, n) Hermitian
    cell matrices, n = p dofs per cell (vertex + p-1 interior). theta: array."""
    theta = np.atleast_1d(theta)
    n = p
    P = np.zeros(theta.shape + (p + 1, n), dtype=complex)
    for i in range(n):
        P[..., i, i] = 1.0            # vertex and interior nodes of this cell
    P[..., p, 0] = np.exp(1j * theta)  # right vertex = next cell's vertex
    return np.conj(np.swapaxes(P, -1, -2)) @ Ae @ P


def gen_eigs(K, M):
    """Generalised eigenvalues of Hermitian pencils (K, M), M > 0, batched, ascending."""
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    A = Li @ K @ np.conj(np.swapaxes(Li, -1, -2))
    A = 0.5 * (A + np.conj(np.swapaxes(A, -1, -2)))
    return np.linalg.eigvalsh(A)


class Scheme:
    """A 1-D element-periodic discretisation: degree p, mass blend a (0 consistent)."""

    def __init__(self, name, p, blend):
        self.name, self.p, self.blend = name, p, blend
        K, Mc = element_matrices_1d(p)
        self.Ke = K
        self.Me = (1.0 - blend) * Mc + blend * lumped_mass_1d(p)

    def F(self, theta):
        """Acoustic branch (kH)^2 as a function of the Bloch phase theta = k_h H."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        K = bloch_1d(self.Ke, self.p, theta)
        M = bloch_1d(self.Me, self.p, theta)
        return gen_eigs(K, M)[..., 0]

    def dofs_to_kH(self, N):
        return 2.0 * np.pi * self.p / np.asarray(N, dtype=float)

    def theta_of(self, kH, direction=(1.0, 0.0, 0.0)):
        """Solve sum_a F(theta d_a) = (kH)^2 for theta = |k_h| H by bisection
        (1-D = direction along an axis). Vectorised over kH and/or directions (..., 3)."""
        kH = np.asarray(kH, dtype=float)
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        kH, _ = np.broadcast_arrays(kH, d[..., 0])
        kH = np.atleast_1d(kH).astype(float)
        d = np.broadcast_to(d, kH.shape + (3,))
        lo = np.zeros_like(kH)
        hi = np.pi / np.max(np.abs(d), axis=-1)  # stay in the first Brillouin zone
        target = kH ** 2

        def G(t):
            return sum(self.F(t * d[..., a]) for a in range(3))

        if np.any(G(hi) < target):
            raise ValueError(f"{self.name}: kH beyond the acoustic branch (stop band)")
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            below = G(mid) < target
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        return 0.5 * (lo + hi)

    def rel_error(self, N, direction=(1.0, 0.0, 0.0)):
        kH = self.dofs_to_kH(N)
        return np.abs(self.theta_of(kH, direction) / kH - 1.0)


def dofs_for_error(scheme, tol, lo=2.5, hi=2000.0):
    """Smallest dofs per wavelength (continuous) with relative error <= tol (bisection on
    log N; the error decreases monotonically in N in this range)."""
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        if scheme.rel_error(mid)[0] > tol:
            lo = mid
        else:
            hi = mid
    return hi


def slope(scheme, N):
    e = scheme.rel_error(N)
    h = 1.0 / np.asarray(N, dtype=float)
    return np.polyfit(np.log(h), np.log(e), 1)[0], e


# ----------------------------------------------------------------------------------------
# 3-D: tensor-product element matrices by 3-D quadrature, and couplings per dof.
# ----------------------------------------------------------------------------------------

def element_matrices_3d_quadrature(p):
    """Q_p stiffness and consistent mass on the unit cube by (p+2)^3 Gauss points, built
    from the 3-D basis functions directly (no Kronecker products). Local node index
    i + (p+1) j + (p+1)^2 k with the 1-D local order of lagrange_1d."""
    xg, wg = np.polynomial.legendre.leggauss(p + 2)
    xg, wg = 0.5 * (xg + 1.0), 0.5 * wg
    _, phi, dphi = lagrange_1d(p)
    n1 = p + 1
    X, Y, Z = np.meshgrid(xg, xg, xg, indexing="ij")
    W = (wg[:, None, None] * wg[None, :, None] * wg[None, None, :]).ravel()
    fx, fy, fz = phi(X.ravel()), phi(Y.ravel()), phi(Z.ravel())
    gx, gy, gz = dphi(X.ravel()), dphi(Y.ravel()), dphi(Z.ravel())
    nb, nq = n1 ** 3, W.size
    B = np.zeros((nb, nq))
    Bx, By, Bz = np.zeros((nb, nq)), np.zeros((nb, nq)), np.zeros((nb, nq))
    for k in range(n1):
        for j in range(n1):
            for i in range(n1):
                a = i + n1 * j + n1 * n1 * k
                B[a] = fx[i] * fy[j] * fz[k]
                Bx[a] = gx[i] * fy[j] * fz[k]
                By[a] = fx[i] * gy[j] * fz[k]
                Bz[a] = fx[i] * fy[j] * gz[k]
    K = (Bx * W) @ Bx.T + (By * W) @ By.T + (Bz * W) @ Bz.T
    M = (B * W) @ B.T
    return K, M


def bloch_3d(Ae, p, th):
    """3-D Bloch reduction of a (p+1)^3 element matrix to the p^3 cell dofs."""
    n1 = p + 1
    P1 = [bloch_P(p, t) for t in th]
    # P for local index i + n1 j + n1^2 k -> cell dof kron order (z slowest)
    P = np.kron(P1[2], np.kron(P1[1], P1[0]))
    return np.conj(P.T) @ Ae @ P


def bloch_P(p, t):
    P = np.zeros((p + 1, p), dtype=complex)
    for i in range(p):
        P[i, i] = 1.0
    P[p, 0] = np.exp(1j * t)
    return P


def couplings_per_dof(p, ncell=5, k2=1.3):
    """Assemble K - k^2 M (consistent Q_p) on a periodic ncell^3 lattice of unit cubes and
    count nonzeros per row. Returns (mean, sorted unique row counts, dofs)."""
    K, M = element_matrices_3d_quadrature(p)
    A = K - k2 * M
    n1 = p + 1
    nax = p * ncell  # dofs per axis on the periodic lattice
    ndof = nax ** 3
    G = np.zeros((ndof, ndof))
    loc = np.arange(n1)
    for ez in range(ncell):
        for ey in range(ncell):
            for ex in range(ncell):
                gi = (p * ex + loc) % nax
                gj = (p * ey + loc) % nax
                gk = (p * ez + loc) % nax
                idx = (gi[None, None, :] + nax * gj[None, :, None]
                       + nax * nax * gk[:, None, None]).ravel()
                G[np.ix_(idx, idx)] += A
    nnz = (np.abs(G) > 1e-12 * np.abs(G).max()).sum(axis=1)
    return nnz.mean(), np.unique(nnz, return_counts=True), ndof


# ----------------------------------------------------------------------------------------

def main():
    np.set_printoptions(precision=4)
    q1c = Scheme("Q1 consistent", 1, 0.0)
    q1b = Scheme("Q1 blended a=1/2 (project)", 1, 0.5)
    q2c = Scheme("Q2 consistent", 2, 0.0)
    q2b = Scheme("Q2 blended a=2/3 (info)", 2, 2.0 / 3.0)

    print("## Checks\n")
    # element matrices vs textbook
    K1, M1 = element_matrices_1d(1)
    K2, M2 = element_matrices_1d(2)
    check(np.allclose(K1, [[1, -1], [-1, 1]], atol=1e-14)
          and np.allclose(M1, np.array([[2, 1], [1, 2]]) / 6, atol=1e-14),
          "P1 element matrices = textbook")
    # local order (v0, mid, v1)
    K2ref = np.array([[7, -8, 1], [-8, 16, -8], [1, -8, 7]]) / 3.0
    M2ref = np.array([[4, 2, -1], [2, 16, 2], [-1, 2, 4]]) / 30.0
    check(np.allclose(K2, K2ref[[0, 1, 2]][:, [0, 1, 2]], atol=1e-13)
          and np.allclose(M2, M2ref, atol=1e-14), "P2 element matrices = textbook")
    check(np.allclose(q1b.Me, [[5 / 12, 1 / 12], [1 / 12, 5 / 12]], atol=1e-15),
          "blended Q1 1-D mass = [[5/12,1/12],[1/12,5/12]] as in acoustics/src/stencil.rs")

    # P1 closed form
    kh = np.linspace(0.01, 2.0, 400)
    th = q1c.theta_of(kh)
    cf = (1 - kh ** 2 / 3) / (1 + kh ** 2 / 6)
    err = np.max(np.abs(np.cos(th) - cf))
    check(err < 1e-12, f"P1: cos(k_h h) = (1-(kh)^2/3)/(1+(kh)^2/6), max dev {err:.2e} < 1e-12")

    # P2: condensed closed form. S = K - (kH)^2 M (element); det of the 2x2 Bloch matrix
    # (s00+s22+2 s02 c) s11 - 2 s01^2 (1+c) = 0, c = cos(theta)  (s01 = s12 by symmetry).
    kH = np.linspace(0.01, 3.0, 400)
    S = K2[None] - kH[:, None, None] ** 2 * M2[None]
    s00, s01, s02, s11 = S[:, 0, 0], S[:, 0, 1], S[:, 0, 2], S[:, 1, 1]
    c = (2 * s01 ** 2 - 2 * s00 * s11) / (2 * s02 * s11 - 2 * s01 ** 2)
    th2 = q2c.theta_of(kH)
    err2 = np.max(np.abs(np.cos(th2) - c))
    check(err2 < 1e-12, f"P2: 2-dof Bloch eigen-solution = condensed closed form, max dev {err2:.2e}")

    # slopes (log-log of relative error vs h at fixed k), N = 20..80 dofs per wavelength
    Ns = np.geomspace(20, 80, 9)
    slopes = {}
    for sch, expect, tol, Nrange in [(q1c, 2, 0.1, Ns), (q2c, 4, 0.2, Ns),
                                     (q1b, 4, 0.2, Ns), (q2b, 6, 0.3, np.geomspace(8, 24, 9))]:
        s, e = slope(sch, Nrange)
        slopes[sch.name] = s
        check(abs(s - expect) <= tol,
              f"{sch.name}: observed slope {s:.4f} (expect {expect} +- {tol}), "
              f"N = {Nrange[0]:.0f}..{Nrange[-1]:.0f} dofs/wavelength, "
              f"err {e[0]:.2e}..{e[-1]:.2e}")
    # Ainsworth (2004) leading term, relative form: |k_h - k|/k ~ C_p (kH)^{2p},
    # C_p = (1/2) [p!/(2p)!]^2 / (2p+1): C_1 = 1/24, C_2 = 1/1440 (H = element size).
    from math import factorial
    for sch in (q1c, q2c):
        p = sch.p
        Cp = 0.5 * (factorial(p) / factorial(2 * p)) ** 2 / (2 * p + 1)
        kHs = sch.dofs_to_kH(200.0)
        ratio = sch.rel_error(200.0)[0] / (Cp * kHs ** (2 * p))
        check(abs(ratio - 1) < 0.01, f"{sch.name}: leading constant / Ainsworth's "
              f"C_{p} = 1/{1 / Cp:.0f} at N = 200: {ratio:.5f} (within 1 %)")
    # leading constants, for the README (err ~ C (k h_dof)^q, h_dof = dof spacing)
    for sch, q in [(q1c, 2), (q2c, 4), (q1b, 4), (q2b, 6)]:
        N = 200.0
        khd = 2 * np.pi / N
        print(f"        {sch.name}: rel err / (k h_dof)^{q} at N=200: "
              f"{sch.rel_error(N)[0] / khd ** q:.4e}  (1/{khd ** q / sch.rel_error(N)[0]:.0f})")

    # 3-D: Kronecker-sum identity against quadrature-built 3-D element matrices
    rng = np.random.default_rng(1)
    worst = 0.0
    for sch in (q1c, q2c):
        p = sch.p
        K3, M3 = element_matrices_3d_quadrature(p)
        for _ in range(20):
            t = rng.uniform(-np.pi, np.pi, 3)
            lam3 = gen_eigs(bloch_3d(K3, p, t), bloch_3d(M3, p, t))[0]
            lam1 = sum(sch.F(ta)[0] for ta in t)
            worst = max(worst, abs(lam3 - lam1) / abs(lam1))
    check(worst < 1e-10, f"3-D Q1/Q2 consistent: lowest 3-D Bloch eigenvalue = sum of 1-D "
          f"acoustic branches, max rel dev {worst:.1e}")

    # 3-D: worst propagation direction, at the table's resolutions
    gold = (1 + 5 ** 0.5) / 2
    n = 400
    i = np.arange(n) + 0.5
    z = 1 - i / n                       # upper hemisphere, then fold to the octant
    r = np.sqrt(1 - z ** 2)
    ph = 2 * np.pi * i / gold
    dirs = np.abs(np.stack([r * np.cos(ph), r * np.sin(ph), z], 1))
    dirs = np.vstack([dirs, [1, 0, 0], [1, 1, 0], [1, 1, 1]])
    aniso = {}
    for sch in (q1c, q1b, q2c):
        ok = True
        for N in (6, 10, 15, 20):
            errs = sch.rel_error(np.full(len(dirs), float(N)), dirs)
            jmax = np.argmax(errs)
            d = dirs[jmax] / np.linalg.norm(dirs[jmax])
            ok &= bool(np.max(np.sort(np.abs(d))[:2]) < 0.15)  # near an axis
            ok &= bool(errs[-3] >= errs.max() * (1 - 1e-9))    # axis is the max
            aniso[(sch.name, N)] = (errs[-3], errs[-2], errs[-1])
        check(ok, f"{sch.name}: worst direction over {len(dirs)} directions is the "
              f"coordinate axis (N = 6, 10, 15, 20)")

    # couplings per dof
    c1, u1, n1 = couplings_per_dof(1)
    c2, u2, n2 = couplings_per_dof(2)
    check(abs(c1 - 27) < 1e-12, f"Q1 couplings per node = {c1:.0f} (periodic 5^3 lattice)")
    print(f"        Q2 couplings per dof (periodic 5^3-cell lattice, {n2} dofs): mean {c2:.2f}; "
          f"row sizes {dict(zip(u2[0].tolist(), u2[1].tolist()))}")

    # ------------------------------------------------------------------ table
    Ntab = np.array([6, 8, 10, 12, 15, 20], dtype=float)
    cols = [q1c, q1b, q2c]
    errs = {s.name: s.rel_error(Ntab) for s in cols}
    print("\n## Relative phase error |k_h - k|/k vs dofs per wavelength "
          "(along an axis = worst direction in 3-D)\n")
    hdr = "| dofs/λ | " + " | ".join(f"{s.name}: rel. error | 10 λ phase °" for s in cols) + " |"
    print(hdr)
    print("|" + " --- |" * (1 + 2 * len(cols)))
    for j, N in enumerate(Ntab):
        row = [f"{N:.0f}"]
        for s in cols:
            e = errs[s.name][j]
            row += [f"{e:.2e}", f"{3600 * e:.3g}"]
        print("| " + " | ".join(row) + " |")
    tol = 5.0 / 3600.0
    row = ["**dofs/λ for < 5° over 10 λ**"]
    for s in cols:
        row += [f"**{dofs_for_error(s, tol):.1f}**", ""]
    print("| " + " | ".join(row) + " |")

    print("\nExtra (information, not in the project): Q2 with blended mass a = 2/3 "
          "(6th order):")
    e = q2b.rel_error(Ntab)
    print("  " + ", ".join(f"N={N:.0f}: {x:.2e} ({3600 * x:.3g}°)" for N, x in zip(Ntab, e))
          + f"; < 5° over 10 λ from N = {dofs_for_error(q2b, tol):.1f}")

    print("\nDirection dependence at 15 dofs/λ (axis / face diagonal / body diagonal):")
    for s in cols:
        a, f, b = aniso[(s.name, 15)]
        print(f"  {s.name}: {a:.2e} / {f:.2e} / {b:.2e}")

    print(f"\nCouplings per dof (3-D, tensor-product lattice): Q1 {c1:.0f}, Q2 {c2:.2f} "
          f"({c2 / c1:.2f}x); Q2 nonzeros per cell volume H^3: {8 * c2:.0f} vs Q1 at the "
          f"same dof density (h = H/2): {8 * c1:.0f}")

    if FAILURES:
        print(f"\n{len(FAILURES)} CHECK(S) FAILED:", *FAILURES, sep="\n  ", file=sys.stderr)
        sys.exit(1)
    print("\nAll checks passed.")


if __name__ == "__main__":
    main()
