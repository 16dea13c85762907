#!/usr/bin/env python3
"""The canonical thin-walled cavity of issue 14: a rigid open spherical shell.

Solid = { R_i ≤ |y| ≤ R_o, polar angle from +x ≥ α }: a spherical shell of outer radius R_o
(--outer-mm, 4), wall t (--wall-mm, 0.5, so R_i = R_o − t), open over the polar cap of
half-angle α (--open-deg, 60) around +x, the mouth facing +x (pinna's ear axis). The rim is
the flat cut on the cone θ = α (--rim flat) or a half-round bead of diameter t bulging
towards the opening (--rim round).

The surface is one closed triangle surface of revolution about the x-axis: the meridian
profile (outer pole at −x → outer sphere → rim → inner sphere → inner pole) is sampled at
arc length ≈ h (--h-mm, or --triangles N to pick h), each profile point becomes a ring of
round(2πρ/h) vertices (alternate rings staggered by half a step), neighbouring rings are
stitched by angle, the poles are fans. Written as binary STL in millimetres.

Checks, printed as JSON (exit 1 if any fails): every edge in exactly two triangles, every
directed edge once (consistent orientation), Euler characteristic 2 (a sphere's topology),
signed volume > 0 and within 2 % of the exact solid volume
(4/3)π(R_o³ − R_i³)(1 + cos α)/2 (+ the bead's volume by Pappus for --rim round).

    python3 validation/peers/bempp/make_shell.py --h-mm 0.3 --out shell.stl
"""

import argparse
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bemcore  # noqa: E402


def profile(ro, ri, alpha, rim, h):
    """Meridian points (x, ρ) from the outer pole to the inner pole."""
    pts = []

    def arc(r, th0, th1):
        n = max(2, int(math.ceil(r * abs(th1 - th0) / h)))
        th = np.linspace(th0, th1, n + 1)
        return [(r * math.cos(t), r * math.sin(t)) for t in th]

    outer = arc(ro, math.pi, alpha)
    pts += outer
    if rim == "flat":
        n = max(1, int(math.ceil((ro - ri) / h)))
        for s in np.linspace(0, 1, n + 1)[1:-1]:
            r = ro + s * (ri - ro)
            pts.append((r * math.cos(alpha), r * math.sin(alpha)))
    else:
        rm, rr = 0.5 * (ro + ri), 0.5 * (ro - ri)
        c = np.array([rm * math.cos(alpha), rm * math.sin(alpha)])
        er = np.array([math.cos(alpha), math.sin(alpha)])
        eneg = np.array([math.sin(alpha), -math.cos(alpha)])  # towards smaller θ
        n = max(2, int(math.ceil(math.pi * rr / h)))
        for s in np.linspace(0, math.pi, n + 1)[1:-1]:
            p = c + rr * (math.cos(s) * er + math.sin(s) * eneg)
            pts.append((p[0], p[1]))
    pts += arc(ri, alpha, math.pi)
    return pts


