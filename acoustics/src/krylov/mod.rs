//! Krylov solvers for `A x = b` with a right preconditioner: IDR(s) (the default, s = 4),
//! BiCGStab and restarted FGMRES(m). Vectors live on the full node grid; inactive entries
//! stay zero.
//!
//! Why IDR(4) by default (BENCHMARKS.md, bat head at 80 kHz and 15 nodes/λ, 1.52 M
//! unknowns): BiCGStab stagnated near 1e-5; FGMRES(40) converged in 606 preconditioner
//! applications but its Gram–Schmidt over up to 40 basis vectors of 26 MB cost as much as
//! the V-cycle; IDR(4) converged in 617 applications with short recurrences (3s + 9
//! vectors) in about half FGMRES's time.
//!
//! All stop when ‖b − A x‖₂ ≤ tol ‖b‖₂ (true residual checked at the end) and return
//! `Err(NotConverged)` with the residual history otherwise. Inner products are the
//! Hermitian ⟨x, y⟩ = Σ x̄ᵢ yᵢ, summed in fixed-size chunks in a fixed order, so results are
//! bit-identical whatever the number of threads.

use num_complex::Complex64;
use rayon::prelude::*;

use crate::error::{AcousticsError, Result};

mod vectors;

/// Which Krylov method to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// BiCGStab (needs a linear preconditioner: Jacobi-smoothed V-cycle is).
    BiCgStab,
    /// Flexible GMRES with restart length m.
    Fgmres(usize),
    /// IDR(s) with biorthogonalisation (van Gijzen & Sonneveld 2011, their Algorithm
    /// 913): short recurrences over 3s + 3 vectors, one preconditioner application
    /// per matrix–vector product (needs a linear preconditioner, as BiCGStab does).
    Idrs(usize),
}

/// Krylov parameters.
#[derive(Clone, Debug)]
pub struct KrylovParams {
    /// Method.
    pub method: Method,
    /// Relative residual tolerance ‖b − Ax‖/‖b‖. The default, 3·10⁻⁵, keeps the
    /// algebraic error of the far field below a twentieth of the discretisation error at
    /// the validated resolution (measured on the phantom pinna against 10⁻⁸; 10⁻⁴ left a
    /// tenth of it at 60 kHz, where the pattern is weak; BENCHMARKS.md), and is held to a
    /// twentieth of it by a test (`acoustics/tests/cutcell.rs`).
    pub tol: f64,
    /// Maximum iterations (preconditioner applications).
    pub max_iter: usize,
}

impl Default for KrylovParams {
    fn default() -> Self {
        Self {
            method: Method::Idrs(4),
            tol: 3e-5,
            max_iter: 2000,
        }
    }
}

/// What a converged solve reports.
#[derive(Clone, Debug, Default)]
pub struct KrylovInfo {
    /// Iterations (BiCGStab: full steps, each with 2 preconditioner applications; FGMRES
    /// and IDR(s): preconditioner applications).
    pub iterations: usize,
    /// Relative residual after each iteration.
    pub history: Vec<f64>,
    /// Final true relative residual.
    pub residual: f64,
}

use vectors::{axpy, combine, dots, norms_and_dot, update_and_norm};
pub use vectors::{dot, norm};

