//! Class-compressed storage of a 27-point stencil: each node keeps a 4-byte index into a
//! table of the distinct stencil rows.
//!
//! # Why
//! The Krylov iteration is memory-bound: a dense [`Stencil`] streams 27 complex values
//! (432 B) per node per application, and one preconditioned iteration applies the finest
//! operators about five times. But on a uniform grid almost every row repeats. In the
//! physical region a node's row depends only on which of its 8 cells are tissue; in the
//! PML it depends on the node's depth into the layer on each axis (σ is separable), so
//! the distinct rows number a few thousand (the PML corners) against millions of nodes —
//! the table stays in cache and the application reads 4 B of index instead of 432 B.
//! Galerkin coarse levels inherit the repetition.
//!
//! # Exactness
//! Rows are grouped by bit equality of their 54 doubles: nothing is approximated, and a
//! grid with no repetition costs the dense storage plus 5 B per node.
//!
//! # Application
//! Along each x-line the interior nodes come in runs of one class (long runs in the
//! physical region), so the row is loaded once per run and the 27 products vectorise
//! over consecutive nodes (AVX2 + FMA where the CPU has them, detected at run time). A
//! run's last nodes, and the runs of one node (the PML's graded layers along x, where
//! every node has its own row, and the cut cells), vectorise over the stencil instead:
//! its 27 slots as 9 x-lines of 3 contiguous values.
//! The summation order is fixed per node, so results do not depend on the thread count;
//! they agree with [`Stencil::apply`] to rounding (tested), not bit for bit.

use std::collections::HashMap;

use num_complex::{Complex, Complex64};
use rayon::prelude::*;

use crate::stencil::{slot_strides, NodeMask, Stencil};

/// The real type a compressed operator computes in: f64, or f32 for the multigrid
/// preconditioner (half the memory traffic, twice the SIMD width; the Krylov iteration
/// outside it stays in f64).
pub trait Real: num_traits::Float + Send + Sync + std::fmt::Debug + 'static {
    /// The nearest value of this type.
    fn of(v: f64) -> Self;
    /// Back to f64 (exact).
    fn wide(self) -> f64;
    /// `out[j] = Σ_s row[s] · x[start + j + off[s]]` for a run of interior nodes of one
    /// class, vectorised where `simd` says the CPU has AVX2 + FMA.
    fn run(
        row: &[Complex<Self>; 27],
        x: &[Complex<Self>],
        start: usize,
        off: &[isize; 27],
        simd: bool,
        out: &mut [Complex<Self>],
    );
}

impl Real for f64 {
    fn of(v: f64) -> Self {
        v
    }
    fn wide(self) -> f64 {
        self
    }
    fn run(
        row: &[Complex64; 27],
        x: &[Complex64],
        start: usize,
        off: &[isize; 27],
        simd: bool,
        out: &mut [Complex64],
    ) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: the caller checked AVX2 + FMA; the run is interior, so every
            // start + j + off[s] indexes x.
            unsafe { run_avx2(row, x, start, off, out) };
            return;
        }
        let _ = simd;
        run_scalar(row, x, start, off, out);
    }
}

impl Real for f32 {
    fn of(v: f64) -> Self {
        v as f32
    }
    fn wide(self) -> f64 {
        self as f64
    }
    fn run(
        row: &[Complex<f32>; 27],
        x: &[Complex<f32>],
        start: usize,
        off: &[isize; 27],
        simd: bool,
        out: &mut [Complex<f32>],
    ) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: as for f64.
            unsafe { run_avx2_f32(row, x, start, off, out) };
            return;
        }
        let _ = simd;
        run_scalar(row, x, start, off, out);
    }
}

/// A complex value of another precision.
#[inline]
pub fn convert<A: Real, B: Real>(z: Complex<A>) -> Complex<B> {
    Complex::new(B::of(z.re.wide()), B::of(z.im.wide()))
}

