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
//! The concepts, one module each: the cutoff χ (`cutoff`), the evaluation of u∞ for one
//! or many directions (`eval`, with the separable sum of `lines`) and the storing of a
//! far field (`parts`).
//!
//! For a rigid plane (infinite baffle) y_a = p the domain is a half-space; with the image
//! `w = e^{−ik x̂·y} + e^{−ik x̂·y*}` (y* the mirror of y) ∂w/∂n = 0 on the plane, as is
//! ∂u/∂n, so the plane contributes nothing and χ need not fall off towards it.

mod cutoff;
mod eval;
mod lines;
mod parts;

use num_complex::Complex64;
use rayon::prelude::*;

use crate::error::{AcousticsError, Result};
use crate::grid::{Face, Grid};

pub use cutoff::Cutoff;
pub use parts::FarFieldParts;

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
}

/// Unit vector of SOFA (azimuth, elevation) in radians.
pub fn direction(azimuth: f64, elevation: f64) -> [f64; 3] {
    [
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    ]
}
