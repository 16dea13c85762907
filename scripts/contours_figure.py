#!/usr/bin/env python3
"""−6 dB contour panels (thesis Fig. 6.8) from `pinna beampattern --out X.h5` files, one
panel per file, all its frequencies in a panel, drawn by `pinna figure contours`.

    scripts/contours_figure.py OUT_PREFIX LABEL=FILE.h5 [LABEL=FILE.h5 ...]

Writes OUT_PREFIX.json (ContourPanelsData) and runs `pinna figure contours --data
OUT_PREFIX.json --out OUT_PREFIX` (PNG + SVG). Each map is normalised to its own maximum and
floored at −60 dB, as the pipeline's figure. Also prints, per adjacent frequency pair, the
−6 dB region's IoU (cos-weighted) as a number for "do the contours move smoothly"."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    prefix = sys.argv[1]
    panels = []
    grid = None
    for arg in sys.argv[2:]:
        label, path = arg.split("=", 1)
        with h5py.File(path, "r") as f:
            dirs = np.array(f["directions_rad"])
            re = np.array(f["values_re"])
            im = np.array(f["values_im"])
            freqs = np.array(f["frequencies_hz"])
        az = np.unique(np.round(np.degrees(dirs[:, 0]), 9))
        el = np.unique(np.round(np.degrees(dirs[:, 1]), 9))
        g = {"n_az": len(az), "n_el": len(el), "az_start_deg": float(az.min() - 180.0 / len(az))}
        if len(az) * len(el) != len(dirs):
            sys.exit(f"{path}: not a full az/el grid")
        grid = grid or g
        if g != grid:
            sys.exit(f"{path}: direction grid differs from the first file's")
        maps = []
        mags = np.hypot(re, im)
        w = np.cos(dirs[:, 1])
        prev = None
        for fi in range(mags.shape[0]):
            gain = 20 * np.log10(np.maximum(mags[fi] / mags[fi].max(), 1e-3))
            fr = float(freqs[fi])
            maps.append({"frequency_hz": fr, "gain_db": gain.tolist()})
            region = gain >= -6.0
            if prev is not None:
                iou = w[region & prev[1]].sum() / w[region | prev[1]].sum()
                print(f"{label}: −6 dB region IoU {prev[0] / 1e3:g} → {fr / 1e3:g} kHz: {iou:.3f}")
            prev = (fr, region)
        panels.append({"label": label, "maps": maps})
    data = {"grid": grid, "level_db": -6.0, "panels": panels,
            "title": "−6 dB contours, lowest (blue) to highest frequency (red)"}
    with open(prefix + ".json", "w") as f:
        json.dump(data, f)
    pinna = os.environ.get("PINNA", os.path.join(os.path.dirname(__file__), "..", "target", "release", "pinna"))
    subprocess.run([pinna, "figure", "contours", "--data", prefix + ".json", "--out", prefix], check=True)


if __name__ == "__main__":
    main()