/// `dst[i] = src[i]` in the precision of `dst` (parallel; what a preconditioner in one
/// precision does at its entry and exit).
pub fn convert_into<A: Real, B: Real>(src: &[Complex<A>], dst: &mut [Complex<B>]) {
    use rayon::prelude::*;
    dst.par_iter_mut()
        .zip(src.par_iter())
        .for_each(|(d, s)| *d = convert(*s));
}

/// Class index of an inactive node.
const INACTIVE: u32 = u32::MAX;

/// A 27-point operator stored as distinct rows plus a class index per node, computing
/// in precision F.
#[derive(Clone, Debug)]
pub struct ClassStencil<F: Real = f64> {
    m: [usize; 3],
    /// Distinct rows, 27 coefficients each (slot order of [`crate::stencil::slot_offset`]).
    rows: Vec<Complex<F>>,
    /// Row class of each node; [`INACTIVE`] for inactive nodes.
    class: Vec<u32>,
    /// 1 / diagonal of each class (computed in f64, then rounded).
    inv_diag: Vec<Complex<F>>,
    active: Vec<bool>,
}

/// The bit pattern of a row, the key that groups equal rows.
fn row_key(row: &[Complex64]) -> [u64; 54] {
    let mut key = [0u64; 54];
    for (s, v) in row.iter().enumerate() {
        key[2 * s] = v.re.to_bits();
        key[2 * s + 1] = v.im.to_bits();
    }
    key
}

/// A multiply–rotate hasher for the row keys: SipHash over 432 B per node would cost more
/// than the compression saves; collisions only cost an equality check.
#[derive(Default)]
struct RowHasher(u64);

