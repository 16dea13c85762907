//! Iso-surface of a labelled volume by marching tetrahedra (the simplicial variant of
//! marching cubes).
//!
//! **Field.** `f = G_σ * χ`, the indicator `χ` of solid voxels (tissue or landmark,
//! value 1 at the voxel centre, 0 in air; the volume is padded with air so the surface
//! is closed), optionally smoothed by a separable Gaussian of standard deviation σ
//! voxels (default σ = 1; σ = 0 keeps the binary field). The surface is `f = ½`, with
//! grid points at voxel centres.
//!
//! **Why smoothing.** On the binary field every vertex sits half-way between a solid
//! and an air voxel centre: the surface is a "terraced" staircase whose normals vary by
//! 45° from vertex to vertex, and any curvature estimate on it is dominated by the
//! voxel scale (issue 4 quotes 29/17/13 % per-vertex RMS error for a ball fit on raw
//! voxel spheres at R/h = 10/20/40, 9/5/4 % after a 1-voxel Gaussian). σ = 1 voxel
//! moves the surface of a sphere of radius R inwards by about σ²h/R (1 % of R at
//! R = 10 h): small next to the staircase error. Thin walls survive: a wall of w voxels
//! keeps a peak `erf(w/(2√2 σ))`, above ½ for w ≥ 1.4 σ.
//!
//! **Tetrahedra.** Every grid cube is split into the 6 tetrahedra of the Kuhn
//! (Freudenthal) triangulation, `(000, e_p, e_p + e_q, 111)` for the 6 axis orders
//! `(p, q, r)`; neighbouring cubes split their shared face along the same diagonal, so
//! the surface is closed and has no ambiguous cases (the 256-case table of marching
//! cubes resolves face ambiguities by convention; the tetrahedral split has none). A
//! tetrahedron with one (or three) vertices inside gives one triangle, with two inside a
//! quad split into two triangles. Vertices are placed on the grid edges by linear
//! interpolation of `f` and shared between neighbouring tetrahedra; triangles are
//! oriented with the normal from inside (f > ½) to outside.

use super::TriSurface;
use crate::error::{DeformError, Result};
use crate::volume::Volume;
use nalgebra::Vector3;
use pinna_util::kuhn::KUHN;
use std::collections::HashMap;

/// Parameters of [`marching_surface`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarchingParams {
    /// Gaussian smoothing of the indicator, in voxels (0: none). Default 1.
    pub smoothing_sigma_voxels: f64,
    /// Move each vertex onto the exact iso-surface of the continuous smoothed field
    /// (see [`refine_to_isosurface`]); only with σ > 0. Default true.
    pub refine: bool,
    /// Taubin λ|μ smoothing passes on the extracted mesh (0: none). Default 0.
    pub taubin_iterations: usize,
    /// Undo the first-order displacement of the smoothed level set (see
    /// [`refine_to_isosurface`]); only with `refine`. Default false.
    pub blur_correction: bool,
}

impl Default for MarchingParams {
    fn default() -> Self {
        MarchingParams {
            smoothing_sigma_voxels: 1.0,
            refine: true,
            taubin_iterations: 0,
            blur_correction: false,
        }
    }
}

/// Newton projection of the vertices onto `f(p) = ½` of the *continuous* field
/// `f(p) = Σ_v χ_v Π_d g(p_d − c_{v,d})`, the Gaussian blur of the solid voxel centres
/// (`g` the 1-D Gaussian of σ voxels normalised to unit sum over the integer shifts, so
/// `f` equals the grid field at voxel centres). Linear interpolation along the edges of
/// the tetrahedra misplaces vertices by up to ~(edge length)²·|f''|/(8|f'|), which for
/// the body diagonals (√3 h) and a step blurred by σ = h is a noticeable fraction of a
/// voxel (measured: radial s.d. 0.064 h on a ball of R = 10 h); three steps
/// `p ← p − (f − ½) ∇f / |∇f|²` put them on the smooth iso-surface. A step longer
/// than one voxel or a vanishing gradient leaves the vertex where it was.
///
/// **Blur correction** (`correct`). Blurring the indicator of a smooth body Ω by a
/// Gaussian of variance s² = (σh)² per axis moves its ½ level set along the normal by
/// `−(s²/2)(κ₁ + κ₂) + O(s⁴κ³)` (κ positive on convex parts: a ball of radius R
/// shrinks to R − s²/R). With `correct`, each vertex is then moved back out by
/// `(s²/2)(κ₁ + κ₂)` along the outward normal, the curvature sum taken from the
/// smoothed field itself, `κ₁ + κ₂ = −(tr ∇²f − n̂ᵀ∇²f n̂)/|∇f|` with `n̂ = ∇f/|∇f|`
/// (exact analytic derivatives of the Gaussian sum): the relative error left on the
/// radius of a ball is O((s/R)⁴).
pub fn refine_to_isosurface(surf: &mut TriSurface, volume: &Volume, sigma: f64) {
    refine_impl(surf, volume, sigma, false)
}

