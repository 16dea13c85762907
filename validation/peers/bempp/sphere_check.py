#!/usr/bin/env python3
"""Analytic check of the bempp-cl peer: a point monopole outside a rigid sphere.

Sphere of radius a = 1 (the scale is free, k = ka/a) centred at 0, unit monopole on +z at
r0 = --r0 · a, e^{-iωt}. The sphere is a geodesic icosphere generated here (--nu N: 20·N²
flat triangles, vertices on the sphere), so no input file is needed. The BEM is bemcore.solve
(Burton–Miller, P1), the far field bemcore.far_field; the reference is the series below.

Series (derived here, not copied): the addition theorem for the free field (Colton & Kress,
"Inverse Acoustic and Electromagnetic Scattering Theory", 3rd ed., Theorem 2.11, summed over
m with the addition theorem for Legendre polynomials) gives, for r < r0,

    G(x, x0) = (ik/4π) Σ_n (2n+1) j_n(kr) h_n(kr0) P_n(cos θ),      h_n = h_n^(1),

with θ the angle between x̂ and +z. The scattered field is (ik/4π) Σ (2n+1) A_n h_n(kr) P_n;
∂_r(G + u_s) = 0 at r = a gives A_n = −h_n(kr0) j_n'(ka) / h_n'(ka). With
h_n(kr) ~ (−i)^{n+1} e^{ikr}/(kr) and the Jacobi–Anger expansion of the incident far field
e^{−ik r0 cos θ}/(4π) (the same sum with j_n(kr0) in place of A_n), the total far field in
pinna's normalisation is

    u∞(θ) = (1/4π) Σ_n (2n+1) (−i)^n [ j_n(kr0) − h_n(kr0) j_n'(ka)/h_n'(ka) ] P_n(cos θ).

(The same case as pinna's sphere-monopole, Bowman, Senior & Uslenghi, "Electromagnetic and
Acoustic Scattering by Simple Shapes", ch. 10.) The free part is checked against the closed
form e^{−ik r0 cos θ}/(4π) at run time (`series_incident_check`).

Errors (as pinna's): gains normalised to their own maxima, directions where the analytic
gain > −20 dB; `rms_db_map` is cos(elevation)-weighted on pinna's az/el grid (--dir-step),
`rms_db_polar` is acoustics::cases::rms_db_error (unweighted) on the polar cut 0..180° in 1°.

    python3 validation/peers/bempp/sphere_check.py --ka 2 6 10 --nu 8 12
    python3 validation/peers/bempp/sphere_check.py --ka 2 --nu 4 --max-rms-db 0.1
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bemcore  # noqa: E402


def series_far_field(ka, r0_over_a, cos_theta, scattered=True):
    from scipy.special import eval_legendre, spherical_jn, spherical_yn

    kr0 = ka * r0_over_a
    nmax = int(kr0 + 4 * kr0 ** (1 / 3) + 30)
    out = np.zeros(len(cos_theta), complex)
    for n in range(nmax + 1):
        jr0 = spherical_jn(n, kr0)
        hr0 = jr0 + 1j * spherical_yn(n, kr0)
        c = jr0
        if scattered:
            djka = spherical_jn(n, ka, derivative=True)
            dhka = djka + 1j * spherical_yn(n, ka, derivative=True)
            c = c - hr0 * djka / dhka
        out += (2 * n + 1) * (-1j) ** n * c * eval_legendre(n, cos_theta)
    return out / (4 * np.pi)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ka", type=float, nargs="+", default=[2.0, 6.0, 10.0])
    ap.add_argument("--nu", type=int, nargs="+", default=None,
                    help="geodesic icosphere frequency (20·nu² triangles; nu = 2^L is the L-level "
                         "midpoint icosphere), each run at every ka (default: 8 for ka <= 3, else 12)")
    ap.add_argument("--r0", type=float, default=1.5, help="source distance r0/a (> 1), default 1.5")
    ap.add_argument("--dir-step", type=float, default=5.0, help="az/el grid step, degrees")
    ap.add_argument("--coupling", choices=["bm", "none"], default="bm")
    ap.add_argument("--tol", type=float, default=1e-8, help="GMRES relative residual")
    ap.add_argument("--quad-regular", type=int, default=None)
    ap.add_argument("--max-rms-db", type=float, default=None,
                    help="exit 1 if any rms_db_map exceeds this")
    ap.add_argument("--out", default=None, help="also write the JSON lines to this file")
    a = ap.parse_args()
    if not a.r0 > 1.0:
        bemcore.die(f"--r0 {a.r0}: the source must be outside the sphere (r0/a > 1)")

    dirs = bemcore.grid_directions(a.dir_step)
    xhat = bemcore.unit_vectors(dirs)
    wmap = np.cos(np.radians(np.asarray(dirs)[:, 1]))
    pol = np.radians(np.arange(0, 181, 1.0))
    xpol = np.stack([np.sin(pol), 0 * pol, np.cos(pol)], 1)

    lines, worst = [], 0.0
    runs = [(ka, nu) for nu in a.nu for ka in a.ka] if a.nu else \
        [(ka, 8 if ka <= 3 else 12) for ka in a.ka]
    for ka, nu in runs:
        v, f = bemcore.icosphere(nu, 1.0)
        k = ka  # a = 1
        x0 = np.array([0.0, 0.0, a.r0])
        t0 = time.time()
        u, info = bemcore.solve(v, f, k, x0, coupling=a.coupling, tol=a.tol, quad_regular=a.quad_regular)
        t1 = time.time()
        ff_map = bemcore.far_field(v, f, u, k, x0, xhat)
        ff_pol = bemcore.far_field(v, f, u, k, x0, xpol)
        t2 = time.time()
        ref_map = series_far_field(ka, a.r0, xhat[:, 2])
        ref_pol = series_far_field(ka, a.r0, xpol[:, 2])
        inc = series_far_field(ka, a.r0, xpol[:, 2], scattered=False)
        inc_err = float(np.abs(inc - np.exp(-1j * ka * a.r0 * xpol[:, 2]) / (4 * np.pi)).max() * 4 * np.pi)
        h = bemcore.edge_lengths(v, f)
        rec = {
            "ka": ka,
            "r0_over_a": a.r0,
            "nu": nu,
            "triangles": int(len(f)),
            "h_max_over_a": float(h.max()),
            "triangles_per_wavelength": float(2 * math.pi / ka / h.max()),
            "dir_step_deg": a.dir_step,
            "rms_db_map": bemcore.rms_db(ref_map, ff_map, wmap),
            "max_db_map": float(np.max(np.abs(bemcore.gain_db(ref_map) - bemcore.gain_db(ff_map))[
                bemcore.gain_db(ref_map) > -20])),
            "rms_db_polar": bemcore.rms_db(ref_pol, ff_pol),
            "rel_l2_error_complex": float(np.linalg.norm(ff_map - ref_map) / np.linalg.norm(ref_map)),
            "peak_level_ratio": float(np.abs(ff_map).max() / np.abs(ref_map).max()),
            "series_incident_check": inc_err,
            "farfield_s": t2 - t1,
            "wall_s": t2 - t0,
        }
        rec.update(info)
        worst = max(worst, rec["rms_db_map"])
        line = json.dumps(rec)
        print(line, flush=True)
        lines.append(line)
        if inc_err > 1e-10:
            bemcore.die(f"series check: free-field series differs from e^(-ik r0 cos) by {inc_err:.2e}")
    if a.out:
        with open(a.out + ".tmp", "w") as fo:
            fo.write("\n".join(lines) + "\n")
        os.replace(a.out + ".tmp", a.out)
    if a.max_rms_db is not None and worst > a.max_rms_db:
        print(f"FAIL: rms_db_map {worst:.4f} dB > {a.max_rms_db} dB", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
