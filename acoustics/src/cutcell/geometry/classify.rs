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
use super::super::quadrature::{
    add_box_moments, add_clipped_tet_moments, add_mapped_moments, Moments, KUHN, MOMENTS,
};
use super::union_find::UnionFind;
use super::{CutGeometry, SOLID};
use crate::grid::Grid;

/// What one cell is, before node copies are known.
pub(super) enum CellKind {
    Air,
    Solid,
    Cut(CutCell),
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

/// Squared distance, clamped to `band²`, from each sub-node of cell `idx` marked in
/// `wanted` to the nearest of the candidate triangles `tris` (sub-node (a, b, c) at index
/// a + (s+1)(b + (s+1)c); the others keep `band²`).
/// Each sub-node against the triangles whose bounding box grown by the band holds it: a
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
    wanted: &[bool],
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
    let boxes: Vec<([f64; 3], [f64; 3])> = tris
        .iter()
        .map(|&t| {
            let tri = &triangles[t as usize];
            let lo = std::array::from_fn(|a| {
                tri.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - band
            });
            let hi = std::array::from_fn(|a| {
                tri.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + band
            });
            (lo, hi)
        })
        .collect();
    for (v, _) in wanted.iter().enumerate().filter(|(_, &w)| w) {
        let p = [
            coord[0][v % s1],
            coord[1][(v / s1) % s1],
            coord[2][v / (s1 * s1)],
        ];
        let mut best = d2[v];
        for (&t, (lo, hi)) in tris.iter().zip(&boxes) {
            if (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]) {
                best = best.min(point_triangle_dist2(p, &triangles[t as usize]));
            }
        }
        d2[v] = best;
    }
    d2
}

/// What [`classify`] cuts with: the grid, the surface and its crossings, the resolution.
pub(super) struct Cutter<'a> {
    pub grid: &'a Grid,
    pub crossings: &'a XCrossings,
    pub triangles: &'a [[[f64; 3]; 3]],
    /// Sub-cells per cell and axis.
    pub s: usize,
    /// Distances are clamped to it.
    pub band: f64,
    /// Weight of the fictitious extension.
    pub alpha: f64,
    /// The level on the grid of half the spacing, where it has the same sub-lattice
    /// (half the sub-cells per cell): this cell's pieces are then unions of its
    /// children's.
    pub finer: Option<&'a CutGeometry>,
}

/// A cut cell's sub-node labels and level set, its pieces' air moments (reference
/// coordinates, before the fictitious extension) and their extended moments, air
/// fractions and air points.
pub(super) struct CutCell {
    pub labels: Vec<u8>,
    pub phi: Vec<f64>,
    pub air: Vec<Moments>,
    pub pieces: Vec<(Moments, f64, [f64; 3])>,
}

/// Level set on a candidate cell's sub-nodes, its pieces and their moments.
///
/// The level set's magnitude is used only at the corners of the sub-cubes its sign
/// changes on (their clipped tetrahedra, and [`super::CutGeometry::locate`]); elsewhere
/// its sign decides, so only those corners get a distance and the others hold ±band.
/// With a finer level on the same sub-lattice nothing is integrated again: the children's
/// pieces, each inside one piece of this cell, bring their level set and moments.
pub(super) fn classify(cut: &Cutter, tris: &[u32], idx: [usize; 3]) -> CellKind {
    let s = cut.s;
    let s1 = s + 1;
    // signs first (parity, cheap): a cell on one side needs no distances
    let mut inside = vec![false; s1 * s1 * s1];
    for c in 0..s1 {
        for b in 0..s1 {
            for a in 0..s1 {
                inside[a + s1 * (b + s1 * c)] =
                    cut.crossings
                        .inside(s * idx[0] + a, s * idx[1] + b, s * idx[2] + c);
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
    let labels = piece_labels(&inside, s);
    let pieces = labels
        .iter()
        .copied()
        .filter(|&l| l != SOLID)
        .max()
        .unwrap() as usize
        + 1;
    let (phi, air) = match cut.finer {
        Some(finer) => from_children(finer, cut, idx, &inside, &labels, pieces),
        None => {
            let phi = level_set(cut, tris, idx, &inside);
            let air = air_moments(&phi, &labels, s, pieces);
            (phi, air)
        }
    };
    let pieces = extend(&air, &labels, s, cut.alpha);
    CellKind::Cut(CutCell {
        labels,
        phi,
        air,
        pieces,
    })
}

/// Corner sub-nodes of sub-cube (a, b, c), local `d = dx + 2dy + 4dz`.
fn corners(s1: usize, a: usize, b: usize, c: usize) -> [usize; 8] {
    std::array::from_fn(|d| (a + (d & 1)) + s1 * ((b + ((d >> 1) & 1)) + s1 * (c + (d >> 2))))
}

/// φ = ±d from a squared distance clamped to the band (never exactly 0).
fn signed(d2: f64, inside: bool, delta: f64) -> f64 {
    let d = d2.sqrt().max(1e-12 * delta);
    if inside {
        -d
    } else {
        d
    }
}

/// The components of the positive sub-nodes along Kuhn tetrahedron edges, labelled in
/// the order of their first sub-node (SOLID for the negative ones).
fn piece_labels(inside: &[bool], s: usize) -> Vec<u8> {
    let s1 = s + 1;
    let mut uf = UnionFind::new(inside.len());
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v = corners(s1, a, b, c);
                let n_air = v.iter().filter(|&&q| !inside[q]).count();
                if n_air == 8 {
                    // the Kuhn tetrahedra share the diagonal 0–7: one component
                    v[1..].iter().for_each(|&q| uf.union(v[0], q));
                    continue;
                }
                if n_air < 2 {
                    continue;
                }
                for tet in KUHN {
                    for e0 in 0..4 {
                        for e1 in e0 + 1..4 {
                            let (p, q) = (v[tet[e0]], v[tet[e1]]);
                            if !inside[p] && !inside[q] {
                                uf.union(p, q);
                            }
                        }
                    }
                }
            }
        }
    }
    let mut labels = vec![SOLID; inside.len()];
    let mut roots: Vec<usize> = Vec::new();
    for v in 0..inside.len() {
        if !inside[v] {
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
    labels
}

/// The level set at a cell's sub-nodes: the signed, band-clamped distance at the corners
/// of the sub-cubes the sign changes on, ±band elsewhere.
fn level_set(cut: &Cutter, tris: &[u32], idx: [usize; 3], inside: &[bool]) -> Vec<f64> {
    let (s, band) = (cut.s, cut.band);
    let s1 = s + 1;
    let delta = cut.grid.h / s as f64;
    let mut wanted = vec![false; inside.len()];
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v = corners(s1, a, b, c);
                if v.iter().any(|&q| inside[q] != inside[v[0]]) {
                    v.iter().for_each(|&q| wanted[q] = true);
                }
            }
        }
    }
    let d2 = band_distances(cut.grid, cut.triangles, tris, idx, s, band, &wanted);
    (0..inside.len())
        .map(|v| signed(d2[v], inside[v], delta))
        .collect()
}

