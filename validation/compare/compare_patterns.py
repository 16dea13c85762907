#!/usr/bin/env python3
"""Compare two far-field patterns on the same az/el direction grid (issue 14 metrics).

Inputs: pinna HDF5 beampatterns (`pinna beampattern --out X.h5`: /directions_rad,
/values_re, /values_im, one row per frequency) or the bempp peer's JSON
(`validation/peers/bempp/farfield.py`: directions_deg, re, im). The first file is the
reference.

Metrics (each pattern normalised to its own maximum |u∞|):
  rms_db        RMS of the dB difference over directions whose reference gain is above
                --floor-db (default −20), weighted by cos(elevation) (solid angle of an
                equal-angle grid);
  mainlobe_iou  intersection over union (solid-angle weighted) of the −3 dB mainlobes:
                the connected region (8-neighbours on the az/el grid, azimuth wrapping,
                each pole row connected around) of gain ≥ −3 dB that holds the maximum;
  peak_offset_deg  angle between the directions of the two maxima;
  peak_ratio    max|u∞| of the test over that of the reference (the level, unnormalised).

Usage: compare_patterns.py REF TEST [--freq-index I] [--floor-db −20] [--json]
"""
import argparse
import json
import math
import sys

import numpy as np


def load(path, fi):
    if path.endswith(".json"):
        d = json.load(open(path))
        dirs = np.radians(np.array(d["directions_deg"], dtype=float))
        u = np.array(d["re"], dtype=float) + 1j * np.array(d["im"], dtype=float)
        return dirs, u
    import h5py

    with h5py.File(path, "r") as f:
        dirs = np.array(f["directions_rad"])
        re = np.array(f["values_re"])
        im = np.array(f["values_im"])
    if fi >= re.shape[0]:
        sys.exit(f"{path}: has {re.shape[0]} frequencies, --freq-index {fi} asked")
    return dirs, re[fi] + 1j * im[fi]


def grid_index(dirs):
    """Rows (elevations) and columns (azimuths) of an equal-angle grid."""
    az = np.round(np.degrees(dirs[:, 0]), 6)
    el = np.round(np.degrees(dirs[:, 1]), 6)
    azs = np.unique(az)
    els = np.unique(el)
    col = np.searchsorted(azs, az)
    row = np.searchsorted(els, el)
    if len(azs) * len(els) != len(dirs):
        sys.exit(f"directions are not a full az/el grid ({len(azs)} × {len(els)} ≠ {len(dirs)})")
    return row, col, len(els), len(azs)


def mainlobe(gain_db, row, col, nel, naz):
    g = np.full((nel, naz), -np.inf)
    g[row, col] = gain_db
    on = g >= -3.0
    start = np.unravel_index(np.argmax(g), g.shape)
    seen = np.zeros_like(on)
    stack = [start]
    seen[start] = True
    while stack:
        r, c = stack.pop()
        nbrs = []
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, (c + dc) % naz
                if 0 <= rr < nel:
                    nbrs.append((rr, cc))
        if r in (0, nel - 1):  # a pole row is one neighbourhood around
            nbrs.extend((r, cc) for cc in range(naz))
        for rr, cc in nbrs:
            if on[rr, cc] and not seen[rr, cc]:
                seen[rr, cc] = True
                stack.append((rr, cc))
    return seen[row, col]


def unit(d):
    return np.stack([np.cos(d[:, 1]) * np.cos(d[:, 0]), np.cos(d[:, 1]) * np.sin(d[:, 0]), np.sin(d[:, 1])], axis=1)


def compare(ref_dirs, ref, test_dirs, test, floor_db=-20.0):
    if ref_dirs.shape != test_dirs.shape or np.max(np.abs(ref_dirs - test_dirs)) > 1e-9:
        sys.exit("the two patterns are on different direction grids")
    w = np.cos(ref_dirs[:, 1])
    w = np.where(w < 1e-12, 1e-12, w)
    gr = 20 * np.log10(np.abs(ref) / np.abs(ref).max())
    gt = 20 * np.log10(np.abs(test) / np.abs(test).max())
    sel = gr > floor_db
    rms = math.sqrt(np.sum(w[sel] * (gr[sel] - gt[sel]) ** 2) / np.sum(w[sel]))
    row, col, nel, naz = grid_index(ref_dirs)
    mr = mainlobe(gr, row, col, nel, naz)
    mt = mainlobe(gt, row, col, nel, naz)
    iou = float(np.sum(w[mr & mt]) / np.sum(w[mr | mt]))
    xr = unit(ref_dirs[[np.argmax(np.abs(ref))]])[0]
    xt = unit(test_dirs[[np.argmax(np.abs(test))]])[0]
    off = math.degrees(math.acos(max(-1.0, min(1.0, float(xr @ xt)))))
    return {
        "rms_db": rms,
        "mainlobe_iou": iou,
        "peak_offset_deg": off,
        "peak_ratio": float(np.abs(test).max() / np.abs(ref).max()),
        "max_abs_ref": float(np.abs(ref).max()),
        "max_abs_test": float(np.abs(test).max()),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ref")
    ap.add_argument("test")
    ap.add_argument("--freq-index", type=int, default=0)
    ap.add_argument("--floor-db", type=float, default=-20.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rd, r = load(a.ref, a.freq_index)
    td, t = load(a.test, a.freq_index)
    m = compare(rd, r, td, t, a.floor_db)
    if a.json:
        print(json.dumps(m))
    else:
        print(" ".join(f"{k} {v:.4g}" for k, v in m.items()))


if __name__ == "__main__":
    main()