/// [`refine_to_isosurface`] followed by the blur correction.
pub fn refine_to_isosurface_corrected(surf: &mut TriSurface, volume: &Volume, sigma: f64) {
    refine_impl(surf, volume, sigma, true)
}

fn refine_impl(surf: &mut TriSurface, volume: &Volume, sigma: f64, correct: bool) {
    use rayon::prelude::*;
    let radius = kernel_radius(sigma) as isize;
    let h = volume.voxel_size_m;
    let o = volume.origin_m;
    let dims = volume.dims.map(|d| d as isize);
    let norm1: f64 = (-radius..=radius)
        .map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp())
        .sum();
    let eval = |p: [f64; 3]| -> (f64, [f64; 3], [[f64; 3]; 3]) {
        // Voxel-index coordinates of p relative to voxel centres.
        let g: [f64; 3] = std::array::from_fn(|d| (p[d] - o[d]) / h - 0.5);
        let c: [isize; 3] = g.map(|x| x.round() as isize);
        let n = (2 * radius + 1) as usize;
        let mut w = [[0.0f64; 64]; 3];
        let mut dw = [[0.0f64; 64]; 3];
        let mut ddw = [[0.0f64; 64]; 3];
        for d in 0..3 {
            for t in 0..n {
                let k = c[d] - radius + t as isize;
                let x = g[d] - k as f64;
                let e = (-0.5 * (x / sigma).powi(2)).exp() / norm1;
                w[d][t] = e;
                dw[d][t] = -x / (sigma * sigma) * e;
                ddw[d][t] = (x * x / (sigma * sigma) - 1.0) / (sigma * sigma) * e;
            }
        }
        let (mut f, mut gr, mut hs) = (0.0, [0.0; 3], [[0.0f64; 3]; 3]);
        for tk in 0..n {
            let k = c[2] - radius + tk as isize;
            if k < 0 || k >= dims[2] {
                continue;
            }
            for tj in 0..n {
                let j = c[1] - radius + tj as isize;
                if j < 0 || j >= dims[1] {
                    continue;
                }
                for ti in 0..n {
                    let i = c[0] - radius + ti as isize;
                    if i < 0 || i >= dims[0] {
                        continue;
                    }
                    if !Volume::is_solid_label(volume.label(i as usize, j as usize, k as usize)) {
                        continue;
                    }
                    f += w[0][ti] * w[1][tj] * w[2][tk];
                    gr[0] += dw[0][ti] * w[1][tj] * w[2][tk];
                    gr[1] += w[0][ti] * dw[1][tj] * w[2][tk];
                    gr[2] += w[0][ti] * w[1][tj] * dw[2][tk];
                    if correct {
                        let (wi, wj, wk) = (w[0][ti], w[1][tj], w[2][tk]);
                        let (di, dj, dk) = (dw[0][ti], dw[1][tj], dw[2][tk]);
                        hs[0][0] += ddw[0][ti] * wj * wk;
                        hs[1][1] += wi * ddw[1][tj] * wk;
                        hs[2][2] += wi * wj * ddw[2][tk];
                        hs[0][1] += di * dj * wk;
                        hs[0][2] += di * wj * dk;
                        hs[1][2] += wi * dj * dk;
                    }
                }
            }
        }
        hs[1][0] = hs[0][1];
        hs[2][0] = hs[0][2];
        hs[2][1] = hs[1][2];
        (f, gr.map(|v| v / h), hs.map(|r| r.map(|v| v / (h * h))))
    };
    if 2 * radius + 1 > 64 {
        return;
    }
    surf.vertices.par_iter_mut().for_each(|v| {
        let start = *v;
        let mut p = start;
        for _ in 0..3 {
            let (f, g, _) = eval(p);
            let g2 = Vector3::from(g).norm_squared();
            if !(g2 > 0.0) {
                return;
            }
            let s = (f - 0.5) / g2;
            // A step longer than a voxel (a nearly flat field, as far from thin walls
            // at small σ) would leave the kernel's reach: keep the vertex.
            if !(s.abs() * g2.sqrt() <= h) {
                return;
            }
            p = [p[0] - s * g[0], p[1] - s * g[1], p[2] - s * g[2]];
        }
        let mut cap = h;
        if correct {
            let (_, g, hs) = eval(p);
            let gl = Vector3::from(g).norm();
            if !(gl > 0.0) {
                return;
            }
            let nh = g.map(|x| x / gl);
            let tr = hs[0][0] + hs[1][1] + hs[2][2];
            let nhn: f64 = (0..3)
                .map(|a| (0..3).map(|b| nh[a] * hs[a][b] * nh[b]).sum::<f64>())
                .sum();
            let ksum = -(tr - nhn) / gl;
            // Outward normal −n̂ (f falls outwards); move out by s²κ/2.
            let step = 0.5 * (sigma * h).powi(2) * ksum;
            p = [
                p[0] - step * nh[0],
                p[1] - step * nh[1],
                p[2] - step * nh[2],
            ];
            cap += step.abs();
        }
        if (Vector3::from(p) - Vector3::from(start)).norm() <= cap {
            *v = p;
        }
    });
}

