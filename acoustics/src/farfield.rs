//! Far field by the volume form of the Kirchhoff–Helmholtz representation.
//!
//! With e^{−iωt}, a radiating solution of `Δu + k²u = 0` outside a bounded region behaves
//! as `u(r x̂) = u∞(x̂) e^{ikr}/r + O(r⁻²)` with (Colton & Kress, eq. 2.14 with their 1/4π)
//!
//! ```text
//!   u∞(x̂) = (1/4π) ∮_S (u ∂_ν w − w ∂_ν u) ds,    w(y) = e^{−ik x̂·y},
//! ```
//!
//! S any closed surface enclosing scatterer and sources, ν its outward normal. Take a
//! smooth cutoff χ that is 1 on and inside the scatterer/source region and 0 beyond S'
//! (before the PML). F = u∇w − w∇u is divergence-free where both u and w solve the
//! Helmholtz equation (the air between), and ∫ F·∇χ dV = −∮ F·ν ds over any surface in the
//! transition layer, so
//!
//! ```text
//!   u∞(x̂) = −(1/4π) ∫ (u ∇w − w ∇u)·∇χ dV,     ∇w = −ik x̂ w,
//! ```
//!
//! which needs only u and its element gradients in the transition layer (no normal
//! derivatives on the staircase). Quadrature: 2×2×2 Gauss points per air cell with
//! ∇χ ≠ 0, u and ∇u from the trilinear interpolant. The points, weights·∇χ, u and ∇u·∇χ
//! are kept ([`FarField`]), so new directions cost no solve.
//!
//! Evaluation. The points lie on a lattice (cell corner + Gauss offset per axis), so the
//! plane wave factors, `w(y) = Π_a e^{−ik x̂_a y_a}`: [`FarField::eval`] takes the three
//! factors from per-axis tables (one pass over the points per direction),
//! [`FarField::eval_many`] also shares the sum along one axis between the directions
//! with the same component along it (the rows of an azimuth/elevation grid share
//! sin(elevation)) and sums the remaining plane for a chunk of directions as one matrix
//! product (see `Lines`). Both reorder the sum of [`FarField::eval_direct`], nothing else.
//!
//! Storing. What the sum needs — k, the lattice indices, the per-axis tables
//! (`lattice_coords` for the plane waves, `point_coords` for the points), weights·∇χ, u
//! and ∇u·∇χ — is [`FarFieldParts`]; [`FarField::to_parts`] / [`FarField::from_parts`]
//! move it to and from a solution file ([`crate::solution`]) bit for bit, so a stored
//! far field evaluates exactly as the one the solve produced. The staircase and the
//! cut-cell paths both end in [`FarField::new`] on the grid's nodal solution (the
//! transition layer lies in air away from every cut cell), so one format serves both.
//!
//! For a rigid plane (infinite baffle) y_a = p the domain is a half-space; with the image
//! `w = e^{−ik x̂·y} + e^{−ik x̂·y*}` (y* the mirror of y) ∂w/∂n = 0 on the plane, as is
//! ∂u/∂n, so the plane contributes nothing and χ need not fall off towards it.
//!
//! Cutoff: χ(y) = Π_a η_a(y_a), η_a = 1 inside the inner box, 0 outside the outer box,
//! with the C² quintic step `1 − (10t³ − 15t⁴ + 6t⁵)` across each side's layer, t ∈ [0, 1].

use num_complex::Complex64;
use rayon::prelude::*;

use crate::error::{AcousticsError, Result};
use crate::grid::{Face, Grid};

/// The box-product cutoff χ.
#[derive(Clone, Debug)]
pub struct Cutoff {
    /// χ = 1 inside `[inner_min, inner_max]`.
    pub inner_min: [f64; 3],
    /// See `inner_min`.
    pub inner_max: [f64; 3],
    /// χ = 0 outside `[outer_min, outer_max]`.
    pub outer_min: [f64; 3],
    /// See `outer_min`.
    pub outer_max: [f64; 3],
    /// Sides with no fall-off (rigid faces), `[axis][low, high]`.
    pub flat: [[bool; 2]; 3],
}

fn step(t: f64) -> (f64, f64) {
    // value and derivative of 1 − (10t³ − 15t⁴ + 6t⁵)
    if t <= 0.0 {
        (1.0, 0.0)
    } else if t >= 1.0 {
        (0.0, 0.0)
    } else {
        let v = 1.0 - t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
        let d = -30.0 * t * t * (1.0 - t) * (1.0 - t);
        (v, d)
    }
}