/// The air moments of each piece: whole positive sub-cubes exactly, the others by their
/// clipped Kuhn tetrahedra, each part to the piece of its positive corners.
fn air_moments(phi: &[f64], labels: &[u8], s: usize, pieces: usize) -> Vec<Moments> {
    let s1 = s + 1;
    let mut moments = vec![[0.0; MOMENTS]; pieces];
    let inv = 1.0 / s as f64;
    for c in 0..s {
        for b in 0..s {
            for a in 0..s {
                let v = corners(s1, a, b, c);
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
    moments
}

/// The level set and air moments of cell `idx` from its 8 children on the finer level:
/// a cut child's values at its sub-nodes (where two children hold a face sub-node, the
/// smaller magnitude: the one computed, not clamped) and its pieces' moments mapped to
/// this cell; an air child's box.
fn from_children(
    finer: &CutGeometry,
    cut: &Cutter,
    idx: [usize; 3],
    inside: &[bool],
    labels: &[u8],
    pieces: usize,
) -> (Vec<f64>, Vec<Moments>) {
    let (s, band) = (cut.s, cut.band);
    let (s1, sf) = (s + 1, s / 2);
    let sf1 = sf + 1;
    let delta = cut.grid.h / s as f64;
    let mut phi: Vec<f64> = inside
        .iter()
        .map(|&i| signed(band * band, i, delta))
        .collect();
    let mut air = vec![[0.0; MOMENTS]; pieces];
    for o in 0..8 {
        let o = [o & 1, (o >> 1) & 1, o >> 2];
        // sub-node (a, b, c) of the child is sub-node sf·o + (a, b, c) of this cell
        let here = |v: usize| {
            let l = [v % sf1, (v / sf1) % sf1, v / (sf1 * sf1)];
            (sf * o[0] + l[0]) + s1 * ((sf * o[1] + l[1]) + s1 * (sf * o[2] + l[2]))
        };
        let lo = o.map(|b| 0.5 * b as f64);
        let child: [usize; 3] = std::array::from_fn(|a| 2 * idx[a] + o[a]);
        match finer.cut_cell(child) {
            Some(li) => {
                let (cl, cphi) = (&finer.labels[li].1, &finer.phi[li]);
                for (v, &value) in cphi.iter().enumerate() {
                    let w = here(v);
                    if value.abs() < phi[w].abs() {
                        phi[w] = value;
                    }
                }
                for (p, m) in finer.air[li].iter().enumerate() {
                    let rep = cl.iter().position(|&l| l as usize == p).unwrap();
                    add_mapped_moments(&mut air[labels[here(rep)] as usize], m, lo, 0.5);
                }
            }
            None => {
                // no sign change in the child: all air or all solid
                let centre = here(sf / 2 + sf1 * (sf / 2 + sf1 * (sf / 2)));
                if !inside[centre] {
                    add_box_moments(&mut air[labels[centre] as usize], lo, 0.5);
                }
            }
        }
    }
    (phi, air)
}

/// Each piece's moments plus α × the cell's solid, its air fraction and an air point
/// (its positive sub-node nearest its centroid, reference coordinates).
fn extend(air: &[Moments], labels: &[u8], s: usize, alpha: f64) -> Vec<(Moments, f64, [f64; 3])> {
    let s1 = s + 1;
    let inv = 1.0 / s as f64;
    let mut solid = [0.0; MOMENTS];
    add_box_moments(&mut solid, [0.0; 3], 1.0);
    for m in air {
        for i in 0..MOMENTS {
            solid[i] -= m[i];
        }
    }
    air.iter()
        .enumerate()
        .map(|(piece, m)| {
            let cen = [m[1] / m[0], m[3] / m[0], m[9] / m[0]];
            let mut best = (f64::INFINITY, [0.5; 3]);
            for (v, &l) in labels.iter().enumerate() {
                if l as usize != piece {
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
            let mut ext = *m;
            for i in 0..MOMENTS {
                ext[i] += alpha * solid[i];
            }
            (ext, m[0], best.1)
        })
        .collect()
}
