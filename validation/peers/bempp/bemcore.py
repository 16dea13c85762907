"""Shared core of the bempp-cl peer: meshes, directions, the Burton–Miller solve, far field.

Conventions (pinna's, DESIGN.md and acoustics/src/farfield.rs):

* time factor e^{-iωt}; free field G(x, y) = e^{ik|x-y|} / (4π|x-y|); c = 343 m/s;
* total field u = G(·, x0) + u_s outside a closed surface Γ, sound-hard: ∂u/∂n = 0 on Γ;
* far field u(r x̂) ≈ u∞(x̂) e^{ikr}/r, so the free monopole alone is e^{-ik x̂·x0}/(4π);
* directions in SOFA convention, degrees at the boundary: azimuth counter-clockwise from +x,
  elevation from the xy-plane, x̂ = (cos el cos az, cos el sin az, sin el).

Formulation (direct, total field, n the normal out of the solid into the air). With the
double-layer potential D, its boundary operator K and bempp's hypersingular operator
W = -∂_n D (no jump), Green's representation in the exterior gives, since ∂_n u = 0 and the
incident field is regular inside the solid,

    u = G(·, x0) + D u   in the air,

and its two exterior traces (γ⁺D = 1/2 + K, ∂_n⁺D = -W):

    (1/2 - K) u = u_inc         (fails at interior Dirichlet eigenvalues of the solid)
    W u         = ∂_n u_inc     (fails at interior Neumann eigenvalues)

Burton–Miller adds them with coupling β = i/k:  (1/2 - K + β W) u = u_inc + β ∂_n u_inc.
Any β with Im β ≠ 0 has a trivial null space (the interior Robin problem ∂_n v = v/β has no
real eigenvalue), so the equation is free of spurious resonances. Galerkin with continuous
P1 on flat triangles; both sides are weak forms against P1 test functions:
A = ½M − K + βW (K, W: bempp dense assembly, numba backend; the P1 mass matrix M here), b = ⟨u_inc, φ_i⟩ + β⟨∂_n u_inc, φ_i⟩
computed here with a quadrature that is refined on triangles close to x0.

Far field of u = u_inc + D u (∂_n(y) e^{-ik x̂·y} = -ik x̂·n(y) e^{-ik x̂·y}):

    u∞(x̂) = e^{-ik x̂·x0}/(4π) + (1/4π) ∫_Γ (-ik x̂·n(y)) e^{-ik x̂·y} u(y) ds(y).
"""

import json
import math
import os
import struct
import sys
import time

import numpy as np

SPEED_OF_SOUND = 343.0  # m/s, pinna's acoustics::grid::SPEED_OF_SOUND


def die(msg):
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


# ---------------------------------------------------------------------------- meshes