impl Cutoff {
    /// A cutoff for `grid` that is 1 on the object box grown by `gap` and 0 one cell
    /// before the PML. Fails if the transition layer is thinner than 2 cells.
    pub fn for_grid(
        grid: &Grid,
        object_min: [f64; 3],
        object_max: [f64; 3],
        gap: f64,
    ) -> Result<Self> {
        let (plo, phi) = grid.physical_box();
        let mut c = Cutoff {
            inner_min: [0.0; 3],
            inner_max: [0.0; 3],
            outer_min: [0.0; 3],
            outer_max: [0.0; 3],
            flat: [[false; 2]; 3],
        };
        for a in 0..3 {
            for s in 0..2 {
                c.flat[a][s] = grid.faces[a][s] == Face::Rigid;
            }
            c.inner_min[a] = object_min[a] - gap;
            c.inner_max[a] = object_max[a] + gap;
            c.outer_min[a] = plo[a] + grid.h;
            c.outer_max[a] = phi[a] - grid.h;
            let tol = 1e-9 * grid.h;
            let lo_ok = c.flat[a][0] || c.inner_min[a] - 2.0 * grid.h >= c.outer_min[a] - tol;
            let hi_ok = c.flat[a][1] || c.outer_max[a] - 2.0 * grid.h >= c.inner_max[a] - tol;
            if !lo_ok || !hi_ok {
                return Err(AcousticsError::InvalidParameter {
                    name: "margin",
                    value: format!("{:.3e} m (axis {a})", c.inner_min[a] - c.outer_min[a]),
                    expected:
                        "a far-field transition layer of at least 2 cells between object and PML",
                });
            }
        }
        Ok(c)
    }

    /// The factor η_a and its derivative at coordinate `y_a` of axis `a`.
    fn axis(&self, a: usize, ya: f64) -> (f64, f64) {
        if ya > self.inner_max[a] && !self.flat[a][1] {
            let w = self.outer_max[a] - self.inner_max[a];
            let (s, ds) = step((ya - self.inner_max[a]) / w);
            (s, ds / w)
        } else if ya < self.inner_min[a] && !self.flat[a][0] {
            let w = self.inner_min[a] - self.outer_min[a];
            let (s, ds) = step((self.inner_min[a] - ya) / w);
            (s, -ds / w)
        } else {
            (1.0, 0.0)
        }
    }

    /// χ and ∇χ at y.
    pub fn eval(&self, y: [f64; 3]) -> (f64, [f64; 3]) {
        let [(v0, d0), (v1, d1), (v2, d2)] = [0, 1, 2].map(|a| self.axis(a, y[a]));
        (v0 * v1 * v2, [d0 * v1 * v2, v0 * d1 * v2, v0 * v1 * d2])
    }

    /// Whether y is where χ = 1 (strictly inside the inner box, or on a flat side).
    pub fn is_one(&self, y: [f64; 3]) -> bool {
        (0..3).all(|a| {
            (y[a] >= self.inner_min[a] || self.flat[a][0])
                && (y[a] <= self.inner_max[a] || self.flat[a][1])
        })
    }
}

/// One quadrature point: position, weight·∇χ, u, weight·∇u·∇χ.
type QuadPoint = ([f64; 3], [f64; 3], Complex64, Complex64, [u32; 3]);

/// What the far-field integral keeps from one solve.
#[derive(Clone, Debug)]
pub struct FarField {
    /// Wavenumber, 1/m.
    pub k: f64,
    /// Quadrature points, m.
    pub points: Vec<[f64; 3]>,
    /// weight × ∇χ per point.
    pub wgrad_chi: Vec<[f64; 3]>,
    /// u per point.
    pub u: Vec<Complex64>,
    /// weight × ∇u·∇χ per point.
    pub wgrad_u_chi: Vec<Complex64>,
    /// Mirror plane (axis, coordinate) of a rigid baffle, if any.
    pub mirror: Option<(usize, f64)>,
    /// Lattice index of each point per axis: 2·cell + Gauss point (0/1); coordinate
    /// `origin + h (cell + g₀|g₁)`. Lets [`FarField::eval`] factor w = Π_a e^{−ik x̂_a y_a}.
    pub lattice: Vec<[u32; 3]>,
    /// Plane-wave table coordinates per axis and lattice index, m:
    /// `origin + h (cell + g)` (what [`FarField::eval`] and `eval_many` use).
    lattice_coords: [Vec<f64>; 3],
    /// The points' coordinates per axis and lattice index, m: `(origin + h cell) + h g`,
    /// as `points` holds them (differs from `lattice_coords` in the last bits; what
    /// [`FarField::eval_direct`] uses). Kept so a stored far field rebuilds `points`
    /// bitwise ([`FarField::from_parts`]).
    point_coords: [Vec<f64>; 3],
}