/// Taubin's non-shrinking mesh smoothing: alternate umbrella steps
/// `p ← p + λ (mean(neighbours) − p)` with λ = 0.5 and μ = −0.53.
pub fn taubin_smooth(surf: &mut TriSurface, iterations: usize) {
    let nb = surf.vertex_neighbours();
    let mut next = surf.vertices.clone();
    for it in 0..2 * iterations {
        let f = if it % 2 == 0 { 0.5 } else { -0.53 };
        for (v, out) in next.iter_mut().enumerate() {
            let p = surf.vertices[v];
            if nb[v].is_empty() {
                *out = p;
                continue;
            }
            let mut m = [0.0; 3];
            for &j in &nb[v] {
                for d in 0..3 {
                    m[d] += surf.vertices[j][d] / nb[v].len() as f64;
                }
            }
            *out = [
                p[0] + f * (m[0] - p[0]),
                p[1] + f * (m[1] - p[1]),
                p[2] + f * (m[2] - p[2]),
            ];
        }
        std::mem::swap(&mut surf.vertices, &mut next);
    }
}

/// Support of the truncated Gaussian kernel, voxels: `⌈4σ⌉` (the truncated tail is
/// below 3.4e-4 of the peak, so the continuous field of [`refine_to_isosurface`] has no
/// visible jumps where a voxel enters its support).
fn kernel_radius(sigma: f64) -> usize {
    if sigma > 0.0 {
        (4.0 * sigma).ceil() as usize
    } else {
        0
    }
}

/// The smoothed indicator on the padded grid of voxel centres: returns the field,
/// its dims and the padding.
fn field(volume: &Volume, sigma: f64) -> (Vec<f32>, [usize; 3], usize) {
    let radius = kernel_radius(sigma);
    let pad = radius + 1;
    let [nx, ny, nz] = volume.dims;
    let d = [nx + 2 * pad, ny + 2 * pad, nz + 2 * pad];
    let idx = |i: usize, j: usize, k: usize| i + d[0] * (j + d[1] * k);
    let mut f = vec![0f32; d[0] * d[1] * d[2]];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if Volume::is_solid_label(volume.label(i, j, k)) {
                    f[idx(i + pad, j + pad, k + pad)] = 1.0;
                }
            }
        }
    }
    if radius == 0 {
        return (f, d, pad);
    }
    let w: Vec<f32> = {
        let raw: Vec<f64> = (0..=2 * radius)
            .map(|t| {
                let x = t as f64 - radius as f64;
                (-0.5 * x * x / (sigma * sigma)).exp()
            })
            .collect();
        let s: f64 = raw.iter().sum();
        raw.iter().map(|v| (v / s) as f32).collect()
    };
    let stride = [1, d[0], d[0] * d[1]];
    let mut tmp = vec![0f32; f.len()];
    for axis in 0..3 {
        let n = d[axis];
        let st = stride[axis];
        tmp.iter_mut().for_each(|v| *v = 0.0);
        for (p, out) in tmp.iter_mut().enumerate() {
            let c = (p / st) % n;
            let mut acc = 0f32;
            for (t, wt) in w.iter().enumerate() {
                let q = c as isize + t as isize - radius as isize;
                if q >= 0 && (q as usize) < n {
                    acc += wt * f[p - c * st + q as usize * st];
                }
            }
            *out = acc;
        }
        std::mem::swap(&mut f, &mut tmp);
    }
    (f, d, pad)
}

