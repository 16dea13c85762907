#!/usr/bin/env python3
"""Far-field pattern of a point monopole next to a rigid closed surface (bempp-cl BEM).

Exterior sound-hard problem for the closed triangle surface of an STL (binary or ASCII;
--scale converts its units to metres, 1e-3 for millimetres) and a unit point monopole at
--source (in the STL's units), e^{-iωt}, c = 343 m/s: u = G(·, x0) + u_s, ∂u/∂n = 0.
Burton–Miller (coupling i/k, hypersingular operator), P1 Galerkin, dense numba assembly;
see bemcore.py for the formulation. Output in pinna's normalisation
u(r x̂) ≈ u∞(x̂) e^{ikr}/r (the free monopole alone: e^{-ik x̂·x0}/(4π)).

Directions: --dirs FILE (JSON list of [azimuth_deg, elevation_deg], SOFA convention) or
--dir-step DEG (pinna's lobes::AzElGrid::with_step_degrees cell centres, same order).

Mesh: --decimate N first reduces the STL to about N triangles (fast-simplification,
quadric error metric), --max-edge L splits the edges longer than L (the slivers a decimation
leaves; same geometry), --refine R then splits every triangle into 4^R (flat midpoint
subdivision: same geometry, for the BEM's self-convergence).

Output JSON (--out; '{freq}' in the path is replaced by the frequency in Hz when several
--freq are given): frequency_hz, k, wavelength_m, source_m, directions_deg, re, im (u∞, the
total field), gain_db (normalised to its maximum), triangles, vertices, mesh_h_max_m,
mesh_h_mean_m, triangles_per_wavelength (λ / h_max), triangles_per_wavelength_mean,
source_distance_to_surface_m, source_winding_number (0 = in the air), solve_s,
gmres_iterations, gmres_residual, ... (see the keys).

    python3 validation/peers/bempp/farfield.py --stl shell.stl --scale 1e-3 \\
        --source 0,0,0 --freq 60000 80000 --dir-step 10 --out shell_{freq}.json
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bemcore  # noqa: E402


def decimate(verts, tris, target):
    try:
        import fast_simplification
    except ImportError:
        bemcore.die("--decimate needs the PyPI package fast-simplification "
                    "(bash validation/peers/bempp/setup.sh installs it)")
    ratio = 1.0 - target / len(tris)
    if ratio <= 0:
        return verts, tris
    v, f = fast_simplification.simplify(verts.astype(np.float64), tris.astype(np.int64),
                                        target_reduction=ratio)
    return np.asarray(v, float), np.asarray(f, int)


def remesh(verts, tris, target_len, iterations):
    """Isotropic explicit remeshing (MeshLab's filter through pymeshlab: split, collapse,
    flip, tangential smoothing, reprojection onto the input) to edges of about
    `target_len`, with the surface distance checked against target_len / 10, so the
    remeshed surface stays within that distance of the input. For surfaces whose triangles
    are far smaller than a BEM needs (a marching surface at the CT voxel)."""
    try:
        import pymeshlab
    except ImportError:
        bemcore.die("--remesh needs the PyPI package pymeshlab "
                    "(bash validation/peers/bempp/setup.sh --extras installs it)")
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=verts.astype(np.float64),
                               face_matrix=tris.astype(np.int32)))
    ms.meshing_isotropic_explicit_remeshing(
        iterations=iterations, targetlen=pymeshlab.PureValue(target_len), featuredeg=180.0,
        checksurfdist=True, maxsurfdist=pymeshlab.PureValue(target_len / 10.0))
    m = ms.current_mesh()
    ms.compute_selection_by_self_intersections_per_face()
    n_self = int(ms.current_mesh().selected_face_number())
    return np.asarray(m.vertex_matrix(), float), np.asarray(m.face_matrix(), int), n_self


def clean(verts, tris):
    """Drops unreferenced vertices and degenerate triangles."""
    ok = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    tris = tris[ok]
    used, inv = np.unique(tris.reshape(-1), return_inverse=True)
    return verts[used], inv.reshape(-1, 3)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stl", required=True)
    ap.add_argument("--scale", type=float, required=True, help="STL units to metres (1e-3 for mm)")
    ap.add_argument("--source", required=True, action="append",
                    help="X,Y,Z of the monopole, in the STL's units; repeat for several sources "
                         "(one assembly per frequency serves them all; '{src}' in --out is then "
                         "replaced by the source index 0, 1, ...)")
    ap.add_argument("--freq", type=float, nargs="+", required=True, help="Hz (40-80 kHz intended)")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--dirs", help="JSON file of [azimuth_deg, elevation_deg] pairs")
    g.add_argument("--dir-step", type=float, help="pinna az/el grid step, degrees")
    ap.add_argument("--decimate", type=int, default=None, help="reduce to about N triangles first")
    ap.add_argument("--max-edge", type=float, default=None,
                    help="after decimation, split edges longer than this (STL units) at their midpoints")
    ap.add_argument("--remesh", type=float, default=None,
                    help="isotropic remeshing to this edge length (STL units; pymeshlab) first")
    ap.add_argument("--remesh-iterations", type=int, default=10)
    ap.add_argument("--device", choices=["numba", "opencl"], default="numba",
                    help="bempp-cl assembly backend (opencl: pyopencl + a CPU OpenCL such as pocl)")
    ap.add_argument("--refine", type=int, default=0, help="midpoint subdivisions after decimation")
    ap.add_argument("--coupling", choices=["bm", "none"], default="bm")
    ap.add_argument("--tol", type=float, default=1e-8, help="GMRES relative residual")
    ap.add_argument("--quad-regular", type=int, default=None, help="bempp regular quadrature order (4)")
    ap.add_argument("--quad-singular", type=int, default=None, help="bempp singular quadrature order (4)")
    ap.add_argument("--save-mesh", default=None, help="write the mesh actually solved as binary STL (STL units)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    srcs = []
    for src in a.source:
        try:
            x = np.array([float(s) for s in src.split(",")])
            assert x.shape == (3,)
        except (ValueError, AssertionError):
            bemcore.die(f"--source {src!r}: expected X,Y,Z")
        srcs.append(x)
    if not a.scale > 0:
        bemcore.die(f"--scale {a.scale}: expected > 0")
    if len(a.freq) > 1 and "{freq}" not in a.out:
        bemcore.die("several --freq need '{freq}' in --out")
    if len(srcs) > 1 and "{src}" not in a.out:
        bemcore.die("several --source need '{src}' in --out")

    t0 = time.time()
    verts, tris = bemcore.read_stl(a.stl)
    n_in = len(tris)
    vol_in = bemcore.check_closed(verts, tris)["signed_volume"]
    n_self = None
    if a.decimate:
        verts, tris = decimate(verts, tris, a.decimate)
    if a.remesh:
        verts, tris, n_self = remesh(verts, tris, a.remesh, a.remesh_iterations)
        if n_self:
            print(f"warning: the remeshed surface has {n_self} self-intersecting triangles",
                  file=sys.stderr)
    verts, tris = clean(verts, tris)
    if a.max_edge:
        verts, tris = bemcore.split_long_edges(verts, tris, a.max_edge)
    for _ in range(a.refine):
        verts, tris = bemcore.refine_midpoint(verts, tris)
    if a.save_mesh:
        bemcore.write_stl(a.save_mesh, verts, tris)
    chk = bemcore.check_closed(verts, tris)
    if chk["edges_not_shared_by_two"]:
        print(f"warning: {chk['edges_not_shared_by_two']} edges not shared by exactly two "
              "triangles (the surface is not a closed 2-manifold; BEM assumes closed)", file=sys.stderr)
    if chk["signed_volume"] < 0:
        print("warning: signed volume < 0: triangles oriented inwards; flipping them all", file=sys.stderr)
        tris = tris[:, [0, 2, 1]]
        chk["signed_volume"] = -chk["signed_volume"]
    verts_m = verts * a.scale
    x0s = [x * a.scale for x in srcs]
    wns = [bemcore.winding_number(verts_m, tris, x0) for x0 in x0s]
    dists = [bemcore.distance_to_surface(verts_m, tris, x0) for x0 in x0s]
    for src, wn in zip(a.source, wns):
        if wn > 0.5:
            bemcore.die(f"--source {src}: inside the solid (winding number {wn:.3f}); it must be in the air")
    el = bemcore.edge_lengths(verts_m, tris)
    dirs = bemcore.read_directions(a.dirs) if a.dirs else bemcore.grid_directions(a.dir_step)
    xhat = bemcore.unit_vectors(dirs)
    t_mesh = time.time() - t0

    for f in a.freq:
        k = 2 * math.pi * f / bemcore.SPEED_OF_SOUND
        lam = bemcore.SPEED_OF_SOUND / f
        log = lambda m: print(f"[{f:.0f} Hz] {m}", file=sys.stderr, flush=True)
        log(f"{len(tris)} triangles, {len(verts)} unknowns, λ/h_max = {lam / el.max():.1f}, "
            f"sources {', '.join(f'{d * 1e3:.3f}' for d in dists)} mm from the surface")
        sols = bemcore.solve_many(verts_m, tris, k, x0s, coupling=a.coupling, tol=a.tol,
                                  quad_regular=a.quad_regular, quad_singular=a.quad_singular, log=log,
                                  device=a.device)
        for si, ((u, info), x0, wn, dist) in enumerate(zip(sols, x0s, wns, dists)):
            t1 = time.time()
            ff = bemcore.far_field(verts_m, tris, u, k, x0, xhat)
            t_ff = time.time() - t1
            out = {
                "frequency_hz": f, "k": k, "wavelength_m": lam, "speed_of_sound": bemcore.SPEED_OF_SOUND,
                "time_convention": "exp(-i omega t)",
                "normalisation": "u(r x) ~ u_inf(x) exp(ikr)/r; free monopole u_inf = exp(-ik x.x0)/(4 pi)",
                "stl": a.stl, "scale": a.scale, "stl_triangles": n_in, "decimate": a.decimate,
                "max_edge": a.max_edge, "remesh": a.remesh, "self_intersecting_triangles": n_self,
                "stl_signed_volume": vol_in, "device_interface": a.device,
                "refine": a.refine,
                "source_m": x0.tolist(), "source_distance_to_surface_m": dist,
                "source_winding_number": wn,
                "triangles": int(len(tris)), "vertices": int(len(verts)),
                "mesh_h_max_m": float(el.max()), "mesh_h_mean_m": float(el.mean()),
                "mesh_h_min_m": float(el.min()),
                "triangles_per_wavelength": float(lam / el.max()),
                "triangles_per_wavelength_mean": float(lam / el.mean()),
                "mesh_check": chk, "mesh_s": t_mesh,
                "directions_deg": dirs, "re": ff.real.tolist(), "im": ff.imag.tolist(),
                "gain_db": bemcore.gain_db(ff).tolist(), "abs_max": float(np.abs(ff).max()),
                "farfield_s": t_ff,
            }
            out.update(info)
            path = a.out.replace("{freq}", f"{f:.0f}").replace("{src}", str(si))
            bemcore.write_json(path, out)
            log(f"source {si}: assembly {info['assembly_s']:.1f} s, GMRES {info['gmres_iterations']} "
                f"iterations {info['gmres_s']:.1f} s, far field {t_ff:.1f} s -> {path}")


if __name__ == "__main__":
    main()