/// Everything a [`FarField`] is made of, as stored in a solution file
/// ([`crate::solution`]); [`FarField::from_parts`] checks it and rebuilds the points.
#[derive(Clone, Debug, PartialEq)]
pub struct FarFieldParts {
    /// Wavenumber, 1/m.
    pub k: f64,
    /// Mirror plane (axis 0–2, coordinate in m) of a rigid baffle, if any.
    pub mirror: Option<(usize, f64)>,
    /// Lattice index per point and axis (2·cell + Gauss point).
    pub lattice: Vec<[u32; 3]>,
    /// Plane-wave table coordinate per axis and lattice index, m.
    pub lattice_coords: [Vec<f64>; 3],
    /// Point coordinate per axis and lattice index, m.
    pub point_coords: [Vec<f64>; 3],
    /// Quadrature weight × ∇χ per point, m² (m³ × 1/m).
    pub wgrad_chi: Vec<[f64; 3]>,
    /// u per point (the solution's unit).
    pub u: Vec<Complex64>,
    /// Weight × ∇u·∇χ per point, m × the solution's unit (m³ × u/m × 1/m).
    pub wgrad_u_chi: Vec<Complex64>,
}

/// Bytes a [`FarField`] holds per quadrature point (points, lattice, weights·∇χ, u,
/// ∇u·∇χ); `eval_many` allocates about as much again while it runs.
pub const FARFIELD_BYTES_PER_POINT: u64 = 24 + 12 + 24 + 16 + 16;

impl FarField {
    /// Collects the quadrature data from the nodal solution `u` on `grid`.
    pub fn new(grid: &Grid, u: &[Complex64], k: f64, cutoff: &Cutoff) -> Result<Self> {
        let mut mirror = None;
        for a in 0..3 {
            for s in 0..2 {
                if grid.faces[a][s] == Face::Rigid {
                    if mirror.is_some() {
                        return Err(AcousticsError::InvalidParameter {
                            name: "faces",
                            value: "more than one rigid face".into(),
                            expected: "at most one rigid (baffle) face for the far field",
                        });
                    }
                    let p = grid.origin[a]
                        + if s == 0 {
                            0.0
                        } else {
                            grid.h * grid.n[a] as f64
                        };
                    mirror = Some((a, p));
                }
            }
        }
        let n = grid.n;
        let h = grid.h;
        let g = 0.5 / 3f64.sqrt();
        let gp = [0.5 - g, 0.5 + g];
        let wq = h * h * h / 8.0;
        // η_a and η_a' at each lattice coordinate (cell i, Gauss point g at 2i + g), the
        // coordinate formed as for the points, so ∇χ is Cutoff::eval's to the bit
        let eta: [Vec<(f64, f64)>; 3] = [0, 1, 2].map(|a| {
            (0..2 * n[a])
                .map(|l| {
                    let y = (grid.origin[a] + h * (l / 2) as f64) + h * gp[l % 2];
                    cutoff.axis(a, y)
                })
                .collect()
        });
        let grad_chi = |l: [usize; 3]| {
            let [(v0, d0), (v1, d1), (v2, d2)] = [0, 1, 2].map(|a| eta[a][l[a]]);
            [d0 * v1 * v2, v0 * d1 * v2, v0 * v1 * d2]
        };
        let n_cells = n[0] * n[1] * n[2];
        const CHUNK: usize = 4096;
        let per: Vec<Vec<QuadPoint>> = (0..n_cells.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ci| {
                let mut out = Vec::new();
                for c in ci * CHUNK..((ci + 1) * CHUNK).min(n_cells) {
                    if grid.tissue[c] {
                        continue;
                    }
                    let i = c % n[0];
                    let j = (c / n[0]) % n[1];
                    let kk = c / (n[0] * n[1]);
                    let lat =
                        |d: usize| [2 * i + (d & 1), 2 * j + ((d >> 1) & 1), 2 * kk + (d >> 2)];
                    if (0..8).all(|d| grad_chi(lat(d)).iter().all(|&v| v == 0.0)) {
                        continue;
                    }
                    let p0 = grid.node_position(i, j, kk);
                    let mut un = [Complex64::new(0.0, 0.0); 8];
                    for (d, v) in un.iter_mut().enumerate() {
                        *v = u[grid.node_index(i + (d & 1), j + ((d >> 1) & 1), kk + (d >> 2))];
                    }
                    for d in 0..8 {
                        let gc = grad_chi(lat(d));
                        if gc.iter().all(|&v| v == 0.0) {
                            continue;
                        }
                        let t = [gp[d & 1], gp[(d >> 1) & 1], gp[d >> 2]];
                        let y = [p0[0] + h * t[0], p0[1] + h * t[1], p0[2] + h * t[2]];
                        let mut uq = Complex64::new(0.0, 0.0);
                        let mut du = [Complex64::new(0.0, 0.0); 3];
                        for (q, &uv) in un.iter().enumerate() {
                            let b = [q & 1, (q >> 1) & 1, q >> 2];
                            let f = |a: usize| if b[a] == 1 { t[a] } else { 1.0 - t[a] };
                            let df = |a: usize| if b[a] == 1 { 1.0 / h } else { -1.0 / h };
                            uq += uv * (f(0) * f(1) * f(2));
                            du[0] += uv * (df(0) * f(1) * f(2));
                            du[1] += uv * (f(0) * df(1) * f(2));
                            du[2] += uv * (f(0) * f(1) * df(2));
                        }
                        let wg = [gc[0] * wq, gc[1] * wq, gc[2] * wq];
                        let gd = du[0] * wg[0] + du[1] * wg[1] + du[2] * wg[2];
                        out.push((y, wg, uq, gd, lat(d).map(|v| v as u32)));
                    }
                }
                out
            })
            .collect();
        let total: usize = per.iter().map(|v| v.len()).sum();
        let mut ff = FarField {
            k,
            points: Vec::with_capacity(total),
            wgrad_chi: Vec::with_capacity(total),
            u: Vec::with_capacity(total),
            wgrad_u_chi: Vec::with_capacity(total),
            mirror,
            lattice: Vec::with_capacity(total),
            lattice_coords: [0, 1, 2].map(|a| {
                (0..2 * n[a])
                    .map(|l| grid.origin[a] + h * ((l / 2) as f64 + gp[l % 2]))
                    .collect()
            }),
            // as `y` above: node_position (origin + h·cell), then + h·t
            point_coords: [0, 1, 2].map(|a| {
                (0..2 * n[a])
                    .map(|l| (grid.origin[a] + h * (l / 2) as f64) + h * gp[l % 2])
                    .collect()
            }),
        };
        for v in per.into_iter().flatten() {
            ff.points.push(v.0);
            ff.wgrad_chi.push(v.1);
            ff.u.push(v.2);
            ff.wgrad_u_chi.push(v.3);
            ff.lattice.push(v.4);
        }
        Ok(ff)
    }

