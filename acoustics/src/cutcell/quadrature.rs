//! Exact moments of the air part of a cell: Grundmann–Möller quadrature on tetrahedra,
//! clipping of a tetrahedron by a linear level set, and the Q1 element matrices of a
//! cell piece from its moments.
//!
//! # Moments
//! In the reference coordinates ξ ∈ [0,1]³ of a cell (x = x₀ + hξ) the moments of a
//! piece P are `m[a + 3b + 9c] = ∫_P ξ^a η^b ζ^c dξ`, 0 ≤ a, b, c ≤ 2. Every product of
//! two trilinear shape functions, and of two of their partial derivatives, is a
//! combination of these 27 monomials, so the 8×8 mass and stiffness matrices of any
//! piece follow from its 27 moments exactly (`piece_matrices`).
//!
//! # Quadrature
//! The integrands are of total degree ≤ 6; the Grundmann–Möller rule of degree 7
//! (Grundmann & Möller 1978, SIAM J. Numer. Anal. 15, Theorem 4; 35 points on the
//! tetrahedron) integrates them exactly.
//! ```text
//!   ∫_{T₃} f ≈ Σ_{i=0}^{s} (−1)^i 2^{−2s} (d+n−2i)^d / (i! (d+n−i)!) Σ_{|β|=s−i} f((2β+1)/(d+n−2i)),
//! ```
//! d = 2s+1 = 7, n = 3, β ∈ ℕ⁴, the point in barycentric coordinates; T₃ the unit
//! simplex (volume 1/6).
//!
//! # Clipping
//! On a tetrahedron the level set φ is linear (its values at the four vertices); the air
//! part {φ > 0} is a tetrahedron (one positive vertex), a prism split into three
//! tetrahedra (two), or the tetrahedron minus a corner tetrahedron (three).

use std::sync::OnceLock;

/// Number of moments per piece.
pub const MOMENTS: usize = 27;

/// Moments ∫ ξ^a η^b ζ^c, index a + 3b + 9c.
pub type Moments = [f64; MOMENTS];

/// Grundmann–Möller points (barycentric) and weights on the unit tetrahedron, degree 7.
fn gm_rule() -> &'static Vec<([f64; 4], f64)> {
    static RULE: OnceLock<Vec<([f64; 4], f64)>> = OnceLock::new();
    RULE.get_or_init(|| {
        let (s, n) = (3i32, 3i32);
        let d = 2 * s + 1;
        let fact = |k: i32| (1..=k).map(|v| v as f64).product::<f64>();
        let mut out = Vec::new();
        for i in 0..=s {
            let denom = (d + n - 2 * i) as f64;
            let w =
                (-1f64).powi(i) * 2f64.powi(-2 * s) * denom.powi(d) / (fact(i) * fact(d + n - i));
            let m = s - i;
            for b0 in 0..=m {
                for b1 in 0..=(m - b0) {
                    for b2 in 0..=(m - b0 - b1) {
                        let b3 = m - b0 - b1 - b2;
                        let p = [b0, b1, b2, b3].map(|b| (2 * b + 1) as f64 / denom);
                        out.push((p, w));
                    }
                }
            }
        }
        out
    })
}

