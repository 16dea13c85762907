//! 27-point stencil storage of Q1 operators on a structured node grid, and the Q1
//! (trilinear hexahedron) assembly of the PML-stretched Helmholtz operator.
//!
//! # Weak form
//! With the stretched equation of [`crate::grid`], `−∇·(Λ∇u) − k² S u = f`, S = s_x s_y s_z,
//! on the air domain Ω (grid minus tissue cells), u = 0 on the outer PML faces and
//! ∂u/∂n = −g on sound-hard and rigid faces (n out of Ω, see [`crate::source`]):
//!
//! ```text
//!   a(u, v) = ∫_Ω (Λ∇u·∇v − k² S u v) dx = ∫_Ω f v dx − ∮ g v ds     ∀ v,
//! ```
//!
//! a bilinear (not sesquilinear) form, so the matrix is complex symmetric. Λ and S are
//! taken constant per cell (cell mean of σ), so one cell's matrix is
//!
//! ```text
//!   A_e = Λ_x h (K₁⊗M₁⊗M₁) + Λ_y h (M₁⊗K₁⊗M₁) + Λ_z h (M₁⊗M₁⊗K₁) − k² S h³ (M₁⊗M₁⊗M₁),
//!   K₁ = [[1, −1], [−1, 1]],  M₁ = [[1/3, 1/6], [1/6, 1/3]]   (1-D, unit cell),
//! ```
//!
//! local node `d = dx + 2dy + 4dz`.
//!
//! # Mass blending (dispersion)
//! With tensor-product Q1 the discrete plane-wave relation separates:
//! `Σ_a K̂(ξ_a h)/M̂(ξ_a h) = k²` with the 1-D symbols K̂, M̂. The consistent mass gives
//! `K̂/M̂ = ξ²(1 + (ξh)²/12 + …)`, the lumped (trapezoid) one `ξ²(1 − (ξh)²/12 + …)`; their
//! average `M₁ = ½(M_cons + M_lump) = [[5/12, 1/12], [1/12, 5/12]]`, used in every factor
//! (blended quadrature, Ainsworth & Wajid 2010), cancels the (ξh)² term on each axis,
//! so the phase error is O((kh)⁴) in every direction instead of O((kh)²). The blend α
//! (0 = consistent, 1 = lumped, default ½) is a parameter ([`crate::helmholtz::SolverParams`]). Tissue cells contribute nothing (sound-hard by
//! construction). Every node's row then couples only to its 27 neighbours, stored as a
//! stencil `st[node·27 + s]`, `s = (ox+1) + 3(oy+1) + 9(oz+1)`. Inactive nodes (no air
//! cell, or Dirichlet) have zero rows and columns and are kept at zero.

use num_complex::Complex64;
use rayon::prelude::*;

use crate::grid::Grid;

/// A 27-point stencil operator on a node grid of `m` nodes per axis.
#[derive(Clone, Debug)]
pub struct Stencil {
    /// Nodes per axis.
    pub m: [usize; 3],
    /// Coefficients, 27 per node.
    pub st: Vec<Complex64>,
    /// Active nodes (unknowns).
    pub active: Vec<bool>,
}

/// The node grid and active mask an operator lives on (what restriction and
/// prolongation need of it).
pub trait NodeMask {
    /// Nodes per axis.
    fn nodes(&self) -> [usize; 3];
    /// Active flag of every node.
    fn active(&self) -> &[bool];
}

impl NodeMask for Stencil {
    fn nodes(&self) -> [usize; 3] {
        self.m
    }
    fn active(&self) -> &[bool] {
        &self.active
    }
}

/// Offset of stencil slot s as (ox, oy, oz) in −1..=1.
#[inline]
pub fn slot_offset(s: usize) -> [isize; 3] {
    [
        (s % 3) as isize - 1,
        ((s / 3) % 3) as isize - 1,
        (s / 9) as isize - 1,
    ]
}