impl std::hash::Hasher for RowHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// What an application writes, given the product A x of one line.
#[derive(Clone, Copy)]
enum Output<'a, F: Real> {
    /// A x.
    Product,
    /// b − A x.
    Residual(&'a [Complex<F>]),
    /// x + ω D⁻¹ (b − A x).
    Jacobi { b: &'a [Complex<F>], omega: F },
}

type RowTable = HashMap<[u64; 54], u32, std::hash::BuildHasherDefault<RowHasher>>;

impl<F: Real> ClassStencil<F> {
    /// Groups the rows of a dense stencil (sequential scan in node order, so class
    /// numbers are deterministic; grouping uses the f64 bits, then rows are rounded to F).
    pub fn from_stencil(dense: &Stencil) -> Self {
        let n = dense.len();
        let mut table = RowTable::default();
        let mut rows = Vec::new();
        let mut class = vec![INACTIVE; n];
        for (node, c) in class.iter_mut().enumerate() {
            if !dense.active[node] {
                continue;
            }
            let row = &dense.st[27 * node..27 * node + 27];
            let next = (rows.len() / 27) as u32;
            let id = *table.entry(row_key(row)).or_insert_with(|| {
                rows.extend_from_slice(row);
                next
            });
            *c = id;
        }
        let inv_diag = rows.chunks(27).map(|row| convert(1.0 / row[13])).collect();
        Self {
            m: dense.m,
            rows: rows.into_iter().map(convert).collect(),
            class,
            inv_diag,
            active: dense.active.clone(),
        }
    }

    /// Number of distinct rows.
    pub fn classes(&self) -> usize {
        self.rows.len() / 27
    }

    /// Number of active nodes (unknowns).
    pub fn unknowns(&self) -> usize {
        self.active.iter().filter(|&&a| a).count()
    }

    /// y = A x (inactive entries of y set to zero). Parallel over z planes, deterministic;
    /// equal to [`Stencil::apply`] up to rounding.
    pub fn apply(&self, x: &[Complex<F>], y: &mut [Complex<F>]) {
        self.apply_impl(x, Output::Product, y, has_avx2_fma());
    }

    /// r = b − A x.
    pub fn residual(&self, x: &[Complex<F>], b: &[Complex<F>], r: &mut [Complex<F>]) {
        self.apply_impl(x, Output::Residual(b), r, has_avx2_fma());
    }

    /// [`Self::apply`] on the portable path even where AVX2 + FMA exist (for tests).
    pub fn apply_portable(&self, x: &[Complex<F>], y: &mut [Complex<F>]) {
        self.apply_impl(x, Output::Product, y, false);
    }

    /// One damped Jacobi step x_next = x + ω D⁻¹ (b − A x) in one pass (the residual is
    /// never stored; D from the class table). Inactive entries of x_next are zero.
    pub fn jacobi_step(
        &self,
        x: &[Complex<F>],
        b: &[Complex<F>],
        omega: f64,
        x_next: &mut [Complex<F>],
    ) {
        let omega = F::of(omega);
        self.apply_impl(x, Output::Jacobi { b, omega }, x_next, has_avx2_fma());
    }

    /// x = ω D⁻¹ b: the first Jacobi step from a zero initial guess.
    pub fn jacobi_from_zero(&self, b: &[Complex<F>], omega: f64, x: &mut [Complex<F>]) {
        let (inv_diag, omega) = (&self.inv_diag, F::of(omega));
        x.par_iter_mut()
            .zip(b.par_iter().zip(self.class.par_iter()))
            .for_each(|(x, (b, &c))| {
                *x = if c == INACTIVE {
                    Complex::new(F::zero(), F::zero())
                } else {
                    *b * inv_diag[c as usize] * omega
                }
            });
    }

    fn apply_impl(&self, x: &[Complex<F>], output: Output<F>, y: &mut [Complex<F>], simd: bool) {
        let m = self.m;
        let plane = m[0] * m[1];
        let off = slot_strides(m);
        // ω D⁻¹ per class, once per application instead of a second product per node
        let scaled_inv_diag: Vec<Complex<F>> = match output {
            Output::Jacobi { omega, .. } => self.inv_diag.iter().map(|&d| d * omega).collect(),
            _ => Vec::new(),
        };
        y.par_chunks_mut(plane).enumerate().for_each(|(kz, yp)| {
            for jy in 0..m[1] {
                let first = m[0] * jy + plane * kz;
                let yrow = &mut yp[m[0] * jy..m[0] * (jy + 1)];
                let interior_row = jy > 0 && kz > 0 && jy + 1 < m[1] && kz + 1 < m[2];
                if interior_row && m[0] > 2 {
                    self.boundary_node(x, first, &off, &mut yrow[0]);
                    self.interior_runs(x, first, &off, simd, &mut yrow[1..m[0] - 1]);
                    let last = m[0] - 1;
                    self.boundary_node(x, first + last, &off, &mut yrow[last]);
                } else {
                    for (ix, yv) in yrow.iter_mut().enumerate() {
                        self.boundary_node(x, first + ix, &off, yv);
                    }
                }
                match output {
                    Output::Product => {}
                    Output::Residual(b) => {
                        for (yv, bv) in yrow.iter_mut().zip(&b[first..first + m[0]]) {
                            *yv = *bv - *yv;
                        }
                    }
                    Output::Jacobi { b, .. } => {
                        let line = first..first + m[0];
                        for ((yv, bv), (xv, &c)) in yrow
                            .iter_mut()
                            .zip(&b[line.clone()])
                            .zip(x[line.clone()].iter().zip(&self.class[line]))
                        {
                            *yv = if c == INACTIVE {
                                Complex::new(F::zero(), F::zero())
                            } else {
                                *xv + (*bv - *yv) * scaled_inv_diag[c as usize]
                            };
                        }
                    }
                }
            }
        });
    }

    /// (A x)_n for a node on the grid's boundary: slots leaving the grid hold zeros
    /// ([`Stencil::zero_inactive_columns`]) and are skipped.
    fn boundary_node(&self, x: &[Complex<F>], n: usize, off: &[isize; 27], y: &mut Complex<F>) {
        let c = self.class[n];
        *y = Complex::new(F::zero(), F::zero());
        if c == INACTIVE {
            return;
        }
        let row = &self.rows[27 * c as usize..27 * c as usize + 27];
        for s in 0..27 {
            if row[s] != Complex::new(F::zero(), F::zero()) {
                *y = *y + row[s] * x[(n as isize + off[s]) as usize];
            }
        }
    }

    /// (A x) for the interior nodes first+1 … of one x-line, in runs of equal class.
    fn interior_runs(
        &self,
        x: &[Complex<F>],
        first: usize,
        off: &[isize; 27],
        simd: bool,
        y: &mut [Complex<F>],
    ) {
        let mut i = 0;
        while i < y.len() {
            let c = self.class[first + 1 + i];
            let mut end = i + 1;
            while end < y.len() && self.class[first + 1 + end] == c {
                end += 1;
            }
            let out = &mut y[i..end];
            if c == INACTIVE {
                out.fill(Complex::new(F::zero(), F::zero()));
            } else {
                let row: &[Complex<F>; 27] = self.rows[27 * c as usize..27 * c as usize + 27]
                    .try_into()
                    .expect("27 slots");
                F::run(row, x, first + 1 + i, off, simd, out);
            }
            i = end;
        }
    }
}

/// `out[j] = Σ_s row[s] · x[start + j + off[s]]` (a run of interior nodes of one class).
fn run_scalar<F: Real>(
    row: &[Complex<F>; 27],
    x: &[Complex<F>],
    start: usize,
    off: &[isize; 27],
    out: &mut [Complex<F>],
) {
    for (j, o) in out.iter_mut().enumerate() {
        let n = (start + j) as isize;
        let mut acc = Complex::new(F::zero(), F::zero());
        for s in 0..27 {
            acc = acc + row[s] * x[(n + off[s]) as usize];
        }
        *o = acc;
    }
}

/// [`run_scalar`] with AVX2 + FMA, two nodes per 256-bit register. The products are
/// split as Σ re_s·x + Σ im_s·swap(x), combined once per node by an add/subtract, so the
/// rounding differs from the scalar path (both deterministic).
///
/// # Safety
/// The CPU must support AVX2 and FMA, and start + j + off[s] must index x for every j
/// in the run and every slot s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2(
    row: &[Complex64; 27],
    x: &[Complex64],
    start: usize,
    off: &[isize; 27],
    out: &mut [Complex64],
) {
    use std::arch::x86_64::*;
    let xp = x.as_ptr() as *const f64;
    let len = out.len();
    let op = out.as_mut_ptr() as *mut f64;
    let mut j = 0;
    // four nodes per step: two registers of two complex values each; even and odd
    // slots in separate accumulators, so eight chains of dependent multiply-adds run
    // side by side (four would leave the FMA units waiting on their latency)
    while j + 4 <= len {
        let z = _mm256_setzero_pd();
        let (mut re0, mut im0, mut re1, mut im1) = (z, z, z, z);
        let (mut re0b, mut im0b, mut re1b, mut im1b) = (z, z, z, z);
        // slot s's products for the step's nodes, added into one set of accumulators
        macro_rules! slot {
            ($s:expr, $re0:ident, $im0:ident, $re1:ident, $im1:ident) => {
                let (cr, ci) = (_mm256_set1_pd(row[$s].re), _mm256_set1_pd(row[$s].im));
                let base = 2 * ((start + j) as isize + off[$s]) as usize;
                let v0 = _mm256_loadu_pd(xp.add(base));
                let v1 = _mm256_loadu_pd(xp.add(base + 4));
                $re0 = _mm256_fmadd_pd(cr, v0, $re0);
                $im0 = _mm256_fmadd_pd(ci, _mm256_permute_pd(v0, 0b0101), $im0);
                $re1 = _mm256_fmadd_pd(cr, v1, $re1);
                $im1 = _mm256_fmadd_pd(ci, _mm256_permute_pd(v1, 0b0101), $im1);
            };
        }
        // slots 2p into the first accumulators, 2p + 1 into the second (slot 26 alone)
        for p in 0..13 {
            slot!(2 * p, re0, im0, re1, im1);
            slot!(2 * p + 1, re0b, im0b, re1b, im1b);
        }
        slot!(26, re0, im0, re1, im1);
        let (re0, im0) = (_mm256_add_pd(re0, re0b), _mm256_add_pd(im0, im0b));
        let (re1, im1) = (_mm256_add_pd(re1, re1b), _mm256_add_pd(im1, im1b));
        _mm256_storeu_pd(op.add(2 * j), _mm256_addsub_pd(re0, im0));
        _mm256_storeu_pd(op.add(2 * j + 4), _mm256_addsub_pd(re1, im1));
        j += 4;
    }
    // the rest one node at a time
    while j < len {
        node_avx2(row, xp, (start + j) as isize, off, op.add(2 * j));
        j += 1;
    }
}

