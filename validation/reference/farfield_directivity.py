#!/usr/bin/env python3
"""Regenerates farfield_directivity.json: normalised far-field gains (dB, 0 dB at the
maximum over the listed angles) of three analytic radiators, evaluated with
scipy.special (spherical Bessel/Hankel functions, Legendre polynomials, J1).

Cases (time convention e^{-iwt}, outgoing h_n^(1); far field of h_n(kr) ~ (-i)^{n+1} e^{ikr}/(kr)):
  sphere-monopole  unit monopole on the +z axis at r0 = param * a outside a rigid sphere
                   of radius a:  F(th) ~ sum_n (2n+1) (-i)^n [j_n(k r0) - j_n'(ka) h_n(k r0) / h_n'(ka)] P_n(cos th)
  sphere-cap       rigid sphere whose polar cap th < alpha (param, degrees) vibrates
                   radially with unit velocity:  F(th) ~ sum_n (-i)^n g_n / h_n'(ka) P_n(cos th),
                   g_n = (2n+1)/2 * int_{cos alpha}^1 P_n = (P_{n-1}(cos a) - P_{n+1}(cos a))/2  (n > 0), (1 - cos a)/2 (n = 0)
  piston           baffled circular piston: |2 J1(x)/x|, x = ka sin th (param: none)

Usage: python3 farfield_directivity.py [OUT.json]   (default: beside this script)
"""
import sys
from pathlib import Path

import numpy as np
import scipy
from scipy import special

import provenance

# (case, ka, param, polar angles in degrees)
CASES = [
    ("sphere-monopole", 2.0, 1.1, np.arange(0.0, 180.1, 5.0)),
    ("sphere-monopole", 6.0, 1.1, np.arange(0.0, 180.1, 5.0)),
    ("sphere-cap", 4.0, 15.0, np.arange(0.0, 180.1, 5.0)),
    ("piston", 8.0, None, np.arange(0.0, 90.1, 5.0)),
]
N_TERMS = 80  # far more than ka + 4 (ka)^(1/3) + 10 for every case: converged to rounding


def h1(n, x):
    return special.spherical_jn(n, x) + 1j * special.spherical_yn(n, x)


def dh1(n, x):
    return special.spherical_jn(n, x, derivative=True) + 1j * special.spherical_yn(n, x, derivative=True)


def sphere_monopole(ka, r0_over_a, theta):
    n = np.arange(N_TERMS + 1)
    kr0 = ka * r0_over_a
    c = special.spherical_jn(n, kr0) - special.spherical_jn(n, ka, derivative=True) * h1(n, kr0) / dh1(n, ka)
    p = special.eval_legendre(n[:, None], np.cos(theta)[None, :])
    return np.abs(((2 * n + 1) * (-1j) ** n * c) @ p)


def sphere_cap(ka, alpha_deg, theta):
    n = np.arange(N_TERMS + 1)
    ca = np.cos(np.radians(alpha_deg))
    pa = special.eval_legendre(np.arange(N_TERMS + 2), ca)
    g = np.empty(N_TERMS + 1)
    g[0] = 0.5 * (1.0 - ca)
    g[1:] = 0.5 * (pa[0:N_TERMS] - pa[2 : N_TERMS + 2])
    p = special.eval_legendre(n[:, None], np.cos(theta)[None, :])
    return np.abs(((-1j) ** n * g / dh1(n, ka)) @ p)


def piston(ka, theta):
    x = ka * np.sin(theta)
    out = np.ones_like(x)
    nz = np.abs(x) > 1e-12
    out[nz] = np.abs(2.0 * special.j1(x[nz]) / x[nz])
    return out


def gain_db(mag):
    return 20.0 * np.log10(mag / mag.max())


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_suffix(".json")
    cases = []
    for case, ka, param, polar in CASES:
        th = np.radians(polar)
        if case == "sphere-monopole":
            mag = sphere_monopole(ka, param, th)
        elif case == "sphere-cap":
            mag = sphere_cap(ka, param, th)
        else:
            mag = piston(ka, th)
        g = gain_db(mag)
        cases.append(
            {
                "case": case,
                "ka": ka,
                "param": param,
                "polar_deg": [float(d) for d in polar],
                "gain_db": [round(float(v), 6) + 0.0 for v in g],
            }
        )
    doc = {
        "source": "series solutions evaluated with scipy.special (validation/reference/farfield_directivity.py)",
        "generated": provenance.generated(
            "farfield_directivity.py", {"numpy": np.__version__, "scipy": scipy.__version__}
        ),
        "param_meaning": {
            "sphere-monopole": "r0/a, monopole on +z axis",
            "sphere-cap": "cap half-angle in degrees, cap centred on +z",
            "piston": "none; polar angle from the baffle normal",
        },
        "cases": cases,
    }
    provenance.write(out, doc)


if __name__ == "__main__":
    main()
