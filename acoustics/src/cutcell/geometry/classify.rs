//! The level set of one candidate cell on its s³ sub-cubes, the pieces of its air and
//! their moments, and the candidate cells themselves (those within a band of the surface).
//!
//! Each cell of the grid is air (no sub-node inside), solid (every sub-node inside) or
//! cut. A cut cell's air part {φ_h > 0} (φ_h the piecewise-linear level set on the Kuhn
//! tetrahedra of its s³ sub-cubes) falls into *pieces*: the connected components of its
//! positive sub-nodes joined by tetrahedron edges (on each tetrahedron {φ_h > 0} is
//! convex and holds its positive vertices, so these are exactly the components of the air
//! part). Each piece keeps its 27 moments ([`super::super::quadrature`]).
//!
//! # Small pieces
//! A piece may hold almost no air; its unknowns then have almost no stiffness. Each
//! piece is extended into the solid of its cell with the weight α (finite cell method,
//! Parvizian, Düster & Rank 2007): its moments are those of the air plus α times those of
//! the cell's solid part. The fictitious medium has the same wavenumber and 1/α times
//! the impedance, a nearly rigid wall; α = 10⁻³ by default.

use rayon::prelude::*;

use super::super::levelset::{point_triangle_dist2, XCrossings};
use super::super::quadrature::{add_box_moments, add_clipped_tet_moments, Moments, KUHN, MOMENTS};
use super::union_find::UnionFind;
use super::SOLID;
use crate::grid::Grid;

/// What one cell is, before node copies are known.
pub(super) enum CellKind {
    Air,
    Solid,
    Cut {
        labels: Vec<u8>,
        phi: Vec<f64>,
        pieces: Vec<(Moments, f64, [f64; 3])>,
    },
}

