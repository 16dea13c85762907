#!/usr/bin/env python3
"""Compares two far-field patterns written by farfield.py (or any JSON with the same
fields: directions_deg [[az, el], ...], re, im on the same directions).

Prints one JSON line: rms_db (cos(elevation)-weighted over directions where the reference
gain > -20 dB, each pattern normalised to its own maximum — issue 14's measure),
rms_db_unweighted, max_db (same directions), peak_direction_off_deg (great-circle angle
between the two maxima), peak_level_ratio (max|test| / max|ref|), mainlobe_iou_3db
(cos-weighted intersection over union of the cells above -3 dB; on pinna's az/el grid the
weights are proportional to the cells' solid angles).

    python3 validation/peers/bempp/compare.py REF.json TEST.json
"""

import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bemcore  # noqa: E402


def load(path):
    try:
        with open(path) as f:
            d = json.load(f)
        return np.asarray(d["directions_deg"], float), np.asarray(d["re"]) + 1j * np.asarray(d["im"])
    except (OSError, ValueError, KeyError) as e:
        bemcore.die(f"{path}: {e} (expected directions_deg, re, im)")


def compare(dr, ur, dt, ut):
    if dr.shape != dt.shape or np.abs(dr - dt).max() > 1e-9:
        bemcore.die("the two files have different directions")
    w = np.cos(np.radians(dr[:, 1]))
    gr, gt = bemcore.gain_db(ur), bemcore.gain_db(ut)
    m = gr > -20
    xr = bemcore.unit_vectors(dr)
    a, b = xr[np.argmax(np.abs(ur))], xr[np.argmax(np.abs(ut))]
    ir, it = gr > -3, gt > -3
    return {
        "rms_db": bemcore.rms_db(ur, ut, w),
        "rms_db_unweighted": bemcore.rms_db(ur, ut),
        "max_db": float(np.abs(gr - gt)[m].max()),
        "peak_direction_off_deg": float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), a @ b))),
        "peak_level_ratio": float(np.abs(ut).max() / np.abs(ur).max()),
        "mainlobe_iou_3db": float(w[ir & it].sum() / w[ir | it].sum()),
        "directions": int(len(dr)),
    }


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    dr, ur = load(sys.argv[1])
    dt, ut = load(sys.argv[2])
    out = {"reference": sys.argv[1], "test": sys.argv[2]}
    out.update(compare(dr, ur, dt, ut))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
