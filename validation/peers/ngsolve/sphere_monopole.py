#!/usr/bin/env python3
"""NGSolve peer for `pinna validate baffle --case sphere-monopole`.

The same case as pinna's: a point monopole on the +z axis at r0 = param * a outside a
rigid (sound-hard) sphere of radius a, far-field gain against polar angle 0:5:180 deg
(azimuth 0), normalised to 0 dB at its maximum, compared with the analytic series.

Convention: time factor e^{-i omega t}, so outgoing waves are e^{+ikr}; the free-space
Green's function is G(x, y) = e^{ik|x-y|} / (4 pi |x-y|) and the far field F is defined
by u(x) ~ F(x^) e^{ik|x|} / |x|.  NGSolve's Helmholtz examples use the same convention
(impedance condition du/dn - ik u = 0, radial PML x -> x + alpha (|x| - R) x^ with
Im alpha > 0, which damps e^{+ikr}); this script checks it: with --pml-alpha -1 (the
other sign) the error becomes large (the PML then amplifies the outgoing wave).

Formulation (scattered field, the source is not in the mesh):
  total u = u_inc + u_s,  u_inc = G(x, x0),  x0 = (0, 0, r0)
  Delta u_s + k^2 u_s = 0 in the air (a < |x| < R_pml),  PML in R_pml < |x| < R_out,
  u_s = 0 on |x| = R_out,  sound-hard sphere: d_r u = 0 => d_r u_s = -d_r u_inc on |x| = a.
  Weak form (n = outward normal of the air domain = -r^ on the sphere):
      int grad u_s . grad v - k^2 u_s v dx = int_sphere (d_r u_inc) v dS.
  The Neumann data peak under the source (width ~ r0 - a), so the mesh is refined there
  (--pole-h).

Far field (volume Kirchhoff-Helmholtz form, as pinna's):
  with w(y) = e^{-ik x^.y} (the far-field kernel of G) and a cutoff chi(r) = 1 for
  r <= R1, 0 for r >= R2 (C^2 quintic step, a < R1 < R2 <= R_pml), Green's second
  identity on the air domain (Delta w = -k^2 w, Delta u_s = -k^2 u_s) gives
      F_s(x^) = 1/(4 pi) oint_sphere (u_s d_n w - w d_n u_s) dS     (n = r^, outward)
              = -1/(4 pi) int (u_s grad w - w grad u_s) . grad chi dV
              = 1/(4 pi) int chi'(r) w (ik (x^.r^) u_s + d_r u_s) dV    (over R1 < r < R2),
  which uses only the volume solution, not its normal derivative on a surface.
  F_total = F_inc + F_s with F_inc(x^) = e^{-ik x^.x0} / (4 pi).

Analytic reference: F(theta) = 1/(4 pi) sum (2n+1) (-i)^n [j_n(k r0)
  - j_n'(ka) h_n(k r0) / h_n'(ka)] P_n(cos theta), h_n = j_n + i y_n, N = ka + 4.05 (ka)^{1/3}
  + 10 terms (scipy), and, where `target/release/pinna` exists, checked against
  `pinna validate baffle --case sphere-monopole --analytic-only --json` (max difference
  printed as analytic_vs_pinna_db).

Output: one JSON line {ka, param, order, h_per_lambda, dofs, rms_db_error, max_db_error,
setup_s, solve_s, farfield_s, ...}; rms/max over directions whose analytic gain is
> -20 dB, as pinna's rms_db_error (acoustics/src/cases.rs).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
from scipy import special


def analytic_far_field(ka, r0a, theta):
    """Far field F(theta) of a unit monopole at r0 outside a rigid sphere (a = 1)."""
    k, r0 = ka, r0a
    nmax = int(math.ceil(ka + 4.05 * ka ** (1.0 / 3.0) + 10))
    n = np.arange(nmax + 1)
    jn_r0 = special.spherical_jn(n, k * r0)
    hn_r0 = jn_r0 + 1j * special.spherical_yn(n, k * r0)
    jnp_a = special.spherical_jn(n, k, derivative=True)
    hnp_a = jnp_a + 1j * special.spherical_yn(n, k, derivative=True)
    coef = (2 * n + 1) * (-1j) ** n * (jn_r0 - jnp_a * hn_r0 / hnp_a) / (4 * math.pi)
    x = np.cos(theta)
    p = np.array([special.eval_legendre(m, x) for m in n])  # (n, theta)
    return coef @ p


def analytic_scattered(ka, r0a, ra, theta):
    """Scattered near field u_s(r, theta) at r >= a (a = 1, unit monopole at r0 on +z)."""
    k = ka
    nmax = int(math.ceil(ka * max(r0a, ra) + 4.05 * ka ** (1.0 / 3.0) + 30))
    n = np.arange(nmax + 1)
    hn = lambda x: special.spherical_jn(n, x) + 1j * special.spherical_yn(n, x)
    jnp_a = special.spherical_jn(n, k, derivative=True)
    hnp_a = jnp_a + 1j * special.spherical_yn(n, k, derivative=True)
    coef = -1j * k / (4 * math.pi) * (2 * n + 1) * jnp_a / hnp_a * hn(k * r0a) * hn(k * ra)
    p = np.array([special.eval_legendre(m, np.cos(theta)) for m in n])
    return coef @ p


def gain_db(f):
    m = np.abs(f)
    return 20 * np.log10(np.maximum(m / m.max(), 1e-300))


def errors(ref_db, test_db, floor=-20.0):
    sel = ref_db > floor
    d = (ref_db - test_db)[sel]
    return float(np.sqrt(np.mean(d ** 2))), float(np.max(np.abs(d)))


def pinna_analytic(ka, param, polar_step):
    exe = os.path.join(os.path.dirname(__file__), "..", "..", "..", "target", "release", "pinna")
    if not os.path.exists(exe):
        return None
    out = subprocess.run(
        [exe, "validate", "baffle", "--case", "sphere-monopole", "--ka", str(ka), "--param",
         str(param), "--polar-step", str(polar_step), "--analytic-only", "--json"],
        capture_output=True, text=True)
    if out.returncode != 0:
        return None
    return np.array(json.loads(out.stdout)["analytic_db"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ka", type=float, required=True)
    ap.add_argument("--param", type=float, default=1.1, help="r0/a (default 1.1)")
    ap.add_argument("--order", type=int, default=3, help="polynomial order p (default 3)")
    ap.add_argument("--h-per-lambda", type=float, default=4.0,
                    help="elements per wavelength: maxh = lambda / N (default 4)")
    ap.add_argument("--pole-h", type=float, default=None,
                    help="mesh size at the pole under the source, in units of a "
                         "(default (r0 - a), i.e. 0.1 a at r0 = 1.1 a)")
    ap.add_argument("--air", type=float, default=0.4,
                    help="physical air thickness around the sphere, wavelengths (default 0.4)")
    ap.add_argument("--pml", type=float, default=0.5, help="PML thickness, wavelengths (0.5)")
    ap.add_argument("--pml-alpha", type=float, default=1.0,
                    help="NGSolve radial PML: x -> x + i*alpha*(r - R) r^ (default 1, as NGSolve's)")
    ap.add_argument("--pml-profile", choices=["constant", "quadratic"], default="constant",
                    help="constant (default): NGSolve's pml.Radial (x -> x + i alpha (r - R) r^, a jump "
                         "in the Jacobian at r = R); quadratic: pml.Custom with "
                         "r -> r + i alpha d ((r - R)/d)^2 (same total attenuation "
                         "e^{-k alpha d} at r = R + d, continuous Jacobian; measured worse here)")
    ap.add_argument("--ff-order", type=int, default=None,
                    help="quadrature order of the far-field integral (default 2p + 2)")
    ap.add_argument("--inverse", default="pardiso", help="pardiso (MKL) | umfpack | sparsecholesky")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--polar-step", type=float, default=5.0)
    ap.add_argument("--table", action="store_true", help="also print the gains per angle")
    ap.add_argument("--near", action="store_true",
                    help="also report the scattered near field's max relative error on the "
                         "circles r = (a + r0)/2 and r = R1 (azimuth 0) against the series")
    args = ap.parse_args()

    os.environ.setdefault("MKL_NUM_THREADS", str(args.threads))
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    t0 = time.perf_counter()
    import ngsolve as ngs
    from ngsolve import (BilinearForm, CoefficientFunction, GridFunction, H1, Integrate,
                         LinearForm, Mesh, TaskManager, sqrt, x, y, z, exp, ds, dx, pml)
    from netgen.occ import Sphere, Pnt, Glue, OCCGeometry
    from netgen.meshing import MeshingParameters
    ngs.SetNumThreads(args.threads)
    t_import = time.perf_counter()

    a = 1.0
    ka, r0 = args.ka, args.param * a
    k = ka / a
    lam = 2 * math.pi / k
    if r0 <= a:
        sys.exit("sphere_monopole.py: --param must be > 1 (source outside the sphere)")
    R_pml = max(a + args.air * lam, r0 + 0.15 * lam)
    R_out = R_pml + args.pml * lam
    # cutoff shell for the far field: from halfway between the source and R_pml to R_pml
    R1 = 0.5 * (max(r0, a) + R_pml)
    R2 = R_pml
    maxh = lam / args.h_per_lambda
    pole_h = args.pole_h if args.pole_h is not None else (r0 - a)

    # --- geometry and mesh: air_in (a..R1), cut (R1..R_pml), pml (R_pml..R_out)
    s_a = Sphere(Pnt(0, 0, 0), a)
    s_a.faces.name = "sphere"
    s1 = Sphere(Pnt(0, 0, 0), R1)
    s2 = Sphere(Pnt(0, 0, 0), R_pml)
    s3 = Sphere(Pnt(0, 0, 0), R_out)
    s3.faces.name = "outer"
    air = s1 - s_a
    air.mat("air")
    cut = s2 - s1
    cut.mat("cut")
    layer = s3 - s2
    layer.mat("pml")
    geo = OCCGeometry(Glue([air, cut, layer]))
    mp = MeshingParameters(maxh=maxh, parallel_meshing=False)
    if pole_h < maxh:
        mp.RestrictH(x=0, y=0, z=a, h=pole_h)
    # serial meshing outside the TaskManager: netgen's parallel meshing busy-waits and took 14x
    # longer (6.6 s vs 0.5 s) on 2 threads while another process held a core
    mesh = Mesh(geo.GenerateMesh(mp=mp))
    mesh.Curve(args.order)
    t_mesh = time.perf_counter()
    r = sqrt(x * x + y * y + z * z)
    if args.pml_profile == "constant":
        mesh.SetPML(pml.Radial(origin=(0, 0, 0), rad=R_pml, alpha=1j * args.pml_alpha), "pml")
    else:
        # r~ = r + i f(r), f = A ((r - R)/d)^2, A = alpha d;  x~ = x (1 + i f/r)
        # J = (1 + i f/r) I + i (f'/r - f/r^2) x x^T / r
        dpml = R_out - R_pml
        A = args.pml_alpha * dpml
        f_r = A * (r - R_pml) * (r - R_pml) / (dpml * dpml)
        fp_r = 2 * A * (r - R_pml) / (dpml * dpml)
        c0 = 1 + 1j * f_r / r
        c1 = 1j * (fp_r / r - f_r / (r * r)) / r
        X = (x, y, z)
        trafo = CoefficientFunction(tuple(X[i] * c0 for i in range(3)))
        jac = CoefficientFunction(tuple((c0 if i == j else 0) + c1 * X[i] * X[j]
                                        for i in range(3) for j in range(3)), dims=(3, 3))
        mesh.SetPML(pml.Custom(trafo=trafo, jac=jac), "pml")

    fes = H1(mesh, order=args.order, complex=True, dirichlet="outer")
    u, v = fes.TnT()
    rhat = CoefficientFunction((x / r, y / r, z / r))
    # incident field G(x, x0) and its radial derivative on the sphere
    dxs = CoefficientFunction((x, y, z - r0))
    rho = sqrt(x * x + y * y + (z - r0) * (z - r0))
    g = exp(1j * k * rho) / (4 * math.pi * rho)
    dg_drho = g * (CoefficientFunction(1j * k) - 1 / rho)
    dr_inc = dg_drho * (dxs * rhat) / rho
    with TaskManager():
        A = BilinearForm(fes, symmetric=True)
        A += (ngs.grad(u) * ngs.grad(v) - k * k * u * v) * dx
        A.Assemble()
        f = LinearForm(fes)
        f += dr_inc * v * ds("sphere", bonus_intorder=4)
        f.Assemble()
    t1 = time.perf_counter()

    gfu = GridFunction(fes)
    with TaskManager():
        inv = A.mat.Inverse(fes.FreeDofs(), inverse=args.inverse)
        gfu.vec.data = inv * f.vec
    t2 = time.perf_counter()

    # --- far field: volume Kirchhoff-Helmholtz over the cutoff shell
    polar_deg = np.arange(0.0, 180.0 + 1e-9, args.polar_step)
    th = np.radians(polar_deg)
    L = R2 - R1
    s = (R2 - r) / L  # 1 at R1, 0 at R2;  chi = 10 s^3 - 15 s^4 + 6 s^5
    dchi_dr = -(30 * s * s - 60 * s * s * s + 30 * s * s * s * s) / L
    dur = ngs.grad(gfu) * rhat
    comps = []
    for t in th:
        xh = (math.sin(t), 0.0, math.cos(t))
        xr = (xh[0] * x + xh[2] * z) / r
        w = exp(-1j * k * (xh[0] * x + xh[2] * z))
        comps.append(dchi_dr * w * (1j * k * xr * gfu + dur) / (4 * math.pi))
    with TaskManager():
        fs = Integrate(CoefficientFunction(tuple(comps)).Compile(), mesh,
                       definedon=mesh.Materials("cut"), order=args.ff_order or 2 * args.order + 2)
    fs = np.array(fs, dtype=complex).ravel()
    finc = np.exp(-1j * k * r0 * np.cos(th)) / (4 * math.pi)
    ftot = finc + fs
    t3 = time.perf_counter()

    ref = analytic_far_field(ka, r0 / a, th)
    ref_db, fem_db = gain_db(ref), gain_db(ftot)
    rms, mx = errors(ref_db, fem_db)
    out = {
        "case": "sphere-monopole", "tool": "ngsolve " + ngs.__version__,
        "ka": ka, "param": args.param, "order": args.order,
        "h_per_lambda": args.h_per_lambda, "maxh_over_a": maxh / a, "pole_h_over_a": pole_h / a,
        "air_wavelengths": args.air, "pml_wavelengths": args.pml, "pml_alpha": args.pml_alpha, "pml_profile": args.pml_profile,
        "elements": mesh.ne, "dofs": int(sum(fes.FreeDofs())), "inverse": args.inverse,
        "threads": args.threads,
        "rms_db_error": rms, "max_db_error": mx,
        "setup_s": t1 - t0, "import_s": t_import - t0, "mesh_s": t_mesh - t_import,
        "assemble_s": t1 - t_mesh, "solve_s": t2 - t1, "farfield_s": t3 - t2, "total_s": t3 - t0,
    }
    if args.near:
        for name, rr in (("near_err_surface", 0.5 * (a + r0)), ("near_err_R1", R1)):
            fe = np.array([gfu(mesh(rr * math.sin(t), 0.0, rr * math.cos(t))) for t in th])
            ex = analytic_scattered(ka, r0 / a, rr, th)
            out[name] = float(np.max(np.abs(fe - ex)) / np.max(np.abs(ex)))
    pin = pinna_analytic(ka, args.param, args.polar_step)
    if pin is not None and len(pin) == len(ref_db):
        out["analytic_vs_pinna_db"] = float(np.max(np.abs(pin - ref_db)))
    if args.table:
        out["polar_deg"] = polar_deg.tolist()
        out["analytic_db"] = ref_db.tolist()
        out["fem_db"] = fem_db.tolist()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