/// The iso-surface `f = ½` of the solid voxels of `volume` (see the module doc).
pub fn marching_surface(volume: &Volume, params: &MarchingParams) -> Result<TriSurface> {
    let sigma = params.smoothing_sigma_voxels;
    if !(sigma.is_finite() && (0.0..=10.0).contains(&sigma)) {
        return Err(DeformError::OutOfRange {
            what: "marching surface: smoothing σ (voxels)",
            value: sigma,
            expected: "0 ≤ σ ≤ 10",
        });
    }
    let (f, d, pad) = field(volume, sigma);
    let h = volume.voxel_size_m;
    let o = volume.origin_m;
    let gidx = |i: usize, j: usize, k: usize| i + d[0] * (j + d[1] * k);
    let pos = |g: usize| -> [f64; 3] {
        let (i, j, k) = (g % d[0], (g / d[0]) % d[1], g / (d[0] * d[1]));
        [
            o[0] + (i as f64 - pad as f64 + 0.5) * h,
            o[1] + (j as f64 - pad as f64 + 0.5) * h,
            o[2] + (k as f64 - pad as f64 + 0.5) * h,
        ]
    };
    let mut surf = TriSurface::default();
    let mut edge_vertex: HashMap<(usize, usize), usize> = HashMap::new();
    let mut vertex_on = |a: usize, b: usize, surf: &mut TriSurface| -> usize {
        let key = if a < b { (a, b) } else { (b, a) };
        *edge_vertex.entry(key).or_insert_with(|| {
            let (fa, fb) = (f[key.0] as f64, f[key.1] as f64);
            let t = ((0.5 - fa) / (fb - fa)).clamp(0.0, 1.0);
            let (pa, pb) = (pos(key.0), pos(key.1));
            surf.vertices.push([
                pa[0] + t * (pb[0] - pa[0]),
                pa[1] + t * (pb[1] - pa[1]),
                pa[2] + t * (pb[2] - pa[2]),
            ]);
            surf.vertices.len() - 1
        })
    };
    for k in 0..d[2] - 1 {
        for j in 0..d[1] - 1 {
            for i in 0..d[0] - 1 {
                let corner: [usize; 8] = std::array::from_fn(|c| {
                    gidx(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1))
                });
                let inside: [bool; 8] = corner.map(|g| f[g] > 0.5);
                if inside.iter().all(|&b| b) || inside.iter().all(|&b| !b) {
                    continue;
                }
                for tet in &KUHN {
                    let g = tet.map(|c| corner[c]);
                    let ins: Vec<usize> = (0..4).filter(|&a| inside[tet[a]]).collect();
                    let outs: Vec<usize> = (0..4).filter(|&a| !inside[tet[a]]).collect();
                    let polygon: Vec<usize> = match ins.len() {
                        1 => outs
                            .iter()
                            .map(|&b| vertex_on(g[ins[0]], g[b], &mut surf))
                            .collect(),
                        3 => ins
                            .iter()
                            .map(|&a| vertex_on(g[a], g[outs[0]], &mut surf))
                            .collect(),
                        2 => {
                            let (a, b, c, e) = (ins[0], ins[1], outs[0], outs[1]);
                            vec![
                                vertex_on(g[a], g[c], &mut surf),
                                vertex_on(g[a], g[e], &mut surf),
                                vertex_on(g[b], g[e], &mut surf),
                                vertex_on(g[b], g[c], &mut surf),
                            ]
                        }
                        _ => continue,
                    };
                    // Orientation: normal from the inside corners to the outside ones.
                    let centre = |set: &[usize]| {
                        let mut c = [0.0; 3];
                        for &a in set {
                            let p = pos(g[a]);
                            for x in 0..3 {
                                c[x] += p[x] / set.len() as f64;
                            }
                        }
                        c
                    };
                    let out_dir = Vector3::from(centre(&outs)) - Vector3::from(centre(&ins));
                    let mut tris = vec![[polygon[0], polygon[1], polygon[2]]];
                    if polygon.len() == 4 {
                        tris.push([polygon[0], polygon[2], polygon[3]]);
                    }
                    for mut t in tris {
                        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                            continue;
                        }
                        let [pa, pb, pc] = t.map(|v| Vector3::from(surf.vertices[v]));
                        if (pb - pa).cross(&(pc - pa)).dot(&out_dir) < 0.0 {
                            t.swap(1, 2);
                        }
                        surf.triangles.push(t);
                    }
                }
            }
        }
    }
    if surf.triangles.is_empty() {
        return Err(DeformError::Empty {
            what: "marching surface: the volume has no tissue boundary (empty volume?)",
        });
    }
    if sigma > 0.0 && params.refine {
        refine_impl(&mut surf, volume, sigma, params.blur_correction);
    }
    taubin_smooth(&mut surf, params.taubin_iterations);
    Ok(surf)
}
