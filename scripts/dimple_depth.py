"""Dimple depth of fitted displacement fields at the landmarks (issue 15 item 3).

Usage: python3 scripts/dimple_depth.py TRUTH.h5 FIT_SHAPES_DIR [FIT_SHAPES_DIR ...]
(each FIT_SHAPES_DIR holds frame_NN.h5 with /nodes and /displacement, CT frame).

For each landmark (truth.h5 landmarks_m[0] mapped into the CT frame by the Kabsch fit of
the rest mesh to truth nodes_m[0]) and each instant: fit an affine field to the
displacement over the nodes 0.9–2.0 mm from the landmark, and report the mean distance of
the displacement of the nodes within 0.45 mm from that affine field. A smooth field has
~0; a point load pulls the inner nodes off it (a dimple). Control: the same at random
surface points away from every landmark.
"""
import sys, h5py, numpy as np

def kabsch(a, b):
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(u @ vt))
    r = (u @ np.diag([1, 1, d]) @ vt).T
    return r, cb - r @ ca

def depth(x, u, centre, r_in=0.45e-3, r1=0.9e-3, r2=2.0e-3):
    d = np.linalg.norm(x - centre, axis=1)
    inner, ring = d < r_in, (d > r1) & (d < r2)
    if inner.sum() == 0 or ring.sum() < 8:
        return np.nan
    a = np.c_[x[ring] - centre, np.ones(ring.sum())]
    coef, *_ = np.linalg.lstsq(a, u[ring], rcond=None)
    pred = np.c_[x[inner] - centre, np.ones(inner.sum())] @ coef
    return np.linalg.norm(u[inner] - pred, axis=1).mean()

truth_path, *fits = sys.argv[1:]
t = h5py.File(truth_path, "r")
tn, tl = t["nodes_m"][:], t["landmarks_m"][:]
f0 = h5py.File(fits[0] + "/frame_00.h5", "r")
rest = f0["nodes"][:] - f0["displacement"][:]
r0, c0 = kabsch(rest, tn[0])
land = (tl[0] - c0) @ r0  # into the CT frame: R^T (y - c)
rng = np.random.default_rng(1)
far = rest[rng.choice(len(rest), 400, replace=False)]
far = far[np.min(np.linalg.norm(far[:, None] - land[None], axis=2), axis=1) > 2.5e-3][:60]
T = tn.shape[0]
rows = {}
truth_u = [(tn[k] - c0) @ r0 - rest for k in range(T)]
def table(name, us):
    lm = np.array([[depth(rest, us[k], p) for p in land] for k in range(T)])
    ct = np.array([[depth(rest, us[k], p) for p in far] for k in range(T)])
    rows[name] = (np.nanmean(lm, axis=1) * 1e3, np.nanmean(ct) * 1e3)
table("truth", truth_u)
for fdir in fits:
    us = []
    for k in range(T):
        g = h5py.File(f"{fdir}/frame_{k:02d}.h5", "r")
        us.append(g["displacement"][:])
    table(fdir, us)
print("| field | dimple depth at the landmarks, µm, per instant | mean | control (away from landmarks) |")
print("| --- | --- | --- | --- |")
for k, (v, c) in rows.items():
    print(f"| {k} | {' '.join(f'{x*1e3:.0f}' for x in v)} | {np.nanmean(v)*1e3:.0f} | {c*1e3:.0f} |")