/// Index offset of each stencil slot on a node grid of `m` nodes per axis (x fastest).
pub fn slot_strides(m: [usize; 3]) -> [isize; 27] {
    std::array::from_fn(|s| {
        let d = slot_offset(s);
        d[0] + (m[0] as isize) * (d[1] + (m[1] as isize) * d[2])
    })
}

/// Per-cell coefficients (Λ_x, Λ_y, Λ_z, k²S) of the stretched operator.
#[derive(Clone, Copy, Debug)]
pub struct CellCoeffs {
    /// Λ_x, Λ_y, Λ_z.
    pub lambda: [Complex64; 3],
    /// Mass coefficient k² S (possibly shifted).
    pub mass: Complex64,
}

/// The four 8×8 reference matrices (Kx, Ky, Kz, M) of a unit Q1 cube with the 1-D mass
/// blended as `(1−α) M_consistent + α M_lumped`.
fn templates(alpha: f64) -> [[[f64; 8]; 8]; 4] {
    let k1 = [[1.0, -1.0], [-1.0, 1.0]];
    let (d, o) = ((1.0 - alpha) / 3.0 + alpha / 2.0, (1.0 - alpha) / 6.0);
    let m1 = [[d, o], [o, d]];
    let mut t = [[[0.0; 8]; 8]; 4];
    for p in 0..8 {
        for q in 0..8 {
            let (px, py, pz) = (p & 1, (p >> 1) & 1, p >> 2);
            let (qx, qy, qz) = (q & 1, (q >> 1) & 1, q >> 2);
            t[0][p][q] = k1[px][qx] * m1[py][qy] * m1[pz][qz];
            t[1][p][q] = m1[px][qx] * k1[py][qy] * m1[pz][qz];
            t[2][p][q] = m1[px][qx] * m1[py][qy] * k1[pz][qz];
            t[3][p][q] = m1[px][qx] * m1[py][qy] * m1[pz][qz];
        }
    }
    t
}

/// The mass-blending correction `M_α − M₀` of a unit cell (blended minus consistent
/// mass), which a cut piece adds scaled by its air fraction ([`crate::cutcell`]).
pub fn mass_blend_correction(alpha: f64) -> [[f64; 8]; 8] {
    let (b, c) = (templates(alpha), templates(0.0));
    std::array::from_fn(|p| std::array::from_fn(|q| b[3][p][q] - c[3][p][q]))
}

/// Stretching factors s_j = 1 + iσ_j/ω of cell (i, j, k).
pub fn cell_stretch(grid: &Grid, idx: [usize; 3], omega: f64) -> [Complex64; 3] {
    let mut s = [Complex64::new(1.0, 0.0); 3];
    for a in 0..3 {
        s[a] = Complex64::new(1.0, grid.sigma_cell_mean(a, idx[a]) / omega);
    }
    s
}

/// Cell coefficients at wavenumber k with the mass term multiplied by `shift`
/// (1 for the operator itself, 1 + 0.5i for the complex-shifted-Laplacian preconditioner).
pub fn cell_coeffs(grid: &Grid, idx: [usize; 3], k: f64, shift: Complex64) -> CellCoeffs {
    let omega = k * grid.c;
    let s = cell_stretch(grid, idx, omega);
    let sp = s[0] * s[1] * s[2];
    CellCoeffs {
        lambda: [s[1] * s[2] / s[0], s[0] * s[2] / s[1], s[0] * s[1] / s[2]],
        mass: shift * k * k * sp,
    }
}

impl Stencil {
    /// Assembles the Q1 stencil of the stretched Helmholtz operator on `grid` at
    /// wavenumber k, mass term times `shift`. Deterministic, parallel over node planes.
    pub fn assemble(grid: &Grid, k: f64, shift: Complex64, blend: f64) -> Self {
        let active = grid.active_nodes();
        Self::assemble_with_active(grid, k, shift, active, blend)
    }