    /// Number of quadrature points.
    pub fn len(&self) -> usize {
        self.lattice.len()
    }

    /// True when no point has ∇χ ≠ 0 (a degenerate cutoff; u∞ is then 0).
    pub fn is_empty(&self) -> bool {
        self.lattice.is_empty()
    }

    /// Plane-wave table coordinates per axis and lattice index, m.
    pub fn lattice_coords(&self) -> &[Vec<f64>; 3] {
        &self.lattice_coords
    }

    /// Point coordinates per axis and lattice index, m (`points[q][a] =
    /// point_coords[a][lattice[q][a]]`, bitwise).
    pub fn point_coords(&self) -> &[Vec<f64>; 3] {
        &self.point_coords
    }

    /// A copy of everything this far field is made of (for storing it).
    pub fn to_parts(&self) -> FarFieldParts {
        FarFieldParts {
            k: self.k,
            mirror: self.mirror,
            lattice: self.lattice.clone(),
            lattice_coords: self.lattice_coords.clone(),
            point_coords: self.point_coords.clone(),
            wgrad_chi: self.wgrad_chi.clone(),
            u: self.u.clone(),
            wgrad_u_chi: self.wgrad_u_chi.clone(),
        }
    }

    /// The far field of stored parts: checks that k is positive, the per-point arrays
    /// have one length, every lattice index lies in its axis' tables and all numbers are
    /// finite, then rebuilds `points` from the point tables, so the result evaluates
    /// (all of `eval`, `eval_many`, `eval_direct`) bitwise as the far field that
    /// [`FarField::to_parts`] came from. The error names the offending part.
    pub fn from_parts(parts: FarFieldParts) -> Result<Self> {
        let bad = |name: &'static str, value: String, expected: &'static str| {
            Err(AcousticsError::InvalidParameter {
                name,
                value,
                expected,
            })
        };
        let FarFieldParts {
            k,
            mirror,
            lattice,
            lattice_coords,
            point_coords,
            wgrad_chi,
            u,
            wgrad_u_chi,
        } = parts;
        if !(k.is_finite() && k > 0.0) {
            return bad("k", format!("{k}"), "a positive wavenumber, 1/m");
        }
        let n = lattice.len();
        if wgrad_chi.len() != n || u.len() != n || wgrad_u_chi.len() != n {
            return bad(
                "far-field points",
                format!(
                    "lattice {n}, wgrad_chi {}, u {}, wgrad_u_chi {}",
                    wgrad_chi.len(),
                    u.len(),
                    wgrad_u_chi.len()
                ),
                "one length for all per-point arrays",
            );
        }
        for a in 0..3 {
            if lattice_coords[a].len() != point_coords[a].len() {
                return bad(
                    "far-field tables",
                    format!(
                        "axis {a}: lattice table {}, point table {}",
                        lattice_coords[a].len(),
                        point_coords[a].len()
                    ),
                    "the lattice and point tables of an axis of one length",
                );
            }
            if lattice_coords[a]
                .iter()
                .chain(&point_coords[a])
                .any(|v| !v.is_finite())
            {
                return bad(
                    "far-field tables",
                    format!("axis {a}"),
                    "finite coordinates",
                );
            }
        }
        if let Some(q) = lattice
            .iter()
            .position(|l| (0..3).any(|a| l[a] as usize >= lattice_coords[a].len()))
        {
            return bad(
                "lattice",
                format!(
                    "point {q} has index {:?}, tables of {:?}",
                    lattice[q],
                    [0, 1, 2].map(|a| lattice_coords[a].len())
                ),
                "every lattice index inside its axis' table",
            );
        }
        let finite = |c: &Complex64| c.re.is_finite() && c.im.is_finite();
        if !wgrad_chi.iter().flatten().all(|v| v.is_finite())
            || !u.iter().all(finite)
            || !wgrad_u_chi.iter().all(finite)
        {
            return bad(
                "far-field points",
                "a non-finite value".into(),
                "finite wgrad_chi, u and wgrad_u_chi",
            );
        }
        if let Some((a, p)) = mirror {
            if a > 2 || !p.is_finite() {
                return bad(
                    "mirror",
                    format!("axis {a}, coordinate {p}"),
                    "a baffle plane on axis 0, 1 or 2 at a finite coordinate",
                );
            }
        }
        let points = lattice
            .iter()
            .map(|l| [0, 1, 2].map(|a| point_coords[a][l[a] as usize]))
            .collect();
        Ok(FarField {
            k,
            points,
            wgrad_chi,
            u,
            wgrad_u_chi,
            mirror,
            lattice,
            lattice_coords,
            point_coords,
        })
    }

