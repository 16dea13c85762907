//! The Krylov solvers' vector kernels: inner products, norms and updates over the full
//! node grid, summed in chunks of [`CHUNK`] in a fixed order so that results are
//! bit-identical whatever the number of threads; the fused kernels do several of them in
//! one pass over memory with the same arithmetic, bit for bit.

use num_complex::Complex64;
use rayon::prelude::*;

const CHUNK: usize = 8192;

/// Deterministic Hermitian inner product ⟨x, y⟩.
pub fn dot(x: &[Complex64], y: &[Complex64]) -> Complex64 {
    let parts: Vec<Complex64> = x
        .par_chunks(CHUNK)
        .zip(y.par_chunks(CHUNK))
        .map(|(a, b)| a.iter().zip(b).map(|(a, b)| a.conj() * b).sum())
        .collect();
    parts.iter().sum()
}

/// Deterministic 2-norm.
pub fn norm(x: &[Complex64]) -> f64 {
    let parts: Vec<f64> = x
        .par_chunks(CHUNK)
        .map(|a| a.iter().map(|v| v.norm_sqr()).sum())
        .collect();
    parts.iter().sum::<f64>().sqrt()
}

/// y += a x.
pub(super) fn axpy(a: Complex64, x: &[Complex64], y: &mut [Complex64]) {
    y.par_iter_mut()
        .zip(x.par_iter())
        .for_each(|(y, x)| *y += a * x);
}

/// ⟨p, y⟩ for every p of `ps`, in one pass over y: each equal, bit for bit, to
/// [`dot`]`(p, y)` (the same chunks, the same sums in the same order).
pub(super) fn dots<P: AsRef<[Complex64]> + Sync>(ps: &[P], y: &[Complex64]) -> Vec<Complex64> {
    let parts: Vec<Vec<Complex64>> = y
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, b)| {
            ps.iter()
                .map(|p| {
                    let a = &p.as_ref()[c * CHUNK..c * CHUNK + b.len()];
                    a.iter().zip(b).map(|(a, b)| a.conj() * b).sum()
                })
                .collect()
        })
        .collect();
    (0..ps.len())
        .map(|i| parts.iter().map(|p| &p[i]).sum())
        .collect()
}

/// out = head + Σ aᵢ xᵢ, term by term from the left (head = `base`, or `scale · base`):
/// bit for bit a copy (or scaling) followed by one [`axpy`] per term, in one pass.
pub(super) fn combine(
    out: &mut [Complex64],
    scale: Option<Complex64>,
    base: &[Complex64],
    terms: &[(Complex64, &[Complex64])],
) {
    out.par_chunks_mut(CHUNK)
        .zip(base.par_chunks(CHUNK))
        .enumerate()
        .for_each(|(c, (o, b))| {
            let at = c * CHUNK;
            for (j, (o, b)) in o.iter_mut().zip(b).enumerate() {
                let mut acc = match scale {
                    Some(a) => a * b,
                    None => *b,
                };
                for (a, x) in terms {
                    acc += a * x[at + j];
                }
                *o = acc;
            }
        });
}

/// r += a g and x += b u, returning ‖r‖ afterwards: bit for bit the two [`axpy`]s and
/// [`norm`], in one pass.
pub(super) fn update_and_norm(
    r: &mut [Complex64],
    a: Complex64,
    g: &[Complex64],
    x: &mut [Complex64],
    b: Complex64,
    u: &[Complex64],
) -> f64 {
    let parts: Vec<f64> = r
        .par_chunks_mut(CHUNK)
        .zip(x.par_chunks_mut(CHUNK))
        .zip(g.par_chunks(CHUNK).zip(u.par_chunks(CHUNK)))
        .map(|((r, x), (g, u))| {
            for (r, g) in r.iter_mut().zip(g) {
                *r += a * g;
            }
            for (x, u) in x.iter_mut().zip(u) {
                *x += b * u;
            }
            r.iter().map(|v| v.norm_sqr()).sum()
        })
        .collect();
    parts.iter().sum::<f64>().sqrt()
}

/// (‖t‖, ‖r‖, ⟨t, r⟩) in one pass: bit for bit [`norm`], [`norm`] and [`dot`].
pub(super) fn norms_and_dot(t: &[Complex64], r: &[Complex64]) -> (f64, f64, Complex64) {
    let parts: Vec<(f64, f64, Complex64)> = t
        .par_chunks(CHUNK)
        .zip(r.par_chunks(CHUNK))
        .map(|(t, r)| {
            (
                t.iter().map(|v| v.norm_sqr()).sum(),
                r.iter().map(|v| v.norm_sqr()).sum(),
                t.iter().zip(r).map(|(a, b)| a.conj() * b).sum(),
            )
        })
        .collect();
    (
        parts.iter().map(|p| &p.0).sum::<f64>().sqrt(),
        parts.iter().map(|p| &p.1).sum::<f64>().sqrt(),
        parts.iter().map(|p| &p.2).sum(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pseudo-random complex vector of length n (several chunks and a partial one).
    fn vector(n: usize, seed: u64) -> Vec<Complex64> {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
        };
        (0..n).map(|_| Complex64::new(next(), next())).collect()
    }

    const N: usize = 3 * CHUNK + 1234;

    #[test]
    fn fused_kernels_equal_the_plain_ones_bit_for_bit() {
        let ps: Vec<Vec<Complex64>> = (0..4).map(|i| vector(N, 10 + i)).collect();
        let y = vector(N, 3);
        let fused = dots(&ps, &y);
        for (p, d) in ps.iter().zip(&fused) {
            assert_eq!(dot(p, &y), *d);
        }

        let (a, b) = (Complex64::new(0.3, -1.7), Complex64::new(-2.1, 0.4));
        let terms = [(a, &ps[0][..]), (b, &ps[1][..])];
        let mut plain = y.clone();
        axpy(a, &ps[0], &mut plain);
        axpy(b, &ps[1], &mut plain);
        let mut out = vec![Complex64::new(0.0, 0.0); N];
        combine(&mut out, None, &y, &terms);
        assert_eq!(plain, out);
        let mut plain: Vec<Complex64> = y.iter().map(|v| b * v).collect();
        axpy(a, &ps[0], &mut plain);
        axpy(b, &ps[1], &mut plain);
        combine(&mut out, Some(b), &y, &terms);
        assert_eq!(plain, out);

        let (mut r1, mut x1) = (ps[2].clone(), ps[3].clone());
        let (mut r2, mut x2) = (r1.clone(), x1.clone());
        axpy(a, &ps[0], &mut r1);
        axpy(b, &ps[1], &mut x1);
        let n1 = norm(&r1);
        let n2 = update_and_norm(&mut r2, a, &ps[0], &mut x2, b, &ps[1]);
        assert_eq!((r1, x1, n1), (r2, x2, n2));

        assert_eq!(
            norms_and_dot(&ps[0], &y),
            (norm(&ps[0]), norm(&y), dot(&ps[0], &y))
        );
    }

    #[test]
    fn fused_dots_are_inner_products() {
        // against a sum written out here, to rounding
        let (p, y) = (vector(N, 7), vector(N, 8));
        let exact: Complex64 = p.iter().zip(&y).map(|(a, b)| a.conj() * b).sum();
        let d = dots(&[p], &y)[0];
        assert!((d - exact).norm() <= 1e-12 * exact.norm().max(1.0));
    }
}
