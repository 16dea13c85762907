//! The cut-cell system `[A_ll A_le; A_el A_ee]`: its storage, application, residual and
//! the damped Jacobi steps of the smoother.

use num_complex::{Complex, Complex64};
use rayon::prelude::*;

use crate::stencil::Stencil;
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
    pub(super) fn jacobi_from_zero(&self, b: &[Complex<F>], omega: f64, x_next: &mut [Complex<F>]) {
        let nl = self.nl;
        self.lattice
            .jacobi_from_zero(&b[..nl], omega, &mut x_next[..nl]);
        let w = F::of(omega);
        for e in 0..self.n - nl {
            x_next[nl + e] = self.inv_diag_extra[e] * b[nl + e] * w;
        }
    }

    /// One damped Jacobi step `x_next = x + ω D⁻¹ (b − A x)` over all unknowns.
    pub(super) fn jacobi_step(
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
