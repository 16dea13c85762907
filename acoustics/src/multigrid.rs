//! Geometric multigrid V-cycle for the complex-shifted Laplacian (CSL) preconditioner.
//!
//! The preconditioner is the PML-stretched operator with the mass term shifted,
//! `M_β = −∇·(Λ∇) − k²(1 + iβ) S`, β = 0.5 by default. The shift's imaginary part has the
//! same sign as the PML's (e^{−iωt}, s = 1 + iσ/ω): both damp outgoing waves, and the
//! opposite sign was measured to diverge (DESIGN.md). One V-cycle approximates M_β⁻¹:
//!
//! * factor-2 coarsening of a node grid (2m−1 fine nodes ↔ m coarse nodes per axis);
//! * prolongation P: trilinear interpolation, rows of inactive fine nodes zero, columns of
//!   inactive coarse nodes removed (a coarse node is active if any active fine node in its
//!   support is, and it is not on a Dirichlet face); restriction Pᵀ;
//! * Galerkin coarse operators A_c = Pᵀ A P (again 27-point stencils; they see the hole);
//! * damped Jacobi smoothing `x ← x + ω D⁻¹(b − Ax)`, ω = 0.3 (a linear preconditioner,
//!   so IDR(s) and BiCGStab may use it), ν₁ + ν₂ steps, one fused pass each;
//! * sparse LU (faer) on the coarsest level;
//! * every level's operator class-compressed ([`ClassStencil`]) and, by default, the whole
//!   cycle in f32: a preconditioner needs no more, the Krylov method around it works in
//!   f64 and reaches the same tolerance (tests: iterative vs direct to 1e-8 with both
//!   precisions; bat head: identical iteration counts with f32 and f64 cycles).
//!
//! All loops are parallel over z planes with per-node ownership: results do not depend on
//! the thread count.

use num_complex::{Complex, Complex64};
use rayon::prelude::*;

use crate::direct::SparseLu;
use crate::error::Result;
use crate::stencil::{slot_offset, slot_strides, NodeMask, Stencil};
use crate::stencil_classes::{convert_into, ClassStencil, Real};

/// Multigrid parameters.
#[derive(Clone, Debug)]
pub struct MgParams {
    /// Jacobi damping ω.
    pub omega: f64,
    /// Pre-smoothing steps ν₁.
    pub pre: usize,
    /// Post-smoothing steps ν₂.
    pub post: usize,
    /// Stop coarsening when a level has at most this many active nodes.
    pub coarsest_max: usize,
    /// Maximum number of levels.
    pub max_levels: usize,
    /// Run the cycle in f32 (default; see [`Multigrid`]) rather than f64.
    pub single_precision: bool,
}

impl Default for MgParams {
    fn default() -> Self {
        Self {
            omega: 0.3,
            pre: 2,
            post: 2,
            coarsest_max: 2000,
            max_levels: 8,
            single_precision: true,
        }
    }
}

struct Level<F: Real> {
    /// The level's operator, class-compressed once its coarser level is built.
    a: ClassStencil<F>,
    /// Dirichlet flags of faces [axis][low/high] are implied by `active` on boundaries.
    x: Vec<Complex<F>>,
    b: Vec<Complex<F>>,
    r: Vec<Complex<F>>,
}

/// The multigrid hierarchy for one shifted operator, computing in precision F (the
/// Galerkin products and the coarsest factorisation are always f64; f32 halves the
/// memory traffic of the cycle, and the Krylov method around it stays in f64).
pub struct Multigrid<F: Real = f64> {
    levels: Vec<Level<F>>,
    coarse: SparseLu,
    params: MgParams,
}

/// 1-D prolongation weights: coarse nodes (and weights) interpolating fine index l.
#[inline]
pub(crate) fn coarse_of(l: usize) -> ([usize; 2], [f64; 2], usize) {
    if l.is_multiple_of(2) {
        ([l / 2, 0], [1.0, 0.0], 1)
    } else {
        ([(l - 1) / 2, l.div_ceil(2)], [0.5, 0.5], 2)
    }
}

/// Whether a node grid can be coarsened by 2 on every axis.
fn coarsenable(m: [usize; 3]) -> bool {
    m.iter().all(|&mm| mm >= 5 && (mm - 1) % 2 == 0)
}