def read_stl(path):
    """Reads a binary or ASCII STL; returns (vertices (N,3), triangles (M,3) int).

    Vertices are merged when their coordinates agree exactly (STL stores each triangle's
    corners separately; CAD writers repeat the same floats). Degenerate triangles (two
    equal corners) are dropped."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 15:
        die(f"{path}: too short for an STL file")
    corners = None
    if len(data) >= 84:
        n = struct.unpack("<I", data[80:84])[0]
        if 84 + 50 * n == len(data):
            rec = np.frombuffer(data, dtype=np.uint8, count=50 * n, offset=84).reshape(n, 50)
            corners = rec[:, 12:48].copy().view("<f4").reshape(n, 3, 3).astype(np.float64)
    if corners is None:
        text = data.decode("ascii", errors="replace")
        if not text.lstrip().lower().startswith("solid"):
            die(f"{path}: neither a binary STL (size 84 + 50·n) nor ASCII ('solid ...')")
        vals = []
        for line in text.splitlines():
            w = line.split()
            if len(w) == 4 and w[0].lower() == "vertex":
                vals.append([float(w[1]), float(w[2]), float(w[3])])
        if len(vals) == 0 or len(vals) % 3 != 0:
            die(f"{path}: ASCII STL with {len(vals)} 'vertex' lines (expected a multiple of 3)")
        corners = np.array(vals).reshape(-1, 3, 3)
    flat = corners.reshape(-1, 3)
    verts, inv = np.unique(flat, axis=0, return_inverse=True)
    tris = inv.reshape(-1, 3)
    ok = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    return verts, tris[ok]


def write_stl(path, verts, tris, header=b"pinna bempp peer"):
    """Binary STL (float32), written to a temporary file and renamed into place."""
    v = verts[tris]
    nrm = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = nrm / np.where(ln > 0, ln, 1)
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = nrm
    rec["v"] = v
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(header[:80].ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        f.write(rec.tobytes())
    os.replace(tmp, path)


def edge_counts(tris):
    """Undirected edges and how many triangles use each."""
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    return ue, cnt


def check_closed(verts, tris):
    """Watertightness and orientation facts: every edge in exactly two triangles, each
    directed edge once (consistent orientation), signed volume (> 0: normals outward)."""
    ue, cnt = edge_counts(tris)
    d = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    _, dcnt = np.unique(d, axis=0, return_counts=True)
    v = verts[tris]
    vol = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0
    return {
        "edges": int(len(ue)),
        "edges_not_shared_by_two": int((cnt != 2).sum()),
        "directed_edges_repeated": int((dcnt != 1).sum()),
        "euler_characteristic": int(len(verts) - len(ue) + len(tris)),
        "signed_volume": float(vol),
    }


def edge_lengths(verts, tris):
    ue, _ = edge_counts(tris)
    return np.linalg.norm(verts[ue[:, 0]] - verts[ue[:, 1]], axis=1)


def refine_midpoint(verts, tris, project=None):
    """Each triangle into four by its edge midpoints (shared midpoints reused, so a closed
    surface stays closed and oriented). `project(points)` may move the new points (e.g. onto
    a sphere); otherwise the surface is unchanged (flat subdivision)."""
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    ue, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(3, -1).T + len(verts)  # midpoints of edges 01, 12, 20
    mids = 0.5 * (verts[ue[:, 0]] + verts[ue[:, 1]])
    if project is not None:
        mids = project(mids)
    nv = np.vstack([verts, mids])
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    ab, bc, ca = inv[:, 0], inv[:, 1], inv[:, 2]
    nt = np.vstack([
        np.stack([a, ab, ca], 1),
        np.stack([ab, b, bc], 1),
        np.stack([ca, bc, c], 1),
        np.stack([ab, bc, ca], 1),
    ])
    return nv, nt


def split_long_edges(verts, tris, max_len):
    """Splits every edge longer than max_len at its midpoint (longest first), each of its two
    triangles into two: conforming, orientation kept, the surface itself unchanged (the new
    points lie on the old flat triangles). Edges not shared by exactly two triangles (e.g.
    at pinched vertices) are left alone. Caps the long slivers a decimation leaves."""
    import heapq

    verts = [tuple(p) for p in np.asarray(verts, float)]
    tris = [list(t) for t in np.asarray(tris, int)]
    owner = {}  # directed edge (a, b) -> triangle index
    for ti, (a, b, c) in enumerate(tris):
        for e in ((a, b), (b, c), (c, a)):
            owner.setdefault(e, []).append(ti)

    def length(a, b):
        pa, pb = verts[a], verts[b]
        return math.sqrt(sum((x - y) ** 2 for x, y in zip(pa, pb)))

    heap = [(-length(a, b), a, b) for (a, b) in owner if a < b]
    heapq.heapify(heap)

    def drop(ti):
        a, b, c = tris[ti]
        for e in ((a, b), (b, c), (c, a)):
            owner[e].remove(ti)
            if not owner[e]:
                del owner[e]

    def add(t):
        tris.append(list(t))
        ti = len(tris) - 1
        a, b, c = t
        for e in ((a, b), (b, c), (c, a)):
            owner.setdefault(e, []).append(ti)
            if e[0] < e[1]:
                heapq.heappush(heap, (-length(*e), e[0], e[1]))
            else:
                heapq.heappush(heap, (-length(e[1], e[0]), e[1], e[0]))

    while heap:
        nl, a, b = heapq.heappop(heap)
        if -nl <= max_len:
            break
        t1, t2 = owner.get((a, b), []), owner.get((b, a), [])
        if len(t1) != 1 or len(t2) != 1:
            continue  # gone already, or non-manifold
        t1, t2 = t1[0], t2[0]
        c = [v for v in tris[t1] if v != a and v != b][0]
        d = [v for v in tris[t2] if v != a and v != b][0]
        m = len(verts)
        verts.append(tuple(0.5 * (x + y) for x, y in zip(verts[a], verts[b])))
        drop(t1)
        drop(t2)
        tris[t1] = tris[t2] = None
        for t in ((a, m, c), (m, b, c), (b, m, d), (m, a, d)):
            add(t)
    out = np.array([t for t in tris if t is not None])
    return np.array(verts), out


def icosphere(nu, radius=1.0):
    """Geodesic sphere: each face of the icosahedron split into nu² triangles (class I,
    frequency nu), vertices projected onto the sphere, normals outward; 20·nu² triangles.
    nu = 2^L is the L-times midpoint-subdivided icosahedron."""
    t = (1.0 + 5 ** 0.5) / 2.0
    v = np.array([
        [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
        [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
        [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
    ], dtype=float)
    f = np.array([
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ])
    if nu < 1:
        die(f"icosphere frequency {nu}: expected >= 1")
    # lattice points P(i, j) = A + (i (B - A) + j (C - A)) / nu, i + j <= nu, per face
    ij = [(i, j) for i in range(nu + 1) for j in range(nu + 1 - i)]
    idx = {p: n for n, p in enumerate(ij)}
    loc = []
    for i in range(nu):
        for j in range(nu - i):
            loc.append((idx[(i, j)], idx[(i + 1, j)], idx[(i, j + 1)]))
            if i + j < nu - 1:
                loc.append((idx[(i + 1, j)], idx[(i + 1, j + 1)], idx[(i, j + 1)]))
    loc = np.array(loc)
    ij = np.array(ij, float) / nu
    pts, tris = [], []
    for a_, b_, c_ in f:
        A, B, C = v[a_], v[b_], v[c_]
        p = A + ij[:, :1] * (B - A) + ij[:, 1:] * (C - A)
        tris.append(loc + len(pts) * len(ij))
        pts.append(p)
    pts = np.concatenate(pts)
    tris = np.concatenate(tris)
    # merge the copies of edge and corner points (exact lattice, so rounding is safe)
    key = np.round(pts * (4 * nu), 6)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    pts = pts[first]
    tris = inv.reshape(-1)[tris]
    pts = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    return pts * radius, tris


def winding_number(verts, tris, x):
    """Generalised winding number of the closed surface at x (1 inside, 0 outside), by the
    Van Oosterom–Strackee solid angle of each triangle."""
    a = verts[tris[:, 0]] - x
    b = verts[tris[:, 1]] - x
    c = verts[tris[:, 2]] - x
    la, lb, lc = (np.linalg.norm(p, axis=1) for p in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
           + np.einsum("ij,ij->i", b, c) * la + np.einsum("ij,ij->i", c, a) * lb)
    return float(2.0 * np.arctan2(num, den).sum() / (4.0 * math.pi))


def distance_to_surface(verts, tris, x):
    """Smallest distance from x to the triangles (exact point–triangle distance)."""
    p = np.asarray(x, float)
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    # closest point on each triangle (Ericson, Real-Time Collision Detection, 5.1.5)
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        v = vb * denom
        w = vc * denom
        q = a + ab * v[:, None] + ac * w[:, None]
        # regions
        m = (d1 <= 0) & (d2 <= 0)
        q[m] = a[m]
        m = (d3 >= 0) & (d4 <= d3)
        q[m] = b[m]
        m = (d6 >= 0) & (d5 <= d6)
        q[m] = c[m]
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / (d1 - d3)
        q[m] = (a + ab * t[:, None])[m]
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / (d2 - d6)
        q[m] = (a + ac * t[:, None])[m]
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        q[m] = (b + (c - b) * t[:, None])[m]
    return float(np.linalg.norm(q - p, axis=1).min())


# ------------------------------------------------------------------------ directions


def grid_directions(step_deg):
    """pinna's lobes::AzElGrid::with_step_degrees cell centres, in its index order
    (row-major, row 0 southernmost): az = -180 + (col + ½)·step, el = -90 + (row + ½)·step."""
    n_az, n_el = 360.0 / step_deg, 180.0 / step_deg
    if not (step_deg > 0 and abs(n_az - round(n_az)) < 1e-9 and abs(n_el - round(n_el)) < 1e-9):
        die(f"--dir-step {step_deg}: expected a step that divides 180°")
    n_az, n_el = int(round(n_az)), int(round(n_el))
    d_az, d_el = 360.0 / n_az, 180.0 / n_el
    out = []
    for row in range(n_el):
        el = -90.0 + (row + 0.5) * d_el
        for col in range(n_az):
            out.append([-180.0 + (col + 0.5) * d_az, el])
    return out


def read_directions(path):
    try:
        with open(path) as f:
            d = json.load(f)
    except (OSError, ValueError) as e:
        die(f"{path}: {e}")
    if isinstance(d, dict):
        d = d.get("directions_deg")
    if not (isinstance(d, list) and d and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(q, (int, float)) for q in p)
            for p in d)):
        die(f"{path}: expected a JSON list of [azimuth_deg, elevation_deg] pairs "
            "(or an object with 'directions_deg')")
    return [[float(a), float(e)] for a, e in d]


def unit_vectors(dirs_deg):
    d = np.radians(np.asarray(dirs_deg, float))
    az, el = d[:, 0], d[:, 1]
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)


def gain_db(values):
    m = np.abs(values)
    return 20.0 * np.log10(np.maximum(m / m.max(), 1e-300))


def rms_db(reference, test, weights=None, floor_db=-20.0):
    """RMS dB difference of two patterns, each normalised to its own maximum, over the
    directions where the reference gain exceeds floor_db; weighted (cos elevation on an
    az/el map) when weights are given. With weights None it is acoustics::cases::rms_db_error."""
    r, t = gain_db(reference), gain_db(test)
    m = r > floor_db
    w = np.ones_like(r) if weights is None else np.asarray(weights, float)
    return float(np.sqrt(np.sum(w[m] * (r[m] - t[m]) ** 2) / np.sum(w[m])))


# ----------------------------------------------------------------------- quadrature

# Strang–Fix / Dunavant degree-4, 6 points on the reference triangle (barycentric a, b).
_Q6 = np.array([
    [0.445948490915965, 0.445948490915965, 0.223381589678011],
    [0.445948490915965, 0.108103018168070, 0.223381589678011],
    [0.108103018168070, 0.445948490915965, 0.223381589678011],
    [0.091576213509771, 0.091576213509771, 0.109951743655322],
    [0.091576213509771, 0.816847572980459, 0.109951743655322],
    [0.816847572980459, 0.091576213509771, 0.109951743655322],
])  # weights sum to 1 (times the triangle's area)


def _subdivided_rule(levels):
    """The 6-point rule on each of the 4^levels congruent subtriangles of the reference
    triangle: barycentric (s, t) of the points and weights summing to 1."""
    tri = [np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])]
    for _ in range(levels):
        new = []
        for p in tri:
            m01, m12, m20 = (p[0] + p[1]) / 2, (p[1] + p[2]) / 2, (p[2] + p[0]) / 2
            new += [np.array([p[0], m01, m20]), np.array([m01, p[1], m12]),
                    np.array([m20, m12, p[2]]), np.array([m01, m12, m20])]
        tri = new
    pts, wts = [], []
    for p in tri:
        for a, b, w in _Q6:
            pts.append(p[0] + a * (p[1] - p[0]) + b * (p[2] - p[0]))
            wts.append(w / len(tri))
    return np.array(pts), np.array(wts)


def triangle_geometry(verts, tris):
    v0, v1, v2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    cr = np.cross(v1 - v0, v2 - v0)
    area2 = np.linalg.norm(cr, axis=1)
    return v0, v1, v2, cr / area2[:, None], 0.5 * area2


def incident(k, x0, y, n):
    """u_inc = G(y, x0) and ∂_n u_inc at points y with normals n."""
    d = y - x0
    r = np.linalg.norm(d, axis=-1)
    g = np.exp(1j * k * r) / (4 * np.pi * r)
    dg = g * (1j * k - 1.0 / r) / r  # dG/dr
    return g, dg * np.einsum("...j,...j->...", d, n)


def rhs_projections(verts, tris, k, x0, beta, near_factor=4.0, near_levels=4):
    """b_i = ∫ (u_inc + β ∂_n u_inc) φ_i ds for the P1 hat functions φ_i. Triangles whose
    centroid lies within near_factor·diameter of x0 use the 6-point rule on 4^near_levels
    subtriangles (the data peak like 1/r² there), the rest the plain 6-point rule."""
    v0, v1, v2, nrm, area = triangle_geometry(verts, tris)
    cen = (v0 + v1 + v2) / 3
    diam = np.max(np.stack([np.linalg.norm(v1 - v0, axis=1), np.linalg.norm(v2 - v1, axis=1),
                            np.linalg.norm(v0 - v2, axis=1)]), axis=0)
    near = np.linalg.norm(cen - x0, axis=1) < near_factor * diam
    b = np.zeros(len(verts), complex)
    for sel, (st, w) in ((~near, (_Q6[:, :2], _Q6[:, 2])), (near, _subdivided_rule(near_levels))):
        idx = np.nonzero(sel)[0]
        for chunk in np.array_split(idx, max(1, len(idx) * len(w) // 2_000_000 + 1)):
            if len(chunk) == 0:
                continue
            s, t = st[:, 0], st[:, 1]
            y = (v0[chunk, None, :] * (1 - s - t)[None, :, None] + v1[chunk, None, :] * s[None, :, None]
                 + v2[chunk, None, :] * t[None, :, None])
            g, dg = incident(k, x0, y, nrm[chunk, None, :])
            f = (g + beta * dg) * w[None, :] * area[chunk, None]
            for j, phi in enumerate((1 - s - t, s, t)):
                np.add.at(b, tris[chunk, j], f @ phi)
    return b, int(near.sum())


def far_field(verts, tris, u, k, x0, xhat, chunk_dirs=64):
    """u∞(x̂) of u = u_inc + D u for P1 coefficients u (6-point rule per triangle)."""
    v0, v1, v2, nrm, area = triangle_geometry(verts, tris)
    s, t, w = _Q6[:, 0], _Q6[:, 1], _Q6[:, 2]
    y = (v0[:, None, :] * (1 - s - t)[None, :, None] + v1[:, None, :] * s[None, :, None]
         + v2[:, None, :] * t[None, :, None]).reshape(-1, 3)
    uq = (u[tris[:, 0], None] * (1 - s - t)[None, :] + u[tris[:, 1], None] * s[None, :]
          + u[tris[:, 2], None] * t[None, :])
    wq = (uq * w[None, :] * area[:, None]).reshape(-1)
    nq = np.repeat(nrm, len(w), axis=0)
    out = np.empty(len(xhat), complex)
    for i in range(0, len(xhat), chunk_dirs):
        xd = xhat[i:i + chunk_dirs]
        ph = np.exp(-1j * k * (xd @ y.T))
        out[i:i + chunk_dirs] = (-1j * k * (xd @ nq.T) * ph) @ wq / (4 * np.pi)
    return out + np.exp(-1j * k * (xhat @ x0)) / (4 * np.pi)


# -------------------------------------------------------------------------- solver


def mass_matrix(verts, tris):
    """Dense P1 mass matrix on flat triangles, vertex order."""
    _, _, _, _, area = triangle_geometry(verts, tris)
    m = np.zeros((len(verts), len(verts)))
    loc = np.array([[2.0, 1, 1], [1, 2, 1], [1, 1, 2]]) / 12.0
    for i in range(3):
        for j in range(3):
            np.add.at(m, (tris[:, i], tris[:, j]), area * loc[i, j])
    return m


def import_bempp():
    """bempp-cl's API module, or a clear exit (code 3) naming the install script."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "2")
    # pocl 3.0's kernel cache returns programs without their kernel on a second run
    # (bempp-cl's OpenCL assembly then fails); read when OpenCL starts, so set it first.
    os.environ.setdefault("POCL_KERNEL_CACHE", "0")
    try:
        import bempp_cl.api as bempp  # bempp-cl >= 0.4 (module bempp_cl)
    except ImportError:
        try:
            import bempp.api as bempp  # older bempp-cl
        except ImportError as e:
            print(f"error: bempp-cl does not import ({e}); run bash validation/peers/bempp/setup.sh",
                  file=sys.stderr)
            sys.exit(3)
    return bempp