/// Cells within `band` of some triangle (distance from the cell box), with those triangles.
pub(super) fn near_cells(
    grid: &Grid,
    triangles: &[[[f64; 3]; 3]],
    band: f64,
) -> Vec<(usize, Vec<u32>)> {
    let n = grid.n;
    let h = grid.h;
    let reach = band + 0.5 * 3f64.sqrt() * h;
    let mut pairs: Vec<(usize, u32)> = triangles
        .par_iter()
        .enumerate()
        .fold(Vec::new, |mut acc, (ti, t)| {
            let r: [(usize, usize); 3] = std::array::from_fn(|a| {
                let lo = t.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - band;
                let hi = t.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + band;
                let i0 = ((lo - grid.origin[a]) / h).floor().max(0.0) as usize;
                let i1 = (((hi - grid.origin[a]) / h).floor() as usize).min(n[a] - 1);
                (i0, i1)
            });
            for k in r[2].0..=r[2].1 {
                for j in r[1].0..=r[1].1 {
                    for i in r[0].0..=r[0].1 {
                        let cc = grid.cell_centre(i, j, k);
                        if point_triangle_dist2(cc, t) <= reach * reach {
                            acc.push((i + n[0] * (j + n[1] * k), ti as u32));
                        }
                    }
                }
            }
            acc
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    pairs.par_sort_unstable();
    let mut out: Vec<(usize, Vec<u32>)> = Vec::new();
    for (c, t) in pairs {
        match out.last_mut() {
            Some((lc, v)) if *lc == c => v.push(t),
            _ => out.push((c, vec![t])),
        }
    }
    out
}

/// Squared distance, clamped to `band²`, from each sub-node of cell `idx` to the nearest
/// of the candidate triangles `tris` (sub-node (a, b, c) at index a + (s+1)(b + (s+1)c)).
/// Triangle by triangle over the sub-nodes of its bounding box grown by the band: a
/// triangle outside that box is farther than the band and cannot lower the clamped
/// minimum, so the result is that of the full search over all pairs, bit for bit (min
/// is exact and order-free), at the cost of the pairs within reach.
fn band_distances(
    grid: &Grid,
    triangles: &[[[f64; 3]; 3]],
    tris: &[u32],
    idx: [usize; 3],
    s: usize,
    band: f64,
) -> Vec<f64> {
    let s1 = s + 1;
    let delta = grid.h / s as f64;
    let mut d2 = vec![band * band; s1 * s1 * s1];
    // sub-node coordinates along each axis, as the full search computes them
    let coord: [Vec<f64>; 3] = std::array::from_fn(|a| {
        (0..s1)
            .map(|l| grid.origin[a] + delta * (s * idx[a] + l) as f64)
            .collect()
    });
    for &t in tris {
        let tri = &triangles[t as usize];
        // the sub-node range of each axis within [lo − band, hi + band]
        let range: [(usize, usize); 3] = std::array::from_fn(|a| {
            let lo = tri.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - band;
            let hi = tri.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + band;
            let c = &coord[a];
            (
                c.partition_point(|&x| x < lo),
                c.partition_point(|&x| x <= hi),
            )
        });
        for c in range[2].0..range[2].1 {
            for b in range[1].0..range[1].1 {
                for a in range[0].0..range[0].1 {
                    let p = [coord[0][a], coord[1][b], coord[2][c]];
                    let v = a + s1 * (b + s1 * c);
                    d2[v] = d2[v].min(point_triangle_dist2(p, tri));
                }
            }
        }
    }
    d2
}

/// Level set on a candidate cell's sub-nodes, its pieces and their moments.
#[allow(clippy::too_many_arguments)]
pub(super) fn classify(
    grid: &Grid,
    crossings: &XCrossings,
    triangles: &[[[f64; 3]; 3]],
    tris: &[u32],
    idx: [usize; 3],
    s: usize,
    band: f64,
    alpha: f64,
) -> CellKind {
    let s1 = s + 1;
    let delta = grid.h / s as f64;
    // signs first (parity, cheap): a cell on one side needs no distances
    let mut inside = vec![false; s1 * s1 * s1];
    for c in 0..s1 {
        for b in 0..s1 {
            for a in 0..s1 {
                inside[a + s1 * (b + s1 * c)] =
                    crossings.inside(s * idx[0] + a, s * idx[1] + b, s * idx[2] + c);
            }
        }
    }
    let n_in = inside.iter().filter(|&&v| v).count();
    if n_in == 0 {
        return CellKind::Air;
    }
    if n_in == inside.len() {
        return CellKind::Solid;
    }
    let phi = band_distances(grid, triangles, tris, idx, s, band)
        .into_iter()
        .zip(&inside)
        .map(|(d2, &inside)| {
            let d = d2.sqrt().max(1e-12 * delta);
            if inside {
                -d
            } else {
                d
            }
        })
        .collect::<Vec<f64>>();
    // components of the positive sub-nodes along Kuhn tetrahedron edges
    let sub = |a: usize, b: usize, c: usize| a + s1 * (b + s1 * c);
    let mut uf = UnionFind::new(phi.len());
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v: [usize; 8] =
                    std::array::from_fn(|d| sub(a + (d & 1), b + ((d >> 1) & 1), c + (d >> 2)));
                for tet in KUHN {
                    for e0 in 0..4 {
                        for e1 in e0 + 1..4 {
                            let (p, q) = (v[tet[e0]], v[tet[e1]]);
                            if phi[p] > 0.0 && phi[q] > 0.0 {
                                uf.union(p, q);
                            }
                        }
                    }
                }
            }
        }
    }
    let mut labels = vec![SOLID; phi.len()];
    let mut roots: Vec<usize> = Vec::new();
    for v in 0..phi.len() {
        if phi[v] > 0.0 {
            let r = uf.find(v);
            let l = match roots.iter().position(|&x| x == r) {
                Some(l) => l,
                None => {
                    roots.push(r);
                    roots.len() - 1
                }
            };
            labels[v] = l.min(254) as u8;
        }
    }
    let mut moments = vec![[0.0; MOMENTS]; roots.len()];
    let inv = 1.0 / s as f64;
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v: [usize; 8] =
                    std::array::from_fn(|d| sub(a + (d & 1), b + ((d >> 1) & 1), c + (d >> 2)));
                let f: [f64; 8] = v.map(|q| phi[q]);
                let lo = [a as f64 * inv, b as f64 * inv, c as f64 * inv];
                if f.iter().all(|&x| x > 0.0) {
                    add_box_moments(&mut moments[labels[v[0]] as usize], lo, inv);
                    continue;
                }
                if f.iter().all(|&x| x <= 0.0) {
                    continue;
                }
                let corner = |d: usize| {
                    [
                        lo[0] + inv * (d & 1) as f64,
                        lo[1] + inv * ((d >> 1) & 1) as f64,
                        lo[2] + inv * (d >> 2) as f64,
                    ]
                };
                for tet in KUHN {
                    let Some(&pv) = tet.iter().find(|&&d| f[d] > 0.0) else {
                        continue;
                    };
                    let piece = labels[v[pv]] as usize;
                    add_clipped_tet_moments(
                        &mut moments[piece],
                        tet.map(corner),
                        tet.map(|d| f[d]),
                    );
                }
            }
        }
    }
    // fictitious extension: + α × the cell's solid moments
    let mut solid = [0.0; MOMENTS];
    add_box_moments(&mut solid, [0.0; 3], 1.0);
    for m in &moments {
        for i in 0..MOMENTS {
            solid[i] -= m[i];
        }
    }
    // a representative air point of each piece: its positive sub-node nearest the centroid
    let reps: Vec<[f64; 3]> = moments
        .iter()
        .enumerate()
        .map(|(piece, m)| {
            let cen = [m[1] / m[0], m[3] / m[0], m[9] / m[0]];
            let mut best = (f64::INFINITY, [0.5; 3]);
            for v in 0..phi.len() {
                if labels[v] as usize != piece {
                    continue;
                }
                let q = [
                    (v % s1) as f64 * inv,
                    ((v / s1) % s1) as f64 * inv,
                    (v / (s1 * s1)) as f64 * inv,
                ];
                let d = (0..3).map(|a| (q[a] - cen[a]).powi(2)).sum::<f64>();
                if d < best.0 {
                    best = (d, q);
                }
            }
            best.1
        })
        .collect();
    let pieces = moments
        .into_iter()
        .zip(reps)
        .map(|(mut m, r)| {
            let vol = m[0];
            for i in 0..MOMENTS {
                m[i] += alpha * solid[i];
            }
            (m, vol, r)
        })
        .collect();
    CellKind::Cut {
        labels,
        phi,
        pieces,
    }
}