/// Solves A x = b (x holds the initial guess) with right preconditioner M.
/// `op(x, y)`: y = A x; `pre(r, z)`: z ≈ A⁻¹ r; `progress(iter, rel_residual)`.
pub fn solve<A, P>(
    mut op: A,
    mut pre: P,
    b: &[Complex64],
    x: &mut [Complex64],
    params: &KrylovParams,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<KrylovInfo>
where
    A: FnMut(&[Complex64], &mut [Complex64]),
    P: FnMut(&[Complex64], &mut [Complex64]),
{
    let bn = norm(b);
    if bn == 0.0 {
        // A x = 0 is solved by x = 0 exactly: no iteration, residual 0.
        x.par_iter_mut().for_each(|v| *v = Complex64::new(0.0, 0.0));
        return Ok(KrylovInfo::default());
    }
    let problem = Problem {
        op: &mut op,
        pre: &mut pre,
        b,
        bn,
        params,
        progress,
    };
    let info = match params.method {
        Method::BiCgStab => bicgstab(problem, x),
        Method::Fgmres(m) => fgmres(problem, x, m.max(1)),
        Method::Idrs(shadow) => idrs(problem, x, shadow.max(1)),
    };
    // True residual check.
    let mut r = vec![Complex64::new(0.0, 0.0); b.len()];
    residual_into(&mut op, b, x, &mut r);
    let res = norm(&r) / bn;
    let mut info = info;
    info.residual = res;
    if !(res <= params.tol * 1.0001) {
        return Err(AcousticsError::NotConverged {
            iterations: info.iterations,
            residual: res,
            tolerance: params.tol,
            history: info.history,
        });
    }
    Ok(info)
}

/// What every method is given: the operator, the preconditioner, the right-hand side
/// with its norm ‖b‖₂ (the scale of the relative residual), the parameters and the
/// progress callback. [`solve`] builds it once, so the methods share one signature; they
/// reach the operator, the preconditioner and the callback through its methods.
struct Problem<'a> {
    op: &'a mut dyn FnMut(&[Complex64], &mut [Complex64]),
    pre: &'a mut dyn FnMut(&[Complex64], &mut [Complex64]),
    b: &'a [Complex64],
    bn: f64,
    params: &'a KrylovParams,
    progress: &'a mut dyn FnMut(usize, f64),
}

impl Problem<'_> {
    /// y = A x.
    fn apply(&mut self, x: &[Complex64], y: &mut [Complex64]) {
        (self.op)(x, y)
    }

    /// z ≈ A⁻¹ r.
    fn precondition(&mut self, r: &[Complex64], z: &mut [Complex64]) {
        (self.pre)(r, z)
    }

    /// r = b − A x.
    fn residual(&mut self, x: &[Complex64], r: &mut [Complex64]) {
        residual_into(self.op, self.b, x, r)
    }

    /// Hands iteration `it` and its relative residual to the caller's progress callback.
    fn report(&mut self, it: usize, rel: f64) {
        (self.progress)(it, rel)
    }
}

/// r = b − A x.
fn residual_into(
    op: &mut dyn FnMut(&[Complex64], &mut [Complex64]),
    b: &[Complex64],
    x: &[Complex64],
    r: &mut [Complex64],
) {
    op(x, r);
    r.par_iter_mut()
        .zip(b.par_iter())
        .for_each(|(r, b)| *r = b - *r);
}