/// Coarse active mask: any active fine node in the support and not on a Dirichlet face
/// (a face is Dirichlet if the fine level has no active node on it).
fn coarse_active(fine: &Stencil, mc: [usize; 3]) -> Vec<bool> {
    let mf = fine.m;
    // Dirichlet faces: all fine nodes on the face inactive
    let mut dir = [[false; 2]; 3];
    for a in 0..3 {
        for s in 0..2 {
            let fixed = if s == 0 { 0 } else { mf[a] - 1 };
            let mut any = false;
            'outer: for p in 0..mf[(a + 1) % 3] {
                for q in 0..mf[(a + 2) % 3] {
                    let mut idx = [0usize; 3];
                    idx[a] = fixed;
                    idx[(a + 1) % 3] = p;
                    idx[(a + 2) % 3] = q;
                    if fine.active[idx[0] + mf[0] * (idx[1] + mf[1] * idx[2])] {
                        any = true;
                        break 'outer;
                    }
                }
            }
            dir[a][s] = !any;
        }
    }
    let mut act = vec![false; mc[0] * mc[1] * mc[2]];
    act.par_chunks_mut(mc[0] * mc[1])
        .enumerate()
        .for_each(|(kc, pl)| {
            for jc in 0..mc[1] {
                for ic in 0..mc[0] {
                    let cidx = [ic, jc, kc];
                    if (0..3)
                        .any(|a| (cidx[a] == 0 && dir[a][0]) || (cidx[a] == mc[a] - 1 && dir[a][1]))
                    {
                        continue;
                    }
                    let mut any = false;
                    'o: for dz in -1isize..=1 {
                        for dy in -1isize..=1 {
                            for dx in -1isize..=1 {
                                let f = [
                                    2 * ic as isize + dx,
                                    2 * jc as isize + dy,
                                    2 * kc as isize + dz,
                                ];
                                if (0..3).any(|a| f[a] < 0 || f[a] >= mf[a] as isize) {
                                    continue;
                                }
                                if fine.active[f[0] as usize
                                    + mf[0] * (f[1] as usize + mf[1] * f[2] as usize)]
                                {
                                    any = true;
                                    break 'o;
                                }
                            }
                        }
                    }
                    pl[ic + mc[0] * jc] = any;
                }
            }
        });
    act
}