def build(ro, ri, alpha, rim, h):
    prof = profile(ro, ri, alpha, rim, h)
    verts, rings = [], []
    for idx, (x, rho) in enumerate(prof):
        if rho < 1e-9 * ro:  # pole
            rings.append([len(verts)])
            verts.append((x, 0.0, 0.0))
            continue
        n = max(6, int(round(2 * math.pi * rho / h)))
        off = 0.5 * (idx % 2)
        ring = []
        for i in range(n):
            p = 2 * math.pi * (i + off) / n
            ring.append(len(verts))
            verts.append((x, rho * math.cos(p), rho * math.sin(p)))
        rings.append(ring)
    verts = np.array(verts)
    ang = lambda i: math.atan2(verts[i, 2], verts[i, 1]) % (2 * math.pi)
    tris = []
    for ra, rb in zip(rings[:-1], rings[1:]):
        if len(ra) == 1:  # start pole: fan, forward along rb
            tris += [(ra[0], rb[j], rb[(j + 1) % len(rb)]) for j in range(len(rb))]
            continue
        if len(rb) == 1:  # end pole: fan, backward along ra
            tris += [(ra[i], rb[0], ra[(i + 1) % len(ra)]) for i in range(len(ra))]
            continue
        na, nb = len(ra), len(rb)
        fa = [ang(v) for v in ra]
        fb = [ang(v) for v in rb]
        i = j = 0
        while i < na or j < nb:
            nxt_a = fa[(i + 1) % na] + 2 * math.pi * ((i + 1) // na) if i < na else math.inf
            nxt_b = fb[(j + 1) % nb] + 2 * math.pi * ((j + 1) // nb) if j < nb else math.inf
            if nxt_a <= nxt_b:
                tris.append((ra[i % na], rb[j % nb], ra[(i + 1) % na]))
                i += 1
            else:
                tris.append((ra[i % na], rb[j % nb], rb[(j + 1) % nb]))
                j += 1
    tris = np.array(tris)
    if bemcore.check_closed(verts, tris)["signed_volume"] < 0:
        tris = tris[:, [0, 2, 1]]
    return verts, tris


def exact_volume(ro, ri, alpha, rim):
    v = 4.0 / 3.0 * math.pi * (ro ** 3 - ri ** 3) * (1 + math.cos(alpha)) / 2
    if rim == "round":
        rm, rr = 0.5 * (ro + ri), 0.5 * (ro - ri)
        rho_c = rm * math.sin(alpha) - 4 * rr / (3 * math.pi) * math.cos(alpha)
        v += 2 * math.pi * rho_c * math.pi * rr ** 2 / 2
    return v


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--outer-mm", type=float, default=4.0)
    ap.add_argument("--wall-mm", type=float, default=0.5)
    ap.add_argument("--open-deg", type=float, default=60.0, help="half-angle of the opening around +x")
    ap.add_argument("--rim", choices=["flat", "round"], default="flat")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--h-mm", type=float, default=None, help="target edge length (default 0.3)")
    g.add_argument("--triangles", type=int, default=None, help="pick h for about this many triangles")
    ap.add_argument("--out", required=True, help="binary STL, millimetres")
    a = ap.parse_args()
    ro, t, alpha = a.outer_mm, a.wall_mm, math.radians(a.open_deg)
    ri = ro - t
    if not (ro > 0 and 0 < t < ro and 0 < alpha < math.pi):
        bemcore.die("expected --outer-mm > 0, 0 < --wall-mm < --outer-mm, 0 < --open-deg < 180")
    if a.triangles:
        lo, hi = 1e-3 * ro, ro
        for _ in range(40):
            h = math.sqrt(lo * hi)
            n = len(build(ro, ri, alpha, a.rim, h)[1])
            lo, hi = (h, hi) if n > a.triangles else (lo, h)
        h = math.sqrt(lo * hi)
    else:
        h = a.h_mm or 0.3
    verts, tris = build(ro, ri, alpha, a.rim, h)
    chk = bemcore.check_closed(verts, tris)
    vex = exact_volume(ro, ri, alpha, a.rim)
    el = bemcore.edge_lengths(verts, tris)
    rep = {
        "stl": a.out, "units": "mm", "outer_mm": ro, "inner_mm": ri, "wall_mm": t,
        "open_half_angle_deg": a.open_deg, "rim": a.rim, "h_target_mm": h,
        "vertices": int(len(verts)), "triangles": int(len(tris)),
        "edge_mm_min": float(el.min()), "edge_mm_mean": float(el.mean()), "edge_mm_max": float(el.max()),
        "exact_solid_volume_mm3": vex, "volume_ratio": chk["signed_volume"] / vex,
    }
    rep.update(chk)
    ok = (chk["edges_not_shared_by_two"] == 0 and chk["directed_edges_repeated"] == 0
          and chk["euler_characteristic"] == 2 and chk["signed_volume"] > 0
          and abs(rep["volume_ratio"] - 1) < 0.02)
    rep["checks_passed"] = bool(ok)
    bemcore.write_stl(a.out, verts, tris, header=f"pinna open shell Ro={ro} t={t} open={a.open_deg} mm".encode())
    back_v, back_t = bemcore.read_stl(a.out)
    rep["stl_roundtrip_ok"] = bool(len(back_t) == len(tris) and len(back_v) == len(verts))
    print(json.dumps(rep))
    if not (ok and rep["stl_roundtrip_ok"]):
        print("FAIL: shell mesh checks", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
