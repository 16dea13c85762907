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
use crate::multigrid::{galerkin, prolong_add, restrict, Multigrid};
use crate::stencil::{cell_coeffs, mass_blend_correction, NodeMask, Stencil};
use crate::stencil_classes::{convert, ClassStencil, Real};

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
) -> Result<(Stencil, Vec<(usize, usize, Complex64)>)> {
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
            for p in 0..8 {
                let (dp, np) = (piece.dofs[p], node_of(geo, nl, piece.dofs[p]));
                if !geo.active[np] {
                    continue;
                }
                for q in 0..8 {
                    let (dq, nq) = (piece.dofs[q], node_of(geo, nl, piece.dofs[q]));
                    if !geo.active[nq] {
                        continue;
                    }
                    let a = cc.lambda[0] * (h * t[0][p][q])
                        + cc.lambda[1] * (h * t[1][p][q])
                        + cc.lambda[2] * (h * t[2][p][q])
                        - cc.mass * (h * h * h * (t[3][p][q] + piece.air_fraction * corr[p][q]));
                    if fold || (dp < nl && dq < nl) {
                        let pi = [np % m[0], (np / m[0]) % m[1], np / (m[0] * m[1])];
                        let qi = [nq % m[0], (nq / m[0]) % m[1], nq / (m[0] * m[1])];
                        let o: [isize; 3] =
                            std::array::from_fn(|a| qi[a] as isize - pi[a] as isize);
                        let slot = ((o[0] + 1) + 3 * (o[1] + 1) + 9 * (o[2] + 1)) as usize;
                        st.st[27 * np + slot] += a;
                    } else {
                        trip.push((dp, dq, a));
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

    /// Unknowns (active lattice nodes and extra copies).
    pub fn unknowns(&self) -> usize {
        self.lattice.unknowns() + (self.n - self.nl)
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

/// The lattice mask of the folded operator (what restriction and prolongation see).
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

/// The two-level preconditioner of the module doc.
pub struct CutPreconditioner<F: Real> {
    fine: CutSystem<F>,
    coarse: Multigrid<F>,
    mask: Mask,
    extra_node: Vec<usize>,
    omega: f64,
    pre: usize,
    post: usize,
    x: Vec<Complex<F>>,
    b: Vec<Complex<F>>,
    r: Vec<Complex<F>>,
    rl: Vec<Complex<F>>,
    rc: Vec<Complex<F>>,
    ec: Vec<Complex<F>>,
}

impl<F: Real> CutPreconditioner<F> {
    /// From the shifted system with its copies and the folded shifted stencil.
    pub fn new(
        fine: CutSystem<F>,
        folded: Stencil,
        geo: &CutGeometry,
        mg: crate::multigrid::MgParams,
    ) -> Result<Self> {
        let mask = Mask {
            m: folded.m,
            active: folded.active.clone(),
        };
        let coarse_op = galerkin(&folded);
        drop(folded);
        let (omega, pre, post) = (mg.omega, mg.pre, mg.post);
        let coarse = Multigrid::<F>::new(coarse_op, mg)?;
        let n = fine.len();
        let nc = coarse.finest().nodes().iter().product();
        let zero = Complex::new(F::zero(), F::zero());
        Ok(Self {
            fine,
            coarse,
            extra_node: geo.extra_node.clone(),
            omega,
            pre,
            post,
            x: vec![zero; n],
            b: vec![zero; n],
            r: vec![zero; n],
            rl: vec![zero; mask.active.len()],
            rc: vec![zero; nc],
            ec: vec![zero; nc],
            mask,
        })
    }

    /// Active nodes per level (the fine level counts its copies).
    pub fn level_unknowns(&self) -> Vec<usize> {
        std::iter::once(self.fine.unknowns())
            .chain(self.coarse.level_unknowns())
            .collect()
    }

    /// z ≈ M_β⁻¹ r.
    pub fn apply(&mut self, r: &[Complex64], z: &mut [Complex64]) {
        let zero = Complex::new(F::zero(), F::zero());
        self.b
            .par_iter_mut()
            .zip(r.par_iter())
            .for_each(|(b, r)| *b = convert(*r));
        self.x.iter_mut().for_each(|v| *v = zero);
        for _ in 0..self.pre {
            self.fine
                .jacobi_step(&self.x, &self.b, self.omega, &mut self.r);
            std::mem::swap(&mut self.x, &mut self.r);
        }
        self.fine.residual(&self.x, &self.b, &mut self.r);
        let nl = self.rl.len();
        self.rl.copy_from_slice(&self.r[..nl]);
        for (e, &node) in self.extra_node.iter().enumerate() {
            self.rl[node] = self.rl[node] + self.r[nl + e];
        }
        restrict(&self.mask, self.coarse.finest(), &self.rl, &mut self.rc);
        self.coarse.apply_native(&self.rc, &mut self.ec);
        self.rl.iter_mut().for_each(|v| *v = zero);
        prolong_add(&self.mask, self.coarse.finest(), &self.ec, &mut self.rl);
        for i in 0..nl {
            self.x[i] = self.x[i] + self.rl[i];
        }
        for (e, &node) in self.extra_node.iter().enumerate() {
            self.x[nl + e] = self.x[nl + e] + self.rl[node];
        }
        for _ in 0..self.post {
            self.fine
                .jacobi_step(&self.x, &self.b, self.omega, &mut self.r);
            std::mem::swap(&mut self.x, &mut self.r);
        }
        z.par_iter_mut()
            .zip(self.x.par_iter())
            .for_each(|(z, x)| *z = convert(*x));
    }
}