/// One node of [`run_avx2`] (a run's last nodes, and every run of one node: the PML's
/// graded layers, the cut cells): the stencil as 9 x-lines of 3 slots, a line's three
/// products in one 256-bit and one 128-bit register, so the chain of dependent
/// multiply-adds is 9 long, not 27.
///
/// # Safety
/// As [`run_avx2`] for the node `n`; `out` points at its output value.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn node_avx2(
    row: &[Complex64; 27],
    xp: *const f64,
    n: isize,
    off: &[isize; 27],
    out: *mut f64,
) {
    use std::arch::x86_64::*;
    let rp = row.as_ptr() as *const f64;
    let (mut re01, mut im01) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let (mut re2, mut im2) = (_mm_setzero_pd(), _mm_setzero_pd());
    for g in 0..9 {
        // slots 3g, 3g + 1, 3g + 2: the x-neighbours −1, 0, +1 on one (y, z) line
        let base = 2 * (n + off[3 * g]);
        let x01 = _mm256_loadu_pd(xp.offset(base));
        let x2 = _mm_loadu_pd(xp.offset(base + 4));
        let c01 = _mm256_loadu_pd(rp.add(6 * g));
        let c2 = _mm_loadu_pd(rp.add(6 * g + 4));
        re01 = _mm256_fmadd_pd(_mm256_movedup_pd(c01), x01, re01);
        im01 = _mm256_fmadd_pd(
            _mm256_permute_pd(c01, 0b1111),
            _mm256_permute_pd(x01, 0b0101),
            im01,
        );
        re2 = _mm_fmadd_pd(_mm_movedup_pd(c2), x2, re2);
        im2 = _mm_fmadd_pd(_mm_permute_pd(c2, 0b11), _mm_permute_pd(x2, 0b01), im2);
    }
    let t01 = _mm256_addsub_pd(re01, im01);
    let sum = _mm_add_pd(
        _mm_add_pd(_mm256_castpd256_pd128(t01), _mm256_extractf128_pd(t01, 1)),
        _mm_addsub_pd(re2, im2),
    );
    _mm_storeu_pd(out, sum);
}