/// Galerkin coarse operator Pᵀ A P as a 27-point stencil.
pub fn galerkin(fine: &Stencil) -> Stencil {
    let mf = fine.m;
    let mc = [
        (mf[0] - 1) / 2 + 1,
        (mf[1] - 1) / 2 + 1,
        (mf[2] - 1) / 2 + 1,
    ];
    let cact = coarse_active(fine, mc);
    let mut st = vec![Complex64::new(0.0, 0.0); 27 * mc[0] * mc[1] * mc[2]];
    let cplane = mc[0] * mc[1];
    st.par_chunks_mut(27 * cplane)
        .enumerate()
        .for_each(|(kc, chunk)| {
            for jc in 0..mc[1] {
                for ic in 0..mc[0] {
                    let cn = ic + mc[0] * (jc + mc[1] * kc);
                    if !cact[cn] {
                        continue;
                    }
                    let row = &mut chunk[27 * (ic + mc[0] * jc)..27 * (ic + mc[0] * jc + 1)];
                    let cj = [ic as isize, jc as isize, kc as isize];
                    for fs in 0..27 {
                        let d = slot_offset(fs);
                        let f = [2 * cj[0] + d[0], 2 * cj[1] + d[1], 2 * cj[2] + d[2]];
                        if (0..3).any(|a| f[a] < 0 || f[a] >= mf[a] as isize) {
                            continue;
                        }
                        let fi = f[0] as usize + mf[0] * (f[1] as usize + mf[1] * f[2] as usize);
                        if !fine.active[fi] {
                            continue;
                        }
                        let pw = (0..3)
                            .map(|a| if d[a] == 0 { 1.0 } else { 0.5 })
                            .product::<f64>();
                        let frow = &fine.st[27 * fi..27 * fi + 27];
                        for (s, &a) in frow.iter().enumerate() {
                            if a == Complex64::new(0.0, 0.0) {
                                continue;
                            }
                            let o = slot_offset(s);
                            let l = [
                                (f[0] + o[0]) as usize,
                                (f[1] + o[1]) as usize,
                                (f[2] + o[2]) as usize,
                            ];
                            let (kx, wx, nx) = coarse_of(l[0]);
                            let (ky, wy, ny) = coarse_of(l[1]);
                            let (kz, wz, nz) = coarse_of(l[2]);
                            let pa = a * pw;
                            for az in 0..nz {
                                for ay in 0..ny {
                                    for ax in 0..nx {
                                        let kn = kx[ax] + mc[0] * (ky[ay] + mc[1] * kz[az]);
                                        if !cact[kn] {
                                            continue;
                                        }
                                        let ox = kx[ax] as isize - cj[0];
                                        let oy = ky[ay] as isize - cj[1];
                                        let oz = kz[az] as isize - cj[2];
                                        let slot =
                                            ((ox + 1) + 3 * (oy + 1) + 9 * (oz + 1)) as usize;
                                        row[slot] += pa * (wx[ax] * wy[ay] * wz[az]);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        });
    let mut out = Stencil {
        m: mc,
        st,
        active: cact,
    };
    // Guard: a coarse node whose Galerkin diagonal vanishes carries no information.
    for n in 0..out.len() {
        if out.active[n] && out.st[27 * n + 13].norm() == 0.0 {
            out.active[n] = false;
        }
    }
    out.zero_inactive_columns();
    out
}

/// Restriction r_c = Pᵀ r_f.
pub fn restrict<F: Real>(
    fine: &impl NodeMask,
    coarse: &impl NodeMask,
    rf: &[Complex<F>],
    rc: &mut [Complex<F>],
) {
    let (mf, mc) = (fine.nodes(), coarse.nodes());
    assert!(
        (0..3).all(|a| mf[a] + 1 == 2 * mc[a]),
        "restrict: fine nodes {mf:?} are not 2 × coarse nodes {mc:?} − 1"
    );
    let (fine_active, coarse_active) = (fine.active(), coarse.active());
    let cplane = mc[0] * mc[1];
    // the full-weighting weights (½ per axis off the coarse node) and fine index offsets
    // of the 27 slots, in slot order: the sums below add in that order on every path
    let weight: [F; 27] = std::array::from_fn(|fs| {
        let d = slot_offset(fs);
        F::of(
            (0..3)
                .map(|a| if d[a] == 0 { 1.0 } else { 0.5 })
                .product::<f64>(),
        )
    });
    let stride = slot_strides(mf);
    rc.par_chunks_mut(cplane).enumerate().for_each(|(kc, pl)| {
        for jc in 0..mc[1] {
            let inner_line = kc > 0 && jc > 0 && kc + 1 < mc[2] && jc + 1 < mc[1];
            for ic in 0..mc[0] {
                let cn = ic + mc[0] * (jc + mc[1] * kc);
                let mut acc = Complex::new(F::zero(), F::zero());
                if !coarse_active[cn] {
                    // nothing to add
                } else if inner_line && ic > 0 && ic + 1 < mc[0] {
                    // every fine neighbour 2c ± 1 lies on the fine grid (m_f = 2 m_c − 1)
                    let base = (2 * ic + mf[0] * (2 * jc + mf[1] * 2 * kc)) as isize;
                    for fs in 0..27 {
                        let fi = (base + stride[fs]) as usize;
                        if fine_active[fi] {
                            acc = acc + rf[fi] * weight[fs];
                        }
                    }
                } else {
                    for (fs, &w) in weight.iter().enumerate() {
                        let d = slot_offset(fs);
                        let f = [
                            2 * ic as isize + d[0],
                            2 * jc as isize + d[1],
                            2 * kc as isize + d[2],
                        ];
                        if (0..3).any(|a| f[a] < 0 || f[a] >= mf[a] as isize) {
                            continue;
                        }
                        let fi = f[0] as usize + mf[0] * (f[1] as usize + mf[1] * f[2] as usize);
                        if fine_active[fi] {
                            acc = acc + rf[fi] * w;
                        }
                    }
                }
                pl[ic + mc[0] * jc] = acc;
            }
        }
    });
}

/// x_f += P e_c.
pub fn prolong_add<F: Real>(
    fine: &impl NodeMask,
    coarse: &impl NodeMask,
    ec: &[Complex<F>],
    xf: &mut [Complex<F>],
) {
    let (mf, mc) = (fine.nodes(), coarse.nodes());
    let (fine_active, coarse_active) = (fine.active(), coarse.active());
    let fplane = mf[0] * mf[1];
    xf.par_chunks_mut(fplane).enumerate().for_each(|(kf, pl)| {
        let (kz, wz, nz) = coarse_of(kf);
        for jf in 0..mf[1] {
            let (ky, wy, ny) = coarse_of(jf);
            for i_f in 0..mf[0] {
                let fi = i_f + mf[0] * (jf + mf[1] * kf);
                if !fine_active[fi] {
                    continue;
                }
                let (kx, wx, nx) = coarse_of(i_f);
                let mut acc = Complex::new(F::zero(), F::zero());
                for az in 0..nz {
                    for ay in 0..ny {
                        for ax in 0..nx {
                            let kn = kx[ax] + mc[0] * (ky[ay] + mc[1] * kz[az]);
                            if coarse_active[kn] {
                                acc = acc + ec[kn] * F::of(wx[ax] * wy[ay] * wz[az]);
                            }
                        }
                    }
                }
                pl[i_f + mf[0] * jf] = pl[i_f + mf[0] * jf] + acc;
            }
        }
    });
}

impl<F: Real> Multigrid<F> {
    /// Builds the hierarchy from the finest shifted operator (taken by value). Each level
    /// is class-compressed ([`ClassStencil`]) as soon as its Galerkin coarse operator
    /// exists, so at most two dense levels are held at once.
    pub fn new(fine: Stencil, params: MgParams) -> Result<Self> {
        let mut compressed = Vec::new();
        let mut dense = fine;
        loop {
            let done = compressed.len() + 1 >= params.max_levels
                || dense.unknowns() <= params.coarsest_max
                || !coarsenable(dense.m);
            if done {
                break;
            }
            let coarser = galerkin(&dense);
            compressed.push(ClassStencil::from_stencil(&dense));
            dense = coarser;
        }
        let coarse = SparseLu::new(&dense)?;
        compressed.push(ClassStencil::from_stencil(&dense));
        drop(dense);
        let levels = compressed
            .into_iter()
            .map(|a| {
                let n = a.nodes().iter().product();
                Level {
                    a,
                    x: vec![Complex::new(F::zero(), F::zero()); n],
                    b: vec![Complex::new(F::zero(), F::zero()); n],
                    r: vec![Complex::new(F::zero(), F::zero()); n],
                }
            })
            .collect();
        Ok(Self {
            levels,
            coarse,
            params,
        })
    }

    /// Number of levels (the coarsest solved directly).
    pub fn depth(&self) -> usize {
        self.levels.len()
    }

    /// Active nodes per level.
    pub fn level_unknowns(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.a.unknowns()).collect()
    }

    /// Distinct stencil rows per level (see [`ClassStencil`]).
    pub fn level_classes(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.a.classes()).collect()
    }

    /// The finest level's operator (its node grid and active mask).
    pub fn finest(&self) -> &ClassStencil<F> {
        &self.levels[0].a
    }

    /// As [`Multigrid::apply`] on vectors of the cycle's own precision.
    pub fn apply_native(&mut self, r: &[Complex<F>], z: &mut [Complex<F>]) {
        self.levels[0].b.copy_from_slice(r);
        self.vcycle(0);
        z.copy_from_slice(&self.levels[0].x);
    }

    /// z ≈ M_β⁻¹ r by one V-cycle from a zero initial guess.
    pub fn apply(&mut self, r: &[Complex64], z: &mut [Complex64]) {
        convert_into(r, &mut self.levels[0].b);
        self.vcycle(0);
        convert_into(&self.levels[0].x, z);
    }

    /// `steps` damped Jacobi sweeps; each writes the next iterate into the residual
    /// buffer (free between uses) and swaps it in.
    fn smooth(level: &mut Level<F>, steps: usize, omega: f64, zero_start: bool) {
        for it in 0..steps {
            if it == 0 && zero_start {
                level.a.jacobi_from_zero(&level.b, omega, &mut level.x);
                continue;
            }
            level.a.jacobi_step(&level.x, &level.b, omega, &mut level.r);
            std::mem::swap(&mut level.x, &mut level.r);
        }
    }

    fn vcycle(&mut self, l: usize) {
        let last = self.levels.len() - 1;
        if l == last {
            let lev = &mut self.levels[l];
            self.coarse.solve(&lev.b, &mut lev.x);
            return;
        }
        let (omega, pre, post) = (self.params.omega, self.params.pre, self.params.post);
        {
            let lev = &mut self.levels[l];
            if pre == 0 {
                lev.x
                    .iter_mut()
                    .for_each(|v| *v = Complex::new(F::zero(), F::zero()));
            }
            Self::smooth(lev, pre, omega, true);
            lev.a.residual(&lev.x, &lev.b, &mut lev.r);
        }
        {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&fine[l], &mut coarse[0]);
            restrict(&f.a, &c.a, &f.r, &mut c.b);
        }
        self.vcycle(l + 1);
        {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&mut fine[l], &coarse[0]);
            prolong_add(&f.a, &c.a, &c.x, &mut f.x);
        }
        Self::smooth(&mut self.levels[l], post, omega, false);
    }
}
