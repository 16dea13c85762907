#!/usr/bin/env python3
"""Rigid sphere + point monopole: write the sphere as an STL for the cut-cell FEM, or
compare a far-field JSON on the 5° az/el grid with the exact series.

    sphere_series_check.py stl  --ka KA --freq F --nu NU --out sphere.stl   # prints the source X,Y,Z in mm
    sphere_series_check.py check --ka KA --r0 R0_OVER_A --fem fem.json       # one JSON line of errors

The sphere (radius a = ka/k, centre at the origin, millimetres) is the geodesic icosphere of
validation/peers/bempp/bemcore.py with frequency NU (20 NU² flat triangles, projected
vertices; the facets lie inside the sphere by at most e²/(8a) for edge e). The source sits at
r0 = R0_OVER_A · a on +z. The series is validation/peers/bempp/sphere_check.py's
(its docstring derives it); the errors are validation/compare/compare_patterns.py's
(gain > −20 dB, cos-weighted RMS dB, −3 dB mainlobe IoU, peak ratio)."""
import argparse
import json
import math
import os
import sys

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "peers", "bempp"))
sys.path.insert(0, here)
import bemcore  # noqa: E402
from sphere_check import series_far_field  # noqa: E402
from compare_patterns import compare  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["stl", "check"])
    ap.add_argument("--ka", type=float, required=True)
    ap.add_argument("--freq", type=float, default=80000.0)
    ap.add_argument("--nu", type=int, default=24)
    ap.add_argument("--r0", type=float, default=1.5, help="source radius over a")
    ap.add_argument("--out")
    ap.add_argument("--fem")
    a = ap.parse_args()
    if a.what == "stl":
        k = 2 * math.pi * a.freq / bemcore.SPEED_OF_SOUND
        radius_mm = a.ka / k * 1e3
        v, t = bemcore.icosphere(a.nu, radius_mm)
        bemcore.write_stl(a.out, v, t)
        print(f"0,0,{a.r0 * radius_mm!r}")
        return
    d = json.load(open(a.fem))
    dirs = np.radians(np.array(d["directions_deg"], float))
    az, el = dirs[:, 0], dirs[:, 1]
    cos_theta = np.sin(el)  # angle from the source axis +z
    ref = series_far_field(a.ka, a.r0, cos_theta)
    fem = np.array(d["re"]) + 1j * np.array(d["im"])
    m = compare(dirs, ref, dirs, fem)
    # the polar-cut measure of the analytic table (acoustics::cases::rms_db_error): the
    # pattern is axisymmetric about +z, so each elevation row is one polar angle θ = 90° − el;
    # mean square dB error per row, then an unweighted mean over the rows (θ) whose exact
    # gain is above −20 dB
    gr = 20 * np.log10(np.abs(ref) / np.abs(ref).max())
    gt = 20 * np.log10(np.abs(fem) / np.abs(fem).max())
    rows = [np.isclose(el, e) for e in np.unique(el)]
    ms = [np.mean((gr[r] - gt[r]) ** 2) for r in rows if gr[r].mean() > -20.0]
    m["rms_db_polar"] = float(math.sqrt(np.mean(ms)))
    m["max_db"] = float(np.max(np.abs(gr - gt)[gr > -20.0]))
    m.update({"ka": a.ka, "r0_over_a": a.r0, "unknowns": d.get("unknowns"),
              "iterations": d.get("iterations"), "setup_s": d.get("setup_s"),
              "solve_s": d.get("solve_s")})
    print(json.dumps(m))


if __name__ == "__main__":
    main()