/// [`run_avx2`] in single precision: four nodes per 256-bit register, eight per step.
///
/// # Safety
/// As [`run_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2_f32(
    row: &[Complex<f32>; 27],
    x: &[Complex<f32>],
    start: usize,
    off: &[isize; 27],
    out: &mut [Complex<f32>],
) {
    use std::arch::x86_64::*;
    let xp = x.as_ptr() as *const f32;
    let len = out.len();
    let op = out.as_mut_ptr() as *mut f32;
    // (re, im) → (im, re) in every complex pair
    const SWAP: i32 = 0b10_11_00_01;
    let mut j = 0;
    // even and odd slots in separate accumulators, as in [`run_avx2`]
    while j + 8 <= len {
        let z = _mm256_setzero_ps();
        let (mut re0, mut im0, mut re1, mut im1) = (z, z, z, z);
        let (mut re0b, mut im0b, mut re1b, mut im1b) = (z, z, z, z);
        // slot s's products for the step's nodes, added into one set of accumulators
        macro_rules! slot {
            ($s:expr, $re0:ident, $im0:ident, $re1:ident, $im1:ident) => {
                let (cr, ci) = (_mm256_set1_ps(row[$s].re), _mm256_set1_ps(row[$s].im));
                let base = 2 * ((start + j) as isize + off[$s]) as usize;
                let v0 = _mm256_loadu_ps(xp.add(base));
                let v1 = _mm256_loadu_ps(xp.add(base + 8));
                $re0 = _mm256_fmadd_ps(cr, v0, $re0);
                $im0 = _mm256_fmadd_ps(ci, _mm256_permute_ps(v0, SWAP), $im0);
                $re1 = _mm256_fmadd_ps(cr, v1, $re1);
                $im1 = _mm256_fmadd_ps(ci, _mm256_permute_ps(v1, SWAP), $im1);
            };
        }
        // slots 2p into the first accumulators, 2p + 1 into the second (slot 26 alone)
        for p in 0..13 {
            slot!(2 * p, re0, im0, re1, im1);
            slot!(2 * p + 1, re0b, im0b, re1b, im1b);
        }
        slot!(26, re0, im0, re1, im1);
        let (re0, im0) = (_mm256_add_ps(re0, re0b), _mm256_add_ps(im0, im0b));
        let (re1, im1) = (_mm256_add_ps(re1, re1b), _mm256_add_ps(im1, im1b));
        _mm256_storeu_ps(op.add(2 * j), _mm256_addsub_ps(re0, im0));
        _mm256_storeu_ps(op.add(2 * j + 8), _mm256_addsub_ps(re1, im1));
        j += 8;
    }
    // the rest one node at a time
    while j < len {
        node_avx2_f32(row, xp, (start + j) as isize, off, op.add(2 * j));
        j += 1;
    }
}