/// BiCGStab (`solve` has excluded b = 0, as for the other methods).
fn bicgstab(mut problem: Problem<'_>, x: &mut [Complex64]) -> KrylovInfo {
    let Problem { b, bn, params, .. } = problem;
    let n = b.len();
    let z0 = Complex64::new(0.0, 0.0);
    let mut info = KrylovInfo::default();
    let mut r = vec![z0; n];
    problem.residual(x, &mut r);
    let r0 = r.clone();
    let mut p = vec![z0; n];
    let mut v = vec![z0; n];
    let mut phat = vec![z0; n];
    let mut shat = vec![z0; n];
    let mut t = vec![z0; n];
    let (mut rho, mut alpha, mut omega) = (
        Complex64::new(1.0, 0.0),
        Complex64::new(1.0, 0.0),
        Complex64::new(1.0, 0.0),
    );
    for it in 1..=params.max_iter {
        let rho_new = dot(&r0, &r);
        if rho_new.norm() == 0.0 {
            break;
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        // p = r + β (p − ω v)
        p.par_iter_mut()
            .zip(r.par_iter().zip(v.par_iter()))
            .for_each(|(p, (r, v))| *p = r + beta * (*p - omega * v));
        problem.precondition(&p, &mut phat);
        problem.apply(&phat, &mut v);
        alpha = rho / dot(&r0, &v);
        // s = r − α v (stored in r)
        axpy(-alpha, &v, &mut r);
        axpy(alpha, &phat, x);
        let sn = norm(&r) / bn;
        if sn <= params.tol {
            info.iterations = it;
            info.history.push(sn);
            problem.report(it, sn);
            break;
        }
        problem.precondition(&r, &mut shat);
        problem.apply(&shat, &mut t);
        let tt = dot(&t, &t);
        omega = if tt.norm() == 0.0 {
            Complex64::new(0.0, 0.0)
        } else {
            dot(&t, &r) / tt
        };
        axpy(omega, &shat, x);
        axpy(-omega, &t, &mut r);
        let rn = norm(&r) / bn;
        info.iterations = it;
        info.history.push(rn);
        problem.report(it, rn);
        if rn <= params.tol || !rn.is_finite() || omega.norm() == 0.0 {
            break;
        }
    }
    info
}

/// Modified Gram–Schmidt of `w` against the orthonormal columns `basis`: returns
/// h = (⟨v_i, w⟩ as it is reduced) and the final ‖w‖.
///
/// Measured against a fused classical Gram–Schmidt (one pass for all inner products, one
/// for the update, DGKS reorthogonalisation): on the bat head at 15 nodes/λ the fused form
/// needed its second sweep often enough to take 227 s against 181 s for this one, since
/// here w (26 MB) stays in the 300 MB L3 between the per-vector passes.
fn orthogonalize(basis: &[Vec<Complex64>], w: &mut [Complex64]) -> (Vec<Complex64>, f64) {
    let h = basis
        .iter()
        .map(|v| {
            let hij = dot(v, w);
            axpy(-hij, v, w);
            hij
        })
        .collect();
    (h, norm(w))
}

fn fgmres(mut problem: Problem<'_>, x: &mut [Complex64], m: usize) -> KrylovInfo {
    let Problem { b, bn, params, .. } = problem;
    let n = b.len();
    let z0 = Complex64::new(0.0, 0.0);
    let mut info = KrylovInfo::default();
    let mut total = 0;
    let mut r = vec![z0; n];
    // Arnoldi basis V and preconditioned directions Z, allocated once for all restarts.
    let mut vs: Vec<Vec<Complex64>> = Vec::with_capacity(m + 1);
    let mut zs: Vec<Vec<Complex64>> = (0..m).map(|_| vec![z0; n]).collect();
    'outer: loop {
        problem.residual(x, &mut r);
        let beta = norm(&r);
        if beta / bn <= params.tol || total >= params.max_iter {
            break;
        }
        let mut spare: Vec<Vec<Complex64>> = std::mem::take(&mut vs);
        let fresh = |spare: &mut Vec<Vec<Complex64>>| spare.pop().unwrap_or_else(|| vec![z0; n]);
        let mut v0 = fresh(&mut spare);
        v0.par_iter_mut()
            .zip(r.par_iter())
            .for_each(|(v, r)| *v = r / beta);
        vs.push(v0);
        let mut hmat = vec![vec![z0; m]; m + 1];
        let mut cs = vec![0.0f64; m];
        let mut sn = vec![z0; m];
        let mut g = vec![z0; m + 1];
        g[0] = Complex64::new(beta, 0.0);
        let mut kdone = 0;
        for j in 0..m {
            problem.precondition(&vs[j], &mut zs[j]);
            let mut w = fresh(&mut spare);
            problem.apply(&zs[j], &mut w);
            let (h, hn) = orthogonalize(&vs, &mut w);
            for (i, hi) in h.into_iter().enumerate() {
                hmat[i][j] = hi;
            }
            hmat[j + 1][j] = Complex64::new(hn, 0.0);
            // apply previous Givens rotations
            for i in 0..j {
                let t = cs[i] * hmat[i][j] + sn[i] * hmat[i + 1][j];
                hmat[i + 1][j] = -sn[i].conj() * hmat[i][j] + cs[i] * hmat[i + 1][j];
                hmat[i][j] = t;
            }
            // new rotation zeroing h[j+1][j]
            let (a, bb) = (hmat[j][j], hmat[j + 1][j]);
            let den = (a.norm_sqr() + bb.norm_sqr()).sqrt();
            if den == 0.0 {
                kdone = j;
                break;
            }
            let c = a.norm() / den;
            let s = if a.norm() == 0.0 {
                Complex64::new(1.0, 0.0)
            } else {
                (a / a.norm()) * bb.conj() / den
            };
            cs[j] = c;
            sn[j] = s;
            hmat[j][j] = c * a + s * bb;
            hmat[j + 1][j] = z0;
            g[j + 1] = -s.conj() * g[j];
            g[j] *= c;
            total += 1;
            let rel = g[j + 1].norm() / bn;
            info.history.push(rel);
            problem.report(total, rel);
            kdone = j + 1;
            if rel <= params.tol || total >= params.max_iter || !rel.is_finite() {
                break;
            }
            if hn > 0.0 {
                w.par_iter_mut().for_each(|v| *v /= hn);
                vs.push(w);
            } else {
                break;
            }
        }
        // back substitution
        let mut y = vec![z0; kdone];
        for i in (0..kdone).rev() {
            let mut acc = g[i];
            for l in i + 1..kdone {
                acc -= hmat[i][l] * y[l];
            }
            y[i] = acc / hmat[i][i];
        }
        for (i, yi) in y.iter().enumerate() {
            axpy(*yi, &zs[i], x);
        }
        info.iterations = total;
        let last = info.history.last().copied().unwrap_or(1.0);
        if last <= params.tol || total >= params.max_iter || !last.is_finite() {
            break 'outer;
        }
    }
    info
}

