//! The cut-cell Helmholtz system: assembly, its application, and the two-level
//! preconditioner that puts the node copies on top of the lattice multigrid.
//!
//! # Assembly
//! Template cells (air, away from cut cells and doubled nodes) use the lattice stencil of
//! [`crate::stencil`]. A piece P of a special cell adds
//!
//! ```text
//!   A_P = h Σ_a Λ_a K_a(P) − k² S h³ (M(P) + f_P (M_α − M₀)),
//! ```
//!
//! K_a, M the exact reference matrices of P's moments ([`super::quadrature::piece_matrices`]),
//! f_P its air fraction, M_α − M₀ the mass-blending correction of a full cell
//! ([`crate::stencil`], "Mass blending"), scaled by the air the piece holds. Entries
//! between two primary unknowns go into the lattice stencil; entries that involve an
//! extra copy go into a sparse matrix E beside it: `A = [A_ll A_le; A_el A_ee]`.
//!
//! # Preconditioner
//! One V-cycle of the shifted operator M_β (as [`crate::multigrid`]) whose finest level is
//! the full system with copies: damped Jacobi on all unknowns; the residual is *folded*
//! onto the lattice (each extra copy's residual added to its node: restriction Pᵀ with
//! P = [I; C] P_l, C the copy → node map) and restricted; the coarse levels are the
//! Galerkin hierarchy of the folded operator Cᵀ-summed (a lattice operator that ignores
//! the doubling, which coarse grids cannot resolve anyway); the correction is prolonged to
//! the nodes and copied to their copies.

use num_complex::{Complex, Complex64};
use rayon::prelude::*;

use super::geometry::CutGeometry;
use super::quadrature::piece_matrices;
use crate::error::{AcousticsError, Result};
use crate::grid::Grid;
use crate::multigrid::{coarse_of, galerkin, prolong_add, restrict, Multigrid};
use crate::stencil::{cell_coeffs, mass_blend_correction, NodeMask, Stencil};
use crate::stencil_classes::{convert, convert_into, ClassStencil, Real};

/// Matrix entries (row, column, value) outside the lattice stencil.
pub type Triplets = Vec<(usize, usize, Complex64)>;

/// Sparse rows of the entries that involve an extra copy.
#[derive(Clone, Debug)]
pub struct SparseRows<F: Real> {
    rows: Vec<usize>,
    ptr: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<Complex<F>>,
}

impl<F: Real> SparseRows<F> {
    fn from_triplets(mut t: Vec<(usize, usize, Complex64)>) -> Self {
        t.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut out = Self {
            rows: Vec::new(),
            ptr: vec![0],
            cols: Vec::new(),
            vals: Vec::new(),
        };
        let mut acc: Option<(usize, usize, Complex64)> = None;
        let push = |o: &mut Self, (r, c, v): (usize, usize, Complex64)| {
            if o.rows.last() != Some(&r) {
                if !o.rows.is_empty() {
                    o.ptr.push(o.cols.len());
                }
                o.rows.push(r);
            }
            o.cols.push(c);
            o.vals.push(convert(v));
        };
        for e in t {
            acc = match acc {
                Some(a) if a.0 == e.0 && a.1 == e.1 => Some((a.0, a.1, a.2 + e.2)),
                Some(a) => {
                    push(&mut out, a);
                    Some(e)
                }
                None => Some(e),
            };
        }
        if let Some(a) = acc {
            push(&mut out, a);
        }
        if !out.rows.is_empty() {
            out.ptr.push(out.cols.len());
        }
        out
    }

    /// (E x) on its rows, in `out` (one value per row).
    fn products(&self, x: &[Complex<F>], out: &mut [Complex<F>]) {
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let mut acc = Complex::new(F::zero(), F::zero());
            for e in self.ptr[i]..self.ptr[i + 1] {
                acc = acc + self.vals[e] * x[self.cols[e]];
            }
            *o = acc;
        });
    }

    fn diagonal(&self, row: usize) -> Complex<F> {
        match self.rows.binary_search(&row) {
            Ok(i) => (self.ptr[i]..self.ptr[i + 1])
                .find(|&e| self.cols[e] == row)
                .map_or(Complex::new(F::zero(), F::zero()), |e| self.vals[e]),
            Err(_) => Complex::new(F::zero(), F::zero()),
        }
    }
}