    /// As [`Stencil::assemble`] with a precomputed active-node mask.
    pub fn assemble_with_active(
        grid: &Grid,
        k: f64,
        shift: Complex64,
        active: Vec<bool>,
        blend: f64,
    ) -> Self {
        let t = templates(blend);
        let h = grid.h;
        let n = grid.n;
        let m = grid.nodes();
        let plane = m[0] * m[1];
        let mut st = vec![Complex64::new(0.0, 0.0); 27 * grid.node_count()];
        // coefficients of each air cell
        let coeffs: Vec<Option<CellCoeffs>> = (0..n[0] * n[1] * n[2])
            .into_par_iter()
            .map(|c| {
                if grid.tissue[c] {
                    None
                } else {
                    let i = c % n[0];
                    let j = (c / n[0]) % n[1];
                    let kk = c / (n[0] * n[1]);
                    Some(cell_coeffs(grid, [i, j, kk], k, shift))
                }
            })
            .collect();
        st.par_chunks_mut(27 * plane)
            .enumerate()
            .for_each(|(kz, chunk)| {
                for jy in 0..m[1] {
                    for ix in 0..m[0] {
                        let node = ix + m[0] * jy + plane * kz;
                        if !active[node] {
                            continue;
                        }
                        let row = &mut chunk[27 * (ix + m[0] * jy)..27 * (ix + m[0] * jy + 1)];
                        // the 8 cells around the node
                        for cd in 0..8 {
                            let (cx, cy, cz) = (cd & 1, (cd >> 1) & 1, cd >> 2);
                            // cell index = node index − 1 + c
                            if (ix + cx == 0 || ix + cx > n[0])
                                || (jy + cy == 0 || jy + cy > n[1])
                                || (kz + cz == 0 || kz + cz > n[2])
                            {
                                continue;
                            }
                            let (ci, cj, ck) = (ix + cx - 1, jy + cy - 1, kz + cz - 1);
                            let Some(cc) = coeffs[ci + n[0] * (cj + n[1] * ck)] else {
                                continue;
                            };
                            // local index of this node in the cell
                            let p = (1 - cx) + 2 * (1 - cy) + 4 * (1 - cz);
                            for q in 0..8 {
                                let (qx, qy, qz) = (q & 1, (q >> 1) & 1, q >> 2);
                                // neighbour offset = (cell corner q) − (node)
                                let ox = (ci + qx) as isize - ix as isize;
                                let oy = (cj + qy) as isize - jy as isize;
                                let oz = (ck + qz) as isize - kz as isize;
                                let s = ((ox + 1) + 3 * (oy + 1) + 9 * (oz + 1)) as usize;
                                let v = cc.lambda[0] * (h * t[0][p][q])
                                    + cc.lambda[1] * (h * t[1][p][q])
                                    + cc.lambda[2] * (h * t[2][p][q])
                                    - cc.mass * (h * h * h * t[3][p][q]);
                                row[s] += v;
                            }
                        }
                    }
                }
            });
        let mut out = Self { m, st, active };
        out.zero_inactive_columns();
        out
    }

    /// Sets coefficients pointing to inactive nodes to zero.
    pub fn zero_inactive_columns(&mut self) {
        let m = self.m;
        let plane = m[0] * m[1];
        let active = &self.active;
        self.st
            .par_chunks_mut(27 * plane)
            .enumerate()
            .for_each(|(kz, chunk)| {
                for jy in 0..m[1] {
                    for ix in 0..m[0] {
                        let row = &mut chunk[27 * (ix + m[0] * jy)..27 * (ix + m[0] * jy + 1)];
                        for (s, v) in row.iter_mut().enumerate() {
                            if *v == Complex64::new(0.0, 0.0) {
                                continue;
                            }
                            let o = slot_offset(s);
                            let (x, y, z) =
                                (ix as isize + o[0], jy as isize + o[1], kz as isize + o[2]);
                            let inside = x >= 0
                                && y >= 0
                                && z >= 0
                                && (x as usize) < m[0]
                                && (y as usize) < m[1]
                                && (z as usize) < m[2];
                            if !inside
                                || !active[x as usize + m[0] * (y as usize + m[1] * z as usize)]
                            {
                                *v = Complex64::new(0.0, 0.0);
                            }
                        }
                    }
                }
            });
    }