/// Adds the 27 monomials of the point ξ times `w` to `m`.
#[inline]
fn add_monomials(m: &mut Moments, p: [f64; 3], w: f64) {
    let px = [1.0, p[0], p[0] * p[0]];
    let py = [1.0, p[1], p[1] * p[1]];
    let pz = [1.0, p[2], p[2] * p[2]];
    for c in 0..3 {
        for b in 0..3 {
            let wyz = w * py[b] * pz[c];
            for a in 0..3 {
                m[a + 3 * b + 9 * c] += wyz * px[a];
            }
        }
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn det3(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// Adds `sign` × the moments of the tetrahedron `t` (reference coordinates) to `m`.
pub fn add_tet_moments(m: &mut Moments, t: [[f64; 3]; 4], sign: f64) {
    let jac = det3(sub(t[1], t[0]), sub(t[2], t[0]), sub(t[3], t[0])).abs();
    if jac == 0.0 {
        return;
    }
    for (l, w) in gm_rule() {
        let mut p = [0.0; 3];
        for v in 0..4 {
            for a in 0..3 {
                p[a] += l[v] * t[v][a];
            }
        }
        add_monomials(m, p, sign * jac * w);
    }
}

/// Adds the moments of the box `[lo, lo + d]` (reference coordinates), exactly.
pub fn add_box_moments(m: &mut Moments, lo: [f64; 3], d: f64) {
    let one = |l: f64| -> [f64; 3] {
        let u = l + d;
        [u - l, (u * u - l * l) / 2.0, (u * u * u - l * l * l) / 3.0]
    };
    let (ix, iy, iz) = (one(lo[0]), one(lo[1]), one(lo[2]));
    for c in 0..3 {
        for b in 0..3 {
            for a in 0..3 {
                m[a + 3 * b + 9 * c] += ix[a] * iy[b] * iz[c];
            }
        }
    }
}

/// Adds to `out` the moments of the image of a piece under ξ ↦ lo + d·ξ, from the
/// piece's moments `m`: (lo + dξ)^a = Σ_k C(a, k) lo^(a−k) d^k ξ^k on each axis, and the
/// volume scales by d³. Exact for the 27 moments (they are closed under affine maps of
/// each axis).
pub fn add_mapped_moments(out: &mut Moments, m: &Moments, lo: [f64; 3], d: f64) {
    // t[axis][a][k]: coefficient of ξ^k in (lo + dξ)^a
    let t: [[[f64; 3]; 3]; 3] = std::array::from_fn(|ax| {
        let l = lo[ax];
        [[1.0, 0.0, 0.0], [l, d, 0.0], [l * l, 2.0 * l * d, d * d]]
    });
    let jac = d * d * d;
    for c in 0..3 {
        for b in 0..3 {
            for a in 0..3 {
                let mut v = 0.0;
                for kc in 0..=c {
                    for kb in 0..=b {
                        let tbc = t[1][b][kb] * t[2][c][kc];
                        for ka in 0..=a {
                            v += t[0][a][ka] * tbc * m[ka + 3 * kb + 9 * kc];
                        }
                    }
                }
                out[a + 3 * b + 9 * c] += jac * v;
            }
        }
    }
}

fn lerp(a: [f64; 3], b: [f64; 3], fa: f64, fb: f64) -> [f64; 3] {
    let t = fa / (fa - fb);
    [
        a[0] + t * (b[0] - a[0]),
        a[1] + t * (b[1] - a[1]),
        a[2] + t * (b[2] - a[2]),
    ]
}

/// Adds the moments of {φ > 0} ∩ t, φ linear with vertex values `f`, to `m`.
pub fn add_clipped_tet_moments(m: &mut Moments, t: [[f64; 3]; 4], f: [f64; 4]) {
    let pos: Vec<usize> = (0..4).filter(|&v| f[v] > 0.0).collect();
    let neg: Vec<usize> = (0..4).filter(|&v| f[v] <= 0.0).collect();
    match pos.len() {
        0 => {}
        4 => add_tet_moments(m, t, 1.0),
        1 => {
            let p = pos[0];
            let c = neg
                .iter()
                .map(|&q| lerp(t[p], t[q], f[p], f[q]))
                .collect::<Vec<_>>();
            add_tet_moments(m, [t[p], c[0], c[1], c[2]], 1.0);
        }
        3 => {
            let q = neg[0];
            let c = pos
                .iter()
                .map(|&p| lerp(t[q], t[p], f[q], f[p]))
                .collect::<Vec<_>>();
            add_tet_moments(m, t, 1.0);
            add_tet_moments(m, [t[q], c[0], c[1], c[2]], -1.0);
        }
        _ => {
            let (p0, p1, n0, n1) = (pos[0], pos[1], neg[0], neg[1]);
            let c00 = lerp(t[p0], t[n0], f[p0], f[n0]);
            let c01 = lerp(t[p0], t[n1], f[p0], f[n1]);
            let c10 = lerp(t[p1], t[n0], f[p1], f[n0]);
            let c11 = lerp(t[p1], t[n1], f[p1], f[n1]);
            // prism (p0, c00, c01) – (p1, c10, c11) as three tetrahedra
            add_tet_moments(m, [t[p0], c00, c01, t[p1]], 1.0);
            add_tet_moments(m, [c00, c01, t[p1], c10], 1.0);
            add_tet_moments(m, [c01, t[p1], c10, c11], 1.0);
        }
    }
}

/// The six Kuhn tetrahedra of a cube (corner codes `dx + 2dy + 4dz`): the same split in
/// every cube makes the piecewise-linear level set continuous.
pub use pinna_util::kuhn::KUHN;

/// Coefficients of ℓ_p ℓ_q in 1, ξ, ξ² (ℓ₀ = 1 − ξ, ℓ₁ = ξ).
const fn lprod(p: usize, q: usize) -> [f64; 3] {
    match (p, q) {
        (0, 0) => [1.0, -2.0, 1.0],
        (1, 1) => [0.0, 0.0, 1.0],
        _ => [0.0, 1.0, -1.0],
    }
}

/// The reference-cell matrices of a piece from its moments: `[Kx, Ky, Kz, M]` with
/// `Kx_pq = ∫ ∂_ξφ_p ∂_ξφ_q`, …, `M_pq = ∫ φ_p φ_q` over the piece (unit cell; the
/// physical matrices are h·K and h³·M). Local node `d = dx + 2dy + 4dz`.
pub fn piece_matrices(m: &Moments) -> [[[f64; 8]; 8]; 4] {
    let mut out = [[[0.0; 8]; 8]; 4];
    for p in 0..8 {
        let pb = [p & 1, (p >> 1) & 1, p >> 2];
        for q in 0..8 {
            let qb = [q & 1, (q >> 1) & 1, q >> 2];
            let c: [[f64; 3]; 3] = std::array::from_fn(|a| lprod(pb[a], qb[a]));
            let sg: [f64; 3] = std::array::from_fn(|a| if pb[a] == qb[a] { 1.0 } else { -1.0 });
            let (mut kx, mut ky, mut kz, mut mm) = (0.0, 0.0, 0.0, 0.0);
            for cc in 0..3 {
                for b in 0..3 {
                    for a in 0..3 {
                        let v = m[a + 3 * b + 9 * cc];
                        mm += c[0][a] * c[1][b] * c[2][cc] * v;
                        if a == 0 {
                            kx += c[1][b] * c[2][cc] * v;
                        }
                        if b == 0 {
                            ky += c[0][a] * c[2][cc] * v;
                        }
                        if cc == 0 {
                            kz += c[0][a] * c[1][b] * v;
                        }
                    }
                }
            }
            out[0][p][q] = sg[0] * kx;
            out[1][p][q] = sg[1] * ky;
            out[2][p][q] = sg[2] * kz;
            out[3][p][q] = mm;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fact(k: u32) -> f64 {
        (1..=k).map(|v| v as f64).product()
    }

    #[test]
    fn gm_rule_integrates_monomials_to_degree_7_on_the_unit_tet() {
        // ∫_{T₃} x^a y^b z^c = a! b! c! / (a+b+c+3)!
        let t = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        for a in 0..=7u32 {
            for b in 0..=(7 - a) {
                for c in 0..=(7 - a - b) {
                    let exact = fact(a) * fact(b) * fact(c) / fact(a + b + c + 3);
                    let mut q = 0.0;
                    for (l, w) in gm_rule() {
                        let p: [f64; 3] =
                            std::array::from_fn(|k| (0..4).map(|v| l[v] * t[v][k]).sum::<f64>());
                        q += w * p[0].powi(a as i32) * p[1].powi(b as i32) * p[2].powi(c as i32);
                    }
                    assert!(
                        (q - exact).abs() < 1e-14,
                        "x^{a} y^{b} z^{c}: {q} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn kuhn_tets_tile_the_cube_and_clipping_matches_a_plane_cut() {
        let corner = |d: usize| [(d & 1) as f64, ((d >> 1) & 1) as f64, (d >> 2) as f64];
        let mut full = [0.0; MOMENTS];
        for tet in KUHN {
            add_tet_moments(&mut full, tet.map(corner), 1.0);
        }
        let mut exact = [0.0; MOMENTS];
        add_box_moments(&mut exact, [0.0; 3], 1.0);
        for i in 0..MOMENTS {
            assert!((full[i] - exact[i]).abs() < 1e-14);
        }
        // φ = 0.37 − ξ: the air part is the box [0, 0.37] × [0,1]²
        for c in [0.37, 0.81] {
            let mut cut = [0.0; MOMENTS];
            for tet in KUHN {
                let t = tet.map(corner);
                add_clipped_tet_moments(&mut cut, t, t.map(|p| c - p[0]));
            }
            for cc in 0..3 {
                for b in 0..3 {
                    for a in 0..3 {
                        let ex =
                            c.powi(a as i32 + 1) / (a as f64 + 1.0) / ((b + 1) * (cc + 1)) as f64;
                        let got = cut[a + 3 * b + 9 * cc];
                        assert!((got - ex).abs() < 1e-14, "{a}{b}{cc}: {got} vs {ex}");
                    }
                }
            }
        }
        // oblique plane ξ + η + ζ < c: volume c³/6 for c ≤ 1, and 1 − (3 − c)³/6 for c ≥ 2
        for (c, vol) in [
            (0.9, 0.9f64.powi(3) / 6.0),
            (2.3, 1.0 - 0.7f64.powi(3) / 6.0),
        ] {
            let mut cut = [0.0; MOMENTS];
            for tet in KUHN {
                let t = tet.map(corner);
                add_clipped_tet_moments(&mut cut, t, t.map(|p| c - p[0] - p[1] - p[2]));
            }
            assert!((cut[0] - vol).abs() < 1e-14, "{} vs {vol}", cut[0]);
        }
    }

    #[test]
    fn mapped_moments_are_those_of_the_mapped_piece() {
        // a box and a clipped cube, integrated where they are and mapped from [0, 1]³
        let (lo, d) = ([0.5, 0.0, 0.5], 0.5);
        let mut direct = [0.0; MOMENTS];
        add_box_moments(&mut direct, lo, d);
        let mut unit = [0.0; MOMENTS];
        add_box_moments(&mut unit, [0.0; 3], 1.0);
        let mut mapped = [0.0; MOMENTS];
        add_mapped_moments(&mut mapped, &unit, lo, d);
        for i in 0..MOMENTS {
            assert!((mapped[i] - direct[i]).abs() < 1e-15, "box {i}");
        }
        let corner = |d: usize| [(d & 1) as f64, ((d >> 1) & 1) as f64, (d >> 2) as f64];
        let phi = |p: [f64; 3]| 1.3 - p[0] - 0.7 * p[1] - 0.4 * p[2];
        let (mut unit, mut direct) = ([0.0; MOMENTS], [0.0; MOMENTS]);
        for tet in KUHN {
            let t = tet.map(corner);
            add_clipped_tet_moments(&mut unit, t, t.map(phi));
            let tm = t.map(|p| std::array::from_fn(|a| lo[a] + d * p[a]));
            // the same level set, carried along by the map
            add_clipped_tet_moments(&mut direct, tm, t.map(phi));
        }
        let mut mapped = [0.0; MOMENTS];
        add_mapped_moments(&mut mapped, &unit, lo, d);
        for i in 0..MOMENTS {
            assert!((mapped[i] - direct[i]).abs() < 1e-15, "clipped {i}");
        }
    }

    #[test]
    fn full_cell_matrices_are_the_q1_templates() {
        let mut m = [0.0; MOMENTS];
        add_box_moments(&mut m, [0.0; 3], 1.0);
        let k = piece_matrices(&m);
        let k1 = [[1.0, -1.0], [-1.0, 1.0]];
        let m1 = [[1.0 / 3.0, 1.0 / 6.0], [1.0 / 6.0, 1.0 / 3.0]];
        for p in 0..8 {
            for q in 0..8 {
                let (pb, qb) = ([p & 1, (p >> 1) & 1, p >> 2], [q & 1, (q >> 1) & 1, q >> 2]);
                let f =
                    |t: [&[[f64; 2]; 2]; 3]| (0..3).map(|a| t[a][pb[a]][qb[a]]).product::<f64>();
                let ex = [
                    f([&k1, &m1, &m1]),
                    f([&m1, &k1, &m1]),
                    f([&m1, &m1, &k1]),
                    f([&m1, &m1, &m1]),
                ];
                for t in 0..4 {
                    assert!((k[t][p][q] - ex[t]).abs() < 1e-14, "t{t} {p}{q}");
                }
            }
        }
    }
}
