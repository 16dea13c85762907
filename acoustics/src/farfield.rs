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

    /// χ and ∇χ at y.
    pub fn eval(&self, y: [f64; 3]) -> (f64, [f64; 3]) {
        let mut v = [1.0; 3];
        let mut d = [0.0; 3];
        for a in 0..3 {
            if y[a] > self.inner_max[a] && !self.flat[a][1] {
                let w = self.outer_max[a] - self.inner_max[a];
                let (s, ds) = step((y[a] - self.inner_max[a]) / w);
                v[a] = s;
                d[a] = ds / w;
            } else if y[a] < self.inner_min[a] && !self.flat[a][0] {
                let w = self.inner_min[a] - self.outer_min[a];
                let (s, ds) = step((self.inner_min[a] - y[a]) / w);
                v[a] = s;
                d[a] = -ds / w;
            }
        }
        let chi = v[0] * v[1] * v[2];
        let g = [d[0] * v[1] * v[2], v[0] * d[1] * v[2], v[0] * v[1] * d[2]];
        (chi, g)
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
    lattice_coords: [Vec<f64>; 3],
}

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
        let cells: Vec<usize> = (0..n[0] * n[1] * n[2]).collect();
        let per: Vec<Vec<QuadPoint>> = cells
            .par_chunks(4096)
            .map(|chunk| {
                let mut out = Vec::new();
                for &c in chunk {
                    if grid.tissue[c] {
                        continue;
                    }
                    let i = c % n[0];
                    let j = (c / n[0]) % n[1];
                    let kk = c / (n[0] * n[1]);
                    let p0 = grid.node_position(i, j, kk);
                    // quick reject: cell centre test on ∇χ at its corners' extent
                    let mut any = false;
                    for d in 0..8 {
                        let t = [gp[d & 1], gp[(d >> 1) & 1], gp[d >> 2]];
                        let y = [p0[0] + h * t[0], p0[1] + h * t[1], p0[2] + h * t[2]];
                        let (_, gc) = cutoff.eval(y);
                        if gc.iter().any(|&v| v != 0.0) {
                            any = true;
                            break;
                        }
                    }
                    if !any {
                        continue;
                    }
                    let mut un = [Complex64::new(0.0, 0.0); 8];
                    for (d, v) in un.iter_mut().enumerate() {
                        *v = u[grid.node_index(i + (d & 1), j + ((d >> 1) & 1), kk + (d >> 2))];
                    }
                    for d in 0..8 {
                        let t = [gp[d & 1], gp[(d >> 1) & 1], gp[d >> 2]];
                        let y = [p0[0] + h * t[0], p0[1] + h * t[1], p0[2] + h * t[2]];
                        let (_, gc) = cutoff.eval(y);
                        if gc.iter().all(|&v| v == 0.0) {
                            continue;
                        }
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
                        let li = [
                            (2 * i + (d & 1)) as u32,
                            (2 * j + ((d >> 1) & 1)) as u32,
                            (2 * kk + (d >> 2)) as u32,
                        ];
                        out.push((y, wg, uq, gd, li));
                    }
                }
                out
            })
            .collect();
        let mut ff = FarField {
            k,
            points: Vec::new(),
            wgrad_chi: Vec::new(),
            u: Vec::new(),
            wgrad_u_chi: Vec::new(),
            mirror,
            lattice: Vec::new(),
            lattice_coords: [0, 1, 2].map(|a| {
                (0..2 * n[a])
                    .map(|l| grid.origin[a] + h * ((l / 2) as f64 + gp[l % 2]))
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

    /// u∞ in direction x̂ (unit vector).
    pub fn eval(&self, xhat: [f64; 3]) -> Complex64 {
        let k = self.k;
        let ik = Complex64::new(0.0, k);
        let mut dirs = vec![(xhat, [0.0f64; 3])];
        if let Some((a, p)) = self.mirror {
            // w₂(y) = e^{−ik x̂·y*}, y* = y − 2(y_a − p)e_a ⇒ x̂·y* = (Rx̂)·y + 2 p x̂_a
            let mut r = xhat;
            r[a] = -r[a];
            let mut shift = [0.0; 3];
            shift[a] = 2.0 * p * xhat[a];
            dirs.push((r, shift));
        }
        let mut total = Complex64::new(0.0, 0.0);
        for (d, sh) in &dirs {
            let phase0 = Complex64::from_polar(1.0, -k * (sh[0] + sh[1] + sh[2]));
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
            total += phase0 * parts.iter().sum::<Complex64>();
        }
        -total / (4.0 * std::f64::consts::PI)
    }

    /// u∞ for many directions.
    pub fn eval_many(&self, dirs: &[[f64; 3]]) -> Vec<Complex64> {
        dirs.iter().map(|&d| self.eval(d)).collect()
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

/// Unit vector of SOFA (azimuth, elevation) in radians.
pub fn direction(azimuth: f64, elevation: f64) -> [f64; 3] {
    [
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    ]
}