    /// The plane waves of direction x̂ to sum: x̂ itself and, with a baffle, its image
    /// R x̂ with the phase shift of `w₂` (`(direction, k·shift)` pairs).
    fn waves(&self, xhat: [f64; 3]) -> ([([f64; 3], f64); 2], usize) {
        let mut w = [(xhat, 0.0), (xhat, 0.0)];
        let mut n = 1;
        if let Some((a, p)) = self.mirror {
            // w₂(y) = e^{−ik x̂·y*}, y* = y − 2(y_a − p)e_a ⇒ x̂·y* = (Rx̂)·y + 2 p x̂_a
            let mut r = xhat;
            r[a] = -r[a];
            w[1] = (r, self.k * (2.0 * p * xhat[a]));
            n = 2;
        }
        (w, n)
    }

    /// `Σ_q e^{−ik d·y_q} (−ik u_q d·∇χ_q − ∇u_q·∇χ_q) w_q`, times `e^{−i shift}`, with
    /// the plane wave factored per axis on the lattice.
    fn wave_sum(&self, d: [f64; 3], shift: f64) -> Complex64 {
        let k = self.k;
        let ik = Complex64::new(0.0, k);
        let phase0 = Complex64::from_polar(1.0, -shift);
        // separable plane wave: e^{−ik x̂·y} = Π_a e^{−ik x̂_a y_a} on the lattice
        let tables: [Vec<Complex64>; 3] = [0, 1, 2].map(|a| {
            self.lattice_coords[a]
                .iter()
                .map(|&y| Complex64::from_polar(1.0, -k * d[a] * y))
                .collect()
        });
        let parts: Vec<Complex64> = self
            .lattice
            .par_chunks(8192)
            .enumerate()
            .map(|(ci, idx)| {
                let base = ci * 8192;
                let mut acc = Complex64::new(0.0, 0.0);
                for (l, li) in idx.iter().enumerate() {
                    let q = base + l;
                    let w = tables[0][li[0] as usize]
                        * tables[1][li[1] as usize]
                        * tables[2][li[2] as usize];
                    let gc = self.wgrad_chi[q];
                    let dg = d[0] * gc[0] + d[1] * gc[1] + d[2] * gc[2];
                    // (u ∇w − w ∇u)·∇χ = w (−ik u x̂·∇χ − ∇u·∇χ)
                    acc += w * (-ik * self.u[q] * dg - self.wgrad_u_chi[q]);
                }
                acc
            })
            .collect();
        phase0 * parts.iter().sum::<Complex64>()
    }

    /// u∞ in direction x̂ (unit vector): one pass over the points, the plane wave from
    /// per-axis tables. For many directions [`FarField::eval_many`] is faster.
    pub fn eval(&self, xhat: [f64; 3]) -> Complex64 {
        let (waves, n) = self.waves(xhat);
        let mut total = Complex64::new(0.0, 0.0);
        for &(d, shift) in &waves[..n] {
            total += self.wave_sum(d, shift);
        }
        -total / (4.0 * std::f64::consts::PI)
    }