/// ω of IDR(s)'s dimension-reduction step: the residual-minimising ω = ⟨t, r⟩/⟨t, t⟩,
/// enlarged when the angle between t and r is wide ("maintaining the convergence",
/// κ = 0.7, Sleijpen & van der Vorst 1995), which keeps IDR(s) from stagnating the way
/// BiCGStab does on indefinite problems.
fn idr_omega(t: &[Complex64], r: &[Complex64]) -> Complex64 {
    const KAPPA: f64 = 0.7;
    let (nt, nr, tr) = norms_and_dot(t, r);
    if nt == 0.0 || nr == 0.0 {
        return Complex64::new(0.0, 0.0);
    }
    let rho = tr.norm() / (nt * nr);
    let omega = tr / (nt * nt);
    if rho < KAPPA && rho > 0.0 {
        omega * (KAPPA / rho)
    } else {
        omega
    }
}

/// IDR(s), biorthogonal variant (van Gijzen & Sonneveld, ACM TOMS 38(1) 2011, Alg. 913),
/// right-preconditioned: the preconditioned directions are kept in U, so x is updated
/// directly. The s shadow vectors P are fixed pseudo-random complex vectors (a seeded
/// generator: runs repeat exactly), orthonormalised. When the recursive residual
/// reaches the tolerance the true residual is computed; if it has drifted above, the
/// iteration restarts from it.
fn idrs(mut problem: Problem<'_>, x: &mut [Complex64], s: usize) -> KrylovInfo {
    let Problem { b, bn, params, .. } = problem;
    let n = b.len();
    let z0 = Complex64::new(0.0, 0.0);
    let mut info = KrylovInfo::default();
    // Shadow space: seeded pseudo-random, orthonormalised. It may be non-zero at inactive
    // nodes: r is zero there, so those entries never contribute.
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    };
    let mut shadow: Vec<Vec<Complex64>> = Vec::with_capacity(s);
    for _ in 0..s {
        let mut p: Vec<Complex64> = (0..n)
            .map(|_| Complex64::new(uniform(), uniform()))
            .collect();
        let (_, pn) = orthogonalize(&shadow, &mut p);
        p.par_iter_mut().for_each(|v| *v /= pn);
        shadow.push(p);
    }
    let mut r = vec![z0; n];
    let mut g: Vec<Vec<Complex64>> = (0..s).map(|_| vec![z0; n]).collect();
    let mut u: Vec<Vec<Complex64>> = (0..s).map(|_| vec![z0; n]).collect();
    let mut v = vec![z0; n];
    let mut pv = vec![z0; n];
    let mut t = vec![z0; n];
    let (mut spare_u, mut spare_g) = (vec![z0; n], vec![z0; n]);
    let mut total = 0;
    'restart: loop {
        problem.residual(x, &mut r);
        let mut rel = norm(&r) / bn;
        if rel <= params.tol || total >= params.max_iter {
            break;
        }
        for k in 0..s {
            g[k].par_iter_mut().for_each(|v| *v = z0);
            u[k].par_iter_mut().for_each(|v| *v = z0);
        }
        // M = Pᴴ G, lower triangular in exact arithmetic; identity to start
        let mut m = vec![vec![z0; s]; s];
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = Complex64::new(1.0, 0.0);
        }
        let mut omega = Complex64::new(1.0, 0.0);
        loop {
            let mut f: Vec<Complex64> = dots(&shadow, &r);
            for k in 0..s {
                // solve M[k.., k..] c = f[k..] (lower triangular)
                let mut c = vec![z0; s - k];
                for i in 0..s - k {
                    let mut acc = f[k + i];
                    for l in 0..i {
                        acc -= m[k + i][k + l] * c[l];
                    }
                    c[i] = acc / m[k + i][k + i];
                }
                // v = r − G[:, k..] c
                let terms: Vec<(Complex64, &[Complex64])> = c
                    .iter()
                    .enumerate()
                    .map(|(i, ci)| (-ci, &g[k + i][..]))
                    .collect();
                combine(&mut v, None, &r, &terms);
                problem.precondition(&v, &mut pv);
                // U[:, k] = U[:, k..] c + ω M⁻¹ v
                // built in the spare buffers, then swapped in (the old U[:, k] is an input)
                let (uk, gk) = (&mut spare_u, &mut spare_g);
                let terms: Vec<(Complex64, &[Complex64])> = c
                    .iter()
                    .enumerate()
                    .map(|(i, ci)| (*ci, &u[k + i][..]))
                    .collect();
                combine(uk, Some(omega), &pv, &terms);
                problem.apply(uk, gk);
                // biorthogonalise G[:, k] against P[:, ..k]
                for i in 0..k {
                    let alpha = dot(&shadow[i], gk) / m[i][i];
                    axpy(-alpha, &g[i], gk);
                    axpy(-alpha, &u[i], uk);
                }
                for (i, mik) in (k..s).zip(dots(&shadow[k..], gk)) {
                    m[i][k] = mik;
                }
                std::mem::swap(&mut u[k], uk);
                std::mem::swap(&mut g[k], gk);
                total += 1;
                if m[k][k].norm() == 0.0 {
                    info.iterations = total;
                    break 'restart;
                }
                let beta = f[k] / m[k][k];
                rel = update_and_norm(&mut r, -beta, &g[k], x, beta, &u[k]) / bn;
                info.history.push(rel);
                problem.report(total, rel);
                if rel <= params.tol || total >= params.max_iter || !rel.is_finite() {
                    info.iterations = total;
                    if rel <= params.tol && total < params.max_iter {
                        // confirm with the true residual; restart from it if it drifted
                        continue 'restart;
                    }
                    break 'restart;
                }
                for i in k + 1..s {
                    f[i] -= beta * m[i][k];
                }
            }
            // dimension reduction: x += ω M⁻¹ r, r −= ω A M⁻¹ r
            problem.precondition(&r, &mut pv);
            problem.apply(&pv, &mut t);
            omega = idr_omega(&t, &r);
            total += 1;
            if omega.norm() == 0.0 {
                info.iterations = total;
                break 'restart;
            }
            rel = update_and_norm(&mut r, -omega, &t, x, omega, &pv) / bn;
            info.history.push(rel);
            problem.report(total, rel);
            info.iterations = total;
            if rel <= params.tol || total >= params.max_iter || !rel.is_finite() {
                if rel <= params.tol && total < params.max_iter {
                    continue 'restart;
                }
                break 'restart;
            }
        }
    }
    info.iterations = total;
    info
}