/// The cut-cell system `[A_ll A_le; A_el A_ee]`: the lattice stencil over the node grid
/// (primaries) and the sparse rows of the entries with extra copies.
pub struct CutSystem<F: Real> {
    lattice: ClassStencil<F>,
    extra: SparseRows<F>,
    nl: usize,
    n: usize,
    /// 1/diagonal of the extra rows.
    inv_diag_extra: Vec<Complex<F>>,
    ex: Vec<Complex<F>>,
    bl: Vec<Complex<F>>,
}

/// Lattice node of an unknown (a copy's node for an extra copy).
fn node_of(geo: &CutGeometry, nl: usize, d: usize) -> usize {
    if d < nl {
        d
    } else {
        geo.extra_node[d - nl]
    }
}

/// The active unknowns that unknown d stands for, with weights: itself, the two of its
/// constraint ([`CutGeometry::constraints`]), or none (inactive).
pub fn expand(geo: &CutGeometry, nl: usize, d: usize) -> Vec<(usize, f64)> {
    if let Some(c) = geo.constraint(d) {
        c.to_vec()
    } else if geo.dof_active(nl, d) && geo.active[node_of(geo, nl, d)] {
        vec![(d, 1.0)]
    } else {
        Vec::new()
    }
}

/// Assembles the system at wavenumber k with the mass term × `shift`: the lattice stencil
/// and the triplets that involve extra copies; with `fold`, every copy is its node
/// (the folded operator of the coarse levels) and there are no triplets.
pub fn assemble(
    grid: &Grid,
    geo: &CutGeometry,
    k: f64,
    shift: Complex64,
    blend: f64,
    fold: bool,
) -> Result<(Stencil, Triplets)> {
    let nl = grid.node_count();
    let mut template = grid.clone();
    for c in 0..template.tissue.len() {
        template.tissue[c] = geo.solid[c] || geo.special_of[c] != u32::MAX;
    }
    let mut st = Stencil::assemble_with_active(&template, k, shift, geo.active.clone(), blend);
    drop(template);
    let h = grid.h;
    let corr = mass_blend_correction(blend);
    let m = grid.nodes();
    let n = grid.n;
    let mut trip = Vec::new();
    for sc in &geo.specials {
        let idx = [
            sc.cell % n[0],
            (sc.cell / n[0]) % n[1],
            sc.cell / (n[0] * n[1]),
        ];
        if (0..3).any(|a| grid.sigma_cell_mean(a, idx[a]) != 0.0) {
            return Err(AcousticsError::Mesh(format!(
                "cut cell {idx:?} lies in the PML: the surface must stay in the physical region"
            )));
        }
        let cc = cell_coeffs(grid, idx, k, shift);
        for piece in &sc.pieces {
            let t = piece_matrices(&piece.moments);
            let terms: [Vec<(usize, f64)>; 8] =
                std::array::from_fn(|p| expand(geo, nl, piece.dofs[p]));
            for p in 0..8 {
                for q in 0..8 {
                    let a = cc.lambda[0] * (h * t[0][p][q])
                        + cc.lambda[1] * (h * t[1][p][q])
                        + cc.lambda[2] * (h * t[2][p][q])
                        - cc.mass * (h * h * h * (t[3][p][q] + piece.air_fraction * corr[p][q]));
                    for &(dp, wp) in &terms[p] {
                        let np = node_of(geo, nl, dp);
                        for &(dq, wq) in &terms[q] {
                            let nq = node_of(geo, nl, dq);
                            let v = a * (wp * wq);
                            let pi = [np % m[0], (np / m[0]) % m[1], np / (m[0] * m[1])];
                            let qi = [nq % m[0], (nq / m[0]) % m[1], nq / (m[0] * m[1])];
                            let o: [isize; 3] =
                                std::array::from_fn(|a| qi[a] as isize - pi[a] as isize);
                            let near = o.iter().all(|v| v.abs() <= 1);
                            if near && (fold || (dp < nl && dq < nl)) {
                                let slot = ((o[0] + 1) + 3 * (o[1] + 1) + 9 * (o[2] + 1)) as usize;
                                st.st[27 * np + slot] += v;
                            } else if !fold {
                                trip.push((dp, dq, v));
                            }
                            // folded: couplings beyond the 27-point stencil (from a
                            // constraint's extrapolation) are left out of the coarse levels
                        }
                    }
                }
            }
        }
    }
    Ok((st, trip))
}