    /// u∞ for many directions (unit vectors), the same values as [`FarField::eval`] up to
    /// rounding. Directions that share a component (an azimuth/elevation grid shares
    /// sin(elevation) along each row) are evaluated together by the separable sum of
    /// [`Lines`]; a list without such sharing falls back to one [`FarField::eval`] each.
    /// The result does not depend on the number of threads.
    pub fn eval_many(&self, dirs: &[[f64; 3]]) -> Vec<Complex64> {
        let mut waves = Vec::with_capacity(2 * dirs.len());
        let mut per_dir = 1;
        for &d in dirs {
            let (w, n) = self.waves(d);
            waves.extend_from_slice(&w[..n]);
            per_dir = n;
        }
        let sums = match Lines::plan(self, &waves) {
            Some(lines) => lines.wave_sums(self, &waves),
            None => waves.iter().map(|&(d, s)| self.wave_sum(d, s)).collect(),
        };
        sums.chunks(per_dir.max(1))
            .map(|s| {
                let mut total = Complex64::new(0.0, 0.0);
                for v in s {
                    total += v;
                }
                -total / (4.0 * std::f64::consts::PI)
            })
            .collect()
    }

    /// u∞ by direct evaluation of e^{−ik x̂·y} at every point (reference for `eval`).
    pub fn eval_direct(&self, xhat: [f64; 3]) -> Complex64 {
        let k = self.k;
        let ik = Complex64::new(0.0, k);
        let mut dirs = vec![(xhat, 0.0)];
        if let Some((a, p)) = self.mirror {
            let mut r = xhat;
            r[a] = -r[a];
            dirs.push((r, 2.0 * p * xhat[a]));
        }
        let mut total = Complex64::new(0.0, 0.0);
        for (d, ph0) in &dirs {
            for (q, y) in self.points.iter().enumerate() {
                let w = Complex64::from_polar(
                    1.0,
                    -k * (d[0] * y[0] + d[1] * y[1] + d[2] * y[2] + ph0),
                );
                let gc = self.wgrad_chi[q];
                let dg = d[0] * gc[0] + d[1] * gc[1] + d[2] * gc[2];
                total += w * (-ik * self.u[q] * dg - self.wgrad_u_chi[q]);
            }
        }
        -total / (4.0 * std::f64::consts::PI)
    }
}

/// Directions evaluated together per [`GEMM_CHUNK`] in one matrix product; fixed, so that
/// the sums do not depend on how rayon splits the work.
const GEMM_CHUNK: usize = 32;
/// Groups of directions whose line sums one pass over the points computes (bounds their
/// memory: 48 B per lattice line and group).
const GROUP_BATCH: usize = 48;
/// Lattice lines per parallel task of that pass.
const LINE_CHUNK: usize = 256;

/// The quadrature data regrouped along the lattice lines of one axis `g`, for the
/// separable evaluation of many directions (eq. S below).
///
/// With the lattice coordinates `y_a(l)` of axis a and `E_a(d, l) = e^{−ik d_a y_a(l)}`, the
/// sum of one plane wave d over the points i is
///
/// ```text
///   S(d) = Σ_i E_p(d, l_p(i)) E_q(d, l_q(i)) E_g(d, l_g(i)) (−ik Σ_a d_a A_a(i) − B(i)),
///   A_a = u · w∂_aχ,   B = w ∇u·∇χ,
/// ```
///
/// (p, q the two other axes). For directions with the same `d_g` = v the sum along each
/// lattice line (l_p, l_q) is shared:
///
/// ```text
///   P_p = Σ_{l_g} E_g A_p,   P_q = Σ_{l_g} E_g A_q,   P_c = Σ_{l_g} E_g (−ik v A_g − B),
/// ```
///
/// four multiply-adds per point and distinct v (one pass over the points serves
/// [`GROUP_BATCH`] of them), and then
/// `S(d) = Σ_{l_p} E_p Σ_{l_q} E_q (−ik (d_p P_p + d_q P_q) + P_c)`, the inner sum for a
/// chunk of directions one matrix product `[P_p; P_q; P_c] · [E_q(d₁) … E_q(d_J)]`.
/// Per direction this costs the plane's `L_p·L_q` lattice lines instead of all points:
/// the points fill a box shell `≈ 2t` lattice points thick, so the saving is about
/// `2t(L_p L_q + L_p L_g + L_q L_g)/(L_p L_q)`. Only the order of the sums changes.
struct Lines {
    /// Axis along which the lines run (the shared direction component).
    g: usize,
    /// The two plane axes, `q` the fast one.
    p: usize,
    q: usize,
    /// Lowest lattice index per axis over the points, and the index range's length.
    lo: [usize; 3],
    len: [usize; 3],
    /// Points of line `c = (l_p − lo_p) len_q + (l_q − lo_q)` are `start[c]..start[c + 1]`.
    start: Vec<usize>,
    /// `l_g − lo_g` per point, in line order.
    lg: Vec<u32>,
    /// `[A_p, A_q, A_g, B]` per point, in line order.
    data: Vec<[Complex64; 4]>,
    /// Groups of waves sharing `d_g`, in increasing order of its bits.
    groups: Vec<Vec<usize>>,
}

