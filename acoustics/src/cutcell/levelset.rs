//! The level set of a closed triangle surface on the sub-lattice of the acoustic grid.
//!
//! The sub-lattice has spacing δ = h/s (s sub-cells per cell and axis); sub-node
//! (I, J, K) lies at `origin + δ(I, J, K)`. Its level set value is the signed distance
//! φ to the surface, positive in air, negative inside: the sign from the parity of the
//! surface crossings of the x-line through the node (the lines are shifted by ~1e-6 δ
//! so that they miss edges and vertices), the magnitude from the nearest triangle within
//! a band of 2δ (clamped to 2δ beyond it). The cells whose sub-nodes change sign are
//! the cut cells; on them φ is interpolated linearly on the Kuhn tetrahedra of the
//! sub-lattice ([`super::quadrature::KUHN`]), so the discrete surface is within O(δ²) of
//! the true one and walls thicker than ~δ stay closed.

use rayon::prelude::*;

/// Squared distance from p to the triangle t (Ericson, Real-Time Collision Detection,
/// §5.1.5, closest point by Voronoi regions).
pub fn point_triangle_dist2(p: [f64; 3], t: &[[f64; 3]; 3]) -> f64 {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (a, b, c) = (t[0], t[1], t[2]);
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let at = |v: f64, w: f64| {
        let q = [
            a[0] + v * ab[0] + w * ac[0],
            a[1] + v * ab[1] + w * ac[1],
            a[2] + v * ab[2] + w * ac[2],
        ];
        let d = sub(p, q);
        dot(d, d)
    };
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return dot(ap, ap);
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return dot(bp, bp);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return at(d1 / (d1 - d3), 0.0);
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return dot(cp, cp);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return at(0.0, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        // on edge bc: b + w (c − b) = a + (1−w) ab + w ac
        return at(1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    at(vb * denom, vc * denom)
}

/// Crossings of the surface with the x-lines of the sub-lattice, sorted per line.
pub struct XCrossings {
    /// Sub-nodes per axis of the sub-lattice.
    pub dims: [usize; 3],
    origin: [f64; 3],
    delta: f64,
    offsets: Vec<usize>,
    xs: Vec<f64>,
}

/// The shift of the x-lines off the sub-lattice (in units of δ), so that they miss the
/// edges and vertices of the surface.
const LINE_SHIFT: [f64; 2] = [1.234567e-6, 2.345679e-6];

impl XCrossings {
    /// All crossings of `triangles` with the lines y = origin_y + δJ, z = origin_z + δK.
    pub fn new(
        triangles: &[[[f64; 3]; 3]],
        origin: [f64; 3],
        delta: f64,
        dims: [usize; 3],
    ) -> Self {
        let (ny, nz) = (dims[1], dims[2]);
        let mut hits: Vec<(usize, f64)> = triangles
            .par_iter()
            .fold(Vec::new, |mut acc, t| {
                let lo = |a: usize| t.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min);
                let hi = |a: usize| t.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max);
                let range = |a: usize, n: usize| {
                    let s = LINE_SHIFT[a - 1];
                    let j0 = ((lo(a) - origin[a]) / delta - s).ceil().max(0.0);
                    let j1 = ((hi(a) - origin[a]) / delta - s)
                        .floor()
                        .min(n as f64 - 1.0);
                    (j0 as usize, j1)
                };
                let ((j0, j1), (k0, k1)) = (range(1, ny), range(2, nz));
                if j1 < 0.0 || k1 < 0.0 {
                    return acc;
                }
                let (a, b, c) = (t[0], t[1], t[2]);
                let d = (b[2] - c[2]) * (a[1] - c[1]) + (c[1] - b[1]) * (a[2] - c[2]);
                if d.abs() < 1e-300 {
                    return acc;
                }
                for k in k0..=(k1 as usize) {
                    for j in j0..=(j1 as usize) {
                        let py = origin[1] + delta * (j as f64 + LINE_SHIFT[0]);
                        let pz = origin[2] + delta * (k as f64 + LINE_SHIFT[1]);
                        let l1 = ((b[2] - c[2]) * (py - c[1]) + (c[1] - b[1]) * (pz - c[2])) / d;
                        let l2 = ((c[2] - a[2]) * (py - c[1]) + (a[1] - c[1]) * (pz - c[2])) / d;
                        let l3 = 1.0 - l1 - l2;
                        if l1 < 0.0 || l2 < 0.0 || l3 < 0.0 {
                            continue;
                        }
                        acc.push((j + ny * k, l1 * a[0] + l2 * b[0] + l3 * c[0]));
                    }
                }
                acc
            })
            .reduce(Vec::new, |mut a, mut b| {
                a.append(&mut b);
                a
            });
        hits.par_sort_unstable_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)));
        let mut offsets = vec![0usize; ny * nz + 1];
        for &(l, _) in &hits {
            offsets[l + 1] += 1;
        }
        for l in 0..ny * nz {
            offsets[l + 1] += offsets[l];
        }
        Self {
            dims,
            origin,
            delta,
            offsets,
            xs: hits.into_iter().map(|h| h.1).collect(),
        }
    }

    /// Whether sub-node (i, j, k) is inside the surface (odd number of crossings below it).
    pub fn inside(&self, i: usize, j: usize, k: usize) -> bool {
        let l = j + self.dims[1] * k;
        let xs = &self.xs[self.offsets[l]..self.offsets[l + 1]];
        let x = self.origin[0] + self.delta * i as f64;
        xs.partition_point(|&c| c < x) % 2 == 1
    }

    /// Whether the number of crossings of every line is even (a closed surface).
    pub fn odd_lines(&self) -> usize {
        self.offsets
            .windows(2)
            .filter(|w| (w[1] - w[0]) % 2 == 1)
            .count()
    }
}