    /// Total number of nodes.
    pub fn len(&self) -> usize {
        self.m[0] * self.m[1] * self.m[2]
    }

    /// Whether the grid has no nodes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of active nodes (unknowns).
    pub fn unknowns(&self) -> usize {
        self.active.iter().filter(|&&a| a).count()
    }

    /// y = A x (inactive entries of y set to zero). Parallel over z planes, deterministic.
    pub fn apply(&self, x: &[Complex64], y: &mut [Complex64]) {
        self.apply_impl(x, None, y);
    }

    /// r = b − A x.
    pub fn residual(&self, x: &[Complex64], b: &[Complex64], r: &mut [Complex64]) {
        self.apply_impl(x, Some(b), r);
    }

    fn apply_impl(&self, x: &[Complex64], b: Option<&[Complex64]>, y: &mut [Complex64]) {
        let m = self.m;
        let plane = m[0] * m[1];
        let off = slot_strides(m);
        let st = &self.st;
        let active = &self.active;
        y.par_chunks_mut(plane).enumerate().for_each(|(kz, yp)| {
            for jy in 0..m[1] {
                for ix in 0..m[0] {
                    let n = ix + m[0] * jy + plane * kz;
                    let l = ix + m[0] * jy;
                    if !active[n] {
                        yp[l] = Complex64::new(0.0, 0.0);
                        continue;
                    }
                    let row = &st[27 * n..27 * n + 27];
                    let mut acc = Complex64::new(0.0, 0.0);
                    let interior = ix > 0
                        && jy > 0
                        && kz > 0
                        && ix + 1 < m[0]
                        && jy + 1 < m[1]
                        && kz + 1 < m[2];
                    if interior {
                        for s in 0..27 {
                            let idx = (n as isize + off[s]) as usize;
                            acc += row[s] * x[idx];
                        }
                    } else {
                        for s in 0..27 {
                            if row[s] == Complex64::new(0.0, 0.0) {
                                continue;
                            }
                            let idx = (n as isize + off[s]) as usize;
                            acc += row[s] * x[idx];
                        }
                    }
                    yp[l] = match b {
                        Some(b) => b[n] - acc,
                        None => acc,
                    };
                }
            }
        });
    }

    /// The active rows as (row, col, value) triplets over a compact numbering
    /// `map[node] = unknown index` (usize::MAX for inactive nodes).
    pub fn triplets(&self) -> (Vec<usize>, Vec<(usize, usize, Complex64)>) {
        let mut map = vec![usize::MAX; self.len()];
        let mut cnt = 0;
        for (n, &a) in self.active.iter().enumerate() {
            if a {
                map[n] = cnt;
                cnt += 1;
            }
        }
        let m = self.m;
        let mut trip = Vec::new();
        for n in 0..self.len() {
            if !self.active[n] {
                continue;
            }
            let ix = n % m[0];
            let jy = (n / m[0]) % m[1];
            let kz = n / (m[0] * m[1]);
            for s in 0..27 {
                let v = self.st[27 * n + s];
                if v == Complex64::new(0.0, 0.0) {
                    continue;
                }
                let o = slot_offset(s);
                let nb = (ix as isize + o[0]) as usize
                    + m[0] * ((jy as isize + o[1]) as usize + m[1] * (kz as isize + o[2]) as usize);
                trip.push((map[n], map[nb], v));
            }
        }
        (map, trip)
    }
}