impl Lines {
    /// Lines along the axis with the cheapest separable sum for these waves, or `None`
    /// where one pass over the points per wave is cheaper (few waves, none sharing).
    fn plan(ff: &FarField, waves: &[([f64; 3], f64)]) -> Option<Self> {
        let n = ff.lattice.len();
        if n == 0 || waves.len() < 2 || n > u32::MAX as usize {
            return None;
        }
        let mut lo = [u32::MAX; 3];
        let mut hi = [0u32; 3];
        for l in &ff.lattice {
            for a in 0..3 {
                lo[a] = lo[a].min(l[a]);
                hi[a] = hi[a].max(l[a]);
            }
        }
        let len = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1);
        // cost in complex multiply-adds: one pass per wave (three per point: the table
        // product and the integrand) against 4 per point per group plus 3 per line per wave
        let direct = 3.0 * n as f64 * waves.len() as f64;
        let mut best: Option<(f64, usize, Vec<Vec<usize>>)> = None;
        for g in 0..3 {
            let mut groups: std::collections::BTreeMap<u64, Vec<usize>> = Default::default();
            for (w, (d, _)) in waves.iter().enumerate() {
                groups.entry(d[g].to_bits()).or_default().push(w);
            }
            let area = (len[0] * len[1] * len[2] / len[g]) as f64;
            let cost = 4.0 * n as f64 * groups.len() as f64
                + 3.0 * area * waves.len() as f64
                + 4.0 * n as f64;
            if cost < direct && best.as_ref().is_none_or(|b| cost < b.0) {
                best = Some((cost, g, groups.into_values().collect()));
            }
        }
        let (_, g, groups) = best?;
        let (p, q) = match g {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let lo = lo.map(|v| v as usize);
        let line = |l: &[u32; 3]| (l[p] as usize - lo[p]) * len[q] + (l[q] as usize - lo[q]);
        // counting sort by line, stable (points keep their order within a line)
        let mut start = vec![0usize; len[p] * len[q] + 1];
        for l in &ff.lattice {
            start[line(l) + 1] += 1;
        }
        for c in 0..len[p] * len[q] {
            start[c + 1] += start[c];
        }
        let mut next = start.clone();
        let mut order = vec![0u32; n];
        for (i, l) in ff.lattice.iter().enumerate() {
            let c = line(l);
            order[next[c]] = i as u32;
            next[c] += 1;
        }
        let lg = order
            .par_iter()
            .map(|&i| ff.lattice[i as usize][g] - lo[g] as u32)
            .collect();
        let data = order
            .par_iter()
            .map(|&i| {
                let i = i as usize;
                let (u, wc) = (ff.u[i], ff.wgrad_chi[i]);
                [u * wc[p], u * wc[q], u * wc[g], ff.wgrad_u_chi[i]]
            })
            .collect();
        Some(Self {
            g,
            p,
            q,
            lo,
            len,
            start,
            lg,
            data,
            groups,
        })
    }