impl<F: Real> CutSystem<F> {
    /// The system from an assembled lattice stencil and the extra triplets.
    pub fn new(lattice: &Stencil, trip: Vec<(usize, usize, Complex64)>, extra: usize) -> Self {
        let nl = lattice.len();
        let rows = SparseRows::<F>::from_triplets(trip);
        let inv_diag_extra = (0..extra)
            .map(|e| {
                let d = rows.diagonal(nl + e);
                if d.norm_sqr() > F::zero() {
                    Complex::new(F::one(), F::zero()) / d
                } else {
                    Complex::new(F::zero(), F::zero())
                }
            })
            .collect();
        let nr = rows.rows.len();
        Self {
            lattice: ClassStencil::from_stencil(lattice),
            extra: rows,
            nl,
            n: nl + extra,
            inv_diag_extra,
            ex: vec![Complex::new(F::zero(), F::zero()); nr],
            bl: vec![Complex::new(F::zero(), F::zero()); nl],
        }
    }

    /// Unknowns (active lattice nodes and active extra copies: an inactive copy has no
    /// diagonal).
    pub fn unknowns(&self) -> usize {
        let extra = self
            .inv_diag_extra
            .iter()
            .filter(|d| d.norm_sqr() > F::zero())
            .count();
        self.lattice.unknowns() + extra
    }

    /// Length of a vector of this system.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the system has no vector entries.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// y = A x.
    pub fn apply(&mut self, x: &[Complex<F>], y: &mut [Complex<F>]) {
        let nl = self.nl;
        self.lattice.apply(&x[..nl], &mut y[..nl]);
        y[nl..]
            .iter_mut()
            .for_each(|v| *v = Complex::new(F::zero(), F::zero()));
        self.extra.products(x, &mut self.ex);
        for (i, &r) in self.extra.rows.iter().enumerate() {
            y[r] = y[r] + self.ex[i];
        }
    }

    /// r = b − A x.
    pub fn residual(&mut self, x: &[Complex<F>], b: &[Complex<F>], r: &mut [Complex<F>]) {
        let nl = self.nl;
        self.lattice.residual(&x[..nl], &b[..nl], &mut r[..nl]);
        r[nl..].copy_from_slice(&b[nl..]);
        self.extra.products(x, &mut self.ex);
        for (i, &row) in self.extra.rows.iter().enumerate() {
            r[row] = r[row] - self.ex[i];
        }
    }

    /// The first damped Jacobi step from x = 0, `x_next = ω D⁻¹ b`: [`Self::jacobi_step`]
    /// with a zero x, without the product A·0.
    fn jacobi_from_zero(&self, b: &[Complex<F>], omega: f64, x_next: &mut [Complex<F>]) {
        let nl = self.nl;
        self.lattice
            .jacobi_from_zero(&b[..nl], omega, &mut x_next[..nl]);
        let w = F::of(omega);
        for e in 0..self.n - nl {
            x_next[nl + e] = self.inv_diag_extra[e] * b[nl + e] * w;
        }
    }

    /// One damped Jacobi step `x_next = x + ω D⁻¹ (b − A x)` over all unknowns.
    fn jacobi_step(
        &mut self,
        x: &[Complex<F>],
        b: &[Complex<F>],
        omega: f64,
        x_next: &mut [Complex<F>],
    ) {
        let nl = self.nl;
        self.extra.products(x, &mut self.ex);
        self.bl.copy_from_slice(&b[..nl]);
        for (i, &row) in self.extra.rows.iter().enumerate() {
            if row < nl {
                self.bl[row] = self.bl[row] - self.ex[i];
            }
        }
        self.lattice
            .jacobi_step(&x[..nl], &self.bl, omega, &mut x_next[..nl]);
        let w = F::of(omega);
        for e in 0..self.n - nl {
            x_next[nl + e] = x[nl + e] + self.inv_diag_extra[e] * b[nl + e] * w;
        }
        for (i, &row) in self.extra.rows.iter().enumerate() {
            if row >= nl {
                let e = row - nl;
                x_next[row] = x_next[row] - self.inv_diag_extra[e] * self.ex[i] * w;
            }
        }
    }
}

