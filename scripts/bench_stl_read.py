#!/usr/bin/env python3
"""Writes a closed binary STL of an icosphere with 20·4^level triangles (level 8:
1 310 720 triangles), radius R mm, for the STL read-time benchmark of issue 16.

Usage: bench_stl_read.py OUT.stl [--level 8] [--radius-mm 10]
"""
import argparse
import struct

import numpy as np


def icosphere(level):
    t = (1 + 5 ** 0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
         [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
         [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
         [8, 6, 7], [9, 8, 1]]
    v = np.array(v, float)
    v /= np.linalg.norm(v, axis=1)[:, None]
    f = np.array(f)
    for _ in range(level):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1)[:, None]
        m = inv.reshape(3, -1).T + len(v)
        v = np.vstack([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        f = np.vstack([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                       np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    return v, f


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--level", type=int, default=8)
    ap.add_argument("--radius-mm", type=float, default=10.0)
    a = ap.parse_args()
    v, f = icosphere(a.level)
    v = v * a.radius_mm
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = n
    rec["v"] = tri
    with open(a.out, "wb") as fh:
        fh.write(b"icosphere for pinna's STL read benchmark".ljust(80, b" "))
        fh.write(struct.pack("<I", len(f)))
        fh.write(rec.tobytes())
    print(f"{a.out}: {len(f)} triangles, {len(v)} vertices")


if __name__ == "__main__":
    main()