    /// The line sums `[P_p, P_q, P_c]` of all lines for the shared components `vs`,
    /// `out[(c·vs.len() + j)·3 + m]` for line c and `d_g = vs[j]`: one pass over the
    /// points for all of `vs`, the groups innermost (contiguous, vectorisable).
    fn line_sums(&self, ff: &FarField, vs: &[f64]) -> Vec<Complex64> {
        let g = self.g;
        let nv = vs.len();
        let area = self.len[self.p] * self.len[self.q];
        let ik = Complex64::new(0.0, ff.k);
        // E_g(v_j, l) split into real and imaginary parts, j fastest
        let ys = &ff.lattice_coords[g][self.lo[g]..self.lo[g] + self.len[g]];
        let mut er = vec![0.0; ys.len() * nv];
        let mut ei = vec![0.0; ys.len() * nv];
        for (l, &y) in ys.iter().enumerate() {
            for (j, &v) in vs.iter().enumerate() {
                let e = Complex64::from_polar(1.0, -ff.k * v * y);
                er[l * nv + j] = e.re;
                ei[l * nv + j] = e.im;
            }
        }
        let zero = Complex64::new(0.0, 0.0);
        let mut out = vec![zero; area * nv * 3];
        out.par_chunks_mut(LINE_CHUNK * nv * 3)
            .enumerate()
            .for_each(|(ci, out)| {
                let mut sr = vec![0.0; 4 * nv];
                let mut si = vec![0.0; 4 * nv];
                for (cl, o) in out.chunks_mut(nv * 3).enumerate() {
                    let c = ci * LINE_CHUNK + cl;
                    sr.fill(0.0);
                    si.fill(0.0);
                    for i in self.start[c]..self.start[c + 1] {
                        let l = self.lg[i] as usize;
                        let (a, b) = (&er[l * nv..(l + 1) * nv], &ei[l * nv..(l + 1) * nv]);
                        for (m, x) in self.data[i].iter().enumerate() {
                            let (xr, xi) = (x.re, x.im);
                            let r = &mut sr[m * nv..(m + 1) * nv];
                            let im = &mut si[m * nv..(m + 1) * nv];
                            for j in 0..nv {
                                r[j] += a[j] * xr - b[j] * xi;
                                im[j] += a[j] * xi + b[j] * xr;
                            }
                        }
                    }
                    for (j, o) in o.chunks_exact_mut(3).enumerate() {
                        let s = |m: usize| Complex64::new(sr[m * nv + j], si[m * nv + j]);
                        o[0] = s(0);
                        o[1] = s(1);
                        o[2] = -ik * vs[j] * s(2) - s(3);
                    }
                }
            });
        out
    }

    /// The sums S of [`FarField::wave_sum`] for all waves.
    fn wave_sums(&self, ff: &FarField, waves: &[([f64; 3], f64)]) -> Vec<Complex64> {
        let (p, q) = (self.p, self.q);
        let (lp, lq) = (self.len[p], self.len[q]);
        let k = ff.k;
        let ik = Complex64::new(0.0, k);
        let yp = &ff.lattice_coords[p][self.lo[p]..self.lo[p] + lp];
        let yq = &ff.lattice_coords[q][self.lo[q]..self.lo[q] + lq];
        let one = Complex64::new(1.0, 0.0);
        let zero = Complex64::new(0.0, 0.0);
        let area = lp * lq;
        let mut out = vec![zero; waves.len()];
        for batch in self.groups.chunks(GROUP_BATCH) {
            let vs: Vec<f64> = batch.iter().map(|m| waves[m[0]].0[self.g]).collect();
            let sums = self.line_sums(ff, &vs);
            let nv = vs.len();
            let per_group: Vec<Vec<(usize, Complex64)>> = batch
                .par_iter()
                .enumerate()
                .map(|(jg, members)| {
                    // [P_p; P_q; P_c] of this group, row-major 3 len_p × len_q
                    let mut plane = vec![zero; 3 * area];
                    for c in 0..area {
                        for m in 0..3 {
                            plane[m * area + c] = sums[(c * nv + jg) * 3 + m];
                        }
                    }
                    let lhs = faer::MatRef::from_row_major_slice(&plane, 3 * lp, lq);
                    members
                        .par_chunks(GEMM_CHUNK)
                        .flat_map_iter(|chunk| {
                            let nj = chunk.len();
                            // columns E_q(d_j, ·)
                            let mut eq = Vec::with_capacity(lq * nj);
                            for &w in chunk {
                                let dq = waves[w].0[q];
                                eq.extend(
                                    yq.iter().map(|&y| Complex64::from_polar(1.0, -k * dq * y)),
                                );
                            }
                            let rhs = faer::MatRef::from_column_major_slice(&eq, lq, nj);
                            let mut r = faer::Mat::<Complex64>::zeros(3 * lp, nj);
                            faer::linalg::matmul::matmul(
                                r.as_mut(),
                                faer::Accum::Replace,
                                lhs,
                                rhs,
                                one,
                                faer::Par::Seq,
                            );
                            chunk
                                .iter()
                                .enumerate()
                                .map(|(j, &w)| {
                                    let (d, shift) = waves[w];
                                    let mut t = [zero; 3];
                                    for (ip, &y) in yp.iter().enumerate() {
                                        let e = Complex64::from_polar(1.0, -k * d[p] * y);
                                        for (m, tm) in t.iter_mut().enumerate() {
                                            *tm += e * r[(m * lp + ip, j)];
                                        }
                                    }
                                    let s = -ik * (d[p] * t[0] + d[q] * t[1]) + t[2];
                                    (w, Complex64::from_polar(1.0, -shift) * s)
                                })
                                .collect::<Vec<_>>()
                        })
                        .collect()
                })
                .collect();
            for (w, s) in per_group.into_iter().flatten() {
                out[w] = s;
            }
        }
        out
    }
}

/// Unit vector of SOFA (azimuth, elevation) in radians.
pub fn direction(azimuth: f64, elevation: f64) -> [f64; 3] {
    [
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    ]
}