/// A node grid's mask of active primaries (what restriction and prolongation see).
struct Mask {
    m: [usize; 3],
    active: Vec<bool>,
}

impl NodeMask for Mask {
    fn nodes(&self) -> [usize; 3] {
        self.m
    }
    fn active(&self) -> &[bool] {
        &self.active
    }
}

/// One level of the preconditioner with node copies: the shifted system and its vectors.
struct CutLevel<F: Real> {
    sys: CutSystem<F>,
    mask: Mask,
    extra_node: Vec<usize>,
    x: Vec<Complex<F>>,
    b: Vec<Complex<F>>,
    r: Vec<Complex<F>>,
}

/// Transfer between a level with copies and the next coarser one: the trilinear
/// prolongation between primaries (structured), corrected where a copy is involved:
/// `P = P_l + Σ (f, c, w)`. A fine unknown f takes from coarse node N (trilinear weight
/// w) the copy of N whose air holds f's representative point (`CutGeometry::locate_in_cell`
/// on the coarse grid): the fine copies of each side of a wall interpolate from coarse
/// copies of the same side, so the coarse levels can correct a jump across the wall.
struct Transfer {
    corrections: Vec<(usize, usize, f64)>,
}

impl Transfer {
    fn new(fine_grid: &Grid, fine: &CutGeometry, coarse_grid: &Grid, coarse: &CutGeometry) -> Self {
        let (nlf, nlc) = (fine_grid.node_count(), coarse_grid.node_count());
        let (mf, mc) = (fine_grid.nodes(), coarse_grid.nodes());
        // a representative air point of every unknown of a special piece
        let mut point: std::collections::HashMap<usize, [f64; 3]> =
            std::collections::HashMap::new();
        for sc in &fine.specials {
            for piece in &sc.pieces {
                for &d in &piece.dofs {
                    point.entry(d).or_insert(piece.point);
                }
            }
        }
        // candidates: every fine copy, and the primaries around doubled coarse nodes
        let mut cand: Vec<usize> = (nlf..nlf + fine.extra()).collect();
        for &nc in &coarse.extra_node {
            let c = [nc % mc[0], (nc / mc[0]) % mc[1], nc / (mc[0] * mc[1])];
            for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let f = [
                            2 * c[0] as i64 + dx,
                            2 * c[1] as i64 + dy,
                            2 * c[2] as i64 + dz,
                        ];
                        if (0..3).all(|a| f[a] >= 0 && f[a] < mf[a] as i64) {
                            cand.push(
                                f[0] as usize + mf[0] * (f[1] as usize + mf[1] * f[2] as usize),
                            );
                        }
                    }
                }
            }
        }
        cand.sort_unstable();
        cand.dedup();
        let corrections: Vec<(usize, usize, f64)> = cand
            .par_iter()
            .flat_map_iter(|&f| {
                let node = node_of(fine, nlf, f);
                let mut out = Vec::new();
                if !fine.dof_active(nlf, f) || !fine.active[node] {
                    return out;
                }
                let ni = [node % mf[0], (node / mf[0]) % mf[1], node / (mf[0] * mf[1])];
                let x = point
                    .get(&f)
                    .copied()
                    .unwrap_or_else(|| fine_grid.node_position(ni[0], ni[1], ni[2]));
                let (kx, wx, nx) = coarse_of(ni[0]);
                let (ky, wy, ny) = coarse_of(ni[1]);
                let (kz, wz, nz) = coarse_of(ni[2]);
                for az in 0..nz {
                    for ay in 0..ny {
                        for ax in 0..nx {
                            let cn = [kx[ax], ky[ay], kz[az]];
                            let nc = cn[0] + mc[0] * (cn[1] + mc[1] * cn[2]);
                            if !coarse.active[nc] {
                                continue;
                            }
                            let w = wx[ax] * wy[ay] * wz[az];
                            // the coarse cell with corner N that holds x
                            let cell: [usize; 3] = std::array::from_fn(|a| {
                                let t =
                                    ((x[a] - coarse_grid.origin[a]) / coarse_grid.h).floor() as i64;
                                t.clamp(cn[a] as i64 - 1, cn[a] as i64)
                                    .clamp(0, coarse_grid.n[a] as i64 - 1)
                                    as usize
                            });
                            let corner = (0..3).map(|a| (cn[a] - cell[a]) << a).sum::<usize>();
                            let matched = match coarse.locate_in_cell(coarse_grid, x, cell) {
                                Ok(Some((sp, piece)))
                                    if (0..3).all(|a| cn[a] >= cell[a] && cn[a] <= cell[a] + 1) =>
                                {
                                    coarse.specials[sp].pieces[piece].dofs[corner]
                                }
                                _ => nc,
                            };
                            let matched = if coarse.dof_active(nlc, matched) {
                                matched
                            } else {
                                nc
                            };
                            let default = (f < nlf).then_some(nc);
                            if Some(matched) != default {
                                if let Some(d) = default {
                                    out.push((f, d, -w));
                                }
                                out.push((f, matched, w));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        Self { corrections }
    }

    fn restrict<F: Real>(&self, fine: &CutLevel<F>, coarse: &mut CutLevel<F>) {
        let (nlf, nlc) = (fine.mask.active.len(), coarse.mask.active.len());
        restrict(
            &fine.mask,
            &coarse.mask,
            &fine.r[..nlf],
            &mut coarse.b[..nlc],
        );
        let zero = Complex::new(F::zero(), F::zero());
        coarse.b[nlc..].iter_mut().for_each(|v| *v = zero);
        for &(f, c, w) in &self.corrections {
            coarse.b[c] = coarse.b[c] + fine.r[f] * F::of(w);
        }
    }

    fn prolong_add<F: Real>(&self, coarse: &CutLevel<F>, fine: &mut CutLevel<F>) {
        let (nlf, nlc) = (fine.mask.active.len(), coarse.mask.active.len());
        prolong_add(
            &fine.mask,
            &coarse.mask,
            &coarse.x[..nlc],
            &mut fine.x[..nlf],
        );
        for &(f, c, w) in &self.corrections {
            fine.x[f] = fine.x[f] + coarse.x[c] * F::of(w);
        }
    }
}

/// The preconditioner of the module doc: V-cycle levels with node copies (the surface
/// cut again on grids of spacing 2h, 4h, … while the grid coarsens and the surface stays
/// inside the physical region), then the lattice multigrid of the last such level's
/// folded operator.
pub struct CutPreconditioner<F: Real> {
    levels: Vec<CutLevel<F>>,
    transfers: Vec<Transfer>,
    coarse: Multigrid<F>,
    omega: f64,
    pre: usize,
    post: usize,
    rl: Vec<Complex<F>>,
    rc: Vec<Complex<F>>,
    ec: Vec<Complex<F>>,
}

/// Levels with copies at most (the fine one included).
const MAX_CUT_LEVELS: usize = 4;

impl<F: Real> CutPreconditioner<F> {
    /// Builds the hierarchy of the shifted operator (mass × `shift`) at wavenumber k.
    pub fn new(
        grid: &Grid,
        geo: &CutGeometry,
        k: f64,
        shift: Complex64,
        blend: f64,
        mg: crate::multigrid::MgParams,
    ) -> Result<Self> {
        // the grids and geometries of the levels with copies
        let mut coarse_levels: Vec<(Grid, CutGeometry)> = Vec::new();
        while coarse_levels.len() + 1 < MAX_CUT_LEVELS {
            let last = coarse_levels.last().map_or(grid, |l| &l.0);
            let Some(mut g) = last.coarsened() else { break };
            // the last level must still coarsen once for the lattice multigrid
            if g.coarsened().is_none() {
                break;
            }
            let Ok(gc) = geo.recut(&g) else { break };
            g.tissue.copy_from_slice(&gc.solid);
            coarse_levels.push((g, gc));
        }
        let all: Vec<(&Grid, &CutGeometry)> = std::iter::once((grid, geo))
            .chain(coarse_levels.iter().map(|(g, c)| (g, c)))
            .collect();
        let mut levels = Vec::new();
        let zero = Complex::new(F::zero(), F::zero());
        for &(g, c) in &all {
            let (lat, trip) = assemble(g, c, k, shift, blend, false)?;
            let sys = CutSystem::<F>::new(&lat, trip, c.extra());
            drop(lat);
            let n = sys.len();
            levels.push(CutLevel {
                sys,
                mask: Mask {
                    m: g.nodes(),
                    active: c.active.clone(),
                },
                extra_node: c.extra_node.clone(),
                x: vec![zero; n],
                b: vec![zero; n],
                r: vec![zero; n],
            });
        }
        let transfers = all
            .windows(2)
            .map(|w| Transfer::new(w[0].0, w[0].1, w[1].0, w[1].1))
            .collect();
        let (g, c) = *all.last().unwrap();
        let (folded, _) = assemble(g, c, k, shift, blend, true)?;
        let coarse_op = galerkin(&folded);
        drop(folded);
        let (omega, pre, post) = (mg.omega, mg.pre, mg.post);
        let coarse = Multigrid::<F>::new(coarse_op, mg)?;
        let nc = coarse.finest().nodes().iter().product();
        Ok(Self {
            rl: vec![zero; g.node_count()],
            rc: vec![zero; nc],
            ec: vec![zero; nc],
            levels,
            transfers,
            coarse,
            omega,
            pre,
            post,
        })
    }

    /// Unknowns per level (the levels with copies count them).
    pub fn level_unknowns(&self) -> Vec<usize> {
        self.levels
            .iter()
            .map(|l| l.sys.unknowns())
            .chain(self.coarse.level_unknowns())
            .collect()
    }

    /// z ≈ M_β⁻¹ r.
    pub fn apply(&mut self, r: &[Complex64], z: &mut [Complex64]) {
        convert_into(r, &mut self.levels[0].b);
        self.vcycle(0);
        convert_into(&self.levels[0].x, z);
    }

    fn smooth(level: &mut CutLevel<F>, steps: usize, omega: f64) {
        for _ in 0..steps {
            level
                .sys
                .jacobi_step(&level.x, &level.b, omega, &mut level.r);
            std::mem::swap(&mut level.x, &mut level.r);
        }
    }

    fn vcycle(&mut self, l: usize) {
        let zero = Complex::new(F::zero(), F::zero());
        let (omega, pre, post) = (self.omega, self.pre, self.post);
        {
            let lev = &mut self.levels[l];
            if pre > 0 {
                lev.sys.jacobi_from_zero(&lev.b, omega, &mut lev.x);
                Self::smooth(lev, pre - 1, omega);
            } else {
                lev.x.iter_mut().for_each(|v| *v = zero);
            }
            lev.sys.residual(&lev.x, &lev.b, &mut lev.r);
        }
        if l + 1 < self.levels.len() {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            self.transfers[l].restrict(&fine[l], &mut coarse[0]);
            self.vcycle(l + 1);
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            self.transfers[l].prolong_add(&coarse[0], &mut fine[l]);
        } else {
            // fold the copies onto their nodes, the lattice multigrid, unfold
            let lev = &mut self.levels[l];
            let nl = self.rl.len();
            self.rl.copy_from_slice(&lev.r[..nl]);
            for (e, &node) in lev.extra_node.iter().enumerate() {
                self.rl[node] = self.rl[node] + lev.r[nl + e];
            }
            restrict(&lev.mask, self.coarse.finest(), &self.rl, &mut self.rc);
            self.coarse.apply_native(&self.rc, &mut self.ec);
            self.rl.iter_mut().for_each(|v| *v = zero);
            prolong_add(&lev.mask, self.coarse.finest(), &self.ec, &mut self.rl);
            for i in 0..nl {
                lev.x[i] = lev.x[i] + self.rl[i];
            }
            for (e, &node) in lev.extra_node.iter().enumerate() {
                lev.x[nl + e] = lev.x[nl + e] + self.rl[node];
            }
        }
        Self::smooth(&mut self.levels[l], post, omega);
    }
}
