//! The separable sum of many plane waves along the lattice lines of one axis (the fast
//! path of [`FarField::eval_many`]).

use num_complex::Complex64;
use rayon::prelude::*;

use super::FarField;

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
pub(super) struct Lines {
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
    pub(super) fn plan(ff: &FarField, waves: &[([f64; 3], f64)]) -> Option<Self> {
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
    pub(super) fn wave_sums(&self, ff: &FarField, waves: &[([f64; 3], f64)]) -> Vec<Complex64> {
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
