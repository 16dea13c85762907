#!/usr/bin/env python3
"""Prints the BENCHMARKS.md tables of this peer from the files in results/.

    python3 validation/peers/bempp/tables.py
"""

import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import compare  # noqa: E402

R = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def sphere():
    rows = []
    for p in sorted(glob.glob(os.path.join(R, "sphere_nu*.jsonl"))):
        for line in open(p):
            if line.strip():
                rows.append(json.loads(line))
    rows.sort(key=lambda d: (d["ka"], d["nu"]))
    print("| ka | mesh (nu) | triangles | unknowns | λ/h_max | RMS dB (map, cos-weighted) | max dB | RMS dB (polar, unweighted) "
          "| complex rel. L2 | peak ratio | GMRES its | assembly s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for d in rows:
        print(f"| {d['ka']:g} | {d['nu']} | {d['triangles']} | {d['unknowns']} | {d['triangles_per_wavelength']:.1f} "
              f"| {d['rms_db_map']:.4f} | {d['max_db_map']:.3f} | {d['rms_db_polar']:.4f} | {d['rel_l2_error_complex']:.4f} "
              f"| {d['peak_level_ratio']:.4f} | {d['gmres_iterations']} | {d['assembly_s']:.0f} |")


def pair_table(pairs):
    print("| case | f kHz | coarse: triangles, λ/h_mean | fine: triangles, λ/h_mean | GMRES its (coarse/fine) "
          "| RMS dB | max dB | peak level ratio coarse/fine | peak direction off | −3 dB IoU | fine assembly s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, coarse, fine in pairs:
        if not (os.path.exists(coarse) and os.path.exists(fine)):
            continue
        c, f = json.load(open(coarse)), json.load(open(fine))
        dr, ur = compare.load(fine)
        dt, ut = compare.load(coarse)
        m = compare.compare(dr, ur, dt, ut)
        print(f"| {name} | {f['frequency_hz'] / 1e3:g} | {c['triangles']}, {c['triangles_per_wavelength_mean']:.1f} "
              f"| {f['triangles']}, {f['triangles_per_wavelength_mean']:.1f} | {c['gmres_iterations']}/{f['gmres_iterations']} "
              f"| {m['rms_db']:.3f} | {m['max_db']:.3f} | {m['peak_level_ratio']:.4f} | {m['peak_direction_off_deg']:.1f}° "
              f"| {m['mainlobe_iou_3db']:.3f} | {f['assembly_s']:.0f} |")


def main():
    print("Sphere (analytic):\n")
    sphere()
    print("\nShell self-convergence (coarse h = 0.5 mm vs fine h = 0.35 mm):\n")
    pairs = []
    for s, lab in ((0, "shell, source (0, 0, 0)"), (1, "shell, source (1, 0.5, 0) mm")):
        for f in (60000, 80000):
            pairs.append((lab, os.path.join(R, f"shell_h050_src{s}_{f}Hz.json"),
                          os.path.join(R, f"shell_h035_src{s}_{f}Hz.json")))
    pairs.append(("bat head, 1 mm from the right pinna", os.path.join(R, "bathead_t3000_60000Hz.json"),
                  os.path.join(R, "bathead_t6000_60000Hz.json")))
    pair_table(pairs)


if __name__ == "__main__":
    main()