def solve(verts, tris, k, x0, **kw):
    """Solves the sound-hard problem for one source; returns (P1 coefficients of the total
    u on Γ in vertex order, info)."""
    return solve_many(verts, tris, k, [x0], **kw)[0]


def solve_many(verts, tris, k, sources, coupling="bm", tol=1e-8, quad_regular=None,
               quad_singular=None, log=None, device="numba"):
    """As solve for several sources: one assembly, one GMRES per source. `device` is
    bempp-cl's device interface for the dense assembly: "numba" or "opencl" (the same
    quadrature, other kernels; on a CPU OpenCL such as pocl ≈ 1.6× faster here)."""
    bempp = import_bempp()
    if device == "opencl":
        # pocl 3.0 (pocl-binary-distribution) cannot compile bempp-cl's 8-wide double
        # kernels on some CPUs ("LLVM ERROR: Cannot select fsqrt", AMD EPYC here); 4-wide
        # vectors (and no kernel cache, import_bempp) give the numba backend's matrices
        # to 1e-15.
        bempp.VECTORIZATION_MODE = os.environ.get("BEMPP_VECTORIZATION", "vec4")
    if quad_regular:
        bempp.GLOBAL_PARAMETERS.quadrature.regular = quad_regular
    if quad_singular:
        bempp.GLOBAL_PARAMETERS.quadrature.singular = quad_singular
    from scipy.sparse.linalg import gmres, LinearOperator

    t0 = time.time()
    grid = bempp.Grid(np.ascontiguousarray(verts.T), np.ascontiguousarray(tris.T.astype(np.uint32)))
    space = bempp.function_space(grid, "P", 1)
    if space.global_dof_count != len(verts):
        die(f"P1 space has {space.global_dof_count} dofs for {len(verts)} vertices "
            "(unreferenced vertices?)")
    # P1 dof of each vertex (bempp-cl numbers the dofs through its element table)
    l2g = np.asarray(space.local2global).reshape(tris.shape)
    dof_of_vertex = np.full(len(verts), -1)
    dof_of_vertex[tris.reshape(-1)] = l2g.reshape(-1)
    if (dof_of_vertex < 0).any() or len(np.unique(dof_of_vertex)) != len(verts):
        die("P1 dofs do not map one-to-one onto the mesh vertices")
    hl = bempp.operators.boundary.helmholtz
    A = hl.double_layer(space, space, space, k, device_interface=device).weak_form().to_dense()
    A *= -1.0
    # P1 mass matrix ∫ φ_i φ_j ds (exact: area/12 · [[2,1,1],[1,2,1],[1,1,2]] per triangle),
    # computed here instead of bempp's sparse identity, which costs ≈ 7 s of numba JIT
    mv = mass_matrix(verts, tris)
    vertex_of_dof = np.empty(len(verts), int)
    vertex_of_dof[dof_of_vertex] = np.arange(len(verts))
    A += 0.5 * mv[np.ix_(vertex_of_dof, vertex_of_dof)]
    del mv
    if log:
        log(f"double layer assembled, {time.time() - t0:.1f} s")
    if coupling == "bm":
        beta = 1j / k
        W = hl.hypersingular(space, space, space, k, device_interface=device).weak_form().to_dense()
        W *= beta
        A += W
        del W
    elif coupling == "none":  # plain direct equation (resonant; for checks only)
        beta = 0.0
    else:
        die(f"--coupling {coupling}: expected bm or none")
    t_a = time.time()
    if log:
        log(f"system assembled ({len(verts)} unknowns), {t_a - t0:.1f} s")
    # Jacobi (diagonal) preconditioner; GMRES restarted at 200
    dinv = 1.0 / np.diag(A)
    pre = LinearOperator(A.shape, matvec=lambda x: dinv * x, dtype=complex)
    results = []
    for x0 in sources:
        ts = time.time()
        bv, n_near = rhs_projections(verts, tris, k, np.asarray(x0, float), beta)
        b = np.zeros(len(verts), complex)
        b[dof_of_vertex] = bv
        its = [0]

        def cb(_):
            its[0] += 1

        x, info = gmres(A, b, rtol=tol, atol=0.0, restart=200, maxiter=20, M=pre, callback=cb,
                        callback_type="pr_norm")
        res = float(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
        if info != 0:
            print(f"warning: GMRES did not reach {tol} (info {info}, residual {res:.2e})",
                  file=sys.stderr)
        results.append((x[dof_of_vertex], {  # back to vertex order
            "coupling": "burton-miller i/k" if coupling == "bm" else "none (1/2 - K only)",
            "unknowns": int(len(verts)),
            "gmres_iterations": int(its[0]),
            "gmres_residual": res,
            "gmres_tol": tol,
            "gmres_info": int(info),
            "assembly_s": t_a - t0,
            "gmres_s": time.time() - ts,
            "solve_s": t_a - t0 + time.time() - ts,
            "rhs_near_triangles": n_near,
            "quadrature_regular": int(bempp.GLOBAL_PARAMETERS.quadrature.regular),
            "quadrature_singular": int(bempp.GLOBAL_PARAMETERS.quadrature.singular),
            "bempp_cl_version": getattr(bempp, "__version__", "?"),
        }))
    return results


def write_json(path, obj):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f)
        f.write("\n")
    os.replace(tmp, path)