/// One node of [`run_avx2_f32`], as [`node_avx2`]: a line's three products in the low six
/// lanes of one 256-bit register (masked loads, so nothing past the line's third value is
/// read).
///
/// # Safety
/// As [`node_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn node_avx2_f32(
    row: &[Complex<f32>; 27],
    xp: *const f32,
    n: isize,
    off: &[isize; 27],
    out: *mut f32,
) {
    use std::arch::x86_64::*;
    const SWAP: i32 = 0b10_11_00_01;
    let three = _mm256_setr_epi32(-1, -1, -1, -1, -1, -1, 0, 0);
    let rp = row.as_ptr() as *const f32;
    let (mut re, mut im) = (_mm256_setzero_ps(), _mm256_setzero_ps());
    for g in 0..9 {
        let x = _mm256_maskload_ps(xp.offset(2 * (n + off[3 * g])), three);
        let c = _mm256_maskload_ps(rp.add(6 * g), three);
        re = _mm256_fmadd_ps(_mm256_moveldup_ps(c), x, re);
        im = _mm256_fmadd_ps(_mm256_movehdup_ps(c), _mm256_permute_ps(x, SWAP), im);
    }
    // (p0, p1 | p2, 0): the three slots' complex sums, added lane-wise
    let t = _mm256_addsub_ps(re, im);
    let s = _mm_add_ps(_mm256_castps256_ps128(t), _mm256_extractf128_ps(t, 1));
    let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    _mm_store_sd(out as *mut f64, _mm_castps_pd(s));
}

/// Whether this CPU runs the AVX2 + FMA run kernel.
fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl<F: Real> NodeMask for ClassStencil<F> {
    fn nodes(&self) -> [usize; 3] {
        self.m
    }
    fn active(&self) -> &[bool] {
        &self.active
    }
}
